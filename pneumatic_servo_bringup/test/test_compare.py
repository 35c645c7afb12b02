"""The comparison study: batch runner = offline loop = ROS graph; tables; tuned presets."""

import csv
import math

import pytest

from pneumatic_servo_bringup import compare, tune, tune_space
from pneumatic_servo_bringup.batch import make_signal, plant_values, run_chunk, RunResult
from pneumatic_servo_bringup.experiment import run_composed
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.parameters import (build_controller, preset_values,
                                                     validate_controller_parameters)
from pneumatic_servo_control.ros.testing import unique_domain_id
from pneumatic_servo_control.schema import presets as preset_files
from pneumatic_servo_sim.plant_factory import make_plant


@pytest.fixture(scope='module')
def sine_cells():
    """Trial 2 of every method on the sine, through the batch runner (one chunk)."""
    jobs = [compare.cell_job(m, 'sine', 2) for m in compare.METHODS]
    return dict(zip(compare.METHODS, zip(jobs, run_chunk(jobs))))


@pytest.mark.parametrize('method', compare.METHODS)
def test_batch_runner_equals_the_offline_loop_bit_for_bit(sine_cells, method):
    job, result = sine_cells[method]
    offline = run_closed_loop(build_controller(job.values), make_plant(plant_values(job)),
                              make_signal(job.signal), job.duration,
                              initial_position=job.initial_position)
    assert result.rmse_mm == offline.rmse_mm
    # The batch logs the command the plant got: through the valve's volts, (5 + u) - 5.
    assert (result.u == (5.0 + offline.u) - 5.0).all()
    assert math.isfinite(result.rmse_mm) and not result.fault


def test_trials_repeat_the_nominal_rig_with_other_noise_and_start(sine_cells):
    """The paper's protocol: one rig, five repeats differing in noise and start."""
    seeds = [compare.trial_conditions(t) for t in range(1, 6)]
    assert len({s for s, _ in seeds}) == 5
    assert len({o for _, o in seeds}) == 5
    assert all(abs(o) <= compare.INITIAL_OFFSET_M for _, o in seeds)
    jobs = [compare.cell_job('absmc', 'sine', t) for t in (1, 2)]
    assert not any(j.randomise for j in jobs)
    rigs = [make_plant(plant_values(j)).parameters for j in jobs]
    assert rigs[0] == rigs[1]
    assert jobs[0].initial_position != jobs[1].initial_position


@pytest.mark.parametrize('method', ['nguyen14', 'boubakir21'])
def test_one_cell_through_the_ros_graph_agrees_with_the_study(sine_cells, method):
    """The graph wraps the same core objects; [14] gets its pressures in the measurement."""
    job, batch = sine_cells[method]
    params = compare.graph_parameters(method, 'sine', 2)
    result = run_composed(params, domain_id=unique_domain_id())
    assert result['missed_answers'] == 0
    assert result['rmse_mm'] == pytest.approx(batch.rmse_mm, rel=1e-12, abs=1e-12)


def test_a_pressure_controller_without_pressures_faults_to_the_valve_centre():
    params = compare.graph_parameters('nguyen14', 'sine', 1, duration=6.0)
    params['plant_simulator']['ros__parameters']['sensor']['pressures'] = False
    seen = {}

    def grab(nodes):
        seen['reason'] = nodes['absmc_controller'].fault_reason
        seen['valve_u'] = nodes['plant_simulator']._u  # V from the 5 V centre

    result = run_composed(params, domain_id=unique_domain_id(), hooks=[(50, grab)])
    assert 'needs the two measured chamber pressures' in seen['reason']
    assert seen['valve_u'] == 0.0
    assert result['steps'] == 600 and result['missed_answers'] == 0


def _fake(values):
    return {(m, s, t): RunResult(key=(m, s, t), rmse_mm=values[m] + 0.01 * t,
                                 max_error_mm=1.0, saturated_fraction=0.0, fault='',
                                 du_rms=0.1)
            for m in compare.METHODS for s in compare.SIGNALS for t in range(1, 6)}


