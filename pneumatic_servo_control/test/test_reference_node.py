"""One node: the reference generator publishes y_m for each measurement's stamp."""

import math

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import Measurement, Reference  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.core.references import (InfeasibleReferenceError,  # noqa: E402
                                                     SineReference)
from pneumatic_servo_control.reference_node import ReferenceGenerator  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.stamps import ns_to_stamp  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402


def test_reference_follows_measurement_stamps():
    with RosHarness() as ros:
        ros.add(ReferenceGenerator(context=ros.context))
        driver = ros.node('driver')
        got = []
        driver.create_subscription(Reference, 'reference', got.append, loop_qos())
        pub = driver.create_publisher(Measurement, 'measurement', loop_qos())
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 1
                              and driver.count_publishers('reference') >= 1)
        stamps = [10_000_000_000, 10_010_000_000, 10_500_000_000]  # first stamp = t 0
        for ns in stamps:
            msg = Measurement(position=0.2)
            msg.header.stamp = ns_to_stamp(ns)
            pub.publish(msg)
        assert ros.spin_until(lambda: len(got) == 3)
        expected = SineReference()
        for msg, ns in zip(got, stamps):
            t = (ns - stamps[0]) / 1e9
            ref = expected.evaluate(t)
            assert msg.header.stamp == ns_to_stamp(ns)
            assert msg.time == t and msg.signal == 'sine'
            assert (msg.position, msg.velocity, msg.acceleration, msg.jerk) == (
                ref.position, ref.velocity, ref.acceleration, ref.jerk)
        assert math.isclose(got[2].position, 0.225 + 0.167475 * math.sin(math.pi / 4))


def test_infeasible_reference_is_refused_at_start():
    with RosHarness() as ros:
        with pytest.raises(InfeasibleReferenceError, match='s_curve'):
            ReferenceGenerator(context=ros.context, parameter_overrides=[
                Parameter('signal', value='s_curve'),
                Parameter('s_curve.variant', value='paper'),
                Parameter('duration', value=20.0)])
        with pytest.raises(InfeasibleReferenceError, match='multi_sine'):
            ReferenceGenerator(context=ros.context, parameter_overrides=[
                Parameter('signal', value='multi_sine'),
                Parameter('multi_sine.amplitude', value=0.167475)])
