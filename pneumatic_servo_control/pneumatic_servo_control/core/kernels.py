"""
The compiled inner step of every law and estimator: one implementation for every front end.

The Python objects (:mod:`.law`, :mod:`.absmc`, :mod:`.baselines`, :mod:`.estimators`) are
the public API, with the paper's equations in their docstrings; each keeps its numbers in
flat float64 arrays laid out here and calls these functions for its step. The batch runner
steps many rows of the same arrays with :func:`step_rows`, which calls the same functions,
so a batch row, the offline loop and the controller node compute the same numbers.

Bit for bit with plain Python: only IEEE +, -, *, / and comparisons, in the order of the
equations; ``min``/``max`` are :func:`_min`/:func:`_max` (Python's own NaN rule, written
out); powers other than squares are ``math.pow``, which numba lowers to the C library's
``pow``, the function CPython's ``**`` calls; the estimators' matrix products are ``@`` on
float64 arrays, which numpy and numba both hand to OpenBLAS. Compiled with numba
(``cache=True``, next to this file); without numba the same functions run as Python
(:data:`COMPILED` is then False), with the same results, slower.

Layouts (indices below): a law's parameters ``lp`` (one snapshot: kind, limits, nominal
model, options, structure, gains), its state ``ls`` (estimates, error integral, blend), a
step's output ``out``; an estimator's parameters ``ep`` (kind, hold, R, discretised
matrices for one dt) and its state ``es`` (x, P, previous y, fresh flag).
"""

import math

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

# Law kinds.
ABSMC, REN11, REN12, NGUYEN14, BONE16, BOUBAKIR21 = range(6)
# Law parameters lp.
L_KIND, L_UMIN, L_UMAX, L_G, L_THETA0, L_RHO0 = 0, 1, 2, 3, 4, 7
L_ENABLED, L_PROJECTION, L_BMIN, L_BMAX, L_FREEZE, L_LEAKAGE = 8, 9, 10, 11, 12, 13
L_OPTION_LEAKAGE, L_HAS_TMIN, L_TMIN, L_HAS_TMAX, L_TMAX = 14, 15, 16, 19, 20
L_PRESSURES, L_BLEND, L_STRUCT, L_GAIN = 23, 24, 25, 30
N_LAW_PARAMS = 40
# Law state ls: theta (3), rho, the error integral xi, the blend (offset, steps left, N).
S_THETA, S_RHO, S_XI, S_OFFSET, S_LEFT, S_N = 0, 3, 4, 5, 6, 7
N_LAW_STATE = 8
# Step output out.
O_U, O_UUNSAT, O_SAT, O_Z1, O_Z2, O_Z3, O_S = 0, 1, 2, 3, 4, 5, 6
O_A1, O_A1D, O_A2, O_A2D, O_TAU, O_BHAT, O_ADAPTED = 7, 8, 9, 10, 11, 14, 15
N_OUT = 16
# Step status (0: done).
OK, BAD_INPUT, BAD_DT, NO_PRESSURES, DIVERGED = range(5)
# Estimator kinds, parameters ep and state es.
KALMAN, HGO = 0, 1
E_KIND, E_FOH, E_R, E_DT, E_F, E_G, E_Q = 0, 1, 2, 3, 4, 13, 16
N_EST_PARAMS = 25
X_X, X_P, X_YPREV, X_FRESH = 0, 3, 12, 13
N_EST_STATE = 14
NAN = math.nan


@njit(cache=True)
def _max(a, b):
    """Python's ``max(a, b)``: ``a`` unless ``b > a`` (so a NaN ``a`` stays)."""
    return b if b > a else a


@njit(cache=True)
def _min(a, b):
    """Python's ``min(a, b)``: ``a`` unless ``b < a``."""
    return b if b < a else a


@njit(cache=True)
def _clip(lp, u):
    return _min(_max(u, lp[L_UMIN]), lp[L_UMAX])


