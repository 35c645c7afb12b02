"""FlatCodec against rclpy's own serializer, which is the oracle for every layout here.

One difference is allowed: rmw_fastrtps does not write its alignment padding (the bytes are
whatever was in its buffer; std_msgs/Bool comes out as ``00 01 00 00 00 55 00 00``, and
TrackingError has stale bytes in its padding too), while FlatCodec writes zeros. So "same
bytes" means same length and every byte equal, or zero in ours, and rclpy must deserialize
our bytes to the very same values; a layout error cannot pass both checks, since misplaced
data would come back wrong.
"""

import math
import random
import string
import struct

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from builtin_interfaces.msg import Duration, Time  # noqa: E402, I100
from geometry_msgs.msg import PointStamped  # noqa: E402
from pneumatic_servo_msgs.msg import (ControllerState, Measurement, PlantState,  # noqa: E402
                                      Reference, TrackingError, ValveCommand)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosidl_parser.definition import (Array, BasicType, BoundedString,  # noqa: E402
                                      NamespacedType, UnboundedSequence, UnboundedString,
                                      UnboundedWString)
from sensor_msgs.msg import (CameraInfo, FluidPressure, JointState, Range,  # noqa: E402
                             Temperature)
from std_msgs.msg import (Bool, Byte, ColorRGBA, Empty, Float32, Float64,  # noqa: E402
                          Float64MultiArray, Header, Int16, Int32, Int64, Int8, String,
                          UInt16, UInt32, UInt64, UInt8)

from pneumatic_servo_control.ros.cdr import DecodeError, FlatCodec, get_codec  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402

PROJECT_MESSAGES = [Measurement, Reference, ValveCommand, ControllerState, TrackingError,
                    PlantState]
OTHER_MESSAGES = [Bool, Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, UInt64, Float32,
                  Float64, String, ColorRGBA, Time, Duration, Range, Temperature,
                  FluidPressure]
SAMPLES = 120  # per message type; frame_id lengths cycle through 0..9

INT_RANGES = {'int8': (-2**7, 2**7 - 1), 'uint8': (0, 2**8 - 1),
              'int16': (-2**15, 2**15 - 1), 'uint16': (0, 2**16 - 1),
              'int32': (-2**31, 2**31 - 1), 'uint32': (0, 2**32 - 1),
              'int64': (-2**63, 2**63 - 1), 'uint64': (0, 2**64 - 1)}
SPECIAL_DOUBLES = [0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 5e-324, -1e308,
                   1.7976931348623157e308]
ASCII = string.ascii_letters + string.digits + string.punctuation + ' '


def random_double(rng):
    pick = rng.random()
    if pick < 0.2:
        return rng.choice(SPECIAL_DOUBLES)
    if pick < 0.4:  # any bit pattern, NaN payloads and subnormals included
        return struct.unpack('<d', rng.randbytes(8))[0]
    return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-12, 12)


def random_float32(rng):
    if rng.random() < 0.2:
        return rng.choice([0.0, -0.0, math.nan, math.inf, -math.inf])
    return struct.unpack('<f', rng.randbytes(4))[0]  # exact in float32, so rclpy keeps it


def random_int(rng, typename):
    low, high = INT_RANGES[typename]
    return rng.choice([low, high, 0, rng.randint(low, high), rng.randint(low, high)])


def random_ascii(rng, length=None):
    length = rng.randint(0, 12) if length is None else length
    return ''.join(rng.choice(ASCII) for _ in range(length))


def random_value(rng, slot_type):
    if isinstance(slot_type, Array):
        return [random_value(rng, slot_type.value_type) for _ in range(slot_type.size)]
    if isinstance(slot_type, UnboundedString):
        return random_ascii(rng)
    name = slot_type.typename
    if name == 'double':
        return random_double(rng)
    if name == 'float':
        return random_float32(rng)
    if name == 'boolean':
        return rng.random() < 0.5
    return random_int(rng, name)


def random_case(rng, msg_class, frame_id_length):
    """Return (rclpy message, header (sec, nanosec, frame_id) or None, field values)."""
    msg = msg_class()
    header = None
    values = {}
    for name, slot_type in zip(msg_class.get_fields_and_field_types(), msg_class.SLOT_TYPES):
        if isinstance(slot_type, NamespacedType):  # the leading Header
            header = (random_int(rng, 'int32'), random_int(rng, 'uint32'),
                      random_ascii(rng, frame_id_length))
            msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = header
            continue
        values[name] = random_value(rng, slot_type)
        setattr(msg, name, values[name])
    return msg, header, values


def bits(value):
    """Compare floats by bit pattern (NaN == NaN, -0.0 != 0.0); others as they are."""
    if isinstance(value, float):
        return struct.pack('<d', value)
    if isinstance(value, (tuple, list)) or hasattr(value, 'tolist'):
        return tuple(bits(v) for v in value)
    return value


