r"""
Line protocol between the driver and the rig's microcontroller I/O board: the codec.

Pure functions, no I/O; the full specification (message table, timeouts, handshake, board
watchdog) is ``docs/serial_protocol.md`` in this package. In short, a frame is one ASCII
line::

    <TYPE> <field> ... <field>*<CRC>\n

``TYPE`` is an upper-case word, fields are canonical decimal integers (no ``+``, no leading
zeros) separated by single spaces, each in its documented range, and ``CRC`` is the
CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR;
check value 0x29B1 for ``123456789``) of every byte before the ``*``, as four upper-case hex
digits. Voltages travel as integer microvolts, so that neither end needs
floating-point formatting and no resolution of a 16-bit converter is lost.
"""

import binascii
import dataclasses
import math
import numbers
import re

PROTOCOL_VERSION = 1
MAX_FRAME = 80  # bytes including the newline; longer input is garbage and is dropped
SEQ_MODULO = 65536
#: Highest valve voltage a board applies, uV (0-10 V; a W outside it is refused, E RANGE).
VALVE_MAX_UV = 10_000_000
#: One code of the board's 16-bit DAC over 0-10 V (152.6 uV), rounded up: an acknowledgement
#: may report the applied voltage this far from the requested one, and no farther.
DAC_RESOLUTION_UV = 153
#: Every field fits the board's signed 32-bit integers.
INT32_MAX = 2 ** 31 - 1

# Host -> board
HELLO = 'HELLO'   # HELLO <version> <watchdog_ms> <centre_uV>
READ = 'R'        # R <seq>
WRITE = 'W'       # W <seq> <valve_uV>
CENTRE = 'C'      # C <seq>
# Board -> host
POSITION = 'P'    # P <seq> <pot_uV> <status>
ACK = 'A'         # A <seq> <valve_uV> <status>
ERROR = 'E'       # E <seq> <code>   (HELLO is answered by HELLO <version> <board_id>)

#: Error codes a board sends in an ``E`` frame.
ERROR_CODES = {1: 'CRC', 2: 'FORMAT', 3: 'UNKNOWN', 4: 'RANGE', 5: 'VERSION', 6: 'NO_HELLO'}
ERR_CRC, ERR_FORMAT, ERR_UNKNOWN, ERR_RANGE, ERR_VERSION, ERR_NO_HELLO = range(1, 7)

#: Status bits of ``P`` and ``A`` frames.
STATUS_WATCHDOG = 0x1  # the board's watchdog centred the valve since the previous reply
#: Every status bit version 1 defines; a frame with any other bit set is refused.
STATUS_BITS = STATUS_WATCHDOG

_SEQ = ('seq', 0, SEQ_MODULO - 1)
_INT32 = (-INT32_MAX, INT32_MAX)
_STATUS = ('status', 0, INT32_MAX)  # and no bit outside STATUS_BITS
#: Fields of each frame type: (name, lowest, highest). HELLO carries one or more fields,
#: each in 0..INT32_MAX (what they mean depends on the direction and on the version).
FIELDS = {
    READ: (_SEQ,),
    WRITE: (_SEQ, ('valve_uV', *_INT32)),  # the board checks the valve range (E RANGE)
    CENTRE: (_SEQ,),
    POSITION: (_SEQ, ('pot_uV', *_INT32), _STATUS),
    ACK: (_SEQ, ('applied_uV', 0, VALVE_MAX_UV), _STATUS),
    ERROR: (_SEQ, ('code', min(ERROR_CODES), max(ERROR_CODES))),
}
_HELLO_FIELD = ('field', 0, INT32_MAX)
_MAX_HELLO_FIELDS = 8

#: Number of integer fields each frame type carries (None: HELLO, one or more).
FIELD_COUNTS = {HELLO: None, **{kind: len(fields) for kind, fields in FIELDS.items()}}

_TYPE_TEXT = re.compile(rb'[A-Z]+')
_INTEGER_TEXT = re.compile(rb'0|-?[1-9][0-9]{0,9}')  # canonical decimal: no +, _, 0 pad
_BODY_TEXT = re.compile(rb'[A-Z]+(?: (?:0|-?[1-9][0-9]{0,9}))*')
_CRC_TEXT = re.compile(rb'[0-9A-F]{4}')