@njit(cache=True)
def evaluate(lp, ls, x0, x1, x2, r0, r1, r2, r3, pa, pb, ev):
    """
    One law at one step for one snapshot ``lp``, no side effects; ``ev`` receives it.

    ``ev`` = (u_unsat, z1, z2, z3, s, alpha1, alpha1_dot, alpha2, alpha2_dot, aux), aux the
    regressor w of eqs. 16-17 (ABSMC) or the certainty-equivalence control abar ([11],
    [12]); NaN where a law has no such signal. Equations: the law classes' docstrings.
    """
    kind = int(lp[L_KIND])
    g = lp[L_GAIN:]
    t0, t1, t2, rho = ls[S_THETA], ls[S_THETA + 1], ls[S_THETA + 2], ls[S_RHO]
    for j in range(10):
        ev[j] = NAN
    if kind == ABSMC:  # eqs. 3-16
        c1, c2, c3, c4, k1, k2 = g[0], g[1], g[2], g[3], g[4], g[5]
        z1 = x0 - r0
        alpha1 = r1 - c1 * z1
        z2 = x1 - alpha1
        alpha1_dot = r2 - c1 * (x1 - r1)
        alpha2 = alpha1_dot - c2 * z2 - z1
        z3 = x2 - alpha2
        alpha2_dot = r3 - c1 * (x2 - r2) - c2 * (x2 - alpha1_dot) - (x1 - r1)
        s = k1 * z1 + k2 * z2 + z3
        sgn_s = 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)
        w = k1 * (x1 - r1) + k2 * (x2 - alpha1_dot) - alpha2_dot
        ev[0] = -rho * w - t0 * x0 - t1 * x1 - t2 * x2 - c3 * s - c4 * sgn_s
        ev[1], ev[2], ev[3], ev[4] = z1, z2, z3, s
        ev[5], ev[6], ev[7], ev[8], ev[9] = alpha1, alpha1_dot, alpha2, alpha2_dot, w
    elif kind == REN11 or kind == REN12:  # the three-step backstepping of [11], [12]
        c1, c2, c3 = g[0], g[1], g[2]
        z1 = x0 - r0
        alpha1 = r1 - c1 * z1
        z2 = x1 - alpha1
        alpha1_dot = r2 - c1 * (x1 - r1)
        alpha2 = -z1 - c2 * z2 + alpha1_dot
        z3 = x2 - alpha2
        alpha1_ddot = r3 - c1 * (x2 - r2)
        alpha2_dot = -(x1 - r1) - c2 * (x2 - alpha1_dot) + alpha1_ddot
        abar = -z2 - c3 * z3 - t0 * x0 - t1 * x1 - t2 * x2 + alpha2_dot
        ev[0] = rho * abar if kind == REN11 else abar / rho
        ev[1], ev[2], ev[3], ev[4], ev[9] = z1, z2, z3, z3, abar
    elif kind == NGUYEN14:
        st = lp[L_STRUCT:]
        if lp[L_PRESSURES] > 0.5:
            acc = (st[1] * (pa - pb) - st[2] * x1) / st[0]
        else:
            acc = x2
        e, de, dde = x0 - r0, x1 - r1, acc - r2
        omega = g[0]
        s = dde + 2.0 * g[1] * omega * de + omega * omega * e
        if abs(s) <= g[3]:
            u = 0.0
        else:
            u = -g[2] if s > 0.0 else g[2]
        ev[0], ev[1], ev[2], ev[3], ev[4] = u, e, de, dde, s
    elif kind == BONE16:
        st = lp[L_STRUCT:]
        lam = g[0]
        e, de, dde = x0 - r0, x1 - r1, x2 - r2
        s = dde + 2.0 * lam * de + lam * lam * e
        s_layer = s / (lam * lam) if st[4] > 0.5 and lam > 0.0 else s
        sat = _min(_max(s_layer / g[2], -1.0), 1.0)
        ev[0] = (st[0] * x2 + st[1] * x1 + st[2] * x0 + r3 - 2.0 * lam * dde
                 - lam * lam * de - g[1] * sat) / st[3]
        ev[1], ev[2], ev[3], ev[4] = e, de, dde, s
    else:  # BOUBAKIR21
        e, de, dde = r0 - x0, r1 - x1, r2 - x2
        xi = ls[S_XI]
        k0 = g[3]
        s = dde + g[2] * k0 * de + g[1] * k0 * k0 * e + g[0] * math.pow(k0, 3.0) * xi
        ev[0] = (t0 * e + t1 * xi + t2 * de + g[4] * s) / lp[L_G]
        ev[1], ev[2], ev[3], ev[4] = e, xi, de, s


