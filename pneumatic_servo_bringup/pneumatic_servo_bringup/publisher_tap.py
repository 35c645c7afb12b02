"""
Publisher taps: what an rclpy publisher in this process publishes, handed on in the same call.

A bag recorder composed with the loop's nodes in one process records their topics through
taps instead of DDS subscriptions. Why: rclpy has no intra-process transport, so a
subscription in the same process still costs a DDS delivery and a Python callback per
message, 10-15 us each here, with seven recorded messages per 10 ms lockstep step; that made
the loop about a third slower. rosbag2 likewise offers its recorder as a composable node, to
record inside the process of the nodes it records; the tap is the rclpy counterpart.

``install(pub, append, channel, now)`` wraps the publisher's ``publish``: it publishes as before
(skipped when DDS has no matched subscriber and the publisher is volatile: it would reach no
one), then appends ``(channel, CDR bytes, log time)`` to the recorder's buffer (loop topics
publish CDR bytes already; other messages are serialised here); the log time is None for a
type whose CDR carries its own stamp (``now`` None), else ``now().nanoseconds``. The
publisher's ``get_subscription_count`` counts the tap as one subscriber, so that messages
that are only built for a listener are built. ``remove(pub)`` restores rclpy's own methods.
"""

from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message


def _always():
    return 1


def install(pub, append, channel, now=None):
    """Tap ``pub``: each publish also appends (channel, CDR, log time or None) (see above)."""
    publish = pub.publish  # the bound original
    # The handle's own count, without rclpy's wrapper: this runs for every message.
    count = pub.handle.get_subscription_count
    heard = count
    if pub.qos_profile.durability != DurabilityPolicy.VOLATILE:
        heard = _always  # a late joiner gets the history: always publish
    timed = now is None

    def tapped_publish(msg):
        if heard():  # nobody matched: DDS would deliver it to no one (volatile)
            publish(msg)
        if msg.__class__ is not bytes:
            msg = serialize_message(msg)
        append((channel, msg, None) if timed else (channel, msg, now().nanoseconds))

    def subscription_count():
        return count() + 1

    # Instance attributes shadow the class's methods; deleting them restores those.
    pub.publish = tapped_publish
    pub.get_subscription_count = subscription_count


def remove(pub):
    """Undo ``install``: the publisher's methods are rclpy's own again."""
    for name in ('publish', 'get_subscription_count'):
        pub.__dict__.pop(name, None)
