"""
Reference generator node: publishes y_m and its first three derivatives.

It is driven by the measurement stream, not by a timer: for every measurement stamped t_k it
publishes the reference for t_k with the same stamp. That is what lockstep sim time needs
(timers on sim time skip missed periods), and on the real rig it aligns the reference with
the sampling instants. Reference time is measured from the first measurement's stamp.

Topics (relative, so they can be namespaced and remapped):
    subscribes ``measurement`` (pneumatic_servo_msgs/Measurement; a payload that does not
               decode is dropped, counted in ``dropped_messages`` and logged); with
               ``start.subscribers`` > 0 only once reference has matched that many readers
               (``ros.start_gate``)
    publishes  ``reference`` (pneumatic_servo_msgs/Reference)
"""

from pneumatic_servo_control.core.references import reference_from_values
from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.ros.start_gate import StartGate
from pneumatic_servo_control.schema.reference import REFERENCE_PARAMETERS
from pneumatic_servo_msgs.msg import Measurement, Reference
from rclpy.node import Node


class ReferenceGenerator(Node):
    """Publishes the reference for each measurement's stamp."""

    def __init__(self, **kwargs):
        super().__init__('reference_generator', **kwargs)
        self._params = DeclaredParameters(self, REFERENCE_PARAMETERS)
        values = self._params.values
        self.signal = reference_from_values(values)
        # Refuse, never clip: raises InfeasibleReferenceError naming the time and the bound.
        self.signal.check_feasible(values['duration'])
        self._t0_ns = None
        # Raw (serialized) messages on the loop topics: see ros.cdr for why; payloads that
        # do not decode are dropped and counted (ros.raw_subscription).
        self._ref_codec = get_codec(Reference)
        self._pub = self.create_publisher(Reference, 'reference', loop_qos())
        self.dropped_messages = DroppedMessages(self.get_logger())
        # Subscribes to measurement once reference has matched its readers (ros.start_gate).
        self.start_gate = StartGate(self, self._pub, values['start.subscribers'],
                                    values['start.timeout'], self._join_loop)
        self.get_logger().info(f'reference {self.signal.description}, checked feasible for '
                               f"{values['duration']:g} s")

    def _join_loop(self):
        subscribe_decoded(self, Measurement, 'measurement', self._on_measurement, loop_qos(),
                          self.dropped_messages)

    def _on_measurement(self, msg):
        stamp_ns = msg.stamp_ns
        if self._t0_ns is None:
            self._t0_ns = stamp_ns
        t = (stamp_ns - self._t0_ns) / 1e9
        ref = self.signal.evaluate(t)
        self._pub.publish(self._ref_codec.encode(
            stamp_ns, position=float(ref.position), velocity=float(ref.velocity),
            acceleration=float(ref.acceleration), jerk=float(ref.jerk), time=t,
            signal=self.signal.name))


def main(args=None):
    """Run the reference generator as its own process."""
    run_node(ReferenceGenerator, args)


if __name__ == '__main__':
    main()
