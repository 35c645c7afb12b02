"""
State estimators: [position, velocity, acceleration] from sampled position only.

A raw double difference of a 12-bit, 10 ms position signal is useless (one ADC step of
0.11 mm is 1.1 m/s^2 of acceleration), so the law's x2 and x3 come from one of these. The
default is the Kalman filter on the third-order model, driven by the applied command: the
kinematic estimators' lag destabilises fast loops (reference notes §7.5); they stay
available for comparison.

Every estimator has the same call sequence: ``reset(position)`` before a run, then for each
sample ``update(y_k, u_{k-1}, dt)`` where ``u_{k-1}`` is the command applied (held) over the
interval that just ended and ``dt`` its length. The first update after a reset only
corrects (the reset state is taken as the prior at the first sample's time).

The three estimators here step through :func:`.kernels.estimator_update` (compiled): each
keeps its state in :attr:`kernel_state` and, per dt, its discretised matrices in a
parameter array (:meth:`kernel_parameters`), the layout the batch runner steps as rows. An
estimator without these (any other ``StateEstimator``) still works everywhere; the batch
runner then steps its runs in Python.
"""

import abc
import math

import numpy as np
import pneumatic_servo_control.core.kernels as kn
import scipy.linalg

#: Default noise figures of the rig's position channel (reference notes §4.2).
DEFAULT_SIGMA_Y = 0.05e-3
DEFAULT_LSB = 0.45 / 4096


class StateEstimator(abc.ABC):
    """Estimates x = [x1, x2, x3] (m, m/s, m/s^2) from position samples."""

    name = 'estimator'

    @abc.abstractmethod
    def reset(self, position):
        """Start from rest at ``position`` (m)."""

    @abc.abstractmethod
    def update(self, y_measured, u_applied_previous, dt):
        """Take the sample ``y_measured`` (m); return the state estimate, shape (3,)."""

    @property
    def state(self):
        """Latest estimate, shape (3,)."""
        return np.array(self._x)


class _CompiledEstimator(StateEstimator):
    """An estimator whose update is :func:`.kernels.estimator_update` on its arrays."""

    def _init_kernel(self):
        self.kernel_state = np.zeros(kn.N_EST_STATE)
        self._cache = {}
        self._last = (None, None)
        self.reset(0.0)
        # Load (or compile) the kernel now, on copies: never on a first step in a timed loop.
        kn.estimator_update(self.kernel_parameters(0.01), self.kernel_state.copy(), 0.0, 0.0)

    @abc.abstractmethod
    def _pack(self, dt):
        """Return the parameter array (kernels.E_*) for step ``dt``."""

    def kernel_parameters(self, dt):
        """Return the parameter array of step ``dt`` (cached per dt; only ever read)."""
        key = float(dt)
        last_key, packed = self._last
        if key == last_key:
            return packed
        packed = self._cache.get(key)
        if packed is None:
            packed = self._cache[key] = self._pack(key)
        self._last = (key, packed)
        return packed

    @property
    def _x(self):
        return self.kernel_state[kn.X_X:kn.X_X + 3].copy()

    def update(self, y_measured, u_applied_previous, dt):
        """Take the sample ``y_measured`` (m); return the state estimate, shape (3,)."""
        state = self.kernel_state
        kn.estimator_update(self.kernel_parameters(dt), state, float(y_measured),
                            float(u_applied_previous))
        return state[kn.X_X:kn.X_X + 3].copy()


