"""
What every control law shares: the step template, its snapshot, bumpless transfer, options.

ABSMC (:mod:`.absmc`) and the five baselines (:mod:`.baselines`) are written as
:class:`ControlLaw` subclasses. The template's :meth:`ControlLaw.step` does, in this order::

    check the state, the reference, dt (and the pressures of a law that reads them)
    read the parameter snapshot once                     (LawConfig: gains, options, blend)
    if the snapshot changed since the last step:
        evaluate the previous snapshot from the same estimates (the start of the blend)
        project the estimates into the new bounds
    evaluate the law                                     (_evaluate -> a named tuple)
    refuse a non-finite command; clip it to [u_min, u_max]; blend it (BumplessTransfer)
    unless adaptation is off or frozen while saturated:
        rates = _rates(...)                              (a Rates tuple, or None: fixed law)
        add leakage towards the initial estimates; one explicit Euler step over dt; project

A law supplies its gains check (``_checked``), its initial estimates (``_initial``), its
evaluation (``_evaluate``: a named tuple with at least ``u_unsat``, ``z1``, ``z2``, ``z3``,
``s``; ``alpha1``, ``alpha1_dot``, ``alpha2``, ``alpha2_dot`` are reported when present), its
adaptive rates (``_rates``), its projection (``_project``) and, for a state of its own (an
error integral), its update after the command (``_advance``). Every law keeps three
estimates ``theta`` and one input-gain estimate ``rho`` (NaN for a law without it); what they
mean per law is listed in :data:`pneumatic_servo_control.core.baselines.ESTIMATE_MEANINGS`.
"""

import dataclasses
import math
from typing import NamedTuple

import numpy as np

#: Valve command range about the 5 V centre that a law may use by default, V. The paper
#: saturates the output to save air; 2 V is about 2.4 m/s of steady velocity on this valve
#: and bore, nine times the fastest reference's peak speed.
DEFAULT_U_MIN = -2.0
DEFAULT_U_MAX = 2.0

_NAN = math.nan


class GainError(ValueError):
    """Raised when a gain set is refused (Theorem 1, eq. 18, or a law's own conditions)."""


@dataclasses.dataclass(frozen=True)
class AdaptationOptions:
    """
    How the estimates of eq. 17 are updated; the robust options are not in the paper.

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
    """
    Everything a law computed at one step (SI; u in V relative to the valve centre).

    ``tau_hat`` and ``b_hat`` are the estimates used to compute ``u`` at this step, i.e.
    before this step's adaptation update, so ``u`` can be recomputed from a recording. The
    ``alpha*`` fields are NaN for a law without virtual controls.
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


class Rates(NamedTuple):
    """Time derivatives of a law's estimates at one step (before leakage)."""

    theta: tuple  # of the three estimates theta
    rho: float    # of the input-gain estimate rho (0.0 for a law without it)


@dataclasses.dataclass(frozen=True)
class LawConfig:
    """
    One immutable snapshot of what a law runs with; swapped as a whole.

    Attributes:
        gains: the law's gains (:class:`~.absmc.AbsmcGains` satisfying Theorem 1, or a
            baseline's ``BaselineGains``).
        options: an :class:`AdaptationOptions`.
        blend_steps: bumpless transfer length N, steps (0 = a change applies at once).
            After a change the applied command starts from what the previous snapshot
            would have commanded at that step and joins the new law's command linearly over
            N steps, so a change adds at most (u_max - u_min) / N V to any one step's change
            of the command.

    """

    gains: object
    options: AdaptationOptions
    blend_steps: int = 0


class BumplessTransfer:
    """
    The blend from one parameter snapshot to the next.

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
        """Return the snapshot the last step ran with if ``config`` replaces it, else None."""
        previous = self.stepped
        return previous if previous is not None and config is not previous else None

    def _remaining(self):
        if self.left <= 0:
            return 0.0
        return self._offset * self.left / self._n

    def command_from(self, u_old):
        """Return what the previous snapshot would apply now, given its unclipped command, V."""
        return self._clip(self._clip(u_old) + self._remaining())

    def settle(self, config, changed, u_from, u_law):
        """
        Record this step's snapshot; return the applied command for ``u_law``, V.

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


