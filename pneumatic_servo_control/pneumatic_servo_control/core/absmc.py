"""Adaptive backstepping sliding-mode control law of the paper (eqs. 3-18, 26)."""

import dataclasses
import hashlib
import math

import numpy as np
import pneumatic_servo_control.core.kernels as kernels

from .law import (AdaptationOptions, ControlLaw, DEFAULT_U_MAX, DEFAULT_U_MIN, GainError,
                  LawConfig, LawOutput)

__all__ = ['AbsmcGains', 'AbsmcLaw', 'AdaptationOptions', 'DEFAULT_U_MAX', 'DEFAULT_U_MIN',
           'GainError', 'LawConfig', 'LawOutput', 'q_matrix', 'theorem1_violations']

_GAIN_UNITS = {
    'c1': '1/s', 'c2': '1/s', 'c3': 'V s^2/m', 'c4': 'V', 'k1': '1/s^2', 'k2': '1/s',
    'beta1': 'm^3/(V s)', 'beta2': 'm^3/(V s^3)', 'beta3': 'm^3/(V s^5)',
    'lam': 'm^3/(V s^7)',
}


@dataclasses.dataclass(frozen=True)
class AbsmcGains:
    """
    Design parameters of the law (SI units, derived so that s is in m/s^2, u in V).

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
    """
    List every violated condition of Theorem 1 (eq. 18) and of gain positivity.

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


class AbsmcLaw(ControlLaw):
    """
    Adaptive backstepping sliding-mode controller (paper §3, eqs. 3-17).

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
    ``b_hat0 = 1/g`` and ``tau_hat0 = b_hat0 * (a1, a2, a3)``. In the step template of
    :class:`~.law.ControlLaw` the law's ``theta`` is tau_hat and its ``rho`` is b_hat. The
    equations above are computed by the ABSMC branch of :func:`.kernels.evaluate` (eqs.
    3-16) and of the kernel's rates (eq. 17), in this order.

    Args:
        gains: an :class:`AbsmcGains` satisfying Theorem 1.
        options: an :class:`AdaptationOptions` (default: robust options on).
        a1, a2, a3, g: nominal model for the initial estimates (1/s^3, 1/s^2, 1/s,
            m s^-3 V^-1; g > 0).
        u_min, u_max: command saturation, V relative to the 5 V valve centre,
            u_min < 0 < u_max.

    """

    name = 'absmc'
    kind = kernels.ABSMC
    #: The gains in the kernel's order.
    GAINS = ('c1', 'c2', 'c3', 'c4', 'k1', 'k2', 'beta1', 'beta2', 'beta3', 'lam')

    def _checked(self, gains):
        violations = theorem1_violations(gains)
        if violations:
            raise GainError('gains rejected: ' + '; '.join(violations))
        return gains

    def _initial(self):
        n = self.nominal
        b0 = 1.0 / n['g']
        return (b0 * n['a1'], b0 * n['a2'], b0 * n['a3']), b0

    def _check_options(self, options):
        b_hat0 = self._rho0
        if options.projection and not options.b_min <= b_hat0 <= options.b_max:
            raise ValueError(f'initial b_hat = 1/g = {b_hat0:.6g} V s^3/m is outside the '
                             f'projection bounds [{options.b_min:.6g}, {options.b_max:.6g}]')

    def _gain_vector(self, gains):
        return [float(getattr(gains, name)) for name in self.GAINS]
