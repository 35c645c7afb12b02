"""No message kills a node: bad payloads from another process, through DDS, on the loop topics.

Each node runs here on a private domain; a separate process (``foreign_publisher``) publishes
raw bytes on its topics, as anyone on the domain could: payloads that do not decode
(random bytes, 4 bytes, truncated, a non-UTF-8 string, a string length past the end,
garbage appended, big-endian), and valid messages with NaN, +-inf or 1e308. After them the
node still runs (no exception left its callbacks: the executor would raise it here), still
answers a valid message, and counted what it dropped; a non-finite value is its loop's
fault, never an exception. The driver's envelope (what a command may do to the valve) is
tested with the driver; here only that malformed bytes do not stop it.
"""

import math
import random

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from builtin_interfaces.msg import Time  # noqa: E402, I100
from .foreign_publisher import ForeignPublisher  # noqa: E402, I100
from pneumatic_servo_msgs.msg import Measurement, Reference, ValveCommand  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.evaluator_node import RmseEvaluator  # noqa: E402
from pneumatic_servo_control.reference_node import ReferenceGenerator  # noqa: E402
from pneumatic_servo_control.ros.cdr import get_codec  # noqa: E402
from pneumatic_servo_control.ros.loop_driver import LoopDriver, PERIOD_NS  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402

MEAS, REF, CMD = get_codec(Measurement), get_codec(Reference), get_codec(ValveCommand)
NON_FINITE = [math.nan, math.inf, -math.inf]