def test_tables_have_the_papers_layout_and_rank_by_average(tmp_path):
    averages = {'ren11': 2.0, 'ren12': 1.5, 'nguyen14': 3.0, 'bone16': 2.5,
                'boubakir21': 0.5, 'absmc': 1.0}
    rows = compare.tables(_fake(averages))
    text = compare.markdown(rows, 'tuned', estimators={'absmc': 'model_kf, jerk_noise 100'})
    assert text.count('| Method | Test 1 | Test 2 | Test 3 | Test 4 | Test 5 | Avg. | '
                      'Estimator |') == 3
    assert text.count('| model_kf, jerk_noise 100 |') == 3
    for label in ('Ref.[11]', 'Ref.[12]', 'Ref.[14]', 'Ref.[16]', 'Ref.[21]', 'Proposed'):
        assert text.count(f'| {label} |') == 3
    assert 'Ref.[21] 0.5300 < Proposed 1.0300' in text
    assert text.count('ABSMC ranks number 2.') == 3
    compare.write_csv(rows, tmp_path / 't.csv', 'tuned')
    with open(tmp_path / 't.csv') as f:
        table = list(csv.DictReader(f))
    assert len(table) == 18
    row = next(r for r in table if r['method'] == 'absmc' and r['signal'] == 's_curve')
    assert float(row['test_3_mm']) == pytest.approx(1.03)
    assert float(row['avg_mm']) == pytest.approx(1.03)


