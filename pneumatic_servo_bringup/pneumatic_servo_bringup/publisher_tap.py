"""
Publisher taps: what an rclpy publisher in this process publishes, handed on in the same call.

A bag recorder composed with the loop's nodes in one process records their topics through
taps instead of DDS subscriptions. Why: rclpy has no intra-process transport, so a
subscription in the same process still costs a DDS delivery and a Python callback per
message, 10-15 us each here, with seven recorded messages per 10 ms lockstep step; that made
the loop about a third slower. rosbag2 likewise offers its recorder as a composable node, to
record inside the process of the nodes it records; the tap is the rclpy counterpart. The
Foxglove server of a composed run (``foxglove_live``) takes the same taps.

``install(pub, append, channel, now)`` wraps the publisher's ``publish``: it publishes as before
(skipped when DDS has no matched subscriber and the publisher is volatile: it would reach no
one), then appends ``(channel, CDR bytes, log time)`` to the tap's buffer (loop topics
publish CDR bytes already; other messages are serialised here, once for all the taps); the
log time is None for a type whose CDR carries its own stamp (``now`` None), else
``now().nanoseconds``. Several taps (a recorder and a Foxglove server) may share a
publisher: each gets every message, in the order they were installed. The publisher's
``get_subscription_count`` counts the taps as one subscriber, so that messages that are only
built for a listener are built; a tap installed with ``wanted`` (a callable) counts only
while ``wanted()`` is true (a server with no client watching that topic just now). ``install``
returns the tap; ``remove(pub, tap)`` takes that one away, ``remove(pub)`` all of them; with
none left rclpy's own methods are back.
"""

from rclpy.qos import DurabilityPolicy
from rclpy.serialization import serialize_message

_SINKS = '_tap_sinks'  # the publisher's instance attribute holding its taps
_WANTED = '_tap_wanted'  # ... and each tap's ``wanted`` (None: always counts)


def _always():
    return 1


def _wrap(pub, sinks, wanted):
    publish = pub.publish  # the bound original
    # The handle's own count, without rclpy's wrapper: this runs for every message.
    count = pub.handle.get_subscription_count
    heard = count
    if pub.qos_profile.durability != DurabilityPolicy.VOLATILE:
        heard = _always  # a late joiner gets the history: always publish

    def tapped_publish(msg):
        if heard():  # nobody matched: DDS would deliver it to no one (volatile)
            publish(msg)
        if msg.__class__ is not bytes:
            msg = serialize_message(msg)
        for append, channel, now, _ in sinks:
            append((channel, msg, None) if now is None else (channel, msg, now().nanoseconds))

    def subscription_count():
        if None in wanted:  # a tap that always counts (a recorder)
            return count() + 1
        return count() + any(want() for want in wanted)

    # Instance attributes shadow the class's methods; deleting them restores those.
    pub.publish = tapped_publish
    pub.get_subscription_count = subscription_count


def install(pub, append, channel, now=None, wanted=None):
    """Tap ``pub``: each publish also appends (channel, CDR, log time or None) (see above)."""
    sinks = pub.__dict__.get(_SINKS)
    if sinks is None:
        sinks = pub.__dict__[_SINKS] = []
        pub.__dict__[_WANTED] = []
        _wrap(pub, sinks, pub.__dict__[_WANTED])
    tap = (append, channel, now, wanted)
    sinks.append(tap)
    pub.__dict__[_WANTED].append(wanted)
    return tap


def remove(pub, tap=None):
    """Undo ``install`` of ``tap`` (None: every tap); rclpy's own methods once none is left."""
    sinks = pub.__dict__.get(_SINKS, [])
    wanted = pub.__dict__.get(_WANTED, [])
    if tap is None:
        sinks.clear()
    elif tap in sinks:
        sinks.remove(tap)
    wanted[:] = [sink[3] for sink in sinks]
    if not sinks:
        for name in ('publish', 'get_subscription_count', _SINKS, _WANTED):
            pub.__dict__.pop(name, None)
