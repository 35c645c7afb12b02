"""
The paper's three reference signals (eqs. 28-30) with analytic derivatives up to jerk.

All positions are absolute carriage positions in metres (0 at the A-end of the 450 mm
stroke); the paper's signals are written about zero, so each one here carries the offset
that puts it inside the stroke. The law (eq. 16) needs y_m and its first three derivatives.

Usable stroke: by default the feasibility check keeps the reference 20 mm away from each end
(``DEFAULT_MARGIN``), the length of the DGPL-25 end cushions, so the usable range is
[0.02, 0.43] m of [0, 0.45] m. A reference that would leave it is refused with
:class:`InfeasibleReferenceError`; it is never clipped.
"""

import abc
import dataclasses
import math
import numbers

import numpy as np

#: Paper eq. 28: A1 = 167.475 mm, omega1 = pi/2 rad/s.
SINE_AMPLITUDE = 0.167475
SINE_OMEGA = 0.5 * math.pi
#: Paper eq. 29: A2 = 55.825 mm/s^2 (numerically A1/3), omega2 = pi/2 rad/s. A2 is the
#: peak acceleration of the cycloid, hence m/s^2.
S_CURVE_AMPLITUDE = 0.055825
S_CURVE_OMEGA = 0.5 * math.pi
#: Paper eq. 30 prints A3 = 167.475 mm, which spans 1.12 m (2.5 strokes); A1/5 has the same
#: peak acceleration as signal 1 and is the most plausible intent (DESIGN.md §5).
MULTI_SINE_PAPER_AMPLITUDE = 0.167475
MULTI_SINE_AMPLITUDE = SINE_AMPLITUDE / 5.0
#: Angular frequencies of eq. 30, rad/s.
MULTI_SINE_OMEGAS = (math.pi, 0.5 * math.pi, 2.0 * math.pi / 7.0, 2.0 * math.pi / 12.0,
                     2.0 * math.pi / 17.0)

STROKE_MIN = 0.0
STROKE_MAX = 0.45
MID_STROKE = 0.5 * (STROKE_MIN + STROKE_MAX)
#: Clearance kept from each end of the stroke, m (length of the end cushions).
DEFAULT_MARGIN = 0.02
#: Resolution of the feasibility grid, s.
FEASIBILITY_STEP = 1e-3


class InfeasibleReferenceError(ValueError):
    """Raised when a reference would leave the usable stroke during its duration."""


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    """
    Reference y_m and its derivatives at time ``t`` (floats, or arrays of equal shape).

    Attributes:
        t: time since the start of the reference, s.
        position: y_m, m.
        velocity: dy_m/dt, m/s.
        acceleration: d2y_m/dt2, m/s^2.
        jerk: d3y_m/dt3, m/s^3.

    """

    t: float
    position: float
    velocity: float
    acceleration: float
    jerk: float


class ReferenceSignal(abc.ABC):
    """A smooth reference trajectory with analytic derivatives up to the third."""

    name = 'reference'

    @abc.abstractmethod
    def _derivatives(self, t):
        """Return (y, y', y'', y''') as arrays for the float64 array ``t``."""

    @property
    def description(self):
        """Short human-readable description including the parameters."""
        return self.name

    def evaluate(self, t):
        """Evaluate at ``t`` (s): float in, floats out; array in, arrays out."""
        t_array = np.asarray(t, dtype=np.float64)
        if t_array.ndim == 0:
            # A numpy scalar, not a 0-d array: the same ufuncs and numbers, at a third of the
            # cost (the reference node evaluates one sample per lockstep step).
            t_scalar = t_array[()]
            y, v, a, j = self._derivatives(t_scalar)
            return ReferenceSample(float(t_scalar), float(y), float(v), float(a), float(j))
        y, v, a, j = self._derivatives(t_array)
        return ReferenceSample(t_array, y, v, a, j)

    def check_feasible(self, duration, stroke_min=STROKE_MIN, stroke_max=STROKE_MAX,
                       margin=DEFAULT_MARGIN):
        """
        Check that the reference stays inside the usable stroke over [0, duration].

        The position is evaluated on a 1 ms grid (plus the end point). The usable stroke is
        ``[stroke_min + margin, stroke_max - margin]``.

        Returns:
            (lowest, highest) position on the grid, m.

        Raises:
            InfeasibleReferenceError: naming the signal, the first time it leaves the usable
                stroke, the position there and the bound it crosses.
            ValueError: for a negative or non-finite duration or an empty usable stroke.

        """
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f'duration must be finite and >= 0 s, got {duration!r}')
        lower = stroke_min + margin
        upper = stroke_max - margin
        if not lower < upper:
            raise ValueError(f'usable stroke [{lower!r}, {upper!r}] m is empty '
                             f'(stroke [{stroke_min!r}, {stroke_max!r}] m, margin {margin!r} m)')
        count = int(math.floor(duration / FEASIBILITY_STEP + 1e-9))
        grid = np.arange(count + 1, dtype=np.float64) * FEASIBILITY_STEP
        if grid[-1] < duration:
            grid = np.append(grid, float(duration))
        position = self.evaluate(grid).position
        outside = (position < lower) | (position > upper)
        if np.any(outside):
            index = int(np.argmax(outside))
            value = float(position[index])
            if value < lower:
                bound, side = lower, 'below the lower'
            else:
                bound, side = upper, 'above the upper'
            raise InfeasibleReferenceError(
                f'reference {self.description} leaves the usable stroke at t = '
                f'{grid[index]:.3f} s: position {value:.6f} m is {side} bound {bound:.4f} m '
                f'(usable stroke [{lower:.4f}, {upper:.4f}] m = stroke [{stroke_min:.4f}, '
                f'{stroke_max:.4f}] m less {margin:.4f} m margin; duration {duration:g} s)')
        return float(np.min(position)), float(np.max(position))


