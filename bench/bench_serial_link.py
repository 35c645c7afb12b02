"""How long a serial transaction lasts when the board misbehaves: floods and garbage.

A hostile board of this script's own (a thread on a pty, not ``hil_emulator``, so that the
same script measures any version of the backend) and ``SerialBackend`` with the driver's
default ``serial.timeout`` of 8 ms and a 1 s handshake timeout. Figures (JSON lines, the
median of three runs, and the longest as ``max``):

- ``serial_flood_read_ms``: one ``R`` transaction while the board sends stale-sequence
  ``P`` frames for 2 s and never the awaited reply; target: the 8 ms timeout.
- ``serial_garbage_handshake_ms``: the handshake while the board sends 2 s of garbage
  lines and only then answers ``HELLO``; target: the 1 s handshake timeout (the backend
  gives up with an error by then).

Run: ``tools/ros_env.sh python bench/bench_serial_link.py`` from the repository root; to
measure another tree's backend, put that tree's ``pneumatic_servo_sim`` first on
``PYTHONPATH``.
"""

import json
import os
import statistics
import threading
import time
import tty

from pneumatic_servo_sim.hardware import serial_protocol as proto
from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.serial_backend import SerialBackend

FLOOD_S = 2.0
REPEATS = 3
TIMEOUT = 0.008
HANDSHAKE_TIMEOUT = 1.0


class HostileBoard:
    """A pty whose board side floods ``chunk`` for ``FLOOD_S`` after the trigger line."""

    def __init__(self, trigger, chunk, after=b''):
        self.trigger, self.chunk, self.after = trigger, chunk, after
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self._slave = slave
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _lines(self):
        buffer = b''
        while not self._stop.is_set():
            try:
                buffer += os.read(self.master, 4096)
            except OSError:  # the backend has closed the line
                return
            while b'\n' in buffer:
                line, buffer = buffer.split(b'\n', 1)
                yield line

    def _write(self, data):
        try:
            os.write(self.master, data)
        except OSError:  # the backend has closed the line
            self._stop.set()

    def _serve(self):
        for line in self._lines():
            if line.startswith(b'HELLO') and self.trigger != b'HELLO':
                self._write(proto.encode(proto.HELLO, proto.PROTOCOL_VERSION, 1))
            elif line.startswith(self.trigger):
                # Blocking writes of whole chunks keep the line's buffer full: whenever the
                # backend looks, more is waiting.
                end = time.monotonic() + FLOOD_S
                while time.monotonic() < end and not self._stop.is_set():
                    self._write(self.chunk)
                self._write(self.after)

    def close(self):
        self._stop.set()
        os.close(self.master)
        os.close(self._slave)


def timed(action):
    """Run ``action``; return (elapsed ms, what it raised or returned)."""
    start = time.monotonic()
    try:
        outcome = action()
    except BackendError as exc:
        outcome = f'BackendError: {exc}'
    return (time.monotonic() - start) * 1e3, outcome


def flood_read():
    stale = b''.join(proto.encode(proto.POSITION, 60000 + i, 4_000_000, 0) for i in range(256))
    board = HostileBoard(b'R', stale)
    backend = SerialBackend(board.port, timeout=TIMEOUT, handshake_timeout=HANDSHAKE_TIMEOUT)
    try:
        backend.open()
        return timed(backend.read_position_volts)
    finally:
        backend.close()
        board.close()


def garbage_handshake():
    board = HostileBoard(b'HELLO', b'garbage \t+1 0x29 *ZZZZ\n' * 256,
                         after=proto.encode(proto.HELLO, proto.PROTOCOL_VERSION, 1))
    backend = SerialBackend(board.port, timeout=TIMEOUT, handshake_timeout=HANDSHAKE_TIMEOUT)
    try:
        return timed(backend.open)
    finally:
        backend.close()
        board.close()


def main():
    for name, run, target in (('serial_flood_read_ms', flood_read, TIMEOUT * 1e3),
                              ('serial_garbage_handshake_ms', garbage_handshake,
                               HANDSHAKE_TIMEOUT * 1e3)):
        runs = [run() for _ in range(REPEATS)]
        elapsed = sorted(ms for ms, _ in runs)
        print(json.dumps({'name': name, 'value': round(statistics.median(elapsed), 2),
                          'unit': 'ms', 'target': target, 'max': round(elapsed[-1], 2),
                          'outcome': str(runs[-1][1])[:120]}), flush=True)


if __name__ == '__main__':
    main()
