"""
Controller node: a thin ROS wrapper that owns one core controller object.

The law is ABSMC (the paper's eqs. 16-17) or, with the read-only ``controller.type``, one
of the paper's five comparison controllers (``core.baselines``: ren11, ren12, nguyen14,
bone16, boubakir21), each with its gains under its own name (``bone16.phi``, ...).
For each sampling instant it waits for the measurement and the reference with the same stamp,
calls the core (`OutputFeedbackController.step`: estimator, then the law),
and publishes the valve command stamped with that instant, plus the law's internal signals.
A law that needs the chamber pressures (nguyen14 with ``acceleration_source: pressure``)
reads them from the measurement (the plant's ``sensor.pressures``); without them its first
step latches a fault.
All gains are ROS parameters validated as a whole set (Theorem 1 included) before they are
applied; a refused change keeps the previous gains in force and the loop running.

Live tuning: an accepted set is swapped into the law as one immutable snapshot
(`core.absmc.LawConfig`), which each step reads once; the adaptive estimates are kept, and
the command moves to the new law over ``bumpless.steps`` steps. ``gain_preset`` applies a
named preset's ``gains.*`` and ``adaptation.*`` as one atomic change (expanded in the
pre-set callback, so it is validated like any other change).

One control period is the core's :class:`~pneumatic_servo_control.core.loop.ControlLoop`
step, the same the offline loop and the batch runner take. Fail-safe (its
:class:`~pneumatic_servo_control.core.supervisor.FaultSupervisor`): a non-finite or
out-of-stroke measurement, a failed step, or no measurement for
``watchdog.measurement_periods`` control periods of wall time (steady clock) latches a fault;
the valve is then held at its centre (5 V) until ``~/reset_fault`` is called. On sim time the
silence must show in sim time too: a lockstep simulation that stalls or has finished stops
/clock with its samples, and that is no lost measurement.

A payload on ``measurement`` or ``reference`` that does not decode is dropped, counted in
``dropped_messages`` and logged (rate-limited); one that decodes with a non-finite value
is the loop's fault as above (a non-finite reference: the law refuses the step).

Topics (relative names):
    subscribes ``measurement`` (Measurement), ``reference`` (Reference); with
               ``start.subscribers`` > 0 only once valve_command has matched that many
               readers (``ros.start_gate``)
    publishes  ``valve_command`` (ValveCommand), ``controller_state`` (ControllerState)
Services: ``~/reset_estimates``, ``~/reset_fault`` (std_srvs/Trigger).
"""

import math
import threading
import time

from pneumatic_servo_control.core.loop import ControlLoop
from pneumatic_servo_control.core.parameters import (applicable_problems, build_controller,
                                                     live_gains_from_values,
                                                     live_preset_values, options_from_values)
from pneumatic_servo_control.core.references import ReferenceSample
from pneumatic_servo_control.core.supervisor import FaultSupervisor
from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters, describe
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.ros.start_gate import StartGate
from pneumatic_servo_control.schema.controller import (CONTROLLER_PARAMETERS, NODE_PARAMETERS,
                                                       PRESET_PARAMETER, PRESETS)
from pneumatic_servo_msgs.msg import ControllerState, Measurement, Reference, ValveCommand
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

__all__ = ['AbsmcControllerNode', 'main', 'PRESET_PARAMETER']


def _expand_gain_preset(parameters):
    """
    Pre-set: `gain_preset = name` brings the preset's live values into the same change.

    Values given explicitly in the same request win over the preset's.
    """
    names = {p.name for p in parameters}
    out = list(parameters)
    for p in parameters:
        if (p.name == 'gain_preset' and p.type_ == Parameter.Type.STRING
                and p.value in PRESETS):
            out += [Parameter(name, value=value)
                    for name, value in live_preset_values(p.value).items()
                    if name not in names]
    return out


