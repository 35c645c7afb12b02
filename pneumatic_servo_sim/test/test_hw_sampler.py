"""The sampler: absolute deadlines, overruns counted and skipped, jitter; on a fake clock."""

import pytest

from pneumatic_servo_sim.hardware import sampler as sampler_module
from pneumatic_servo_sim.hardware.sampler import Sampler, set_realtime_priority

from .fake_io import FakeClock, MS

PERIOD = 10 * MS


def _run(durations, clock=None):
    """Run a sampler whose k-th sample takes durations[k] ns; return (sampler, ticks, clock)."""
    clock = clock or FakeClock()
    sampler = Sampler(PERIOD, clock=clock, sleep=clock.sleep)
    ticks = []

    def sample(tick):
        ticks.append(tick)
        clock.advance(durations[len(ticks) - 1])
        return len(ticks) == len(durations)
    sampler.run(sample, stop=lambda: False)
    return sampler, ticks, clock


def test_samples_fall_on_absolute_deadlines_whatever_each_sample_takes():
    clock = FakeClock()
    start = clock()
    sampler, ticks, _ = _run([3 * MS, 7 * MS, 1 * MS, 9 * MS], clock)
    assert [t.t_ns - start for t in ticks] == [0, PERIOD, 2 * PERIOD, 3 * PERIOD]
    assert [t.jitter_ns for t in ticks] == [None, 0, 0, 0]
    # It slept exactly the rest of each period: 10 - 3, 10 - 7, 10 - 1 ms.
    assert clock.sleeps == pytest.approx([7e-3, 3e-3, 9e-3])
    assert sampler.overruns == 0


def test_a_late_sample_delays_one_tick_not_the_grid():
    # Sample 1 takes 14 ms: sample 2 is 4 ms late (not a whole period: no overrun), and
    # sample 3 is back on its deadline at 30 ms.
    clock = FakeClock()
    start = clock()
    sampler, ticks, _ = _run([1 * MS, 14 * MS, 1 * MS, 1 * MS], clock)
    assert [t.t_ns - start for t in ticks] == [0, 10 * MS, 24 * MS, 30 * MS]
    assert [t.jitter_ns for t in ticks] == [None, 0, 4 * MS, 4 * MS]
    assert sampler.overruns == 0 and [t.missed for t in ticks] == [0, 0, 0, 0]


def test_missed_deadlines_are_counted_and_skipped_never_sampled_late():
    # Sample 1 (at 10 ms) takes 25 ms: the 20 ms deadline is missed entirely; the 30 ms one
    # is served at 35 ms, then the grid goes on at 40 ms.
    clock = FakeClock()
    start = clock()
    sampler, ticks, _ = _run([1 * MS, 25 * MS, 1 * MS, 1 * MS], clock)
    assert [t.t_ns - start for t in ticks] == [0, 10 * MS, 35 * MS, 40 * MS]
    assert [t.missed for t in ticks] == [0, 0, 1, 0]
    assert sampler.overruns == 1
    # No jitter across the skip; the next one is against the late sample.
    assert [t.jitter_ns for t in ticks] == [None, 0, None, 5 * MS]
    # The span runs from the deadline before the missed one to the late wake-up.
    (previous, woke, missed), = sampler.overrun_spans
    assert previous == pytest.approx((start + 10 * MS) * 1e-9)
    assert woke == pytest.approx((start + 35 * MS) * 1e-9) and missed == 1


def test_a_long_stall_counts_every_deadline_it_missed():
    sampler, ticks, _ = _run([1 * MS, 53 * MS, 1 * MS])
    # Woken at 63 ms: the 20, 30, 40 and 50 ms deadlines are lost, the 60 ms one is served.
    assert ticks[2].missed == 4 and sampler.overruns == 4
    assert ticks[2].t_ns - ticks[1].t_ns == 53 * MS


def test_stop_is_checked_before_each_wait():
    clock = FakeClock()
    sampler = Sampler(PERIOD, clock=clock, sleep=clock.sleep)
    ticks = []
    sampler.run(lambda tick: ticks.append(tick), stop=lambda: len(ticks) >= 3)
    assert len(ticks) == 3
    sampler.run(ticks.append, stop=lambda: True)
    assert len(ticks) == 3  # a stopped sampler takes no sample at all


def test_a_restart_begins_a_new_grid_without_jitter():
    clock = FakeClock()
    sampler = Sampler(PERIOD, clock=clock, sleep=clock.sleep)
    first = sampler.wait()
    clock.advance(123 * MS)
    sampler.start()
    again = sampler.wait()
    assert again.t_ns == first.t_ns + 123 * MS and again.jitter_ns is None
    assert sampler.overruns == 0


@pytest.mark.parametrize('period', [0, -5, 1.5])
def test_a_period_that_is_not_a_positive_integer_is_refused(period):
    with pytest.raises(ValueError, match='positive integer'):
        Sampler(period)


def test_realtime_priority_zero_changes_nothing_and_a_refusal_is_returned(monkeypatch):
    calls = []

    def refuse(*args):
        calls.append(args)
        raise PermissionError('not permitted')
    monkeypatch.setattr(sampler_module.os, 'sched_setscheduler', refuse)
    assert set_realtime_priority(0) is None and not calls
    refusal = set_realtime_priority(60)
    assert isinstance(refusal, PermissionError) and len(calls) == 1
