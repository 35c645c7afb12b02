"""A fake clock, a fake backend and a recording logger for the rig driver's ROS-free parts.

Nothing here sleeps: the clock only moves when a test (or the fake sleep, or a read that
is given a duration) moves it, so the timing tests are exact and deterministic.
"""

from pneumatic_servo_sim.hardware.backend import Backend, BackendError

MS = 1_000_000  # ns


class FakeClock:
    """A steady clock in integer ns that moves only when told; ``sleep`` moves it."""

    def __init__(self, start_ns=1_000 * MS):
        self.now_ns = start_ns
        self.sleeps = []

    def __call__(self):
        return self.now_ns

    def advance(self, ns):
        self.now_ns += int(ns)

    def sleep(self, seconds):
        self.sleeps.append(seconds)
        self.advance(round(seconds * 1e9))


class FakeBackend(Backend):
    """A backend whose potentiometer is ``volts`` and whose valve writes are recorded.

    Attributes:
        volts: what the next read returns, V.
        read_error, write_error: when set (a message), reads / writes raise BackendError.
        read_ns: a read takes this long on ``clock`` (when given).
        writes: every voltage written, in order.
        pending_error: a late write failure that ``take_write_error`` hands out once.

    """

    name = 'fake'

    def __init__(self, centre=5.0, volts=5.0, clock=None, read_ns=0):
        super().__init__(centre)
        self.volts = volts
        self.clock = clock
        self.read_ns = read_ns
        self.read_error = None
        self.write_error = None
        self.pending_error = None
        self.writes = []
        self.reads = 0
        self.opened = self.closed = False

    def open(self):
        self.opened = True

    def read_position_volts(self):
        self.reads += 1
        if self.clock is not None:
            self.clock.advance(self.read_ns)
        if self.read_error:
            raise BackendError(self.read_error)
        return self.volts

    def write_valve_volts(self, volts):
        if self.write_error:
            raise BackendError(self.write_error)
        self.writes.append(volts)
        return volts

    def take_write_error(self):
        error, self.pending_error = self.pending_error, None
        return error

    def close(self):
        self.closed = True

    @property
    def valve(self):
        """The voltage last written (the centre before any write)."""
        return self.writes[-1] if self.writes else self.centre


class RecordingLog:
    """A logger that keeps ``(level, message)`` of everything said to it."""

    def __init__(self):
        self.records = []

    def info(self, message):
        self.records.append(('info', message))

    def warning(self, message):
        self.records.append(('warning', message))

    def error(self, message):
        self.records.append(('error', message))

    def said(self, level, text):
        """Tell whether a message at ``level`` contains ``text``."""
        return any(lv == level and text in message for lv, message in self.records)
