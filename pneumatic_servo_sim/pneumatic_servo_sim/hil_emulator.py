"""
Hardware-in-the-loop emulator: the rig's I/O board on a pseudo-terminal, the plant behind it.

    hil_emulator --link /tmp/rig_tty            # then: rig_driver -p backend:=serial
                                                #        -p serial.port:=/tmp/rig_tty

One process plays the microcontroller board of ``docs/serial_protocol.md`` on the master
end of a pseudo-terminal pair; the driver opens the slave end (its path is printed, and
``--link`` makes a symlink to it) as it would open the board's USB serial port. Behind the
protocol the nonlinear rig simulator (``plant_factory.make_plant``) runs in real time: each
time a frame arrives, and whenever the line has been idle for ``idle_period`` (the process:
``--idle-period``, default 1 ms), the plant is integrated from the last instant to
``time.monotonic()`` with the valve voltage held, in steps of at most 1 ms, so a command
acts on the plant within the time it takes to arrive. Keeping the plant integrated while
the line is idle keeps that work out of the replies, as a real board answers ``R`` at once
(what integrating on the ``R`` cost: docs/simulator.md). The potentiometer is the plant's
position sensor (its noise and 12-bit quantisation) seen through a linear characteristic,
``V = pot_offset + pot_direction * pot_gain * y``.

The board logic (:class:`BoardEmulator`) is separate from the pty plumbing
(:class:`HilEmulator`), and both can run inside a test process; the fault switches of
:class:`~pneumatic_servo_sim.hil_faults.BoardFaults` (``silent``, ``corrupt_replies``,
``flood``, ``wrong_ack_uv``, ``chaos`` ...), ``link_down`` and ``version`` let tests break
the link on purpose (the process: ``--chaos``).
"""

import argparse
import os
import random
import select
import signal
import subprocess
import sys
import threading
import time
import tty

from pneumatic_servo_sim.core.valve import COMMAND_CENTRE as PLANT_CENTRE
from pneumatic_servo_sim.hardware import serial_protocol as proto
from pneumatic_servo_sim.hil_faults import BoardFaults, FLOOD_FRAMES
from pneumatic_servo_sim.plant_factory import make_plant


