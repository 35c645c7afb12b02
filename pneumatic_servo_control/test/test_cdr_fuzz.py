"""FlatCodec.decode against malformed input: only DecodeError ever escapes, and it says why.

Every loop message type (and /clock's Time) gets random bytes, every truncation of valid
payloads, and valid payloads mutated (bytes overwritten, inserted and deleted, string lengths
replaced, strings made non-UTF-8, bytes appended). What decodes must be a record that encodes
and decodes back to itself; a proper prefix of a valid payload never decodes.
"""

import math
import random
import struct

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from builtin_interfaces.msg import Time  # noqa: E402, I100
from pneumatic_servo_msgs.msg import (ControllerState, Measurement, PlantState,  # noqa: E402
                                      Reference, TrackingError, ValveCommand)
from rclpy.serialization import serialize_message  # noqa: E402

from pneumatic_servo_control.ros.cdr import (DecodeError, FlatCodec,  # noqa: E402
                                             MAX_END_PADDING)

LOOP_TYPES = [Measurement, Reference, ValveCommand, ControllerState, TrackingError,
              PlantState, Time]
#: Inputs per type and kind; the total is asserted below.
RANDOM_INPUTS = 4000
MUTATIONS = 10000
VALID_SAMPLES = 12  # valid payloads per type that are truncated and mutated
TEXT = ['', 'a', 'absmc', 'model_kf', 'r\u00e4d', '\U0001f527', 'x' * 37]


def _values(codec, rng):
    """Random keyword values for `codec`'s message fields (the header's frame_id included)."""
    out = {}
    sample = codec.decode(codec.encode())
    for name, value in zip(codec.fields, sample):
        if name in ('sec', 'nanosec'):  # the header's stamp is encode's first argument
            if not codec.has_header:
                out[name] = rng.randrange(0, 2**31)
            continue
        if isinstance(value, bool):
            out[name] = rng.random() < 0.5
        elif isinstance(value, float):
            out[name] = rng.choice([0.0, -1.5, 0.225, math.nan, math.inf, 1e308, 5e-324])
        elif isinstance(value, int):
            out[name] = rng.randrange(0, 2**31)
        elif isinstance(value, str):
            out[name] = rng.choice(TEXT)
        elif isinstance(value, tuple):
            out[name] = tuple(rng.uniform(-1, 1) for _ in value)
    return out


def _valid(codec, rng):
    values = _values(codec, rng)
    if codec.has_header:
        return codec.encode(rng.randrange(0, 2**31 * 10**9), **values)
    return codec.encode(**values)


def _bits(value):
    if isinstance(value, float):
        return struct.pack('<d', value)
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    return value


def _roundtrip(codec, record):
    """Encode a record and decode it again: the same values, bit for bit."""
    if codec.has_header:
        data = codec.encode(record[:2], record.frame_id, *record[3:])
    else:
        data = codec.encode(*record)
    again = codec.decode(data)
    assert [_bits(v) for v in again] == [_bits(v) for v in record]


def _string_length_offsets(data):
    """Offsets of every uint32 that could be a string length in `data` (4-aligned)."""
    return list(range(4, len(data) - 3, 4))


def _mutate(rng, data):
    data = bytearray(data)
    if len(data) < 8:  # deleted down to almost nothing: start from random bytes
        return rng.randbytes(rng.randrange(0, 16))
    kind = rng.randrange(7)
    if kind == 0:  # overwrite some bytes
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    elif kind == 1:  # insert bytes
        at = rng.randrange(len(data) + 1)
        data[at:at] = rng.randbytes(rng.randint(1, 9))
    elif kind == 2:  # delete bytes
        at = rng.randrange(len(data))
        del data[at:at + rng.randint(1, 9)]
    elif kind == 3:  # a random uint32 where a string length may be
        at = rng.choice(_string_length_offsets(data) or [4])
        value = rng.choice([0, 1, 2, 255, 2**31, 2**32 - 1, rng.randrange(2**32)])
        data[at:at + 4] = struct.pack('<I', value)
    elif kind == 4:  # a byte that is never UTF-8 somewhere
        data[rng.randrange(4, len(data))] = rng.choice([0xff, 0xfe, 0xc0, 0x80])
    elif kind == 5:  # bytes appended
        data += rng.randbytes(rng.randint(1, 16))
    else:  # another encapsulation
        data[0:2] = rng.choice([b'\x00\x00', b'\x00\x02', b'\x00\x03', b'\x01\x01',
                                b'\x00\x07'])
    return bytes(data)


