"""
Festo MPYE-5-1/8-HF proportional valve: command, spool, metering edges, ISO 6358 flow.

Model (reference notes plant_and_baselines.md §4.1, §4.3; tags there: spool bandwidth
[KNOWN approximately], edges and leakage [RECON], flow form [FOUND]):

Command path::

    u_V  = Q_DAC(sat_[0, 10](5 + u))                  u in V from the 5 V centre
    s    = sat_[-1, 1]((u_V - 5 + u_offset) / 5)      normalised spool set point

Spool (the valve's internal position loop, second order)::

    x_s'' = omega_v^2 (s - x_s) - 2 zeta_v omega_v x_s'

Four metering edges with an overlap per side (d_lo for commands below 5 V, d_hi above),
a progressive opening of half-width w around the overlap, a series port restriction
(ratio k of the metering edge's full conductance to the port's) and critical-centre
leakage C_lk on every edge::

    z      = (|x_s| - d) / (1 - d)                      d = d_hi (x_s >= 0) or d_lo
    r(z)   = 0 (z <= -w),  (z + w)^2 / (4 w) (|z| < w),  min(z, 1) (z >= w)
    o(x_s) = r sqrt(1 + k^2) / sqrt(1 + k^2 r^2)        (o(1) = 1)
    x_s > 0:  C_PA = C_BE = C_max o + C_lk,  C_AE = C_PB = C_lk
    x_s < 0:  C_PB = C_AE = C_max o + C_lk,  C_PA = C_BE = C_lk

``r`` is the ramp of a plain overlap with its corner rounded over ``|z| < w`` (C1); ``o``
is the conductance of two restrictions in series, ``1 / C^2 = 1 / (r C_m)^2 + 1 / C_p^2``
normalised to full opening, which makes the curve steep just past the overlap and flatter
towards full opening. The five numbers were fitted to Festo's static flow curve of the
MPYE-5 (config/mpye_flow_curve.csv, fit in valve_curve.py; docs/simulator.md).

Mass flow through one edge, ISO 6358 form (Locateli, De Negri, De Pieri, DSCC 2011;
ISO 6358-1 without the subsonic exponent and cracking term)::

    m' = rho_0 C p_u sqrt(T_0 / T_u) psi(p_d / p_u)
    psi(r) = 1                                   r <= b        (choked)
    psi(r) = sqrt(1 - ((r - b) / (1 - b))^2)     b < r <= r_l  (subsonic)
    psi(r) = psi(r_l) (1 - r) / (1 - r_l)        r_l < r <= 1  (laminar, regularised)

The straight segment near ``r = 1`` replaces the infinite slope of the ellipse, which would
make the chamber pressure equations infinitely stiff as a chamber approaches the supply or
atmospheric pressure; it is also what a real valve does at tiny pressure differences
(laminar flow). The flow reverses, with the roles of the ports swapped, when ``p_d > p_u``.

The sonic conductance ``C_max`` is derived from the catalogue's standard nominal flow
(q_nN = 700 l/min ANR, measured 6 -> 5 bar gauge at full opening), as in notes §4.3:
``C_max = q_nN / (p_1 psi(p_2 / p_1))``; ``rho_0`` turns ANR volume flow into mass flow.

The functions here are compiled with numba (``cache=True``) and take plain floats, so the
single plant, the batch and the tests all call the same code.
"""

import math

from numba import njit

#: Valve command centre and half span, V (0-10 V input, 5 V = closed centre).
COMMAND_CENTRE = 5.0
COMMAND_HALF_SPAN = 5.0


@njit(cache=True)
def flow_function(r, b, r_lam):
    """ISO 6358 flow function psi(r) for ``r = p_d / p_u`` in [0, 1], regularised near 1."""
    if r <= b:
        return 1.0
    if r <= r_lam:
        x = (r - b) / (1.0 - b)
        return math.sqrt(1.0 - x * x)
    if r >= 1.0:
        return 0.0
    x = (r_lam - b) / (1.0 - b)
    return math.sqrt(1.0 - x * x) * (1.0 - r) / (1.0 - r_lam)