class ProtocolError(ValueError):
    """A frame that cannot be accepted (the message says why)."""


class ChecksumError(ProtocolError):
    """The CRC of a frame does not match its contents."""


class VersionError(ProtocolError):
    """The two ends speak different protocol versions."""


@dataclasses.dataclass(frozen=True)
class Frame:
    """One decoded frame: its type and its integer fields."""

    type: str  # noqa: A003 (the frame type of the protocol)
    fields: tuple

    def __str__(self):
        return ' '.join([self.type, *map(str, self.fields)])


def crc16(data):
    """CRC-16/CCITT-FALSE of ``data`` (bytes)."""
    return binascii.crc_hqx(data, 0xFFFF)


def field_problem(frame_type, fields, integers=False):
    """
    Return what is wrong with the fields of a frame of ``frame_type``, or None.

    ``integers``: the fields are known to be ints (decoded), so their types are not checked.
    """
    if frame_type == HELLO:
        if not 1 <= len(fields) <= _MAX_HELLO_FIELDS:
            return f'HELLO frame has {len(fields)} fields, expected 1 to {_MAX_HELLO_FIELDS}'
        specs = (_HELLO_FIELD,) * len(fields)
    elif frame_type in FIELDS:
        specs = FIELDS[frame_type]
        if len(fields) != len(specs):
            return f'{frame_type} frame has {len(fields)} fields, expected {len(specs)}'
    else:
        return f'unknown frame type {frame_type!r}'
    for (name, lo, hi), value in zip(specs, fields):
        if not integers and (not isinstance(value, numbers.Integral)
                             or isinstance(value, bool)):
            return f'{frame_type} {name} = {value!r} is not an integer'
        if not lo <= value <= hi:
            return f'{frame_type} {name} = {value} is outside {lo}..{hi}'
        if name == 'status' and value & ~STATUS_BITS:
            return (f'{frame_type} status = {value:#x} has bits that version '
                    f'{PROTOCOL_VERSION} does not define ({value & ~STATUS_BITS:#x})')
    return None


def seal(body):
    """Return a frame of ``body`` (bytes before the ``*``): its CRC and newline added."""
    return b'%s*%04X\n' % (body, crc16(body))


def encode(frame_type, *fields):
    """
    Return the bytes of one frame, newline included.

    Raises :class:`ProtocolError` for fields :func:`decode` would refuse (not integers, out
    of range), so that every frame encoded decodes to the same type and fields.
    """
    problem = field_problem(frame_type, fields)
    if problem:
        raise ProtocolError(f'cannot encode: {problem}')
    return seal(' '.join([frame_type, *(str(int(v)) for v in fields)]).encode('ascii'))


def decode(line):
    """
    Decode one line (bytes, with or without its line ending) into a :class:`Frame`.

    Only the canonical form is accepted: an upper-case type, single spaces, fields as
    decimal integers without sign ``+``, leading zeros, ``_`` or white space, then ``*`` and
    four upper-case hex digits. Raises :class:`ChecksumError` for a CRC mismatch and
    :class:`ProtocolError` for anything else (too long, no or malformed checksum, a token
    not canonical, unknown type, wrong field count, a field out of range, unknown status
    bits).
    """
    if not isinstance(line, (bytes, bytearray, memoryview)):
        raise ProtocolError(f'a frame is bytes, not {type(line).__name__}')
    line = bytes(line)
    if line.endswith(b'\n'):
        line = line[:-1]
    if line.endswith(b'\r'):
        line = line[:-1]
    if len(line) >= MAX_FRAME:
        raise ProtocolError(f'frame of {len(line)} bytes is longer than {MAX_FRAME - 1}')
    body, star, crc_text = line.rpartition(b'*')
    if not star:
        raise ProtocolError(f'no checksum in {line!r}')
    if not _CRC_TEXT.fullmatch(crc_text):
        raise ProtocolError(f'checksum {crc_text!r} is not four upper-case hex digits')
    crc = int(crc_text, 16)
    if crc != crc16(body):
        raise ChecksumError(f'checksum {crc:04X} does not match {crc16(body):04X} of {body!r}')
    tokens = body.split(b' ')
    if not _BODY_TEXT.fullmatch(body):
        if not _TYPE_TEXT.fullmatch(tokens[0]):
            raise ProtocolError(f'{body!r}: frame type {tokens[0]!r} is not an upper-case word')
        text = next(t for t in tokens[1:] if not _INTEGER_TEXT.fullmatch(t))
        raise ProtocolError(f'{body!r}: field {text!r} is not a canonical decimal integer '
                            "(digits, an optional '-', no leading zero, one space apart)")
    frame_type = tokens[0].decode('ascii')
    fields = tuple(map(int, tokens[1:]))
    problem = field_problem(frame_type, fields, integers=True)
    if problem:
        raise ProtocolError(f'{body!r}: {problem}')
    return Frame(frame_type, fields)


