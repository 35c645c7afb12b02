"""
What the rig driver does each sample and for each command, free of ROS.

Per sample (:meth:`DriverLoop.sample`, on the :class:`~.sampler.Sampler`'s deadlines):
read the potentiometer, count a failed read (the sample is then skipped), account for
the device's late acknowledgements of earlier commands, convert volts to metres with the
live calibration, then either step the calibration routine or let the
:class:`~.supervisor.FaultSupervisor` check the soft limits and the command timeout; then
stamp, encode and publish the measurement (the ROS side supplies those three), and end the
run after ``duration``.

Per command (:meth:`DriverLoop.command`, from the thread that receives them): refuse
(and count) it unless the driver is active and the command is within the safety envelope
(:class:`~.envelope.CommandEnvelope`: finite, within ``safety.u_*``, not stale; a
non-finite one latches a fault); and unless a fault is latched, the calibration runs or
the driver is stopping, apply it through the :class:`~.valve_output.ValveOutput` and
record its latency. Only an accepted command keeps the valve from the command timeout.

Active or not (``activate`` / ``deactivate``, the node's lifecycle): the loop samples and
supervises either way, but publishes measurements and applies commands only while active;
deactivating centres the valve. While a latched fault's centring is not acknowledged the
sample is a centring retry instead of a read (``supervisor.py``), and once the supervisor
has gone silent the sample does nothing at all.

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
from .calibration import CalibrationError
from .driver_settings import live_settings, make_envelope, validate_driver_parameters
from .envelope import INACTIVE, NON_FINITE
from .sampler import Sampler
from .supervisor import FaultSupervisor
from .timing import figures_ms, TimingStatistics
from .valve_output import ValveOutput

__all__ = ['DriverLoop', 'live_settings', 'make_driver_loop', 'validate_driver_parameters']
#: Shortest interval between two warnings of one kind of refused command, ns.
_REFUSAL_WARNING_NS = 1_000_000_000


def make_driver_loop(values, backend, *, log, stamp, encode, publish, apply_calibration=None,
                     on_done=None, stop=lambda: False, nominal_centre=5.0,
                     clock=time.monotonic_ns, sleep=time.sleep):
    """Build the :class:`DriverLoop` of the driver parameters ``values`` on an opened backend."""
    period = values['period']
    duration = values['duration']
    calibration, limits = live_settings(values)
    valve = ValveOutput(backend, values['valve.centre'], values['valve.u_min'],
                        values['valve.u_max'], nominal_centre=nominal_centre)
    supervisor = FaultSupervisor(
        valve, max_errors=values['io.max_consecutive_errors'],
        command_timeout_ns=int(values['command_timeout'] * 1e9), limits=limits, log=log,
        centre_retry_ns=int(round(values['safety.centre_retry_time'] * 1e9)))
    return DriverLoop(
        backend, valve, supervisor, Sampler(int(round(period * 1e9)), clock=clock, sleep=sleep),
        TimingStatistics(), period=period, calibration=calibration,
        total_steps=int(round(duration / period)) if duration > 0 else None, log=log,
        stamp=stamp, encode=encode, publish=publish, apply_calibration=apply_calibration,
        on_done=on_done, stop=stop, clock=clock,
        envelope=make_envelope(values, nominal_centre=nominal_centre))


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
        envelope: the :class:`~.envelope.CommandEnvelope` every command is checked against.
        ready: ``ready() -> bool``, checked while active before each sample is published
            (the node holds the first samples until its graph is matched).

    Attributes:
        k: samples published. done: the run is over. position: latest position, m.
        volts: latest potentiometer voltage, V. active: commands are applied.
        latest_stamp_ns: stamp of the latest published sample (None before the first).
        calibration_result, calibration_error: of the latest calibration ('' / None).

    """

    def __init__(self, backend, valve, supervisor, sampler, timing, *, period, calibration,
                 total_steps, log, stamp, encode, publish, apply_calibration=None,
                 on_done=None, stop=lambda: False, clock=time.monotonic_ns, envelope,
                 ready=lambda: True):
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
        self.envelope = envelope
        self.ready = ready
        self.active = False
        self.latest_stamp_ns = None
        self.k = 0
        self.done = False
        self.position = math.nan
        self.volts = math.nan
        self._warned = {}  # refusal kind -> clock of its latest warning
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
        if self.stop() and not self.supervisor.silent:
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
        if not supervisor.valve_centred:
            # No read: an answered one would feed the board's watchdog with the valve open.
            supervisor.retry_centring(t_ns)
            return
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
        self.position, self.volts = y, volts
        routine = self._routine
        if routine is not None:
            self._calibration_step(routine, t_ns * 1e-9, volts)
        else:
            supervisor.supervise(y, t_ns)
        if not (self.active and self.ready()):
            return  # sampled and supervised; published only while active
        stamp_ns = self._stamp()
        data = self._encode(stamp_ns, y, self.k)
        published = self._clock()  # the encode's end
        self.timing.sample_published(stamp_ns, t_ns, read, published)
        self.latest_stamp_ns = stamp_ns  # before the publish: its answer may come at once
        self._publish(data)
        self.k += 1
        if self.total_steps is not None and self.k >= self.total_steps:
            self.finish()

    def finish(self):
        """End the run: centre the valve and call ``on_done`` (once)."""
        if self.done:
            return
        self.done = True
        if not self.supervisor.silent:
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
        envelope = self.envelope
        with self.valve.lock:
            if not self.active:
                envelope.refuse(INACTIVE, voltage, 'valve command while the driver is inactive')
                return False
            refusal = envelope.check(voltage, stamp_ns, self.latest_stamp_ns)
            if refusal == NON_FINITE:
                supervisor.latch(f'refused {envelope.last_refusal[2]}', received_ns)
                return False
            if refusal is not None:
                self._warn_refusal(refusal, received_ns)
                return False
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

    def _warn_refusal(self, kind, now_ns):
        """Log a refused command, at most once a second per kind (a flood stays readable)."""
        last = self._warned.get(kind)
        if last is not None and now_ns - last < _REFUSAL_WARNING_NS:
            return
        self._warned[kind] = now_ns
        self.log.warning(f'{self.envelope.last_refusal[2]}: not applied '
                         f'({self.envelope.refused[kind]} {kind} so far)')

    # -- active / inactive ------------------------------------------------------------------
    def activate(self):
        """Apply commands and publish samples from now on; (success, message)."""
        with self.valve.lock:
            if self.supervisor.fault_reason:
                return False, (f'a fault is latched ({self.supervisor.fault_reason}): reset it '
                               'first')
            if self._routine is not None:
                return False, 'calibration is running'
            if self.done:
                return False, 'the run is over'
            self.supervisor.hold_centred()  # centred until the first accepted command
            self.supervisor.last_command_ns = None
            self.active = True
        return True, 'active: applying valve commands'

    def deactivate(self):
        """Stop applying commands and centre the valve (sampling goes on); (success, message)."""
        with self.valve.lock:
            self.active = False
            self.supervisor.hold_centred()
            if self.supervisor.silent:
                return True, 'inactive; the device is not being talked to (fault)'
            try:
                self.valve.centre_valve()
            except BackendError as exc:
                self.supervisor.latch(f'centring the valve on deactivation failed: {exc}',
                                      self._clock())
                return True, f'inactive, but centring failed: {exc}'
        return True, 'inactive: valve centred, commands refused, still sampling'

    # -- calibration ------------------------------------------------------------------------
    @property
    def calibrating(self):
        """Return True while the calibration routine drives the valve."""
        return self._routine is not None

    def start_calibration(self, routine):
        """Let ``routine`` drive the valve from the next sample on; (success, message)."""
        with self.valve.lock:
            if self.active:
                return False, 'refused while the driver is active (deactivate it first)'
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

    def cancel_calibration(self):
        """Stop the routine and centre the valve; return True when one was running."""
        with self.valve.lock:
            if self._routine is None:
                return False
            self._routine = None
            self.calibration_error = 'cancelled'
            self.supervisor.hold_centred()
            try:
                self.valve.centre_valve()
            except BackendError as exc:
                self.supervisor.latch(f'centring the valve on cancelled calibration failed: '
                                      f'{exc}', self._clock())
        self.log.info('calibration cancelled: valve centred')
        return True

    @property
    def calibration_phase(self):
        """Return the running routine's phase ('' when none runs)."""
        routine = self._routine
        return '' if routine is None else routine.phase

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
        elif not self.active:
            level, message = 'ok', 'inactive: valve centred, commands refused'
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
            'active': self.active, 'valve_centred': supervisor.valve_centred,
            'device_silent': supervisor.silent, 'centre_retries': supervisor.centre_retries,
            **self.envelope.figures(),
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
            **self.envelope.figures(),
            **self.timing.summary(),
        }
