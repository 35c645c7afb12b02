"""The driver's loop without ROS: samples, commands, calibration, figures; fake backend and clock.

Each test builds the loop from the driver's parameters (schema defaults plus overrides) on
a :class:`FakeBackend`, with lists standing in for the publisher, and a fake clock whose
sleep only moves time, so a 50-sample run takes no wall time at all.
"""

import math

import pytest

from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_sim.hardware.calibration import CalibrationError, CalibrationResult
from pneumatic_servo_sim.hardware.calibration import PositionCalibration
from pneumatic_servo_sim.hardware.driver_loop import make_driver_loop, validate_driver_parameters
from pneumatic_servo_sim.hardware.sampler import Tick

from .fake_io import FakeBackend, FakeClock, MS, RecordingLog

#: The keys of the node's diagnostics (bench/bench_rt.py and tools read them).
DIAGNOSTIC_KEYS = [
    'samples', 'period_ms', 'jitter_p50_ms', 'jitter_p99_ms', 'jitter_max_ms', 'overruns',
    'latency_p50_ms', 'latency_p99_ms', 'latency_max_ms', 'commands', 'command_timeouts',
    'io_errors', 'faults', 'fault_reason', 'valve_volts', 'position_m', 'calibrating',
    'active', 'valve_centred', 'device_silent', 'centre_retries', 'refused_non_finite',
    'refused_out_of_envelope', 'refused_stale', 'refused_future_stamp', 'refused_inactive']
#: The keys of the driver's stats before the timing summary.
STATS_COUNTERS = ['samples', 'overruns', 'overrun_spans', 'commands', 'command_timeouts',
                  'io_errors', 'faults', 'fault_reason']


class Run:
    """A loop on a fake backend; ``published``: (stamp_ns, position, sequence) per sample."""

    def __init__(self, volts=5.0, refuse_calibration=(), active=True, **params):
        self.values = dict(defaults(DRIVER_PARAMETERS), **{
            'calibration.scale': 0.05, 'calibration.offset': 0.0, 'valve.u_min': 3.0,
            'valve.u_max': 7.0, 'command_timeout': 0.05})
        self.values.update(params)
        assert validate_driver_parameters(self.values) == []
        self.clock = FakeClock()
        self.backend = FakeBackend(centre=self.values['valve.centre'], volts=volts,
                                   clock=self.clock, read_ns=200_000)
        self.published, self.done_calls, self.applied = [], [], []
        self.refuse_calibration = list(refuse_calibration)
        self.stopping = False
        self.log = RecordingLog()
        self.loop = make_driver_loop(
            self.values, self.backend, log=self.log, stamp=self.clock,
            encode=lambda stamp, position, sequence: (stamp, position, sequence),
            publish=self.published.append, apply_calibration=self._apply,
            on_done=lambda: self.done_calls.append(True), stop=lambda: self.stopping,
            clock=self.clock, sleep=self.clock.sleep)
        if active:
            assert self.loop.activate()[0]

    def _apply(self, calibration):
        self.applied.append(calibration)
        return self.refuse_calibration

    def sample(self, advance=10 * MS):
        """Take one sample ``advance`` ns after the clock's now."""
        self.clock.advance(advance)
        return self.loop.sample(Tick(self.clock(), None, 0))

    def command(self, voltage):
        """Send a command answering the latest measurement, received now."""
        stamp = self.published[-1][0] if self.published else 0
        return self.loop.command(voltage, stamp, self.clock())


def test_a_run_publishes_calibrated_samples_and_ends_centred_after_its_duration():
    run = Run(volts=4.0, duration=0.05, **{'calibration.offset': 1.0})
    run.loop.run()
    assert [p[2] for p in run.published] == [0, 1, 2, 3, 4]
    assert all(p[1] == pytest.approx(0.05 * (4.0 - 1.0)) for p in run.published)
    stamps = [p[0] for p in run.published]
    assert [b - a for a, b in zip(stamps, stamps[1:])] == [10 * MS] * 4
    assert run.loop.done and run.done_calls == [True] and run.backend.valve == 5.0
    assert run.log.said('info', 'run complete: 5 samples, 0 overruns')


