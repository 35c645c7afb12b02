"""
The control loop's fault policy: what latches a fault, and what clears it.

A fault latches on

- a measurement that is not finite or lies outside the stroke (with a 10 mm margin for the
  sensor's noise at the end stops),
- a control step that fails (the law refuses a non-finite command from diverged
  estimates, or a law that needs the chamber pressures does not get them),
- no measurement for ``watchdog_periods`` control periods (the watchdog, armed by the
  first step, on a clock the caller passes in: the node's steady clock, a test's fake one);
  on sim time the silence must show in sim time too: a lockstep simulation that stalls or
  has finished stops /clock with its samples, and that is no lost measurement.

While it is latched the loop commands the valve centre (u = 0) and does not run the
controller. :meth:`FaultSupervisor.reset` clears it; the controller then restarts from the
next measurement, as at start-up, since its estimator missed the samples of the fault.
Pure Python; the clock is an argument, never read here.
"""

import math

from .references import STROKE_MAX, STROKE_MIN

#: Beyond the stroke's ends by more than this, a measurement is refused, m.
STROKE_MARGIN = 0.01
#: The range of measurements taken, m (the stroke with its margin).
MEASUREMENT_LOW = STROKE_MIN - STROKE_MARGIN
MEASUREMENT_HIGH = STROKE_MAX + STROKE_MARGIN


def measurement_fault(y):
    """Return the reason a measurement ``y`` (m) latches ('' when it is taken)."""
    if math.isfinite(y) and MEASUREMENT_LOW <= y <= MEASUREMENT_HIGH:
        return ''
    return f'measurement {y!r} m is not finite or outside the stroke'


class FaultSupervisor:
    """
    The fault latch of one control loop.

    Args:
        watchdog_periods: control periods without a measurement after which a fault
            latches (0 = no watchdog).
        period: the control period, s.
        on_latch: called with the reason each time a fault latches (a node logs it).

    Attributes:
        reason: the latched fault ('' = none).
        faults: how many faults have latched.

    """

    def __init__(self, watchdog_periods=0, period=0.01, on_latch=None):
        self.watchdog_periods = int(watchdog_periods)
        self.period = float(period)
        self.on_latch = on_latch
        self.reason = ''
        self.faults = 0
        self._restart = False
        self._last_measurement = None  # clock time of the last measurement; None: unarmed

    def latch(self, reason):
        """Latch a fault for ``reason`` (the valve goes to its centre until reset)."""
        self.reason = reason
        self.faults += 1
        if self.on_latch is not None:
            self.on_latch(reason)

    def check_measurement(self, y):
        """Latch a fault for a measurement ``y`` (m) that is not finite or out of stroke."""
        if not self.reason:
            reason = measurement_fault(y)
            if reason:
                self.latch(reason)

    def take_restart(self):
        """Return True once after a reset: the controller must restart from this measurement."""
        restart, self._restart = self._restart, False
        return restart

    def reset(self, now=None):
        """
        Clear a latched fault; return its reason ('' when none was latched).

        The watchdog, if armed, counts again from ``now``.
        """
        cleared = self.reason
        if cleared:
            self.reason = ''
            self._restart = True
            if self._last_measurement is not None and now is not None:
                self._last_measurement = now
        return cleared

    # -- the watchdog ----------------------------------------------------------------------
    def arm(self, now):
        """Start watching at ``now`` (s), if not yet armed (the first step does this)."""
        if self._last_measurement is None:
            self._last_measurement = now

    def measurement_arrived(self, now):
        """Note a measurement arriving at ``now`` (s); it feeds the watchdog once armed."""
        if self._last_measurement is not None:
            self._last_measurement = now

    def check_silence(self, now, sim_ahead=None):
        """
        Latch a fault if no measurement came for too long; return True when it latched.

        ``sim_ahead``: on sim time, how far (s) sim time has moved past the last answered
        sample; while it is within the watchdog's span the simulation stands still and the
        silence is not counted. None off sim time (the wall-clock watchdog alone).
        """
        last = self._last_measurement
        if self.watchdog_periods <= 0 or last is None or self.reason:
            return False
        silent = now - last
        span = self.watchdog_periods * self.period
        if silent <= span or (sim_ahead is not None and 0.0 <= sim_ahead <= span):
            return False
        self.latch(f'no measurement for {silent:.3f} s (> {self.watchdog_periods} '
                   f'periods of {self.period:g} s)')
        return True