def message_values(msg, codec):
    """Return the values of an rclpy message in the order of the codec's record."""
    out = []
    for name in codec.fields:
        if codec.has_header and name in ('sec', 'nanosec'):
            out.append(getattr(msg.header.stamp, name))
        elif codec.has_header and name == 'frame_id':
            out.append(msg.header.frame_id)
        else:
            value = getattr(msg, name)
            out.append(tuple(value.tolist()) if hasattr(value, 'tolist') else value)
    return out


def assert_same_bytes(ours, oracle):
    assert len(ours) == len(oracle), (ours, oracle)
    assert all(a == b or a == 0 for a, b in zip(ours, oracle)), (ours, oracle)


def assert_same_values(record, msg, codec):
    expected = message_values(msg, codec)
    assert [bits(v) for v in record] == [bits(v) for v in expected]
    for got, want in zip(record, expected):
        assert type(got) is type(want), (got, want)


@pytest.mark.parametrize('msg_class', PROJECT_MESSAGES + OTHER_MESSAGES,
                         ids=lambda c: c.__name__)
def test_matches_rclpy_serializer(msg_class):
    codec = FlatCodec(msg_class)
    rng = random.Random(f'fast_cdr {msg_class.__name__}')
    for i in range(SAMPLES):
        msg, header, values = random_case(rng, msg_class, frame_id_length=i % 10)
        oracle = serialize_message(msg)
        roundtrip = deserialize_message(oracle, msg_class)

        # decode: rclpy's bytes -> the values rclpy itself reads back (float32 rounded)
        record = codec.decode(oracle)
        assert_same_values(record, roundtrip, codec)

        # encode, keyword and positional forms
        if header is None:
            ours = codec.encode(**values)
            assert codec.encode(*values.values()) == ours
        else:
            sec, nanosec, frame_id = header
            ours = codec.encode((sec, nanosec), frame_id, **values)
            assert codec.encode((sec, nanosec), frame_id, *values.values()) == ours
            assert record.stamp_ns == sec * 1_000_000_000 + nanosec
        assert_same_bytes(ours, oracle)
        # rclpy reads our bytes as the same message, so where they differ is padding
        assert_same_values(record, deserialize_message(ours, msg_class), codec)
        assert_same_values(codec.decode(ours), roundtrip, codec)
        # the record feeds encode back unchanged
        if header is None:
            assert codec.encode(*record) == ours
        else:
            assert codec.encode(record[:2], record.frame_id, *record[3:]) == ours


@pytest.mark.parametrize('msg_class', PROJECT_MESSAGES + OTHER_MESSAGES,
                         ids=lambda c: c.__name__)
def test_defaults_match_a_default_message(msg_class):
    codec = FlatCodec(msg_class)
    oracle = serialize_message(msg_class())
    assert_same_bytes(codec.encode(), oracle)
    assert_same_values(codec.decode(oracle), msg_class(), codec)


def test_integer_stamp_and_time_stamp():
    codec = FlatCodec(Measurement)
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789, -1,
               -1_500_000_000, -2**31 * 1_000_000_000):
        sec, nanosec = divmod(ns, 1_000_000_000)
        msg = Measurement(position=0.25, sequence=ns % 2**64)
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        oracle = serialize_message(msg)
        ours = codec.encode(ns, position=0.25, sequence=ns % 2**64)
        assert_same_bytes(ours, oracle)
        assert codec.encode(Time(sec=sec, nanosec=nanosec), '', 0.25, ns % 2**64) == ours
        record = codec.decode(ours)
        assert (record.sec, record.nanosec, record.stamp_ns) == (sec, nanosec, ns)
    with pytest.raises(struct.error):
        codec.encode(2**31 * 1_000_000_000)  # sec beyond int32


def test_utf8_strings():
    codec = FlatCodec(ControllerState)
    msg = ControllerState(controller='absmc-\u00e9', estimator='\u03ba\u03b1\u03bb\u03bc',
                          gains_hash='\U0001f527', fault_reason='\u00fcber')
    msg.header.frame_id = 'r\u00e4d'
    oracle = serialize_message(msg)
    record = codec.decode(oracle)
    assert (record.frame_id, record.controller, record.estimator, record.gains_hash,
            record.fault_reason) == ('r\u00e4d', 'absmc-\u00e9', '\u03ba\u03b1\u03bb\u03bc',
                                     '\U0001f527', '\u00fcber')
    fields = dict(zip(codec.fields[3:], record[3:]))
    assert_same_bytes(codec.encode(0, 'r\u00e4d', **fields), oracle)


