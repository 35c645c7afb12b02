"""The whole graph over DDS: reference generator -> ABSMC -> plant simulator -> evaluator."""

import json
import math

import pytest

from pneumatic_servo_bringup import config as run_config
from pneumatic_servo_bringup.experiment import main as experiment_main, run_signal
from pneumatic_servo_bringup.graph import SIMULATED
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.parameters import build_controller, PRESETS
from pneumatic_servo_control.core.references import reference_from_values
from pneumatic_servo_control.ros.testing import unique_domain_id
from pneumatic_servo_control.schema.controller import NODE_PARAMETERS
from pneumatic_servo_control.schema.plant import PLANT_PARAMETERS
from pneumatic_servo_sim.plant_factory import make_plant

PLANT_NAMES = {spec.name for spec in PLANT_PARAMETERS}


def _run(tmp_path, name, signal='sine', **kwargs):
    return run_signal(signal, run_dir=tmp_path / name, domain_id=unique_domain_id(), **kwargs)


@pytest.fixture(scope='module')
def sine_seed0(tmp_path_factory):
    return _run(tmp_path_factory.mktemp('runs'), 'a', seed=0)


LINEAR = {'plant_simulator': {'ros__parameters': {'model': 'linear'}}}


#: The valve the default preset was tuned on (rig.valve: former; rig_parameters.FORMER_VALVE).
FORMER = {'plant_simulator': {'ros__parameters': {'rig': {'valve': 'former'}}}}


def test_sine_tracks_below_2mm_with_position_only_feedback(tmp_path):
    """The nonlinear rig model (valve overlap, friction, 12-bit sensor, 1.2 ms I/O delay)
    with the former valve, on which the default preset was tuned (1.15 mm measured)."""
    result = _run(tmp_path, 'former', seed=0, overrides=FORMER)
    assert result['missed_answers'] == 0
    assert result['steps'] == 2000 and result['samples'] == 2000
    assert result['window_samples'] == 1500
    assert result['rmse_mm'] < 2.0


def test_sine_on_the_catalogue_valve_stays_in_the_loop(sine_seed0):
    """Default plant: the valve fitted to Festo's curve (dead band 0.35 V below / 0.6 V above
    the centre). The default preset, not retuned for it, gives 4.34 mm (issue 15): a bound
    on a working loop, not on its performance."""
    assert sine_seed0['missed_answers'] == 0
    assert sine_seed0['steps'] == 2000 and sine_seed0['samples'] == 2000
    assert math.isfinite(sine_seed0['rmse_mm']) and sine_seed0['rmse_mm'] < 10.0


@pytest.mark.parametrize('signal', ['sine', 's_curve', 'multi_sine'])
def test_linear_model_plant_tracks_all_signals(tmp_path, signal):
    result = _run(tmp_path, signal, signal=signal, overrides=LINEAR)
    assert result['missed_answers'] == 0
    assert result['rmse_mm'] < (2.0 if signal == 'sine' else 5.0)


def test_lockstep_same_seed_identical_different_seed_different(tmp_path, sine_seed0):
    again = _run(tmp_path, 'b', seed=0)
    other = _run(tmp_path, 'c', seed=1)
    assert again['rmse_m'] == sine_seed0['rmse_m']
    assert other['rmse_m'] != sine_seed0['rmse_m']


def test_graph_matches_offline_loop_bit_for_bit(sine_seed0):
    """The nodes wrap the same core objects in the same step order as the offline loop."""
    params = run_config.experiment_parameters('sine', seed=0)
    controller_values = run_config.node_values(params, 'absmc_controller')
    del controller_values['preset']
    controller = build_controller(controller_values)
    plant_values = run_config.node_values(params, 'plant_simulator')
    reference = reference_from_values(run_config.node_values(params, 'reference_generator'))
    plant = make_plant({k: v for k, v in plant_values.items() if k in PLANT_NAMES})
    result = run_closed_loop(controller, plant, reference, duration=20.0)
    assert result.rmse_m == sine_seed0['rmse_m']


