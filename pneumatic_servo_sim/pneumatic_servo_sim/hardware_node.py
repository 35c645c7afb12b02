"""
Rig driver node: the plant side of the loop on the real Festo rig (drop-in for the simulator).

It has the simulator's topic interface, so the controller, the reference generator and the
evaluator cannot tell the two apart: it publishes ``measurement`` (Measurement) and applies
the ``valve_command`` (ValveCommand) it receives; swapping simulation for hardware is
starting ``rig_driver`` instead of ``plant_simulator``. The I/O goes through a backend
chosen by the read-only ``backend`` parameter (``hardware/backend.py``): ``iio`` (Linux IIO
ADC/DAC through sysfs), ``serial`` (the microcontroller I/O board of
``docs/serial_protocol.md``; ``hil_emulator`` plays that board with the simulator behind it)
or ``nidaqmx`` (an NI-DAQmx device, ``hardware/daqmx.py``; optional, needs NI's package and
driver).

A managed (lifecycle) node, brought up as any ROS user would (``ros2 lifecycle set
/rig_driver configure``, then ``activate``; the rig runner and the launch file do it):

- unconfigured: no device open, nothing written;
- configure: opens the backend (the serial handshake), centres the valve (acknowledged)
  and starts the sampling thread; a device that cannot be opened fails the transition;
- inactive: sampling and supervising (diagnostics, the soft limits, calibration), the
  valve centred, every command refused and counted, no measurement published;
- activate: measurements are published and commands within the envelope applied, the
  valve centred until the first one; refused with the reason while a fault is latched or
  calibration runs, and on the serial backend while ``serial.board_watchdog`` is 0 (off);
- deactivate: the valve centred, sampling goes on;
- cleanup / shutdown: sampling stops, the valve centred, the device closed;
- error (an exception in a transition): the valve centred, the device closed, back to
  unconfigured.

Timing (real time only; ``use_sim_time`` stays false): a dedicated thread samples every
``period`` on the steady clock, sleeping until absolute deadlines (``time.monotonic_ns``).
Each sample is read, converted to metres (``calibration.*``), checked against the soft
limits and published stamped with the ROS clock. A command is checked against the safety
envelope and written to the valve as soon as it arrives (in the subscription callback), as
``valve.centre + (voltage - 5 V)``, clipped to ``[valve.u_min, valve.u_max]``. Jitter,
overruns and latency (read, publish, away, write) are measured as documented in
``hardware/timing.py`` and ``docs/rig.md``, and published on ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, the absolute topic diagnostic tools read) every
``diagnostics.period``, with the refusal counts and the publishers of ``valve_command``
(from the graph: a second commander is visible there).

Safety (``hardware/envelope.py``, ``hardware/supervisor.py``, ``docs/rig.md``):

- the envelope (read-only ``safety.*``): a command that is not finite, outside
  ``[safety.u_min, safety.u_max]`` about the nominal centre, or stamped more than
  ``safety.max_command_age`` before the latest sample is refused (not clipped) and
  counted; a non-finite one latches a fault. The live soft limits may never leave
  ``[safety.position_min, safety.position_max]``; while the driver is active they may
  only narrow, and the calibration cannot change;
- the valve goes to its centre while no valid command has come for ``command_timeout``,
  and on a latched fault (soft limits, repeated I/O errors, a failed calibration, a
  non-finite command, an exception in the sampling thread). A fault whose centring is not
  acknowledged retries it every sample for ``safety.centre_retry_time``, then stops all
  traffic to the device so that the serial board's watchdog centres the valve;
- ``~/reset_fault`` (std_srvs/Trigger) clears a fault only while the driver is inactive
  (and not while the position is outside the soft limits);
- at shutdown, SIGINT/SIGTERM included, the sampling thread centres the valve as it stops,
  and ``close`` again.

Calibration: the ``~/calibrate`` action (pneumatic_servo_msgs/Calibrate,
``calibrate_action.py``), only while inactive; its result becomes the live
``calibration.*`` parameters, a failure latches a fault, a cancel centres the valve.

This node reads the parameters, converts the messages and publishes; the work is done by
ROS-free objects of ``hardware/``, each tested with a fake backend and a fake clock:
``sampler.py`` (the deadlines and overruns), ``supervisor.py`` (the fault policy),
``envelope.py`` (the command envelope), ``valve_output.py`` (every valve write),
``timing.py`` (jitter and latency) and ``driver_loop.py`` (what happens each sample and for
each command, and the calibration).
"""