class SineReference(ReferenceSignal):
    """
    Signal 1, paper eq. 28: ``y_m = centre + A1 sin(omega1 t)``.

    Args:
        amplitude: A1, m (default 0.167475 m).
        omega: omega1, rad/s (default pi/2).
        centre: offset, m (default mid-stroke, 0.225 m).

    """

    name = 'sine'

    def __init__(self, amplitude=SINE_AMPLITUDE, omega=SINE_OMEGA, centre=MID_STROKE):
        _check_finite(amplitude=amplitude, omega=omega, centre=centre)
        self.amplitude = float(amplitude)
        self.omega = float(omega)
        self.centre = float(centre)

    @property
    def description(self):
        """Signal name and parameters."""
        return (f"'sine' (A1 = {self.amplitude:g} m, omega1 = {self.omega:g} rad/s, "
                f'centre {self.centre:g} m)')

    def _derivatives(self, t):
        a, w = self.amplitude, self.omega
        sin, cos = np.sin(w * t), np.cos(w * t)
        return (self.centre + a * sin, a * w * cos, -a * w ** 2 * sin, -a * w ** 3 * cos)


class SCurveReference(ReferenceSignal):
    """
    Signal 2, paper eq. 29: the cycloidal rise ``-(A2/w2^2) sin(w2 t) + (A2/w2) t``.

    The paper's "A" is undefined and read as A2, the peak acceleration (m/s^2). Over one
    period T = 2 pi/w2 = 4 s the cycloid rises h = 2 pi A2/w2^2 = 142.16 mm with zero
    velocity and acceleration at both ends (velocity ``(A2/w2)(1 - cos w2 t)``, acceleration
    ``A2 sin w2 t``).

    Variants:
        ``'rise_return'`` (default): rise h in one period, return along the mirrored cycloid
        in the next (period 2T = 8 s), same velocity and acceleration profile, so it runs for
        ever inside the stroke. Position, velocity and acceleration are continuous; the jerk
        steps by 2 A2 w2 = 0.175 m/s^3 at each turn (piecewise continuous, as Assumption 2
        allows). Default start: h/2 below mid-stroke, so the motion is centred.
        ``'paper'``: the literal ramp, rising h every period for ever; default start 0.03 m.
        It leaves the usable stroke at 10.7 s and the 450 mm stroke at 11.2 s (2.8 periods),
        so the feasibility check refuses longer durations.

    Args:
        amplitude: A2, m/s^2 (default 0.055825 m/s^2).
        omega: w2, rad/s (default pi/2).
        variant: ``'rise_return'`` or ``'paper'``.
        start: position at t = 0, m (``None`` = the variant's default).

    """

    name = 's_curve'
    VARIANTS = ('rise_return', 'paper')

    def __init__(self, amplitude=S_CURVE_AMPLITUDE, omega=S_CURVE_OMEGA, variant='rise_return',
                 start=None):
        if variant not in self.VARIANTS:
            raise ValueError(f'unknown s_curve variant {variant!r}; valid variants: '
                             + ', '.join(repr(v) for v in self.VARIANTS))
        _check_finite(amplitude=amplitude, omega=omega)
        if omega <= 0.0:
            raise ValueError(f's_curve omega must be > 0 rad/s, got {omega!r}')
        self.amplitude = float(amplitude)
        self.omega = float(omega)
        self.variant = variant
        self.period = 2.0 * math.pi / self.omega
        self.rise = 2.0 * math.pi * self.amplitude / self.omega ** 2
        if start is None:
            start = MID_STROKE - 0.5 * self.rise if variant == 'rise_return' else 0.03
        _check_finite(start=start)
        self.start = float(start)

    @property
    def description(self):
        """Signal name, variant and parameters."""
        return (f"'s_curve' ({self.variant}, A2 = {self.amplitude:g} m/s^2, "
                f'omega2 = {self.omega:g} rad/s, start {self.start:g} m)')

    def _cycloid(self, t):
        a, w = self.amplitude, self.omega
        sin, cos = np.sin(w * t), np.cos(w * t)
        return (-(a / w ** 2) * sin + (a / w) * t, (a / w) * (1.0 - cos), a * sin, a * w * cos)

    def _derivatives(self, t):
        if self.variant == 'paper':
            y, v, a, j = self._cycloid(t)
            return self.start + y, v, a, j
        # One cycle of 2T: rise along the cycloid, then return along it mirrored in time.
        phase = np.mod(t, 2.0 * self.period)
        rising = phase < self.period
        local = np.where(rising, phase, phase - self.period)
        y, v, a, j = self._cycloid(local)
        sign = np.where(rising, 1.0, -1.0)
        y = np.where(rising, y, self.rise - y)
        return self.start + y, sign * v, sign * a, sign * j


