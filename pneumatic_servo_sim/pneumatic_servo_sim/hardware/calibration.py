"""
Potentiometer calibration (volts <-> metres) and the routine that measures it on the rig.

Mapping (:class:`PositionCalibration`)::

    y = direction * scale * (V - offset)        V = offset + direction * y / scale

``offset`` is the potentiometer voltage at the A-end (y = 0), V; ``scale`` > 0 the metres
per volt; ``direction`` +1 when the voltage rises towards the B-end, -1 when the
potentiometer is wired the other way round.

The routine (:class:`CalibrationRoutine`) is a state machine stepped once per sample with
the time and the potentiometer voltage; it returns the valve voltage to apply. It drives
the carriage slowly (``drive`` volts from the centre) towards the A-end until the voltage
stays within ``still_band`` for ``still_time`` seconds (the carriage rests on the end stop),
records that voltage, does the same towards the B-end, then puts the valve at its centre.
From the two end voltages and the known ``stroke`` it gives the three numbers above.
"""

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class PositionCalibration:
    """Volts <-> metres of the potentiometer (see the module docstring)."""

    offset: float = 0.0
    scale: float = 0.045
    direction: int = 1

    def __post_init__(self):
        if not (math.isfinite(self.scale) and self.scale > 0.0):
            raise ValueError(f'calibration scale {self.scale!r} m/V must be finite and > 0 '
                             '(the sign goes in direction)')
        if self.direction not in (1, -1):
            raise ValueError(f'calibration direction {self.direction!r} must be +1 or -1')
        if not math.isfinite(self.offset):
            raise ValueError(f'calibration offset {self.offset!r} V must be finite')

    def to_metres(self, volts):
        """Potentiometer voltage -> carriage position, m."""
        return self.direction * self.scale * (volts - self.offset)

    def to_volts(self, metres):
        """Carriage position -> potentiometer voltage, V."""
        return self.offset + self.direction * metres / self.scale


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """
    What the routine measured and the calibration it implies.

    Attributes:
        volts_a_end: potentiometer voltage on the A-end stop (y = 0), V.
        volts_b_end: potentiometer voltage on the B-end stop (y = stroke), V.
        calibration: the :class:`PositionCalibration` through both points.
        duration: time the routine took, s.

    """

    volts_a_end: float
    volts_b_end: float
    calibration: PositionCalibration
    duration: float


class CalibrationError(RuntimeError):
    """The routine could not finish (timeout, or the potentiometer did not move)."""


class CalibrationRoutine:
    """
    Drive to both end stops and record the potentiometer range.

    Args:
        centre: valve centre voltage, V.
        stroke: distance between the two end stops, m.
        drive: valve voltage from the centre used to move, V (small: the carriage hits the
            stops slowly); towards the A-end ``centre - drive``, towards B ``centre + drive``.
        still_band: the voltage counts as still when it stays within this band, V.
        still_time: ... for this long, s.
        min_phase_time: each phase drives at least this long before stillness counts, s
            (the chambers need time to move a carriage that starts at rest).
        phase_timeout: a phase that has not come to rest after this long fails, s.
        min_span: the two end voltages must differ by at least this much, V.

    """

    PHASES = ('to_a_end', 'to_b_end', 'done')

    def __init__(self, centre=5.0, stroke=0.45, drive=0.8, still_band=0.01, still_time=0.3,
                 min_phase_time=0.5, phase_timeout=10.0, min_span=0.5):
        if drive <= 0.0 or stroke <= 0.0 or still_time <= 0.0:
            raise ValueError('drive, stroke and still_time must be > 0')
        self.centre = centre
        self.stroke = stroke
        self.drive = drive
        self.still_band = still_band
        self.still_time = still_time
        self.min_phase_time = min_phase_time
        self.phase_timeout = phase_timeout
        self.min_span = min_span
        self.phase = 'to_a_end'
        self.result = None
        self._t0 = None
        self._phase_start = None
        self._window = []  # (t, volts) of the last still_time seconds
        self._ends = {}

    @property
    def done(self):
        """Return True once both ends are recorded (the result is in ``result``)."""
        return self.phase == 'done'

    def step(self, t, volts):
        """Feed one sample (time in s, potentiometer voltage); return the valve voltage."""
        if self.done:
            return self.centre
        if self._t0 is None:
            self._t0 = self._phase_start = t
        elapsed = t - self._phase_start
        if elapsed > self.phase_timeout:
            raise CalibrationError(f'{self.phase}: the carriage did not come to rest within '
                                   f'{self.phase_timeout:g} s (driving {self.drive:g} V)')
        self._window.append((t, volts))
        while self._window and self._window[0][0] < t - self.still_time:
            self._window.pop(0)
        span_window = self._window[-1][0] - self._window[0][0]
        values = [v for _, v in self._window]
        still = (elapsed >= self.min_phase_time and span_window >= 0.9 * self.still_time
                 and max(values) - min(values) <= self.still_band)
        if still:
            self._ends[self.phase] = sum(values) / len(values)
            self._window = []
            self._phase_start = t
            if self.phase == 'to_a_end':
                self.phase = 'to_b_end'
            else:
                self._finish(t)
                return self.centre
        return self.centre - self.drive if self.phase == 'to_a_end' else self.centre + self.drive

    def _finish(self, t):
        v_a, v_b = self._ends['to_a_end'], self._ends['to_b_end']
        span = v_b - v_a
        if abs(span) < self.min_span:
            raise CalibrationError(f'the potentiometer moved only {abs(span):.3f} V between the '
                                   f'end stops (at least {self.min_span:g} V expected): is it '
                                   'connected, and does the valve move the carriage?')
        calibration = PositionCalibration(offset=v_a, scale=self.stroke / abs(span),
                                          direction=1 if span > 0 else -1)
        self.result = CalibrationResult(volts_a_end=v_a, volts_b_end=v_b,
                                        calibration=calibration, duration=t - self._t0)
        self.phase = 'done'
