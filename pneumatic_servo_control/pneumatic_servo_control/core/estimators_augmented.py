"""
Estimators with a disturbance state: the model Kalman filter and the extended-state observer.

The third-order model of eq. 2 is exact for no real valve: its overlap, leakage, offset and
the friction act, to first order, as an unknown input that moves slowly against the
command. A filter that trusts the model then biases x2 and x3; one that does not (a large
jerk noise) passes the sensor's noise into them. Both estimators here add a state for that
input and estimate it along with [x1, x2, x3]:

- :class:`DisturbanceKalmanFilter` (``model_kf_disturbance``): the Kalman filter of
  ``model_kf`` with an input disturbance ``d`` in volts, ``x3' = a1 x1 + a2 x2 + a3 x3 +
  g (u + d)``, ``d`` a random walk of intensity ``disturbance_noise`` (V^2/s).
- :class:`ExtendedStateObserver` (``eso``): the linear extended-state observer of active
  disturbance rejection control, bandwidth-parameterised (all observer poles at one
  bandwidth); its extended state is the total disturbance in m/s^3.

Same call sequence as :mod:`.estimators` (``reset(position)``, then ``update(y_k, u_{k-1},
dt)``; the first update after a reset only corrects); ``update`` returns [x1, x2, x3] and
the disturbance estimate is the ``disturbance`` property. The per-sample work is done by the
module-level functions :func:`kalman_predict`, :func:`kalman_correct` and
:func:`observer_step`, which take and return only floats and float arrays (no Python
objects), so that they can be compiled (numba) without change; the matrices they use are
computed once per dt, in Python, by the classes.
"""

import math

import numpy as np
import scipy.linalg

from .estimators import DEFAULT_LSB, DEFAULT_SIGMA_Y, ESTIMATORS, StateEstimator


def kalman_predict(x, p, f, g, qd, u):
    """Kalman time update over one step: return (F x + G u, F P F^T + Qd)."""
    return f @ x + g * u, f @ p @ f.T + qd


def kalman_correct(x, p, y, r):
    """
    Kalman measurement update for y = x[0] + v, E[v^2] = r: return (x+, P+).

    Joseph form, which keeps P symmetric and positive although its SI-scaled entries span
    twenty decades.
    """
    k = p[:, 0] / (p[0, 0] + r)
    x_new = x + k * (y - x[0])
    i_kh = np.eye(x.shape[0])
    i_kh[:, 0] -= k
    p_new = i_kh @ p @ i_kh.T + r * np.outer(k, k)
    return x_new, p_new


def observer_step(z, phi, gamma, gain, u, y, predict):
    """Current-form observer step: predict with (phi, gamma) if ``predict``, then correct."""
    if predict:
        z = phi @ z + gamma * u
    return z + gain * (y - z[0])


def zoh(a, b, dt):
    """Exact zero-order-hold discretisation of x' = A x + B u: return (F, G)."""
    n = a.shape[0]
    block = np.zeros((n + 1, n + 1))
    block[:n, :n] = a
    block[:n, n] = b
    phi = scipy.linalg.expm(block * dt)
    return phi[:n, :n].copy(), phi[:n, n].copy()


def van_loan(a, intensities, dt):
    """Discrete covariance of x' = A x + w, w white with diagonal intensities (Van Loan 1978)."""
    n = a.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -a
    block[:n, n:] = np.diag(intensities)
    block[n:, n:] = a.T
    phi = scipy.linalg.expm(block * dt)
    f = phi[n:, n:].T
    qd = f @ phi[:n, n:]
    return 0.5 * (qd + qd.T)


def current_observer_gain(phi, pole):
    """
    Gain L of the current-form observer z+ = z- + L (y - z-_1) with every pole at ``pole``.

    The error obeys e_k = (I - L H) phi e_{k-1}, H = [1, 0, ...]: the observer of the pair
    (phi, H phi), placed by Ackermann's formula L = p(phi) O^-1 e_n with
    p(s) = (s - pole)^n and O the observability matrix of (phi, H phi).
    """
    n = phi.shape[0]
    rows = [phi[0]]
    for _ in range(n - 1):
        rows.append(rows[-1] @ phi)
    observability = np.array(rows)
    shifted = phi - pole * np.eye(n)
    polynomial = np.linalg.matrix_power(shifted, n)
    unit = np.zeros(n)
    unit[-1] = 1.0
    return polynomial @ np.linalg.solve(observability, unit)


def _check_model(a1, a2, a3, g):
    for key, value in {'a1': a1, 'a2': a2, 'a3': a3, 'g': g}.items():
        if not math.isfinite(value):
            raise ValueError(f'{key} = {value!r} must be finite')
    if not g > 0.0:
        raise ValueError(f'g = {g!r} m/(V s^3) must be > 0 (the disturbance is in volts)')


