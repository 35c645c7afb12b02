r"""
Line protocol between the driver and the rig's microcontroller I/O board: the codec.

Pure functions, no I/O; the full specification (message table, timeouts, handshake, board
watchdog) is ``docs/serial_protocol.md`` in this package. In short, a frame is one ASCII
line::

    <TYPE> <field> <field> ... *<CRC>\n

``TYPE`` is an upper-case word, fields are decimal integers separated by single spaces, and
``CRC`` is the CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection,
no final XOR; check value 0x29B1 for ``123456789``) of every byte before the ``*``, as four
upper-case hex digits. Voltages travel as integer microvolts, so that neither end needs
floating-point formatting and no resolution of a 16-bit converter is lost.
"""

import binascii
import dataclasses

PROTOCOL_VERSION = 1
MAX_FRAME = 80  # bytes including the newline; longer input is garbage and is dropped
SEQ_MODULO = 65536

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

#: Number of integer fields each frame type carries.
FIELD_COUNTS = {HELLO: None, READ: 1, WRITE: 2, CENTRE: 1, POSITION: 3, ACK: 3, ERROR: 2}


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


def encode(frame_type, *fields):
    """Return the bytes of one frame, newline included."""
    body = ' '.join([frame_type, *(str(int(v)) for v in fields)]).encode('ascii')
    return b'%s*%04X\n' % (body, crc16(body))


def decode(line):
    """
    Decode one line (bytes, with or without the newline) into a :class:`Frame`.

    Raises :class:`ChecksumError` for a CRC mismatch and :class:`ProtocolError` for
    anything else malformed (no ``*``, bad hex, unknown type, wrong field count, a field
    that is not a decimal integer).
    """
    line = line.rstrip(b'\r\n')
    if len(line) >= MAX_FRAME:
        raise ProtocolError(f'frame of {len(line)} bytes is longer than {MAX_FRAME - 1}')
    body, star, crc_text = line.rpartition(b'*')
    if not star:
        raise ProtocolError(f'no checksum in {line!r}')
    if len(crc_text) != 4:
        raise ProtocolError(f'checksum {crc_text!r} is not four hex digits')
    try:
        crc = int(crc_text, 16)
    except ValueError:
        raise ProtocolError(f'checksum {crc_text!r} is not four hex digits') from None
    if crc != crc16(body):
        raise ChecksumError(f'checksum {crc:04X} does not match {crc16(body):04X} of {body!r}')
    try:
        parts = body.decode('ascii').split(' ')
    except UnicodeDecodeError:
        raise ProtocolError(f'non-ASCII frame {body!r}') from None
    frame_type, texts = parts[0], parts[1:]
    if frame_type not in FIELD_COUNTS:
        raise ProtocolError(f'unknown frame type {frame_type!r}')
    expected = FIELD_COUNTS[frame_type]
    if expected is not None and len(texts) != expected:
        raise ProtocolError(f'{frame_type} frame has {len(texts)} fields, expected {expected}')
    try:
        fields = tuple(int(t) for t in texts)
    except ValueError:
        raise ProtocolError(f'{body!r}: fields must be decimal integers') from None
    return Frame(frame_type, fields)


def volts_to_uv(volts):
    """Volts -> integer microvolts (the wire unit)."""
    return int(round(volts * 1e6))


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
    if frame.type != HELLO or len(frame.fields) < 2:
        raise ProtocolError(f'expected a HELLO reply, got {frame}')
    if frame.fields[0] != PROTOCOL_VERSION:
        raise VersionError(f'the board speaks protocol version {frame.fields[0]}, the driver '
                           f'version {PROTOCOL_VERSION}')
    return frame.fields[1]


class LineBuffer:
    """
    Collects bytes from a stream and returns complete lines (newline stripped).

    An unterminated run longer than :data:`MAX_FRAME` is dropped up to the next newline
    (noise on the line, or a peer speaking another protocol), and counted in ``dropped``.
    """

    def __init__(self):
        self._data = bytearray()
        self._discarding = False
        self.dropped = 0

    def feed(self, data):
        """Add bytes; return the list of complete lines now available."""
        self._data += data
        lines = []
        while True:
            end = self._data.find(b'\n')
            if end < 0:
                if len(self._data) >= MAX_FRAME:
                    self._data.clear()
                    if not self._discarding:
                        self.dropped += 1
                    self._discarding = True
                return lines
            line = bytes(self._data[:end])
            del self._data[:end + 1]
            if self._discarding or len(line) >= MAX_FRAME:
                self._discarding = False
                if len(line) >= MAX_FRAME:
                    self.dropped += 1
                continue
            lines.append(line)

    def clear(self):
        """Forget any partial line."""
        self._data.clear()
        self._discarding = False
