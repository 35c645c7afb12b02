"""One node: the ABSMC controller, driven over topics and tuned through its parameter services."""

import math

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.ros.loop_driver import LoopDriver  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_control.schema.controller import CONTROLLER_PARAMETERS  # noqa: E402

GAINS = [s.name for s in CONTROLLER_PARAMETERS if s.name.startswith('gains.')]


@pytest.fixture
def loop():
    with RosHarness() as ros:
        controller = ros.add(AbsmcControllerNode(context=ros.context))
        driver = LoopDriver(ros)
        yield ros, controller, driver, driver.parameter_client()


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
    answers = driver.run(5)
    assert all(math.isfinite(a.command.voltage) for a in answers)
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
    cmd = driver.step(position=math.nan).command
    assert cmd.fault and cmd.voltage == 5.0
    cmd = driver.step(position=0.225).command  # latched: stays at centre
    assert cmd.fault and cmd.voltage == 5.0
    assert 'not finite' in driver.states[-1].fault_reason


def test_repeated_sample_gets_the_same_answer_without_a_second_step(loop):
    ros, controller, driver, _ = loop
    driver.run(3)
    steps = controller.steps
    first = driver.commands[-1]
    driver.k -= 1  # send sample 2 again
    again = driver.step().command
    assert again is not first and again.header.stamp == first.header.stamp
    assert again.voltage == first.voltage
    assert controller.steps == steps
