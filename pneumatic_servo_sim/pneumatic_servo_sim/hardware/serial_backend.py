"""
Serial backend: the rig's microcontroller I/O board over a serial line (pyserial).

One request, one reply (protocol: ``serial_protocol.py`` and ``docs/serial_protocol.md``).
The port is opened in raw mode by pyserial; each transaction writes one frame and waits up
to ``timeout`` seconds for the reply carrying the same sequence number. Replies to earlier,
timed-out requests are recognised by their sequence number and skipped, but only until the
deadline: however many lines keep arriving, a transaction ends at its deadline (the
handshake at ``handshake_timeout``). A transaction that times out, gets a frame that does
not decode (bad checksum, not canonical, a field out of range, unknown status bits), an
``E`` frame, or an acknowledgement of another voltage than the one requested (beyond the
DAC's resolution, ``serial_protocol.DAC_RESOLUTION_UV``) raises :class:`BackendError`, as
does a voltage that cannot be sent (not finite, beyond a 32-bit field); how many failures
in a row are tolerated is the driver's choice.

With ``pipelined_writes`` (the driver's choice) :meth:`SerialBackend.write_valve_volts`
returns once the ``W`` frame is written, without waiting for its ``A``: the acknowledgement
is collected before the next request goes out (normally the next sample's ``R``, by which
time it has long arrived), and a missing, refused or corrupt acknowledgement is then
reported by :meth:`SerialBackend.take_write_error` as the failure of that write. Centring
(:meth:`SerialBackend.safe`, ``C``) always waits for its acknowledgement.

At :meth:`SerialBackend.open` the handshake checks the protocol version and tells the
board its watchdog time and the valve centre: if the board hears no valid frame for that
long (the host crashed, the cable came out) it puts the valve at the centre by itself.
"""

import collections
import os
import select
import threading
import time

from . import serial_protocol as proto
from .backend import Backend, BackendError


#: Lines a transaction still looks at once its deadline has passed.
LAST_LOOK_LINES = 16


