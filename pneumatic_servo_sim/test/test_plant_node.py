"""One node: the plant simulator in lockstep, driven by a test node playing the controller."""

import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import Measurement, PlantState, ValveCommand  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.stamps import stamp_to_ns  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.plant_node import PlantSimulator  # noqa: E402


@pytest.fixture(params=['linear', 'nonlinear'])
def rig(request):
    with RosHarness() as ros:
        driver = ros.node('driver')
        got = {'meas': [], 'clock': [], 'truth': []}
        driver.create_subscription(Measurement, 'measurement', got['meas'].append, loop_qos())
        driver.create_subscription(PlantState, 'plant_state', got['truth'].append, loop_qos())
        driver.create_subscription(Clock, '/clock', got['clock'].append,
                                   QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        pub = driver.create_publisher(ValveCommand, 'valve_command', loop_qos())
        plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('lockstep.expected_subscribers', value=1),
            Parameter('lockstep.step_timeout', value=0.1),
            Parameter('duration', value=0.05), Parameter('seed', value=3),
            Parameter('model', value=request.param)]))
        yield ros, plant, pub, got


def _answer(pub, meas, voltage=5.3):
    cmd = ValveCommand(voltage=voltage, u=voltage - 5.0)
    cmd.header.stamp = meas.header.stamp
    pub.publish(cmd)


def test_lockstep_waits_for_each_command_and_owns_clock(rig):
    ros, plant, pub, got = rig
    assert ros.spin_until(lambda: len(got['meas']) >= 1)
    first = got['meas'][0]
    assert stamp_to_ns(first.header.stamp) == 0 and first.sequence == 0
    ros.spin_for(0.05)
    assert plant.k == 0  # nothing moves without an answer
    for k in range(5):
        assert ros.spin_until(lambda: any(m.sequence == k for m in got['meas']))
        meas = [m for m in got['meas'] if m.sequence == k][-1]
        assert stamp_to_ns(meas.header.stamp) == k * 10_000_000
        _answer(pub, meas, voltage=6.0)  # past the valve's dead band (0.6 V above 5 V)
        assert ros.spin_until(lambda: plant.k == k + 1 or plant.done)
    assert plant.done and plant.k == 5
    assert ros.spin_until(lambda: len(got['clock']) >= 5)
    assert [stamp_to_ns(c.clock) for c in got['clock']][:5] == [0, 10**7, 2 * 10**7, 3 * 10**7,
                                                               4 * 10**7]
    truth = got['truth'][-1]
    assert truth.model == plant.model
    if plant.model == 'linear':
        assert truth.velocity > 0.0  # 1 V of command pushes towards +y
    else:  # the chambers: A fills, B empties under +1 V, within supply and atmosphere
        first = got['truth'][0]
        assert truth.pressure_a > first.pressure_a and truth.pressure_b < first.pressure_b
        assert 1.0e5 < truth.pressure_b < truth.pressure_a < 7.1e5


def test_default_plant_is_the_nonlinear_rig():
    with RosHarness() as ros:
        plant = ros.add(PlantSimulator(context=ros.context))
        assert plant.model == 'nonlinear'


def test_missing_answer_resends_the_same_sample_and_counts_it(rig):
    ros, plant, pub, got = rig
    assert ros.spin_until(lambda: len(got['meas']) >= 1)
    assert ros.spin_until(lambda: len(got['meas']) >= 3, timeout=2.0)
    assert plant.missed_answers >= 2
    # The re-sent samples are the same sample: same stamp, same measured value.
    assert {m.sequence for m in got['meas']} == {0}
    assert len({m.position for m in got['meas']}) == 1
    _answer(pub, got['meas'][-1])
    assert ros.spin_until(lambda: plant.k == 1)
    # An answer to an old stamp is not applied twice.
    _answer(pub, got['meas'][0])
    ros.spin_for(0.05)
    assert plant.k == 1


def test_a_stall_of_the_process_itself_is_no_missed_answer(rig, monkeypatch):
    ros, plant, pub, got = rig
    assert ros.spin_until(lambda: len(got['meas']) >= 1)
    sent = plant._sent_wall
    now = [sent]
    monkeypatch.setattr(time, 'monotonic', lambda: now[0])
    plant._last_watch = sent
    # The process stalled for 10 step timeouts: the first tick after it is not a miss.
    now[0] = sent + 1.0
    plant._lockstep_watchdog()
    assert plant.missed_answers == 0
    # Waiting while running is: ticks every 5 ms past the timeout (0.1 s) count one.
    for _ in range(19):
        now[0] += 0.005
        plant._lockstep_watchdog()
    assert plant.missed_answers == 0
    for _ in range(3):
        now[0] += 0.005
        plant._lockstep_watchdog()
    assert plant.missed_answers == 1