@njit(cache=True)
def _rates(lp, ls, x0, x1, x2, ev, u, rates):
    """Adaptive laws into ``rates`` (theta' x3, rho'); False for a law that does not adapt."""
    kind = int(lp[L_KIND])
    g = lp[L_GAIN:]
    s, aux = ev[4], ev[9]
    if kind == ABSMC:  # eq. 17
        rates[0], rates[1], rates[2] = s * x0 / g[6], s * x1 / g[7], s * x2 / g[8]
        rates[3] = aux * s / g[9]
    elif kind == REN11:
        z3, gamma = ev[3], g[3]
        rates[0], rates[1], rates[2] = gamma * x0 * z3, gamma * x1 * z3, gamma * x2 * z3
        rates[3] = -g[4] * aux * z3
    elif kind == REN12:
        z3 = ev[3]
        rates[0], rates[1], rates[2] = g[3] * x0 * z3, g[4] * x1 * z3, g[5] * x2 * z3
        rates[3] = g[6] * z3 * u
    elif kind == BOUBAKIR21:
        e, xi, de = ev[1], ev[2], ev[3]
        eta, sigma = g[5], g[6]
        rates[0] = eta * (s * e - sigma * ls[S_THETA])
        rates[1] = eta * (s * xi - sigma * ls[S_THETA + 1])
        rates[2] = eta * (s * de - sigma * ls[S_THETA + 2])
        rates[3] = 0.0
    else:
        return False
    return True


@njit(cache=True)
def project(lp, ls):
    """Move the estimates in ``ls`` into the bounds of the snapshot ``lp``."""
    kind = int(lp[L_KIND])
    projection = lp[L_PROJECTION] > 0.5
    rho = ls[S_RHO]
    if kind == ABSMC or kind == REN11:
        if projection:
            ls[S_RHO] = _min(_max(rho, lp[L_BMIN]), lp[L_BMAX])
    elif kind == REN12:
        if projection:
            ls[S_RHO] = _min(_max(rho, 1.0 / lp[L_BMAX]), 1.0 / lp[L_BMIN])
        else:  # g_hat keeps its known sign to be divided by
            ls[S_RHO] = _max(rho, 1e-9)
    if kind == ABSMC:  # the tau bounds are ABSMC's
        for i in range(3):
            if lp[L_HAS_TMIN] > 0.5:
                ls[S_THETA + i] = _max(ls[S_THETA + i], lp[L_TMIN + i])
            if lp[L_HAS_TMAX] > 0.5:
                ls[S_THETA + i] = _min(ls[S_THETA + i], lp[L_TMAX + i])


@njit(cache=True)
def b_report(lp, rho):
    """Return the input-gain estimate reported as b_hat, V s^3/m."""
    kind = int(lp[L_KIND])
    if kind == ABSMC or kind == REN11:
        return rho
    if kind == REN12:
        return 1.0 / rho
    if kind == BONE16:
        return 1.0 / lp[L_STRUCT + 3]
    if kind == BOUBAKIR21:
        return 1.0 / lp[L_G]
    return NAN


@njit(cache=True)
def _remaining(ls):
    if ls[S_LEFT] <= 0.0:
        return 0.0
    return ls[S_OFFSET] * ls[S_LEFT] / ls[S_N]


