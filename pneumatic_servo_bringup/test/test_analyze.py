"""The analysis tool: RMSE from the bag equals the evaluator's, summary, plots, bad input."""

import shutil

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs.msg')
pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from pneumatic_servo_bringup import analyze  # noqa: E402
from pneumatic_servo_bringup.bag_reader import BagError, open_bag  # noqa: E402
from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.experiment import run_composed_recorded  # noqa: E402
from pneumatic_servo_bringup.typestore import project_typestore  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Two recorded 20 s runs: sine with a gain change at t = 8 s, and multi_sine."""
    root = tmp_path_factory.mktemp('analyze')

    def change_gains(nodes):
        from rclpy.parameter import Parameter
        result = nodes['absmc_controller'].set_parameters([Parameter('gains.c1', value=30.0)])
        assert result[0].successful, result[0].reason

    out = {}
    out['sine'] = run_composed_recorded(experiment_parameters('sine'), root / 'sine',
                                        domain_id=unique_domain_id(),
                                        hooks=[(800, change_gains)])[0], root / 'sine'
    out['multi'] = run_composed_recorded(experiment_parameters('multi_sine'),
                                         root / 'multi', domain_id=unique_domain_id())[0], \
        root / 'multi'
    return out


def test_rmse_recomputed_from_the_bag_equals_the_online_figure(bags):
    for result, bag in bags.values():
        summary = analyze.summarize(analyze.RunData(bag))
        assert summary['window_s'] == [5.0, 20.0]
        assert abs(summary['rmse_mm'] / 1e3 - result['rmse_m']) <= 1e-9
        assert abs(summary['online_rmse_mm'] / 1e3 - result['rmse_m']) <= 1e-9
        assert summary['rmse_difference_m'] <= 1e-9
        assert summary['problems'] == []


def test_summary_counts_duration_and_gain_changes(bags):
    result, bag = bags['sine']
    summary = analyze.summarize(analyze.RunData(bag))
    assert summary['closed'] is True
    assert summary['duration_s'] == pytest.approx(19.99)
    assert summary['topics']['/measurement']['count'] == 2000
    assert summary['topics']['/controller_state']['type'] == \
        'pneumatic_servo_msgs/msg/ControllerState'
    gains = summary['gains']
    assert len(gains) == 2 and [g['revision'] for g in gains] == [1, 2]
    assert gains[1]['t_s'] == pytest.approx(8.0, abs=0.02)
    assert gains[0]['gains_hash'] != gains[1]['gains_hash']
    change, = summary['parameter_changes']
    assert change['parameters'] == {'gains.c1': 30.0}
    text = analyze.format_summary(summary)
    assert 'revision 2' in text and 'gains.c1=30' in text


def test_other_window_uses_the_core_metric(bags):
    from pneumatic_servo_control.core.metrics import rmse
    _, bag = bags['multi']
    run = analyze.RunData(bag)
    expected = rmse(run.y - run.y_m, run.t, 2.0, 10.0)
    assert analyze.summarize(run, window=(2.0, 10.0))['rmse_mm'] == 1e3 * expected


def test_plots_are_png(bags, tmp_path):
    _, bag = bags['sine']
    paths = analyze.plot(analyze.RunData(bag), tmp_path)
    assert [p.rsplit('_', 1)[-1] for p in paths] == ['tracking.png', 'controller.png']
    for p in paths:
        with open(p, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_cli_compares_several_bags(bags, tmp_path, capsys):
    paths = [str(bags['sine'][1]), str(bags['multi'][1])]
    code = analyze.main(paths + ['--plots', str(tmp_path / 'plots'), '--json',
                                 str(tmp_path / 's.json')])
    out = capsys.readouterr().out
    assert code == 0
    assert 'RMSE mm' in out and 'online mm' in out
    rows = [line for line in out.splitlines() if line.startswith(('sine ', 'multi '))]
    assert len(rows) == 2
    assert len(list((tmp_path / 'plots').glob('*.png'))) == 5  # and one overlay of both
    assert (tmp_path / 'plots' / 'overlay_tracking.png').exists()
    assert (tmp_path / 's.json').exists()


def test_runner_bags_are_labelled_by_run_id_and_signal(tmp_path):
    assert analyze.bag_label(tmp_path / 'runs' / 'r1' / 'sine' / 'bag') == 'r1/sine'
    assert analyze.bag_label(tmp_path / 'runs' / 'r2' / 'sine' / 'bag') == 'r2/sine'
    assert analyze.file_label(tmp_path / 'runs' / 'r2' / 'sine' / 'bag') == 'r2_sine'
    assert analyze.bag_label(tmp_path / 'my_bag') == 'my_bag'


def test_the_header_states_the_window_the_samples_cover(bags):
    _, bag = bags['multi']
    summary = analyze.summarize(analyze.RunData(bag), window=(15.0, 30.0))
    assert summary['window_used_s'] == [15.0, 19.99]
    text = analyze.format_summary(summary)
    assert 'samples 15.00..19.99 s (500, of the window [15, 30) s asked for)' in text
    full = analyze.format_summary(analyze.summarize(analyze.RunData(bag)))
    assert 'RMSE over [5, 20) s (1500 samples)' in full


def test_csv_export_of_the_loop_topics(bags, tmp_path, capsys):
    import csv
    _, bag = bags['sine']
    assert analyze.main([str(bag), '--csv', str(tmp_path / 'csv')]) == 0
    files = sorted(p.name for p in (tmp_path / 'csv').glob('*.csv'))
    assert 'sine_measurement.csv' in files and 'sine_controller_state.csv' in files
    with open(tmp_path / 'csv' / 'sine_measurement.csv') as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2000
    assert int(rows[1]['stamp_ns']) == 10_000_000 and float(rows[1]['position']) > 0
    with open(tmp_path / 'csv' / 'sine_controller_state.csv') as f:
        head = next(csv.reader(f))
    assert {'tau_hat_0', 'tau_hat_2', 'gains_hash', 'u_applied'} <= set(head)


def test_parquet_without_pyarrow_is_a_one_line_error(bags, tmp_path, capsys):
    from pneumatic_servo_bringup.bag_export import parquet_available
    _, bag = bags['sine']
    if parquet_available():
        assert analyze.main([str(bag), '--parquet', str(tmp_path / 'pq')]) == 0
        assert (tmp_path / 'pq' / 'sine_measurement.parquet').exists()
        return
    with pytest.raises(SystemExit) as exit_:
        analyze.main([str(bag), '--parquet', str(tmp_path / 'pq')])
    assert exit_.value.code == 2
    assert 'install' in capsys.readouterr().err and not (tmp_path / 'pq').exists()


def test_not_a_bag(tmp_path, capsys):
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagError, match='empty: not a bag'):
        open_bag(empty)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'hello, this is not mcap')
    with pytest.raises(BagError, match='junk.mcap: not an MCAP file'):
        open_bag(junk)
    with pytest.raises(BagError, match='no such file'):
        open_bag(tmp_path / 'missing')
    assert analyze.main([str(empty), str(junk)]) == 1
    err = capsys.readouterr().err
    assert 'empty: not a bag' in err and 'junk.mcap: not an MCAP file' in err


def test_truncated_file_is_read_up_to_the_damage(bags, tmp_path, capsys):
    _, bag = bags['sine']
    src = bag / 'sine.mcap'
    data = src.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 2 // 3])
    run = analyze.RunData(cut)
    summary = analyze.summarize(run)
    assert not run.bag.closed
    assert any('cut.mcap: truncated' in p for p in summary['problems'])
    assert 0 < summary['topics']['/measurement']['count'] < 2000
    assert analyze.main([str(cut)]) == 1
    assert 'truncated' in capsys.readouterr().out


def _write_bag(path, topics):
    """A small bag with rosbags: {topic: (type, [(t_ns, cdr)])}, custom msgdef allowed."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = project_typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, (type_name, messages, msgdef) in topics.items():
            if msgdef is None:
                conn = writer.add_connection(topic, type_name, typestore=store)
            else:
                conn = writer.add_connection(topic, type_name, msgdef=msgdef,
                                             rihs01='RIHS01_' + '0' * 64)
            for t_ns, raw in messages:
                writer.write(conn, t_ns, raw)


