"""Cylinder core: pressure equations, closed-chamber invariants, end stops, bounds."""

import numpy as np
import pytest

from pneumatic_servo_sim.core import cylinder
from pneumatic_servo_sim.core import plant as pl
from pneumatic_servo_sim.core import rig_parameters as rp

AREA = cylinder.piston_area(0.025)


def test_piston_area():
    assert AREA == pytest.approx(4.909e-4, rel=1e-3)


def test_closed_chamber_keeps_p_v_to_the_n():
    n, y, v = 1.2, 0.1, 0.3
    p_a, p_b = 4e5, 5e5
    dp_a, dp_b = cylinder.chamber_pressure_rates(p_a, p_b, y, v, 0.0, 0.0, AREA, 0.45, 1e-5,
                                                 1e-5, n, 287 * 293.15)
    vol_a, vol_b = cylinder.chamber_volumes(y, AREA, 0.45, 1e-5, 1e-5)
    # d(p V^n)/dt = V^n p' + n p V^(n-1) V' with V_A' = A v, V_B' = -A v.
    assert vol_a ** n * dp_a + n * p_a * vol_a ** (n - 1) * AREA * v == pytest.approx(
        0.0, abs=1e-12 * p_a * vol_a ** n)
    assert vol_b ** n * dp_b - n * p_b * vol_b ** (n - 1) * AREA * v == pytest.approx(
        0.0, abs=1e-12 * p_b * vol_b ** n)


def test_inflow_at_rest_raises_pressure_by_n_r_t_over_v():
    rt = 287 * 293.15
    dp_a, _ = cylinder.chamber_pressure_rates(3e5, 3e5, 0.2, 0.0, 1e-3, 0.0, AREA, 0.45, 1e-5,
                                              1e-5, 1.4, rt)
    assert dp_a == pytest.approx(1.4 * rt * 1e-3 / (1e-5 + AREA * 0.2))


def test_end_stop_pushes_only_and_is_continuous_at_contact():
    k, alpha, stroke = 1e6, 2.0, 0.45
    assert cylinder.end_stop_force(0.2, -3.0, stroke, k, alpha) == 0.0
    assert cylinder.end_stop_force(-1e-3, 0.0, stroke, k, alpha) == pytest.approx(1e3)
    assert cylinder.end_stop_force(stroke + 1e-3, 0.0, stroke, k, alpha) == pytest.approx(-1e3)
    assert cylinder.end_stop_force(-1e-12, -2.0, stroke, k, alpha) < 1e-5
    # Rebounding fast out of the stop: no pull.
    assert cylinder.end_stop_force(-1e-4, 5.0, stroke, k, alpha) == 0.0
    assert cylinder.end_stop_force(stroke + 1e-4, -5.0, stroke, k, alpha) == 0.0


def _closed_plant(**overrides):
    params = rp.default_parameters(leakage_fraction=0.0, dac_bits=0, **overrides)
    return pl.NonlinearPlant(params, seed=0)


@pytest.mark.parametrize('n', [1.0, 1.2])
def test_mass_is_conserved_in_closed_chambers(n):
    """Valve closed inside the overlap, no leakage: carriage pushed, chambers sealed."""
    plant = _closed_plant(polytropic_exponent=n)
    plant.reset(0.225, velocity=0.5, pressure_a=4e5, pressure_b=3e5)
    packed = plant.packed_parameters
    rt = packed[pl.P_RT]

    def invariants():
        s = plant.state
        v_a = packed[pl.P_V0A] + packed[pl.P_AREA] * s[pl.S_Y]
        v_b = packed[pl.P_V0B] + packed[pl.P_AREA] * (packed[pl.P_STROKE] - s[pl.S_Y])
        return np.array([s[pl.S_PA] * v_a ** n, s[pl.S_PB] * v_b ** n,
                         s[pl.S_PA] * v_a / rt, s[pl.S_PB] * v_b / rt])

    start = invariants()
    moved = []
    for _ in range(100):
        plant.step(0.0, 0.01)
        moved.append(plant.true_sample().position)
        assert invariants()[:2] == pytest.approx(start[:2], rel=1e-9)
    assert np.ptp(moved) > 0.01  # the carriage really moved and compressed the air
    if n == 1.0:
        # Isothermal: p V^n is p V, i.e. the mass p V / (R T) itself.
        assert invariants()[2:] == pytest.approx(start[2:], rel=1e-9)
    assert plant.state[pl.S_MA] == 0.0 and plant.state[pl.S_MB] == 0.0


def test_mass_bookkeeping_matches_flow_integral():
    """Isothermal chambers with flow: m(t) - m(0) equals the integrated valve flow."""
    params = rp.default_parameters(polytropic_exponent=1.0)
    plant = pl.NonlinearPlant(params, seed=0)
    packed = plant.packed_parameters

    def masses():
        s = plant.state
        v_a = packed[pl.P_V0A] + packed[pl.P_AREA] * s[pl.S_Y]
        v_b = packed[pl.P_V0B] + packed[pl.P_AREA] * (packed[pl.P_STROKE] - s[pl.S_Y])
        return np.array([s[pl.S_PA] * v_a, s[pl.S_PB] * v_b]) / packed[pl.P_RT]

    m0 = masses()
    for u in np.repeat([0.4, -0.6, 0.3, 0.0], 25):
        plant.step(u, 0.01)
    s = plant.state
    assert masses() - m0 == pytest.approx([s[pl.S_MA], s[pl.S_MB]], rel=1e-7, abs=1e-12)
    assert s[pl.S_MS] > 1e-4  # several grams went through the valve


def test_pressures_stay_within_atmosphere_and_supply():
    """Random +-0.8 V staircases on random rigs, through the end stops.

    Larger commands (2-5 V) slam the carriage into a stop at > 2 m/s; then the closed-off
    chamber is compressed above p_s (up to ~20 % measured) before the valve relieves it.
    That is physics, not an integration error, so this bound is asserted for gentle
    impacts: |u| <= 0.8 V (at most 0.95 m/s measured on these rigs). With the catalogue
    valve's steeper opening, +-1 V took one random rig (k = 1.23) into the stop at 1.25 m/s
    and 1.5 % above p_s; on the former linear valve +-1 V stayed at about 1 m/s.
    """
    rng = np.random.default_rng(11)
    for trial in range(6):
        params = rp.sample_parameters(rng) if trial else rp.default_parameters()
        plant = pl.NonlinearPlant(params, seed=trial)
        for u in np.repeat(rng.uniform(-0.8, 0.8, 30), 10):
            plant.step(u, 0.01)
            s = plant.true_sample()
            for p in (s.pressure_a, s.pressure_b):
                assert params.atmospheric_pressure <= p <= params.supply_pressure