@pytest.mark.parametrize('signal', ['s_curve', 'multi_sine'])
def test_signals_2_and_3_run_and_report_rmse(tmp_path, signal):
    result = _run(tmp_path, signal, signal=signal)
    assert result['missed_answers'] == 0
    assert math.isfinite(result['rmse_mm']) and result['rmse_mm'] < 5.0


def test_separate_processes_give_the_same_run_as_composed(tmp_path, sine_seed0):
    result = _run(tmp_path, 'p', seed=0, mode='processes')
    assert result['exit_codes'] == dict.fromkeys(SIMULATED.names(), 0)  # every node process
    assert result['rmse_m'] == sine_seed0['rmse_m']


def test_paper_preset_runs_through_the_graph(tmp_path):
    """The paper's printed gains, taken as SI numbers: reported, whatever they do."""
    result = _run(tmp_path, 'paper', preset='paper')
    assert result['steps'] == 2000 and result['missed_answers'] == 0
    assert math.isfinite(result['rmse_mm'])


def test_run_experiment_writes_summary(tmp_path, capfd):
    code = experiment_main(['--signals', 'sine', '--runs-dir', str(tmp_path), '--run-id', 'r1',
                            '--duration', '6', '--domain-id', str(unique_domain_id())])
    assert code == 0
    summary = json.loads((tmp_path / 'r1' / 'summary.json').read_text())
    assert summary['controller'] == 'absmc' and summary['plant'] == 'nonlinear'
    assert summary['seed'] == 0
    assert set(summary['signals']) == {'sine'}
    assert summary['signals']['sine']['rmse_mm'] > 0.0
    assert 'RMSE' in capfd.readouterr().out
    assert (tmp_path / 'r1' / 'sine' / 'params.yaml').exists()


def test_infeasible_reference_is_refused_by_the_process(tmp_path):
    overrides = {'reference_generator': {'ros__parameters': {'s_curve': {'variant': 'paper'}}}}
    with pytest.raises(RuntimeError, match='reference_generator exited with code 1'):
        _run(tmp_path, 'bad', signal='s_curve', mode='processes', overrides=overrides)
    log = (tmp_path / 'bad' / 'reference_generator.log').read_text()
    assert 'leaves' in log or 'stroke' in log


def test_presets_cover_every_controller_parameter():
    """Each preset gives every controller parameter a value ('preset' names the preset)."""
    names = ({s.name for s in run_config.schemas()['absmc_controller']} - {'preset'}
             - {s.name for s in NODE_PARAMETERS})  # the node's start gate: no law's
    assert len(names) > 50  # the schema itself, not an empty set
    for name, preset in PRESETS.items():
        assert sorted(names - set(preset)) == [], f'{name}: no value for these'
        assert sorted(set(preset) - names) == [], f'{name}: values of no parameter'


def test_experiment_cli_runs_a_comparison_controller_through_the_graph(tmp_path, capfd):
    """--controller selects the law; [14] gets the plant's pressure sensors with it.

    With [14]'s printed gains (preset paper: 5.7 mm over 20 s on the nominal rig). Its tuned
    set (in every other preset) does not move the carriage (118 mm, a still carriage's RMSE):
    a relay law cannot keep its command steps within the tuning's 0.5 V limit and still
    cross the valve's dead band, so the bound below could not tell it from a fault.
    """
    assert experiment_main(['--signals', 'sine', '--duration', '6', '--controller',
                            'nguyen14', '--preset', 'paper', '--no-record', '--runs-dir', str(tmp_path),
                            '--domain-id', str(unique_domain_id())]) == 0
    out = capfd.readouterr().out  # capfd: the run needs real file descriptors
    assert 'controller nguyen14' in out and 'missed answers 0' in out
    (summary_file,) = tmp_path.glob('*/summary.json')
    summary = json.loads(summary_file.read_text())
    assert summary['controller'] == 'nguyen14'
    result = summary['signals']['sine']
    assert math.isfinite(result['rmse_mm']) and result['rmse_mm'] < 50.0  # not the fault's 5 V
