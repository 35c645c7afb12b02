"""
Identify the paper's third-order linear model (eq. 2) from sampled input-output data.

Model (paper eq. 2)::

    x1' = x2,  x2' = x3,  x3' = a1 x1 + a2 x2 + a3 x3 + g u,   y = x1,   g = 1/b

with u in V from the valve centre and y in m. The input is held between samples (ZOH),
as the DAC does.

Method, in two stages:

1. Least squares on the ZOH-discretised model (ARX), with a1 = 0 (a cylinder has no
   position stiffness): the sampled model then has a pole at z = 1, so the position
   differences obey a second-order ARX model,
   ``dy_k + al1 dy_k-1 + al2 dy_k-2 = be1 u_k-1 + be2 u_k-2 + be3 u_k-3``; its poles map to
   continuous poles by ``s = ln(z) / T`` and the DC gain fixes g. This is the start of
   stage 2 (also with ``fit_a1=True``, starting from a1 = 0).
2. Output error with ``scipy.optimize.least_squares`` on a multiple-shooting criterion:
   the record is cut into windows (1 s by default), each simulated with the recorded
   input from its own initial state, and the position errors of all windows are
   minimised over (a2, a3, g) (and a1). For given coefficients the best initial states
   are a linear least-squares problem and are eliminated (variable projection), so only
   the 3 (4) coefficients are searched. Windows keep the integrator's drift from
   dominating the fit: the rig's dead band and stiction, which no linear model has, make
   one long free run drift away (reported as ``free_run_fit_percent``).

Fit figures (percent, 100 = perfect, the NRMSE form of Ljung's System Identification
Toolbox): ``fit_percent = 100 (1 - ||y - y_sim|| / ||y - mean_w(y)||)`` over all windows,
``mean_w`` being each window's mean; ``free_run_fit_percent`` is the same for one
simulation over the whole record (from the first window's fitted state) against
``y - mean(y)``.

Works on any uniformly sampled record (simulator or rig): ``identify_linear_model(t, u,
y)``. :func:`run_identification_experiment` produces such a record from any
:class:`base.Plant` in closed loop (a P controller tracking a slow multisine about
mid-stroke plus a random binary dither on the command, so that the carriage keeps moving
and the input is rich) - the open-loop plant is an integrator and would run into a stop.
"""

import dataclasses
import math

import numpy as np
import scipy.linalg
import scipy.optimize


@dataclasses.dataclass(frozen=True)
class IdentifiedModel:
    """
    Third-order model of paper eq. 2 identified from data.

    Attributes:
        a1: 1/s^3. a2: 1/s^2. a3: 1/s. g: input gain 1/b, m s^-3 V^-1. b: 1/g, V s^3/m.
        fit_percent: multiple-shooting position fit (module docstring), %.
        free_run_fit_percent: single free-run position fit over the record, %.
        rmse: root-mean-square window position error, m.
        dt: sampling period of the data, s.
        n_samples: number of samples used.
        window: window length of the output-error criterion, s.
        delay_samples: input delay assumed, samples.
        arx: ``(a1, a2, a3, g)`` of the least-squares start, for comparison.

    """

    a1: float
    a2: float
    a3: float
    g: float
    b: float
    fit_percent: float
    free_run_fit_percent: float
    rmse: float
    dt: float
    n_samples: int
    window: float
    delay_samples: int
    arx: tuple

    @property
    def natural_frequency(self):
        """sqrt(-a2), rad/s (NaN if a2 >= 0)."""
        return math.sqrt(-self.a2) if self.a2 < 0.0 else math.nan

    @property
    def damping_ratio(self):
        """-a3 / (2 sqrt(-a2)) (NaN if a2 >= 0)."""
        return -self.a3 / (2.0 * self.natural_frequency) if self.a2 < 0.0 else math.nan

    @property
    def velocity_gain(self):
        """Steady velocity per volt g / (-a2), m/s per V (meaningful for a1 = 0)."""
        return self.g / -self.a2 if self.a2 != 0.0 else math.nan

    def simulate(self, u, x0=(0.0, 0.0, 0.0)):
        """Positions (m) of the model driven by samples ``u`` from state ``x0`` (ZOH)."""
        ad, bd = discretise(self.a1, self.a2, self.a3, self.g, self.dt)
        return _simulate(ad, bd, np.asarray(x0, dtype=float)[None, :],
                         np.asarray(u, dtype=float)[None, :])[0]


def discretise(a1, a2, a3, g, dt):
    """Exact ZOH discretisation ``x_k+1 = Ad x_k + Bd u_k`` of eq. 2 (matrix exponential)."""
    m = np.zeros((4, 4))
    m[0, 1] = 1.0
    m[1, 2] = 1.0
    m[2, :3] = (a1, a2, a3)
    m[2, 3] = g
    e = scipy.linalg.expm(m * dt)
    return e[:3, :3], e[:3, 3]


