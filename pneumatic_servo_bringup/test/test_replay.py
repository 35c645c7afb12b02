"""Replaying a bag: the evaluator re-run on the replayed topics gets the recorded RMSE."""

import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs.msg')
pytest.importorskip('rosbags')

from pneumatic_servo_bringup.bag_reader import open_bag  # noqa: E402
from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.experiment import run_composed_recorded  # noqa: E402
from pneumatic_servo_bringup.replay import BagPlayer  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness, unique_domain_id  # noqa: E402


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    bag = tmp_path_factory.mktemp('replay') / 's_curve'
    result, _ = run_composed_recorded(experiment_parameters('s_curve'), bag,
                                      domain_id=unique_domain_id())
    return bag, result


def _recorded_online_rmse(bag):
    last = None
    for m in open_bag(bag).messages(topics=['/tracking_error']):
        last = m.msg
    return last.rmse


@pytest.mark.parametrize('rate', [0.0, 20.0])
def test_evaluator_on_replayed_bag_gets_the_recorded_rmse(recorded, rate):
    from rclpy.parameter import Parameter

    from pneumatic_servo_control.evaluator_node import RmseEvaluator
    bag, result = recorded
    # EventsExecutor: the player bursts as fast as it can (see RosHarness).
    with RosHarness(executor_kind='events') as ros:
        evaluator = ros.add(RmseEvaluator(context=ros.context, parameter_overrides=[
            Parameter('use_sim_time', value=True)]))
        player = ros.add(BagPlayer(bag, rate=rate, context=ros.context,
                                   topics=['/measurement', '/reference', '/clock'],
                                   wait_for=['/measurement', '/reference']))
        start = time.monotonic()
        assert ros.spin_until(lambda: player.done_future.done(), timeout=60.0)
        wall = time.monotonic() - start
        assert ros.spin_until(lambda: evaluator.samples >= result['steps'], timeout=10.0)
        assert player.published == 3 * result['steps']
        assert evaluator.rmse.value == result['rmse_m'] == _recorded_online_rmse(bag)
        # the replayed /clock drives the evaluator's sim time
        assert evaluator.get_clock().now().nanoseconds == (result['steps'] - 1) * 10_000_000
        if rate > 0:  # 20 s of sim time at 20x: about one second of wall time
            assert wall >= 19.99 / rate * 0.95


def test_rate_factor_paces_playback(recorded):
    bag, _ = recorded
    with RosHarness() as ros:
        player = ros.add(BagPlayer(bag, rate=40.0, context=ros.context,
                                   topics=['/clock']))
        start = time.monotonic()
        assert ros.spin_until(lambda: player.index >= 1000, timeout=20.0)
        halfway = time.monotonic() - start
        assert ros.spin_until(lambda: player.done_future.done(), timeout=20.0)
        total = time.monotonic() - start
    # 1000 clock ticks = 10 s sim = 0.25 s wall at 40x; all 2000 = 0.5 s. Paced playback is
    # never early; how late it is depends on the machine's load, which is for bench/, not
    # for a pass/fail test.
    assert halfway >= 0.24
    assert total >= 0.49