def test_a_command_is_applied_about_the_rig_null_and_its_latency_recorded():
    run = Run(**{'valve.centre': 5.2})
    run.sample()
    run.clock.advance(1 * MS)
    assert run.command(5.5)
    assert run.backend.valve == pytest.approx(5.7)
    latency, = run.loop.timing.latency_ns
    assert latency == 1 * MS + 200_000  # the read's 0.2 ms, then 1 ms until the command
    assert not run.loop.supervisor.stale


def test_a_failed_read_skips_the_sample_and_three_in_a_row_latch():
    run = Run()
    run.sample()
    run.command(5.5)
    run.backend.read_error = 'no reply'
    run.sample()
    assert len(run.published) == 1 and run.loop.k == 1
    assert not run.loop.supervisor.fault_reason and run.loop.supervisor.comm_errors == 1
    run.sample()
    run.sample()
    assert run.loop.supervisor.fault_reason == '3 I/O errors in a row, last: no reply'
    assert run.backend.valve == 5.0


def test_commands_are_ignored_while_a_fault_is_latched_and_after_a_reset_they_resume():
    run = Run(volts=9.0)  # 0.45 m: beyond the soft limit
    run.sample()
    run.command(5.5)
    assert 'soft limits' in run.loop.supervisor.fault_reason
    assert not run.command(5.5) and run.backend.valve == 5.0
    run.backend.volts = 4.0
    run.sample()
    assert run.loop.supervisor.reset(run.loop.position)[0]
    assert run.command(5.3) and run.backend.valve == pytest.approx(5.3)


def test_no_command_for_the_timeout_centres_the_valve_but_is_no_fault():
    run = Run(volts=4.0)
    run.sample()
    run.command(5.6)
    for _ in range(6):  # 60 ms without a command (timeout 50 ms)
        run.sample()
    assert run.backend.valve == 5.0 and run.loop.supervisor.command_timeouts == 1
    assert not run.loop.supervisor.fault_reason
    assert run.command(4.5) and run.backend.valve == pytest.approx(4.5)


def test_an_exception_in_the_sampling_thread_latches_ends_the_run_and_centres():
    run = Run()

    def broken():
        raise RuntimeError('ADC driver bug')
    run.backend.read_position_volts = broken
    run.loop.run()
    assert "sampling thread failed: RuntimeError('ADC driver bug')" in \
        run.loop.supervisor.fault_reason
    assert run.loop.done and run.backend.valve == 5.0 and run.done_calls == [True]


def test_an_exception_while_shutting_down_is_no_fault_and_a_stop_centres_the_valve():
    run = Run()
    run.sample()
    run.command(6.0)

    def broken():
        run.stopping = True
        raise RuntimeError('context closed')
    run.backend.read_position_volts = broken
    run.loop.run()
    assert not run.loop.supervisor.fault_reason and not run.loop.done
    assert run.backend.valve == 5.0


def test_commands_are_ignored_once_the_driver_stops_or_the_valve_closed():
    run = Run()
    run.sample()
    run.stopping = True
    assert not run.command(6.0)
    run.stopping = False
    run.loop.valve.close()
    assert not run.command(6.0) and run.backend.closed
    assert run.loop.supervisor.commands == 2  # counted all the same


class StubRoutine:
    """Drives the valve to 5.3 V for ``steps`` samples, then is done (or fails)."""

    def __init__(self, steps=3, fail=None):
        self.steps, self.fail, self.calls = steps, fail, []
        self.done = False
        self.phase = 'to_a_end'
        self.result = CalibrationResult(volts_a_end=1.0, volts_b_end=9.0, duration=1.5,
                                        calibration=PositionCalibration(1.0, 0.05625, 1))

    def step(self, t, volts):
        self.calls.append((t, volts))
        if self.fail and len(self.calls) == self.fail:
            raise CalibrationError('the A-end was not reached within 10 s')
        self.done = len(self.calls) >= self.steps
        return 5.0 if self.done else 5.3


