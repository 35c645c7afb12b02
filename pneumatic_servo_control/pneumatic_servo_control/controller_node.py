"""ABSMC controller node: a thin ROS wrapper that owns one core controller object.

For each sampling instant it waits for the measurement and the reference with the same stamp,
calls the core (`OutputFeedbackController.step`: estimator, then the law of eqs. 16-17),
and publishes the valve command stamped with that instant, plus the law's internal signals.
All gains are ROS parameters validated as a whole set (Theorem 1 included) before they are
applied; a refused change keeps the previous gains in force and the loop running.

Topics (relative names):
    subscribes ``measurement`` (Measurement), ``reference`` (Reference)
    publishes  ``valve_command`` (ValveCommand), ``controller_state`` (ControllerState)
"""

import math

from pneumatic_servo_msgs.msg import ControllerState, Measurement, Reference, ValveCommand
from rclpy.node import Node

from pneumatic_servo_control.core.controller import VALVE_CENTRE
from pneumatic_servo_control.core.parameters import (build_controller, CONTROLLER_PARAMETERS,
                                                     gains_from_values, options_from_values,
                                                     PRESETS, structural,
                                                     validate_controller_parameters)
from pneumatic_servo_control.core.references import ReferenceSample, STROKE_MAX, STROKE_MIN
from pneumatic_servo_control.fast_cdr import get_codec
from pneumatic_servo_control.ros_parameters import DeclaredParameters, describe
from pneumatic_servo_control.ros_util import loop_qos, ns_to_stamp, run_node

PRESET_PARAMETER = structural(
    'preset', 'string', 'default', '', 'Gain preset giving the defaults of every other '
    'parameter; values from a params file still override it', choices=tuple(sorted(PRESETS)))


class AbsmcControllerNode(Node):
    """Owns one `OutputFeedbackController`; pairs measurement and reference by stamp."""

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
        self._params = DeclaredParameters(
            self, CONTROLLER_PARAMETERS, defaults=PRESETS[preset],
            validate=validate_controller_parameters, on_applied=self._apply)
        self.period = self._params.values['control.period']
        self._measurements = {}
        self._references = {}
        self._last_stamp_ns = None
        self._last_command = None
        self._started = False
        self.fault_reason = ''
        self.steps = 0
        self._meas_codec = get_codec(Measurement)
        self._ref_codec = get_codec(Reference)
        self._cmd_codec = get_codec(ValveCommand)
        self._state = ControllerState()
        self._state.controller = 'absmc'
        self._state.estimator = self._params.values['estimator.type']
        self._cmd_pub = self.create_publisher(ValveCommand, 'valve_command', loop_qos())
        self._state_pub = self.create_publisher(ControllerState, 'controller_state', loop_qos())
        # Raw (serialized) messages on the loop topics: see fast_cdr for why.
        self.create_subscription(Measurement, 'measurement', self._on_measurement, loop_qos(),
                                 raw=True)
        self.create_subscription(Reference, 'reference', self._on_reference, loop_qos(),
                                 raw=True)
        self.get_logger().info(
            f'ABSMC preset {preset!r}, estimator {self._state.estimator!r}, gains '
            f'{self.controller.law.gains.fingerprint()}')

    # -- parameters -----------------------------------------------------------------------
    def _apply(self, values):
        """Swap in an accepted parameter set; adaptive estimates are kept."""
        if self.controller is None:
            self.controller = build_controller(values)
        else:
            self.controller.law.set_gains(gains_from_values(values))
            self.controller.law.set_options(options_from_values(values))
            self.get_logger().info(
                f'gains applied: {self.controller.law.gains.fingerprint()} '
                f'(revision {self.gains_revision + 1})')
        self.gains_revision += 1

    # -- loop -----------------------------------------------------------------------------
    def _on_measurement(self, raw):
        msg = self._meas_codec.decode(raw)
        stamp_ns = msg.stamp_ns
        if self._answer_duplicate(stamp_ns):
            return
        self._measurements[stamp_ns] = msg.position
        self._try_step(stamp_ns)

    def _on_reference(self, raw):
        msg = self._ref_codec.decode(raw)
        stamp_ns = msg.stamp_ns
        if self._answer_duplicate(stamp_ns):
            return
        self._references[stamp_ns] = ReferenceSample(
            t=msg.time, position=msg.position, velocity=msg.velocity,
            acceleration=msg.acceleration, jerk=msg.jerk)
        self._try_step(stamp_ns)

    def _answer_duplicate(self, stamp_ns):
        """A re-sent sample (the plant timed out waiting) gets the same answer again."""
        if self._last_stamp_ns is None or stamp_ns > self._last_stamp_ns:
            return False
        if stamp_ns == self._last_stamp_ns:
            self._cmd_pub.publish(self._last_command)
        return True

    def _try_step(self, stamp_ns):
        if stamp_ns not in self._measurements or stamp_ns not in self._references:
            return
        y = self._measurements.pop(stamp_ns)
        ref = self._references.pop(stamp_ns)
        # Anything older than this instant can no longer be answered.
        for pending in (self._measurements, self._references):
            for old in [k for k in pending if k < stamp_ns]:
                del pending[old]
        controller = self.controller
        if not self._started:
            controller.reset(ref.position)
            self._started = True
        if not self.fault_reason and not (math.isfinite(y) and STROKE_MIN - 0.01 <= y
                                          <= STROKE_MAX + 0.01):
            self.fault_reason = f'measurement {y!r} m is not finite or outside the stroke'
            self.get_logger().error(f'fault latched, valve to centre: {self.fault_reason}')
        out = None
        if not self.fault_reason:
            try:
                out = controller.step(y, ref, self.period)
            except ValueError as exc:  # the law refuses a non-finite command
                self.fault_reason = f'control step failed: {exc}'
                self.get_logger().error(f'fault latched, valve to centre: {self.fault_reason}')
        u = 0.0 if out is None else float(out.u)
        saturated = out is not None and bool(out.saturated)
        cmd = self._cmd_codec.encode(stamp_ns, voltage=VALVE_CENTRE + u, u=u,
                                     saturated=saturated, fault=bool(self.fault_reason))
        self._cmd_pub.publish(cmd)
        self._last_stamp_ns = stamp_ns
        self._last_command = cmd
        self.steps += 1
        # The internal signals cost a message per step: only built when someone listens.
        if self._state_pub.get_subscription_count():
            self._publish_state(stamp_ns, ref, y, out, u, saturated)

    def _publish_state(self, stamp_ns, ref, y, out, u, saturated):
        state = self._state
        if out is not None:
            x_hat = out.x_hat
            state.position_estimate = float(x_hat[0])
            state.velocity_estimate = float(x_hat[1])
            state.acceleration_estimate = float(x_hat[2])
            state.z1, state.z2, state.z3 = float(out.z1), float(out.z2), float(out.z3)
            state.s = float(out.s)
            state.tau_hat = [float(v) for v in out.tau_hat]
            state.b_hat = float(out.b_hat)
            state.u_unsaturated = float(out.u_unsat)
            state.gains_hash = out.gains_fingerprint
        ns_to_stamp(stamp_ns, state.header.stamp)
        state.reference_position = float(ref.position)
        state.measured_position = float(y)
        state.u_applied = u
        state.saturated = saturated
        state.gains_revision = self.gains_revision
        state.fault = bool(self.fault_reason)
        state.fault_reason = self.fault_reason
        self._state_pub.publish(state)


def main(args=None):
    """Run the controller as its own process."""
    run_node(AbsmcControllerNode, args)


if __name__ == '__main__':
    main()
