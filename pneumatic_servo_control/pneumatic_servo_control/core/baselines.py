"""
The paper's five comparison controllers, behind the same interface as :class:`AbsmcLaw`.

The CJME paper compares ABSMC with refs. [11], [12], [14], [16] and [21] and prints only
their parameter lists. None of the five original papers was available, so **every law
here is a reconstruction** (reference notes ``plant_and_baselines.md`` §3); each class's
docstring gives its law and says which parts are reconstructed. Shared rules:

- Only position is measured; velocity and acceleration come from the same state estimator
  as ABSMC (``OutputFeedbackController``). Ref. [14] alone also reads the two chamber
  pressures, from which it computes the acceleration.
- Every law outputs ``u`` in volts from the 5 V valve centre, clipped to [u_min, u_max]; the
  same limits apply to every method.
- SI units throughout (m, s, V); the printed numbers are taken as SI numbers in the
  ``paper`` preset (the paper does not say which units it used).
- Adaptive laws are integrated by explicit Euler over the period after ``u`` is computed,
  with the same :class:`AdaptationOptions` as ABSMC (projection of the input-gain
  estimate to the b bounds, freezing while saturated, leakage towards the initial
  values); none of the parameter lists specifies these. [21] has its own leakage sigma.
- A law's estimates are reported as ``tau_hat`` (three numbers) and ``b_hat`` of
  :class:`LawOutput`; their meaning per law is listed in :data:`ESTIMATE_MEANINGS`.
- Every law runs on the one step template of :class:`~.law.ControlLaw` (checks, snapshot,
  bumpless transfer, clipping, freezing, leakage, the Euler update), as ABSMC does; each
  law's equations, as its docstring gives them, are its branch of :mod:`.kernels`
  (evaluation, rates, projection of its input-gain estimate), compiled.
"""

import dataclasses
import hashlib
import math

import pneumatic_servo_control.core.kernels as kernels

from .law import ControlLaw, DEFAULT_U_MAX, DEFAULT_U_MIN, GainError

_NAN = math.nan


@dataclasses.dataclass(frozen=True)
class BaselineGains:
    """
    Gains of one baseline law, as a frozen name -> float mapping (SI units).

    Attributes:
        law: the law's name ('ren11', ...).
        values: tuple of (name, value) pairs in the law's declared order.

    """

    law: str
    values: tuple

    def __post_init__(self):
        """Expose each gain as an attribute (``gains.phi``; ``getattr(gains, 'lambda')``)."""
        for key, value in self.values:
            if key in ('law', 'values'):
                raise ValueError(f'gain name {key!r} is reserved')
            object.__setattr__(self, key, value)

    def as_dict(self):
        """Return the gains as a plain {name: value} dict."""
        return dict(self.values)

    def fingerprint(self):
        """Return a short stable hash (12 hex chars) of the law name and gain values."""
        text = repr((self.law, tuple((k, v) for k, v in self.values)))
        return hashlib.sha256(text.encode('ascii')).hexdigest()[:12]


class BaselineLaw(ControlLaw):
    """
    A baseline on the template of :class:`~.law.ControlLaw`, with named gains.

    Subclasses define ``name``, ``kind`` (their branch of :mod:`.kernels`), ``GAINS`` (gain
    names in the kernel's order) and, if they adapt, ``_initial()``; structural keyword
    arguments (the law's model numbers and switches) are kept in ``structure``.
    """

    GAINS = ()

    def __init__(self, gains, options=None, *, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0,
                 u_min=DEFAULT_U_MIN, u_max=DEFAULT_U_MAX, **structure):
        self.structure = dict(structure)
        super().__init__(gains, options, a1=a1, a2=a2, a3=a3, g=g, u_min=u_min, u_max=u_max)

    @classmethod
    def make_gains(cls, **values):
        """Return a :class:`BaselineGains` for this law from keyword values (all needed)."""
        missing = [k for k in cls.GAINS if k not in values]
        unknown = [k for k in values if k not in cls.GAINS]
        if missing or unknown:
            raise ValueError(f'{cls.name} gains: missing {missing}, unknown {unknown}')
        return BaselineGains(cls.name, tuple((k, float(values[k])) for k in cls.GAINS))

    def _checked(self, gains):
        if not isinstance(gains, BaselineGains) or gains.law != self.name:
            raise GainError(f'{self.name}: gains must be BaselineGains for {self.name!r}, '
                            f'got {gains!r}')
        problems = [f'{k} = {v!r} must be finite' for k, v in gains.values
                    if not math.isfinite(v)]
        if problems:
            raise GainError(f'{self.name} gains rejected: ' + '; '.join(problems))
        return gains

    def _gain_vector(self, gains):
        return [float(getattr(gains, name)) for name in self.GAINS]


