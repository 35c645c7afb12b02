"""The driver's timing statistics: percentiles, command pairing, windows; exact, fake clock."""

import math

import pytest

from pneumatic_servo_sim.hardware.timing import (figures_ms, PAIRING_DEPTH, percentile,
                                                 TimingStatistics)

from .fake_io import FakeClock, MS

#: What bench/bench_rt.py and the reports read from the driver's stats (after the counters).
SUMMARY_KEYS = {
    'jitter_samples', 'latency_samples', 'jitter_p50_ms', 'jitter_p99_ms', 'jitter_max_ms',
    'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'write_p50_ms', 'write_p99_ms',
    'read_p50_ms', 'read_p99_ms', 'publish_p50_ms', 'publish_p99_ms', 'away_p50_ms',
    'away_p99_ms'}


def test_percentile_is_the_nearest_rank():
    values = list(range(100, 0, -1))  # 1..100, unsorted
    assert percentile(values, 50) == 50
    assert percentile(values, 99) == 99
    assert percentile(values, 100) == 100
    assert percentile(values, 0) == 1
    assert percentile([7], 99) == 7
    assert math.isnan(percentile([], 50))


def test_figures_are_in_milliseconds():
    assert figures_ms('x', [1 * MS, 3 * MS, 2 * MS]) == {
        'x_p50_ms': 2.0, 'x_p99_ms': 3.0, 'x_max_ms': 3.0}
    empty = figures_ms('x', [], with_max=False)
    assert set(empty) == {'x_p50_ms', 'x_p99_ms'} and all(map(math.isnan, empty.values()))


def test_a_command_is_paired_with_its_sample_and_its_latency_split():
    clock = FakeClock(start_ns=0)
    timing = TimingStatistics()
    # Sample requested at 0, read at 0.3 ms, published at 0.4 ms; the command for it is
    # received at 1.4 ms and written at 1.5 ms.
    timing.sample_published(stamp_ns=777, t_ns=0, read_ns=300_000, published_ns=400_000)
    clock.advance(1_500_000)
    assert timing.command_written(777, received_ns=1_400_000, clock=clock)
    assert list(timing.latency_ns) == [1_500_000]
    assert list(timing.read_ns) == [300_000] and list(timing.publish_ns) == [100_000]
    assert list(timing.away_ns) == [1_000_000] and list(timing.write_ns) == [100_000]
    summary = timing.summary()
    assert summary['latency_p99_ms'] == pytest.approx(1.5)
    assert summary['away_p50_ms'] == pytest.approx(1.0)
    assert summary['latency_samples'] == 1


def test_a_command_for_an_unknown_sample_records_nothing():
    timing = TimingStatistics()
    timing.sample_published(stamp_ns=1, t_ns=0, read_ns=1, published_ns=2)
    assert not timing.command_written(2, received_ns=5, clock=lambda: 9)
    assert not timing.latency_ns and not timing.write_ns and not timing.away_ns


def test_only_the_latest_samples_can_be_answered():
    timing = TimingStatistics()
    for k in range(PAIRING_DEPTH + 1):
        timing.sample_published(stamp_ns=k, t_ns=0, read_ns=0, published_ns=0)
    assert not timing.command_written(0, received_ns=0, clock=lambda: 1)  # forgotten
    assert timing.command_written(1, received_ns=0, clock=lambda: 1)


def test_the_window_restarts_at_each_take_and_the_run_keeps_everything():
    timing = TimingStatistics()
    timing.sampled(None)  # the first sample has no jitter
    timing.sampled(2 * MS)
    timing.sample_published(stamp_ns=5, t_ns=0, read_ns=0, published_ns=0)
    timing.command_written(5, received_ns=0, clock=lambda: 3 * MS)
    assert timing.take_window() == ([2 * MS], [3 * MS])
    timing.sampled(1 * MS)
    assert timing.take_window() == ([1 * MS], [])
    assert list(timing.jitter_ns) == [2 * MS, 1 * MS]
    assert timing.summary()['jitter_max_ms'] == pytest.approx(2.0)


def test_the_whole_run_keeps_the_latest_values_only():
    timing = TimingStatistics(window=3)
    for jitter in (9, 1, 2, 3):
        timing.sampled(jitter * MS)
    assert list(timing.jitter_ns) == [1 * MS, 2 * MS, 3 * MS]
    assert timing.summary()['jitter_samples'] == 3


def test_the_summary_has_the_keys_the_bench_reads():
    summary = TimingStatistics().summary()
    assert set(summary) == SUMMARY_KEYS
    assert summary['jitter_samples'] == 0 and math.isnan(summary['latency_p99_ms'])
