"""Closed loop without ROS: the default preset on the linear plant."""

import math

import numpy as np
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core import build_controller, make_reference, preset_values
from pneumatic_servo_control.core.references import InfeasibleReferenceError
from pneumatic_servo_sim.core import LinearPlant
import pytest


def _run(seed, signal='sine', preset='default', duration=20.0):
    controller = build_controller(preset_values(preset))
    return run_closed_loop(controller, LinearPlant(seed=seed), make_reference(signal), duration)


def test_default_preset_tracks_the_sine_below_2_mm():
    result = _run(seed=2016)
    assert result.rmse_m < 2e-3
    assert result.rmse_mm == pytest.approx(1e3 * result.rmse_m)
    assert not result.saturated[500:].any()
    assert result.estimator == 'model_kf'
    assert result.t.shape == (2000,) and result.x_hat.shape == (2000, 3)
    assert result.tau_hat.shape == (2000, 3) and result.b_hat.shape == (2000,)


def test_same_seed_same_rmse_different_seed_different_rmse():
    first, again, other = _run(seed=5), _run(seed=5), _run(seed=6)
    assert first.rmse_m == again.rmse_m
    np.testing.assert_array_equal(first.u, again.u)
    assert first.rmse_m != other.rmse_m


@pytest.mark.parametrize('signal', ['s_curve', 'multi_sine'])
def test_signals_two_and_three_run_with_finite_rmse(signal):
    result = _run(seed=11, signal=signal)
    assert math.isfinite(result.rmse_m) and result.rmse_m < 2e-3


def test_rmse_window_is_measured_minus_reference_over_5_to_20_s():
    result = _run(seed=3)
    window = slice(500, 2000)
    expected = math.sqrt(np.mean((result.measured[window] - result.reference[window]) ** 2))
    assert result.rmse_m == pytest.approx(expected, rel=1e-12)


def test_documented_step_order_is_reproduced_exactly():
    values = preset_values('default')
    result = run_closed_loop(build_controller(values), LinearPlant(seed=8),
                             make_reference('sine'), 3.0)
    assert math.isnan(result.rmse_m)  # the run ends before the [5, 20) s window
    controller, plant = build_controller(values), LinearPlant(seed=8)
    reference = make_reference('sine')
    start = reference.evaluate(0.0).position
    plant.reset(start)
    controller.reset(start)
    for k in range(300):
        y = plant.measure()
        # Time from integer nanoseconds, the command through its volts: as the nodes do.
        out = controller.step(y, reference.evaluate((k * 10_000_000) / 1e9), 0.01)
        assert y == result.measured[k] and out.u == result.u[k]
        plant.step((5.0 + out.u) - 5.0, 0.01)


def test_infeasible_reference_is_refused_before_running():
    controller = build_controller(preset_values('default'))
    with pytest.raises(InfeasibleReferenceError, match="'s_curve'"):
        run_closed_loop(controller, LinearPlant(seed=1),
                        make_reference('s_curve', variant='paper'), 20.0)