import json
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.ros.stamps import fq_node_name
from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_msgs.msg import Measurement, ValveCommand
from pneumatic_servo_sim.calibrate_action import CalibrateServer
from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.calibration import CalibrationRoutine
from pneumatic_servo_sim.hardware.driver_loop import (live_settings, make_driver_loop,
                                                      validate_driver_parameters)
from pneumatic_servo_sim.hardware.envelope import widening_changes
from pneumatic_servo_sim.hardware.factory import make_backend
from pneumatic_servo_sim.hardware.sampler import set_realtime_priority
from pneumatic_servo_sim.hardware.timing import percentile
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_srvs.srv import Trigger

__all__ = ['DRIVER_DEFAULTS', 'main', 'percentile', 'RigDriver', 'validate_driver_parameters']

DRIVER_DEFAULTS = defaults(DRIVER_PARAMETERS)
_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
           'error': DiagnosticStatus.ERROR}
SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class RigDriver(LifecycleNode):
    """
    Plant side on the real rig: samples the potentiometer, applies valve commands.

    The work is :class:`~pneumatic_servo_sim.hardware.driver_loop.DriverLoop`'s (``loop``,
    built at configure): this node reads the parameters, runs the loop's sampling in a
    thread of its own, hands it the commands it receives, and publishes what it measures
    and reports.
    """

    def __init__(self, **kwargs):
        super().__init__('rig_driver', **kwargs)
        self.loop = None
        self.backend = None
        self.refusal = ''  # why the latest transition was refused
        self._thread = None
        self._halt = threading.Event()  # this configuration's sampling thread stops
        self._params = DeclaredParameters(self, DRIVER_PARAMETERS, validate=self._validate,
                                          on_applied=self._apply)
        values = self._values = self._params.values
        self.done_future = Future() if values['exit_when_done'] else None
        self._stop = threading.Event()  # the process stops
        self._meas_codec = get_codec(Measurement)
        # Payloads on valve_command that do not decode: dropped, counted, logged.
        self.dropped_messages = DroppedMessages(self.get_logger())
        self._ready_deadline = self._graph_ready = None
        self._meas_pub = self.create_publisher(Measurement, 'measurement', loop_qos())
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._cmd_sub = subscribe_decoded(self, ValveCommand, 'valve_command', self._on_command,
                                          loop_qos(), self.dropped_messages)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self._calibrate = CalibrateServer(self)
        self.create_timer(values['diagnostics.period'], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        # A signal handler shuts the context down (run_node): stop sampling and ignore
        # commands from then on. Only flags here: the handler may have interrupted this
        # very thread inside a device transaction, so no I/O may be done from it.
        self.context.on_shutdown(self._stop.set)

    # -- what the loop exposes ----------------------------------------------------------------
    @property
    def done(self):
        """Return True once the run is over (``duration`` reached, or the sampling thread died)."""
        return self.loop is not None and self.loop.done

    @property
    def k(self):
        """Return the samples published so far."""
        return 0 if self.loop is None else self.loop.k

    @property
    def active(self):
        """Return True while commands are applied (the lifecycle state is active)."""
        return self.loop is not None and self.loop.active

    @property
    def fault_reason(self):
        """Why the latched fault latched; '' when there is none."""
        return '' if self.loop is None else self.loop.supervisor.fault_reason

    @property
    def valve_volts(self):
        """Return the valve voltage last applied, V."""
        return self.loop.valve.volts

    @property
    def position(self):
        """Return the latest position, m (NaN before the first sample)."""
        return self.loop.position

    @property
    def calibrating(self):
        """Return True while the calibration routine drives the valve."""
        return self.loop is not None and self.loop.calibrating

    @property
    def calibration_result(self):
        """Return the latest successful calibration's result (None while none)."""
        return self.loop.calibration_result

    def latch_fault(self, reason):
        """Centre the valve and latch a fault (kept until ~/reset_fault)."""
        self.loop.supervisor.latch(reason)

    # -- lifecycle ----------------------------------------------------------------------------
    def on_configure(self, state):
        """Open the backend (handshake), centre the valve, start sampling."""
        values = self._params.values
        self._halt = halt = threading.Event()
        backend = make_backend(values)
        self.loop = make_driver_loop(
            values, backend, log=self.get_logger(), stamp=self._stamp_ns,
            encode=self._encode_measurement, publish=self._publish_measurement,
            apply_calibration=self._apply_calibration, on_done=self._on_done,
            stop=lambda: halt.is_set() or self._stop.is_set(),
            nominal_centre=ValveCommand.CENTRE)
        self.loop.ready = self._ready
        try:
            backend.open()
            self.backend = backend
            self.loop.valve.centre_valve()
        except BackendError as exc:
            self._close_backend()
            return self._refuse('configure', str(exc))
        self._thread = threading.Thread(target=self._run, name='rig_driver_sampling',
                                        daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"configured: {backend.describe()}; period {values['period']:g} s, valve "
            f"[{values['valve.u_min']:g}, {values['valve.u_max']:g}] V centre "
            f"{values['valve.centre']:g} V, envelope [{values['safety.u_min']:+g}, "
            f"{values['safety.u_max']:+g}] V, soft limits "
            f"[{values['limits.position_min']:g}, {values['limits.position_max']:g}] m")
        return SUCCESS

    def on_activate(self, state):
        """Apply commands and publish measurements (refused with the reason when unsafe)."""
        values = self._params.values
        if values['backend'] == 'serial' and values['serial.board_watchdog'] <= 0.0:
            return self._refuse('activate', 'serial.board_watchdog = 0 (off): the board would '
                                'hold the valve open if the host died; set it > 0')
        ok, message = self.loop.activate()
        if not ok:
            return self._refuse('activate', message)
        self._graph_ready = None
        self._ready_deadline = time.monotonic() + values['start.timeout']
        self.get_logger().info(message)
        return SUCCESS

    def on_deactivate(self, state):
        """Centre the valve and refuse commands; sampling goes on."""
        _, message = self.loop.deactivate()
        self.get_logger().info(message)
        return SUCCESS

    def on_cleanup(self, state):
        """Stop sampling, centre the valve and close the device."""
        self._close_backend()
        return SUCCESS

    def on_shutdown(self, state):
        """Stop sampling, centre the valve and close the device (from any state)."""
        self._close_backend()
        return SUCCESS

    def on_error(self, state):
        """Centre the valve and close the device; back to unconfigured."""
        self.get_logger().error(f'error in state {state.label}: valve to centre, device closed')
        self._close_backend()
        return SUCCESS

    def _refuse(self, transition, reason):
        self.refusal = f'{transition} refused: {reason}'
        self.get_logger().error(self.refusal)
        return FAILURE

    # -- parameters -------------------------------------------------------------------------
    def _validate(self, values):
        """Whole-set checks; while active, no change that widens what the rig may do."""
        problems = validate_driver_parameters(values)
        if not problems and self.active:
            problems = [f'{p} (only while the driver is inactive)'
                        for p in widening_changes(self._params.values, values)]
        return problems

    def _apply(self, values):
        """Swap in the live calibration and soft limits (read once per sample)."""
        if self.loop is not None:
            self.loop.calibration, self.loop.supervisor.limits = live_settings(values)

    def _apply_calibration(self, cal):
        """Make a calibration result the live parameters; the refusals' reasons."""
        outcome = self.set_parameters([
            Parameter('calibration.offset', value=float(cal.offset)),
            Parameter('calibration.scale', value=float(cal.scale)),
            Parameter('calibration.direction', value=int(cal.direction))])
        return [r.reason for r in outcome if not r.successful]

    # -- topics -----------------------------------------------------------------------------
    def _stamp_ns(self):
        return self.get_clock().now().nanoseconds

    def _encode_measurement(self, stamp_ns, position, sequence):
        return self._meas_codec.encode(stamp_ns, position=position, sequence=sequence)

    def _publish_measurement(self, data):
        self._meas_pub.publish(data)

    def _on_command(self, msg):
        received = time.monotonic_ns()
        if self.loop is None:
            return  # unconfigured: no device to command
        self.loop.command(msg.voltage, msg.stamp_ns, received)

    def _on_done(self):
        if self.done_future is not None and not self.done_future.done():
            self.done_future.set_result(True)

    def command_publishers(self):
        """Fully qualified names of the nodes publishing this driver's valve_command."""
        return sorted(fq_node_name(i.node_namespace, i.node_name) for i in
                      self.get_publishers_info_by_topic(self._cmd_sub.topic_name))

    # -- sampling thread --------------------------------------------------------------------
    def _run(self):
        priority = self._values['realtime.priority']
        refused = set_realtime_priority(priority)
        if refused is not None:
            self.get_logger().warning(f'SCHED_FIFO {priority} refused ({refused}); sampling '
                                      'with normal scheduling')
        self.loop.run(shutting_down=lambda: self._stop.is_set() or not self.context.ok())

    def _ready(self):
        """Hold the first published samples until the graph is connected (``start.*``)."""
        if self._graph_ready:
            return True
        wanted = self._values['start.subscribers']
        # Matched endpoints, not graph entries: a node listed in the graph may not yet
        # receive what is published to it.
        if wanted <= 0 or (self._meas_pub.get_subscription_count() >= wanted
                           and self._cmd_sub.get_publisher_count() >= 1):
            self._graph_ready = True
        elif time.monotonic() > self._ready_deadline:
            self.get_logger().warning('starting without the full graph connected')
            self._graph_ready = True
        return bool(self._graph_ready)

    # -- services ---------------------------------------------------------------------------
    def _on_reset_fault(self, request, response):
        if self.loop is None:
            response.success, response.message = False, 'refused: not configured'
        elif self.active:
            response.success = False
            response.message = ('refused while the driver is active: deactivate it, reset, '
                                f'then activate; fault kept: {self.fault_reason or "none"}')
        else:
            response.success, response.message = self.loop.supervisor.reset(self.loop.position)
        return response

    def calibration_refusal(self):
        """Why a calibration cannot start now ('' when it can)."""
        if self.loop is None or self.backend is None:
            return 'not configured'
        if self.active:
            return 'the driver is active (deactivate it first)'
        if self.fault_reason:
            return f'a fault is latched: {self.fault_reason}'
        if self.calibrating:
            return 'calibration already running'
        return ''

    def start_calibration(self):
        """Start the routine of the ``calibration.*`` parameters; (success, message)."""
        refusal = self.calibration_refusal()
        if refusal:
            return False, f'refused: {refusal}'
        values = self._params.values
        routine = CalibrationRoutine(
            centre=values['valve.centre'], stroke=values['calibration.stroke'],
            drive=values['calibration.drive'], still_band=values['calibration.still_band'],
            still_time=values['calibration.still_time'],
            phase_timeout=values['calibration.phase_timeout'])
        return self.loop.start_calibration(routine)

    # -- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self):
        if self._stop.is_set() or not self.context.ok():
            return  # a timer that fires during shutdown has no one to tell
        state = self._state_machine.current_state[1]
        publishers = self.command_publishers()
        if self.loop is None:
            level, message, figures = 'ok', f'{state}: no device open', {}
            hardware_id = self._values['backend']
        else:
            level, message, figures = self.loop.report()
            hardware_id = self.backend.describe() if self.backend else self._values['backend']
        if len(publishers) > 1:  # a second commander: whoever it is, say so
            level = 'error' if level == 'error' else 'warn'
            message += f'; {len(publishers)} publishers of valve_command'
        figures = {'state': state, **figures, 'command_publishers': ' '.join(publishers),
                   'command_publisher_count': len(publishers)}
        status = DiagnosticStatus(name=f'{self.get_name()}: sampling and valve',
                                  hardware_id=hardware_id, level=_LEVELS[level],
                                  message=message)
        status.values = [KeyValue(key=k, value=(f'{v:.4g}' if isinstance(v, float) else str(v)))
                         for k, v in figures.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def stats(self):
        """Whole-run figures (milliseconds) for reports and the bench."""
        return self.loop.stats()

    # -- shutdown ---------------------------------------------------------------------------
    def _close_backend(self):
        """Stop the sampling thread, centre the valve and release the device (idempotent)."""
        self._halt.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        if self.loop is not None:
            self.loop.active = False
        if self.backend is None:
            return
        self.backend = None
        error = self.loop.valve.close()
        if error is not None:
            self.get_logger().error(f'could not centre the valve at shutdown: {error}')
        if self._values['stats_file']:
            with open(self._values['stats_file'], 'w') as f:
                json.dump(self.stats(), f, indent=2)

    def request_stop(self):
        """Ask the sampling thread to stop (it centres the valve); safe from a signal handler."""
        self._stop.set()

    def close(self):
        """Stop sampling, centre the valve, release the device, write the statistics."""
        self._stop.set()
        self._close_backend()

    def destroy_node(self):
        """Centre the valve before the node goes (close is idempotent)."""
        self.close()
        super().destroy_node()


def main(args=None):
    """Run the rig driver as its own process (unconfigured until told otherwise)."""
    run_node(RigDriver, args)


if __name__ == '__main__':
    main()