def test_calibration_drives_the_valve_then_centres_it_and_applies_the_result():
    run = Run()
    routine = StubRoutine()
    ok, message = run.loop.start_calibration(routine)
    assert not ok and 'while the driver is active' in message
    run.loop.deactivate()
    assert run.loop.start_calibration(routine)[0]
    assert run.loop.start_calibration(StubRoutine()) == (False, 'calibration already running')
    run.sample()
    assert run.backend.valve == pytest.approx(5.3) and run.loop.calibrating
    assert not run.command(6.0)  # the routine drives, the controller waits
    run.sample()
    run.sample()
    assert not run.loop.calibrating and run.backend.valve == 5.0
    assert run.applied == [routine.result.calibration]
    assert run.loop.calibration_result is routine.result and run.loop.supervisor.stale
    assert run.loop.activate()[0]
    run.sample()
    assert run.command(5.2)


def test_a_cancelled_calibration_centres_the_valve():
    run = Run(active=False)
    run.loop.start_calibration(StubRoutine(steps=5))
    run.sample()
    assert run.backend.valve == pytest.approx(5.3) and run.loop.calibration_phase
    assert run.loop.cancel_calibration()
    assert run.backend.valve == 5.0 and not run.loop.calibrating
    assert run.loop.calibration_error == 'cancelled' and not run.loop.supervisor.fault_reason
    assert not run.loop.cancel_calibration()  # none running any more


def test_a_failed_or_refused_calibration_latches_a_fault():
    run = Run(active=False)
    run.loop.start_calibration(StubRoutine(fail=2))
    run.sample()
    run.sample()
    assert run.loop.supervisor.fault_reason.startswith('calibration failed: the A-end')
    assert run.loop.calibration_error and not run.loop.calibrating
    ok, message = run.loop.start_calibration(StubRoutine())
    assert not ok and message.startswith('refused during a fault')
    run = Run(refuse_calibration=['calibration.scale out of range'], active=False)
    run.loop.start_calibration(StubRoutine(steps=1))
    run.sample()
    assert run.loop.supervisor.fault_reason == ('calibration result refused: '
                                                'calibration.scale out of range')


def test_without_a_node_the_calibration_result_becomes_the_live_calibration():
    run = Run(volts=5.0, active=False)
    run.loop._apply_calibration = None
    routine = StubRoutine(steps=1)
    run.loop.start_calibration(routine)
    run.sample()
    run.loop.activate()
    run.sample()
    assert run.loop.calibration == routine.result.calibration
    assert run.published[-1][1] == pytest.approx(0.05625 * (5.0 - 1.0))


def test_the_report_says_what_state_the_driver_is_in_with_its_figures():
    run = Run(volts=4.0)
    run.sample()
    level, message, figures = run.loop.report()
    assert (level, message) == ('warn', 'no commands: valve centred')
    assert list(figures) == DIAGNOSTIC_KEYS
    assert figures['samples'] == 1 and figures['period_ms'] == pytest.approx(10.0)
    run.command(5.5)
    assert run.loop.report()[:2] == ('ok', 'running')
    run.loop.supervisor.latch('test')
    level, message, figures = run.loop.report()
    assert (level, message) == ('error', 'fault: test') and figures['faults'] == 1
    assert math.isnan(figures['latency_p99_ms'])  # the window restarted after each report


def test_the_stats_hold_the_counters_then_the_timing_summary():
    run = Run(duration=0.03)
    run.loop.run()
    stats = run.loop.stats()
    assert list(stats)[:len(STATS_COUNTERS)] == STATS_COUNTERS
    assert stats['samples'] == 3 and stats['overrun_spans'] == []
    assert stats['read_p50_ms'] == pytest.approx(0.2)


@pytest.mark.parametrize('voltage, kind', [
    (10.0, 'out_of_envelope'), (1e308, 'out_of_envelope'), (2.9, 'out_of_envelope'),
    (math.inf, 'non_finite'), (-math.inf, 'non_finite'), (math.nan, 'non_finite')])
