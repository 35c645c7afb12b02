"""Adaptive backstepping sliding-mode control law of the paper (eqs. 3-18, 26)."""

import dataclasses
import hashlib
import math

import numpy as np

#: Valve command range about the 5 V centre that the law may use by default, V. The paper
#: saturates the output to save air; 2 V is about 2.4 m/s of steady velocity on this valve
#: and bore, nine times the fastest reference's peak speed.
DEFAULT_U_MIN = -2.0
DEFAULT_U_MAX = 2.0

_GAIN_UNITS = {
    'c1': '1/s', 'c2': '1/s', 'c3': 'V s^2/m', 'c4': 'V', 'k1': '1/s^2', 'k2': '1/s',
    'beta1': 'm^3/(V s)', 'beta2': 'm^3/(V s^3)', 'beta3': 'm^3/(V s^5)',
    'lam': 'm^3/(V s^7)',
}


class GainError(ValueError):
    """Raised when a gain set violates Theorem 1 (eq. 18) or is not finite and positive."""


@dataclasses.dataclass(frozen=True)
class AbsmcGains:
    """Design parameters of the law (SI units, derived so that s is in m/s^2, u in V).

    Attributes:
        c1: backstepping gain of eq. 7, 1/s.
        c2: backstepping gain of eq. 12, 1/s.
        c3: sliding-surface feedback of eq. 16, V s^2/m.
        c4: switching gain of eq. 16, V (the paper never gives it).
        k1: sliding-surface weight on z1 (eq. 14), 1/s^2.
        k2: sliding-surface weight on z2 (eq. 14), 1/s.
        beta1: adaptation gain of tau1_hat (eq. 17), m^3/(V s).
        beta2: adaptation gain of tau2_hat, m^3/(V s^3).
        beta3: adaptation gain of tau3_hat, m^3/(V s^5).
        lam: adaptation gain of b_hat (the paper's lambda), m^3/(V s^7).

    """

    c1: float
    c2: float
    c3: float
    c4: float
    k1: float
    k2: float
    beta1: float
    beta2: float
    beta3: float
    lam: float

    def as_dict(self):
        """Return the gains as a plain {name: float} dict."""
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}

    def fingerprint(self):
        """Return a short stable hash (12 hex chars) of the gain values."""
        values = tuple(float(getattr(self, f.name)) for f in dataclasses.fields(self))
        return hashlib.sha256(repr(values).encode('ascii')).hexdigest()[:12]


def q_matrix(gains):
    """Return Q of eq. 26, with V' = -E^T Q E - c4 |s| and E = [z1, z2, z3]^T (eq. 25)."""
    c1, c2, c3, k1, k2 = gains.c1, gains.c2, gains.c3, gains.k1, gains.k2
    return np.array([
        [c1 + c3 * k1 ** 2, k1 * k2 * c3, k1 * c3],
        [k1 * k2 * c3, c2 + c3 * k2 ** 2, k2 * c3 - 0.5],
        [k1 * c3, k2 * c3 - 0.5, c3],
    ])


