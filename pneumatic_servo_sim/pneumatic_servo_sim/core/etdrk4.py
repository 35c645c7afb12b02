"""
Integration of the rig model: the fourth-order exponential Runge-Kutta scheme ETDRK4.

Within each ``advance(state, packed, u, dt)`` the command is held (zero-order hold, as the
DAC does) and ``ceil(dt / max_substep)`` fixed steps (default 0.2 ms, 50 per 10 ms sample)
of ETDRK4 (Cox & Matthews, J. Comput. Phys. 176:430-455, 2002) are taken. Its linear part,
frozen over each substep and solved exactly, is diagonal and holds the two stiff terms of
this model (:func:`dynamics.stiff_rates`):

- the LuGre bristle rate ``sigma_0 |v| / g(v)`` (up to ~1e5 1/s while sliding), and
- each chamber's own-pressure flow slope ``-(n / V) R T d m'/d p`` (up to ~2e4 1/s in the
  laminar segment near r = 1 in the smallest dead volume).

A component whose frozen rate times the substep is below :data:`ETD_THRESHOLD` is left to
the explicit part, which saves the phi functions in the common slow case. For every other
state the scheme is the classical RK4, whose stability bound 2.8 / h covers the remaining
fast modes (spool loop <= 750 rad/s, end-stop contact <= 820 rad/s, Karnopp stick band
1000 1/s) with margin at 0.2 ms. The phi functions are evaluated by their Taylor series
near zero to avoid cancellation (Kassam & Trefethen, SIAM J. Sci. Comput. 26(4), 2005).

Why this scheme and this step, and how the step was verified: docs/simulator.md.

The single plant (plant.py) and the batch (batch.py) call the same compiled
:func:`advance` on the same state layout, so a batch row is bit-identical to a single plant
with the same parameters, seed and commands.
"""

import math

from numba import njit
import numpy as np

from . import valve
from .dynamics import derivatives, stiff_rates
from .layout import (N_DYNAMIC, P_DAC, P_DELAY, P_HMAX, P_TAU, P_UOFF, S_ACC, S_PA, S_PB,
                     S_SET_POINT, S_T, S_U_HELD, S_U_HELD2, S_V, S_Z)

#: Components whose frozen decay rate times the substep is below this are integrated by the
#: plain RK4 part (well inside its stability bound of 2.8); above it exponentially.
ETD_THRESHOLD = 0.05

# 1/k! for k = 0..13, for the Taylor branch of the phi functions.
_INV_FACTORIAL = np.array([1.0 / math.factorial(k) for k in range(14)])


@njit(cache=True)
def _phi123(x):
    """
    phi_1, phi_2, phi_3 of ETDRK4: phi_k(x) = sum_j x^j / (j + k)!.

    Closed forms for |x| >= 0.1; below that they cancel badly, and ten Taylor terms
    (Horner) are exact to rounding (0.1^10 / 11! < 1e-17).
    """
    if abs(x) >= 0.1:
        e = math.exp(x)
        return ((e - 1.0) / x, (e - 1.0 - x) / (x * x),
                (e - 1.0 - x - 0.5 * x * x) / (x * x * x))
    p1 = _INV_FACTORIAL[11]
    p2 = _INV_FACTORIAL[12]
    p3 = _INV_FACTORIAL[13]
    for j in range(9, -1, -1):
        p1 = p1 * x + _INV_FACTORIAL[j + 1]
        p2 = p2 * x + _INV_FACTORIAL[j + 2]
        p3 = p3 * x + _INV_FACTORIAL[j + 3]
    return p1, p2, p3


@njit(cache=True)
def _set_etd_weights(j, rate, h, e_full, e_half, q_half, w1, w23, w4):
    """ETDRK4 weights of component ``j`` whose linear part is ``-rate`` (rate >= 0)."""
    c = -rate * h
    half = 0.5 * c
    e_half[j] = math.exp(half)
    e_full[j] = e_half[j] * e_half[j]
    if abs(half) >= 0.1:
        q_half[j] = 0.5 * h * (e_half[j] - 1.0) / half
    else:
        q_half[j] = 0.5 * h * _phi123(half)[0]
    phi1, phi2, phi3 = _phi123(c)
    w1[j] = h * (phi1 - 3.0 * phi2 + 4.0 * phi3)
    w23[j] = 2.0 * h * (phi2 - 2.0 * phi3)
    w4[j] = h * (4.0 * phi3 - phi2)