class AbsmcControllerNode(Node):
    """Owns one `ControlLoop` (controller and fault supervisor); pairs samples by stamp."""

    def __init__(self, **kwargs):
        super().__init__('absmc_controller', **kwargs)
        # Declared on its own first: it chooses the defaults of all the others.
        preset = self.declare_parameter(
            PRESET_PARAMETER.name, PRESET_PARAMETER.default,
            describe(PRESET_PARAMETER)).value
        if preset not in PRESETS:
            raise ValueError(f'preset {preset!r} is unknown; valid presets: '
                             + ', '.join(sorted(PRESETS)))
        self.controller = None
        self.gains_revision = 0
        # Held while a set is swapped in and while a step runs, so that with a
        # multi-threaded executor a step and the state it reports use one snapshot.
        self._lock = threading.Lock()
        self._params = DeclaredParameters(
            self, CONTROLLER_PARAMETERS + NODE_PARAMETERS, defaults=PRESETS[preset],
            validate=applicable_problems, on_applied=self._apply, expand=_expand_gain_preset)
        values = self._params.values
        if values['gain_preset']:
            # A preset named in the params file applies as it would at runtime.
            result = self.set_parameters_atomically(
                [Parameter('gain_preset', value=values['gain_preset'])])
            if not result.successful:
                raise ValueError(f'gain_preset: {result.reason}')
        self.period = values['control.period']
        self.watchdog_periods = values['watchdog.measurement_periods']
        self.supervisor = FaultSupervisor(self.watchdog_periods, self.period,
                                          on_latch=self._log_fault)
        self.loop = ControlLoop(self.controller, self.period, ValveCommand.CENTRE,
                                self.supervisor)
        self._measurements = {}
        self._references = {}
        self._last_stamp_ns = None
        self._last_command = None
        self._cmd_codec = get_codec(ValveCommand)
        self._state_codec = get_codec(ControllerState)
        self.estimator_type = values['estimator.type']
        self.controller_type = values['controller.type']
        # The law's internal signals of the last step it ran (kept through a fault).
        nan = math.nan
        # (x1, x2, x3 estimates, z1, z2, z3, s, tau_hat, b_hat, u_unsat, gains hash)
        self._internals = (nan, nan, nan, nan, nan, nan, nan, (nan, nan, nan), nan, nan, '')
        self._cmd_pub = self.create_publisher(ValveCommand, 'valve_command', loop_qos())
        self._state_pub = self.create_publisher(ControllerState, 'controller_state', loop_qos())
        # Raw (serialized) messages on the loop topics: see ros.cdr for why; payloads that
        # do not decode are dropped and counted (ros.raw_subscription).
        self.dropped_messages = DroppedMessages(self.get_logger())
        # Subscribes to measurement and reference once valve_command has matched its
        # readers (ros.start_gate).
        self.start_gate = StartGate(self, self._cmd_pub, values['start.subscribers'],
                                    values['start.timeout'], self._join_loop)
        self.create_service(Trigger, '~/reset_estimates', self._on_reset_estimates)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        # Wall-clock watchdog: armed by the first step (the plant may wait for the graph
        # before step 0, and a first sample may wait for its reference), on the steady clock
        # so that it runs whatever /clock does. Any measurement then feeds it.
        if self.watchdog_periods > 0:
            self.create_timer(self.period, self._watchdog,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'controller {self.controller_type!r}, preset {preset!r}, estimator '
            f'{self.estimator_type!r}, gains {self.controller.law.gains.fingerprint()}')

    @property
    def fault_reason(self):
        """Return the latched fault ('' = none)."""
        return self.supervisor.reason

    @property
    def faults(self):
        """How many faults have latched."""
        return self.supervisor.faults

    @property
    def steps(self):
        """Control steps run (answers to re-sent samples not counted)."""
        return self.loop.steps

    def _join_loop(self):
        subscribe_decoded(self, Measurement, 'measurement', self._on_measurement, loop_qos(),
                          self.dropped_messages)
        subscribe_decoded(self, Reference, 'reference', self._on_reference, loop_qos(),
                          self.dropped_messages)

    # -- parameters -----------------------------------------------------------------------
    def _apply(self, values):
        """Swap in an accepted parameter set as one snapshot; adaptive estimates are kept."""
        if self.controller is None:
            self.controller = build_controller(values)
            self.gains_revision += 1
            return
        gains, options = live_gains_from_values(values), options_from_values(values)
        with self._lock:
            self.controller.law.configure(gains, options, values['bumpless.steps'])
            self.gains_revision += 1
        self.get_logger().info(f'gains applied: {gains.fingerprint()} '
                               f'(revision {self.gains_revision})')

    # -- services -------------------------------------------------------------------------
    def _on_reset_estimates(self, request, response):
        with self._lock:
            law = self.controller.law
            law.reset_estimates()
            response.success = True
            response.message = (f'estimates reset to b_hat = {law.b_hat:.6g}, tau_hat = '
                                f'({", ".join(f"{v:.6g}" for v in law.tau_hat)})')
        self.get_logger().info(response.message)
        return response

    def _on_reset_fault(self, request, response):
        with self._lock:
            cleared = self.supervisor.reset(time.monotonic())
        response.success = True
        if not cleared:
            response.message = 'no fault latched'
            return response
        response.message = f'fault cleared: {cleared}'
        self.get_logger().warning(response.message)
        return response

    def _log_fault(self, reason):
        self.get_logger().error(f'fault latched, valve to centre: {reason}')

    def _watchdog(self):
        with self._lock:
            if not self.supervisor.check_silence(time.monotonic(), self._sim_ahead()):
                return
            # Stamped as the last answer: a lockstep plant takes it as that (already
            # applied) sample's and waits; a realtime plant applies the latest command.
            stamp_ns = self._last_stamp_ns or 0
            cmd = self._cmd_codec.encode(stamp_ns, voltage=ValveCommand.CENTRE, u=0.0,
                                         saturated=False, fault=True)
            self._last_command = cmd
        self._cmd_pub.publish(cmd)

    def _sim_ahead(self):
        """
        How far sim time has moved past the last answered sample, s (None off sim time).

        The lockstep plant publishes /clock with each sample, so sim time that has not moved
        on means the simulation itself stands still (stalled, for instance by a kernel
        compiled on first use, or finished). Off sim time, or before the first answer, None.
        """
        clock = self.get_clock()
        if not clock.ros_time_is_active or self._last_stamp_ns is None:
            return None
        return (clock.now().nanoseconds - self._last_stamp_ns) * 1e-9

    # -- loop -----------------------------------------------------------------------------
    def _on_measurement(self, msg):
        stamp_ns = msg.stamp_ns
        self.supervisor.measurement_arrived(time.monotonic())
        if self._answer_duplicate(stamp_ns):
            return
        self._measurements[stamp_ns] = (msg.position, msg.pressure_a, msg.pressure_b)
        self._try_step(stamp_ns)

    def _on_reference(self, msg):
        stamp_ns = msg.stamp_ns
        if self._answer_duplicate(stamp_ns):
            return
        self._references[stamp_ns] = ReferenceSample(
            t=msg.time, position=msg.position, velocity=msg.velocity,
            acceleration=msg.acceleration, jerk=msg.jerk)
        self._try_step(stamp_ns)

    def _answer_duplicate(self, stamp_ns):
        """Answer a re-sent sample (the plant timed out waiting) with the same command again."""
        if self._last_stamp_ns is None or stamp_ns > self._last_stamp_ns:
            return False
        if stamp_ns == self._last_stamp_ns:
            self._cmd_pub.publish(self._last_command)
        return True

    def _try_step(self, stamp_ns):
        if stamp_ns not in self._measurements or stamp_ns not in self._references:
            return
        y, p_a, p_b = self._measurements.pop(stamp_ns)
        ref = self._references.pop(stamp_ns)
        # Anything older than this instant can no longer be answered.
        for pending in (self._measurements, self._references):
            for old in [k for k in pending if k < stamp_ns]:
                del pending[old]
        with self._lock:
            step = self.loop.step(y, ref, (p_a, p_b), now=time.monotonic())
            cmd = self._cmd_codec.encode(stamp_ns, voltage=step.voltage, u=step.u,
                                         saturated=step.saturated, fault=bool(step.fault))
            self._last_stamp_ns = stamp_ns
            self._last_command = cmd
            revision = self.gains_revision
        self._cmd_pub.publish(cmd)
        # The internal signals cost a message per step: only built when someone listens.
        if self._state_pub.get_subscription_count():
            self._publish_state(stamp_ns, ref, y, step, revision)

    def _publish_state(self, stamp_ns, ref, y, step, revision):
        # Built every step a subscriber (or a recording) listens: kept to plain values and
        # one encode call (numpy's tolist() rather than a float() per element).
        out = step.output
        if out is not None:
            self._internals = (*out.x_hat.tolist(), out.z1, out.z2, out.z3, out.s,
                               out.tau_hat.tolist(), out.b_hat, out.u_unsat,
                               out.gains_fingerprint)
        pe, ve, ae, z1, z2, z3, s, tau_hat, b_hat, u_unsat, gains_hash = self._internals
        self._state_pub.publish(self._state_codec.encode(
            stamp_ns, controller=self.controller_type, estimator=self.estimator_type,
            reference_position=ref.position, measured_position=y, position_estimate=pe,
            velocity_estimate=ve, acceleration_estimate=ae, z1=z1, z2=z2, z3=z3, s=s,
            tau_hat=tau_hat, b_hat=b_hat, u_unsaturated=u_unsat, u_applied=step.u,
            saturated=bool(step.saturated), gains_hash=gains_hash, gains_revision=revision,
            fault=bool(step.fault), fault_reason=step.fault))


def main(args=None):
    """Run the controller as its own process."""
    run_node(AbsmcControllerNode, args)


if __name__ == '__main__':
    main()
