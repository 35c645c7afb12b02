"""Rig driver node: the plant side of the loop on the real Festo rig (drop-in for the simulator).

It has the simulator's topic interface, so the controller, the reference generator and the
evaluator cannot tell the two apart: it publishes ``measurement`` (Measurement) and applies
the ``valve_command`` (ValveCommand) it receives; swapping simulation for hardware is
starting ``rig_driver`` instead of ``plant_simulator``. The I/O goes through a backend
chosen by the read-only ``backend`` parameter (``hardware/backend.py``): ``iio`` (Linux IIO
ADC/DAC through sysfs), ``serial`` (the microcontroller I/O board of
``docs/serial_protocol.md``; ``hil_emulator`` plays that board with the simulator behind it)
or ``nidaqmx`` (an NI-DAQmx device, ``hardware/daqmx.py``; optional, needs NI's package and
driver).

Timing (real time only; ``use_sim_time`` stays false): a dedicated thread samples every
``period`` on the steady clock, sleeping until absolute deadlines (``time.monotonic_ns``).
Each sample is read, converted to metres (``calibration.*``), checked against the soft
limits and published stamped with the ROS clock. A command is written to the valve as soon
as it arrives (in the subscription callback), clipped to ``[valve.u_min, valve.u_max]``, as
``valve.centre + (voltage - 5 V)``: the controller's command is relative to the nominal
5 V centre and ``valve.centre`` is the rig's measured null. The serial backend does not
wait for the board's acknowledgement of a command: it is checked before the next request
(the next sample's read), and a missing or refused one counts as an I/O error then; valve
centring always waits for its acknowledgement. Measured and published on
``diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics.period``:

- period jitter, |t_k - t_(k-1) - period|, where t_k is the instant the sample is requested;
- overruns: deadlines missed entirely (the loop woke or finished more than a period late;
  those samples are skipped, never sent late);
- latency: from t_k to the end of writing the command stamped with sample k's stamp; the
  whole-run statistics (``stats``, ``stats_file``) split it into read (t_k to the board's
  reply), publish (conversion and encoding), away (measurement published to the command
  received: the reference generator's and the controller's hops and the controller's step)
  and write (command received to the command frame written to the device).

The driver is a plain node: ``pneumatic_servo_bringup.rig`` composes it with the controller,
reference generator and evaluator on one executor in one process (the recommended way on a
rig: the loop's two hops are then in-process), and ``main`` runs it as its own process.

With ``start.subscribers`` > 0 the first sample waits until the graph is matched (as the
simulator's lockstep start does), so that a run's first samples are not lost to discovery.

Safety: the valve goes to its centre and stays there

- while no command has arrived for ``command_timeout`` (released by the next command);
- on a latched fault: position outside ``[limits.position_min, limits.position_max]``,
  ``io.max_consecutive_errors`` I/O failures in a row (reads and valve writes counted
  apart, so a board that answers reads but refuses writes latches too), a failed
  calibration, or an exception in the sampling thread. Only ``~/reset_fault`` clears it
  (refused while the position is still outside the soft limits). When centring the valve
  fails as well, the fault's reason says so;
- at shutdown, SIGINT/SIGTERM included (the sampling thread centres it as it stops, and
  ``close`` again); the serial board's own watchdog covers a host that dies without
  running either (SIGKILL, power, cable).

Calibration: ``~/calibrate`` (std_srvs/Trigger) starts the routine of
``hardware/calibration.py`` in the sampling thread (controller commands are ignored while it
runs; it is refused during a fault). When it succeeds its result is applied to the live
``calibration.*`` parameters; when it fails a fault latches.

Topics (relative names): publishes ``measurement``, ``diagnostics``; subscribes
``valve_command``. Services: ``~/reset_fault``, ``~/calibrate`` (std_srvs/Trigger).
"""

import collections
import json
import math
import os
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pneumatic_servo_msgs.msg import Measurement, ValveCommand
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_srvs.srv import Trigger

from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.schema.driver import BACKENDS, DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.factory import make_backend
from pneumatic_servo_sim.hardware.calibration import (CalibrationError, CalibrationRoutine,
                                                      PositionCalibration)


