"""Core tests of the reference signals: analytic derivatives and stroke feasibility."""

import math
import re

import numpy as np
from pneumatic_servo_control.core.references import (
    InfeasibleReferenceError, make_reference, MultiSineReference, ReferenceSample,
    SCurveReference, SineReference)
import pytest

SIGNALS = {
    'sine': SineReference(),
    's_curve_rise_return': SCurveReference(),
    's_curve_paper': SCurveReference(variant='paper'),
    'multi_sine': MultiSineReference(),
    'multi_sine_paper': MultiSineReference(amplitude='paper'),
}


def _smooth_times(signal, count=200, seed=3):
    """Random times in [0, 30] s away from the rise/return turns (jerk steps there)."""
    times = np.random.default_rng(seed).uniform(0.0, 30.0, count)
    if isinstance(signal, SCurveReference) and signal.variant == 'rise_return':
        distance = np.abs((times + 0.5 * signal.period) % signal.period - 0.5 * signal.period)
        times = times[distance > 1e-2]
    return times


@pytest.mark.parametrize('key', sorted(SIGNALS))
@pytest.mark.parametrize('order', [1, 2, 3])
def test_analytic_derivative_matches_central_difference(key, order):
    signal = SIGNALS[key]
    names = ['position', 'velocity', 'acceleration', 'jerk']
    h = 1e-4
    t = _smooth_times(signal)
    lower = getattr(signal.evaluate(t - h), names[order - 1])
    upper = getattr(signal.evaluate(t + h), names[order - 1])
    numeric = (upper - lower) / (2.0 * h)
    analytic = getattr(signal.evaluate(t), names[order])
    scale = np.max(np.abs(analytic)) + 1e-12
    # Central difference error is h^2/6 times the next derivative: well under 1e-5 relative.
    np.testing.assert_allclose(numeric, analytic, rtol=0.0, atol=1e-5 * scale)


@pytest.mark.parametrize('key', sorted(SIGNALS))
def test_vectorised_evaluation_equals_scalar(key):
    signal = SIGNALS[key]
    t = np.array([0.0, 0.37, 4.0, 9.99, 17.5])
    batch = signal.evaluate(t)
    assert isinstance(batch.position, np.ndarray) and batch.position.shape == t.shape
    for i, ti in enumerate(t):
        one = signal.evaluate(float(ti))
        assert isinstance(one, ReferenceSample)
        assert isinstance(one.position, float) and isinstance(one.jerk, float)
        for name in ('position', 'velocity', 'acceleration', 'jerk'):
            assert getattr(one, name) == pytest.approx(getattr(batch, name)[i], abs=1e-15)


def test_sine_is_paper_signal_one_about_mid_stroke():
    signal = SineReference()
    assert signal.evaluate(0.0).position == pytest.approx(0.225)
    assert signal.evaluate(1.0).position == pytest.approx(0.225 + 0.167475)
    assert signal.evaluate(0.0).velocity == pytest.approx(0.167475 * math.pi / 2)


def test_s_curve_rise_is_142_mm_per_period_and_turns_smoothly():
    signal = SCurveReference()
    h = 2.0 * math.pi * 0.055825 / (math.pi / 2) ** 2
    assert h == pytest.approx(0.14216, abs=1e-5)
    assert signal.rise == pytest.approx(h)
    start = signal.evaluate(0.0).position
    assert start == pytest.approx(0.225 - h / 2)
    assert signal.evaluate(4.0).position == pytest.approx(start + h)
    assert signal.evaluate(8.0).position == pytest.approx(start)
    for turn in (4.0, 8.0, 12.0):
        before, after = signal.evaluate(turn - 1e-9), signal.evaluate(turn + 1e-9)
        for name in ('position', 'velocity', 'acceleration'):
            assert getattr(before, name) == pytest.approx(getattr(after, name), abs=1e-7)
    # The return leg mirrors the rise: velocity opposite, same magnitude.
    assert signal.evaluate(6.0).velocity == pytest.approx(-signal.evaluate(2.0).velocity)


def test_s_curve_paper_variant_is_the_literal_ramp():
    signal = SCurveReference(variant='paper')
    a, w = 0.055825, math.pi / 2
    for t in (0.0, 1.3, 7.0, 11.0):
        expected = 0.03 - (a / w ** 2) * math.sin(w * t) + (a / w) * t
        assert signal.evaluate(t).position == pytest.approx(expected, abs=1e-15)


def test_feasibility_accepts_the_usable_signals():
    lowest, highest = SineReference().check_feasible(30.0)
    assert lowest == pytest.approx(0.225 - 0.167475, abs=1e-6)
    assert highest == pytest.approx(0.225 + 0.167475, abs=1e-6)
    SCurveReference().check_feasible(30.0)
    SCurveReference().check_feasible(100.0)
    MultiSineReference().check_feasible(30.0)
    SCurveReference(variant='paper').check_feasible(8.0)


def test_feasibility_refuses_the_literal_s_curve_over_20_s():
    with pytest.raises(InfeasibleReferenceError) as info:
        SCurveReference(variant='paper').check_feasible(20.0)
    message = str(info.value)
    assert "'s_curve'" in message and 'paper' in message and '0.4300' in message
    leave = float(re.search(r't = ([0-9.]+) s', message).group(1))
    # 0.43 m is reached after (0.43 - 0.03) / 0.14216 = 2.81 periods of 4 s.
    assert 10.5 < leave < 12.0
    with pytest.raises(InfeasibleReferenceError) as info:
        SCurveReference(variant='paper').check_feasible(20.0, margin=0.0)
    leave = float(re.search(r't = ([0-9.]+) s', str(info.value)).group(1))
    assert 11.0 < leave < 12.5


def test_feasibility_refuses_the_printed_multi_sine_amplitude():
    with pytest.raises(InfeasibleReferenceError, match="'multi_sine'.*0.167475"):
        MultiSineReference(amplitude='paper').check_feasible(30.0)
    assert issubclass(InfeasibleReferenceError, ValueError)


def test_feasibility_refuses_a_sine_too_close_to_the_end():
    with pytest.raises(InfeasibleReferenceError, match='below the lower bound 0.0200'):
        SineReference(centre=0.18).check_feasible(5.0)


def test_make_reference_by_name_and_unknown_name():
    assert isinstance(make_reference('sine'), SineReference)
    assert make_reference('s_curve', variant='paper').variant == 'paper'
    assert make_reference('multi_sine', amplitude=0.02).amplitude == 0.02
    with pytest.raises(ValueError, match=r"'square'.*'multi_sine', 's_curve', 'sine'"):
        make_reference('square')
    with pytest.raises(ValueError, match='variant'):
        make_reference('s_curve', variant='staircase')