class BoardEmulator(BoardFaults):
    """
    The I/O board's side of the protocol, on top of a plant stepped in real time.

    Args:
        plant: a :class:`~pneumatic_servo_sim.core.base.Plant` (u in V from its 5 V centre).
        pot_offset: potentiometer voltage at y = 0, V.
        pot_gain: potentiometer volts per metre (> 0).
        pot_direction: +1, or -1 for a potentiometer wired the other way round.
        max_step: longest plant integration step, s.
        board_id: number the board reports in its HELLO reply.
        clock: monotonic time source, s.
        dac_bits: resolution of the valve DAC over 0-10 V (None: the voltage asked for is
            applied exactly); the board acknowledges the voltage of the DAC code it set.

    Attributes:
        valve_volts: valve voltage being applied, V.
        link_down: when True, frames are lost on the way in (neither acted on nor answered,
            and the watchdog not fed): a cable glitch.
        version: protocol version the board speaks.
        (and the fault switches of :class:`~pneumatic_servo_sim.hil_faults.BoardFaults`)
        watchdog_trips: times the board's watchdog centred the valve.
        frames, bad_frames: frames received, and those refused (CRC, format).
        lost_frames: frames lost to ``link_down``.
        history: (monotonic time, valve voltage) of every change of the valve voltage.

    """

    def __init__(self, plant, pot_offset=0.0, pot_gain=10.0 / 0.45, pot_direction=1,
                 max_step=1e-3, board_id=1, clock=time.monotonic, dac_bits=None):
        super().__init__()
        self.plant = plant
        self.pot_offset = pot_offset
        self.pot_gain = pot_gain
        self.pot_direction = pot_direction
        self.max_step = max_step
        self.board_id = board_id
        self.clock = clock
        self.version = proto.PROTOCOL_VERSION
        self.dac_bits = dac_bits
        self.link_down = False
        self.centre = PLANT_CENTRE
        self.watchdog = None  # s; set by HELLO
        self.hello = False
        self.valve_volts = PLANT_CENTRE
        self.watchdog_trips = 0
        self.frames = 0
        self.lost_frames = 0
        self.bad_frames = 0
        self.history = []
        self._watchdog_flag = False
        self._last_frame = None
        self._t = clock()
        self._lock = threading.Lock()

    # -- plant in real time -------------------------------------------------------------------
    def advance(self, now=None):
        """Integrate the plant up to ``now`` (default: the clock), holding the valve voltage."""
        now = self.clock() if now is None else now
        with self._lock:
            self._advance_locked(now)

    def _advance_locked(self, now):
        while now - self._t > 1e-6:
            end = now
            if self.watchdog is not None and self._last_frame is not None and \
                    self.valve_volts != self.centre:
                expiry = self._last_frame + self.watchdog
                if expiry <= self._t:
                    self._watchdog_centre(self._t)
                    continue
                end = min(end, expiry)
            dt = min(self.max_step, end - self._t)
            self.plant.step(self.valve_volts - PLANT_CENTRE, dt)
            self._t += dt

    def _watchdog_centre(self, t):
        self._set_valve(self.centre, t)
        self.watchdog_trips += 1
        self._watchdog_flag = True

    def _set_valve(self, volts, t):
        if volts != self.valve_volts:
            self.valve_volts = volts
            self.history.append((t, volts))

    def resync(self):
        """Start real time now (after a slow start-up that the plant should not live through)."""
        with self._lock:
            self._t = self.clock()

    def position_volts(self):
        """Return the potentiometer voltage of the current (measured) position, V."""
        return self.pot_offset + self.pot_direction * self.pot_gain * self.plant.measure()

    # -- protocol -----------------------------------------------------------------------------
    def handle(self, line, now=None):
        """Act on one received line; return the reply bytes (b'' when there is none)."""
        now = self.clock() if now is None else now
        if self.lose_request():
            return b''
        with self._lock:
            self._advance_locked(now)
            if self.link_down:
                self.lost_frames += 1
                return b''
            self.frames += 1
            return self._reply(line, now)

    def _reply(self, line, now):
        """Act on one line; return the bytes of the reply, misbehaving as switched."""
        frame_type, fields = self._answer(line, now)
        return self.emit(frame_type, fields)

    def _answer(self, line, now):
        """Act on one line; return the reply as (frame type, fields)."""
        try:
            frame = proto.decode(line)
        except proto.ChecksumError:
            self.bad_frames += 1
            return proto.ERROR, (0, proto.ERR_CRC)
        except proto.ProtocolError:
            self.bad_frames += 1
            return proto.ERROR, (0, proto.ERR_FORMAT)
        self._last_frame = now
        if frame.type == proto.HELLO:
            return self._on_hello(frame, now)
        seq = frame.fields[0]
        if frame.type not in (proto.READ, proto.WRITE, proto.CENTRE):
            return proto.ERROR, (seq, proto.ERR_UNKNOWN)
        if not self.hello:
            return proto.ERROR, (seq, proto.ERR_NO_HELLO)
        status = proto.STATUS_WATCHDOG if self._watchdog_flag else 0
        self._watchdog_flag = False
        if frame.type == proto.READ:
            volts = self.position_volts()
            return proto.POSITION, (seq, proto.volts_to_uv(volts), status)
        if frame.type == proto.WRITE:
            if not 0 <= frame.fields[1] <= proto.VALVE_MAX_UV:
                return proto.ERROR, (seq, proto.ERR_RANGE)
            self._set_valve(self._dac(proto.uv_to_volts(frame.fields[1])), now)
        else:
            self._set_valve(self.centre, now)
        return proto.ACK, (seq, proto.volts_to_uv(self.valve_volts), status)

    def _dac(self, volts):
        """Return the voltage of the DAC code nearest to ``volts``."""
        if self.dac_bits is None:
            return volts
        step = 10.0 / (2 ** self.dac_bits - 1)
        return round(volts / step) * step

    def _on_hello(self, frame, now):
        if len(frame.fields) != 3 or frame.fields[0] != self.version:
            self.hello = False
            self._set_valve(self.centre, now)
            return proto.ERROR, (0, proto.ERR_VERSION)
        if not 0 <= frame.fields[2] <= proto.VALVE_MAX_UV:
            self.hello = False
            self._set_valve(self.centre, now)
            return proto.ERROR, (0, proto.ERR_RANGE)
        self.hello = True
        self.watchdog = frame.fields[1] * 1e-3 if frame.fields[1] > 0 else None
        self.centre = self._dac(proto.uv_to_volts(frame.fields[2]))
        self._set_valve(self.centre, now)
        self._watchdog_flag = False
        return proto.HELLO, (self.version, self.board_id)

    def chatter(self):
        """Bytes the board sends unprompted now: stale frames while ``flooding``, else b''."""
        return self.stale_frames(FLOOD_FRAMES) if self.flooding else b''


