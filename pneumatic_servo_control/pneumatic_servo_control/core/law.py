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
    refuse a non-finite command; clip it to [u_min, u_max]; blend it (bumpless transfer)
    unless adaptation is off or frozen while saturated:
        the law's adaptive rates (none: a fixed law)
        add leakage towards the initial estimates; one explicit Euler step over dt; project
    a law's own state (the error integral of ref. [21]) after the command

The bumpless transfer: after a change the applied command starts from what the previous
snapshot would have commanded at that step (from the same estimates, clipped) and joins the
new law's clipped command linearly over ``blend_steps`` steps, adding at most
(u_max - u_min) / N V to any step's change.

A law supplies its gains check (``_checked``), its initial estimates (``_initial``), its
options check (``_check_options``), and for the kernel its ``kind``, its gains in order
(``_gain_vector``) and its structure numbers (``_structure``); its evaluation (z1, z2, z3,
s and, for ABSMC, alpha1, alpha1_dot, alpha2, alpha2_dot), adaptive rates and projection
are branches of :mod:`.kernels`, documented in its class docstring. Every law keeps three
estimates ``theta`` and one input-gain estimate ``rho`` (NaN for a law without it); what they
mean per law is listed in :data:`pneumatic_servo_control.core.baselines.ESTIMATE_MEANINGS`.