@njit(cache=True)
def advance(state, prm, u, dt):
    """
    Integrate one plant over ``dt`` s with the command ``u`` (V from centre) held.

    Updates ``state`` (length :data:`N_STATE`) in place; see the module docstring. The
    I/O delay: ``io_delay_steps`` (``P_DELAY``, 0 or 1) whole samples plus ``io_delay``
    (``P_TAU``, 0 <= tau <= dt, s): over the first ``tau`` of the interval the command that
    was due before acts, then the due one (with 0 steps: the previous command, then ``u``;
    with 1 step: the one before the previous, then the previous). ``tau = 0`` takes exactly
    the path of a plant without a fractional delay; ``tau = dt`` the path of one more step.
    """
    if prm[P_DELAY] > 0.5:
        u_before = state[S_U_HELD2]
        u_due = state[S_U_HELD]
    else:
        u_before = state[S_U_HELD]
        u_due = u
    state[S_U_HELD2] = state[S_U_HELD]
    state[S_U_HELD] = u
    tau = min(prm[P_TAU], dt)
    if tau > 0.0:
        set_point = valve.spool_set_point(u_before, prm[P_UOFF], int(prm[P_DAC]))
        state[S_SET_POINT] = set_point
        _integrate(state, prm, set_point, tau)
    if dt - tau > 0.0:
        set_point = valve.spool_set_point(u_due, prm[P_UOFF], int(prm[P_DAC]))
        state[S_SET_POINT] = set_point
        _integrate(state, prm, set_point, dt - tau)
    k1 = np.empty(N_DYNAMIC)
    derivatives(state[:N_DYNAMIC], state[S_SET_POINT], prm, k1)
    state[S_ACC] = k1[S_V]
    state[S_T] += dt


@njit(cache=True)
def _integrate(state, prm, set_point, dt):
    """ETDRK4 over ``dt`` s in ``ceil(dt / max_substep)`` equal substeps, set point held."""
    n_sub = max(1, int(math.ceil(dt / prm[P_HMAX] - 1e-9)))
    h = dt / n_sub
    x = state[:N_DYNAMIC]
    k1 = np.empty(N_DYNAMIC)
    k2 = np.empty(N_DYNAMIC)
    k3 = np.empty(N_DYNAMIC)
    k4 = np.empty(N_DYNAMIC)
    xa = np.empty(N_DYNAMIC)
    xs = np.empty(N_DYNAMIC)
    # Per-component ETDRK4 weights; with no linear part they are the RK4 weights.
    rates = np.zeros(N_DYNAMIC)
    e_full = np.ones(N_DYNAMIC)
    e_half = np.ones(N_DYNAMIC)
    q_half = np.full(N_DYNAMIC, 0.5 * h)
    w1 = np.full(N_DYNAMIC, h / 6.0)
    w23 = np.full(N_DYNAMIC, h / 3.0)
    w4 = np.full(N_DYNAMIC, h / 6.0)
    for _ in range(n_sub):
        rates[S_Z], rates[S_PA], rates[S_PB] = stiff_rates(x, prm)
        for j in (S_Z, S_PA, S_PB):
            if rates[j] * h > ETD_THRESHOLD:
                _set_etd_weights(j, rates[j], h, e_full, e_half, q_half, w1, w23, w4)
            else:
                # Slow enough for the explicit part: plain RK4 for this component.
                rates[j] = 0.0
                e_full[j] = 1.0
                e_half[j] = 1.0
                q_half[j] = 0.5 * h
                w1[j] = h / 6.0
                w23[j] = h / 3.0
                w4[j] = h / 6.0

        derivatives(x, set_point, prm, k1)
        for j in range(N_DYNAMIC):
            k1[j] += rates[j] * x[j]
            xa[j] = e_half[j] * x[j] + q_half[j] * k1[j]
        derivatives(xa, set_point, prm, k2)
        for j in range(N_DYNAMIC):
            k2[j] += rates[j] * xa[j]
            xs[j] = e_half[j] * x[j] + q_half[j] * k2[j]
        derivatives(xs, set_point, prm, k3)
        for j in range(N_DYNAMIC):
            k3[j] += rates[j] * xs[j]
            xs[j] = e_half[j] * xa[j] + q_half[j] * (2.0 * k3[j] - k1[j])
        derivatives(xs, set_point, prm, k4)
        for j in range(N_DYNAMIC):
            k4[j] += rates[j] * xs[j]
            x[j] = (e_full[j] * x[j] + w1[j] * k1[j] + w23[j] * (k2[j] + k3[j])
                    + w4[j] * k4[j])