class DisturbanceKalmanFilter(StateEstimator):
    """
    Kalman filter on the third-order model with an input-disturbance state in volts.

    Continuous model, state [x1, x2, x3, d]::

        x1' = x2,  x2' = x3,  x3' = a1 x1 + a2 x2 + a3 x3 + g (u + d) + w_j,  d' = w_d

    ``w_j`` white jerk noise of intensity ``jerk_noise`` (m^2/s^5), as ``model_kf``, and
    ``w_d`` white of intensity ``disturbance_noise`` (V^2/s): ``d`` is a random walk whose
    standard deviation grows by sqrt(disturbance_noise * t) volts, and a constant offset of
    the valve's centre is estimated exactly (``disturbance_noise = 0`` keeps only the prior
    ``initial_std[3]``). F and G by exact ZOH, Qd by Van Loan's method, cached per dt;
    measurement variance ``sigma_y^2 + lsb^2/12``. Adding the state is the standard remedy
    for an unknown constant input to a Kalman filter (state augmentation; e.g. Simon,
    *Optimal State Estimation*, Wiley 2006, §7.1 on coloured and biased noise).

    Args:
        a1, a2, a3: 1/s^3, 1/s^2, 1/s. g: m s^-3 V^-1, > 0 (nominal model).
        jerk_noise: m^2/s^5, > 0. disturbance_noise: V^2/s, >= 0.
        sigma_y: position noise standard deviation, m. lsb: ADC step, m.
        initial_std: prior standard deviations at reset (m, m/s, m/s^2, V).

    """

    name = 'model_kf_disturbance'

    def __init__(self, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0, jerk_noise=100.0,
                 disturbance_noise=0.01, sigma_y=DEFAULT_SIGMA_Y, lsb=DEFAULT_LSB,
                 initial_std=(0.01, 0.01, 0.1, 0.5)):
        _check_model(a1, a2, a3, g)
        for key, value in {'jerk_noise': jerk_noise, 'disturbance_noise': disturbance_noise,
                           'sigma_y': sigma_y, 'lsb': lsb}.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{key} = {value!r} must be finite and >= 0')
        if not jerk_noise > 0.0:
            raise ValueError(f'jerk_noise = {jerk_noise!r} m^2/s^5 must be > 0')
        self.measurement_variance = float(sigma_y) ** 2 + float(lsb) ** 2 / 12.0
        if not self.measurement_variance > 0.0:
            raise ValueError('sigma_y and lsb cannot both be 0 (no measurement noise)')
        if len(initial_std) != 4 or not all(math.isfinite(v) and v > 0.0 for v in initial_std):
            raise ValueError(f'initial_std = {initial_std!r} must be 4 finite numbers > 0')
        self.jerk_noise = float(jerk_noise)
        self.disturbance_noise = float(disturbance_noise)
        self.sigma_y, self.lsb = float(sigma_y), float(lsb)
        self.initial_std = tuple(float(v) for v in initial_std)
        self.a_matrix = np.zeros((4, 4))
        self.a_matrix[0, 1] = self.a_matrix[1, 2] = 1.0
        self.a_matrix[2, :] = (a1, a2, a3, g)
        self.b_vector = np.array([0.0, 0.0, float(g), 0.0])
        self._cache = {}
        self.reset(0.0)

    def _matrices(self, dt):
        key = float(dt)
        matrices = self._cache.get(key)
        if matrices is None:
            f, g = zoh(self.a_matrix, self.b_vector, key)
            qd = van_loan(self.a_matrix, (0.0, 0.0, self.jerk_noise, self.disturbance_noise),
                          key)
            matrices = (f, g, qd)
            self._cache[key] = matrices
        return matrices

    def reset(self, position):
        """Start from rest at ``position``, no disturbance, covariance diag(initial_std)^2."""
        self._z = np.array([float(position), 0.0, 0.0, 0.0])
        self._p = np.diag(np.square(self.initial_std))
        self._fresh = True

    def update(self, y_measured, u_applied_previous, dt):
        """Predict over ``dt`` with the held command, then correct with ``y_measured``."""
        z, p = self._z, self._p
        if not self._fresh:
            f, g, qd = self._matrices(dt)
            z, p = kalman_predict(z, p, f, g, qd, float(u_applied_previous))
        self._fresh = False
        self._z, self._p = kalman_correct(z, p, float(y_measured), self.measurement_variance)
        return self._z[:3].copy()

    @property
    def state(self):
        """Latest estimate of [x1, x2, x3], shape (3,)."""
        return self._z[:3].copy()

    @property
    def disturbance(self):
        """Latest estimate of the input disturbance d, V (added to the command)."""
        return float(self._z[3])


