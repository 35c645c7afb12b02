"""The sweep: a SPEC checked whole, its runs on a 2-worker LocalCluster, a lost worker, resume."""

import csv
import json
import os
import signal

import pytest

from pneumatic_servo_bringup import batch, sweep
from pneumatic_servo_bringup.sweep_spec import parse, SpecError

pytest.importorskip('distributed')

# Four short runs (6 s: the RMSE window is [5, 6) s), two laws on two randomised rigs.
SMALL = {'controller': ['absmc', 'boubakir21'], 'seed': [1, 2], 'randomise': [True],
         'io_delay_steps': [0], 'duration': 6}
FIGURES = ('rmse_mm', 'max_error_mm', 'saturated_fraction', 'du_rms_v', 'fault')


@pytest.fixture(scope='module')
def client():
    from distributed import Client

    from pneumatic_servo_bringup import cluster
    with cluster.local_cluster(2) as local, Client(local) as c:
        batch.warm_up_workers(c)
        yield c


@pytest.fixture(scope='module')
def in_process(tmp_path_factory):
    """The SMALL sweep run in this process: the reference every other path must equal."""
    rows, new = sweep.run_sweep(parse(SMALL, 'small'), tmp_path_factory.mktemp('ref'),
                                executor='in-process')
    assert new == 4
    return {row['job_hash']: row for row in rows}


def _csv_rows(path):
    with open(path, newline='') as f:
        return list(csv.DictReader(f))


def _same_figures(rows, reference):
    assert sorted(r['job_hash'] for r in rows) == sorted(reference)
    for row in rows:
        ref = reference[row['job_hash']]
        for key in FIGURES:
            assert row[key] == ref[key], (key, row, ref)


def test_small_sweep_on_two_workers(client, in_process, tmp_path):
    rows, new = sweep.run_sweep(parse(SMALL, 'small'), tmp_path, executor=client)
    assert new == 4 and len(rows) == 4
    _same_figures(rows, in_process)
    assert [(r['controller'], r['seed']) for r in rows] == [
        ('absmc', 1), ('absmc', 2), ('boubakir21', 1), ('boubakir21', 2)]
    workers = set(client.scheduler_info()['workers'])
    assert {r['worker'] for r in rows} <= workers
    # The files hold the same rows, floats exact.
    written = _csv_rows(tmp_path / 'results.csv')
    assert list(written[0]) == ['controller', 'seed', 'randomise', 'io_delay_steps',
                                'duration', 'preset', 'signal', 'job_hash', *FIGURES,
                                'worker']
    for line, row in zip(written, rows):
        assert line['job_hash'] == row['job_hash']
        assert float(line['rmse_mm']) == row['rmse_mm']
    import pyarrow.parquet as pq
    table = pq.read_table(tmp_path / 'results.parquet').to_pylist()
    assert [t['rmse_mm'] for t in table] == [r['rmse_mm'] for r in rows]
    assert table[0]['seed'] == 1 and table[0]['randomise'] is True
    summary = (tmp_path / 'summary.md').read_text()
    assert '| absmc | 2 | 0 |' in summary and '| boubakir21 | 2 | 0 |' in summary
    assert (tmp_path / 'rmse_by_controller.png').stat().st_size > 0


def test_a_worker_killed_mid_sweep_has_its_jobs_run_again(client, in_process, tmp_path):
    pids = client.run(os.getpid)
    killed = {}

    def progress(done, total, seconds):
        # At the first chunk done (or the next, if no worker holds a task at that instant),
        # SIGKILL a worker that holds tasks: the kill follows the sweep's progress, never a
        # wall-clock delay, so a slow or loaded machine only makes the test slower.
        if killed or done >= total:
            return
        busy = {w: keys for w, keys in client.processing().items() if keys and w in pids}
        if busy:
            worker = sorted(busy)[0]
            os.kill(pids[worker], signal.SIGKILL)
            killed[worker] = list(busy[worker])

    # One run per task, so that tasks are still queued and running after the first ends.
    rows, new = sweep.run_sweep(parse(SMALL, 'small'), tmp_path, executor=client,
                                progress=progress, chunks=4)
    assert killed, 'no worker held a task after the first chunk: nothing was killed'
    (dead, keys), = killed.items()
    assert keys, 'the killed worker held a task'
    # Every job once: the rows, the journal (one line per run as its chunk came back) and
    # the CSV; the figures those of the in-process runs, bit for bit.
    assert new == 4
    _same_figures(rows, in_process)
    journal = [json.loads(line) for line in (tmp_path / 'runs.jsonl').read_text().splitlines()]
    assert sorted(e['job_hash'] for e in journal) == sorted(in_process)
    assert len(_csv_rows(tmp_path / 'results.csv')) == 4
    # The nanny restarts the killed worker: wait for it (on the scheduler's news, not a
    # delay) so that the module's other tests find two workers again.
    client.wait_for_workers(2, timeout=300)
    assert dead not in client.scheduler_info()['workers']