def _check(codec, data, counts):
    """Decode `data`: a record, or a DecodeError naming the type; count which."""
    counts['inputs'] += 1
    try:
        record = codec.decode(data)
    except DecodeError as exc:
        assert str(exc).startswith(codec.msg_class.__name__), exc
        counts['refused'] += 1
        return None
    assert isinstance(record, codec.record)
    _roundtrip(codec, record)
    counts['decoded'] += 1
    return record


@pytest.mark.parametrize('msg_class', LOOP_TYPES, ids=lambda c: c.__name__)
def test_fuzzed_payloads_raise_only_decode_error(msg_class):
    codec = FlatCodec(msg_class)
    rng = random.Random(f'cdr fuzz {msg_class.__name__}')
    counts = {'inputs': 0, 'refused': 0, 'decoded': 0}
    for _ in range(RANDOM_INPUTS):  # random bytes, half behind a valid header
        body = rng.randbytes(rng.randrange(0, 260))
        _check(codec, body if rng.random() < 0.5 else b'\x00\x01\x00\x00' + body, counts)
    valid = [_valid(codec, rng) for _ in range(VALID_SAMPLES)]
    for data in valid:
        assert _check(codec, data, counts) is not None
        for n in range(len(data)):  # every proper prefix is refused
            assert _check(codec, data[:n], counts) is None, (n, data)
        for pad in range(1, 9):  # end padding is accepted, more is not
            decoded = _check(codec, data + bytes(pad), counts)
            assert (decoded is not None) == (pad <= MAX_END_PADDING), pad
    for _ in range(MUTATIONS):
        data = rng.choice(valid)
        for _ in range(rng.randint(1, 3)):
            data = _mutate(rng, data)
        _check(codec, data, counts)
    expected = RANDOM_INPUTS + MUTATIONS + sum(len(d) + 9 for d in valid)
    assert counts['inputs'] == expected
    assert counts['refused'] > counts['inputs'] // 2  # most of it is not a message
    print(f'{msg_class.__name__}: {counts}')


def test_each_defect_is_named():
    codec = FlatCodec(Reference)
    good = codec.encode(10, 'map', position=0.1, signal='sine')
    assert codec.decode(good).signal == 'sine'
    signal_at = good.rindex(b'sine\x00') - 4

    def refused(data, match):
        with pytest.raises(DecodeError, match=match):
            codec.decode(data)

    refused(b'', 'a 0-byte payload is shorter than the 4-byte encapsulation header')
    refused(b'\x00\x01', 'ends inside its fields')
    refused(b'\x00\x01\x00\x00', 'the 4-byte payload ends inside its fields')
    refused(b'\x00\x00' + good[2:], r'not CDR little-endian \(encapsulation 00 00 00 00')
    refused(good[:signal_at] + struct.pack('<I', 0) + good[signal_at + 4:],
            r'Reference\.signal: string length 0')
    refused(good[:signal_at] + struct.pack('<I', 2**32 - 1) + good[signal_at + 4:],
            r'Reference\.signal: string length 4294967295 runs past the payload')
    refused(good[:-1] + b'!', r'Reference\.signal: .* does not end with a NUL')
    refused(good.replace(b'map', b'\xffap'), r'Reference\.frame_id: string is not UTF-8')
    refused(good + bytes(4), '4 bytes after the last field')
    assert issubclass(DecodeError, ValueError)


def test_rclpy_payloads_still_decode_with_their_end_padding():
    """What rmw_fastrtps writes for each loop type decodes (Bool-like padding included)."""
    for msg_class in LOOP_TYPES:
        codec = FlatCodec(msg_class)
        data = serialize_message(msg_class())
        codec.decode(data)
        codec.decode(data + bytes(-len(data) % 4))  # padded to a multiple of 4
