"""Friction core: Stribeck curve, LuGre steady state and pre-sliding, static stick band."""

import pytest
import scipy.integrate

from pneumatic_servo_sim.core import friction
from pneumatic_servo_sim.core import plant as pl
from pneumatic_servo_sim.core import rig_parameters as rp

FC, FS, VS, S0, S1, S2 = 20.0, 30.0, 0.02, 2e5, 400.0, 60.0


def test_stribeck_curve_limits():
    assert friction.stribeck_curve(0.0, FC, FS, VS) == FS
    assert friction.stribeck_curve(1.0, FC, FS, VS) == pytest.approx(FC, abs=1e-12)
    assert friction.stribeck_curve(-VS, FC, FS, VS) == pytest.approx(FC + 10.0 / 2.718281828)


@pytest.mark.parametrize('v', [-0.3, -0.01, 0.004, 0.2])
def test_lugre_steady_sliding_is_stribeck_plus_viscous(v):
    g = friction.stribeck_curve(v, FC, FS, VS)
    z_ss = g / S0 * (1 if v > 0 else -1)
    force, z_dot = friction.lugre(v, z_ss, FC, FS, VS, S0, S1, S2)
    assert z_dot == pytest.approx(0.0, abs=1e-12)
    assert force == pytest.approx((g if v > 0 else -g) + S2 * v, rel=1e-12)


def test_lugre_at_rest_is_a_spring():
    force, z_dot = friction.lugre(0.0, 1e-4, FC, FS, VS, S0, S1, S2)
    assert (force, z_dot) == (S0 * 1e-4, 0.0)


def test_lugre_stiff_rate():
    assert friction.lugre_stiff_rate(0.5, FC, FS, VS, S0) == pytest.approx(S0 * 0.5 / FC)
    assert friction.lugre_stiff_rate(0.0, FC, FS, VS, S0) == 0.0


def test_static_model_sticks_below_breakaway_and_slides_above():
    args = (FC, FS, VS, S2, 2.0, 1e-3, 1e-3)
    assert friction.static_friction(0.0, 25.0, *args) == 25.0
    assert friction.static_friction(0.0, -40.0, *args) == -FS
    assert friction.static_friction(0.5, 0.0, *args) == pytest.approx(FC + S2 * 0.5)
    assert friction.friction_force(friction.VISCOUS, 0.5, 0.0, 99.0, *args[:3], S0, S1,
                                   *args[3:]) == (S2 * 0.5, 0.0)


def _ramp_run(model, peak, mass=2.0):
    """Free mass with friction only; external force ramped 0 -> peak over 1 s, held 1 s."""

    def rhs(t, x):
        force = peak * min(t, 1.0)
        f_f, z_dot = friction.friction_force(model, x[1], x[2], force, FC, FS, VS, S0, S1, S2,
                                             mass, 1e-3, 1e-3)
        return [x[1], (force - f_f) / mass, z_dot]

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 2.0), [0.0, 0.0, 0.0], method='LSODA',
                                    rtol=1e-8, atol=1e-10, max_step=1e-3)
    return sol.y[0, -1], sol.y[1, -1]


@pytest.mark.parametrize('model', [friction.LUGRE, friction.STATIC])
def test_stiction_holds_below_breakaway_force(model):
    """A force slowly raised to 0.9 F_s and held: the mass comes to rest after pre-sliding
    (LuGre: 0.36 mm, more than F / sigma_0 = 0.14 mm because the bristle law softens near
    F_s); raised to 1.1 F_s it breaks away and slides for metres."""
    for peak in (0.9 * FS, -0.9 * FS):
        position, velocity = _ramp_run(model, peak)
        assert abs(position) < 0.5e-3
        assert abs(velocity) < 1e-5
    assert _ramp_run(model, 1.1 * FS)[0] > 0.1


def _load_run(model, load):
    """Carriage at mid-stroke, valve closed, a constant load force from t = 0, 1 s."""
    params = rp.default_parameters(friction_model=model, load_force=load)
    plant = pl.NonlinearPlant(params, seed=0)
    for _ in range(100):
        plant.step(0.0, 0.01)
    return plant.true_sample().position - 0.225


@pytest.mark.parametrize('model', [friction.LUGRE, friction.STATIC])
def test_stiction_holds_the_carriage_in_the_plant(model):
    """15 N applied at once: held (< 0.2 mm); 45 N > F_s: it slides.

    A load applied as a step below F_s can still slip with LuGre: the bristle spring
    (316 rad/s, damping ratio 0.36) overshoots past F_s (measured: 2.2 mm at 25 N). After
    breaking away the carriage travels until the pneumatic spring (2 n p0 A^2 / V ~ 2.6
    kN/m) and the Coulomb level balance the load: (45 - 20) N / 2.6 kN/m ~ 10 mm.
    """
    assert abs(_load_run(model, 15.0)) < 0.2e-3
    assert abs(_load_run(model, -15.0)) < 0.2e-3
    assert _load_run(model, 45.0) > 3e-3
