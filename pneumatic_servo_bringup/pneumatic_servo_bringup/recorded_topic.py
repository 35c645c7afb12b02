"""One topic a bag recorder records: its type's definition and hash, its log time, its QoS."""

from pneumatic_servo_bringup.bag_writer import qos_profile
from pneumatic_servo_bringup.typestore import import_type
from pneumatic_servo_control.ros.cdr import get_codec

__all__ = ['offered_qos', 'payload_codec', 'RecordedTopic']

#: Types whose CDR is that of another, flat one (rosgraph_msgs/Clock: its one Time field).
_SAME_CDR = {'rosgraph_msgs/msg/Clock': 'builtin_interfaces/msg/Time'}


def offered_qos(profile):
    """Convert an rclpy QoSProfile (or a publisher's offered one) to the bag's form."""
    def ns(duration):
        return duration.nanoseconds if hasattr(duration, 'nanoseconds') else 0

    return qos_profile(int(profile.history), int(profile.depth), int(profile.reliability),
                       int(profile.durability), ns(profile.deadline), ns(profile.lifespan),
                       int(profile.liveliness), ns(profile.liveliness_lease_duration),
                       profile.avoid_ros_namespace_conventions)


def payload_codec(type_name):
    """Return the FlatCodec that reads ``type_name``'s payloads, or None for a type it cannot."""
    try:
        return get_codec(import_type(_SAME_CDR.get(type_name, type_name)))
    except TypeError:  # not flat (rcl_interfaces/ParameterEvent): not read by the recorder
        return None


class RecordedTopic:
    """One recorded topic: its type, how its log time is found, its bag channel."""

    __slots__ = ('name', 'type_name', 'msgdef', 'rihs01', 'timed', 'channel', 'qos', 'codec')

    def __init__(self, name, type_name, store, timed, qos):
        self.name = name
        self.type_name = type_name
        # Worked out now, not at the first message (some ms per type, in the loop's time).
        self.msgdef = store.generate_msgdef(type_name, ros_version=2)[0]
        self.rihs01 = store.hash_rihs01(type_name)
        #: True when the log time is read from the CDR (header stamp or /clock value).
        self.timed = timed
        #: The bag's channel of this topic; None until the first message (or the tap).
        self.channel = None
        #: QoS to put in the metadata when the graph lists no publisher any more.
        self.qos = qos
        #: What a subscription checks each payload with before it is kept (None: kept as is).
        self.codec = payload_codec(type_name)