def theorem1_violations(gains):
    """List every violated condition of Theorem 1 (eq. 18) and of gain positivity.

    Eq. 18 is Sylvester's criterion for Q (eq. 26) > 0: the leading principal minors
    ``c1 + c3 k1^2``, ``c1 c2 + c1 c3 k2^2 + c2 c3 k1^2`` and
    ``det Q = c1 c2 c3 + c1 c3 k2 - c1/4 - c3 k1^2/4`` must all be positive. In addition every
    gain must be finite and > 0 (c1..c4, k1, k2, beta1..3, lambda).

    The paper's Lyapunov function mixes units, so Q is evaluated on the SI numbers as given.

    Returns:
        One message per failed condition, naming it and its numbers; empty if acceptable.

    """
    values = gains.as_dict()
    problems = []
    for key, value in values.items():
        label = 'lambda' if key == 'lam' else key
        if not math.isfinite(value):
            problems.append(f'{label} = {value!r} must be finite')
        elif value <= 0.0:
            problems.append(f'{label} = {value:.6g} {_GAIN_UNITS[key]} must be > 0')
    if any(not math.isfinite(values[k]) for k in ('c1', 'c2', 'c3', 'k1', 'k2')):
        return problems
    c1, c2, c3, k1, k2 = (values[k] for k in ('c1', 'c2', 'c3', 'k1', 'k2'))
    numbers = f'(c1={c1:.6g}, c2={c2:.6g}, c3={c3:.6g}, k1={k1:.6g}, k2={k2:.6g})'
    minor1 = c1 + c3 * k1 ** 2
    minor2 = c1 * c2 + c1 * c3 * k2 ** 2 + c2 * c3 * k1 ** 2
    minor3 = c1 * c2 * c3 + c1 * c3 * k2 - c1 / 4.0 - c3 * k1 ** 2 / 4.0
    if not minor1 > 0.0:
        problems.append(f'Q11 = c1 + c3 k1^2 = {minor1:.6g} must be > 0 {numbers}')
    if not minor2 > 0.0:
        problems.append(f'2x2 minor of Q = c1 c2 + c1 c3 k2^2 + c2 c3 k1^2 = {minor2:.6g} '
                        f'must be > 0 {numbers}')
    if not minor3 > 0.0:
        problems.append(f'det Q = c1 c2 c3 + c1 c3 k2 - c1/4 - c3 k1^2/4 = {minor3:.6g} '
                        f'must be > 0 {numbers}')
    return problems


@dataclasses.dataclass(frozen=True)
class AdaptationOptions:
    """How the estimates of eq. 17 are updated; the robust options are not in the paper.

    Attributes:
        enabled: integrate eq. 17 at all (False = estimates stay at their initial values).
        projection: keep b_hat in [b_min, b_max] after each update. b_min > 0 encodes
            Assumption 1 (the sign of b is known) and stops b_hat from crossing zero.
        b_min: lower projection bound of b_hat, V s^3/m.
        b_max: upper projection bound of b_hat, V s^3/m.
        freeze_on_saturation: skip the update while the valve command is saturated (the
            error then no longer reflects the law's output, which winds up the estimates).
        leakage: sigma-modification coefficient, 1/s (0 = off). Adds
            ``-leakage (theta_hat - theta_hat0)`` to every rate, pulling the estimates towards
            their initial (identified) values rather than towards zero, which would fight
            b_min > 0.
        tau_min: optional lower bounds of (tau1_hat, tau2_hat, tau3_hat), (V/m, V s/m,
            V s^2/m); ``None`` = unbounded.
        tau_max: optional upper bounds, same units.

    """

    enabled: bool = True
    projection: bool = True
    b_min: float = 1e-4
    b_max: float = 1e-2
    freeze_on_saturation: bool = True
    leakage: float = 0.0
    tau_min: tuple = None
    tau_max: tuple = None

    def __post_init__(self):
        """Check the options early, naming the offending value."""
        for key in ('b_min', 'b_max', 'leakage'):
            value = getattr(self, key)
            if not math.isfinite(value):
                raise ValueError(f'adaptation {key} = {value!r} must be finite')
        if self.leakage < 0.0:
            raise ValueError(f'adaptation leakage = {self.leakage!r} 1/s must be >= 0')
        if self.projection:
            if not self.b_min > 0.0:
                raise ValueError(f'adaptation b_min = {self.b_min!r} V s^3/m must be > 0 '
                                 '(Assumption 1: the sign of b is known)')
            if not self.b_min < self.b_max:
                raise ValueError(f'adaptation b_min = {self.b_min!r} must be < b_max = '
                                 f'{self.b_max!r} V s^3/m')
        for key in ('tau_min', 'tau_max'):
            bound = getattr(self, key)
            if bound is not None:
                if len(bound) != 3 or any(math.isnan(v) for v in bound):
                    raise ValueError(f'adaptation {key} = {bound!r} must be 3 numbers or None')
                object.__setattr__(self, key, tuple(float(v) for v in bound))
        if self.tau_min is not None and self.tau_max is not None:
            if any(lo > hi for lo, hi in zip(self.tau_min, self.tau_max)):
                raise ValueError(f'adaptation tau_min = {self.tau_min!r} must be <= '
                                 f'tau_max = {self.tau_max!r}')

    @classmethod
    def paper_exact(cls):
        """Eq. 17 as printed: adaptation on, no projection, no freezing, no leakage."""
        return cls(enabled=True, projection=False, freeze_on_saturation=False, leakage=0.0)


