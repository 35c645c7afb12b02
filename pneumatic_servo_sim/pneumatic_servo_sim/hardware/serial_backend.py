"""
Serial backend: the rig's microcontroller I/O board over a serial line (pyserial).

One request, one reply (protocol: ``serial_protocol.py`` and ``docs/serial_protocol.md``).
The port is opened in raw mode by pyserial; each transaction writes one frame and waits up
to ``timeout`` seconds for the reply carrying the same sequence number. Replies to earlier,
timed-out requests are recognised by their sequence number and skipped. A transaction that
times out, gets a bad checksum or an ``E`` frame raises :class:`BackendError`; how many
failures in a row are tolerated is the driver's choice.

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

import os
import select
import threading
import time

from . import serial_protocol as proto
from .backend import Backend, BackendError


class SerialBackend(Backend):
    """The I/O board behind a serial port (a USB CDC device, a UART, or a pseudo-terminal)."""

    name = 'serial'

    def __init__(self, port, baudrate=921600, timeout=0.02, board_watchdog=0.1, centre=5.0,
                 handshake_timeout=1.0, pipelined_writes=False):
        super().__init__(centre)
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
        self._pending = []  # lines read but not yet consumed
        self._seq = 0
        self._lock = threading.Lock()
        self.pipelined_writes = bool(pipelined_writes)
        self.write_confirmed = not self.pipelined_writes
        self.applied_volts = None  # last valve voltage the board acknowledged
        self._unacked = None  # (seq, monotonic send time) of a W not yet acknowledged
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
            self._port.reset_input_buffer()
            self.board_id = self._handshake()
        except Exception:
            self.close()
            raise

    def _handshake(self):
        with self._lock:
            self._buffer.clear()
            self._pending.clear()
            self._unacked = None
            self._send(proto.encode(proto.HELLO, proto.PROTOCOL_VERSION,
                                    round(self.board_watchdog * 1e3),
                                    proto.volts_to_uv(self.centre)))
            deadline = time.monotonic() + self.handshake_timeout
            while True:
                line = self._next_line(deadline)
                if line is None:
                    raise BackendError(f'serial port {self.port_name}: no answer to HELLO '
                                       f'within {self.handshake_timeout:g} s')
                try:
                    frame = proto.decode(line)
                except proto.ProtocolError:
                    continue  # left-overs of an earlier session on the line
                if frame.type in (proto.HELLO, proto.ERROR):
                    try:
                        return proto.check_hello_reply(frame)
                    except proto.ProtocolError as exc:
                        raise BackendError(f'serial handshake: {exc}') from exc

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
        if not self.pipelined_writes:
            fields = self._transact(proto.WRITE, proto.ACK, proto.volts_to_uv(volts))
            self.applied_volts = proto.uv_to_volts(fields[0])
            return self.applied_volts
        with self._lock:
            if self._fd is None:
                raise BackendError('serial port is not open')
            self._collect_ack()
            seq = self._next_seq()
            self._send(proto.encode(proto.WRITE, seq, proto.volts_to_uv(volts)))
            self._unacked = (seq, time.monotonic())
        return volts  # what was sent; the board's acknowledgement is checked later

    def take_write_error(self):
        """Return a failed pipelined write found since the last call (BackendError or None)."""
        with self._lock:
            error, self._write_error = self._write_error, None
        return error

    def safe(self):
        fields = self._transact(proto.CENTRE, proto.ACK)
        return proto.uv_to_volts(fields[0])

    def _next_seq(self):
        self._seq = (self._seq + 1) % proto.SEQ_MODULO
        return self._seq

    def _transact(self, request, reply_type, *fields):
        """Send one request; return the reply's fields after the sequence number."""
        with self._lock:
            if self._fd is None:
                raise BackendError('serial port is not open')
            self._collect_ack()
            seq = self._next_seq()
            self._send(proto.encode(request, seq, *fields))
            return self._await_reply(request, seq, reply_type, time.monotonic() + self.timeout)

    def _collect_ack(self):
        """Take the acknowledgement of a pipelined W (caller holds the lock)."""
        if self._unacked is None:
            return
        seq, sent = self._unacked
        self._unacked = None
        try:
            # Normally long arrived; else wait out what is left of its timeout.
            fields = self._await_reply(proto.WRITE, seq, proto.ACK,
                                       max(sent + self.timeout, time.monotonic()))
        except BackendError as exc:
            self._write_error = exc
        else:
            self.applied_volts = proto.uv_to_volts(fields[0])
            self.writes_acknowledged += 1

    def _await_reply(self, request, seq, reply_type, deadline):
        while True:
            line = self._next_line(deadline)
            if line is None:
                raise BackendError(f'no reply to {request} {seq} within {self.timeout:g} s')
            try:
                frame = proto.decode(line)
            except proto.ProtocolError as exc:
                raise BackendError(f'bad reply to {request} {seq}: {exc}') from exc
            if not frame.fields or frame.fields[0] != seq:
                self.stale_replies += 1  # the answer to an earlier, timed-out request
                continue
            if frame.type == proto.ERROR:
                code = frame.fields[1]
                raise BackendError(f'board refused {request} {seq}: error {code} '
                                   f'({proto.ERROR_CODES.get(code, "?")})')
            if frame.type != reply_type:
                raise BackendError(f'expected {reply_type} to {request} {seq}, got {frame}')
            if frame.fields[-1] & proto.STATUS_WATCHDOG:
                self.board_watchdog_trips += 1
            return frame.fields[1:]

    def _send(self, data):
        try:
            os.write(self._fd, data)
        except OSError as exc:
            raise BackendError(f'serial write failed: {exc}') from exc

    def _next_line(self, deadline):
        """Return the next complete line, or None at the deadline."""
        if self._pending:
            return self._pending.pop(0)
        while True:
            # At the deadline one last look (a reply may be waiting unread), then give up.
            remaining = deadline - time.monotonic()
            try:
                ready, _, _ = select.select([self._fd], [], [], max(0.0, remaining))
                if not ready:
                    return None
                data = os.read(self._fd, 4096)
            except OSError as exc:
                raise BackendError(f'serial read failed: {exc}') from exc
            if not data:
                raise BackendError('serial port closed by the other end')
            lines = self._buffer.feed(data)
            if lines:
                self._pending.extend(lines[1:])
                return lines[0]
            if remaining <= 0:
                return None