class _KalmanBase(_CompiledEstimator):
    """Linear Kalman filter x_k = F x_{k-1} + G u_{k-1} + w, y_k = x1_k + v."""

    def __init__(self, jerk_noise, sigma_y, lsb, initial_std):
        for key, value in {'jerk_noise': jerk_noise, 'sigma_y': sigma_y, 'lsb': lsb}.items():
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{key} = {value!r} must be finite and >= 0')
        if not jerk_noise > 0.0:
            raise ValueError(f'jerk_noise = {jerk_noise!r} m^2/s^5 must be > 0')
        # Electrical noise plus uniform quantisation error (variance lsb^2 / 12).
        self.measurement_variance = sigma_y ** 2 + lsb ** 2 / 12.0
        if not self.measurement_variance > 0.0:
            raise ValueError('sigma_y and lsb cannot both be 0 (no measurement noise)')
        if len(initial_std) != 3 or not all(math.isfinite(v) and v > 0.0 for v in initial_std):
            raise ValueError(f'initial_std = {initial_std!r} must be 3 finite numbers > 0')
        self.jerk_noise = float(jerk_noise)
        self.sigma_y = float(sigma_y)
        self.lsb = float(lsb)
        self.initial_std = tuple(float(v) for v in initial_std)
        self._matrix_cache = {}
        self._init_kernel()

    @abc.abstractmethod
    def _discretise(self, dt):
        """Return (F, G, Qd) for step ``dt``."""

    def _matrices(self, dt):
        """Return (F, G, Qd) for step ``dt``, cached per dt."""
        key = float(dt)
        matrices = self._matrix_cache.get(key)
        if matrices is None:
            matrices = self._matrix_cache[key] = self._discretise(key)
        return matrices

    def _pack(self, dt):
        f, g, qd = self._matrices(dt)
        ep = np.zeros(kn.N_EST_PARAMS)
        ep[kn.E_KIND], ep[kn.E_R], ep[kn.E_DT] = kn.KALMAN, self.measurement_variance, dt
        ep[kn.E_F:kn.E_F + 9] = np.asarray(f).ravel()
        ep[kn.E_G:kn.E_G + 3] = g
        ep[kn.E_Q:kn.E_Q + 9] = np.asarray(qd).ravel()
        return ep

    @property
    def _p(self):
        return self.kernel_state[kn.X_P:kn.X_P + 9].reshape(3, 3).copy()

    def reset(self, position):
        """Start from rest at ``position`` with covariance diag(initial_std)^2."""
        kn.estimator_reset(self.kernel_state, float(position))
        self.kernel_state[kn.X_P:kn.X_P + 9] = np.diag(np.square(self.initial_std)).ravel()

    def update(self, y_measured, u_applied_previous, dt):
        """
        Predict over ``dt`` with the held command, then correct with ``y_measured``.

        ``x = F x + G u``, ``P = F P F^T + Qd``; gain ``K = P[:, 0] / (P[0, 0] + R)``,
        ``x += K (y - x1)``; Joseph form ``P = (I - K H) P (I - K H)^T + R K K^T``, which keeps
        P symmetric and positive with SI-scaled (badly conditioned) P.
        """
        return super().update(y_measured, u_applied_previous, dt)


# (model, jerk noise, dt) -> (F, G, Qd); the arrays are only ever read.
_MODEL_DISCRETISATIONS = {}