def test_missing_topic_is_named_and_the_rest_is_read(tmp_path):
    from pneumatic_servo_msgs.msg import Measurement

    from pneumatic_servo_control.ros.cdr import get_codec
    codec = get_codec(Measurement)
    msgs = [(k * 10_000_000, codec.encode(k * 10_000_000, position=0.2, sequence=k))
            for k in range(50)]
    _write_bag(tmp_path / 'only_meas', {
        '/measurement': ('pneumatic_servo_msgs/msg/Measurement', msgs, None)})
    summary = analyze.summarize(analyze.RunData(tmp_path / 'only_meas'))
    assert summary['topics']['/measurement']['count'] == 50
    assert any('only_meas: missing topic /reference' in p for p in summary['problems'])
    assert summary['rmse_mm'] is None


def test_unknown_message_type_is_counted_not_decoded(bags, tmp_path):
    _, bag = bags['multi']
    raw = next(open_bag(bag).messages(topics=['/measurement'], decode=False)).data
    _write_bag(tmp_path / 'odd', {
        '/mystery': ('acme_msgs/msg/Gizmo', [(0, raw), (1, raw)], 'this is [not a msg'),
    })
    run = analyze.RunData(tmp_path / 'odd')
    assert run.counts == {'/mystery': 2}
    assert any("unknown message type 'acme_msgs/msg/Gizmo'" in p and 'odd' in p
               for p in run.problems)


def test_unclosed_bag_falls_back_to_the_data_chunks(bags, tmp_path):
    _, bag = bags['multi']
    copy = tmp_path / 'copy'
    shutil.copytree(bag, copy)
    (copy / 'metadata.yaml').unlink()
    run = analyze.RunData(copy)
    summary = analyze.summarize(run)
    assert 'NOT CLOSED (no metadata.yaml)' in summary['status']
    assert summary['topics']['/measurement']['count'] == 2000
    assert any('NOT CLOSED' in p for p in summary['problems'])  # analyze exits 1 for it
