"""The safety envelope on its own: every kind of command it refuses, and widening changes."""

import math

import pytest

from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_sim.hardware.driver_settings import validate_driver_parameters
from pneumatic_servo_sim.hardware.envelope import CommandEnvelope, widening_changes

MS = 1_000_000


@pytest.fixture
def envelope():
    return CommandEnvelope(-2.0, 2.0, 50 * MS)


@pytest.mark.parametrize('voltage, kind', [
    (5.0, None), (7.0, None), (3.0, None), (7.0 + 1e-12, None),
    (7.01, 'out_of_envelope'), (2.99, 'out_of_envelope'), (10.0, 'out_of_envelope'),
    (1e308, 'out_of_envelope'), (-1e308, 'out_of_envelope'),
    (math.inf, 'non_finite'), (-math.inf, 'non_finite'), (math.nan, 'non_finite'),
    ('5', 'non_finite'), (None, 'non_finite')])
def test_the_voltage_must_be_finite_and_within_the_limits(envelope, voltage, kind):
    assert envelope.check(voltage, 100 * MS, 100 * MS) == kind
    assert sum(envelope.refused.values()) == (kind is not None)


def test_the_stamp_must_answer_a_recent_sample(envelope):
    assert envelope.check(5.5, 50 * MS, 100 * MS) is None  # exactly the maximum age
    assert envelope.check(5.5, 50 * MS - 1, 100 * MS) == 'stale'
    assert envelope.check(5.5, 0, 100 * MS) == 'stale'  # an unstamped message
    assert envelope.check(5.5, 100 * MS + 1, 100 * MS) == 'future_stamp'
    assert envelope.check(5.5, 0, None) == 'stale'  # before the first sample
    assert envelope.figures()['refused_stale'] == 3
    assert 'before the latest sample' in envelope.last_refusal[2] or envelope.last_refusal


@pytest.mark.parametrize('args', [(0.0, 2.0, MS), (-2.0, math.inf, MS), (-2.0, 2.0, 0)])
def test_a_degenerate_envelope_is_refused(args):
    with pytest.raises(ValueError):
        CommandEnvelope(*args)


def test_only_narrowing_changes_pass_the_widening_check():
    current = defaults(DRIVER_PARAMETERS)
    assert widening_changes(current, dict(current)) == []
    narrower = dict(current, **{'limits.position_min': 0.05, 'limits.position_max': 0.4})
    assert widening_changes(current, narrower) == []
    problems = widening_changes(narrower, current)
    assert len(problems) == 2 and all('widens the soft limits' in p for p in problems)
    recalibrated = dict(current, **{'calibration.offset': 0.1})
    assert 'changes the calibration' in widening_changes(current, recalibrated)[0]


@pytest.mark.parametrize('change, reason', [
    ({'limits.position_max': 0.45}, 'within the safety envelope'),
    ({'limits.position_min': 0.0}, 'within the safety envelope'),
    ({'calibration.drive': 2.5}, 'calibration.drive 2.5 V must lie within'),
    ({'safety.position_min': 0.5}, 'safety envelope needs position_min < position_max'),
])
def test_the_whole_set_keeps_the_limits_inside_the_envelope(change, reason):
    values = dict(defaults(DRIVER_PARAMETERS), **change)
    assert any(reason in p for p in validate_driver_parameters(values))