class ControlLaw:
    """
    The step template of every law: checks, snapshot, blend, clipping, adaptation.

    Subclasses set ``name`` and implement ``_checked``, ``_initial`` and ``_evaluate``;
    adaptive ones also ``_rates``. See the module docstring for the order of one step.

    Args:
        gains: the law's gains (checked by ``_checked``).
        options: an :class:`AdaptationOptions` (default: robust options on).
        a1, a2, a3, g: nominal model of eq. 2 (1/s^3, 1/s^2, 1/s, m s^-3 V^-1; g > 0), from
            which the initial estimates come.
        u_min, u_max: command saturation, V relative to the 5 V valve centre,
            u_min < 0 < u_max.

    """

    name = ''
    #: True when the law needs the measured chamber pressures at every step.
    uses_pressures = False
    #: Whether AdaptationOptions.leakage applies (False for a law with its own leakage).
    option_leakage = True

    def __init__(self, gains, options=None, *, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0,
                 u_min=DEFAULT_U_MIN, u_max=DEFAULT_U_MAX):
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
        gains = self._checked(gains)
        options = options if options is not None else AdaptationOptions()
        self._theta0, self._rho0 = self._initial()
        self._check_options(options)
        # Every step reads this one reference once, so a step never mixes two parameter
        # sets, whichever thread swaps it (see configure()).
        self._config = LawConfig(gains, options)
        self.reset_estimates()

    # -- the law's hooks -------------------------------------------------------------------
    def _checked(self, gains):
        """Return ``gains`` if this law accepts them; raise GainError naming the problem."""
        raise NotImplementedError

    def _initial(self):
        """Return (theta0 as 3 floats, rho0); NaN for a law without estimates."""
        return (_NAN, _NAN, _NAN), _NAN

    def _check_options(self, options):
        """Raise ValueError when ``options`` cannot hold the initial estimates."""

    def _evaluate(self, gains, x, r, theta, rho, pressures):
        """Return the law for one gain set and one set of estimates, as a named tuple; pure."""
        raise NotImplementedError

    def _rates(self, gains, x, r, theta, rho, evaluation, u):
        """Return the adaptive laws as :class:`Rates`, or None when the law does not adapt."""
        return None

    def _project(self, theta, rho, options):
        """Return the estimates moved into the bounds of ``options``; returns (theta, rho)."""
        return theta, rho

    def _b_report(self, rho):
        """Return the input-gain estimate reported as b_hat (V s^3/m) for ``rho``."""
        return _NAN

    # -- snapshot and estimates ------------------------------------------------------------
    @property
    def config(self):
        """Return the snapshot the next step runs with."""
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
        """Return the steps left of a bumpless transfer in progress (0 = none)."""
        return self._transfer.left

    @property
    def tau_hat(self):
        """Return the law's three reported estimates, as an array."""
        return np.array(self._theta)

    @property
    def b_hat(self):
        """Return the law's input-gain estimate, reported as b, V s^3/m."""
        return self._b_report(self._rho)

    def reset_estimates(self):
        """Return the estimates to their initial values."""
        self._theta = list(self._theta0)
        self._rho = self._rho0

    def configure(self, gains, options, blend_steps=0):
        """
        Check and swap in a complete new snapshot; on any problem keep the old one.

        The estimates are kept; the next step projects them into the new bounds and, with
        ``blend_steps`` > 0, starts a bumpless transfer from the previous snapshot.

        Raises:
            GainError: gains this law refuses (for ABSMC: a Theorem 1 violation).
            ValueError: options that cannot hold the initial estimates, or a negative
                blend_steps.

        """
        gains = self._checked(gains)
        self._check_options(options)
        if int(blend_steps) != blend_steps or blend_steps < 0:
            raise ValueError(f'blend_steps = {blend_steps!r} must be an integer >= 0')
        self._config = LawConfig(gains, options, int(blend_steps))

    def set_gains(self, gains):
        """Apply a new gain set with the current options; on a refusal keep the old one."""
        config = self._config
        self.configure(gains, config.options, config.blend_steps)

    def set_options(self, options):
        """Apply new adaptation options (the estimates are kept, then projected)."""
        config = self._config
        self.configure(config.gains, options, config.blend_steps)
        self._theta, self._rho = self._project(self._theta, self._rho, options)

    def _clip(self, u):
        return min(max(u, self.u_min), self.u_max)

    # -- one step --------------------------------------------------------------------------
    def step(self, x, ref, dt, pressures=None):
        """
        Compute the command for the estimated state ``x`` and ``ref``, then adapt over dt.

        Args:
            x: (x1, x2, x3) estimated state, m, m/s, m/s^2.
            ref: a ReferenceSample (position, velocity, acceleration, jerk as floats).
            dt: time until the next step, s (the Euler step of the adaptive laws).
            pressures: measured (p_A, p_B) in Pa absolute, for a law that uses them.

        Returns:
            A :class:`LawOutput`. During a bumpless transfer ``u`` is the blended command
            and ``u_unsat``/``saturated`` are those of the new law, which also decide the
            freezing of the adaptation.

        Raises:
            ValueError: if the state, the reference or dt is not finite (or dt <= 0), if a
                law that needs the pressures lacks them, or if the law's output is not
                finite (diverged estimates); nothing is updated then.

        """
        x = (float(x[0]), float(x[1]), float(x[2]))
        r = (float(ref.position), float(ref.velocity), float(ref.acceleration),
             float(ref.jerk))
        # One sum is finite only if every term is (an overflow is re-checked one by one).
        if not math.isfinite(sum(x) + sum(r)) and not all(math.isfinite(v) for v in x + r):
            raise ValueError(f'non-finite input to the {self.name} law: x = {x!r}, '
                             f'ref = {r!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt = {dt!r} s must be finite and > 0')
        if self.uses_pressures:
            if pressures is None or not all(math.isfinite(p) and p > 0.0 for p in pressures):
                raise ValueError(f'the {self.name} law needs the two measured chamber '
                                 f'pressures (Pa absolute, > 0), got {pressures!r}')
            pressures = (float(pressures[0]), float(pressures[1]))
        config = self._config  # read once: this whole step runs on one snapshot
        gains, opts = config.gains, config.options
        previous = self._transfer.replaced(config)
        changed = previous is not None
        u_from = None
        if changed and config.blend_steps > 0:
            # What the previous snapshot would have applied now, from the same estimates.
            old = self._evaluate(previous.gains, x, r, self._theta, self._rho, pressures)
            if math.isfinite(old.u_unsat):
                u_from = self._transfer.command_from(old.u_unsat)
        if changed:
            self._theta, self._rho = self._project(self._theta, self._rho, opts)
        theta, rho = tuple(self._theta), self._rho
        ev = self._evaluate(gains, x, r, theta, rho, pressures)
        u_unsat = ev.u_unsat
        if not math.isfinite(u_unsat):
            raise ValueError(f'{self.name} law output u = {u_unsat!r} V is not finite: the '
                             f'estimates have diverged (theta = {theta!r}, rho = {rho!r})')
        u_law = self._clip(u_unsat)
        saturated = u_law != u_unsat
        u = self._transfer.settle(config, changed, u_from, u_law)

        adapted = False
        if opts.enabled and not (opts.freeze_on_saturation and saturated):
            rates = self._rates(gains, x, r, theta, rho, ev, u_law)
            if rates is not None:
                adapted = True
                theta_rates, rho_rate = rates
                if opts.leakage > 0.0 and self.option_leakage:
                    theta_rates = [d - opts.leakage * (t - t0)
                                   for d, t, t0 in zip(theta_rates, theta, self._theta0)]
                    if math.isfinite(self._rho0):
                        rho_rate -= opts.leakage * (rho - self._rho0)
                new_theta = [t + dt * d for t, d in zip(theta, theta_rates)]
                # A law without an input-gain estimate (rho NaN) keeps none.
                new_rho = rho + dt * rho_rate if math.isfinite(rho) else rho
                self._theta, self._rho = self._project(new_theta, new_rho, opts)
        self._advance(x, r, dt, saturated, opts)
        return LawOutput(u=u, u_unsat=u_unsat, saturated=saturated, z1=ev.z1, z2=ev.z2,
                         z3=ev.z3, s=ev.s, alpha1=getattr(ev, 'alpha1', _NAN),
                         alpha1_dot=getattr(ev, 'alpha1_dot', _NAN),
                         alpha2=getattr(ev, 'alpha2', _NAN),
                         alpha2_dot=getattr(ev, 'alpha2_dot', _NAN),
                         tau_hat=np.array(theta), b_hat=self._b_report(rho), adapted=adapted)

    def _advance(self, x, r, dt, saturated, options):
        """Advance a law's own states (an error integral) after the command; none here."""
