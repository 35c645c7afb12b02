"""
Raw subscriptions that survive any payload: decode, or drop, count and log, and carry on.

Anyone on the DDS domain can publish on a loop topic, and a raw subscription hands the node
whatever bytes arrived. Every raw subscription of the project's nodes goes through
:func:`subscribe_decoded`::

    self.dropped_messages = DroppedMessages(self.get_logger())
    subscribe_decoded(self, Measurement, 'measurement', self._on_measurement, loop_qos(),
                      self.dropped_messages)

The callback gets the decoded record (``ros.cdr``), or with ``pass_bytes`` the bytes once
they have decoded (a recorder keeps them as they came). A payload that
:class:`~pneumatic_servo_control.ros.cdr.DecodeError` refuses never reaches the callback:
it is counted per topic in :class:`DroppedMessages`, logged as a warning at most once per
``throttle_s`` per node (rclpy's ``throttle_duration_sec``; the line carries the running
count and the reason), and the node goes on. Where users see the count: the node's
``dropped_messages`` (``total``, ``by_topic``, ``last_reason``), a summary line when a node
process ends (``runner.run_node``), and the run statistics of the nodes that write them.
What a message that decodes says (a NaN, an out-of-range value) is the node's loop's
business, not this module's.
"""

from pneumatic_servo_control.ros.cdr import DecodeError, get_codec

__all__ = ['DecodeError', 'DroppedMessages', 'log_dropped', 'subscribe_decoded']


class DroppedMessages:
    """
    The payloads one node's raw subscriptions could not decode, counted per topic.

    Args:
        logger: the node's logger (an rclpy RcutilsLogger); None logs nothing.
        throttle_s: shortest wall time between two warnings, s.

    Attributes:
        total: payloads dropped. by_topic: {resolved topic: payloads dropped}.
        last_reason: the last drop's topic and reason ('' before the first).

    """

    def __init__(self, logger=None, throttle_s=1.0):
        self.logger = logger
        self.throttle_s = float(throttle_s)
        self.total = 0
        self.by_topic = {}
        self.last_reason = ''

    def drop(self, topic, data, error):
        """Count a payload ``data`` on ``topic`` that failed with ``error``; log, throttled."""
        self.total += 1
        count = self.by_topic[topic] = self.by_topic.get(topic, 0) + 1
        self.last_reason = f'{topic}: {error}'
        if self.logger is not None:
            self.logger.warning(
                f'dropped a {len(data)}-byte payload on {topic} that does not decode '
                f'({count} dropped there so far): {error}',
                throttle_duration_sec=self.throttle_s)

    def summary(self):
        """Return one line with the counts per topic ('' when nothing was dropped)."""
        if not self.total:
            return ''
        topics = ', '.join(f'{topic} {n}' for topic, n in sorted(self.by_topic.items()))
        plural = 's' if self.total != 1 else ''
        return f'dropped {self.total} payload{plural} that did not decode ({topics})'


def log_dropped(node):
    """Log a node's drop summary as a warning, if it has dropped anything."""
    drops = getattr(node, 'dropped_messages', None)
    if isinstance(drops, DroppedMessages) and drops.total:
        node.get_logger().warning(drops.summary())


def subscribe_decoded(node, msg_class, topic, callback, qos, drops, codec=None,
                      pass_bytes=False):
    """
    Create a raw subscription whose payloads are decoded before ``callback`` sees them.

    ``codec`` defaults to the type's shared FlatCodec (a type with the same CDR, such as
    builtin_interfaces/Time for rosgraph_msgs/Clock, can be given). ``callback(record)``,
    or ``callback(data)`` with ``pass_bytes``, runs only for payloads that decode; the others
    go to ``drops`` (:class:`DroppedMessages`). Returns the subscription.
    """
    decode = (codec if codec is not None else get_codec(msg_class)).decode
    name = node.resolve_topic_name(topic)
    drop = drops.drop

    if pass_bytes:
        def on_raw(data):
            try:
                decode(data)
            except DecodeError as exc:
                drop(name, data, exc)
                return
            callback(data)
    else:
        def on_raw(data):
            try:
                record = decode(data)
            except DecodeError as exc:
                drop(name, data, exc)
                return
            callback(record)

    return node.create_subscription(msg_class, topic, on_raw, qos, raw=True)
