"""Closed loop without ROS: the default preset on the NONLINEAR plant (valve dead band and
leakage, chambers, LuGre friction, 12-bit sensor), the paper's three signals, 20 s runs,
RMSE of measured - reference over [5, 20) s.

Bounds come from the measurements of the default preset in ``docs/presets.md`` (default
rig, seeds 0-2: sine 1.08-1.12 mm, s_curve 0.63-0.67 mm, multi_sine 1.53-1.59 mm;
randomised rig seed 1, the hardest of seeds 0-2 with 0.19 V of spool overlap:
2.53 / 2.13 / 2.79 mm), with a margin of about 1.6-2.2x.
The previous default (c3 = 0.01 V s^2/m, c4 = 0.005 V, beta2 = 10) gave 4.7 / 6.9 / 5.6 mm
on the default rig and would fail every bound here.

Those measurements and this preset belong to the former valve (one 0.1 V overlap, linear
opening: ``rig.valve: former``), which these bounds keep. On the valve fitted to Festo's
curve (the default rig since issue 15) the same preset gives 4.34 / 4.06 / 4.81 mm with the
1.2 ms I/O delay (4.34 / 4.20 / 4.79 without): retuning for it is issue 15's item 3.
"""

import functools
import math

import numpy as np
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core import build_controller, make_reference, preset_values
from pneumatic_servo_sim.plant_factory import make_plant
import pytest

DURATION = 20.0
#: RMSE bounds on the default rig, mm (measured maxima over seeds 0-2: 1.12, 0.67, 1.59).
DEFAULT_RIG_BOUND_MM = {'sine': 2.0, 's_curve': 1.5, 'multi_sine': 2.5}
#: Looser bound for a randomised (Monte-Carlo) rig, mm (measured maximum 2.79 over randomised
#: rigs 0-12 and all three signals).
RANDOM_RIG_BOUND_MM = 5.0


@functools.lru_cache(maxsize=None)
def _run(signal, seed, randomise=False, preset='default'):
    reference = make_reference(signal)
    plant = make_plant({'model': 'nonlinear', 'seed': seed, 'rig.randomise': randomise,
                        'rig.valve': 'former',
                        'initial_position': reference.evaluate(0.0).position})
    controller = build_controller(preset_values(preset))
    return run_closed_loop(controller, plant, reference, DURATION)


@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize('signal', ['sine', 's_curve', 'multi_sine'])
def test_default_preset_tracks_each_signal_on_the_default_rig(signal, seed):
    result = _run(signal, seed)
    assert result.estimator == 'model_kf'
    assert math.isfinite(result.rmse_m)
    assert result.rmse_mm < DEFAULT_RIG_BOUND_MM[signal], result.rmse_mm
    after_start = slice(500, None)  # t >= 5 s
    assert np.max(np.abs(result.error[after_start])) < 10e-3
    assert not result.saturated[after_start].any()


@pytest.mark.parametrize('seed', [0, 1])
def test_estimates_stay_bounded_on_the_default_rig(seed):
    values = preset_values('default')
    b0 = 1.0 / values['model.g']
    tau0 = b0 * np.array([values['model.a1'], values['model.a2'], values['model.a3']])
    for signal in ('sine', 's_curve', 'multi_sine'):
        result = _run(signal, seed)
        assert np.all(np.isfinite(result.tau_hat)) and np.all(np.isfinite(result.b_hat))
        # b_hat adapts slowly (lambda = 1e9) and stays within a few percent of 1/g
        # (measured +-1.3 %), far inside the projection bounds.
        assert np.all(np.abs(result.b_hat / b0 - 1.0) < 0.05)
        # tau1_hat acts as the integral action (measured within +-0.39 V/m), tau2_hat takes
        # up the dead band and friction (measured -1.96 ... -0.63 V s/m from -0.83),
        # tau3_hat hardly moves (beta3 = 1e5).
        assert np.all(np.abs(result.tau_hat[:, 0]) < 1.0)
        assert np.all((result.tau_hat[:, 1] > -3.0) & (result.tau_hat[:, 1] < -0.3))
        assert np.all(np.abs(result.tau_hat[:, 2] - tau0[2]) < 0.01)


@pytest.mark.parametrize('signal', ['sine', 's_curve', 'multi_sine'])
def test_a_randomised_rig_stays_stable(signal):
    result = _run(signal, 1, randomise=True)
    assert math.isfinite(result.rmse_m)
    assert result.rmse_mm < RANDOM_RIG_BOUND_MM, result.rmse_mm
    after_start = slice(500, None)
    assert np.max(np.abs(result.error[after_start])) < 15e-3
    assert not result.saturated[after_start].any()
    assert np.all(np.isfinite(result.tau_hat)) and np.all(np.abs(result.tau_hat[:, 1]) < 8.0)


def test_paper_preset_diverges_on_the_nonlinear_plant_too():
    result = _run('sine', 0, preset='paper')
    b0 = 1.0 / preset_values('paper')['model.g']
    assert result.b_hat[-1] > 1e6 * b0  # eq. 17 with beta = lambda = 1 in SI
    assert np.mean(result.saturated) > 0.9  # the valve flips between its limits
    assert result.rmse_mm > 50.0
