"""
The rig driver's fault policy: when the valve goes to its centre, and what keeps it there.

Two kinds of safe state, both with the valve at its centre (closed, the carriage holds):

- **Stale commands** (not a fault): no command for ``command_timeout``. The valve is
  centred once and stays there until the next command, which releases it.
- **A latched fault**: the position outside the soft limits ``[position_min,
  position_max]`` (or not a number), ``max_errors`` failed reads in a row, ``max_errors``
  failed valve writes in a row (counted apart from the reads, so a device that answers
  every read but refuses every write latches too), or any reason a caller gives
  (calibration failed, the sampling thread failed). Commands are ignored while it is
  latched; only :meth:`FaultSupervisor.reset` clears it, and not while the position is
  still outside the soft limits. When centring the valve fails as well, the reason says
  so: the valve may not be centred, and diagnostics must not hide that.

A fault always ends with the valve centred. When the latch's centring is not acknowledged,
:meth:`FaultSupervisor.retry_centring` (called by the driver on every sample instead of a
read) tries it again, for at most ``centre_retry_ns``; a read in between would keep the
serial board's own watchdog fed while the valve may still be open, so none is made. Past
that bound the supervisor goes ``silent``: the driver sends the device nothing at all, and
the board's watchdog centres the valve by itself (a board without one, IIO or NI-DAQmx,
keeps whatever the last failed write left: the reason says the valve may not be centred).

A single failed read or write is counted (``comm_errors``) and its sample skipped. Writes
that the device acknowledges later (the serial backend's pipelined commands) count as
succeeded once the device's acknowledgement counter moves.
"""

import math

from .backend import BackendError


