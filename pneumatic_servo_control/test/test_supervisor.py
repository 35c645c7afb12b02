"""Core tests of the loop's fault policy, on a fake clock: what latches, what clears it."""

import math

import pytest

from pneumatic_servo_control.core.supervisor import FaultSupervisor, STROKE_MARGIN


@pytest.mark.parametrize('y', [math.nan, math.inf, -math.inf, 0.45 + 1.5 * STROKE_MARGIN,
                               -1.5 * STROKE_MARGIN])
def test_a_bad_measurement_latches_once_with_its_value(y):
    latched = []
    supervisor = FaultSupervisor(on_latch=latched.append)
    supervisor.check_measurement(0.2)
    assert supervisor.reason == '' and supervisor.faults == 0
    supervisor.check_measurement(y)
    assert supervisor.reason == f'measurement {y!r} m is not finite or outside the stroke'
    assert latched == [supervisor.reason]
    supervisor.check_measurement(y)  # already latched: not counted again
    supervisor.check_measurement(0.2)  # a good one does not clear it
    assert supervisor.faults == 1 and supervisor.reason


def test_measurements_within_the_margin_of_the_end_stops_are_accepted():
    supervisor = FaultSupervisor()
    for y in (0.0, 0.45, -0.5 * STROKE_MARGIN, 0.45 + 0.5 * STROKE_MARGIN):
        supervisor.check_measurement(y)
    assert supervisor.faults == 0


def test_reset_clears_the_fault_and_asks_for_one_restart():
    supervisor = FaultSupervisor()
    assert supervisor.reset(now=1.0) == ''  # nothing latched: nothing to restart
    assert not supervisor.take_restart()
    supervisor.latch('control step failed: diverged')
    assert supervisor.reset(now=2.0) == 'control step failed: diverged'
    assert supervisor.reason == ''
    assert supervisor.take_restart() and not supervisor.take_restart()


# Times below are exact in binary, so that "exactly N periods" is exactly that.

def test_watchdog_waits_to_be_armed_then_latches_after_n_periods_of_silence():
    supervisor = FaultSupervisor(watchdog_periods=4, period=0.25)
    assert not supervisor.check_silence(now=100.0)  # not armed: the plant may still wait
    supervisor.measurement_arrived(now=100.0)  # measurements do not arm it ...
    assert not supervisor.check_silence(now=200.0)
    supervisor.arm(now=10.0)  # ... the first step does
    supervisor.arm(now=11.0)  # once
    supervisor.measurement_arrived(now=10.5)
    assert not supervisor.check_silence(now=11.5)  # exactly 4 periods: not yet
    assert supervisor.check_silence(now=11.75)
    assert supervisor.reason == 'no measurement for 1.250 s (> 4 periods of 0.25 s)'
    assert not supervisor.check_silence(now=50.0)  # latched: not again
    assert supervisor.faults == 1


def test_watchdog_counts_again_from_a_reset_and_is_off_with_zero_periods():
    supervisor = FaultSupervisor(watchdog_periods=2, period=0.25)
    supervisor.arm(now=0.0)
    assert supervisor.check_silence(now=1.0)
    supervisor.reset(now=3.0)
    assert not supervisor.check_silence(now=3.5)
    assert supervisor.check_silence(now=3.75)
    off = FaultSupervisor(watchdog_periods=0, period=0.01)
    off.arm(now=0.0)
    assert not off.check_silence(now=1e6) and off.faults == 0


def test_on_sim_time_a_silence_counts_only_once_sim_time_has_moved_on_too():
    """A stalled or finished lockstep simulation stops /clock with its samples: no fault."""
    supervisor = FaultSupervisor(watchdog_periods=4, period=0.25)
    supervisor.arm(now=0.0)
    assert not supervisor.check_silence(now=5.0, sim_ahead=0.0)  # sim time stands still
    assert not supervisor.check_silence(now=5.0, sim_ahead=1.0)  # moved, but within the span
    assert supervisor.check_silence(now=5.0, sim_ahead=1.25)  # moved on past it: measurements lost
    assert supervisor.faults == 1
    wall = FaultSupervisor(watchdog_periods=4, period=0.25)
    wall.arm(now=0.0)
    assert wall.check_silence(now=5.0, sim_ahead=None)  # off sim time: the wall clock alone