class ExtendedStateObserver(StateEstimator):
    """
    Linear extended-state observer (LESO), bandwidth-parameterised.

    Han's extended-state observer (J. Han, "From PID to active disturbance rejection
    control", IEEE Trans. Ind. Electron. 56(3), 900-906, 2009) in Gao's linear,
    bandwidth-parameterised form (Z. Gao, "Scaling and bandwidth-parameterization based
    controller tuning", Proc. American Control Conference 2003, 4989-4996): for
    ``y''' = f + b0 u`` the observer's states [z1, z2, z3, z4] estimate [y, y', y'', f],
    ``f`` the total disturbance (m/s^3), with all four observer poles at ``-bandwidth``.
    Here ``b0 = g`` of the nominal model. With ``model_assisted`` the known part of the
    model is kept in the prediction, ``z3' = a1 z1 + a2 z2 + a3 z3 + z4 + g u`` (the
    model-assisted ESO), so that z4 is only what the model misses, ``g d`` for an input
    offset ``d``; without it, ``z3' = z4 + g u`` and z4 carries ``a1 x1 + a2 x2 + a3 x3``
    as well.

    Discrete form: the current estimator of Miklosovic, Radke and Gao ("Discrete
    implementation and generalization of the extended state observer", Proc. ACC 2006,
    2209-2214): predict by the exact ZOH discretisation, then correct with the new sample,
    the gain placing every pole of the error dynamics at ``exp(-bandwidth dt)``
    (:func:`current_observer_gain`). The bandwidth trades noise (the gain on y grows as
    bandwidth^4) against lag; a few times the loop's bandwidth is the usual choice, and
    ``bandwidth * dt`` well below 1 keeps it a sampled observer rather than a dead-beat one.

    Args:
        bandwidth: observer bandwidth omega_o, rad/s, > 0.
        a1, a2, a3: 1/s^3, 1/s^2, 1/s. g: m s^-3 V^-1, > 0 (b0 = g).
        model_assisted: keep the nominal model in the prediction.

    """

    name = 'eso'

    def __init__(self, bandwidth=70.0, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0,
                 model_assisted=True):
        _check_model(a1, a2, a3, g)
        if not (math.isfinite(bandwidth) and bandwidth > 0.0):
            raise ValueError(f'bandwidth = {bandwidth!r} rad/s must be finite and > 0')
        self.bandwidth = float(bandwidth)
        self.model_assisted = bool(model_assisted)
        self.g = float(g)
        self.a_matrix = np.zeros((4, 4))
        self.a_matrix[0, 1] = self.a_matrix[1, 2] = self.a_matrix[2, 3] = 1.0
        if self.model_assisted:
            self.a_matrix[2, :3] = (a1, a2, a3)
        self.b_vector = np.array([0.0, 0.0, self.g, 0.0])
        self._cache = {}
        self.reset(0.0)

    def _matrices(self, dt):
        key = float(dt)
        matrices = self._cache.get(key)
        if matrices is None:
            phi, gamma = zoh(self.a_matrix, self.b_vector, key)
            gain = current_observer_gain(phi, math.exp(-self.bandwidth * key))
            matrices = (phi, gamma, gain)
            self._cache[key] = matrices
        return matrices

    def reset(self, position):
        """Start from rest at ``position`` with no disturbance."""
        self._z = np.array([float(position), 0.0, 0.0, 0.0])
        self._fresh = True

    def update(self, y_measured, u_applied_previous, dt):
        """Predict over ``dt`` with the held command (not after a reset), then correct."""
        phi, gamma, gain = self._matrices(dt)
        self._z = observer_step(self._z, phi, gamma, gain, float(u_applied_previous),
                                float(y_measured), not self._fresh)
        self._fresh = False
        return self._z[:3].copy()

    @property
    def state(self):
        """Latest estimate of [x1, x2, x3], shape (3,)."""
        return self._z[:3].copy()

    @property
    def disturbance(self):
        """Latest estimate of the total disturbance z4, m/s^3 (divide by g for volts)."""
        return float(self._z[3])


#: The estimators of this module by ``estimator.type``, registered in the one registry
#: (:data:`.estimators.ESTIMATORS`) on import; ``core/__init__`` imports this module, so the
#: registry is complete whatever a caller imports first.
AUGMENTED_ESTIMATORS = {
    DisturbanceKalmanFilter.name: DisturbanceKalmanFilter,
    ExtendedStateObserver.name: ExtendedStateObserver,
}
ESTIMATORS.update(AUGMENTED_ESTIMATORS)