class SerialBackend(Backend):
    """The I/O board behind a serial port (a USB CDC device, a UART, or a pseudo-terminal)."""

    name = 'serial'

    def __init__(self, port, baudrate=921600, timeout=0.02, board_watchdog=0.1, centre=5.0,
                 handshake_timeout=1.0, pipelined_writes=False):
        super().__init__(centre)
        for name, value in (('timeout', timeout), ('handshake_timeout', handshake_timeout)):
            if not 0.0 < value < float('inf'):
                raise ValueError(f'{name} = {value!r} s must be positive and finite')
        if not 0.0 <= board_watchdog < float('inf'):
            raise ValueError(f'board_watchdog = {board_watchdog!r} s must be 0 (off) or '
                             'positive and finite')
        if not 0 <= proto.volts_to_uv(self.centre) <= proto.VALVE_MAX_UV:
            raise ValueError(f'centre = {centre!r} V is outside the 0-10 V of a board')
        self.port_name = port
        self.baudrate = int(baudrate)
        self.timeout = float(timeout)
        self.board_watchdog = float(board_watchdog)
        self.handshake_timeout = float(handshake_timeout)
        self.board_id = None
        self.board_watchdog_trips = 0
        self.stale_replies = 0
        self._port = None
        self._fd = None
        self._buffer = proto.LineBuffer()
        self._pending = collections.deque()  # lines read but not yet consumed
        self._seq = 0
        self._lock = threading.Lock()
        self.pipelined_writes = bool(pipelined_writes)
        self.write_confirmed = not self.pipelined_writes
        self.applied_volts = None  # last valve voltage the board acknowledged
        self._unacked = None  # (seq, monotonic send time, uV) of a W not yet acknowledged
        self._write_error = None
        self.writes_acknowledged = 0

    # -- connection -------------------------------------------------------------------------
    def open(self):  # noqa: A003
        try:
            import serial
        except ImportError as exc:
            raise BackendError('the serial backend needs pyserial (python3-serial)') from exc
        try:
            self._port = serial.Serial(self.port_name, self.baudrate, timeout=0,
                                       write_timeout=max(self.timeout, 0.1))
        except (serial.SerialException, OSError, ValueError) as exc:
            raise BackendError(f'serial port {self.port_name}: {exc}') from exc
        self._fd = self._port.fileno()
        try:
            try:
                self._port.reset_input_buffer()
            except (serial.SerialException, OSError) as exc:
                raise BackendError(f'serial port {self.port_name}: {exc}') from exc
            self.board_id = self._handshake()
        except Exception:
            self.close()
            raise

    def _handshake(self):
        with self._lock:
            self._buffer.clear()
            self._pending.clear()
            self._unacked = None
            self._send(self._encode(proto.HELLO, proto.PROTOCOL_VERSION,
                                    round(self.board_watchdog * 1e3),
                                    proto.volts_to_uv(self.centre)))
            for line in self._lines(time.monotonic() + self.handshake_timeout):
                try:
                    frame = proto.decode(line)
                except proto.ProtocolError:
                    continue  # left-overs of an earlier session on the line
                if frame.type in (proto.HELLO, proto.ERROR):
                    try:
                        return proto.check_hello_reply(frame)
                    except proto.ProtocolError as exc:
                        raise BackendError(f'serial handshake: {exc}') from exc
            raise BackendError(f'serial port {self.port_name}: no answer to HELLO within '
                               f'{self.handshake_timeout:g} s')

    def close(self):
        port, self._port, self._fd = self._port, None, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a port whose device vanished
                pass

    def describe(self):
        return f'serial: {self.port_name} (board id {self.board_id})'

    # -- I/O --------------------------------------------------------------------------------
    def read_position_volts(self):
        fields = self._transact(proto.READ, proto.POSITION)
        return proto.uv_to_volts(fields[0])

    def write_valve_volts(self, volts):
        uv = self._valve_uv(volts)
        if not self.pipelined_writes:
            fields = self._transact(proto.WRITE, proto.ACK, uv, expect_uv=uv)
            self.applied_volts = proto.uv_to_volts(fields[0])
            return self.applied_volts
        with self._lock:
            if self._fd is None:
                raise BackendError('serial port is not open')
            self._collect_ack()
            seq = self._next_seq()
            self._send(self._encode(proto.WRITE, seq, uv))
            self._unacked = (seq, time.monotonic(), uv)
        return volts  # what was sent; the board's acknowledgement is checked later

    def take_write_error(self):
        """Return a failed pipelined write found since the last call (BackendError or None)."""
        with self._lock:
            error, self._write_error = self._write_error, None
        return error

    def safe(self):
        fields = self._transact(proto.CENTRE, proto.ACK, expect_uv=self._valve_uv(self.centre))
        return proto.uv_to_volts(fields[0])

    @staticmethod
    def _valve_uv(volts):
        try:
            return proto.volts_to_uv(volts)
        except proto.ProtocolError as exc:
            raise BackendError(f'cannot send the valve voltage: {exc}') from exc

    @staticmethod
    def _encode(frame_type, *fields):
        try:
            return proto.encode(frame_type, *fields)
        except proto.ProtocolError as exc:
            raise BackendError(str(exc)) from exc

    def _next_seq(self):
        self._seq = (self._seq + 1) % proto.SEQ_MODULO
        return self._seq

    def _transact(self, request, reply_type, *fields, expect_uv=None):
        """Send one request; return the reply's fields after the sequence number."""
        with self._lock:
            if self._fd is None:
                raise BackendError('serial port is not open')
            self._collect_ack()
            seq = self._next_seq()
            self._send(self._encode(request, seq, *fields))
            return self._await_reply(request, seq, reply_type, time.monotonic() + self.timeout,
                                     expect_uv)

    def _collect_ack(self):
        """Take the acknowledgement of a pipelined W (caller holds the lock)."""
        if self._unacked is None:
            return
        seq, sent, uv = self._unacked
        self._unacked = None
        try:
            # Normally long arrived; else wait out what is left of its timeout.
            fields = self._await_reply(proto.WRITE, seq, proto.ACK, sent + self.timeout, uv)
        except BackendError as exc:
            self._write_error = exc
        else:
            self.applied_volts = proto.uv_to_volts(fields[0])
            self.writes_acknowledged += 1

    def _await_reply(self, request, seq, reply_type, deadline, expect_uv=None):
        for line in self._lines(deadline):
            try:
                frame = proto.decode(line)
            except proto.ProtocolError as exc:
                raise BackendError(f'bad reply to {request} {seq}: {exc}') from exc
            if frame.type == proto.HELLO or frame.fields[0] != seq:
                self.stale_replies += 1  # the answer to an earlier, timed-out request
                continue
            if frame.type == proto.ERROR:
                code = frame.fields[1]
                raise BackendError(f'board refused {request} {seq}: error {code} '
                                   f'({proto.ERROR_CODES[code]})')
            if frame.type != reply_type:
                raise BackendError(f'expected {reply_type} to {request} {seq}, got {frame}')
            if frame.fields[-1] & proto.STATUS_WATCHDOG:
                self.board_watchdog_trips += 1
            if expect_uv is not None:
                try:
                    proto.check_applied(request, seq, expect_uv, frame.fields[1])
                except proto.ProtocolError as exc:
                    raise BackendError(str(exc)) from exc
            return frame.fields[1:]
        raise BackendError(f'no reply to {request} {seq} within {self.timeout:g} s')

    def _send(self, data):
        try:
            os.write(self._fd, data)
        except (OSError, TypeError) as exc:  # TypeError: closed meanwhile (no descriptor)
            raise BackendError(f'serial write failed: {exc}') from exc

    def _lines(self, deadline):
        """
        Yield the lines that arrive until ``deadline`` (monotonic s), then stop.

        Lines are taken only while the deadline has not passed, however fast they come;
        at the deadline there is one last look, at a bounded number of lines already
        received (a reply may be waiting unread when the thread was late to look).
        """
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            if self._pending:
                yield self._pending.popleft()
            else:
                self._read(remaining)
        if len(self._pending) < LAST_LOOK_LINES:  # what has arrived meanwhile, if few lines wait
            self._read(0.0)
        for _ in range(min(len(self._pending), LAST_LOOK_LINES)):
            yield self._pending.popleft()

    def _read(self, timeout):
        """Wait up to ``timeout`` s for input; add the complete lines it brings to pending."""
        try:
            ready, _, _ = select.select([self._fd], [], [], timeout)
            if not ready:
                return
            data = os.read(self._fd, 4096)
        except (OSError, TypeError, ValueError) as exc:  # also: closed meanwhile
            raise BackendError(f'serial read failed: {exc}') from exc
        if not data:
            raise BackendError('serial port closed by the other end')
        self._pending.extend(self._buffer.feed(data))