@dataclasses.dataclass(frozen=True)
class LawOutput:
    """Everything the law computed at one step (SI; u in V relative to the valve centre).

    ``tau_hat`` and ``b_hat`` are the estimates used to compute ``u`` at this step, i.e.
    before this step's adaptation update, so ``u`` can be recomputed from a recording.
    """

    u: float
    u_unsat: float
    saturated: bool
    z1: float
    z2: float
    z3: float
    s: float
    alpha1: float
    alpha1_dot: float
    alpha2: float
    alpha2_dot: float
    tau_hat: np.ndarray
    b_hat: float
    adapted: bool


@dataclasses.dataclass(frozen=True)
class LawConfig:
    """One immutable snapshot of what the law runs with; swapped as a whole.

    Attributes:
        gains: an :class:`AbsmcGains` satisfying Theorem 1 (a baseline law's
            ``BaselineGains``).
        options: an :class:`AdaptationOptions`.
        blend_steps: bumpless transfer length N, steps (0 = a change applies at once).
            After a change the applied command starts from what the previous snapshot
            would have commanded at that step and joins the new law's command linearly over
            N steps, so a change adds at most (u_max - u_min) / N V to any one step's change
            of the command.

    """

    gains: AbsmcGains
    options: AdaptationOptions
    blend_steps: int = 0


class BumplessTransfer:
    """The blend from one parameter snapshot to the next, shared by every law.

    A step asks :meth:`replaced` whether the snapshot changed since the last step; if so it
    evaluates the previous snapshot from the same estimates and hands that command to
    :meth:`command_from`; :meth:`settle` then blends its own clipped command: the applied
    command starts from the previous snapshot's and joins the new one linearly over
    ``blend_steps`` steps, adding at most (u_max - u_min) / N V to any step's change.
    """

    def __init__(self, clip):
        self._clip = clip
        self.stepped = None  # the snapshot the last step ran with
        self._offset = 0.0   # applied minus new-law command, V, decaying to 0
        self.left = 0        # steps of the blend still to go
        self._n = 0

    def replaced(self, config):
        """The snapshot the last step ran with if ``config`` replaces it, else None."""
        previous = self.stepped
        return previous if previous is not None and config is not previous else None

    def _remaining(self):
        if self.left <= 0:
            return 0.0
        return self._offset * self.left / self._n

    def command_from(self, u_old):
        """What the previous snapshot would apply now, given its unclipped command, V."""
        return self._clip(self._clip(u_old) + self._remaining())

    def settle(self, config, changed, u_from, u_law):
        """Record this step's snapshot; return the applied command for ``u_law``, V.

        ``u_from`` is :meth:`command_from` of the previous snapshot (None: no blend).
        """
        if changed:
            self.stepped = config
            if u_from is not None:
                self._offset = u_from - u_law
                self.left = self._n = config.blend_steps
            else:
                self._offset, self.left = 0.0, 0
        elif self.stepped is None:
            self.stepped = config
        if self.left > 0:
            u = self._clip(u_law + self._remaining())
            self.left -= 1
            return u
        return u_law


class SnapshotLaw:
    """What every control law shares: checked model and limits, one snapshot, the blend.

    Subclasses keep their immutable snapshot (gains, options, blend_steps) in
    ``self._config`` and swap it as a whole.
    """

    name = ''
    uses_pressures = False

    def _init_model_and_limits(self, a1, a2, a3, g, u_min, u_max):
        for key, value in {'a1': a1, 'a2': a2, 'a3': a3, 'g': g,
                           'u_min': u_min, 'u_max': u_max}.items():
            if not math.isfinite(value):
                raise ValueError(f'{key} = {value!r} must be finite')
        if not g > 0.0:
            raise ValueError(f'g = {g!r} m s^-3 V^-1 must be > 0 (Assumption 1: sign of b)')
        if not u_min < 0.0 < u_max:
            raise ValueError(f'saturation limits must satisfy u_min < 0 < u_max V, got '
                             f'u_min = {u_min!r}, u_max = {u_max!r}')
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.nominal = {'a1': float(a1), 'a2': float(a2), 'a3': float(a3), 'g': float(g)}
        self._transfer = BumplessTransfer(self._clip)

    @property
    def config(self):
        """The snapshot the next step runs with."""
        return self._config

    @property
    def gains(self):
        """Gains of the current snapshot."""
        return self._config.gains

    @property
    def options(self):
        """Adaptation options of the current snapshot."""
        return self._config.options

    @property
    def blending(self):
        """Steps left of a bumpless transfer in progress (0 = none)."""
        return self._transfer.left

    def _clip(self, u):
        return min(max(u, self.u_min), self.u_max)