def test_resume_skips_the_runs_already_there(in_process, tmp_path):
    spec = parse(SMALL, 'small')
    calls = []

    def spy(done, total, seconds):
        calls.append((done, total))

    first, new = sweep.run_sweep(parse({**SMALL, 'controller': ['absmc']}, 'small'),
                                 tmp_path, executor='in-process')
    assert new == 2
    # An interrupted write leaves a cut line in the journal: it is skipped, not fatal.
    with open(tmp_path / 'runs.jsonl', 'a') as journal:
        journal.write('{"job_hash": "8f9')
    rows, new = sweep.run_sweep(spec, tmp_path, executor='in-process', progress=spy)
    assert new == 2 and calls[-1] == (2, 2)
    _same_figures(rows, in_process)
    again, new = sweep.run_sweep(spec, tmp_path, executor='in-process', progress=spy)
    assert new == 0 and calls[-1] == (2, 2)
    assert again == rows
    # A DIR holding runs that are not in the SPEC is refused before any run.
    with pytest.raises(sweep.OutputError, match='not in this SPEC'):
        sweep.run_sweep(parse({**SMALL, 'seed': [1]}, 'small'), tmp_path,
                        executor='in-process')


@pytest.mark.parametrize('document, key, reason', [
    ({**SMALL, 'gain_k9': [1.0]}, 'gain_k9', 'unknown key'),
    ({**SMALL, 'controller': ['absmc', 'pid']}, 'controller', "'pid' is unknown"),
    ({**SMALL, 'seed': []}, 'seed', 'empty'),
    ({**SMALL, 'seed': {'from': 5, 'to': 2}}, 'seed', 'range is empty'),
    ({**SMALL, 'seed': [1, 1]}, 'seed', 'given twice'),
    ({**SMALL, 'duration': 4}, 'duration', 'RMSE window'),
    ({**SMALL, 'io_delay_steps': [2]}, 'io_delay_steps', 'above the maximum'),
    ({**SMALL, 'payload_kg': [0.0]}, 'payload_kg', 'payload'),
    ({**SMALL, 'model': ['linear']}, 'model', 'not a factor'),
    ({**SMALL, 'gains.k1': ['fast']}, 'gains.k1', 'type double'),
    ({**SMALL, 'payload_kg': [2.0], 'rig.moving_mass': [3.0]}, 'rig.moving_mass',
     'same factor'),
    ({**SMALL, 'adaptation.b_min': [0.5], 'adaptation.b_max': [0.2]}, 'adaptation.b_min',
     'controller refuses the set .* must be < adaptation.b_max'),
])
def test_a_bad_spec_is_refused_with_the_key_and_reason(document, key, reason):
    with pytest.raises(SpecError, match=reason) as error:
        parse(document)
    assert error.value.key == key


def test_a_signal_infeasible_for_the_duration_is_refused(monkeypatch):
    from pneumatic_servo_control.core.references import SineReference
    # A 300 mm sine leaves the 450 mm stroke: no run may start with it.
    monkeypatch.setattr(batch, 'make_signal', lambda name: SineReference(amplitude=0.3))
    with pytest.raises(SpecError, match='infeasible for duration = 6 s') as error:
        parse(SMALL)
    assert error.value.key == 'signal'


def test_the_command_refuses_a_bad_spec_before_any_run(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text('controller: [absmc]\nseed: []\n')
    assert sweep.main([str(path), '--in-process', '--out', str(tmp_path / 'out')]) == 2
    assert "SPEC key 'seed'" in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_every_spec_key_reaches_the_job():
    spec = parse({'controller': ['nguyen14'], 'preset': ['paper'], 'signal': ['s_curve'],
                  'seed': {'from': 3, 'to': 3}, 'randomise': [True], 'io_delay_steps': [1],
                  'payload_kg': [5], 'duration': 8, 'sensor.noise_std': [1e-4],
                  'initial_position': [0.2], 'nguyen14.omega': [30.0]})
    (row,) = spec.runs()
    job = spec.job(row)
    from pneumatic_servo_control.schema.controller import preset_values
    assert job.values == {**preset_values('paper'), 'controller.type': 'nguyen14',
                          'nguyen14.omega': 30.0}
    assert (job.signal, job.seed, job.randomise, job.duration) == ('s_curve', 3, True, 8.0)
    assert job.initial_position == 0.2
    assert job.plant == {'rig.io_delay_steps': 1, 'rig.moving_mass': 5.0,
                         'sensor.noise_std': 1e-4}
    from pneumatic_servo_sim.plant_factory import make_rig_parameters
    rig = make_rig_parameters(batch.plant_values(job))
    # A randomised rig keeps the payload (and the delay, which has no range).
    assert (rig.io_delay_steps, rig.moving_mass) == (1, 5.0)
    assert rig != make_rig_parameters({**batch.plant_values(job), 'rig.randomise': False})
    fixed = make_rig_parameters({**batch.plant_values(job), 'rig.randomise': False})
    assert (fixed.io_delay_steps, fixed.moving_mass, fixed.position_noise_std) == (1, 5.0, 1e-4)


def test_the_comparison_study_on_dask_equals_its_process_pool(client):
    from pneumatic_servo_bringup import compare
    cells = dict(methods=('nguyen14',), signals=('s_curve',), trials=1, keep_traces=False)
    on_dask = compare.run_study(executor=client, **cells)
    on_pool = compare.run_study(workers=2, **cells)
    assert list(on_dask) == list(on_pool) == [('nguyen14', 's_curve', 1)]
    for key, result in on_dask.items():
        assert result.worker in client.scheduler_info()['workers']
        assert (result.rmse_mm, result.max_error_mm, result.du_rms, result.fault) == (
            on_pool[key].rmse_mm, on_pool[key].max_error_mm, on_pool[key].du_rms,
            on_pool[key].fault)