@njit(cache=True)
def flow_function_and_slope(r, b, r_lam):
    """``(psi(r), d psi / d r)`` of :func:`flow_function` (the slope is <= 0)."""
    if r <= b:
        return 1.0, 0.0
    if r >= 1.0:
        return 0.0, 0.0
    if r <= r_lam:
        x = (r - b) / (1.0 - b)
        root = math.sqrt(1.0 - x * x)
        return root, -x / (root * (1.0 - b))
    x = (r_lam - b) / (1.0 - b)
    slope = -math.sqrt(1.0 - x * x) / (1.0 - r_lam)
    return slope * (r - 1.0), slope


@njit(cache=True)
def edge_mass_flow(p_1, p_2, conductance, b, r_lam, rho_t):
    """
    Signed mass flow (kg/s) through one edge, positive from port 1 to port 2.

    Args:
        p_1: absolute pressure at port 1, Pa.
        p_2: absolute pressure at port 2, Pa.
        conductance: sonic conductance C, m^3/(s Pa).
        b: critical pressure ratio.
        r_lam: start of the laminar segment.
        rho_t: ``rho_0 sqrt(T_0 / T)``, kg/m^3 (upstream temperature T).

    """
    if p_1 >= p_2:
        return rho_t * conductance * p_1 * flow_function(p_2 / p_1, b, r_lam)
    return -rho_t * conductance * p_2 * flow_function(p_1 / p_2, b, r_lam)


@njit(cache=True)
def edge_flow_and_slopes(p_1, p_2, conductance, b, r_lam, rho_t):
    """
    Edge flow and its partial derivatives ``(m', d m'/d p_1, d m'/d p_2)``.

    The flow is :func:`edge_mass_flow`; the derivatives (kg/(s Pa)) give the integrator
    the stiff part of the pressure equations.
    """
    flow = edge_mass_flow(p_1, p_2, conductance, b, r_lam, rho_t)
    k = rho_t * conductance
    if p_1 >= p_2:
        r = p_2 / p_1
        psi, slope = flow_function_and_slope(r, b, r_lam)
        return flow, k * (psi - r * slope), k * slope
    r = p_1 / p_2
    psi, slope = flow_function_and_slope(r, b, r_lam)
    return flow, -k * slope, -k * (psi - r * slope)


@njit(cache=True)
def spool_set_point(u, offset, dac_bits):
    """
    Normalised spool set point in [-1, 1] for the command ``u`` (V from centre).

    ``dac_bits > 0`` rounds the 0-10 V output to codes of ``10 V / 2^bits`` (so 5 V is an
    exact code and the closed valve stays closed), top code ``2^bits - 1``.
    """
    u_v = COMMAND_CENTRE + u
    u_v = min(max(u_v, 0.0), 2.0 * COMMAND_CENTRE)
    if dac_bits > 0:
        lsb = 2.0 * COMMAND_CENTRE / 2.0 ** dac_bits
        code = min(math.floor(u_v / lsb + 0.5), 2.0 ** dac_bits - 1.0)
        u_v = code * lsb
    s = (u_v - COMMAND_CENTRE + offset) / COMMAND_HALF_SPAN
    return min(max(s, -1.0), 1.0)


@njit(cache=True)
def spool_acceleration(x_s, x_s_dot, set_point, omega, zeta):
    """Spool acceleration (1/s^2) of the second-order position loop."""
    return omega * omega * (set_point - x_s) - 2.0 * zeta * omega * x_s_dot


@njit(cache=True)
def spool_opening(x_s, overlap_low, overlap_high, width, ratio):
    """
    Fraction of the full metering conductance opened at spool position ``x_s``.

    Args:
        x_s: normalised spool position (>= 0: commands above 5 V).
        overlap_low: overlap d_lo of the side below 5 V, fraction of the spool stroke.
        overlap_high: overlap d_hi of the side above 5 V.
        width: half-width w of the rounded corner (0: a sharp overlap).
        ratio: series restriction ratio k (0: opening proportional to the spool travel).

    """
    d = overlap_high if x_s >= 0.0 else overlap_low
    z = (abs(x_s) - d) / (1.0 - d)
    if z <= -width:
        return 0.0
    if z < width:
        r = (z + width) * (z + width) / (4.0 * width)
    else:
        r = min(z, 1.0)
    k2 = ratio * ratio
    return r * math.sqrt((1.0 + k2) / (1.0 + k2 * r * r))