def test_a_command_outside_the_envelope_is_refused_and_counted(voltage, kind):
    run = Run()
    run.sample()
    assert run.command(5.5) and run.backend.valve == pytest.approx(5.5)
    assert not run.command(voltage)
    assert run.loop.envelope.refused[kind] == 1
    assert run.backend.writes[-1] != voltage
    if kind == 'non_finite':  # a broken commander: a fault, the valve centred
        assert 'not a finite number' in run.loop.supervisor.fault_reason
        assert run.backend.valve == 5.0
    else:  # refused, not clipped: the valve keeps the last valid command ...
        assert not run.loop.supervisor.fault_reason and run.backend.valve == pytest.approx(5.5)
        for _ in range(6):  # ... until the command timeout, which refusals do not feed
            run.sample()
            run.command(voltage)
        assert run.backend.valve == 5.0 and run.loop.supervisor.command_timeouts == 1


def test_stale_and_future_stamps_are_refused():
    run = Run(**{'safety.max_command_age': 0.03})
    for _ in range(5):
        run.sample()
    stamps = [p[0] for p in run.published]
    assert run.loop.command(5.5, stamps[-4], run.clock()) is False  # 30 ms + 10 ms old
    assert run.loop.envelope.refused['stale'] == 1
    assert run.loop.command(5.5, stamps[-1] + 1, run.clock()) is False
    assert run.loop.envelope.refused['future_stamp'] == 1
    assert run.loop.command(5.5, stamps[-3], run.clock())  # 20 ms old: applied
    assert run.log.said('warning', 'not applied (1 stale so far)')


def test_commands_are_refused_while_inactive_and_deactivating_centres():
    run = Run()
    run.sample()
    assert run.command(5.6)
    run.loop.deactivate()
    assert run.backend.valve == 5.0
    n = len(run.published)
    run.sample()
    assert len(run.published) == n  # sampled and supervised, not published
    assert not run.command(5.6) and run.loop.envelope.refused['inactive'] == 1
    assert run.backend.valve == 5.0
    assert run.loop.report()[1].startswith('inactive')


def test_a_fault_whose_centring_fails_retries_it_without_reads_then_goes_silent():
    run = Run(**{'safety.centre_retry_time': 0.05})
    run.sample()
    run.command(6.0)
    run.backend.write_error = 'link down'
    run.loop.supervisor.latch('test fault', run.clock())
    assert not run.loop.supervisor.valve_centred and 'retrying' in run.loop.supervisor.fault_reason
    reads = run.backend.reads
    for _ in range(3):
        run.sample()
    assert run.backend.reads == reads  # no read while the valve is not confirmed centred
    assert run.loop.supervisor.centre_retries == 3 and not run.loop.supervisor.silent
    run.backend.write_error = None  # the link is back: the next retry centres
    run.sample()
    assert run.loop.supervisor.valve_centred and run.backend.valve == 5.0
    assert 'centred on retry 4' in run.loop.supervisor.fault_reason
    run.sample()
    assert run.backend.reads == reads + 1  # sampling again, the fault still latched


def test_past_the_retry_bound_the_driver_stops_all_traffic():
    run = Run(**{'safety.centre_retry_time': 0.05})
    run.sample()
    run.command(6.0)
    run.backend.write_error = 'link down'
    run.loop.supervisor.latch('test fault', run.clock())
    for _ in range(6):
        run.sample()
    supervisor = run.loop.supervisor
    assert supervisor.silent and 'all traffic to the device stopped' in supervisor.fault_reason
    assert run.log.said('error', 'could not centre the valve')
    retries, reads = supervisor.centre_retries, run.backend.reads
    run.backend.write_error = None
    for _ in range(5):
        run.sample()
    assert (supervisor.centre_retries, run.backend.reads) == (retries, reads)  # silent
    assert not run.command(5.5) and run.backend.writes[-1] == 6.0  # nothing written
    run.loop.deactivate()
    ok, message = supervisor.reset(run.loop.position)
    assert not ok and 'valve centred' in message and run.backend.valve == 5.0
    run.sample()
    assert supervisor.reset(run.loop.position)[0] and not supervisor.silent
