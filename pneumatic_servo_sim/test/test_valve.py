"""Valve core: ISO 6358 flow, sonic conductance from the 700 l/min rating, edges, command."""

import math

import numpy as np
import pytest

from pneumatic_servo_sim.core import valve

B = 0.30
R_LAM = 0.995
RHO = 1.185
P_S = 7.013e5
P_ATM = 1.013e5


def test_flow_function_regimes_and_continuity():
    assert valve.flow_function(0.0, B, R_LAM) == 1.0
    assert valve.flow_function(B, B, R_LAM) == 1.0
    assert valve.flow_function(1.0, B, R_LAM) == 0.0
    # Ellipse value at a subsonic ratio, by hand: x = (0.65 - 0.3) / 0.7 = 0.5.
    assert valve.flow_function(0.65, B, R_LAM) == pytest.approx(math.sqrt(0.75), rel=1e-15)
    below = valve.flow_function(R_LAM - 1e-12, B, R_LAM)
    above = valve.flow_function(R_LAM + 1e-12, B, R_LAM)
    assert above == pytest.approx(below, rel=1e-8)
    r = np.linspace(0.0, 1.0, 2001)
    psi = np.array([valve.flow_function(x, B, R_LAM) for x in r])
    assert np.all(np.diff(psi) <= 0.0)


def test_flow_slope_matches_finite_differences():
    for r in (0.1, 0.5, 0.8, 0.99, 0.997):
        psi, slope = valve.flow_function_and_slope(r, B, R_LAM)
        fd = (valve.flow_function(r + 1e-7, B, R_LAM)
              - valve.flow_function(r - 1e-7, B, R_LAM)) / 2e-7
        assert psi == valve.flow_function(r, B, R_LAM)
        assert slope == pytest.approx(fd, rel=1e-5, abs=1e-9)
    p1, p2, c = 6e5, 5.5e5, 2.75e-8
    flow, d1, d2 = valve.edge_flow_and_slopes(p1, p2, c, B, R_LAM, RHO)
    assert flow == valve.edge_mass_flow(p1, p2, c, B, R_LAM, RHO)
    fd1 = (valve.edge_mass_flow(p1 + 1, p2, c, B, R_LAM, RHO)
           - valve.edge_mass_flow(p1 - 1, p2, c, B, R_LAM, RHO)) / 2
    fd2 = (valve.edge_mass_flow(p1, p2 + 1, c, B, R_LAM, RHO)
           - valve.edge_mass_flow(p1, p2 - 1, c, B, R_LAM, RHO)) / 2
    assert (d1, d2) == pytest.approx((fd1, fd2), rel=1e-6)


@pytest.mark.parametrize('b, expected', [(0.20, 2.92), (0.30, 2.75), (0.40, 2.57)])
def test_sonic_conductance_from_nominal_flow(b, expected):
    # Reference notes §4.3 table, C in dm^3/(s bar) = 1e-8 m^3/(s Pa).
    c = valve.sonic_conductance(700e-3 / 60.0, 7.013e5, 6.013e5, b)
    assert c / 1e-8 == pytest.approx(expected, abs=0.006)


def test_choked_flow_at_full_opening_matches_notes():
    # Notes §4.2/§4.3: 22.9 g/s at 7 bar abs, 19.6 g/s at 6 bar abs for b = 0.3.
    c = valve.sonic_conductance(700e-3 / 60.0, 7.013e5, 6.013e5, B)
    assert valve.edge_mass_flow(7.013e5, P_ATM, c, B, R_LAM, RHO) * 1e3 == pytest.approx(
        22.9, abs=0.1)
    assert valve.edge_mass_flow(6.0e5, P_ATM, c, B, R_LAM, RHO) * 1e3 == pytest.approx(
        19.6, abs=0.1)


def test_edge_flow_reverses_with_pressure():
    c = 1e-8
    forward = valve.edge_mass_flow(5e5, 4e5, c, B, R_LAM, RHO)
    backward = valve.edge_mass_flow(4e5, 5e5, c, B, R_LAM, RHO)
    assert forward > 0.0
    assert backward == -forward
    assert valve.edge_mass_flow(5e5, 5e5, c, B, R_LAM, RHO) == 0.0


SHARP = (0.02, 0.02, 0.0, 0.0)  # the former valve: one overlap, sharp, proportional


def test_edges_overlap_and_leakage():
    c_max, c_lk = 2.75e-8, 2.75e-10
    for x_s in (0.0, 0.01, -0.02):
        assert valve.edge_conductances(x_s, SHARP, c_max, c_lk) == (c_lk,) * 4
    c_pa, c_ae, c_pb, c_be = valve.edge_conductances(0.51, SHARP, c_max, c_lk)
    assert (c_ae, c_pb) == (c_lk, c_lk)
    assert c_pa == c_be == pytest.approx(c_max * 0.5 + c_lk)
    c_pa, c_ae, c_pb, c_be = valve.edge_conductances(-1.04, SHARP, c_max, c_lk)
    assert (c_pa, c_be) == (c_lk, c_lk)
    assert c_ae == c_pb == c_max + c_lk  # overshoot past full opening is clipped