def check_applied(request, seq, requested_uv, applied_uv):
    """Raise :class:`ProtocolError` when an acknowledgement's voltage is not the request's."""
    if abs(applied_uv - requested_uv) > DAC_RESOLUTION_UV:
        raise ProtocolError(f'the board acknowledged {request} {seq} with {applied_uv} uV '
                            f'applied, not the {requested_uv} uV requested (more than the '
                            f"DAC's resolution of {DAC_RESOLUTION_UV} uV apart)")


def volts_to_uv(volts):
    """Volts -> integer microvolts (the wire unit); :class:`ProtocolError` if not finite."""
    microvolts = volts * 1e6
    if not math.isfinite(microvolts):
        raise ProtocolError(f'voltage {volts!r} V is not finite in microvolts')
    return int(round(microvolts))


def uv_to_volts(microvolts):
    """Integer microvolts -> volts."""
    return microvolts * 1e-6


def check_hello_reply(frame):
    """
    Accept a board's answer to HELLO; return its board id, or raise.

    A board with another protocol version answers ``HELLO <its version> ...`` or
    ``E 0 5``; both raise :class:`VersionError`.
    """
    if frame.type == ERROR and len(frame.fields) == 2 and frame.fields[1] == ERR_VERSION:
        raise VersionError(f'the board refused protocol version {PROTOCOL_VERSION}')
    if frame.type != HELLO:
        raise ProtocolError(f'expected a HELLO reply, got {frame}')
    if frame.fields[0] != PROTOCOL_VERSION:
        raise VersionError(f'the board speaks protocol version {frame.fields[0]}, the driver '
                           f'version {PROTOCOL_VERSION}')
    if len(frame.fields) != 2:
        raise ProtocolError(f'a version {PROTOCOL_VERSION} HELLO reply has 2 fields '
                            f'(version, board id), got {frame}')
    return frame.fields[1]


class LineBuffer:
    """
    Collects bytes from a stream and returns complete lines (newline stripped).

    A line is at most ``max_line`` bytes with its newline (:data:`MAX_FRAME`); a longer run
    (noise on the line, or a peer speaking another protocol) is dropped up to the next
    newline, counted once in ``dropped``, and never held in memory beyond ``max_line``
    bytes, however much arrives.
    """

    def __init__(self, max_line=MAX_FRAME):
        self.max_line = int(max_line)
        self._data = bytearray()
        self._discarding = False
        self.dropped = 0

    def feed(self, data):
        """Add bytes; return the list of complete lines now available."""
        data = bytes(data)
        lines = []
        start = 0
        while start < len(data):
            end = data.find(b'\n', start)
            if end < 0:
                self._hold(data, start, len(data))
                break
            self._hold(data, start, end)
            if self._discarding:
                self._discarding = False  # the end of a dropped run
            else:
                lines.append(bytes(self._data))
            self._data.clear()
            start = end + 1
        return lines

    def _hold(self, data, start, end):
        """Keep data[start:end] as part of the current line, unless that makes it too long."""
        if self._discarding:
            return
        if len(self._data) + end - start >= self.max_line:
            self._data.clear()
            self._discarding = True
            self.dropped += 1
        else:
            self._data += data[start:end]

    def clear(self):
        """Forget any partial line."""
        self._data.clear()
        self._discarding = False