class MultiSineReference(ReferenceSignal):
    """
    Signal 3, paper eq. 30: a sum of five sines about the centre.

    ``y_m = centre + A3 [sin(pi t) + sin(pi t/2) + sin(2 pi t/7) + sin(2 pi t/12)
    + sin(2 pi t/17)]``.

    The printed A3 = 167.475 mm spans 1122 mm and cannot run on a 450 mm stroke. The default
    is A3 = A1/5 = 33.495 mm: same peak acceleration as signal 1 (about 0.42 m/s^2), 224 mm
    span over 30 s (DESIGN.md §5). ``amplitude='paper'`` selects the printed value, which the
    feasibility check refuses.

    Args:
        amplitude: A3 in m, or ``'paper'`` (0.167475 m) or ``'default'`` (0.033495 m).
        centre: offset, m (default mid-stroke, 0.225 m).

    """

    name = 'multi_sine'

    def __init__(self, amplitude=MULTI_SINE_AMPLITUDE, centre=MID_STROKE):
        if isinstance(amplitude, str):
            named = {'paper': MULTI_SINE_PAPER_AMPLITUDE, 'default': MULTI_SINE_AMPLITUDE}
            if amplitude not in named:
                raise ValueError(f'unknown multi_sine amplitude {amplitude!r}; give metres or '
                                 "one of 'default', 'paper'")
            amplitude = named[amplitude]
        _check_finite(amplitude=amplitude, centre=centre)
        self.amplitude = float(amplitude)
        self.centre = float(centre)
        self.omegas = np.array(MULTI_SINE_OMEGAS)

    @property
    def description(self):
        """Signal name and parameters."""
        return f"'multi_sine' (A3 = {self.amplitude:g} m, centre {self.centre:g} m)"

    def _derivatives(self, t):
        w = self.omegas.reshape((-1,) + (1,) * t.ndim)
        sin, cos = np.sin(w * t), np.cos(w * t)
        a = self.amplitude
        return (self.centre + a * np.sum(sin, axis=0), a * np.sum(w * cos, axis=0),
                -a * np.sum(w ** 2 * sin, axis=0), -a * np.sum(w ** 3 * cos, axis=0))


REFERENCE_TYPES = {
    SineReference.name: SineReference,
    SCurveReference.name: SCurveReference,
    MultiSineReference.name: MultiSineReference,
}


def make_reference(name, **options):
    """
    Build a reference signal by name ('sine', 's_curve', 'multi_sine').

    Raises:
        ValueError: for an unknown name, naming it and the valid names.

    """
    try:
        cls = REFERENCE_TYPES[name]
    except (KeyError, TypeError):
        raise ValueError(f'unknown reference signal {name!r}; valid names: '
                         + ', '.join(repr(n) for n in sorted(REFERENCE_TYPES))) from None
    return cls(**options)


def _check_finite(**values):
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real) \
                or not math.isfinite(value):
            raise ValueError(f'{key} must be a finite number, got {value!r}')


def reference_from_values(values):
    """
    Build the reference signal a parameter set of the reference generator describes.

    ``values`` is keyed by the node's ROS names (``signal``, ``sine.amplitude``, ...).
    """
    name = values['signal']
    if name == 'sine':
        return make_reference(name, amplitude=values['sine.amplitude'],
                              omega=values['sine.omega'], centre=values['sine.centre'])
    if name == 's_curve':
        start = values['s_curve.start']
        return make_reference(name, amplitude=values['s_curve.amplitude'],
                              omega=values['s_curve.omega'], variant=values['s_curve.variant'],
                              start=None if math.isnan(start) else start)
    return make_reference(name, amplitude=values['multi_sine.amplitude'],
                          centre=values['multi_sine.centre'])
