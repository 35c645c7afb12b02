"""ROS helpers: composed nodes sharing one /clock subscription still follow sim time."""

import pytest

pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from pneumatic_servo_control.ros.runner import share_sim_time  # noqa: E402
from pneumatic_servo_control.ros.stamps import ns_to_stamp  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402


def test_shared_clock_subscription_drives_every_node():
    with RosHarness() as ros:
        sim = [Parameter('use_sim_time', value=True)]
        nodes = [ros.node(f'n{i}', parameter_overrides=sim) for i in range(3)]
        wall = ros.node('wall')  # not on sim time: left alone
        driver = ros.node('driver')
        assert wall.count_subscribers('/clock') == 3
        assert share_sim_time(nodes + [wall]) == 2
        assert wall.count_subscribers('/clock') == 1
        pub = driver.create_publisher(Clock, '/clock', 10)
        assert ros.spin_until(lambda: pub.get_subscription_count() == 1)
        pub.publish(Clock(clock=ns_to_stamp(5_250_000_000)))
        assert ros.spin_until(lambda: all(n.get_clock().now().nanoseconds == 5_250_000_000
                                          for n in nodes))
        assert all(n.get_parameter('use_sim_time').value for n in nodes)
        assert wall.get_clock().now().nanoseconds > 10 ** 18  # still the system clock


def test_concurrent_processes_get_disjoint_domain_ranges_and_ids_rotate():
    import subprocess
    import sys

    from pneumatic_servo_control.ros import testing
    ours = [testing.unique_domain_id() for _ in range(testing.DOMAINS_PER_SLOT)]
    assert len(set(ours)) == testing.DOMAINS_PER_SLOT  # no reuse within one turn
    assert all(1 <= d <= testing.DOMAIN_SLOTS * testing.DOMAINS_PER_SLOT for d in ours)
    other = subprocess.run(
        [sys.executable, '-c', 'from pneumatic_servo_control.ros.testing import unique_domain_id;'
         'print(" ".join(str(unique_domain_id()) for _ in range(40)))'],
        capture_output=True, text=True, check=True).stdout.split()
    assert not set(ours) & {int(d) for d in other}