def _simulate(ad, bd, x0, u):
    """Simulate windows in parallel: x0 (W, 3), u (W, K) -> positions (W, K)."""
    x = x0.copy()
    out = np.empty(u.shape)
    for k in range(u.shape[1]):
        out[:, k] = x[:, 0]
        x = x @ ad.T + u[:, k:k + 1] * bd[None, :]
    return out


def _check_record(t, u, y):
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (t.ndim == u.ndim == y.ndim == 1) or not (t.size == u.size == y.size):
        raise ValueError(f't, u and y must be 1-D of equal length, got shapes {t.shape}, '
                         f'{u.shape}, {y.shape}')
    if t.size < 100:
        raise ValueError(f'need at least 100 samples, got {t.size}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError('t, u and y must be finite')
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not dt > 0.0 or np.max(np.abs(steps - dt)) > 0.05 * dt:
        raise ValueError(f'samples must be uniformly spaced (within 5 %); median step {dt!r} s, '
                         f'worst deviation {np.max(np.abs(steps - dt))!r} s')
    return t, u, y, dt


def _delayed(u, delay):
    if delay == 0:
        return u
    return np.concatenate([np.full(delay, u[0]), u[:-delay]])


def _arx_start(u, y, dt, delay):
    """
    Least-squares ARX estimate (a1 = 0) as continuous (0, a2, a3, g), or None.

    The ZOH model of eq. 2 with a1 = 0 has a pole at z = 1, so the differences dy obey a
    second-order ARX model with three input terms; its two poles give ``s = ln(z) / dt``
    and its DC gain the steady velocity per volt ``g / -a2``.
    """
    u = _delayed(u, delay)[1:]
    z = np.diff(y)
    phi = np.column_stack([-z[2:-1], -z[1:-2], u[2:-1], u[1:-2], u[:-3]])
    theta, *_ = np.linalg.lstsq(phi, z[3:], rcond=None)
    alpha = np.array([1.0, theta[0], theta[1]])
    poles = np.roots(alpha)
    if np.any((np.abs(poles.imag) < 1e-12) & (poles.real <= 0.0)):
        return None  # a real pole on the negative axis has no continuous counterpart
    s = np.log(poles.astype(complex)) / dt
    c = np.real(np.poly(s))  # s^2 + c1 s + c2 = s^2 - a3 s - a2
    a3, a2 = -c[1], -c[2]
    velocity_gain = float(np.sum(theta[2:]) / np.sum(alpha)) / dt
    return 0.0, float(a2), float(a3), float(-a2 * velocity_gain)


def _window_errors(ad, bd, y_w, u_w):
    """
    Window errors with each window's initial state fitted by least squares.

    For fixed (Ad, Bd) the windows' positions are linear in their initial states,
    ``y_w = O x0_w + T u_w`` (O: observability matrix), so the best x0_w is a linear
    least-squares solution and is eliminated (variable projection, Golub & Pereyra, SIAM
    J. Numer. Anal. 10(2), 1973). Returns ``(errors (W, K), x0 (W, 3))``.
    """
    forced = _simulate(ad, bd, np.zeros((y_w.shape[0], 3)), u_w)
    k = y_w.shape[1]
    obs = np.empty((k, 3))
    row = np.array([1.0, 0.0, 0.0])
    for i in range(k):
        obs[i] = row
        row = row @ ad
    rest = (y_w - forced).T
    x0, *_ = np.linalg.lstsq(obs, rest, rcond=None)
    return (rest - obs @ x0).T, x0.T


def _nrmse_fit(error, reference_deviation):
    norm = np.linalg.norm(reference_deviation)
    return 100.0 * (1.0 - np.linalg.norm(error) / norm) if norm > 0.0 else math.nan


def identify_linear_model(t, u, y, fit_a1=False, window=1.0, delay_samples=0, initial=None):
    """
    Fit a1, a2, a3, g (= 1/b) of paper eq. 2 to a record; see the module docstring.

    Args:
        t: sample times, s (uniform). u: command, V from centre, held from t_k to t_k+1.
        y: measured position, m.
        fit_a1: estimate a1 too (default: a1 = 0, no position stiffness).
        window: output-error window length, s.
        delay_samples: extra input delay in samples (1 for a rig with an IO delay).
        initial: optional ``(a1, a2, a3, g)`` start instead of the ARX estimate.

    Returns:
        IdentifiedModel: the estimate with its fit figures.

    Raises:
        ValueError: for malformed data, or if no stable, positive-gain model is found.

    """
    t, u, y, dt = _check_record(t, u, y)
    delay = int(delay_samples)
    if delay < 0:
        raise ValueError(f'delay_samples must be >= 0, got {delay_samples!r}')
    arx = _arx_start(u, y, dt, delay)
    if initial is not None:
        start = tuple(float(v) for v in initial)
    elif arx is not None and arx[1] < 0.0 and arx[2] < 0.0 and arx[3] and arx[3] > 0.0:
        start = arx
    else:
        # ARX failed to give a physical model (noisy or short data): start from physics.
        start = (0.0, -1000.0, -30.0, 1000.0)
    u_applied = _delayed(u, delay)
    per_window = max(10, int(round(window / dt)))
    n_windows = (y.size - 1) // per_window
    if n_windows < 1:
        raise ValueError(f'record of {y.size} samples is shorter than one {window} s window')
    starts = np.arange(n_windows) * per_window
    idx = starts[:, None] + np.arange(per_window)[None, :]
    y_w = y[idx]
    u_w = u_applied[idx]

    def unpack(p):
        a1 = p[3] if fit_a1 else 0.0
        return a1, p[0], p[1], math.exp(p[2])

    def residual(p):
        ad, bd = discretise(*unpack(p), dt)
        return _window_errors(ad, bd, y_w, u_w)[0].ravel()

    p0 = [start[1], start[2], math.log(max(start[3], 1e-6))]
    if fit_a1:
        p0.append(start[0])
    scale = np.abs(p0) + 1.0
    result = scipy.optimize.least_squares(residual, p0, x_scale=scale, method='trf',
                                          xtol=1e-10, ftol=1e-12, max_nfev=400)
    a1, a2, a3, g = unpack(result.x)
    ad, bd = discretise(a1, a2, a3, g, dt)
    error, x0 = _window_errors(ad, bd, y_w, u_w)
    free = _simulate(ad, bd, x0[:1], u_applied[None, :])[0]
    return IdentifiedModel(
        a1=float(a1), a2=float(a2), a3=float(a3), g=float(g), b=float(1.0 / g),
        fit_percent=float(_nrmse_fit(error, y_w - y_w.mean(axis=1, keepdims=True))),
        free_run_fit_percent=float(_nrmse_fit(free - y, y - np.mean(y))),
        rmse=float(np.sqrt(np.mean(error ** 2))), dt=dt, n_samples=int(y.size),
        window=float(per_window * dt), delay_samples=delay,
        arx=tuple(float(v) for v in arx) if arx is not None else (math.nan,) * 4)


@dataclasses.dataclass(frozen=True)
class ExperimentRecord:
    """
    Closed-loop identification record; arrays of shape (K,).

    Attributes:
        t: sample times, s. u: applied command, V from centre. y: measured position, m.
        reference: position set point, m. true_position: the plant's true position, m.

    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    reference: np.ndarray
    true_position: np.ndarray


def run_identification_experiment(plant, duration=30.0, dt=0.01, gain=10.0, centre=0.225,
                                  amplitude=0.1, dither=0.3, dither_hold=3, seed=0,
                                  u_limit=5.0):
    """
    Excite ``plant`` in closed loop and record (t, u, y) for identification.

    The loop is ``u_k = sat(gain (r_k - y_k) + d_k)``: a P controller (V/m) on the measured
    position tracking ``r = centre + amplitude/3 (sin(2 pi 0.13 t) + sin(2 pi 0.31 t +
    1) + sin(2 pi 0.71 t + 2))`` plus a random binary dither ``d = +-dither`` V held for
    ``dither_hold`` samples. The dither is larger than the former valve's dead band (0.1 V)
    so the flow responds to it, and its spectrum reaches the pneumatic resonance; the
    reference keeps the carriage away from the stops. It is not larger than the catalogue
    valve's (0.35 / 0.6 V), on which this experiment finds no usable model
    (docs/simulator.md).

    Args:
        plant: any :class:`base.Plant` (reset here to ``centre``).
        duration: s. dt: sample period, s. gain: V/m. centre, amplitude: m.
        dither: V. dither_hold: samples. seed: seed of the dither sequence.
        u_limit: command saturation, V.

    Returns:
        ExperimentRecord: the record, one entry per sample.

    """
    n = int(round(duration / dt))
    rng = np.random.default_rng(seed)
    levels = rng.choice([-dither, dither], size=n // dither_hold + 1)
    d = np.repeat(levels, dither_hold)[:n]
    t = np.arange(n) * dt
    r = centre + amplitude / 3.0 * (np.sin(2 * np.pi * 0.13 * t)
                                    + np.sin(2 * np.pi * 0.31 * t + 1.0)
                                    + np.sin(2 * np.pi * 0.71 * t + 2.0))
    plant.reset(centre)
    u = np.empty(n)
    y = np.empty(n)
    y_true = np.empty(n)
    for k in range(n):
        y[k] = plant.measure()
        y_true[k] = plant.true_sample().position
        u[k] = min(max(gain * (r[k] - y[k]) + d[k], -u_limit), u_limit)
        plant.step(u[k], dt)
    return ExperimentRecord(t=t, u=u, y=y, reference=r, true_position=y_true)