class ModelKalmanFilter(_KalmanBase):
    """
    Kalman filter on the third-order model of eq. 2, driven by the applied command.

    Continuous model ``x' = A x + B u + [0, 0, 1]^T w`` with
    ``A = [[0, 1, 0], [0, 0, 1], [a1, a2, a3]]``, ``B = [0, 0, g]^T`` and white jerk noise
    ``w`` of intensity ``jerk_noise``; F and G by exact ZOH, Qd by Van Loan's method; the
    measurement variance is ``sigma_y^2 + lsb^2/12``. Discretisations are cached per dt.
    ``jerk_noise`` trades noise against robustness to model error: a larger one follows a
    plant that differs from the model (another payload) at the price of noisier estimates
    (figures in ``docs/presets.md``).

    Args:
        a1, a2, a3: 1/s^3, 1/s^2, 1/s. g: m s^-3 V^-1 (nominal model).
        jerk_noise: process noise intensity, m^2/s^5.
        sigma_y: position noise standard deviation, m.
        lsb: ADC step, m.
        initial_std: prior standard deviations at reset (m, m/s, m/s^2).

    """

    name = 'model_kf'

    def __init__(self, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0, jerk_noise=100.0,
                 sigma_y=DEFAULT_SIGMA_Y, lsb=DEFAULT_LSB, initial_std=(0.01, 0.01, 0.1)):
        for key, value in {'a1': a1, 'a2': a2, 'a3': a3, 'g': g}.items():
            if not math.isfinite(value):
                raise ValueError(f'{key} = {value!r} must be finite')
        self.a_matrix = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0],
                                  [float(a1), float(a2), float(a3)]])
        self.b_vector = np.array([0.0, 0.0, float(g)])
        super().__init__(jerk_noise, sigma_y, lsb, initial_std)

    def _discretise(self, dt):
        # Shared by every filter with the same model (a study builds hundreds of them).
        key = (tuple(self.a_matrix.ravel()), tuple(self.b_vector), self.jerk_noise, dt)
        cached = _MODEL_DISCRETISATIONS.get(key)
        if cached is None:
            cached = self._discretise_exactly(dt)
            _MODEL_DISCRETISATIONS[key] = cached
        return cached

    def _discretise_exactly(self, dt):
        a = self.a_matrix
        augmented = np.zeros((4, 4))
        augmented[:3, :3] = a
        augmented[:3, 3] = self.b_vector
        phi = scipy.linalg.expm(augmented * dt)
        f, g = phi[:3, :3], phi[:3, 3]
        return f, g, _van_loan(a, self.jerk_noise, dt)


class KinematicKalmanFilter(_KalmanBase):
    """
    Kalman filter on a white-jerk kinematic chain; ignores the command.

    ``F = [[1, T, T^2/2], [0, 1, T], [0, 0, 1]]`` and
    ``Qd = q [[T^5/20, T^4/8, T^3/6], [T^4/8, T^3/3, T^2/2], [T^3/6, T^2/2, T]]``.
    Model-free, but its lag is what destabilised 50 rad/s loops in the exploratory runs
    (DESIGN.md §5); its bandwidth is about (q / R)^(1/6).

    Args:
        jerk_noise: q, m^2/s^5. sigma_y, lsb: m. initial_std: (m, m/s, m/s^2).

    """

    name = 'kinematic_kf'

    def __init__(self, jerk_noise=1.0, sigma_y=DEFAULT_SIGMA_Y, lsb=DEFAULT_LSB,
                 initial_std=(0.01, 0.01, 0.1)):
        super().__init__(jerk_noise, sigma_y, lsb, initial_std)

    def _discretise(self, dt):
        t = dt
        f = np.array([[1.0, t, t * t / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]])
        qd = self.jerk_noise * np.array([
            [t ** 5 / 20.0, t ** 4 / 8.0, t ** 3 / 6.0],
            [t ** 4 / 8.0, t ** 3 / 3.0, t ** 2 / 2.0],
            [t ** 3 / 6.0, t ** 2 / 2.0, t],
        ])
        return f, np.zeros(3), qd