DRIVER_DEFAULTS = defaults(DRIVER_PARAMETERS)
_STATS_WINDOW = 100_000  # samples kept for the whole-run figures (16 min at 10 ms)


def validate_driver_parameters(values):
    """Cross-parameter checks of a proposed set; one message per problem (empty = ok)."""
    problems = []
    if values['backend'] not in BACKENDS:
        problems.append(f"backend {values['backend']!r} is not one of " + ', '.join(BACKENDS))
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
        problems.append(f"soft limits need position_min < position_max, got "
                        f"{values['limits.position_min']:g} >= "
                        f"{values['limits.position_max']:g} m")
    if not values['command_timeout'] > values['period']:
        problems.append(f"command_timeout {values['command_timeout']:g} s must exceed the "
                        f"period {values['period']:g} s")
    if not values['daqmx.ai_min'] < values['daqmx.ai_max']:
        problems.append(f"daqmx input range needs ai_min < ai_max, got "
                        f"{values['daqmx.ai_min']:g} >= {values['daqmx.ai_max']:g} V")
    for name in ('iio.adc_gain', 'iio.dac_gain'):
        if values[name] == 0.0:
            problems.append(f'{name} must be non-zero')
    return problems


def percentile(values, q):
    """The q-th percentile (0-100) of a sequence, nearest rank; NaN when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[rank - 1]


class RigDriver(Node):
    """Plant side on the real rig: samples the potentiometer, applies valve commands."""

    def __init__(self, **kwargs):
        super().__init__('rig_driver', **kwargs)
        self._calibration = None
        self._params = DeclaredParameters(self, DRIVER_PARAMETERS,
                                          validate=validate_driver_parameters,
                                          on_applied=self._apply)
        values = self._params.values
        self.period = values['period']
        self.period_ns = int(round(self.period * 1e9))
        duration = values['duration']
        self.total_steps = int(round(duration / self.period)) if duration > 0 else None
        self.centre = values['valve.centre']
        self.u_min, self.u_max = values['valve.u_min'], values['valve.u_max']
        self.command_timeout_ns = int(values['command_timeout'] * 1e9)
        self.max_errors = values['io.max_consecutive_errors']
        self.done_future = Future() if values['exit_when_done'] else None
        self.done = False
        # Counters and state shared by the sampling thread and the executor's callbacks.
        self.k = 0
        self.overruns = 0
        # (previous deadline, woke up, deadlines missed) of the latest overruns, times on
        # time.monotonic in s: a bench holds them against an independent probe, to tell a
        # stalled host from a slow loop.
        self.overrun_spans = collections.deque(maxlen=100)
        self.command_timeouts = 0
        self.commands = 0
        self.comm_errors = 0
        self.faults = 0
        self.fault_reason = ''
        self.valve_volts = self.centre
        self.position = math.nan
        self.calibration_result = None
        self.calibration_error = ''
        self._consecutive_errors = 0  # failed reads in a row
        # Failed valve writes in a row, counted apart from the reads: a board that answers
        # every read but refuses every write must still latch a fault.
        self._consecutive_write_errors = 0
        self._acknowledged = 0  # backend.writes_acknowledged when last looked at
        self._stale = True
        self._last_command_ns = None
        self._routine = None
        self._sample_times = collections.OrderedDict()  # stamp_ns -> (t_k, published) ns
        self._win_jitter, self._win_latency = [], []
        self.jitter_ns = collections.deque(maxlen=_STATS_WINDOW)
        self.latency_ns = collections.deque(maxlen=_STATS_WINDOW)
        self.write_ns = collections.deque(maxlen=_STATS_WINDOW)  # command arrival -> written
        # The latency's parts: t_k -> board's reply to R (read), reply -> measurement
        # published (publish), published -> command for it received (away: the hops to the
        # reference generator and controller, the controller's step and the hop back).
        self.read_ns = collections.deque(maxlen=_STATS_WINDOW)
        self.publish_ns = collections.deque(maxlen=_STATS_WINDOW)
        self.away_ns = collections.deque(maxlen=_STATS_WINDOW)
        self._valve_lock = threading.RLock()
        self._stop = threading.Event()
        self._closed = False
        self._values = values
        self._meas_codec = get_codec(Measurement)
        self._cmd_codec = get_codec(ValveCommand)
        self.backend = make_backend(values)
        self.backend.open()
        try:
            self._write_valve(self.centre)
            self._meas_pub = self.create_publisher(Measurement, 'measurement', loop_qos())
            self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
            self._cmd_sub = self.create_subscription(ValveCommand, 'valve_command',
                                                     self._on_command, loop_qos(), raw=True)
            self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
            self.create_service(Trigger, '~/calibrate', self._on_calibrate)
            self.create_timer(values['diagnostics.period'], self._publish_diagnostics,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            # A signal handler shuts the context down (run_node): stop sampling and ignore
            # commands from then on. Only flags here: the handler may have interrupted this
            # very thread inside a device transaction, so no I/O may be done from it.
            self.context.on_shutdown(self._stop.set)
            self._thread = threading.Thread(target=self._run, name='rig_driver_sampling',
                                            daemon=True)
            self._thread.start()
        except Exception:
            self._shutdown_backend()
            raise
        self.get_logger().info(
            f'{self.backend.describe()}; period {self.period:g} s, valve '
            f'[{self.u_min:g}, {self.u_max:g}] V centre {self.centre:g} V, soft limits '
            f"[{values['limits.position_min']:g}, {values['limits.position_max']:g}] m")

    # -- parameters -------------------------------------------------------------------------
    def _apply(self, values):
        """Swap in the live calibration and soft limits (read once per sample)."""
        self._calibration = PositionCalibration(
            offset=values['calibration.offset'], scale=values['calibration.scale'],
            direction=values['calibration.direction'])
        self._limits = (values['limits.position_min'], values['limits.position_max'])

    # -- valve ------------------------------------------------------------------------------
    def _write_valve(self, volts):
        """Write a valve voltage (clipped to the limits); caller holds no lock or the RLock."""
        volts = min(max(volts, self.u_min), self.u_max)
        with self._valve_lock:
            self.valve_volts = self.backend.write_valve_volts(volts)

    def _centre_valve(self):
        with self._valve_lock:
            self.valve_volts = self.backend.safe()

    def latch_fault(self, reason):
        """Centre the valve and latch a fault (kept until ~/reset_fault)."""
        with self._valve_lock:
            if self.fault_reason:
                return
            self.fault_reason = reason
            self.faults += 1
            self._routine = None
            try:
                self._centre_valve()
            except BackendError as exc:
                reason += f' (and centring the valve failed: {exc})'
                self.fault_reason = reason  # diagnostics must say the valve may not be centred
        self.get_logger().error(f'fault latched, valve to centre: {reason}')

    def _io_error(self, exc):
        self.comm_errors += 1
        self._consecutive_errors += 1
        if self._consecutive_errors >= self.max_errors:
            self.latch_fault(f'{self._consecutive_errors} I/O errors in a row, last: {exc}')

    def _write_error(self, exc):
        self.comm_errors += 1
        self._consecutive_write_errors += 1
        if self._consecutive_write_errors >= self.max_errors:
            self.latch_fault(f'{self._consecutive_write_errors} I/O errors in a row writing '
                             f'the valve, last: {exc}')

    # -- commands ---------------------------------------------------------------------------
    def _on_command(self, raw):
        received = time.monotonic_ns()
        msg = self._cmd_codec.decode(raw)
        with self._valve_lock:
            self._last_command_ns = received
            self.commands += 1
            if (self.fault_reason or self._routine is not None or self._closed or self.done
                    or self._stop.is_set()):
                return
            try:
                self._write_valve(self.centre + (msg.voltage - ValveCommand.CENTRE))
                if self.backend.write_confirmed:  # else it counts once acknowledged
                    self._consecutive_write_errors = 0
            except BackendError as exc:
                self._write_error(exc)
                return
            self._stale = False
        times = self._sample_times.get(msg.stamp_ns)
        if times is not None:
            written = time.monotonic_ns()
            sampled, published = times
            self._win_latency.append(written - sampled)
            self.latency_ns.append(written - sampled)
            self.write_ns.append(written - received)
            self.away_ns.append(received - published)

    # -- sampling thread --------------------------------------------------------------------
    def _run(self):
        priority = self._values['realtime.priority']
        if priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            except (OSError, AttributeError) as exc:
                self.get_logger().warning(f'SCHED_FIFO {priority} refused ({exc}); sampling '
                                          'with normal scheduling')
        try:
            self._sample_loop()
        except Exception as exc:  # anything unexpected: safe state first, then say why
            if self._stop.is_set() or not self.context.ok():
                pass  # shutting down: publishing on a closed context fails, as it should
            else:
                self.latch_fault(f'sampling thread failed: {exc!r}')
                self._finish()
                return
        if self._stop.is_set():
            # Stopped by a shutdown (SIGINT/SIGTERM): centre now, from this thread, rather
            # than when the main thread gets to close().
            try:
                with self._valve_lock:
                    self._centre_valve()
            except BackendError:
                pass

    def _wait_for_graph(self):
        """Hold the first sample until the graph is connected (``start.*``)."""
        wanted = self._values['start.subscribers']
        if wanted <= 0:
            return
        deadline = time.monotonic() + self._values['start.timeout']
        while not self._stop.is_set():
            # Matched endpoints, not graph entries: a node listed in the graph may not yet
            # receive what is published to it.
            if (self._meas_pub.get_subscription_count() >= wanted
                    and self._cmd_sub.get_publisher_count() >= 1):
                return
            if time.monotonic() > deadline:
                self.get_logger().warning('starting without the full graph connected')
                return
            time.sleep(0.01)

    def _sample_loop(self):
        self._wait_for_graph()
        period = self.period_ns
        deadline = time.monotonic_ns()
        previous = None
        while not self._stop.is_set():
            now = time.monotonic_ns()
            if now < deadline:
                time.sleep((deadline - now) * 1e-9)
                now = time.monotonic_ns()
            late = now - deadline
            if late >= period:  # whole periods lost: skip them, never send samples late
                missed = late // period
                self.overruns += missed
                # From the previous deadline: whatever delayed this one happened since then.
                self.overrun_spans.append(((deadline - period) * 1e-9, now * 1e-9, missed))
                deadline += missed * period
                previous = None  # the period across a skip is not a sampling period
            if previous is not None:
                jitter = abs(now - previous - period)
                self._win_jitter.append(jitter)
                self.jitter_ns.append(jitter)
            previous = now
            self._sample(now)
            if self.done:
                return
            deadline += period

    def _sample(self, t_ns):
        try:
            volts = self.backend.read_position_volts()
        except BackendError as exc:
            self._io_error(exc)
            return
        read = time.monotonic_ns()
        self._consecutive_errors = 0
        write_error = self.backend.take_write_error()  # of a pipelined command write
        if write_error is not None:
            self._write_error(write_error)
        elif self.backend.writes_acknowledged != self._acknowledged:
            self._acknowledged = self.backend.writes_acknowledged
            self._consecutive_write_errors = 0
        calibration = self._calibration
        y = calibration.to_metres(volts)
        self.position = y
        routine = self._routine
        if routine is not None:
            self._calibration_step(routine, t_ns * 1e-9, volts)
        elif not self.fault_reason:
            lo, hi = self._limits
            if not (math.isfinite(y) and lo <= y <= hi):
                self.latch_fault(f'position {y:.4f} m outside the soft limits [{lo:g}, {hi:g}] m')
            else:
                self._check_command_timeout(t_ns)
        stamp_ns = self.get_clock().now().nanoseconds
        data = self._meas_codec.encode(stamp_ns, position=y, sequence=self.k)
        # Entered before publishing: in one process the command may come back before
        # publish() returns. The publish instant is taken as the encode's end.
        published = time.monotonic_ns()
        self._sample_times[stamp_ns] = (t_ns, published)
        while len(self._sample_times) > 64:
            self._sample_times.popitem(last=False)
        self._meas_pub.publish(data)
        self.read_ns.append(read - t_ns)
        self.publish_ns.append(published - read)
        self.k += 1
        if self.total_steps is not None and self.k >= self.total_steps:
            self._finish()

    def _check_command_timeout(self, t_ns):
        with self._valve_lock:
            last = self._last_command_ns
            if self._stale or (last is not None and t_ns - last <= self.command_timeout_ns):
                return
            if last is None:
                return
            self._stale = True
            self.command_timeouts += 1
            try:
                self._centre_valve()
            except BackendError as exc:
                self._write_error(exc)
        self.get_logger().warning(
            f'no valve command for {self.command_timeout_ns * 1e-9:g} s: valve to its centre '
            'until commands come again')

    def _calibration_step(self, routine, t, volts):
        try:
            valve = routine.step(t, volts)
        except CalibrationError as exc:
            self.calibration_error = str(exc)
            self.latch_fault(f'calibration failed: {exc}')
            return
        try:
            self._write_valve(valve)
        except BackendError as exc:
            self._write_error(exc)
            return
        if routine.done:
            with self._valve_lock:
                self._routine = None
                self._stale = True  # the controller's commands resume with the next one
                try:
                    self._centre_valve()  # acknowledged, unlike the routine's own writes
                except BackendError as exc:
                    self._write_error(exc)
            result = routine.result
            cal = result.calibration
            outcome = self.set_parameters([
                Parameter('calibration.offset', value=float(cal.offset)),
                Parameter('calibration.scale', value=float(cal.scale)),
                Parameter('calibration.direction', value=int(cal.direction))])
            if all(r.successful for r in outcome):
                self.calibration_result = result
                self.get_logger().info(
                    f'calibrated in {result.duration:.1f} s: A-end {result.volts_a_end:.4f} V, '
                    f'B-end {result.volts_b_end:.4f} V -> offset {cal.offset:.4f} V, scale '
                    f'{cal.scale:.6g} m/V, direction {cal.direction:+d}')
            else:
                reasons = '; '.join(r.reason for r in outcome if not r.successful)
                self.calibration_error = reasons
                self.latch_fault(f'calibration result refused: {reasons}')

    def _finish(self):
        if self.done:
            return
        self.done = True
        try:
            with self._valve_lock:
                self._centre_valve()
        except BackendError:
            pass
        self.get_logger().info(f'run complete: {self.k} samples, {self.overruns} overruns, '
                               f'{self.command_timeouts} command timeouts')
        if self.done_future is not None and not self.done_future.done():
            self.done_future.set_result(True)

    # -- services ---------------------------------------------------------------------------
    def _on_reset_fault(self, request, response):
        with self._valve_lock:
            if not self.fault_reason:
                response.success, response.message = True, 'no fault latched'
                return response
            lo, hi = self._limits
            y = self.position
            if not (math.isfinite(y) and lo <= y <= hi):
                response.success = False
                response.message = (f'refused: position {y:.4f} m is still outside the soft '
                                    f'limits [{lo:g}, {hi:g}] m; fault kept: {self.fault_reason}')
                return response
            cleared, self.fault_reason = self.fault_reason, ''
            self._consecutive_errors = self._consecutive_write_errors = 0
            self._stale = True  # the valve stays centred until the next command
        response.success, response.message = True, f'fault cleared: {cleared}'
        self.get_logger().warning(response.message)
        return response

    def _on_calibrate(self, request, response):
        values = self._params.values
        with self._valve_lock:
            if self.fault_reason:
                response.success = False
                response.message = f'refused during a fault: {self.fault_reason}'
                return response
            if self._routine is not None:
                response.success, response.message = False, 'calibration already running'
                return response
            self.calibration_result = None
            self.calibration_error = ''
            self._routine = CalibrationRoutine(
                centre=self.centre, stroke=values['calibration.stroke'],
                drive=values['calibration.drive'], still_band=values['calibration.still_band'],
                still_time=values['calibration.still_time'],
                phase_timeout=values['calibration.phase_timeout'])
        response.success = True
        response.message = 'calibration started: driving to the A-end, then to the B-end'
        self.get_logger().info(response.message)
        return response

    @property
    def calibrating(self):
        """True while the calibration routine drives the valve."""
        return self._routine is not None

    # -- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self):
        jitter, self._win_jitter = self._win_jitter, []
        latency, self._win_latency = self._win_latency, []
        status = DiagnosticStatus(name=f'{self.get_name()}: sampling and valve',
                                  hardware_id=self.backend.describe())
        if self.fault_reason:
            status.level, status.message = DiagnosticStatus.ERROR, f'fault: {self.fault_reason}'
        elif self._routine is not None:
            status.level, status.message = DiagnosticStatus.OK, 'calibrating'
        elif self._stale:
            status.level, status.message = DiagnosticStatus.WARN, 'no commands: valve centred'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        figures = {
            'samples': self.k, 'period_ms': self.period * 1e3,
            'jitter_p50_ms': percentile(jitter, 50) * 1e-6,
            'jitter_p99_ms': percentile(jitter, 99) * 1e-6,
            'jitter_max_ms': max(jitter, default=math.nan) * 1e-6,
            'overruns': self.overruns,
            'latency_p50_ms': percentile(latency, 50) * 1e-6,
            'latency_p99_ms': percentile(latency, 99) * 1e-6,
            'latency_max_ms': max(latency, default=math.nan) * 1e-6,
            'commands': self.commands, 'command_timeouts': self.command_timeouts,
            'io_errors': self.comm_errors, 'faults': self.faults,
            'fault_reason': self.fault_reason, 'valve_volts': self.valve_volts,
            'position_m': self.position, 'calibrating': self._routine is not None,
        }
        status.values = [KeyValue(key=k, value=(f'{v:.4g}' if isinstance(v, float) else str(v)))
                         for k, v in figures.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        if self._stop.is_set() or not self.context.ok():
            return  # a timer that fires during shutdown has no one to tell
        self._diag_pub.publish(msg)

    def stats(self):
        """Whole-run figures (milliseconds) for reports and the bench."""
        jitter, latency, write = list(self.jitter_ns), list(self.latency_ns), list(self.write_ns)
        parts = {name: list(getattr(self, name + '_ns')) for name in ('read', 'publish', 'away')}
        return {
            'samples': self.k, 'overruns': self.overruns,
            'overrun_spans': [list(span) for span in self.overrun_spans],
            'commands': self.commands,
            'command_timeouts': self.command_timeouts, 'io_errors': self.comm_errors,
            'faults': self.faults, 'fault_reason': self.fault_reason,
            'jitter_samples': len(jitter), 'latency_samples': len(latency),
            'jitter_p50_ms': percentile(jitter, 50) * 1e-6,
            'jitter_p99_ms': percentile(jitter, 99) * 1e-6,
            'jitter_max_ms': max(jitter, default=math.nan) * 1e-6,
            'latency_p50_ms': percentile(latency, 50) * 1e-6,
            'latency_p99_ms': percentile(latency, 99) * 1e-6,
            'latency_max_ms': max(latency, default=math.nan) * 1e-6,
            'write_p50_ms': percentile(write, 50) * 1e-6,
            'write_p99_ms': percentile(write, 99) * 1e-6,
            **{f'{name}_p{q}_ms': percentile(values, q) * 1e-6
               for name, values in parts.items() for q in (50, 99)},
        }

    # -- shutdown ---------------------------------------------------------------------------
    def _shutdown_backend(self):
        with self._valve_lock:
            self._closed = True
            try:
                self.valve_volts = self.backend.safe()
            except BackendError as exc:
                self.get_logger().error(f'could not centre the valve at shutdown: {exc}')
            self.backend.close()

    def close(self):
        """Stop sampling, centre the valve, release the device, write the statistics."""
        if self._closed:
            return
        self._stop.set()
        thread = getattr(self, '_thread', None)
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._shutdown_backend()
        if self._values['stats_file']:
            with open(self._values['stats_file'], 'w') as f:
                json.dump(self.stats(), f, indent=2)

    def destroy_node(self):
        """Centre the valve before the node goes (close is idempotent)."""
        self.close()
        super().destroy_node()


def main(args=None):
    """Run the rig driver as its own process."""
    run_node(RigDriver, args)


if __name__ == '__main__':
    main()
