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

This node reads the parameters, converts the messages and publishes; the work is done by
ROS-free objects of ``hardware/``, each tested with a fake backend and a fake clock:
``sampler.py`` (the deadlines and overruns), ``supervisor.py`` (the fault policy above),
``valve_output.py`` (every valve write, clipped), ``timing.py`` (jitter and latency) and
``driver_loop.py`` (what happens each sample and for each command, and the calibration).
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
from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.spec import defaults
from pneumatic_servo_msgs.msg import Measurement, ValveCommand
from pneumatic_servo_sim.hardware.calibration import CalibrationRoutine
from pneumatic_servo_sim.hardware.driver_loop import (live_settings, make_driver_loop,
                                                      validate_driver_parameters)
from pneumatic_servo_sim.hardware.factory import make_backend
from pneumatic_servo_sim.hardware.sampler import set_realtime_priority
from pneumatic_servo_sim.hardware.timing import percentile
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from std_srvs.srv import Trigger

__all__ = ['DRIVER_DEFAULTS', 'main', 'percentile', 'RigDriver', 'validate_driver_parameters']

DRIVER_DEFAULTS = defaults(DRIVER_PARAMETERS)
_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
           'error': DiagnosticStatus.ERROR}


class RigDriver(Node):
    """
    Plant side on the real rig: samples the potentiometer, applies valve commands.

    The work is :class:`~pneumatic_servo_sim.hardware.driver_loop.DriverLoop`'s (``loop``):
    this node reads the parameters, runs the loop's sampling in a thread of its own, hands
    it the commands it receives, and publishes what it measures and reports.
    """

    def __init__(self, **kwargs):
        super().__init__('rig_driver', **kwargs)
        self.loop = None
        self._params = DeclaredParameters(self, DRIVER_PARAMETERS,
                                          validate=validate_driver_parameters,
                                          on_applied=self._apply)
        values = self._values = self._params.values
        self.done_future = Future() if values['exit_when_done'] else None
        self._stop = threading.Event()
        self._meas_codec = get_codec(Measurement)
        # Payloads on valve_command that do not decode: dropped, counted, logged.
        self.dropped_messages = DroppedMessages(self.get_logger())
        self.backend = make_backend(values)
        self.loop = make_driver_loop(
            values, self.backend, log=self.get_logger(), stamp=self._stamp_ns,
            encode=self._encode_measurement, publish=self._publish_measurement,
            apply_calibration=self._apply_calibration, on_done=self._on_done,
            stop=self._stop.is_set, nominal_centre=ValveCommand.CENTRE)
        self.backend.open()
        try:
            self.loop.valve.write(values['valve.centre'])
            self._meas_pub = self.create_publisher(Measurement, 'measurement', loop_qos())
            self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
            self._cmd_sub = subscribe_decoded(self, ValveCommand, 'valve_command',
                                              self._on_command, loop_qos(),
                                              self.dropped_messages)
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
            f"{self.backend.describe()}; period {values['period']:g} s, valve "
            f"[{values['valve.u_min']:g}, {values['valve.u_max']:g}] V centre "
            f"{values['valve.centre']:g} V, soft limits "
            f"[{values['limits.position_min']:g}, {values['limits.position_max']:g}] m")

    # -- what the loop exposes ----------------------------------------------------------------
    @property
    def done(self):
        """Return True once the run is over (``duration`` reached, or the sampling thread died)."""
        return self.loop.done

    @property
    def k(self):
        """Return the samples published so far."""
        return self.loop.k

    @property
    def fault_reason(self):
        """Why the latched fault latched; '' when there is none."""
        return self.loop.supervisor.fault_reason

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
        return self.loop.calibrating

    @property
    def calibration_result(self):
        """Return the latest successful calibration's result (None while none)."""
        return self.loop.calibration_result

    def latch_fault(self, reason):
        """Centre the valve and latch a fault (kept until ~/reset_fault)."""
        self.loop.supervisor.latch(reason)

    # -- parameters -------------------------------------------------------------------------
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
        self.loop.command(msg.voltage, msg.stamp_ns, received)

    def _on_done(self):
        if self.done_future is not None and not self.done_future.done():
            self.done_future.set_result(True)

    # -- sampling thread --------------------------------------------------------------------
    def _run(self):
        priority = self._values['realtime.priority']
        refused = set_realtime_priority(priority)
        if refused is not None:
            self.get_logger().warning(f'SCHED_FIFO {priority} refused ({refused}); sampling '
                                      'with normal scheduling')
        self.loop.run(wait_ready=self._wait_for_graph,
                      shutting_down=lambda: self._stop.is_set() or not self.context.ok())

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

    # -- services ---------------------------------------------------------------------------
    def _on_reset_fault(self, request, response):
        response.success, response.message = self.loop.supervisor.reset(self.loop.position)
        return response

    def _on_calibrate(self, request, response):
        values = self._params.values
        routine = CalibrationRoutine(
            centre=values['valve.centre'], stroke=values['calibration.stroke'],
            drive=values['calibration.drive'], still_band=values['calibration.still_band'],
            still_time=values['calibration.still_time'],
            phase_timeout=values['calibration.phase_timeout'])
        response.success, response.message = self.loop.start_calibration(routine)
        return response

    # -- diagnostics ------------------------------------------------------------------------
    def _publish_diagnostics(self):
        level, message, figures = self.loop.report()
        status = DiagnosticStatus(name=f'{self.get_name()}: sampling and valve',
                                  hardware_id=self.backend.describe(), level=_LEVELS[level],
                                  message=message)
        status.values = [KeyValue(key=k, value=(f'{v:.4g}' if isinstance(v, float) else str(v)))
                         for k, v in figures.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        if self._stop.is_set() or not self.context.ok():
            return  # a timer that fires during shutdown has no one to tell
        self._diag_pub.publish(msg)

    def stats(self):
        """Whole-run figures (milliseconds) for reports and the bench."""
        return self.loop.stats()

    # -- shutdown ---------------------------------------------------------------------------
    def _shutdown_backend(self):
        error = self.loop.valve.close()
        if error is not None:
            self.get_logger().error(f'could not centre the valve at shutdown: {error}')

    def request_stop(self):
        """Ask the sampling thread to stop (it centres the valve); safe from a signal handler."""
        self._stop.set()

    def close(self):
        """Stop sampling, centre the valve, release the device, write the statistics."""
        if self.loop.valve.closed:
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