class HighGainObserver(_CompiledEstimator):
    """
    Linear high-gain observer with binomial gains, discretised exactly.

    ``x_hat' = A0 x_hat + L (y - x_hat1)``, A0 the triple integrator,
    ``L = [3/eps, 3/eps^2, 1/eps^3]`` (triple pole at -1/eps). Since 1/eps is comparable to
    the sampling rate, the observer is discretised exactly (matrix exponential) rather than
    by Euler. ``hold`` says what y does between samples:

    - ``'foh'`` (default): y moves linearly from y_{k-1} to y_k. Exact for a ramp, so the
      estimate has no bias from the hold.
    - ``'zoh'``: y_{k-1} is held over the interval (the textbook ZOH form). It lags by half
      a sample: about v dt / 2 of position error, 1.3 mm at the sine's 0.26 m/s.

    Args:
        epsilon: observer time constant, s (default 0.04 s, poles at -25 rad/s).
        hold: ``'foh'`` or ``'zoh'``.

    """

    name = 'hgo'
    HOLDS = ('foh', 'zoh')

    def __init__(self, epsilon=0.04, hold='foh'):
        if not (math.isfinite(epsilon) and epsilon > 0.0):
            raise ValueError(f'epsilon = {epsilon!r} s must be finite and > 0')
        if hold not in self.HOLDS:
            raise ValueError(f'hold = {hold!r} must be one of ' + ', '.join(map(repr, self.HOLDS)))
        self.epsilon = float(epsilon)
        self.hold = hold
        e = self.epsilon
        self.gain = np.array([3.0 / e, 3.0 / e ** 2, 1.0 / e ** 3])
        self.closed_matrix = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
        self.closed_matrix[:, 0] -= self.gain
        self._init_kernel()

    def _pack(self, dt):
        # Augmented state [x_hat, y, y'] with y' constant over the interval.
        augmented = np.zeros((5, 5))
        augmented[:3, :3] = self.closed_matrix
        augmented[:3, 3] = self.gain
        augmented[3, 4] = 1.0
        phi = scipy.linalg.expm(augmented * dt)
        ep = np.zeros(kn.N_EST_PARAMS)
        ep[kn.E_KIND], ep[kn.E_FOH], ep[kn.E_DT] = kn.HGO, self.hold == 'foh', dt
        ep[kn.E_F:kn.E_F + 9] = phi[:3, :3].ravel()
        ep[kn.E_G:kn.E_G + 3] = phi[:3, 3]  # h0, the weight of y_{k-1}
        ep[kn.E_Q:kn.E_Q + 3] = phi[:3, 4].copy() / dt  # h1, of the slope y_k - y_{k-1}
        return ep

    def reset(self, position):
        """Start from rest at ``position``."""
        kn.estimator_reset(self.kernel_state, float(position))

    def update(self, y_measured, u_applied_previous, dt):
        """
        Propagate over ``dt`` to the sample ``y_measured``; the command is not used.

        ``x = F x + h0 y_{k-1} + h1 (y_k - y_{k-1})`` (the slope term 0 with ``'zoh'``); the
        first sample after a reset sets ``x = (y, 0, 0)``.
        """
        return super().update(y_measured, u_applied_previous, dt)


def _van_loan(a, intensity, dt):
    """Discrete process-noise covariance of x' = A x + [0, 0, 1]^T w, E[w w] = intensity."""
    n = a.shape[0]
    gqg = np.zeros((n, n))
    gqg[n - 1, n - 1] = intensity
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -a
    block[:n, n:] = gqg
    block[n:, n:] = a.T
    phi = scipy.linalg.expm(block * dt)
    f = phi[n:, n:].T
    qd = f @ phi[:n, n:]
    return 0.5 * (qd + qd.T)


#: Estimator classes by ``estimator.type`` (the schema's ESTIMATOR_TYPES; a test checks).
#: :mod:`.estimators_augmented` adds 'model_kf_disturbance' and 'eso' (core/__init__ imports it).
ESTIMATORS = {
    ModelKalmanFilter.name: ModelKalmanFilter,
    KinematicKalmanFilter.name: KinematicKalmanFilter,
    HighGainObserver.name: HighGainObserver,
}


def make_estimator(name, **options):
    """
    Build an estimator by name (a key of :data:`ESTIMATORS`).

    Raises:
        ValueError: for an unknown name, naming it and the valid names.

    """
    try:
        cls = ESTIMATORS[name]
    except (KeyError, TypeError):
        raise ValueError(f'unknown estimator {name!r}; valid names: '
                         + ', '.join(repr(n) for n in sorted(ESTIMATORS))) from None
    return cls(**options)
