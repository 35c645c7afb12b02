"""The start gate: a node subscribes to its inputs only once its output reaches its readers."""

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import Measurement, Reference, ValveCommand  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.reference_node import ReferenceGenerator  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.start_gate import StartGate  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402


def _readers(ros, name, msg_type, topic, n):
    """``n`` nodes, each with one subscription to ``topic``."""
    nodes = []
    for i in range(n):
        node = ros.node(f'{name}_{i}')
        node.create_subscription(msg_type, topic, lambda msg: None, loop_qos())
        nodes.append(node)
    return nodes


def test_reference_generator_subscribes_only_once_both_readers_are_matched():
    with RosHarness() as ros:
        generator = ros.add(ReferenceGenerator(context=ros.context, parameter_overrides=[
            Parameter('start.subscribers', value=2)]))
        probe = ros.node('probe')
        ros.spin_for(0.3)
        assert not generator.start_gate.joined
        assert probe.count_subscribers('measurement') == 0
        _readers(ros, 'reader', Reference, 'reference', 1)
        ros.spin_for(0.3)
        assert not generator.start_gate.joined  # one of two
        _readers(ros, 'reader_b', Reference, 'reference', 1)
        assert ros.spin_until(lambda: generator.start_gate.joined)
        assert ros.spin_until(lambda: probe.count_subscribers('measurement') == 1)


def test_controller_subscribes_once_valve_command_is_matched_and_at_once_with_zero():
    with RosHarness() as ros:
        gated = ros.add(AbsmcControllerNode(context=ros.context, namespace='/gated',
                                            parameter_overrides=[
                                                Parameter('start.subscribers', value=1)]))
        ungated = ros.add(AbsmcControllerNode(context=ros.context, namespace='/ungated'))
        probe = ros.node('probe')
        assert ungated.start_gate.joined  # the default: no gate
        ros.spin_for(0.3)
        assert not gated.start_gate.joined
        assert probe.count_subscribers('/gated/measurement') == 0
        assert probe.count_subscribers('/gated/reference') == 0
        plant = ros.node('plant', namespace='/gated')
        plant.create_subscription(ValveCommand, 'valve_command', lambda msg: None, loop_qos())
        assert ros.spin_until(lambda: gated.start_gate.joined)
        assert ros.spin_until(lambda: probe.count_subscribers('/gated/measurement') == 1
                              and probe.count_subscribers('/gated/reference') == 1)


def test_gate_joins_after_its_timeout_with_a_warning():
    with RosHarness() as ros:
        node = ros.node('lonely')
        pub = node.create_publisher(Measurement, 'nobody_listens', loop_qos())
        joined = []
        warnings = []
        node.get_logger().warning = warnings.append  # what the gate logs
        gate = StartGate(node, pub, 1, 0.2, lambda: joined.append(True))
        assert not gate.joined
        assert ros.spin_until(lambda: gate.joined, timeout=5.0)
        assert joined == [True]
        ros.spin_for(0.1)
        assert joined == [True]  # once only
        assert len(warnings) == 1 and '0 of 1' in warnings[0] and 'nobody_listens' in warnings[0]