@njit(cache=True)
def edge_conductances(x_s, shape, c_max, c_leak):
    """
    Sonic conductances ``(C_PA, C_AE, C_PB, C_BE)`` in m^3/(s Pa) at spool ``x_s``.

    ``shape`` is the opening characteristic ``(d_lo, d_hi, w, k)`` of :func:`spool_opening`.
    """
    c_open = c_max * spool_opening(x_s, shape[0], shape[1], shape[2], shape[3]) + c_leak
    if x_s >= 0.0:
        return c_open, c_leak, c_leak, c_open
    return c_leak, c_open, c_open, c_leak


@njit(cache=True)
def chamber_mass_flows(x_s, p_a, p_b, p_s, p_atm, shape, c_max, c_leak, b, r_lam, rho_t):
    """
    Net mass flows into chambers A and B and out of the supply, kg/s.

    Returns:
        ``(m_a, m_b, m_supply)``: flow into A, into B, and drawn from the supply (the last
        for air-consumption bookkeeping). ``shape``: ``(d_lo, d_hi, w, k)``, see
        :func:`spool_opening`.

    """
    c_pa, c_ae, c_pb, c_be = edge_conductances(x_s, shape, c_max, c_leak)
    in_a = edge_mass_flow(p_s, p_a, c_pa, b, r_lam, rho_t)
    out_a = edge_mass_flow(p_a, p_atm, c_ae, b, r_lam, rho_t)
    in_b = edge_mass_flow(p_s, p_b, c_pb, b, r_lam, rho_t)
    out_b = edge_mass_flow(p_b, p_atm, c_be, b, r_lam, rho_t)
    return in_a - out_a, in_b - out_b, in_a + in_b


@njit(cache=True)
def chamber_flow_self_slopes(x_s, p_a, p_b, p_s, p_atm, shape, c_max, c_leak, b, r_lam,
                             rho_t):
    """
    ``(d m_a / d p_a, d m_b / d p_b)`` in kg/(s Pa), both <= 0.

    The integrator uses them as the stiff linear part of the pressure equations (near
    r = 1 a small chamber's pressure relaxes at up to ~2e4 1/s). Kept apart from
    :func:`chamber_mass_flows` because it is needed once per substep, the flows four times.
    """
    c_pa, c_ae, c_pb, c_be = edge_conductances(x_s, shape, c_max, c_leak)
    d_in_a = edge_flow_and_slopes(p_s, p_a, c_pa, b, r_lam, rho_t)[2]
    d_out_a = edge_flow_and_slopes(p_a, p_atm, c_ae, b, r_lam, rho_t)[1]
    d_in_b = edge_flow_and_slopes(p_s, p_b, c_pb, b, r_lam, rho_t)[2]
    d_out_b = edge_flow_and_slopes(p_b, p_atm, c_be, b, r_lam, rho_t)[1]
    return d_in_a - d_out_a, d_in_b - d_out_b


def sonic_conductance(nominal_flow, p_1, p_2, b, r_lam=0.999999):
    """
    Sonic conductance C (m^3/(s Pa)) from a standard nominal flow rating.

    Args:
        nominal_flow: ANR volume flow at full opening, m^3/s (700 l/min = 1.1667e-2).
        p_1: absolute upstream pressure of the rating, Pa.
        p_2: absolute downstream pressure of the rating, Pa.
        b: critical pressure ratio.
        r_lam: laminar threshold of the flow function (the rating must lie below it).

    """
    psi = flow_function(p_2 / p_1, b, r_lam)
    if psi <= 0.0:
        raise ValueError(f'rating pressures p1 = {p_1!r}, p2 = {p_2!r} give no flow')
    return nominal_flow / (p_1 * psi)


def flow_gain_at_null(c_max, overlap, pressure, rho_t, ratio=0.0):
    """
    Closed-form mass-flow gain K_q (kg/s per V) of one chamber at the null, beyond d0.

    At the leakage equilibrium both edges of a chamber give the same gain (the supply edge
    ``rho_t C_max p_s psi(p0/p_s)`` equals the choked exhaust edge ``rho_t C_max p0`` by the
    flow balance), so ``K_q = rho_t C_max p0 sqrt(1 + k^2) / (5 V (1 - d0))`` when the
    exhaust is choked (``p_atm / p0 <= b``) and the corner is sharp (w = 0); ``sqrt(1 + k^2)``
    is the slope of :func:`spool_opening` at the start of its travel. Used as the
    independent oracle for the linearisation test.
    """
    return (rho_t * c_max * pressure * math.sqrt(1.0 + ratio * ratio)
            / (COMMAND_HALF_SPAN * (1.0 - overlap)))