class HilEmulator:
    """
    A :class:`BoardEmulator` served on a pseudo-terminal by a background thread.

    ``port`` is the slave end's path (what the driver opens); ``link``, if given, is made a
    symlink to it. Use as a context manager, or :meth:`start` / :meth:`stop`.
    """

    def __init__(self, board, link=None, idle_period=0.01):
        self.board = board
        self.link = link
        self.idle_period = idle_period
        self.port = None
        self._master = self._slave = None
        self._thread = None
        self._stop = threading.Event()

    def start(self):
        """Open the pty pair and start serving it; return the slave's path."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a byte pipe like a UART
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        if self.link:
            if os.path.lexists(self.link):
                os.unlink(self.link)
            os.symlink(self.port, self.link)
        self._stop.clear()
        self.board.resync()
        self._thread = threading.Thread(target=self._serve, name='hil_emulator', daemon=True)
        self._thread.start()
        return self.link or self.port

    def _serve(self):
        buffer = proto.LineBuffer()
        board = self.board
        while not self._stop.is_set():
            flooding = [self._master] if board.flooding else []
            ready, writable, _ = select.select([self._master], flooding, [], self.idle_period)
            if writable:  # keep the line full, as fast as the host drains it
                self._write(board.chatter())
            if not ready:
                board.advance()
                continue
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                continue
            except OSError:  # EIO while no one has the slave open on some kernels
                time.sleep(self.idle_period)
                continue
            for line in buffer.feed(data):
                reply = board.handle(line)
                if reply:
                    self._write(reply)

    def _write(self, data):
        try:
            os.write(self._master, data)
        except BlockingIOError:
            pass  # no reader is draining the line: the data is lost, as on a UART
        except OSError:
            pass  # EIO while no one has the slave open on some kernels

    def stop(self):
        """Stop serving and close the pty pair."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        if self.link and os.path.islink(self.link):
            os.unlink(self.link)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


def make_board(seed=0, initial_position=0.225, model='nonlinear', pot_offset=0.0,
               pot_gain=10.0 / 0.45, pot_direction=1):
    """Return a board emulator in front of a freshly built plant (``plant_factory`` parameters)."""
    # No modelled I/O delay (rig.io_delay 0): the emulated board runs on the wall clock, so
    # the loop's own latency delays each command, and the plant is integrated in chunks of
    # whatever length the line leaves idle, not one sample at a time.
    plant = make_plant({'model': model, 'seed': seed, 'initial_position': initial_position,
                        'rig.io_delay': 0.0})
    plant.step(0.0, 1e-4)  # load or compile the compiled kernels now, not at the first frame
    board = BoardEmulator(plant, pot_offset=pot_offset, pot_gain=pot_gain,
                          pot_direction=pot_direction)
    return board


def start_process(link, *args, timeout=30.0):
    """
    Start ``hil_emulator --link link [args]`` as a child process; return it once serving.

    For tests and benches; the caller terminates it (SIGTERM) when done.
    """
    proc = subprocess.Popen([sys.executable, '-m', 'pneumatic_servo_sim.hil_emulator',
                             '--link', str(link), *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    line = proc.stdout.readline() if ready else ''
    if 'serving' not in line:
        proc.kill()
        raise RuntimeError(f'hil_emulator did not start: {line!r} {proc.stderr.read()!r}')
    return proc


def main(argv=None):
    """Run the emulator as its own process until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(prog='hil_emulator',
                                     description=__doc__.strip().split('\n')[0])
    parser.add_argument('--link', help='make this path a symlink to the pty slave')
    parser.add_argument('--model', default='nonlinear', choices=('nonlinear', 'linear'))
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--initial-position', type=float, default=0.225, help='m')
    parser.add_argument('--pot-offset', type=float, default=0.0, help='V at y = 0')
    parser.add_argument('--pot-gain', type=float, default=10.0 / 0.45, help='V/m')
    parser.add_argument('--pot-reversed', action='store_true')
    parser.add_argument('--idle-period', type=float, default=0.001,
                        help='s: integrate the plant at least this often while the line is '
                        'idle, so that replies do not wait for it')
    parser.add_argument('--chaos', type=float, default=0.0,
                        help='probability that a reply suffers a random fault (lost, stale, '
                        'corrupt, cut short, flooded, garbage, wrong acknowledgement ...; '
                        'hil_faults.py)')
    parser.add_argument('--chaos-seed', type=int, default=0, help='seed of those faults')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority of this process (0: normal scheduling); a '
                        "board is its own hardware, unaffected by the host's load")
    args = parser.parse_args(argv)
    if args.priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.priority))
        except OSError as exc:
            print(f'hil_emulator: SCHED_FIFO {args.priority} refused ({exc})', file=sys.stderr)
    board = make_board(args.seed, args.initial_position, args.model, args.pot_offset,
                       args.pot_gain, -1 if args.pot_reversed else 1)
    if args.chaos > 0.0:
        board.chaos = (random.Random(args.chaos_seed), args.chaos)
    board.resync()
    emulator = HilEmulator(board, link=args.link, idle_period=args.idle_period)
    emulator.start()

    def stop(*_):
        emulator._stop.set()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(f'hil_emulator: serving on {emulator.port}'
          + (f' (link {args.link})' if args.link else ''), flush=True)
    try:
        while emulator._thread.is_alive():
            emulator._thread.join(timeout=0.2)
    finally:
        emulator.stop()
        print(f'hil_emulator: {board.frames} frames, {board.bad_frames} refused, '
              f'{board.watchdog_trips} watchdog trips', file=sys.stderr, flush=True)


if __name__ == '__main__':
    main()
