"""
What the rig driver does each sample and for each command, free of ROS.

Per sample (:meth:`DriverLoop.sample`, on the :class:`~.sampler.Sampler`'s deadlines):
read the potentiometer, count a failed read (the sample is then skipped), account for
the device's late acknowledgements of earlier commands, convert volts to metres with the
live calibration, then either step the calibration routine or let the
:class:`~.supervisor.FaultSupervisor` check the soft limits and the command timeout; then
stamp, encode and publish the measurement (the ROS side supplies those three), and end the
run after ``duration``.

Per command (:meth:`DriverLoop.command`, from the thread that receives them): note it,
and unless a fault is latched, the calibration runs or the driver is stopping, apply it
through the :class:`~.valve_output.ValveOutput` and record its latency.

Calibration (:meth:`DriverLoop.start_calibration`): the routine of ``calibration.py`` drives
the valve instead of the controller until it is done; then the valve is centred, and the
result is handed to ``apply_calibration`` (the node makes it the live ``calibration.*``
parameters). A failed routine, or a result the node refuses, latches a fault.

Whatever fails in the sampling thread itself latches a fault and ends the run
(:meth:`DriverLoop.run`), unless the process is shutting down.
"""

import math
import time

from .backend import BackendError
from .calibration import CalibrationError, PositionCalibration
from .parameter_checks import device_problems, range_problems
from .sampler import Sampler
from .supervisor import FaultSupervisor
from .timing import figures_ms, TimingStatistics
from .valve_output import ValveOutput


def validate_driver_parameters(values):
    """Check a complete proposed set; return one message per problem (empty = ok)."""
    problems = range_problems(values)  # every value again: type, finite, range, choices
    if problems:
        return problems
    problems = device_problems(values)
    lo, centre, hi = values['valve.u_min'], values['valve.centre'], values['valve.u_max']
    if not lo < centre < hi:
        problems.append(f'valve limits need u_min < centre < u_max, got {lo:g} < {centre:g} '
                        f'< {hi:g} V')
    if not values['calibration.scale'] > 0.0:
        problems.append(f"calibration.scale = {values['calibration.scale']!r} m/V must be > 0 "
                        '(the sign goes in calibration.direction)')
    if values['calibration.direction'] not in (1, -1):
        problems.append(f"calibration.direction = {values['calibration.direction']!r} must be "
                        '+1 or -1')
    if not values['limits.position_min'] < values['limits.position_max']:
        problems.append('soft limits need position_min < position_max, got '
                        f"{values['limits.position_min']:g} >= "
                        f"{values['limits.position_max']:g} m")
    if not values['command_timeout'] > values['period']:
        problems.append(f"command_timeout {values['command_timeout']:g} s must exceed the "
                        f"period {values['period']:g} s")
    if not values['daqmx.ai_min'] < values['daqmx.ai_max']:
        problems.append('daqmx input range needs ai_min < ai_max, got '
                        f"{values['daqmx.ai_min']:g} >= {values['daqmx.ai_max']:g} V")
    return problems


def live_settings(values):
    """Return the settings that may change while running: (calibration, soft limits)."""
    calibration = PositionCalibration(offset=values['calibration.offset'],
                                      scale=values['calibration.scale'],
                                      direction=values['calibration.direction'])
    return calibration, (values['limits.position_min'], values['limits.position_max'])


def make_driver_loop(values, backend, *, log, stamp, encode, publish, apply_calibration=None,
                     on_done=None, stop=lambda: False, nominal_centre=5.0,
                     clock=time.monotonic_ns, sleep=time.sleep):
    """Build the :class:`DriverLoop` of the driver parameters ``values`` on an opened backend."""
    period = values['period']
    duration = values['duration']
    calibration, limits = live_settings(values)
    valve = ValveOutput(backend, values['valve.centre'], values['valve.u_min'],
                        values['valve.u_max'], nominal_centre=nominal_centre)
    supervisor = FaultSupervisor(valve, max_errors=values['io.max_consecutive_errors'],
                                 command_timeout_ns=int(values['command_timeout'] * 1e9),
                                 limits=limits, log=log)
    return DriverLoop(
        backend, valve, supervisor, Sampler(int(round(period * 1e9)), clock=clock, sleep=sleep),
        TimingStatistics(), period=period, calibration=calibration,
        total_steps=int(round(duration / period)) if duration > 0 else None, log=log,
        stamp=stamp, encode=encode, publish=publish, apply_calibration=apply_calibration,
        on_done=on_done, stop=stop, clock=clock)