def test_record_shape():
    codec = get_codec(ControllerState)
    assert get_codec(ControllerState) is codec
    assert codec.fields[:4] == ('sec', 'nanosec', 'frame_id', 'controller')
    record = codec.decode(codec.encode(5_000_000_007, tau_hat=(1.0, 2.0, 3.0), fault=True))
    assert isinstance(record, tuple) and isinstance(record, codec.record)
    assert record.stamp_ns == 5_000_000_007 and record.tau_hat == (1.0, 2.0, 3.0)
    assert record.fault is True and record.saturated is False
    with pytest.raises(AttributeError):
        record.extra = 1  # __slots__: no per-record dict
    assert not hasattr(FlatCodec(String).decode(FlatCodec(String).encode('x')), 'stamp_ns')


def test_bad_input_is_refused():
    codec = FlatCodec(ControllerState)
    with pytest.raises(ValueError, match='tau_hat'):
        codec.encode(0, tau_hat=(1.0, 2.0))
    with pytest.raises(ValueError, match='tau_hat'):
        codec.encode(0, tau_hat=(1.0, 2.0, 3.0, 4.0))
    with pytest.raises(TypeError):
        codec.encode(0, no_such_field=1.0)
    with pytest.raises(struct.error):
        codec.encode(0, gains_revision=-1)  # uint32
    big_endian = b'\x00\x00\x00\x00' + serialize_message(Measurement())[4:]
    with pytest.raises(DecodeError, match='little-endian'):
        FlatCodec(Measurement).decode(big_endian)
    with pytest.raises(DecodeError, match='ends inside its fields'):
        FlatCodec(Measurement).decode(serialize_message(Measurement())[:-1])


@pytest.mark.parametrize('msg_class, field', [
    (PointStamped, 'point'),           # nested message
    (Float64MultiArray, 'layout'),     # nested message before the sequence
    (JointState, 'name'),              # sequence<string> after the header
    (CameraInfo, 'd'),                 # sequence<double> after supported fields
    (Header, 'stamp'),                 # Time is only understood inside a leading Header
    (Byte, 'data'),                    # octet: bytes in rclpy, not a number
], ids=lambda v: getattr(v, '__name__', v))
def test_unsupported_message_is_refused_naming_the_field(msg_class, field):
    with pytest.raises(TypeError, match=rf'\.{field} \('):
        FlatCodec(msg_class)


def _fake_message(**slots):
    """Return a stand-in message class with only the introspection FlatCodec reads."""
    names = {name: 'declared' for name in slots}
    return type('Fake', (), {'SLOT_TYPES': tuple(slots.values()),
                             'get_fields_and_field_types': classmethod(lambda cls: names)})


@pytest.mark.parametrize('bad', [
    UnboundedWString(), BoundedString(8), Array(BasicType('float'), 3),
    UnboundedSequence(BasicType('double')), BasicType('long double'),
    NamespacedType(['std_msgs', 'msg'], 'Header'),  # a Header that is not the first field
], ids=lambda t: type(t).__name__)
def test_unsupported_field_kinds_are_refused(bad):
    fake = _fake_message(position=BasicType('double'), bad_field=bad)
    with pytest.raises(TypeError, match=r'Fake\.bad_field'):
        FlatCodec(fake)


def test_empty_message_is_refused():
    with pytest.raises(TypeError, match='no fields'):
        FlatCodec(Empty)


def test_raw_publish_and_raw_subscription():
    """The bytes go through the rmw both ways: raw publish to a typed subscriber and back."""
    codec = FlatCodec(ControllerState)
    typed, raw = [], []
    with RosHarness() as ros:
        node = ros.node('fast_cdr_test')
        node.create_subscription(ControllerState, 'typed', typed.append, loop_qos())
        node.create_subscription(ControllerState, 'raw', raw.append, loop_qos(), raw=True)
        raw_pub = node.create_publisher(ControllerState, 'typed', loop_qos())
        typed_pub = node.create_publisher(ControllerState, 'raw', loop_qos())
        sent = codec.encode(1_234_000_000_005, 'rig', controller='absmc', estimator='kf',
                            tau_hat=[0.5, -1.5, math.nan], gains_revision=3, saturated=True)
        ros.spin_until(lambda: raw_pub.get_subscription_count() and
                       typed_pub.get_subscription_count(), timeout=5.0)
        raw_pub.publish(sent)
        typed_pub.publish(deserialize_message(sent, ControllerState))
        assert ros.spin_until(lambda: typed and raw, timeout=10.0)
    assert isinstance(raw[0], bytes)
    assert_same_values(codec.decode(sent), typed[0], codec)
    assert_same_values(codec.decode(raw[0]), typed[0], codec)
    assert codec.decode(raw[0]).stamp_ns == 1_234_000_000_005
