"""The shared raw subscription: decode, or drop, count and log (rate-limited), and carry on."""

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import Measurement  # noqa: E402, I100

from pneumatic_servo_control.ros.cdr import get_codec  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.raw_subscription import (DroppedMessages,  # noqa: E402
                                                          log_dropped, subscribe_decoded)
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402

MEAS = get_codec(Measurement)


class _Logger:
    def __init__(self):
        self.lines = []

    def warning(self, text, **kwargs):
        self.lines.append((text, kwargs))


def test_counts_per_topic_and_logs_throttled_with_the_reason():
    logger = _Logger()
    drops = DroppedMessages(logger, throttle_s=2.5)
    assert drops.summary() == ''
    for topic in ('/a', '/b', '/a'):
        drops.drop(topic, b'\x00\x01\x00\x00', ValueError('too short'))
    assert drops.total == 3 and drops.by_topic == {'/a': 2, '/b': 1}
    assert drops.last_reason == '/a: too short'
    text, kwargs = logger.lines[-1]
    assert text == ('dropped a 4-byte payload on /a that does not decode (2 dropped there so '
                    'far): too short')
    assert kwargs == {'throttle_duration_sec': 2.5}
    assert drops.summary() == 'dropped 3 payloads that did not decode (/a 2, /b 1)'


def test_subscription_hands_on_only_what_decodes_and_the_log_is_rate_limited(capfd):
    records, raw = [], []
    with RosHarness() as ros:
        node = ros.node('listener')
        node.dropped_messages = DroppedMessages(node.get_logger())
        subscribe_decoded(node, Measurement, 'measurement', records.append, loop_qos(),
                          node.dropped_messages)
        subscribe_decoded(node, Measurement, 'measurement', raw.append, loop_qos(),
                          node.dropped_messages, pass_bytes=True)
        pub = ros.node('talker').create_publisher(Measurement, 'measurement', loop_qos())
        assert ros.spin_until(lambda: pub.get_subscription_count() == 2)
        good = [MEAS.encode(k, position=0.1 * k, sequence=k) for k in range(3)]
        pub.publish(good[0])
        for _ in range(100):
            pub.publish(b'\x00\x01\x00\x00')
        pub.publish(good[1])
        pub.publish(good[0][:20])
        pub.publish(good[2])
        assert ros.spin_until(lambda: len(records) == 3 and len(raw) == 3)
        assert ros.spin_until(lambda: node.dropped_messages.total == 2 * 101)
        log_dropped(node)
    assert [r.sequence for r in records] == [0, 1, 2] and raw == good
    assert node.dropped_messages.by_topic == {'/measurement': 202}
    err = capfd.readouterr().err
    # 202 drops within a few seconds: a handful of lines, not one per payload.
    assert 1 <= err.count('does not decode') < 20, err
    assert 'dropped 202 payloads that did not decode (/measurement 202)' in err