def undecodable(codec, stamp_ns=0, **fields):
    """Payloads of ``codec``'s type that must not decode, by name (the header has a frame_id)."""
    good = codec.encode(stamp_ns, 'ab', **fields)
    nul_at = good.index(b'ab\x00') + 2
    rng = random.Random(13)
    return {
        'random bytes': bytes(rng.randrange(256) for _ in range(len(good))),
        '4-byte payload': good[:4],
        'truncated': good[:len(good) // 2],
        'non-UTF-8 string': good.replace(b'ab\x00', b'\xff\xfe\x00', 1),
        'string length past the end': good[:12] + b'\xff\xff\xff\x7f' + good[16:],
        'string without its NUL': good[:nul_at] + b'!' + good[nul_at + 1:],
        'garbage appended': good + bytes(range(1, 9)),
        'big-endian header': b'\x00\x00' + good[2:],
    }


def test_controller_drops_what_does_not_decode_and_faults_on_non_finite_values():
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        controller = ros.add(AbsmcControllerNode(context=ros.context, parameter_overrides=[
            Parameter('watchdog.measurement_periods', value=0)]))
        driver = LoopDriver(ros)
        driver.run(3)
        bad_meas = undecodable(MEAS, driver.k * PERIOD_NS, position=0.225)
        bad_ref = undecodable(REF, driver.k * PERIOD_NS, position=0.225, signal='sine')
        foreign.publish('/measurement', Measurement, list(bad_meas.values()))
        foreign.publish('/reference', Reference, list(bad_ref.values()))
        dropped = len(bad_meas) + len(bad_ref)
        assert ros.spin_until(lambda: controller.dropped_messages.total >= dropped)
        assert controller.dropped_messages.by_topic == {'/measurement': len(bad_meas),
                                                        '/reference': len(bad_ref)}
        for answer in driver.run(3):  # still answering, and nothing latched
            assert not answer.command.fault
        assert controller.fault_reason == '' and controller.faults == 0

        # A non-finite (or out-of-stroke) measurement, then reference: the loop's fault.
        for topic, value in [('measurement', v) for v in NON_FINITE + [1e308]] + \
                [('reference', v) for v in NON_FINITE]:
            stamp_ns = driver.k * PERIOD_NS
            if topic == 'measurement':
                foreign.publish('/measurement', Measurement, [MEAS.encode(
                    stamp_ns, position=value, sequence=driver.k)])
                driver.ref_pub.publish(_reference(stamp_ns))
            else:
                foreign.publish('/reference', Reference, [REF.encode(
                    stamp_ns, position=value, time=stamp_ns / 1e9, signal='sine')])
                driver.meas_pub.publish(_measurement(stamp_ns, 0.225))
            assert ros.spin_until(lambda: driver._command(stamp_ns) is not None), (topic, value)
            command = driver._command(stamp_ns)
            assert command.fault and command.voltage == ValveCommand.CENTRE, (topic, value)
            assert ('measurement' if topic == 'measurement' else 'non-finite input') in \
                controller.fault_reason, controller.fault_reason
            driver.k += 1
            assert driver.trigger('reset_fault').success
            answer = driver.step()
            assert not answer.command.fault, (topic, value)
        assert controller.faults == len(NON_FINITE) * 2 + 1
        assert controller.dropped_messages.total == dropped


def _measurement(stamp_ns, position):
    from pneumatic_servo_control.ros.stamps import ns_to_stamp
    msg = Measurement(position=position, sequence=stamp_ns // PERIOD_NS)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


def _reference(stamp_ns, position=0.225):
    from pneumatic_servo_control.ros.stamps import ns_to_stamp
    msg = Reference(position=position, time=stamp_ns / 1e9, signal='sine')
    msg.header.stamp = ns_to_stamp(stamp_ns)
    return msg


class _StandIn:
    """Publishes measurements and references, keeps what comes back on the given topics."""

    def __init__(self, ros, listen):
        self.node = ros.node('stand_in')
        self.got = {}
        for topic, msg_class in listen.items():
            self.got[topic] = []
            self.node.create_subscription(msg_class, topic, self.got[topic].append, loop_qos())
        self.meas = self.node.create_publisher(Measurement, 'measurement', loop_qos())
        self.ref = self.node.create_publisher(Reference, 'reference', loop_qos())
        self.cmd = self.node.create_publisher(ValveCommand, 'valve_command', loop_qos())


def test_evaluator_drops_what_does_not_decode_and_leaves_non_finite_samples_out():
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        from pneumatic_servo_msgs.msg import TrackingError
        evaluator = ros.add(RmseEvaluator(context=ros.context, parameter_overrides=[
            Parameter('window_start', value=0.0), Parameter('window_end', value=10.0)]))
        stand_in = _StandIn(ros, {'tracking_error': TrackingError})
        errors = stand_in.got['tracking_error']
        assert ros.spin_until(lambda: stand_in.meas.get_subscription_count()
                              and stand_in.ref.get_subscription_count()
                              and stand_in.node.count_publishers('tracking_error'))

        def pair(k, position=0.226):
            stand_in.meas.publish(_measurement(k * PERIOD_NS, position))
            stand_in.ref.publish(_reference(k * PERIOD_NS))
            assert ros.spin_until(lambda: evaluator.samples == k + 1), k

        pair(0)
        bad = undecodable(MEAS, PERIOD_NS, position=0.225)
        foreign.publish('/measurement', Measurement, list(bad.values()))
        foreign.publish('/reference', Reference, list(undecodable(REF, PERIOD_NS).values()))
        assert ros.spin_until(lambda: evaluator.dropped_messages.total == 2 * len(bad))
        pair(1)
        for n, value in enumerate(NON_FINITE, start=1):  # left out; the valid one still pairs
            k = evaluator.samples
            foreign.publish('/measurement', Measurement,
                            [MEAS.encode(k * PERIOD_NS, position=value, sequence=k)])
            assert ros.spin_until(lambda: evaluator.non_finite_samples == n), value
            pair(k)
        assert ros.spin_until(lambda: len(errors) == evaluator.samples)
        assert all(math.isfinite(e.error) for e in errors)
        assert evaluator.result()['rmse_mm'] == pytest.approx(1.0)  # every error is 1 mm
        assert evaluator.result()['dropped_messages'] == 2 * len(bad)


def test_reference_generator_drops_what_does_not_decode():
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        generator = ros.add(ReferenceGenerator(context=ros.context))
        stand_in = _StandIn(ros, {'reference': Reference})
        refs = stand_in.got['reference']
        assert ros.spin_until(lambda: stand_in.meas.get_subscription_count()
                              and stand_in.node.count_publishers('reference'))
        bad = undecodable(MEAS, 0, position=0.225)
        foreign.publish('/measurement', Measurement, list(bad.values()))
        assert ros.spin_until(lambda: generator.dropped_messages.total == len(bad))
        for k in range(3):
            stand_in.meas.publish(_measurement(k * PERIOD_NS, 0.2))
        assert ros.spin_until(lambda: len(refs) == 3)
        assert refs[2].time == pytest.approx(0.02)


def test_plant_simulator_drops_what_does_not_decode_and_centres_the_valve_on_non_finite():
    from pneumatic_servo_sim.plant_node import PlantSimulator
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        stand_in = _StandIn(ros, {'measurement': Measurement})
        meas = stand_in.got['measurement']
        plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('lockstep.expected_subscribers', value=1), Parameter('duration', value=0.0),
            Parameter('lockstep.step_timeout', value=5.0), Parameter('model', value='linear')]))

        def answer(voltage=5.5, foreign_payload=None):
            k = plant.k
            assert ros.spin_until(lambda: any(m.sequence == k for m in meas)), k
            stamp = [m for m in meas if m.sequence == k][-1].header.stamp
            if foreign_payload is None:
                cmd = ValveCommand(voltage=voltage, u=voltage - 5.0)
                cmd.header.stamp = stamp
                stand_in.cmd.publish(cmd)
            else:
                foreign.publish('/valve_command', ValveCommand,
                                [foreign_payload(stamp.sec * 10**9 + stamp.nanosec)])
            assert ros.spin_until(lambda: plant.k == k + 1), k

        answer()
        bad = undecodable(CMD, plant.k * PERIOD_NS, voltage=5.5)
        foreign.publish('/valve_command', ValveCommand, list(bad.values()))
        assert ros.spin_until(lambda: plant.dropped_messages.total == len(bad))
        assert plant.k == 1  # nothing applied
        answer()
        for value in NON_FINITE:  # applied as the centre: the run goes on
            answer(foreign_payload=lambda stamp_ns: CMD.encode(stamp_ns, voltage=value))
            assert plant._u == 0.0
        answer(voltage=1e308)  # finite: the valve model saturates it
        answer()
        stats = plant.stats()
        assert stats['non_finite_commands'] == len(NON_FINITE)
        assert stats['dropped_commands'] == len(bad)
        assert all(math.isfinite(m.position) for m in meas)