class Ren11Law(BaselineLaw):
    """
    Ref. [11]: adaptive state-feedback backstepping that estimates b directly.

    Law (Krstic-Kanellakopoulos-Kokotovic adaptive backstepping for x3' = theta^T phi + u/b,
    theta = (a1, a2, a3), phi = x; reference notes §3.2, all **reconstructed**)::

        z1 = x1 - ym,  alpha1 = ym' - c1 z1,  z2 = x2 - alpha1
        alpha2 = -z1 - c2 z2 + alpha1',  z3 = x3 - alpha2
        abar = -z2 - c3 z3 - theta_hat . x + alpha2'
        u = rho_hat abar                 (rho_hat estimates b = 1/g)
        theta_hat' = gamma x z3,  rho_hat' = -lambda abar z3

    V = (z1^2 + z2^2 + z3^2)/2 + theta~^T theta~/(2 gamma) + g rho~^2/(2 lambda) gives
    V' = -c1 z1^2 - c2 z2^2 - c3 z3^2. Printed: c1 = c2 = 50, lambda = 1, Gamma = diag(1,1,1);
    c3 is not printed and is read as 50 (Gamma = gamma I with gamma = 1). Initial estimates:
    theta_hat = (a1, a2, a3) and rho_hat = 1/g of the nominal model; projection keeps
    rho_hat in [b_min, b_max].

    Estimates reported: tau_hat = theta_hat (a1, a2, a3 estimates: 1/s^3, 1/s^2, 1/s),
    b_hat = rho_hat. z1..z3 as above; s = z3.
    """

    name = 'ren11'
    kind = kernels.REN11
    GAINS = ('c1', 'c2', 'c3', 'gamma', 'lambda')

    def _initial(self):
        n = self.nominal
        return (n['a1'], n['a2'], n['a3']), 1.0 / n['g']


class Ren12Law(BaselineLaw):
    """
    Ref. [12]: adaptive backstepping with a certainty-equivalence estimate of g = 1/b.

    Same z1..z3 and alpha2' as :class:`Ren11Law`; the model is written 0-based,
    x3' = theta0 x1 + theta1 x2 + theta2 x3 + g u, each parameter with its own gain
    (reference notes §3.3, **reconstructed**: the notes infer the "second" variant from the
    parameter list)::

        abar = -z2 - c3 z3 - theta_hat . x + alpha2'
        u = abar / g_hat
        theta_hat_i' = beta_i x_i z3,  g_hat' = Proj_[1/b_max, 1/b_min](lambda z3 u)

    V = sum z^2/2 + sum theta~_i^2/(2 beta_i) + g~^2/(2 lambda), V' = -sum c_i z_i^2.
    Printed: c1 = c2 = 50, lambda = beta0 = beta1 = beta2 = 1; c3 = 50 (not printed).

    Estimates reported: tau_hat = theta_hat, b_hat = 1/g_hat. s = z3.
    """

    name = 'ren12'
    kind = kernels.REN12
    GAINS = ('c1', 'c2', 'c3', 'beta0', 'beta1', 'beta2', 'lambda')

    def _initial(self):
        n = self.nominal
        return (n['a1'], n['a2'], n['a3']), n['g']


