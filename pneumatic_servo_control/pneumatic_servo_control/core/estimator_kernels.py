"""
The estimators' compiled step: one implementation for every front end (see :mod:`.kernels`).

Each estimator of :mod:`.estimators` and :mod:`.estimators_augmented` keeps its state in a
flat float64 array ``es`` (x, P, previous y, fresh flag) and, per dt, its discretised
matrices in another, ``ep`` (kind, hold, R, dt, state dimension n, then F, G and Qd, or
the observer's matrices); :func:`estimator_update` steps them. The per-sample equations
are the functions :func:`kalman_predict`, :func:`kalman_correct` and
:func:`observer_step`, for any state dimension (3: ``model_kf``, ``kinematic_kf``; 4:
``model_kf_disturbance``, ``eso``), compiled like the laws; without numba they run as
Python with numpy, with the same numbers (the products are ``@`` on float64 arrays, which
numpy and numba both hand to OpenBLAS). This module calls only its own functions, so
numba's cache of it cannot go stale; :mod:`.kernels` composes it and guards its own cache
against an edit here (:mod:`.kernel_cache`).
"""

import numpy as np

try:
    from numba import njit
    COMPILED = True
except ImportError:  # the same functions, run by the interpreter
    COMPILED = False

    def njit(*args, **kwargs):
        """Return the function itself (numba is not installed)."""
        if args and callable(args[0]):
            return args[0]
        return lambda function: function

#: Estimator kinds: a Kalman filter of any n (model_kf, kinematic_kf, model_kf_disturbance),
#: the high-gain observer (n = 3), the current-form extended-state observer (eso, n = 4).
KALMAN, HGO, ESO = 0, 1, 2
#: The largest state dimension a layout holds.
N_MAX = 4
# Estimator parameters ep: F (n x n), G (n), Qd (n x n; the HGO's h1 and the ESO's gain L
# in its first n entries), each in a slot of the largest size.
E_KIND, E_FOH, E_R, E_DT, E_N = 0, 1, 2, 3, 4
E_F = 5
E_G = E_F + N_MAX * N_MAX
E_Q = E_G + N_MAX
N_EST_PARAMS = E_Q + N_MAX * N_MAX
# Estimator state es: x (n), P (n x n), the previous sample, the fresh flag.
X_X, X_P = 0, N_MAX
X_YPREV = X_P + N_MAX * N_MAX
X_FRESH = X_YPREV + 1
N_EST_STATE = X_FRESH + 1


@njit(cache=True)
def kalman_predict(x, p, f, g, qd, u):
    """Kalman time update over one step: return (F x + G u, F P F^T + Qd)."""
    return f @ x + g * u, f @ p @ f.T + qd


@njit(cache=True)
def kalman_correct(x, p, y, r):
    """
    Kalman measurement update for y = x[0] + v, E[v^2] = r: return (x+, P+).

    Gain ``K = P[:, 0] / (P[0, 0] + R)``, ``x+ = x + K (y - x1)``; Joseph form
    ``P+ = (I - K H) P (I - K H)^T + R K K^T``, which keeps P symmetric and positive
    although its SI-scaled entries span twenty decades.
    """
    k = p[:, 0] / (p[0, 0] + r)
    x_new = x + k * (y - x[0])
    i_kh = np.eye(x.shape[0])
    i_kh[:, 0] -= k
    p_new = i_kh @ p @ i_kh.T + r * np.outer(k, k)
    return x_new, p_new


@njit(cache=True)
def observer_step(z, phi, gamma, gain, u, y, predict):
    """Current-form observer step: predict with (phi, gamma) if ``predict``, then correct."""
    if predict:
        z = phi @ z + gamma * u
    return z + gain * (y - z[0])


@njit(cache=True)
def estimator_reset(es, position):
    """Start from rest at ``position``, no disturbance (the caller sets a Kalman P)."""
    es[X_X] = position
    for i in range(1, N_MAX):
        es[X_X + i] = 0.0
    es[X_YPREV] = position
    es[X_FRESH] = 1.0


@njit(cache=True)
def estimator_update(ep, es, y, u_previous):
    """
    Take the sample ``y`` (m) after ``u_previous`` (V) was held over ep's dt; update ``es``.

    Kalman (``estimators._KalmanBase``, ``estimators_augmented.DisturbanceKalmanFilter``):
    :func:`kalman_predict` with F, G, Qd (not on the first sample after a reset), then
    :func:`kalman_correct`. High-gain observer (``estimators.HighGainObserver``): the exact
    discretisation F, h0, h1 with a first- or zero-order hold of y. Extended-state observer
    (``estimators_augmented.ExtendedStateObserver``): :func:`observer_step`.
    """
    n = int(ep[E_N])
    x = es[X_X:X_X + n].copy()
    f = ep[E_F:E_F + n * n].copy().reshape((n, n))
    kind = int(ep[E_KIND])
    fresh = es[X_FRESH] > 0.5
    es[X_FRESH] = 0.0
    if kind == HGO:
        if fresh:
            x[0], x[1], x[2] = y, 0.0, 0.0
        else:
            y_previous = es[X_YPREV]
            slope = (y - y_previous) if ep[E_FOH] > 0.5 else 0.0
            x = f @ x + ep[E_G:E_G + n] * y_previous + ep[E_Q:E_Q + n] * slope
        es[X_YPREV] = y
    elif kind == ESO:
        x = observer_step(x, f, ep[E_G:E_G + n].copy(), ep[E_Q:E_Q + n].copy(), u_previous,
                          y, not fresh)
    else:
        p = es[X_P:X_P + n * n].copy().reshape((n, n))
        if not fresh:
            x, p = kalman_predict(x, p, f, ep[E_G:E_G + n].copy(),
                                  ep[E_Q:E_Q + n * n].copy().reshape((n, n)), u_previous)
        x, p = kalman_correct(x, p, y, ep[E_R])
        es[X_P:X_P + n * n] = p.reshape(n * n)
    es[X_X:X_X + n] = x


def warm_up():
    """Compile every estimator kernel (or load it from numba's cache) for its types."""
    ep, es = np.zeros(N_EST_PARAMS), np.zeros(N_EST_STATE)
    for kind, n in ((KALMAN, 3), (HGO, 3), (KALMAN, 4), (ESO, 4)):
        ep[E_KIND], ep[E_N] = kind, n
        estimator_reset(es, 0.0)
        estimator_update(ep, es, 0.0, 0.0)
        estimator_update(ep, es, 0.0, 0.0)