def test_recorder_drops_what_does_not_decode_and_records_the_rest(tmp_path):
    from pneumatic_servo_bringup.bag_reader import open_bag
    from pneumatic_servo_bringup.recorder import BagRecorder
    bag = tmp_path / 'bag'
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        recorder = ros.add(BagRecorder(bag, topics=['measurement', '/clock'],
                                       context=ros.context, flush_period=0.05))
        bad = undecodable(MEAS, 0, position=0.225)
        payloads = [MEAS.encode(0, position=0.1)] + list(bad.values()) + \
            [MEAS.encode(PERIOD_NS, position=0.2)]
        foreign.publish('/measurement', Measurement, payloads)
        clock = get_codec(Time)
        foreign.publish('/clock', Clock, [clock.encode(sec=1), b'\x00\x01\x00\x00',
                                          clock.encode(sec=2)[:6], clock.encode(sec=3)])
        assert ros.spin_until(lambda: recorder.dropped_messages.total == len(bad) + 2)
        ros.spin_for(0.2)  # flushes run meanwhile: they must not fail
        assert recorder.counts == {'/measurement': 2, '/clock': 2}
        recorder.close()
    got = [(m.topic, m.log_time_ns) for m in open_bag(bag).messages(decode=False)]
    assert sorted(got) == [('/clock', 10**9), ('/clock', 3 * 10**9), ('/measurement', 0),
                           ('/measurement', PERIOD_NS)]
    assert [m.msg.position for m in open_bag(bag).messages(topics=['/measurement'])] == \
        [0.1, 0.2]


def test_rig_driver_drops_malformed_commands_and_keeps_sampling(tmp_path):
    from pneumatic_servo_sim.hardware.iio import write_fake_tree
    from pneumatic_servo_sim.hardware_node import RigDriver
    from rclpy.lifecycle import TransitionCallbackReturn
    write_fake_tree(str(tmp_path))
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        driver = ros.add(RigDriver(context=ros.context, namespace='/rig', parameter_overrides=[
            Parameter(k, value=v) for k, v in {
                'backend': 'iio', 'iio.root': str(tmp_path), 'command_timeout': 0.05,
                'valve.u_min': 3.0, 'valve.u_max': 7.0}.items()]))
        bad = undecodable(CMD, 0, voltage=5.5)
        try:
            # A managed node: configured (device open, sampling) and active (commands applied).
            assert driver.trigger_configure() == TransitionCallbackReturn.SUCCESS
            assert driver.trigger_activate() == TransitionCallbackReturn.SUCCESS
            foreign.publish('/rig/valve_command', ValveCommand, list(bad.values()))
            assert ros.spin_until(lambda: driver.dropped_messages.total == len(bad))
            k = driver.k
            assert ros.spin_until(lambda: driver.k > k + 5)  # still sampling
            assert driver.fault_reason == '' and not driver.done
        finally:
            driver.close()


def test_recorder_drops_match_reports_that_are_not_reports(tmp_path):
    """A recorder confirming publishers reads their JSON reports: a bad one is dropped."""
    from std_msgs.msg import String

    from pneumatic_servo_bringup.recorder import BagRecorder
    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        recorder = ros.add(BagRecorder(tmp_path / 'bag', topics=['measurement'],
                                       context=ros.context, confirm_publishers=True))
        foreign.publish('/measurement', Measurement, [MEAS.encode(0, position=0.1)])
        # The recorder asks the publishing node for its report once it sees it publish.
        assert ros.spin_until(lambda: '/foreign_publisher' in recorder._reports)
        text = get_codec(String)
        reports = [text.encode(data) for data in ('not JSON', '[1, 2]', '{"/measurement": 5}')]
        reports.append(b'\x00\x01\x00\x00\x03\x00\x00\x00\xff\xfe\x00')  # not UTF-8
        topic = '/foreign_publisher/_publishers_matched'
        for report in reports:  # latched: one at a time, each must reach the recorder
            n = recorder.dropped_messages.total
            foreign.publish(topic, String, [report], latched=True)
            assert ros.spin_until(lambda: recorder.dropped_messages.total == n + 1), report
        assert recorder.dropped_messages.by_topic == {topic: len(reports)}
        foreign.publish('/measurement', Measurement, [MEAS.encode(PERIOD_NS, position=0.2)])
        assert ros.spin_until(lambda: recorder.counts == {'/measurement': 2})
        assert not recorder.all_matched()  # no valid report: not confirmed