class Nguyen14Law(BaselineLaw):
    """
    Ref. [14]: sliding mode on position and chamber pressures, a three-level relay.

    The original (on/off solenoid valves) picks the valve state that makes s s' < 0. On the
    paper's proportional valve, with one voltage parameter given, the consistent emulation
    is a relay with a dead band (reference notes §3.4, **reconstructed**)::

        e = y - ym
        y'' = (A (p_A - p_B) - c_v y') / M          (acceleration from the pressures)
        s = (y'' - ym'') + 2 xi omega (y' - ym') + omega^2 e
        u = -ks2 sgn_delta(s),  sgn_delta(s) = 0 for |s| <= delta, else sgn(s)

    y' is the estimator's velocity. With ``acceleration_source = 'estimator'`` y'' is the
    estimator's instead (no pressure sensors). Printed: omega = 50 rad/s, xi = 1,
    ks2 = 1.56 V; delta is not printed (notes: omega^2 x 0.2-0.5 mm = 0.5-1.25 m/s^2,
    default 1 m/s^2). M, A and the viscous coefficient c_v are the nominal rig's (2 kg,
    pi 0.025^2/4 m^2, 60 N s/m).

    Estimates reported: none (NaN); z1 = e, z2 = y' - ym', z3 = y'' - ym''.
    """

    name = 'nguyen14'
    kind = kernels.NGUYEN14
    GAINS = ('omega', 'xi', 'ks2', 'delta')

    def __init__(self, gains, options=None, *, acceleration_source='pressure', mass=2.0,
                 piston_area=math.pi * 0.025 ** 2 / 4.0, viscous=60.0, **kwargs):
        if acceleration_source not in ('pressure', 'estimator'):
            raise ValueError(f'acceleration_source = {acceleration_source!r} must be '
                             "'pressure' or 'estimator'")
        for key, value in {'mass': mass, 'piston_area': piston_area}.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{key} = {value!r} must be finite and > 0')
        if not (math.isfinite(viscous) and viscous >= 0.0):
            raise ValueError(f'viscous = {viscous!r} N s/m must be finite and >= 0')
        self.uses_pressures = acceleration_source == 'pressure'
        super().__init__(gains, options, acceleration_source=acceleration_source,
                         mass=float(mass), piston_area=float(piston_area),
                         viscous=float(viscous), **kwargs)

    def _structure(self):
        st = self.structure
        return (st['mass'], st['piston_area'], st['viscous'])


class Bone16Law(BaselineLaw):
    """
    Ref. [16] (Bone & Ning 2007): sliding mode with boundary layer on a third-order model.

    On Y/U = m0 / (s^3 + n2 s^2 + n1 s + n0) (reference notes §3.5, Slotine-type SMC,
    **reconstructed**)::

        e = y - ym,  s = e'' + 2 lambda e' + lambda^2 e       (= (d/dt + lambda)^2 e)
        u = [n2 y'' + n1 y' + n0 y + ym''' - 2 lambda e'' - lambda^2 e' - ks1 sat(s/phi)] / m0

    with y', y'' from the estimator. Printed: n2 = 29.5, n1 = 218.43, n0 = 0, m0 = 5531.3,
    lambda = 50, ks1 = 2440, phi = 0.05. The scaling of s and phi is ambiguous: with
    ``normalised_surface`` False (default) s is in m/s^2 and phi in m/s^2 (the literal
    Slotine reading: phi = 0.05 is nearly a relay); True divides s by lambda^2 so that phi
    is in metres. The model n's are read-only parameters; the tuned preset uses the nominal
    model (n2 = -a3, n1 = -a2, n0 = -a1, m0 = g), the paper preset the printed numbers.

    Estimates reported: none (NaN); z1 = e, z2 = e', z3 = e''.
    """

    name = 'bone16'
    kind = kernels.BONE16
    GAINS = ('lambda', 'ks1', 'phi')

    def __init__(self, gains, options=None, *, n2=29.5, n1=218.43, n0=0.0, m0=5531.3,
                 normalised_surface=False, **kwargs):
        for key, value in {'n2': n2, 'n1': n1, 'n0': n0}.items():
            if not math.isfinite(value):
                raise ValueError(f'{key} = {value!r} must be finite')
        if not (math.isfinite(m0) and m0 > 0.0):
            raise ValueError(f'm0 = {m0!r} m/(V s^3) must be finite and > 0')
        super().__init__(gains, options, n2=float(n2), n1=float(n1), n0=float(n0),
                         m0=float(m0), normalised_surface=bool(normalised_surface), **kwargs)

    def _structure(self):
        st = self.structure
        return (st['n2'], st['n1'], st['n0'], st['m0'], float(st['normalised_surface']))

    def _checked(self, gains):
        gains = super()._checked(gains)
        if not gains.phi > 0.0:
            raise GainError(f'bone16 gains rejected: phi = {gains.phi!r} must be > 0')
        return gains


