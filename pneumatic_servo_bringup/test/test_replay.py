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
        assert ros.spin_until(lambda: player.index >= 1000, timeout=20.0), (
            player.index, player.published, player.refused, player.done_future.done())
        halfway = time.monotonic() - start
        assert ros.spin_until(lambda: player.done_future.done(), timeout=20.0)
        total = time.monotonic() - start
    # 1000 clock ticks = 10 s sim = 0.25 s wall at 40x; all 2000 = 0.5 s. Paced playback is
    # never early; how late it is depends on the machine's load, which is for bench/, not
    # for a pass/fail test.
    assert halfway >= 0.24
    assert total >= 0.49


def test_missing_bag_and_unknown_topic_are_clean_errors(recorded, tmp_path, capsys):
    from pneumatic_servo_bringup import replay
    bag, _ = recorded
    assert replay.main([str(tmp_path / 'missing')]) == 2
    assert 'no such file or directory' in capsys.readouterr().err
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not a bag at all')
    assert replay.main([str(junk)]) == 2
    assert 'not an MCAP file' in capsys.readouterr().err
    assert replay.main([str(bag), '--topics', '/measurment']) == 2
    err = capsys.readouterr().err
    assert 'no topic /measurment in the bag; it has' in err and '/measurement' in err


def test_a_type_is_imported_only_when_installed_and_as_recorded(recorded):
    from pneumatic_servo_bringup.mcap_records import Schema
    from pneumatic_servo_bringup.replay import message_class, ReplayError
    from pneumatic_servo_bringup.typestore import project_typestore
    from std_msgs.msg import String
    known = project_typestore()
    text = known.generate_msgdef('std_msgs/msg/String', ros_version=2)[0]
    assert message_class('std_msgs/msg/String', Schema(1, 'std_msgs/msg/String', 'ros2msg',
                                                       text.encode()), known) is String
    with pytest.raises(ReplayError, match='not a ROS 2 message type known here'):
        message_class('this/msg/Zen', Schema(1, 'this/msg/Zen', 'ros2msg', b'string data'),
                      known)
    with pytest.raises(ReplayError, match='otherwise than the installed'):
        message_class('std_msgs/msg/String', Schema(1, 'std_msgs/msg/String', 'ros2msg',
                                                    b'int32 data'), known)


def test_loop_inputs_are_not_replayed_onto_a_rig_driver(recorded):
    from pneumatic_servo_msgs.msg import ValveCommand

    from pneumatic_servo_bringup.graph import RIG_DRIVER
    bag, _ = recorded
    with RosHarness() as ros:
        driver = ros.node(RIG_DRIVER.name)
        heard = []
        driver.create_subscription(ValveCommand, '/valve_command', heard.append, 10)
        player = ros.add(BagPlayer(bag, rate=0.0, context=ros.context,
                                   topics=['/valve_command', '/clock']))
        assert ros.spin_until(lambda: player.done_future.done(), timeout=20.0)
        assert player.refused and '/rig_driver' in player.refused
        assert player.published == 0 and heard == []
        allowed = ros.add(BagPlayer(bag, rate=0.0, context=ros.context, allow_rig=True,
                                    topics=['/clock'], node_name='player2'))
        assert ros.spin_until(lambda: allowed.done_future.done(), timeout=20.0)
        assert allowed.refused is None and allowed.published == allowed.total > 0
