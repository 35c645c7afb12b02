"""Core tests of the RMSE metric (paper eq. 31, half-open window)."""

import math

import numpy as np
from pneumatic_servo_control.core.metrics import (in_window, rmse, RunningRmse,
                                                  window_figures, window_mask)
import pytest


def test_window_is_half_open_with_exactly_n_samples():
    dt = 0.01
    times = np.arange(3000) * dt
    errors = np.arange(3000, dtype=float) * 1e-6
    value = rmse(errors, times, 5.0, 20.0)
    # [5, 20) s at 10 ms holds k = 500 .. 1999: 1500 samples, a true root mean square.
    expected = math.sqrt(sum((k * 1e-6) ** 2 for k in range(500, 2000)) / 1500)
    assert value == pytest.approx(expected, rel=1e-12)
    accumulator = RunningRmse(5.0, 20.0)
    for t, e in zip(times, errors):
        accumulator.add(t, e)
    assert accumulator.count == 1500


def test_constant_error_and_no_window():
    assert rmse([0.002] * 7) == pytest.approx(0.002, rel=1e-15)
    assert rmse([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))


def test_running_rmse_is_bit_identical_to_batch():
    rng = np.random.default_rng(31)
    times = np.arange(2500) * 0.01
    errors = rng.normal(0.0, 1e-3, times.size)
    batch = rmse(errors, times, 5.0, 20.0)
    online = RunningRmse(t_start=5.0, t_end=20.0)
    assert math.isnan(online.value)
    for t, e in zip(times, errors):
        online.add(float(t), float(e))
    assert online.value == batch
    assert abs(online.value - batch) <= 1e-12
    numpy_value = float(np.sqrt(np.mean(errors[500:2000] ** 2)))
    assert batch == pytest.approx(numpy_value, rel=1e-12)


def test_times_close_to_bounds_count_on_the_intended_side():
    accumulator = RunningRmse(0.3, 0.6)
    assert accumulator.in_window(3 * 0.1)  # 0.30000000000000004
    assert not accumulator.in_window(6 * 0.1)  # 0.6000000000000001
    assert not accumulator.in_window(0.2999)


def test_errors_are_reported():
    with pytest.raises(ValueError, match='no samples in the window'):
        rmse([1.0, 2.0], [0.0, 1.0], 5.0, 20.0)
    with pytest.raises(ValueError, match='need the sample times'):
        rmse([1.0], t_start=0.0)
    with pytest.raises(ValueError, match='2 errors but 3 times'):
        rmse([1.0, 2.0], [0.0, 1.0, 2.0])
    accumulator = RunningRmse()
    accumulator.add(0.0, 1.0)
    accumulator.reset()
    assert accumulator.count == 0 and math.isnan(accumulator.value)


def test_the_array_window_is_the_same_rule_as_the_online_one():
    times = np.concatenate([np.arange(700) * 0.01, np.arange(700) * 0.1,
                            [0.3 - 2e-9, 0.3 - 5e-10, 0.6 - 5e-10, 0.6 - 2e-9]])
    for bounds in ((0.3, 0.6), (0.3, None), (None, 0.6), (None, None), (5.0, 20.0)):
        expected = [in_window(t, *bounds) for t in times.tolist()]
        assert window_mask(times, *bounds).tolist() == expected, bounds
    assert window_mask([0.3 - 5e-10], 0.3, 0.6)[0]  # within 1e-9 of the start: inside
    assert not window_mask([0.6 - 5e-10], 0.3, 0.6)[0]  # within 1e-9 of the end: outside


def test_window_figures_by_hand():
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    errors = [9.0, 3.0, -4.0, 0.0, 9.0]
    commands = [7.0, 1.0, 2.0, 4.0, 7.0]
    saturated = [True, False, True, False, True]
    figures = window_figures(times, errors, commands, saturated, 1.0, 4.0)
    # Window: t = 1, 2, 3 -> errors 3, -4, 0; command steps 1, 2.
    assert figures.rmse == pytest.approx(math.sqrt(25.0 / 3.0), rel=1e-15)
    assert figures.max_error == 4.0 and figures.samples == 3
    assert figures.saturated_fraction == pytest.approx(1.0 / 3.0)
    assert figures.du_rms == pytest.approx(math.sqrt((1.0 + 4.0) / 2.0))
    empty = window_figures(times, errors, commands, saturated, 10.0, 20.0)
    assert empty.samples == 0 and math.isnan(empty.rmse) and math.isnan(empty.du_rms)
    single = window_figures(times, errors, commands, saturated, 4.0, None)
    assert single.rmse == 9.0 and math.isnan(single.du_rms)