class Boubakir21Law(BaselineLaw):
    """
    Ref. [21] (Boubakir et al.): a model-free self-tuning PID with a Lyapunov update.

    The pneumatic paper was not found; two related papers by the same authors describe a
    PID whose gains are updated on-line by a Lyapunov-based law with sigma-modification,
    plus a linear closed-loop term (reference notes §3.6, candidate A). **Reconstructed**,
    the least certain of the five::

        e = ym - y,  xi = integral of e
        s = e'' + beta3 K0 e' + beta2 K0^2 e + beta1 K0^3 xi      (poles at -K0 for 1, 3, 3)
        psi = (e, xi, e')
        u = (theta_hat . psi + K s) / g0
        theta_hat' = eta0 (s psi - sigma theta_hat),  theta_hat(0) = 0

    Choices where the notes leave room: K0 scales the binomial coefficients beta = (1, 3, 3)
    into the polynomial (p + K0)^3 (read literally, (p + 1)^3 would put the error poles at
    -1 rad/s); the regressor is the PID triple (e, xi, e'), e'' entering through K s; the
    output is normalised by the nominal input gain g0 = model g (taken literally in volts,
    the K e'' term alone puts a pole near -g K = -5800 rad/s, far beyond a 10 ms period).
    Printed: beta3 = 3, beta2 = 3, beta1 = 1, eta0 = 5, sigma = 0.1, K = 4, K0 = 20. The
    integrator is held while the command is saturated (anti-windup) when freezing is on.

    Estimates reported: tau_hat = theta_hat (P, I, D gains: 1/s^3, 1/s^4, 1/s^2 after
    normalisation), b_hat = 1/g0. z1 = ym - y, z2 = xi, z3 = e'. AdaptationOptions.leakage
    does not apply (sigma is this law's leakage); freezing does.
    """

    name = 'boubakir21'
    kind = kernels.BOUBAKIR21
    GAINS = ('beta1', 'beta2', 'beta3', 'k0', 'k', 'eta0', 'sigma')
    option_leakage = False  # sigma is the law's own leakage (towards 0)

    def _initial(self):
        return (0.0, 0.0, 0.0), _NAN


#: Baseline law classes by controller type name.
BASELINE_LAWS = {cls.name: cls for cls in (Ren11Law, Ren12Law, Nguyen14Law, Bone16Law,
                                           Boubakir21Law)}

#: What ``tau_hat`` and ``b_hat`` of each law's output hold.
ESTIMATE_MEANINGS = {
    'absmc': ('tau_hat = estimates of b a_i (eq. 16)', 'b_hat = estimate of b'),
    'ren11': ('tau_hat = estimates of (a1, a2, a3)', 'b_hat = rho_hat, estimate of b'),
    'ren12': ('tau_hat = estimates of (a1, a2, a3)', 'b_hat = 1/g_hat'),
    'nguyen14': ('tau_hat = NaN (no estimates)', 'b_hat = NaN'),
    'bone16': ('tau_hat = NaN (no estimates)', 'b_hat = 1/m0 (fixed)'),
    'boubakir21': ('tau_hat = adapted PID gains (P, I, D)', 'b_hat = 1/g0 (fixed)'),
}