The step itself is compiled: :func:`.kernels.law_step` runs the template above on the law's
numbers in flat arrays (its parameters packed per snapshot by :meth:`ControlLaw.packed`, its
estimates and blend in :attr:`ControlLaw.kernel_state`), the same function the batch runner
calls for its rows. A law class declares its ``kind`` (the kernel's branch), the order of
its gains and its structure numbers, and documents its equations; the checks of gains and
options stay here in Python.
"""

import dataclasses
import math

import numpy as np
import pneumatic_servo_control.core.kernels as kn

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


def step_error(name, status, x, r, dt, pressures, u_unsat, theta, rho):
    """Return the ValueError message of a step that :func:`.kernels.law_step` refused."""
    if status == kn.BAD_INPUT:
        return f'non-finite input to the {name} law: x = {x!r}, ref = {r!r}'
    if status == kn.BAD_DT:
        return f'dt = {dt!r} s must be finite and > 0'
    if status == kn.NO_PRESSURES:
        return (f'the {name} law needs the two measured chamber pressures (Pa absolute, '
                f'> 0), got {pressures!r}')
    return (f'{name} law output u = {u_unsat!r} V is not finite: the estimates have '
            f'diverged (theta = {theta!r}, rho = {rho!r})')


class ControlLaw:
    """
    The step template of every law: checks, snapshot, blend, clipping, adaptation.

    Subclasses set ``name`` and ``kind`` and implement ``_checked``, ``_initial`` and
    ``_gain_vector``. See the module docstring for the order of one step.

    Args:
        gains: the law's gains (checked by ``_checked``).
        options: an :class:`AdaptationOptions` (default: robust options on).
        a1, a2, a3, g: nominal model of eq. 2 (1/s^3, 1/s^2, 1/s, m s^-3 V^-1; g > 0), from
            which the initial estimates come.
        u_min, u_max: command saturation, V relative to the 5 V valve centre,
            u_min < 0 < u_max.

    """

    name = ''
    #: The kernel's branch (:mod:`.kernels`: ABSMC, REN11, ...).
    kind = -1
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
        gains = self._checked(gains)
        options = options if options is not None else AdaptationOptions()
        self._theta0, self._rho0 = self._initial()
        self._check_options(options)
        #: The estimates theta (3), rho, the error integral and the blend (kernels.S_*).
        self.kernel_state = np.zeros(kn.N_LAW_STATE)
        self._out = np.zeros(kn.N_OUT)
        # Every step reads this one reference once, so a step never mixes two parameter
        # sets, whichever thread swaps it (see configure()).
        self._config = LawConfig(gains, options)
        self._packed_config, self._packed = None, None
        self._stepped = None  # (snapshot, its packed numbers) the last step ran with
        self.reset_estimates()
        self._warm_up()

    # -- the law's hooks -------------------------------------------------------------------
    def _checked(self, gains):
        """Return ``gains`` if this law accepts them; raise GainError naming the problem."""
        raise NotImplementedError

    def _initial(self):
        """Return (theta0 as 3 floats, rho0); NaN for a law without estimates."""
        return (_NAN, _NAN, _NAN), _NAN

    def _check_options(self, options):
        """Raise ValueError when ``options`` cannot hold the initial estimates."""

    def _gain_vector(self, gains):
        """Return the gains in the kernel's order (at most 10 floats)."""
        raise NotImplementedError

    def _structure(self):
        """Return the law's structure numbers in the kernel's order (at most 5 floats)."""
        return ()

    # -- the packed snapshot ---------------------------------------------------------------
    def packed(self, config=None):
        """Return the numbers of a snapshot (default: the current) as :mod:`.kernels` lays out."""
        config = self._config if config is None else config
        opts = config.options
        lp = np.zeros(kn.N_LAW_PARAMS)
        lp[kn.L_KIND] = self.kind
        lp[kn.L_UMIN], lp[kn.L_UMAX], lp[kn.L_G] = self.u_min, self.u_max, self.nominal['g']
        lp[kn.L_THETA0:kn.L_THETA0 + 3] = self._theta0
        lp[kn.L_RHO0] = self._rho0
        lp[kn.L_ENABLED], lp[kn.L_PROJECTION] = opts.enabled, opts.projection
        lp[kn.L_BMIN], lp[kn.L_BMAX] = opts.b_min, opts.b_max
        lp[kn.L_FREEZE], lp[kn.L_LEAKAGE] = opts.freeze_on_saturation, opts.leakage
        lp[kn.L_OPTION_LEAKAGE] = self.option_leakage
        for flag, at, bound in ((kn.L_HAS_TMIN, kn.L_TMIN, opts.tau_min),
                                (kn.L_HAS_TMAX, kn.L_TMAX, opts.tau_max)):
            if bound is not None:
                lp[flag] = 1.0
                lp[at:at + 3] = bound
        lp[kn.L_PRESSURES] = self.uses_pressures
        lp[kn.L_BLEND] = config.blend_steps
        structure = self._structure()
        lp[kn.L_STRUCT:kn.L_STRUCT + len(structure)] = structure
        gains = self._gain_vector(config.gains)
        lp[kn.L_GAIN:kn.L_GAIN + len(gains)] = gains
        return lp

    def _current_packed(self):
        config = self._config
        if config is not self._packed_config:
            self._packed, self._packed_config = self.packed(config), config
        return config, self._packed

    def _warm_up(self):
        """Load (or compile) the kernel now, on copies: never on a first step in a timed loop."""
        lp = self.packed()
        kn.law_step(lp, lp, False, self.kernel_state.copy(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 1e5, 1e5, 0.01, np.zeros(kn.N_OUT))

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
        return int(self.kernel_state[kn.S_LEFT])

    @property
    def _theta(self):
        return self.kernel_state[kn.S_THETA:kn.S_THETA + 3].tolist()

    @_theta.setter
    def _theta(self, values):
        self.kernel_state[kn.S_THETA:kn.S_THETA + 3] = values

    @property
    def _rho(self):
        return float(self.kernel_state[kn.S_RHO])

    @_rho.setter
    def _rho(self, value):
        self.kernel_state[kn.S_RHO] = value

    @property
    def tau_hat(self):
        """Return the law's three reported estimates, as an array."""
        return self.kernel_state[kn.S_THETA:kn.S_THETA + 3].copy()

    @property
    def b_hat(self):
        """Return the law's input-gain estimate, reported as b, V s^3/m."""
        return float(kn.b_report(self._current_packed()[1], self._rho))

    def reset_estimates(self):
        """Return the estimates (and an error integral) to their initial values."""
        self._theta = self._theta0
        self._rho = self._rho0
        self.kernel_state[kn.S_XI] = 0.0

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
        kn.project(self._current_packed()[1], self.kernel_state)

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
        pa = pb = _NAN
        if self.uses_pressures and pressures is not None:
            pa, pb = float(pressures[0]), float(pressures[1])
        config, lp = self._current_packed()  # read once: this whole step runs on one snapshot
        stepped = self._stepped
        changed = stepped is not None and config is not stepped[0]
        out = self._out
        status = kn.law_step(lp, stepped[1] if changed else lp, changed, self.kernel_state,
                             x[0], x[1], x[2], r[0], r[1], r[2], r[3], pa, pb, float(dt), out)
        if status != kn.OK:  # theta, rho: the estimates the law was evaluated with
            raise ValueError(step_error(self.name, status, x, r, dt, pressures,
                                        float(out[kn.O_UUNSAT]), tuple(self._theta),
                                        self._rho))
        self._stepped = (config, lp)
        v = out.tolist()
        return LawOutput(u=v[kn.O_U], u_unsat=v[kn.O_UUNSAT], saturated=v[kn.O_SAT] > 0.5,
                         z1=v[kn.O_Z1], z2=v[kn.O_Z2], z3=v[kn.O_Z3], s=v[kn.O_S],
                         alpha1=v[kn.O_A1], alpha1_dot=v[kn.O_A1D], alpha2=v[kn.O_A2],
                         alpha2_dot=v[kn.O_A2D], tau_hat=out[kn.O_TAU:kn.O_TAU + 3].copy(),
                         b_hat=v[kn.O_BHAT], adapted=v[kn.O_ADAPTED] > 0.5)