class AbsmcLaw(SnapshotLaw):
    """Adaptive backstepping sliding-mode controller (paper §3, eqs. 3-17).

    Plant model (eq. 2), only x1 = y measured; x2, x3 come from an estimator::

        x1' = x2,  x2' = x3,  x3' = a1 x1 + a2 x2 + a3 x3 + u/b

    Errors and virtual controls (eqs. 3, 7, 12), with the derivatives taken analytically so
    that no derivative of the estimated x3 is needed::

        z1 = x1 - ym                    alpha1     = ym' - c1 z1
        z2 = x2 - alpha1                alpha1_dot = ym'' - c1 (x2 - ym')
        alpha2 = alpha1_dot - c2 z2 - z1
        z3 = x3 - alpha2
        alpha2_dot = ym''' - c1 (x3 - ym'') - c2 (x3 - alpha1_dot) - (x2 - ym')

    Sliding surface (eq. 14) and control (eq. 16), tau_i = b a_i::

        s = k1 z1 + k2 z2 + z3
        u = -b_hat k1 (x2 - ym') - b_hat k2 (x3 - alpha1_dot) - sum(tau_hat_i x_i)
            + b_hat alpha2_dot - c3 s - c4 sgn(s)

    with sgn(0) = 0, then ``u`` is clipped to [u_min, u_max]. Adaptation (eq. 17), integrated
    by explicit Euler over ``dt`` after ``u`` is computed::

        tau_hat_i' = s x_i / beta_i                                   (i = 1, 2, 3)
        b_hat'     = [k1 (x2 - ym') + k2 (x3 - alpha1_dot) - alpha2_dot] s / lambda

    plus the options of :class:`AdaptationOptions` (projection, freezing while saturated,
    leakage), which are not in the paper and can all be switched off. Theorem 1 (eq. 18) is
    enforced on every gain set (:func:`theorem1_violations`).

    Units (SI): x1, z1, ym in m; x2, z2 in m/s; x3, z3, s in m/s^2; u, c4 in V;
    a1 1/s^3, a2 1/s^2, a3 1/s; g = 1/b in m s^-3 V^-1, b in V s^3/m; tau1 V/m, tau2 V s/m,
    tau3 V s^2/m; c1, c2 in 1/s; c3 in V s^2/m; k1 in 1/s^2; k2 in 1/s; beta1 m^3/(V s),
    beta2 m^3/(V s^3), beta3 m^3/(V s^5); lambda m^3/(V s^7). The ``- z1`` term of eq. 12 has
    an implicit coefficient of 1 s^-2 (it cancels z1 z2 in the paper's V2).

    Initial estimates: the paper gives none; they come from a nominal (identified) model,
    ``b_hat0 = 1/g`` and ``tau_hat0 = b_hat0 * (a1, a2, a3)``.

    Args:
        gains: an :class:`AbsmcGains` satisfying Theorem 1.
        options: an :class:`AdaptationOptions` (default: robust options on).
        a1, a2, a3, g: nominal model for the initial estimates (1/s^3, 1/s^2, 1/s,
            m s^-3 V^-1; g > 0).
        u_min, u_max: command saturation, V relative to the 5 V valve centre,
            u_min < 0 < u_max.

    """

    name = 'absmc'

    def __init__(self, gains, options=None, *, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0,
                 u_min=DEFAULT_U_MIN, u_max=DEFAULT_U_MAX):
        violations = theorem1_violations(gains)
        if violations:
            raise GainError('gains rejected: ' + '; '.join(violations))
        self._init_model_and_limits(a1, a2, a3, g, u_min, u_max)
        options = options if options is not None else AdaptationOptions()
        self._check_initial_estimate(options, 1.0 / g)
        b0 = 1.0 / float(g)
        self._b_hat0 = b0
        self._tau_hat0 = (b0 * float(a1), b0 * float(a2), b0 * float(a3))
        # Every step reads this one reference once, so a step never mixes two parameter
        # sets, whichever thread swaps it (see configure()).
        self._config = LawConfig(gains, options)
        self.reset_estimates()

    @staticmethod
    def _check_initial_estimate(options, b_hat0):
        if options.projection and not options.b_min <= b_hat0 <= options.b_max:
            raise ValueError(f'initial b_hat = 1/g = {b_hat0:.6g} V s^3/m is outside the '
                             f'projection bounds [{options.b_min:.6g}, {options.b_max:.6g}]')

    @property
    def tau_hat(self):
        """Current estimates of (tau1, tau2, tau3) as an array."""
        return np.array(self._tau_hat)

    @property
    def b_hat(self):
        """Current estimate of b, V s^3/m."""
        return self._b_hat

    def reset_estimates(self):
        """Return tau_hat and b_hat to their initial values."""
        self._tau_hat = list(self._tau_hat0)
        self._b_hat = self._b_hat0

    def configure(self, gains, options, blend_steps=0):
        """Check and swap in a complete new snapshot; on any problem keep the old one.

        The estimates are kept; the next step projects them into the new bounds and, with
        ``blend_steps`` > 0, starts a bumpless transfer from the previous snapshot.

        Raises:
            GainError: on a Theorem 1 violation.
            ValueError: if the initial b_hat lies outside the new projection bounds or
                blend_steps is negative.

        """
        violations = theorem1_violations(gains)
        if violations:
            raise GainError('gains rejected: ' + '; '.join(violations))
        self._check_initial_estimate(options, self._b_hat0)
        if int(blend_steps) != blend_steps or blend_steps < 0:
            raise ValueError(f'blend_steps = {blend_steps!r} must be an integer >= 0')
        self._config = LawConfig(gains, options, int(blend_steps))

    def set_gains(self, gains):
        """Apply a new gain set; on a Theorem 1 violation keep the old one and raise.

        Raises:
            GainError: with every violated condition joined by '; '.

        """
        config = self._config
        self.configure(gains, config.options, config.blend_steps)

    def set_options(self, options):
        """Apply new adaptation options (the estimates are kept, then projected)."""
        config = self._config
        self.configure(config.gains, options, config.blend_steps)
        self._project(options)

    def _project(self, options):
        if options.projection:
            self._b_hat = min(max(self._b_hat, options.b_min), options.b_max)
        self._tau_hat = self._bound_tau(self._tau_hat, options)

    @staticmethod
    def _bound_tau(tau, options):
        lower, upper = options.tau_min, options.tau_max
        out = list(tau)
        for i in range(3):
            if lower is not None:
                out[i] = max(out[i], lower[i])
            if upper is not None:
                out[i] = min(out[i], upper[i])
        return out

    @staticmethod
    def _evaluate(gains, x1, x2, x3, ym, dym, ddym, dddym, tau, b_hat):
        """Evaluate eqs. 3-16 for one gain set (no side effects).

        Returns (z1, z2, z3, s, alpha1, alpha1_dot, alpha2, alpha2_dot, w, u_unsat).
        """
        c1, c2, c3, c4 = gains.c1, gains.c2, gains.c3, gains.c4
        k1, k2 = gains.k1, gains.k2
        tau1, tau2, tau3 = tau
        z1 = x1 - ym
        alpha1 = dym - c1 * z1
        z2 = x2 - alpha1
        alpha1_dot = ddym - c1 * (x2 - dym)
        alpha2 = alpha1_dot - c2 * z2 - z1
        z3 = x3 - alpha2
        alpha2_dot = dddym - c1 * (x3 - ddym) - c2 * (x3 - alpha1_dot) - (x2 - dym)
        s = k1 * z1 + k2 * z2 + z3
        sgn_s = (s > 0.0) - (s < 0.0)
        # Regressor of b in eq. 16/17: u = -b_hat * w - tau_hat . x - c3 s - c4 sgn(s).
        w = k1 * (x2 - dym) + k2 * (x3 - alpha1_dot) - alpha2_dot
        u_unsat = -b_hat * w - tau1 * x1 - tau2 * x2 - tau3 * x3 - c3 * s - c4 * sgn_s
        return z1, z2, z3, s, alpha1, alpha1_dot, alpha2, alpha2_dot, w, u_unsat

    def step(self, x, ref, dt):
        """Compute the command for state ``x`` and reference ``ref``, then adapt over ``dt``.

        Args:
            x: (x1, x2, x3) estimated state, m, m/s, m/s^2.
            ref: a ReferenceSample (position, velocity, acceleration, jerk as floats).
            dt: time until the next step, s (the Euler step of eq. 17).

        Returns:
            A :class:`LawOutput`. During a bumpless transfer ``u`` is the blended command
            and ``u_unsat``/``saturated`` are those of the new law (eq. 16), which also
            decide the freezing of the adaptation.

        Raises:
            ValueError: if the state, the reference or dt is not finite (or dt <= 0), or if
                the law's output is not finite (diverged estimates); nothing is updated then.

        """
        x1, x2, x3 = float(x[0]), float(x[1]), float(x[2])
        ym, dym = float(ref.position), float(ref.velocity)
        ddym, dddym = float(ref.acceleration), float(ref.jerk)
        # One sum is finite only if every term is (an overflow is re-checked one by one).
        if not math.isfinite(x1 + x2 + x3 + ym + dym + ddym + dddym) and not all(
                math.isfinite(v) for v in (x1, x2, x3, ym, dym, ddym, dddym)):
            raise ValueError(f'non-finite input to the law: x = ({x1!r}, {x2!r}, {x3!r}), '
                             f'ref = ({ym!r}, {dym!r}, {ddym!r}, {dddym!r})')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt = {dt!r} s must be finite and > 0')
        config = self._config  # read once: this whole step runs on one snapshot
        gains, opts = config.gains, config.options
        previous = self._transfer.replaced(config)
        changed = previous is not None
        u_from = None
        if changed and config.blend_steps > 0:
            # What the previous snapshot would have applied now, from the same estimates.
            old = self._evaluate(previous.gains, x1, x2, x3, ym, dym, ddym, dddym,
                                 self._tau_hat, self._b_hat)
            if math.isfinite(old[-1]):
                u_from = self._transfer.command_from(old[-1])
        if changed:
            self._project(opts)
        tau1, tau2, tau3 = self._tau_hat
        b_hat = self._b_hat
        (z1, z2, z3, s, alpha1, alpha1_dot, alpha2, alpha2_dot, w,
         u_unsat) = self._evaluate(gains, x1, x2, x3, ym, dym, ddym, dddym,
                                   (tau1, tau2, tau3), b_hat)
        if not math.isfinite(u_unsat):
            raise ValueError(f'law output u = {u_unsat!r} V is not finite: the estimates have '
                             f'diverged (b_hat = {b_hat!r}, tau_hat = ({tau1!r}, {tau2!r}, '
                             f'{tau3!r}))')
        u_law = self._clip(u_unsat)
        saturated = u_law != u_unsat
        u = self._transfer.settle(config, changed, u_from, u_law)

        adapted = opts.enabled and not (opts.freeze_on_saturation and saturated)
        if adapted:
            rates = [s * x1 / gains.beta1, s * x2 / gains.beta2, s * x3 / gains.beta3]
            b_rate = w * s / gains.lam
            if opts.leakage > 0.0:
                rates = [r - opts.leakage * (t - t0)
                         for r, t, t0 in zip(rates, self._tau_hat, self._tau_hat0)]
                b_rate -= opts.leakage * (b_hat - self._b_hat0)
            new_tau = [t + dt * r for t, r in zip(self._tau_hat, rates)]
            new_b = b_hat + dt * b_rate
            if opts.projection:
                new_b = min(max(new_b, opts.b_min), opts.b_max)
            self._tau_hat = self._bound_tau(new_tau, opts)
            self._b_hat = new_b

        return LawOutput(u=u, u_unsat=u_unsat, saturated=saturated, z1=z1, z2=z2, z3=z3, s=s,
                         alpha1=alpha1, alpha1_dot=alpha1_dot, alpha2=alpha2,
                         alpha2_dot=alpha2_dot, tau_hat=np.array((tau1, tau2, tau3)),
                         b_hat=b_hat, adapted=adapted)