def test_realtime_plant_centres_the_valve_when_the_controller_stops():
    with RosHarness() as ros:
        driver = ros.node('driver')
        truth = []
        driver.create_subscription(PlantState, 'plant_state', truth.append, loop_qos())
        pub = driver.create_publisher(ValveCommand, 'valve_command', loop_qos())
        plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('model', value='linear'),
            Parameter('duration', value=0.0), Parameter('realtime.command_timeout',
                                                        value=0.05)]))
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 1
                              and len(truth) >= 1)
        # The controller commands 5.4 V every period for a while ...
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            pub.publish(ValveCommand(voltage=5.4, u=0.4))
            ros.spin_for(0.01)
        assert any(m.valve_voltage == 5.4 for m in truth)
        timeouts = plant.command_timeouts
        # ... then stops: the valve goes to its centre (how fast is a load-dependent timing,
        # left to the benchmarks; on a loaded machine a slow spin can also time out early).
        assert ros.spin_until(lambda: truth[-1].valve_voltage == 5.0, timeout=2.0)
        assert plant.command_timeouts >= timeouts + 1
        centred = len(truth)
        ros.spin_for(0.1)
        assert all(m.valve_voltage == 5.0 for m in truth[centred:])
        assert len(truth) > centred  # the plant runs on, with the valve centred


def test_realtime_plant_centres_the_valve_on_a_non_finite_command():
    import math
    with RosHarness() as ros:
        driver = ros.node('driver')
        truth = []
        driver.create_subscription(PlantState, 'plant_state', truth.append, loop_qos())
        pub = driver.create_publisher(ValveCommand, 'valve_command', loop_qos())
        plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('model', value='linear'),
            Parameter('duration', value=0.0), Parameter('realtime.command_timeout',
                                                        value=10.0)]))
        assert ros.spin_until(lambda: pub.get_subscription_count() >= 1
                              and len(truth) >= 1)
        pub.publish(ValveCommand(voltage=5.4, u=0.4))
        assert ros.spin_until(lambda: truth[-1].valve_voltage == 5.4)
        for n, value in enumerate([math.nan, math.inf, -math.inf], start=1):
            pub.publish(ValveCommand(voltage=value, u=value))
            assert ros.spin_until(lambda: plant.non_finite_commands == n)
            assert ros.spin_until(lambda: truth[-1].valve_voltage == 5.0)  # centred at once
            pub.publish(ValveCommand(voltage=5.4, u=0.4))  # the next finite one applies
            assert ros.spin_until(lambda: truth[-1].valve_voltage == 5.4)
        assert plant.stats()['non_finite_commands'] == 3 and plant.command_timeouts == 0
        assert all(math.isfinite(m.position) for m in truth)


def test_lockstep_plant_holds_still_while_no_command_comes(rig):
    # Lockstep waits by design: without an answer sim time does not advance, so the
    # valve applies no command at all and the carriage does not move.
    ros, plant, pub, got = rig
    assert ros.spin_until(lambda: len(got['meas']) >= 1)
    before = plant.plant.true_sample()
    # Two step timeouts of 0.1 s waited (however long a loaded machine takes for them).
    assert ros.spin_until(lambda: plant.missed_answers >= 2, timeout=10.0)
    after = plant.plant.true_sample()
    assert plant.k == 0
    assert (after.position, after.velocity) == (before.position, before.velocity)


def test_lockstep_start_waits_for_the_recorder_ready_message():
    from std_msgs.msg import Bool

    from pneumatic_servo_control.ros.qos import ready_qos, READY_TOPIC
    with RosHarness() as ros:
        driver = ros.node('driver')
        got = []
        driver.create_subscription(Measurement, 'measurement', got.append, loop_qos())
        driver.create_publisher(ValveCommand, 'valve_command', loop_qos())
        plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('lockstep.expected_subscribers', value=1),
            Parameter('lockstep.wait_for_recorder', value=True),
            Parameter('lockstep.start_timeout', value=60.0),
            Parameter('duration', value=0.05)]))
        # The graph is connected, but no recorder has said it is ready: no step 0.
        assert ros.spin_until(lambda: plant._meas_pub.get_subscription_count() >= 1)
        ros.spin_for(0.5)
        assert plant.recorder_ready is False and plant.wall_start is None and got == []
        # A late "ready" (latched) is received and lets the run start.
        ready = driver.create_publisher(Bool, READY_TOPIC, ready_qos())
        ready.publish(Bool(data=True))
        assert ros.spin_until(lambda: len(got) >= 1)
        assert plant.recorder_ready is True and got[0].sequence == 0
