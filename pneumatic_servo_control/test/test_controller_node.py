"""One node: the ABSMC controller, driven over topics and tuned through its parameter services."""

import math

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import (ControllerState, Measurement,  # noqa: E402
                                      Reference, ValveCommand)
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.core.parameters import CONTROLLER_PARAMETERS  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.stamps import ns_to_stamp  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402

GAINS = [s.name for s in CONTROLLER_PARAMETERS if s.name.startswith('gains.')]


class Driver:
    """Plays plant and reference generator for the controller: one sample per call."""

    def __init__(self, ros, controller):
        self.ros = ros
        self.node = ros.node('driver')
        self.controller = controller
        self.commands = {}
        self.states = []
        self.k = 0
        self.meas_pub = self.node.create_publisher(Measurement, 'measurement', loop_qos())
        self.ref_pub = self.node.create_publisher(Reference, 'reference', loop_qos())
        self.node.create_subscription(ValveCommand, 'valve_command',
                                      lambda m: self.commands.__setitem__(
                                          m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec,
                                          m), loop_qos())
        self.node.create_subscription(ControllerState, 'controller_state',
                                      self.states.append, loop_qos())
        assert ros.spin_until(lambda: self.meas_pub.get_subscription_count() >= 1
                              and self.ref_pub.get_subscription_count() >= 1
                              and self.node.count_publishers('valve_command') >= 1)

    def step(self, position=0.225, reference=0.225):
        """Send sample k and wait for the command stamped with it."""
        stamp_ns = self.k * 10_000_000
        stamp = ns_to_stamp(stamp_ns)
        self.meas_pub.publish(Measurement(position=position, sequence=self.k,
                                          header=_header(stamp)))
        self.ref_pub.publish(Reference(position=reference, time=stamp_ns / 1e9,
                                       header=_header(stamp)))
        assert self.ros.spin_until(lambda: stamp_ns in self.commands, timeout=5.0), \
            f'no command for sample {self.k}'
        self.k += 1
        return self.commands[stamp_ns]

    def run(self, n):
        return [self.step() for _ in range(n)]


def _header(stamp):
    from std_msgs.msg import Header
    return Header(stamp=stamp)


@pytest.fixture
def loop():
    with RosHarness() as ros:
        controller = ros.add(AbsmcControllerNode(context=ros.context))
        driver = Driver(ros, controller)
        client = AsyncParameterClient(driver.node, 'absmc_controller')
        assert client.wait_for_services(timeout_sec=10.0)
        yield ros, controller, driver, client


def _set_atomically(ros, client, **values):
    params = [Parameter(name.replace('__', '.'), value=v) for name, v in values.items()]
    return ros.wait(client.set_parameters_atomically(params)).result


def test_every_gain_is_declared_with_description_unit_and_range(loop):
    ros, _, _, client = loop
    descriptors = ros.wait(client.describe_parameters(GAINS)).descriptors
    assert [d.name for d in descriptors] == GAINS
    specs = {s.name: s for s in CONTROLLER_PARAMETERS}
    for d in descriptors:
        assert d.description, d.name
        assert f'[{specs[d.name].unit}]' in d.description, d.name
        assert len(d.floating_point_range) == 1, d.name
        assert d.floating_point_range[0].from_value < d.floating_point_range[0].to_value
        assert not d.read_only
    assert len(GAINS) == 10  # c1..c4, k1, k2, beta1..3, lambda


def test_theorem1_violation_is_refused_and_loop_keeps_previous_gains(loop):
    ros, controller, driver, client = loop
    driver.run(5)
    before = driver.states[-1].gains_hash
    revision = driver.states[-1].gains_revision
    c1, c2, k1, k2 = (controller.get_parameter(n).value
                      for n in ('gains.c1', 'gains.c2', 'gains.k1', 'gains.k2'))
    # det Q = c1 c2 c3 + c1 c3 k2 - c1/4 - c3 k1^2/4 < 0 for a small enough c3 > 0.
    c3 = 0.1 * (c1 / 4) / (c1 * c2 + c1 * k2 - k1 ** 2 / 4)
    result = _set_atomically(ros, client, gains__c3=c3)
    assert not result.successful
    assert 'det Q' in result.reason and 'c3' in result.reason
    assert controller.get_parameter('gains.c3').value != c3
    commands = driver.run(5)
    assert all(math.isfinite(c.voltage) for c in commands)
    assert driver.states[-1].gains_hash == before
    assert driver.states[-1].gains_revision == revision


@pytest.mark.parametrize('value, words', [(math.nan, 'nan'), (math.inf, 'inf'),
                                          (-1.0, '-1.0'), (0.0, '> 0')])
def test_non_finite_or_non_positive_gain_is_refused(loop, value, words):
    ros, controller, driver, client = loop
    result = _set_atomically(ros, client, gains__c1=value)
    assert not result.successful
    assert 'c1' in result.reason and words in result.reason
    assert controller.get_parameter('gains.c1').value > 0.0
    driver.run(2)


def test_integer_for_a_double_gain_is_accepted_and_applied(loop):
    ros, controller, driver, client = loop
    driver.run(2)
    before = driver.states[-1].gains_hash
    result = _set_atomically(ros, client, gains__c1=30)  # an INTEGER, as `ros2 param set` sends
    assert result.successful, result.reason
    assert controller.get_parameter('gains.c1').value == 30.0
    assert controller.get_parameter('gains.c1').type_ == Parameter.Type.DOUBLE
    driver.run(2)
    assert driver.states[-1].gains_hash != before
    assert controller.controller.law.gains.c1 == 30.0


def test_atomic_multi_gain_change_reaches_a_set_single_steps_could_not(loop):
    ros, controller, driver, client = loop
    # Lowering c3 alone to 0.001 breaks det Q at c1 = c2 = 60; with c2 raised it holds.
    single = _set_atomically(ros, client, gains__c3=0.001)
    assert not single.successful
    both = _set_atomically(ros, client, gains__c3=0.001, gains__c2=400.0)
    assert both.successful, both.reason
    assert controller.controller.law.gains.c3 == 0.001
    assert controller.controller.law.gains.c2 == 400.0


def test_structural_parameter_is_read_only(loop):
    ros, controller, _, client = loop
    result = _set_atomically(ros, client, estimator__type='hgo')
    assert not result.successful
    assert 'read-only' in result.reason
    assert controller.get_parameter('estimator.type').value == 'model_kf'


def test_non_finite_measurement_latches_fault_with_valve_at_centre(loop):
    _, _, driver, _ = loop
    driver.run(3)
    cmd = driver.step(position=math.nan)
    assert cmd.fault and cmd.voltage == 5.0
    cmd = driver.step(position=0.225)  # latched: stays at centre
    assert cmd.fault and cmd.voltage == 5.0
    assert 'not finite' in driver.states[-1].fault_reason


def test_repeated_sample_gets_the_same_answer_without_a_second_step(loop):
    ros, controller, driver, _ = loop
    driver.run(3)
    steps = controller.steps
    driver.k -= 1  # send sample 2 again
    first = driver.commands.pop(2 * 10_000_000)
    again = driver.step()
    assert again.voltage == first.voltage
    assert controller.steps == steps