class FaultSupervisor:
    """
    Latch, reasons, error counting, soft limits and command timeout of one driver.

    Args:
        valve: the :class:`~pneumatic_servo_sim.hardware.valve_output.ValveOutput` it
            centres; its lock guards the latch as well.
        max_errors: failed reads (or writes) in a row that latch a fault.
        command_timeout_ns: longest time without a command before the valve is centred, ns.
        limits: soft position limits ``(position_min, position_max)``, m; may be replaced
            while running (read once per check).
        log: a logger with ``warning`` and ``error`` (an rclpy or ``logging`` logger).
        on_latch: called (holding the lock) when a fault latches, before the valve is
            centred; the driver stops its calibration routine there.
        centre_retry_ns: how long a latched fault retries an unacknowledged centring before
            the driver goes silent, ns.

    Attributes:
        fault_reason: why the latched fault latched; '' when there is none.
        faults, comm_errors, commands, command_timeouts: counts over the run (commands:
            those within the envelope; the refused are the envelope's count).
        stale: True while the valve is held at its centre until the next command.
        valve_centred: False while a latched fault's centring is not acknowledged.
        silent: True once the driver gave up centring and sends the device nothing.
        centre_retries: centring attempts after the latch's own.

    """

    def __init__(self, valve, *, max_errors, command_timeout_ns, limits, log, on_latch=None,
                 centre_retry_ns=200_000_000):
        self.valve = valve
        self.max_errors = max_errors
        self.command_timeout_ns = command_timeout_ns
        self.limits = limits
        self.log = log
        self.on_latch = on_latch
        self.fault_reason = ''
        self.faults = 0
        self.comm_errors = 0
        self.commands = 0
        self.command_timeouts = 0
        self.stale = True
        self.last_command_ns = None
        self.centre_retry_ns = int(centre_retry_ns)
        self.valve_centred = True
        self.silent = False
        self.centre_retries = 0
        self._latched_ns = None
        self._centre_error = None
        self._read_errors = 0  # failed reads in a row
        self._write_errors = 0  # failed valve writes in a row
        self._acknowledged = 0  # the backend's writes_acknowledged when last looked at

    def inside_limits(self, position):
        """Tell whether ``position`` (m) is a number within the soft limits."""
        lo, hi = self.limits
        return math.isfinite(position) and lo <= position <= hi

    # -- the latch ------------------------------------------------------------------------
    def latch(self, reason, now_ns=None):
        """Centre the valve and latch a fault (kept until :meth:`reset`); no-op if latched."""
        with self.valve.lock:
            if self.fault_reason:
                return
            self.fault_reason = reason
            self.faults += 1
            self._latched_ns = now_ns
            if self.on_latch is not None:
                self.on_latch()
            try:
                self.valve.centre_valve()
            except BackendError as exc:
                self.valve_centred = False
                self._centre_error = exc
                reason += f' (and centring the valve failed: {exc}; retrying)'
                self.fault_reason = reason  # diagnostics must say the valve may not be centred
        self.log.error(f'fault latched, valve to centre: {reason}')

    def retry_centring(self, now_ns):
        """
        Retry a latched fault's unacknowledged centring; go silent past the bound.

        Returns True when the valve is (now) confirmed centred.
        """
        with self.valve.lock:
            if self.valve_centred:
                return True
            if self.silent:
                return False
            if self._latched_ns is None:
                self._latched_ns = now_ns
            self.centre_retries += 1
            try:
                self.valve.centre_valve()
            except BackendError as exc:
                self._centre_error = exc
                if now_ns - self._latched_ns < self.centre_retry_ns:
                    return False
                self.silent = True
                self.fault_reason = self._base_reason() + (
                    f' (valve not confirmed centred after {self.centre_retries} retries in '
                    f'{(now_ns - self._latched_ns) * 1e-9:.3g} s, last: {exc}; all traffic to '
                    "the device stopped: a board's own watchdog centres the valve)")
                message = self.fault_reason
            else:
                self.valve_centred = True
                self.fault_reason = self._base_reason() + (
                    f' (valve centred on retry {self.centre_retries})')
                message = None
        if message is not None:
            self.log.error(f'could not centre the valve: {message}')
            return False
        self.log.warning(f'valve centred on retry {self.centre_retries}, fault kept: '
                         f'{self.fault_reason}')
        return True

    def _base_reason(self):
        return self.fault_reason.split(' (and centring the valve failed:')[0]

    def reset(self, position):
        """Clear the fault unless ``position`` is still outside the limits; (success, message)."""
        with self.valve.lock:
            if not self.fault_reason:
                return True, 'no fault latched'
            if not self.valve_centred:
                silent, self.silent = self.silent, False
                try:
                    self.valve.centre_valve()
                except BackendError as exc:
                    self.silent = silent
                    return False, (f'refused: the valve is still not confirmed centred ({exc}); '
                                   f'fault kept: {self.fault_reason}')
                self.valve_centred = True
                self._latched_ns = None
                return False, ('valve centred and the device answers again; reset once the '
                               f'next samples are in; fault kept: {self.fault_reason}')
            if not self.inside_limits(position):
                lo, hi = self.limits
                return False, (f'refused: position {position:.4f} m is still outside the soft '
                               f'limits [{lo:g}, {hi:g}] m; fault kept: {self.fault_reason}')
            cleared, self.fault_reason = self.fault_reason, ''
            self._read_errors = self._write_errors = 0
            self._latched_ns = None
            self.stale = True  # the valve stays centred until the next command
        message = f'fault cleared: {cleared}'
        self.log.warning(message)
        return True, message

    # -- I/O errors -----------------------------------------------------------------------
    def read_failed(self, exc):
        """Count a failed read; latch once ``max_errors`` failed in a row."""
        self.comm_errors += 1
        self._read_errors += 1
        if self._read_errors >= self.max_errors:
            self.latch(f'{self._read_errors} I/O errors in a row, last: {exc}')

    def read_succeeded(self):
        """End the run of failed reads (a read worked)."""
        self._read_errors = 0

    def write_failed(self, exc):
        """Count a failed valve write; latch once ``max_errors`` failed in a row."""
        self.comm_errors += 1
        self._write_errors += 1
        if self._write_errors >= self.max_errors:
            self.latch(f'{self._write_errors} I/O errors in a row writing the valve, '
                       f'last: {exc}')

    def write_succeeded(self):
        """End the run of failed writes (a write was confirmed)."""
        self._write_errors = 0

    def unconfirmed_writes(self, error, acknowledged):
        """
        Account for writes the device confirms later.

        Args:
            error: the failure of such a write found since the last call, or None.
            acknowledged: the device's count of such writes acknowledged so far.

        """
        progress = acknowledged != self._acknowledged
        self._acknowledged = acknowledged
        if progress:
            # A write was acknowledged since the last look: the failures before it are not
            # in a row with any that follow (two commands can fall between two samples).
            self._write_errors = 0
        if error is not None:
            self.write_failed(error)

    # -- position and commands ------------------------------------------------------------
    def supervise(self, position, t_ns):
        """Check one sample taken at ``t_ns``: the soft limits, then the command timeout."""
        if self.fault_reason:
            return
        if not self.inside_limits(position):
            lo, hi = self.limits
            self.latch(f'position {position:.4f} m outside the soft limits [{lo:g}, {hi:g}] m')
        else:
            self._check_command_timeout(t_ns)

    def _check_command_timeout(self, t_ns):
        with self.valve.lock:
            last = self.last_command_ns
            if self.stale or last is None or t_ns - last <= self.command_timeout_ns:
                return
            self.stale = True
            self.command_timeouts += 1
            try:
                self.valve.centre_valve()
            except BackendError as exc:
                self.write_failed(exc)
        self.log.warning(f'no valve command for {self.command_timeout_ns * 1e-9:g} s: valve to '
                         'its centre until commands come again')

    def command_arrived(self, received_ns):
        """Note a valid command received at ``received_ns`` (applied or not: not stale)."""
        self.last_command_ns = received_ns
        self.commands += 1

    def command_applied(self):
        """Release the valve from its centre (a command reached it)."""
        self.stale = False

    def hold_centred(self):
        """Keep the valve centred until the next command (after the driver centred it)."""
        self.stale = True
