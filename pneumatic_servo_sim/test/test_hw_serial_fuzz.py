"""Fuzz of the serial codec and line buffer: only ProtocolError escapes, canonical frames only.

Seeded, so a failure reproduces; each test counts its inputs and asserts the count.
"""

import random

import pytest

from pneumatic_servo_sim.hardware import serial_protocol as proto

SEED = 20261216
TYPES = (proto.READ, proto.WRITE, proto.CENTRE, proto.POSITION, proto.ACK, proto.ERROR,
         proto.HELLO)
NON_CANONICAL = (b'+1', b'01', b'-0', b'00', b'1_0', b'2_500_000', b'\t1', b'1\t', b'1.0',
                 b'1e3', b'0x10', b' 1', b'', b'--1', b'1-', b'\xd9\xa1', b'+0', b'1 ')
BAD_CRC = (b'0x29', b'ea45', b'EA4', b'EA455', b' EA4', b'+EA4', b'EA_4', b'\tEA4', b'')


def _field(rng, spec):
    name, lo, hi = spec
    if name == 'status':
        return rng.choice((0, proto.STATUS_WATCHDOG))
    edge = rng.random()
    if edge < 0.1:
        return lo
    if edge < 0.2:
        return hi
    return rng.randint(lo, hi)


def random_frame(rng):
    """A random valid (type, fields)."""
    frame_type = rng.choice(TYPES)
    if frame_type == proto.HELLO:
        return frame_type, tuple(rng.randint(0, proto.INT32_MAX)
                                 for _ in range(rng.randint(1, 3)))
    return frame_type, tuple(_field(rng, spec) for spec in proto.FIELDS[frame_type])


def encoded(rng):
    """The bytes of a random valid frame."""
    frame_type, fields = random_frame(rng)
    return proto.encode(frame_type, *fields)


def out_of_range_body(rng):
    """The body of a frame with one field outside its range (or unknown status bits)."""
    frame_type = rng.choice(TYPES[:-1])
    specs = proto.FIELDS[frame_type]
    fields = [_field(rng, spec) for spec in specs]
    index = rng.randrange(len(specs))
    name, lo, hi = specs[index]
    if name == 'status':
        fields[index] = rng.choice((2, 4, 0x80, 3, 0xFFFF, -1))
    else:
        fields[index] = rng.choice((lo - 1, hi + 1, lo - rng.randint(1, 10 ** 9),
                                    hi + rng.randint(1, 10 ** 9), 10 ** 12, -10 ** 12))
    return ' '.join([frame_type, *map(str, fields)]).encode()


def mutate(rng, line):
    """``line`` (a frame without its newline) changed in one random way."""
    kind = rng.randrange(8)
    data = bytearray(line)
    position = rng.randrange(len(data))
    if kind == 0:  # one bit flipped
        data[position] ^= 1 << rng.randrange(8)
    elif kind == 1:  # a byte replaced
        data[position] = rng.randrange(256)
    elif kind == 2:  # a byte inserted
        data.insert(position, rng.choice(b' \t+_-0*\r\n9A'))
    elif kind == 3:  # a byte removed
        del data[position]
    elif kind == 4:  # cut short
        del data[position:]
    elif kind == 5:  # a field made non-canonical, with a correct CRC
        body = bytes(data).rpartition(b'*')[0].split(b' ')
        if len(body) > 1:
            body[rng.randrange(1, len(body))] = rng.choice(NON_CANONICAL)
        return proto.seal(b' '.join(body)).rstrip(b'\n')
    elif kind == 6:  # the CRC in another form
        body = bytes(data).rpartition(b'*')[0]
        return body + b'*' + rng.choice(BAD_CRC)
    else:  # a second space, or a space before the *
        body = bytes(data).rpartition(b'*')[0]
        at = body.find(b' ')
        body = body.replace(b' ', b'  ', 1) if at > 0 and rng.random() < 0.5 else body + b' '
        return proto.seal(body).rstrip(b'\n')
    return bytes(data)


def inputs(rng, count):
    """``count`` lines of every kind the issue names; yields (kind, line)."""
    frames = [encoded(rng) for _ in range(3000)]  # valid frames to start from
    bad_ranges = [proto.seal(out_of_range_body(rng)) for _ in range(3000)]
    for _ in range(count):
        kind = rng.randrange(7)
        if kind == 0:
            yield 'random', rng.randbytes(rng.randint(0, 100))
        elif kind == 1:
            yield 'mutated', mutate(rng, rng.choice(frames).rstrip(b'\n'))
        elif kind == 2:
            body = rng.choice(frames).rpartition(b'*')[0]
            yield 'bad crc', body + b'*%04X' % ((proto.crc16(body) + rng.randint(1, 0xFFFF))
                                                 % 0x10000)
        elif kind == 3:
            yield 'out of range', rng.choice(bad_ranges)
        elif kind == 4:
            yield 'huge', rng.randbytes(rng.randint(proto.MAX_FRAME - 2, 4000))
        elif kind == 5:
            frame = rng.choice(frames)
            yield 'truncated', frame[:rng.randrange(len(frame))]
        else:
            yield 'valid', rng.choice(frames)