@njit(cache=True)
def law_step(lp, previous, changed, ls, x0, x1, x2, r0, r1, r2, r3, pa, pb, dt, out):
    """
    One step of the template of :class:`~.law.ControlLaw` (its docstring gives the order).

    ``previous``: the snapshot the last step ran with (``changed``: it is not ``lp``).
    Fills ``out`` and updates ``ls``; returns a status: OK, or BAD_INPUT, BAD_DT,
    NO_PRESSURES (nothing updated) or DIVERGED (a non-finite law output; the estimates are
    only projected into a new snapshot's bounds).
    """
    for v in (x0, x1, x2, r0, r1, r2, r3):
        if not math.isfinite(v):
            return BAD_INPUT
    if not (math.isfinite(dt) and dt > 0.0):
        return BAD_DT
    if lp[L_PRESSURES] > 0.5 and not (math.isfinite(pa) and pa > 0.0
                                      and math.isfinite(pb) and pb > 0.0):
        return NO_PRESSURES
    ev = np.empty(10)
    has_from = False
    u_from = 0.0
    if changed and lp[L_BLEND] > 0.0:
        # What the previous snapshot would have applied now, from the same estimates.
        evaluate(previous, ls, x0, x1, x2, r0, r1, r2, r3, pa, pb, ev)
        if math.isfinite(ev[0]):
            u_from = _clip(lp, _clip(lp, ev[0]) + _remaining(ls))
            has_from = True
    if changed:
        project(lp, ls)
    evaluate(lp, ls, x0, x1, x2, r0, r1, r2, r3, pa, pb, ev)
    u_unsat = ev[0]
    if not math.isfinite(u_unsat):
        out[O_UUNSAT] = u_unsat
        return DIVERGED
    u_law = _clip(lp, u_unsat)
    saturated = u_law != u_unsat
    if changed:  # the bumpless transfer (law.BumplessTransfer)
        if has_from:
            ls[S_OFFSET] = u_from - u_law
            ls[S_LEFT] = ls[S_N] = lp[L_BLEND]
        else:
            ls[S_OFFSET], ls[S_LEFT] = 0.0, 0.0
    u = u_law
    if ls[S_LEFT] > 0.0:
        u = _clip(lp, u_law + _remaining(ls))
        ls[S_LEFT] -= 1.0
    theta0, theta1, theta2, rho = ls[S_THETA], ls[S_THETA + 1], ls[S_THETA + 2], ls[S_RHO]
    out[O_U], out[O_UUNSAT], out[O_SAT] = u, u_unsat, 1.0 if saturated else 0.0
    out[O_Z1], out[O_Z2], out[O_Z3], out[O_S] = ev[1], ev[2], ev[3], ev[4]
    out[O_A1], out[O_A1D], out[O_A2], out[O_A2D] = ev[5], ev[6], ev[7], ev[8]
    out[O_TAU], out[O_TAU + 1], out[O_TAU + 2] = theta0, theta1, theta2
    out[O_BHAT] = b_report(lp, rho)
    out[O_ADAPTED] = 0.0
    frozen = lp[L_FREEZE] > 0.5 and saturated
    if lp[L_ENABLED] > 0.5 and not frozen:
        rates = np.empty(4)
        if _rates(lp, ls, x0, x1, x2, ev, u_law, rates):
            out[O_ADAPTED] = 1.0
            leakage = lp[L_LEAKAGE]
            if leakage > 0.0 and lp[L_OPTION_LEAKAGE] > 0.5:
                for i in range(3):
                    rates[i] = rates[i] - leakage * (ls[S_THETA + i] - lp[L_THETA0 + i])
                if math.isfinite(lp[L_RHO0]):
                    rates[3] -= leakage * (rho - lp[L_RHO0])
            for i in range(3):
                ls[S_THETA + i] = ls[S_THETA + i] + dt * rates[i]
            if math.isfinite(rho):  # a law without an input-gain estimate keeps none
                ls[S_RHO] = rho + dt * rates[3]
            project(lp, ls)
    if int(lp[L_KIND]) == BOUBAKIR21 and not frozen:  # its error integral, after u
        ls[S_XI] += dt * (r0 - x0)
    return OK


@njit(cache=True)
def estimator_reset(es, position):
    """Start from rest at ``position`` (the Kalman covariance is set by the caller)."""
    es[X_X], es[X_X + 1], es[X_X + 2] = position, 0.0, 0.0
    es[X_YPREV] = position
    es[X_FRESH] = 1.0


@njit(cache=True)
def estimator_update(ep, es, y, u_previous):
    """
    Take the sample ``y`` (m) after ``u_previous`` (V) was held over ep's dt; update ``es``.

    Kalman (model or kinematic, ``estimators._KalmanBase``): predict with F, G, Qd, then
    correct, Joseph form. High-gain observer (``estimators.HighGainObserver``): the exact
    discretisation F, h0, h1 with a first- or zero-order hold of y.
    """
    x = es[X_X:X_X + 3].copy()
    f = ep[E_F:E_F + 9].copy().reshape((3, 3))
    if int(ep[E_KIND]) == HGO:
        if es[X_FRESH] > 0.5:
            es[X_FRESH] = 0.0
            x[0], x[1], x[2] = y, 0.0, 0.0
        else:
            y_previous = es[X_YPREV]
            slope = (y - y_previous) if ep[E_FOH] > 0.5 else 0.0
            x = f @ x + ep[E_G:E_G + 3] * y_previous + ep[E_Q:E_Q + 3] * slope
        es[X_YPREV] = y
        es[X_X:X_X + 3] = x
        return
    p = es[X_P:X_P + 9].copy().reshape((3, 3))
    r = ep[E_R]
    if es[X_FRESH] < 0.5:
        x = f @ x + ep[E_G:E_G + 3] * u_previous
        p = f @ p @ f.T + ep[E_Q:E_Q + 9].reshape((3, 3))
    es[X_FRESH] = 0.0
    gain = p[:, 0] / (p[0, 0] + r)
    x = x + gain * (y - x[0])
    i_kh = np.eye(3)
    for i in range(3):
        i_kh[i, 0] -= gain[i]
    p = i_kh @ p @ i_kh.T
    for i in range(3):
        for j in range(3):
            p[i, j] = p[i, j] + r * (gain[i] * gain[j])
    es[X_X:X_X + 3] = x
    es[X_P:X_P + 9] = p.reshape(9)