def test_opening_per_side_rounded_corner_and_series_restriction():
    d_lo, d_hi, w, k = 0.07, 0.12, 0.04, 0.9
    x = np.linspace(-1.0, 1.0, 40001)
    o = np.array([valve.spool_opening(v, d_lo, d_hi, w, k) for v in x])
    assert valve.spool_opening(1.0, d_lo, d_hi, w, k) == pytest.approx(1.0, rel=1e-15)
    assert valve.spool_opening(-1.0, d_lo, d_hi, w, k) == pytest.approx(1.0, rel=1e-15)
    # Closed up to the start of each corner, d - w (1 - d), then rising on both sides.
    assert np.all(o[np.abs(x) <= d_lo - w * (1 - d_lo)] == 0.0)
    assert valve.spool_opening(0.09, d_lo, d_hi, w, k) > 0.0  # below 5 V: open
    assert valve.spool_opening(0.07, d_lo, d_hi, w, k) == 0.0 < valve.spool_opening(
        -0.07, d_lo, d_hi, w, k)  # the side above 5 V overlaps more
    assert np.all(np.diff(o[x >= 0]) >= 0.0) and np.all(np.diff(o[x <= 0]) <= 0.0)
    # C1 at the corner's ends: no jump in value or slope over a step of 5e-5.
    assert np.max(np.abs(np.diff(o))) < 2e-4
    slope = np.diff(o) / np.diff(x)
    assert np.max(np.abs(np.diff(slope))) < 0.05
    # Series restriction: steepest just past the corner (sqrt(1 + k^2) / (1 - d)), flatter
    # at full opening (1 / ((1 + k^2) (1 - d))), the ratio (1 + k^2)^1.5.
    beyond = x > d_hi + w * (1 - d_hi) + 1e-3
    assert slope[beyond[:-1]][0] == pytest.approx(math.sqrt(1 + k * k) / (1 - d_hi), rel=0.01)
    assert slope[-1] == pytest.approx(1 / ((1 + k * k) * (1 - d_hi)), rel=0.01)
    # With w = k = 0 it is the former sharp overlap.
    assert valve.spool_opening(0.51, 0.02, 0.02, 0.0, 0.0) == pytest.approx(0.5)


def test_positive_spool_fills_a_and_vents_b():
    args = (P_S, P_ATM, (0.02, 0.02, 0.01, 0.5), 2.75e-8, 2.75e-10, B, R_LAM, RHO)
    m_a, m_b, m_s = valve.chamber_mass_flows(0.5, 4e5, 4e5, *args)
    assert m_a > 0.0 > m_b
    assert m_s > 0.0
    m_a2, m_b2, _ = valve.chamber_mass_flows(-0.5, 4e5, 4e5, *args)
    assert (m_a2, m_b2) == (m_b, m_a)


def test_command_saturation_and_dac():
    assert valve.spool_set_point(0.0, 0.0, 12) == 0.0  # 5 V is an exact DAC code
    assert valve.spool_set_point(7.0, 0.0, 0) == 1.0
    assert valve.spool_set_point(-9.0, 0.0, 0) == -1.0
    assert valve.spool_set_point(1.0, 0.0, 0) == pytest.approx(0.2)
    lsb = 10.0 / 4096
    assert valve.spool_set_point(0.4 * lsb, 0.0, 12) == 0.0
    assert valve.spool_set_point(0.6 * lsb, 0.0, 12) == pytest.approx(lsb / 5.0)
    assert valve.spool_set_point(0.0, 0.05, 0) == pytest.approx(0.01)


def test_flow_gain_at_null_is_the_spool_derivative():
    # At the leakage equilibrium both edges of a chamber have the same gain (valve.py).
    c_max, c_lk, k = 2.75e-8, 2.75e-10, 0.9
    args = (P_S, P_ATM, (0.0, 0.0, 0.0, k), c_max, c_lk, B, R_LAM, RHO)

    def net_a(p):
        return valve.chamber_mass_flows(0.0, p, p, *args)[0]

    lo, hi = P_ATM, P_S
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if net_a(mid) > 0.0 else (lo, mid)
    p0 = 0.5 * (lo + hi)
    eps = 1e-6
    gain = (valve.chamber_mass_flows(eps, p0, p0, *args)[0]
            - valve.chamber_mass_flows(-eps, p0, p0, *args)[0]) / (2 * eps) / 5.0
    assert gain == pytest.approx(valve.flow_gain_at_null(c_max, 0.0, p0, RHO, k), rel=1e-6)


def test_the_simulated_valve_centre_is_the_interface_centre():
    """The graph sends ValveCommand.CENTRE + u; the simulated valve's null is that voltage."""
    msg = pytest.importorskip('pneumatic_servo_msgs.msg')
    from pneumatic_servo_sim.core.valve import COMMAND_CENTRE
    assert msg.ValveCommand.CENTRE == COMMAND_CENTRE == 5.0