def test_the_decoder_raises_only_protocol_errors_and_accepts_only_canonical_frames():
    rng = random.Random(SEED)
    counts = {}
    accepted = 0
    for kind, line in inputs(rng, 100_000):
        counts[kind] = counts.get(kind, 0) + 1
        try:
            frame = proto.decode(line)
        except proto.ProtocolError:
            assert kind != 'valid', line
            continue
        accepted += 1
        # Whatever decodes is canonical: its encoding is the very line that was received.
        assert proto.encode(frame.type, *frame.fields) == line.rstrip(b'\r\n') + b'\n', line
        assert kind not in ('bad crc', 'out of range', 'huge'), line
    assert sum(counts.values()) == 100_000 and min(counts.values()) > 13_000, counts
    assert accepted >= counts['valid']


def test_canonical_frames_round_trip():
    rng = random.Random(SEED + 1)
    for count in range(1, 10_001):
        frame_type, fields = random_frame(rng)
        line = proto.encode(frame_type, *fields)
        assert len(line) <= proto.MAX_FRAME
        assert proto.decode(line) == proto.Frame(frame_type, fields)
        assert proto.decode(line.rstrip(b'\n') + b'\r\n') == proto.Frame(frame_type, fields)
    assert count == 10_000


def test_encode_refuses_what_decode_would_refuse():
    rng = random.Random(SEED + 2)
    for count in range(1, 2001):
        tokens = out_of_range_body(rng).decode().split(' ')
        with pytest.raises(proto.ProtocolError):
            proto.encode(tokens[0], *map(int, tokens[1:]))
    assert count == 2000
    for bad in (1.5, True, '1', None):
        with pytest.raises(proto.ProtocolError):
            proto.encode(proto.READ, bad)


def _stream(rng, pieces):
    """Bytes of ``pieces`` random pieces: frames, noise, huge lines, blank lines."""
    out = []
    for _ in range(pieces):
        kind = rng.randrange(5)
        if kind == 0:
            out.append(encoded(rng))
        elif kind == 1:
            out.append(rng.randbytes(rng.randint(0, 40)))
        elif kind == 2:
            out.append(rng.randbytes(rng.randint(proto.MAX_FRAME, 3000)).replace(b'\n', b'.'))
        elif kind == 3:
            out.append(b'\n' * rng.randint(1, 3))
        else:
            out.append(bytes(rng.choice(b'\n*RPA 0123456789') for _ in range(30)))
    return b''.join(out)


def test_the_line_buffer_returns_each_short_line_whatever_the_chunking():
    rng = random.Random(SEED + 3)
    feeds = 0
    for _ in range(200):
        stream = _stream(rng, 40)
        buffer = proto.LineBuffer()
        lines = []
        start = 0
        while start < len(stream):
            size = 4096 if rng.random() < 0.002 else rng.choice((1, 2, 3, 7, 9, 64, 30))
            end = start + size
            lines += buffer.feed(stream[start:end])
            feeds += 1
            assert len(buffer._data) < proto.MAX_FRAME  # never holds a line too long
            start = end
        segments = stream.split(b'\n')[:-1]  # the terminated lines
        expected = [s for s in segments if len(s) < proto.MAX_FRAME]
        assert lines == expected
        assert buffer.dropped >= len(segments) - len(expected)
    assert feeds >= 100_000, feeds


def test_a_huge_input_is_dropped_in_bounded_memory():
    buffer = proto.LineBuffer()
    frame = proto.encode(proto.READ, 7)
    assert buffer.feed(b'x' * 10_000_000) == []
    assert len(buffer._data) == 0 and buffer.dropped == 1
    assert buffer.feed(b'y' * 1000 + b'\n' + frame) == [frame[:-1]]  # ends the dropped run
    assert buffer.feed(b'z' * proto.MAX_FRAME + b'\n') == []  # 81 bytes with the newline
    assert buffer.feed(b'z' * (proto.MAX_FRAME - 1) + b'\n') == [b'z' * (proto.MAX_FRAME - 1)]
    assert buffer.dropped == 2