class DriverLoop:
    """
    One driver run: the sample step, the command path and the calibration routine.

    Args:
        backend: the opened backend (reads; its late write acknowledgements).
        valve: the :class:`~.valve_output.ValveOutput` on that backend.
        supervisor: the :class:`~.supervisor.FaultSupervisor` of that valve (its
            ``on_latch`` is set here: a fault stops the calibration routine).
        sampler: the :class:`~.sampler.Sampler` whose deadlines :meth:`run` follows.
        timing: the :class:`~.timing.TimingStatistics` it records into.
        period: sampling period, s (for the diagnostics).
        calibration: the live :class:`~.calibration.PositionCalibration`.
        total_steps: samples in the run (None: until stopped).
        log: a logger with ``info``, ``warning`` and ``error``.
        stamp: ``stamp() -> int``, the measurement's stamp, ns.
        encode: ``encode(stamp_ns, position, sequence) -> payload``.
        publish: ``publish(payload)``.
        apply_calibration: ``apply_calibration(PositionCalibration) -> [refusal, ...]``
            (None: the result becomes :attr:`calibration` at once).
        on_done: called once when the run is over.
        stop: ``stop() -> bool``, True once the driver is stopping.
        clock: the steady clock, ns.

    Attributes:
        k: samples published. done: the run is over. position: latest position, m.
        calibration_result, calibration_error: of the latest calibration ('' / None).

    """

    def __init__(self, backend, valve, supervisor, sampler, timing, *, period, calibration,
                 total_steps, log, stamp, encode, publish, apply_calibration=None,
                 on_done=None, stop=lambda: False, clock=time.monotonic_ns):
        self.backend = backend
        self.valve = valve
        self.supervisor = supervisor
        self.sampler = sampler
        self.timing = timing
        self.period = period
        self.calibration = calibration
        self.total_steps = total_steps
        self.log = log
        self._stamp, self._encode, self._publish = stamp, encode, publish
        self._apply_calibration = apply_calibration
        self._on_done = on_done
        self.stop = stop
        self._clock = clock
        self.k = 0
        self.done = False
        self.position = math.nan
        self.calibration_result = None
        self.calibration_error = ''
        self._routine = None
        supervisor.on_latch = self._drop_routine

    # -- the sampling thread ----------------------------------------------------------------
    def run(self, wait_ready=None, shutting_down=None):
        """
        Sample until the run is over or ``stop()``; centre the valve when stopped.

        ``wait_ready()`` runs first (the node waits for its graph there);
        ``shutting_down()`` tells an exception caused by the process going down (not a
        fault) from any other, which latches a fault and ends the run.
        """
        shutting_down = shutting_down or self.stop
        try:
            if wait_ready is not None:
                wait_ready()
            self.sampler.run(self.sample, self.stop)
        except Exception as exc:  # noqa: B902 - anything unexpected: safe state, then say why
            if not shutting_down():
                self.supervisor.latch(f'sampling thread failed: {exc!r}')
                self.finish()
                return
        if self.stop():
            # Stopped by a shutdown (SIGINT/SIGTERM): centre now, from this thread, rather
            # than when the main thread gets to close the driver.
            try:
                self.valve.centre_valve()
            except BackendError:
                pass

    def sample(self, tick):
        """Take the sample of one :class:`~.sampler.Tick`; return True when the run is over."""
        self.timing.sampled(tick.jitter_ns)
        self._sample(tick.t_ns)
        return self.done

    def _sample(self, t_ns):
        supervisor = self.supervisor
        try:
            volts = self.backend.read_position_volts()
        except BackendError as exc:
            supervisor.read_failed(exc)
            return
        read = self._clock()
        supervisor.read_succeeded()
        supervisor.unconfirmed_writes(self.backend.take_write_error(),
                                      self.backend.writes_acknowledged)
        y = self.calibration.to_metres(volts)
        self.position = y
        routine = self._routine
        if routine is not None:
            self._calibration_step(routine, t_ns * 1e-9, volts)
        else:
            supervisor.supervise(y, t_ns)
        stamp_ns = self._stamp()
        data = self._encode(stamp_ns, y, self.k)
        published = self._clock()  # the encode's end
        self.timing.sample_published(stamp_ns, t_ns, read, published)
        self._publish(data)
        self.k += 1
        if self.total_steps is not None and self.k >= self.total_steps:
            self.finish()

    def finish(self):
        """End the run: centre the valve and call ``on_done`` (once)."""
        if self.done:
            return
        self.done = True
        try:
            self.valve.centre_valve()
        except BackendError:
            pass
        self.log.info(f'run complete: {self.k} samples, {self.sampler.overruns} overruns, '
                      f'{self.supervisor.command_timeouts} command timeouts')
        if self._on_done is not None:
            self._on_done()

    # -- the command path -------------------------------------------------------------------
    def command(self, voltage, stamp_ns, received_ns):
        """
        Apply ``voltage`` (V about the nominal centre), the answer to sample ``stamp_ns``.

        Returns True when it reached the valve.
        """
        supervisor = self.supervisor
        with self.valve.lock:
            supervisor.command_arrived(received_ns)
            if (supervisor.fault_reason or self._routine is not None or self.valve.closed
                    or self.done or self.stop()):
                return False
            try:
                self.valve.command(voltage)
                if self.backend.write_confirmed:  # else it counts once acknowledged
                    supervisor.write_succeeded()
            except BackendError as exc:
                supervisor.write_failed(exc)
                return False
            supervisor.command_applied()
        self.timing.command_written(stamp_ns, received_ns, self._clock)
        return True

    # -- calibration ------------------------------------------------------------------------
    @property
    def calibrating(self):
        """Return True while the calibration routine drives the valve."""
        return self._routine is not None

    def start_calibration(self, routine):
        """Let ``routine`` drive the valve from the next sample on; (success, message)."""
        with self.valve.lock:
            if self.supervisor.fault_reason:
                return False, f'refused during a fault: {self.supervisor.fault_reason}'
            if self._routine is not None:
                return False, 'calibration already running'
            self.calibration_result = None
            self.calibration_error = ''
            self._routine = routine
        message = 'calibration started: driving to the A-end, then to the B-end'
        self.log.info(message)
        return True, message

    def _drop_routine(self):
        self._routine = None

    def _calibration_step(self, routine, t, volts):
        supervisor = self.supervisor
        try:
            valve = routine.step(t, volts)
        except CalibrationError as exc:
            self.calibration_error = str(exc)
            supervisor.latch(f'calibration failed: {exc}')
            return
        try:
            self.valve.write(valve)
        except BackendError as exc:
            supervisor.write_failed(exc)
            return
        if not routine.done:
            return
        with self.valve.lock:
            self._routine = None
            supervisor.hold_centred()  # the controller's commands resume with the next one
            try:
                self.valve.centre_valve()  # acknowledged, unlike the routine's own writes
            except BackendError as exc:
                supervisor.write_failed(exc)
        result = routine.result
        cal = result.calibration
        if self._apply_calibration is not None:
            refusals = self._apply_calibration(cal)
        else:
            self.calibration, refusals = cal, []
        if not refusals:
            self.calibration_result = result
            self.log.info(
                f'calibrated in {result.duration:.1f} s: A-end {result.volts_a_end:.4f} V, '
                f'B-end {result.volts_b_end:.4f} V -> offset {cal.offset:.4f} V, scale '
                f'{cal.scale:.6g} m/V, direction {cal.direction:+d}')
        else:
            reasons = '; '.join(refusals)
            self.calibration_error = reasons
            supervisor.latch(f'calibration result refused: {reasons}')

    # -- figures ----------------------------------------------------------------------------
    def report(self):
        """
        (level 'ok' / 'warn' / 'error', message, figures) for the periodic diagnostics.

        The jitter and latency figures cover the time since the previous report.
        """
        jitter, latency = self.timing.take_window()
        supervisor = self.supervisor
        if supervisor.fault_reason:
            level, message = 'error', f'fault: {supervisor.fault_reason}'
        elif self._routine is not None:
            level, message = 'ok', 'calibrating'
        elif supervisor.stale:
            level, message = 'warn', 'no commands: valve centred'
        else:
            level, message = 'ok', 'running'
        figures = {
            'samples': self.k, 'period_ms': self.period * 1e3,
            **figures_ms('jitter', jitter), 'overruns': self.sampler.overruns,
            **figures_ms('latency', latency),
            'commands': supervisor.commands, 'command_timeouts': supervisor.command_timeouts,
            'io_errors': supervisor.comm_errors, 'faults': supervisor.faults,
            'fault_reason': supervisor.fault_reason, 'valve_volts': self.valve.volts,
            'position_m': self.position, 'calibrating': self._routine is not None,
        }
        return level, message, figures

    def stats(self):
        """Whole-run figures (milliseconds) for reports, ``stats_file`` and the bench."""
        supervisor = self.supervisor
        return {
            'samples': self.k, 'overruns': self.sampler.overruns,
            'overrun_spans': [list(span) for span in self.sampler.overrun_spans],
            'commands': supervisor.commands,
            'command_timeouts': supervisor.command_timeouts,
            'io_errors': supervisor.comm_errors,
            'faults': supervisor.faults, 'fault_reason': supervisor.fault_reason,
            **self.timing.summary(),
        }