#: Status of a row whose measurement latched a fault (``loop.ControlLoop``'s supervisor).
BAD_MEASUREMENT = 10
# Per-row fault data: x (3), r (4), pressures (2), u_unsat, theta (3), rho.
N_FAULT_DATA = 14
# A row's record at one step: the law's output (N_OUT), x_hat (3), u, the valve's command.
R_X, R_U, R_COMMAND = N_OUT, N_OUT + 3, N_OUT + 4
N_RECORD = N_OUT + 5


@njit(cache=True)
def step_rows(k, steps, dt, centre, y_low, y_high, ys, pas, pbs, refs, ep, es, lp, ls,
              u_previous, status, fault_step, fault_data, record, commands):
    """
    One control period of many independent rows: ``loop.ControlLoop.step`` for each.

    Row i (not yet at its ``steps[i]``, else its command is 0): a measurement ``ys[i]`` that
    is not finite or outside [y_low, y_high] latches BAD_MEASUREMENT; unless a fault is
    latched, :func:`estimator_update` then :func:`law_step` on the row's arrays (a failing
    step latches its status; ``fault_step`` keeps the step k of a latch, ``fault_data`` what
    its message names); the command is
    (centre + u) - centre with u = 0 under a fault, as on the wire. ``refs[i, k]``: the
    row's reference (position, velocity, acceleration, jerk) at step k. ``record[i, k]``: the
    row's law output, x_hat, u and command (NaN where no step ran).
    """
    for i in range(ys.shape[0]):
        if k >= steps[i]:
            commands[i] = 0.0
            continue
        y = ys[i]
        if status[i] == OK and not (math.isfinite(y) and y_low <= y <= y_high):
            status[i] = BAD_MEASUREMENT
            fault_step[i] = k
        out = record[i, k]
        u = 0.0
        if status[i] == OK:
            estimator_update(ep[i], es[i], y, u_previous[i])
            x0, x1, x2 = es[i, X_X], es[i, X_X + 1], es[i, X_X + 2]
            r = refs[i, k]
            done = law_step(lp[i], lp[i], False, ls[i], x0, x1, x2, r[0], r[1], r[2], r[3],
                            pas[i], pbs[i], dt, out)
            if done == OK:
                u = out[O_U]
                u_previous[i] = u
                out[R_X], out[R_X + 1], out[R_X + 2] = x0, x1, x2
            else:
                status[i] = done
                fault_step[i] = k
                data = fault_data[i]
                data[0], data[1], data[2] = x0, x1, x2
                data[3], data[4], data[5], data[6] = r[0], r[1], r[2], r[3]
                data[7], data[8] = pas[i], pbs[i]
                data[9] = out[O_UUNSAT] if done == DIVERGED else NAN
                data[10], data[11] = ls[i, S_THETA], ls[i, S_THETA + 1]
                data[12] = ls[i, S_THETA + 2]
                data[13] = ls[i, S_RHO]
        if status[i] != OK:
            for j in range(N_OUT + 3):
                out[j] = NAN
        out[R_U] = u
        command = (centre + u) - centre
        out[R_COMMAND] = command
        commands[i] = command


def warm_up():
    """Compile every kernel (or load it from numba's cache) with the types the steps use."""
    lp, ls = np.zeros(N_LAW_PARAMS), np.zeros(N_LAW_STATE)
    lp[L_UMIN], lp[L_UMAX], lp[L_G] = -1.0, 1.0, 1.0
    ep, es = np.zeros(N_EST_PARAMS), np.zeros(N_EST_STATE)
    estimator_reset(es, 0.0)
    estimator_update(ep, es, 0.0, 0.0)
    law_step(lp, lp, False, ls, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e5, 1e5, 0.01,
             np.zeros(N_OUT))
    project(lp, ls)
    b_report(lp, 1.0)
    one = np.zeros(1)
    step_rows(0, np.ones(1, dtype=np.int64), 0.01, 5.0, -1.0, 1.0, one, one, one,
              np.zeros((1, 1, 4)), ep[None, :].copy(), es[None, :].copy(), lp[None, :].copy(),
              ls[None, :].copy(), np.zeros(1), np.zeros(1, dtype=np.int64),
              np.zeros(1, dtype=np.int64), np.zeros((1, N_FAULT_DATA)),
              np.zeros((1, 1, N_RECORD)), np.zeros(1))


def main():
    """Warm the kernels and say how long it took (``make build`` runs this once)."""
    import time
    start = time.perf_counter()
    warm_up()
    print(f'control kernels {"compiled or loaded" if COMPILED else "interpreted"} in '
          f'{time.perf_counter() - start:.1f} s')
