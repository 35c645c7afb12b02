"""
A test stand-in for the plant and the reference generator of one controller node.

    with RosHarness() as ros:
        controller = ros.add(AbsmcControllerNode(context=ros.context))
        driver = LoopDriver(ros, offset=0.001)
        command, state = driver.step()          # sample 0: measurement, reference, answer

Sample k is stamped k * period. :meth:`LoopDriver.step` publishes its measurement and its
reference and spins until the controller has answered that stamp (a new ValveCommand, and
its ControllerState); every command and state is kept in arrival order.
"""

import typing

from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.stamps import ns_to_stamp, stamp_to_ns
from pneumatic_servo_msgs.msg import ControllerState, Measurement, Reference, ValveCommand
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import Header
from std_srvs.srv import Trigger

PERIOD_NS = 10_000_000


def _at_rest(position):
    return lambda t: (position, 0.0, 0.0, 0.0)


class Answer(typing.NamedTuple):
    """The controller's answer to one sample."""

    command: ValveCommand
    state: ControllerState


class LoopDriver:
    """
    Plays plant and reference generator for the controller node ``controller``.

    Args:
        ros: a :class:`~pneumatic_servo_control.ros.testing.RosHarness`.
        reference: t (s) -> (position, velocity, acceleration, jerk) of the reference, SI
            (default: at rest at mid-stroke).
        offset: the measured position is the reference's plus this, m.
        period_ns: the sampling period, ns.
        controller: the controller node's name (for its services and parameters).

    """

    def __init__(self, ros, reference=None, offset=0.0, period_ns=PERIOD_NS,
                 controller='absmc_controller'):
        self.ros = ros
        self.node = ros.node('driver')
        self.reference = reference or _at_rest(0.225)
        self.offset = offset
        self.period_ns = period_ns
        self.controller = controller
        self.commands = []
        self.states = []
        self.k = 0
        self.meas_pub = self.node.create_publisher(Measurement, 'measurement', loop_qos())
        self.ref_pub = self.node.create_publisher(Reference, 'reference', loop_qos())
        self.node.create_subscription(ValveCommand, 'valve_command', self.commands.append,
                                      loop_qos())
        self.node.create_subscription(ControllerState, 'controller_state', self.states.append,
                                      loop_qos())
        assert ros.spin_until(lambda: self.meas_pub.get_subscription_count() >= 1
                              and self.ref_pub.get_subscription_count() >= 1
                              and self.node.count_publishers('valve_command') >= 1
                              and self.node.count_publishers('controller_state') >= 1), \
            'the controller node did not match the driver'

    def send(self, position=None):
        """Publish sample k's measurement and reference (position: default reference + offset)."""
        stamp_ns = self.k * self.period_ns
        t = stamp_ns / 1e9
        ym, dym, ddym, dddym = self.reference(t)
        header = Header(stamp=ns_to_stamp(stamp_ns))
        y = ym + self.offset if position is None else position
        self.meas_pub.publish(Measurement(position=y, sequence=self.k, header=header))
        self.ref_pub.publish(Reference(position=ym, velocity=dym, acceleration=ddym,
                                       jerk=dddym, time=t, header=header))
        return stamp_ns

    def step(self, position=None, timeout=5.0):
        """
        Send sample k, wait for its answer, move on to k + 1; return the :class:`Answer`.

        A re-sent sample (``k`` moved back) is answered by a new copy of its command; its
        state is the one already received.
        """
        seen = len(self.commands)
        stamp_ns = self.send(position)
        assert self.ros.spin_until(lambda: self._command(stamp_ns, seen) is not None
                                   and self._state(stamp_ns) is not None, timeout), \
            f'no answer to sample {self.k}'
        self.k += 1
        return Answer(self._command(stamp_ns, seen), self._state(stamp_ns))

    def run(self, n):
        """Step ``n`` samples; return their answers."""
        return [self.step() for _ in range(n)]

    def state_at(self, k):
        """Return the controller state of sample ``k`` (the last one received)."""
        return self._state(k * self.period_ns)

    def trigger(self, service):
        """Call the controller's Trigger service ``service`` ('reset_fault', ...)."""
        client = self.node.create_client(Trigger, f'/{self.controller}/{service}')
        assert client.wait_for_service(timeout_sec=5.0), service
        return self.ros.wait(client.call_async(Trigger.Request()))

    def parameter_client(self, timeout=10.0):
        """Return a parameter client of the controller node, its services ready."""
        client = AsyncParameterClient(self.node, self.controller)
        assert client.wait_for_services(timeout_sec=timeout)
        return client

    def _command(self, stamp_ns, after=0):
        for msg in reversed(self.commands[after:]):
            if stamp_to_ns(msg.header.stamp) == stamp_ns:
                return msg
        return None

    def _state(self, stamp_ns):
        for msg in reversed(self.states):
            if stamp_to_ns(msg.header.stamp) == stamp_ns:
                return msg
        return None