def test_compare_command_writes_tables_plots_and_agrees_with_its_cells(tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert compare.main(['--trials', '2', '--methods', 'absmc', 'bone16', '--signals',
                         'sine', '--out', str(out), '--workers', '2']) == 0
    captured = capsys.readouterr()
    printed = captured.out
    # The tables on stdout; progress on stderr, one plain line per step when not a terminal.
    # 4 cells and their 4 reruns with the adaptation frozen.
    assert 'Table 1.' in printed and '8 runs in' in printed
    assert 'comparison: 100% (8/8 run)' in captured.err and '\r' not in captured.err
    assert '| bone16 | sine |' in printed and 'fixed law' in printed
    for name in ('tables.md', 'tables.csv', 'runs.json', 'sine.png', 'summary.png'):
        assert (out / name).stat().st_size > 0
    with open(out / 'tables.csv') as f:
        table = {r['method']: r for r in csv.DictReader(f)}
    job = compare.cell_job('bone16', 'sine', 2)
    assert float(table['bone16']['test_2_mm']) == run_chunk([job])[0].rmse_mm


@pytest.mark.parametrize('preset', ['tuned', 'tuned_smooth'])
@pytest.mark.parametrize('method', sorted(tune_space.SEARCH_SPACES))
def test_tuned_presets_come_from_the_search_space_and_are_valid(method, preset):
    tuned = preset_files.read(preset)['values']
    assert method in tuned, 'run make tune'
    values = tuned[method]
    for names, low, high in tune_space.SEARCH_SPACES[method]:
        for name in names:
            assert low * (1 - 1e-9) <= values[name] <= high * (1 + 1e-9), name
        assert len({values[n] for n in names}) == 1  # tied parameters move together
    assert values['estimator.type'] in tune_space.ESTIMATOR_SPACES
    for entry in tune_space.ESTIMATOR_SPACES[values['estimator.type']]:
        name, value = entry[0], values[entry[0]]
        assert (value in entry[1]) if len(entry) == 2 else (
            entry[1] * (1 - 1e-9) <= value <= entry[2] * (1 + 1e-9)), name
    assert set(values) == set(tune_space.searched_names(method, values))
    full = preset_values(preset, method)
    assert validate_controller_parameters(full) == []
    assert all(full[k] == v for k, v in values.items())
    # The flat preset carries ABSMC's estimator (the node's default law).
    assert preset_values(preset)['estimator.type'] == tuned['absmc']['estimator.type']


def test_a_trial_sets_tied_gains_together_and_the_estimator_setting_of_its_type():
    import optuna
    base = tune_space.base_values('ren11')
    base['estimator.jerk_noise'] = 123.0
    trial = optuna.trial.FixedTrial({'ren11.c1': 20.0, 'ren11.gamma': 3.0,
                                     'ren11.lambda': 1e-9, 'estimator.type': 'model_kf',
                                     'estimator.jerk_noise': 7.0})
    values = tune_space.suggest(trial, 'ren11', base)
    assert values['ren11.c1'] == values['ren11.c2'] == values['ren11.c3'] == 20.0
    assert values['estimator.type'] == 'model_kf' and values['estimator.jerk_noise'] == 7.0
    assert tune_space.searched_names('ren11', values)[-2:] == ['estimator.type',
                                                         'estimator.jerk_noise']
    assert tune_space.estimator_types()[0] == 'model_kf'  # the others once the controller has them


def _entry(values, cost=1.0):
    return {'feasible': True, 'trial': 3, 'cost_mm': cost, 'values': values}


def _report(methods):
    return {'procedure': {'budget': 2}, 'date': '2026-12-12',
            'methods': {kind: {'given_cost_mm': 2.0, 'tuned': _entry(values),
                               'tuned_smooth': _entry(values, 1.5)}
                        for kind, values in methods.items()}}


def test_written_preset_file_reads_back_exactly_and_keeps_what_was_not_tuned(tmp_path):
    # Floats a careless writer would round: 0.1 + 0.2, a tiny gain, a large one.
    c1, gamma = 0.1 + 0.2, 4.202036293531893e-10
    paths = tune.write_presets(_report({'absmc': {'gains.c1': c1},
                                        'ren11': {'ren11.gamma': gamma}}), tmp_path)
    assert paths == [tmp_path / 'tuned.yaml', tmp_path / 'tuned_smooth.yaml']
    assert paths[0].read_text().startswith('# Generated by the common tuning procedure')
    assert preset_files.read('tuned', tmp_path)['values']['absmc'] == {'gains.c1': c1}
    # A second run that tunes ABSMC alone keeps [11].
    tune.write_presets(_report({'absmc': {'gains.c1': 1e22}}), tmp_path)
    tuned = preset_files.read('tuned', tmp_path)
    assert tuned['values'] == {'absmc': {'gains.c1': 1e22}, 'ren11': {'ren11.gamma': gamma}}
    assert tuned['date'] == '2026-12-12'
    assert tuned['cost_mm']['absmc'] == {'given': 2.0, 'tuned': 1.0}
    assert preset_files.read('tuned_smooth', tmp_path)['cost_mm']['absmc']['tuned'] == 1.5


def test_the_tuning_search_box_lies_within_the_schema_ranges():
    from pneumatic_servo_control.schema.controller import CONTROLLER_PARAMETERS
    from pneumatic_servo_control.schema.spec import check_value
    specs = {spec.name: spec for spec in CONTROLLER_PARAMETERS}
    for method, space in tune_space.SEARCH_SPACES.items():
        for names, low, high in space:
            for name in names:
                assert specs[name].min <= low and high <= specs[name].max, (method, name)
    for kind in tune_space.estimator_types():
        assert kind in specs['estimator.type'].choices
        for entry in tune_space.ESTIMATOR_SPACES[kind]:
            spec = specs[entry[0]]
            if len(entry) == 2:
                assert all(check_value(spec, v) is None for v in entry[1]), (kind, entry)
            else:
                assert spec.min <= entry[1] and entry[2] <= spec.max, (kind, entry)


def test_tune_write_puts_the_presets_where_asked_and_creates_the_folder(tmp_path,
                                                                          monkeypatch):
    target = tmp_path / 'new' / 'presets'
    paths = tune.write_presets(_report({'absmc': {'gains.c1': 50.0}}), target)
    assert paths[0] == (target / 'tuned.yaml').resolve() and paths[0].is_file()
    # The source tree's folder is found from any folder inside it, never relative to cwd.
    inside = tmp_path / 'tree' / 'a' / 'b'
    inside.mkdir(parents=True)
    (tmp_path / 'tree' / tune.PRESETS_SOURCE_DIR).mkdir(parents=True)
    assert tune.source_presets_dir(inside) == (tmp_path / 'tree' / tune.PRESETS_SOURCE_DIR)
    assert tune.source_presets_dir(tmp_path) is None
