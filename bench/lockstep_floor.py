"""
The messaging floor of the lockstep graph: the same messages per step, no computation.

Four rclpy nodes in one context on one EventsExecutor, as the composed graph runs them:

- ``plant``: publishes ``/clock`` (a builtin_interfaces/Time CDR) and ``measurement`` for
  step k, then waits for the ``valve_command`` stamped t_k and sends step k + 1;
- ``reference``: for each measurement publishes the ``reference`` with the same stamp;
- ``controller``: pairs measurement and reference by stamp, publishes ``valve_command``;
- ``evaluator``: pairs measurement and reference by stamp (publishes nothing, as the real
  evaluator publishes ``tracking_error`` only when someone listens).

The three followers run on sim time with one shared ``/clock`` subscription
(``ros.runner.share_sim_time``); every loop topic is a raw subscription decoded by the
project's codecs, on the loop's QoS. No plant, estimator, law, reference signal, fault
supervisor or parameter handling: what is left is what the graph cannot do without. The
composed graph's real-time factor divided by this one's is ``lockstep_floor_ratio``.
"""

import time

from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import make_executor, share_sim_time
from pneumatic_servo_msgs.msg import Measurement, Reference, ValveCommand
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from builtin_interfaces.msg import Time

PERIOD_NS = 10_000_000


class _Plant(Node):
    def __init__(self, context, steps):
        super().__init__('floor_plant', context=context)
        self.steps, self.k, self.done = steps, 0, False
        self.done_future = Future()
        self._clock_codec = get_codec(Time)
        self._meas_codec = get_codec(Measurement)
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', loop_qos(depth=10))
        self._meas_pub = self.create_publisher(Measurement, 'measurement', loop_qos())
        self.cmd_sub = subscribe_decoded(self, ValveCommand, 'valve_command', self._on_command,
                                         loop_qos(), DroppedMessages())

    def send(self):
        stamp_ns = self.k * PERIOD_NS
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        self._clock_pub.publish(self._clock_codec.encode(sec=sec, nanosec=nanosec))
        self._meas_pub.publish(self._meas_codec.encode(
            stamp_ns, position=0.225, sequence=self.k, pressure_a=0.0, pressure_b=0.0))

    def _on_command(self, msg):
        if msg.stamp_ns != self.k * PERIOD_NS:
            return
        self.k += 1
        if self.k >= self.steps:
            self.done = True
            self.done_future.set_result(True)
            return
        self.send()


def _sim_time(context, name):
    return Node(name, context=context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])


class _Reference:
    def __init__(self, context):
        self.node = _sim_time(context, 'floor_reference')
        self._codec = get_codec(Reference)
        self._pub = self.node.create_publisher(Reference, 'reference', loop_qos())
        subscribe_decoded(self.node, Measurement, 'measurement', self._on_measurement,
                          loop_qos(), DroppedMessages())

    def _on_measurement(self, msg):
        self._pub.publish(self._codec.encode(
            msg.stamp_ns, position=0.225, velocity=0.0, acceleration=0.0, jerk=0.0,
            time=msg.stamp_ns / 1e9, signal='sine'))


class _Pairing:
    """Pairs measurement and reference by stamp; ``answer(stamp)`` when both are in."""

    def __init__(self, context, name):
        self.node = _sim_time(context, name)
        self._measurements, self._references = {}, {}
        subscribe_decoded(self.node, Measurement, 'measurement', self._on_measurement,
                          loop_qos(), DroppedMessages())
        subscribe_decoded(self.node, Reference, 'reference', self._on_reference, loop_qos(),
                          DroppedMessages())

    def _on_measurement(self, msg):
        self._measurements[msg.stamp_ns] = msg.position
        self._try(msg.stamp_ns)

    def _on_reference(self, msg):
        self._references[msg.stamp_ns] = msg.position
        self._try(msg.stamp_ns)

    def _try(self, stamp_ns):
        if stamp_ns in self._measurements and stamp_ns in self._references:
            self._measurements.pop(stamp_ns)
            self._references.pop(stamp_ns)
            self.answer(stamp_ns)

    def answer(self, stamp_ns):
        """Nothing to do (the evaluator's pairing)."""


class _Controller(_Pairing):
    def __init__(self, context):
        super().__init__(context, 'floor_controller')
        self._codec = get_codec(ValveCommand)
        self._pub = self.node.create_publisher(ValveCommand, 'valve_command', loop_qos())

    def answer(self, stamp_ns):
        self._pub.publish(self._codec.encode(stamp_ns, voltage=ValveCommand.CENTRE, u=0.0,
                                             saturated=False, fault=False))


def run_floor(steps=2000, domain_id=None, timeout=120.0):
    """Run the floor graph for ``steps`` steps of 10 ms; return its real-time factor."""
    context = Context()
    kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
    rclpy.init(context=context, args=['--ros-args', '--disable-rosout-logs'], **kwargs)
    nodes = []
    try:
        followers = [_Reference(context), _Controller(context),
                     _Pairing(context, 'floor_evaluator')]
        plant = _Plant(context, steps)
        nodes = [f.node for f in followers] + [plant]
        share_sim_time(nodes)
        executor = make_executor(context, kind='events')
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + 30.0
        while (plant._meas_pub.get_subscription_count() < 3
               or plant.cmd_sub.get_publisher_count() < 1) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        start = time.perf_counter()
        plant.send()
        # As the composed graph spins: many callbacks per call, until the run is done.
        executor.spin_until_future_complete(plant.done_future, timeout_sec=timeout)
        wall = time.perf_counter() - start
        if not plant.done:
            raise RuntimeError(f'the floor graph stopped at step {plant.k}')
        return steps * PERIOD_NS * 1e-9 / wall
    finally:
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
