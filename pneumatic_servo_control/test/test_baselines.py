"""The five baseline laws: their derivations checked numerically, options, validation.

Oracles independent of the implementation: the closed-loop error dynamics each design
promises (backstepping: z1' = z2 - c1 z1, z2' = -z1 - c2 z2 + z3, z3' = -z2 - c3 z3 with
the model exact; Lyapunov: V' = -sum c_i z_i^2 with the adaptive laws; Slotine SMC:
s' = -ks1 sat(s/phi)) are checked by integrating the exact third-order plant a short time
with the law's command held and differentiating numerically.
"""

import math

import numpy as np
import pytest

from pneumatic_servo_control.core.absmc import AdaptationOptions
from pneumatic_servo_control.core.baselines import (BASELINE_LAWS, Boubakir21Law, Bone16Law,
                                                    Nguyen14Law, Ren11Law, Ren12Law)
from pneumatic_servo_control.core.parameters import (baseline_gains_from_values,
                                                     baseline_violations, build_controller,
                                                     PAPER_VALUES, preset_values,
                                                     validate_controller_parameters)
from pneumatic_servo_control.core.references import ReferenceSample, SineReference

A1, A2, A3, G = 0.0, -1217.0, -30.0, 1458.0
NO_ADAPT = AdaptationOptions(enabled=False, projection=False, freeze_on_saturation=False)
WIDE = {'u_min': -1e6, 'u_max': 1e6}  # no saturation in the derivative checks


def _rhs(x, u):
    return np.array([x[1], x[2], A1 * x[0] + A2 * x[1] + A3 * x[2] + G * u])


def _advance(x, u, h, substeps=200):
    """RK4 of the exact linear model with u held."""
    x = np.array(x, dtype=float)
    dt = h / substeps
    for _ in range(substeps):
        k1 = _rhs(x, u)
        k2 = _rhs(x + 0.5 * dt * k1, u)
        k3 = _rhs(x + 0.5 * dt * k2, u)
        k4 = _rhs(x + dt * k3, u)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _errors(c1, c2, x, r):
    """Backstepping errors recomputed here from their definitions (notes §3.2)."""
    z1 = x[0] - r.position
    alpha1 = r.velocity - c1 * z1
    z2 = x[1] - alpha1
    alpha1_dot = r.acceleration - c1 * (x[1] - r.velocity)
    alpha2 = -z1 - c2 * z2 + alpha1_dot
    return np.array([z1, z2, x[2] - alpha2])


REF = SineReference()
STATES = [(0.23, 0.05, -0.4), (0.30, -0.12, 0.9), (0.21, 0.2, 0.1)]


def _gains(cls, **values):
    return cls.make_gains(**values)


@pytest.mark.parametrize('cls', [Ren11Law, Ren12Law])
@pytest.mark.parametrize('x0', STATES)
def test_backstepping_error_dynamics_with_the_exact_model(cls, x0):
    c = (20.0, 30.0, 40.0)
    if cls is Ren11Law:
        gains = _gains(cls, c1=c[0], c2=c[1], c3=c[2], gamma=1.0, **{'lambda': 1.0})
    else:
        gains = _gains(cls, c1=c[0], c2=c[1], c3=c[2], beta0=1.0, beta1=1.0, beta2=1.0,
                       **{'lambda': 1.0})
    law = cls(gains, NO_ADAPT, a1=A1, a2=A2, a3=A3, g=G, **WIDE)
    t0, h = 1.3, 1e-6
    r0 = REF.evaluate(t0)
    out = law.step(x0, r0, 0.01)
    z0 = _errors(c[0], c[1], x0, r0)
    assert np.allclose([out.z1, out.z2, out.z3], z0)
    x1 = _advance(x0, out.u, h)
    z_dot = (_errors(c[0], c[1], x1, REF.evaluate(t0 + h)) - z0) / h
    expected = np.array([z0[1] - c[0] * z0[0], -z0[0] - c[1] * z0[1] + z0[2],
                         -z0[1] - c[2] * z0[2]])
    assert np.allclose(z_dot, expected, rtol=1e-4, atol=1e-4 * np.max(np.abs(expected)))


def _lyapunov(law, cls, gains, z, theta_hat, rho_hat):
    theta = np.array([A1, A2, A3])
    v = 0.5 * float(np.dot(z, z))
    if cls is Ren11Law:
        v += float(np.sum((theta - theta_hat) ** 2)) / (2.0 * gains.gamma)
        v += G * (1.0 / G - rho_hat) ** 2 / (2.0 * getattr(gains, 'lambda'))
    else:
        betas = np.array([gains.beta0, gains.beta1, gains.beta2])
        v += float(np.sum((theta - theta_hat) ** 2 / (2.0 * betas)))
        v += (G - rho_hat) ** 2 / (2.0 * getattr(gains, 'lambda'))
    return v


@pytest.mark.parametrize('cls', [Ren11Law, Ren12Law])
def test_adaptive_laws_make_the_lyapunov_function_decrease_as_designed(cls):
    """With wrong initial estimates, V' = -c1 z1^2 - c2 z2^2 - c3 z3^2 (notes §3.2-3.3)."""
    c = (20.0, 30.0, 40.0)
    if cls is Ren11Law:
        gains = _gains(cls, c1=c[0], c2=c[1], c3=c[2], gamma=50.0, **{'lambda': 1e-9})
    else:
        gains = _gains(cls, c1=c[0], c2=c[1], c3=c[2], beta0=20.0, beta1=30.0, beta2=40.0,
                       **{'lambda': 500.0})
    options = AdaptationOptions(enabled=True, projection=False, freeze_on_saturation=False)
    # The law's estimates start from a wrong model (a2 -20 %, a3 +50 %, g -30 %).
    law = cls(gains, options, a1=A1, a2=0.8 * A2, a3=1.5 * A3, g=0.7 * G, **WIDE)
    x0 = np.array(STATES[1])
    t0, h = 2.1, 1e-6
    r0 = REF.evaluate(t0)
    theta0, rho0 = law._theta, law._rho
    out = law.step(x0, r0, h)  # Euler step of the estimates over h
    theta1, rho1 = law._theta, law._rho
    z0 = _errors(c[0], c[1], x0, r0)
    v0 = _lyapunov(law, cls, gains, z0, np.array(theta0), rho0)
    x1 = _advance(x0, out.u, h)
    z1 = _errors(c[0], c[1], x1, REF.evaluate(t0 + h))
    v1 = _lyapunov(law, cls, gains, z1, np.array(theta1), rho1)
    v_dot = (v1 - v0) / h
    expected = -(c[0] * z0[0] ** 2 + c[1] * z0[1] ** 2 + c[2] * z0[2] ** 2)
    assert expected < 0.0
    assert v_dot == pytest.approx(expected, rel=2e-3)


def test_bone16_sliding_variable_obeys_the_reaching_law_with_the_exact_model():
    gains = _gains(Bone16Law, **{'lambda': 30.0, 'ks1': 50.0, 'phi': 2.0})
    law = Bone16Law(gains, NO_ADAPT, n2=-A3, n1=-A2, n0=-A1, m0=G, **WIDE)
    for x0 in STATES:
        t0, h = 0.7, 1e-6
        r0 = REF.evaluate(t0)
        out = law.step(x0, r0, 0.01)
        x1 = _advance(x0, out.u, h)
        r1 = REF.evaluate(t0 + h)
        lam = 30.0

        def s_of(x, r):
            return ((x[2] - r.acceleration) + 2 * lam * (x[1] - r.velocity)
                    + lam ** 2 * (x[0] - r.position))

        s0 = s_of(x0, r0)
        assert out.s == pytest.approx(s0)
        s_dot = (s_of(x1, r1) - s0) / h
        expected = -50.0 * min(max(s0 / 2.0, -1.0), 1.0)
        assert s_dot == pytest.approx(expected, rel=1e-3, abs=1e-3)


def test_bone16_normalised_surface_puts_phi_in_metres():
    literal = Bone16Law(_gains(Bone16Law, **{'lambda': 50.0, 'ks1': 100.0, 'phi': 1e-3}),
                        NO_ADAPT, **WIDE)
    scaled = Bone16Law(_gains(Bone16Law, **{'lambda': 50.0, 'ks1': 100.0, 'phi': 1e-3}),
                       NO_ADAPT, normalised_surface=True, **WIDE)
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.0, acceleration=0.0, jerk=0.0)
    x = (0.2 + 0.5e-3, 0.0, 0.0)  # 0.5 mm error: s = lambda^2 e = 1.25 m/s^2
    # literal: s/phi = 1250 -> saturated switching term; normalised: s/lambda^2/phi = 0.5.
    # u = [n0 y - ks1 sat(.)] / m0 with n0 = 0 and every other term 0 at this state.
    assert literal.step(x, ref, 0.01).u == pytest.approx(-100.0 * 1.0 / 5531.3, abs=1e-12)
    assert scaled.step(x, ref, 0.01).u == pytest.approx(-100.0 * 0.5 / 5531.3, abs=1e-12)


def test_nguyen14_is_a_three_level_relay_on_the_pressure_acceleration():
    gains = _gains(Nguyen14Law, omega=50.0, xi=1.0, ks2=1.56, delta=1.0)
    law = Nguyen14Law(gains, NO_ADAPT, mass=2.0, piston_area=4.9e-4, viscous=60.0)
    assert law.uses_pressures
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.1, acceleration=0.0, jerk=0.0)
    # At the reference, with the pressures balanced against viscous friction: s = 0.
    balanced = 60.0 * 0.1 / 4.9e-4
    out = law.step((0.2, 0.1, 99.0), ref, 0.01, (5e5 + balanced, 5e5))
    assert out.s == pytest.approx(0.0, abs=1e-9) and out.u == 0.0
    # The estimator's acceleration (99 m/s^2) is ignored: the pressures give it.
    ahead = law.step((0.2 + 1e-3, 0.1, 0.0), ref, 0.01, (5e5 + balanced, 5e5))
    assert ahead.s == pytest.approx(2500.0 * 1e-3) and ahead.u == -1.56
    behind = law.step((0.2 - 1e-3, 0.1, 0.0), ref, 0.01, (5e5 + balanced, 5e5))
    assert behind.u == 1.56
    inside = law.step((0.2 + 0.3e-3, 0.1, 0.0), ref, 0.01, (5e5 + balanced, 5e5))
    assert inside.s == pytest.approx(0.75) and inside.u == 0.0  # |s| <= delta
    with pytest.raises(ValueError, match='chamber pressures'):
        law.step((0.2, 0.1, 0.0), ref, 0.01, (0.0, 0.0))
    estimator = Nguyen14Law(gains, NO_ADAPT, acceleration_source='estimator')
    assert not estimator.uses_pressures
    assert estimator.step((0.2, 0.1, 2.0), ref, 0.01).s == pytest.approx(2.0)


def test_boubakir21_sigma_modification_pulls_the_pid_gains_to_zero_on_the_surface():
    gains = _gains(Boubakir21Law, beta1=1.0, beta2=3.0, beta3=3.0, k0=20.0, k=4.0, eta0=5.0,
                   sigma=0.1)
    law = Boubakir21Law(gains, AdaptationOptions(enabled=True, projection=False,
                                                 freeze_on_saturation=False), **WIDE)
    law._theta = [2.0, -1.0, 0.5]
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.0, acceleration=0.0, jerk=0.0)
    out = law.step((0.2, 0.0, 0.0), ref, 0.01)  # e = e' = e'' = xi = 0: s = 0
    assert out.s == 0.0 and out.u == 0.0
    assert np.allclose(law.tau_hat, np.array([2.0, -1.0, 0.5]) * (1.0 - 0.01 * 5.0 * 0.1))
    # Off the surface the update is eta0 s psi: the P gain grows with s e > 0.
    law.reset_estimates()
    out = law.step((0.2 - 1e-3, 0.0, 0.0), ref, 0.01)  # e = +1 mm
    assert out.s == pytest.approx(3.0 * 400.0 * 1e-3)
    assert law.tau_hat[0] == pytest.approx(0.01 * 5.0 * out.s * 1e-3)
    assert out.u == pytest.approx(4.0 * out.s / 1458.0)


@pytest.mark.parametrize('kind', ['ren11', 'ren12', 'boubakir21'])
def test_adaptive_baselines_freeze_their_estimates_while_saturated(kind):
    values = preset_values('default')  # freeze_on_saturation on (the paper preset: off)
    assert values['adaptation.freeze_on_saturation']
    values['controller.type'] = kind
    values['nguyen14.acceleration_source'] = 'estimator'
    controller = build_controller(values)
    law = controller.law
    law._theta = [1.0 if math.isfinite(v) else v for v in law._theta]
    before = (list(law._theta), law._rho)
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.0, acceleration=0.0, jerk=0.0)
    out = law.step((0.3, 0.0, 0.0), ref, 0.01)  # 100 mm off: saturates
    assert out.saturated and not out.adapted
    assert list(law._theta) == before[0]
    assert law._rho == before[1] or (math.isnan(law._rho) and math.isnan(before[1]))
    # Unsaturated, the same law adapts.
    out = law.step((0.2001, 0.0, 0.0), ref, 0.01)
    assert not out.saturated and out.adapted and list(law._theta) != before[0]


@pytest.mark.parametrize('kind', ['nguyen14', 'bone16'])
def test_fixed_baselines_report_no_estimates(kind):
    values = _with(kind, **{'nguyen14.acceleration_source': 'estimator'})
    law = build_controller(values).law
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.0, acceleration=0.0, jerk=0.0)
    out = law.step((0.2005, 0.0, 0.0), ref, 0.01)
    assert not out.adapted and np.all(np.isnan(out.tau_hat))


@pytest.mark.parametrize('kind', sorted(BASELINE_LAWS))
def test_bumpless_transfer_bounds_the_jump_of_a_gain_change(kind):
    values = preset_values('tuned')
    values['controller.type'] = kind
    values['nguyen14.acceleration_source'] = 'estimator'
    values['bumpless.steps'] = 10
    controller = build_controller(values)
    law = controller.law
    ref = ReferenceSample(t=0.0, position=0.2, velocity=0.0, acceleration=0.0, jerk=0.0)
    x = (0.2005, 0.0, 0.0)
    u0 = law.step(x, ref, 0.01).u
    changed = dict(values)
    for name in law.GAINS:
        key = f'{kind}.{name}'
        if name in ('k', 'ks1', 'ks2', 'c3', 'lambda') and changed[key] > 0:
            changed[key] = changed[key] * 0.5 if name != 'ks2' else changed[key] * 0.3
    law.configure(baseline_gains_from_values(kind, changed), law.options, 10)
    u1 = law.step(x, ref, 0.01).u
    assert abs(u1 - u0) <= (law.u_max - law.u_min) / 10 + 1e-12


def _with(kind, **changes):
    values = preset_values('default')
    values['controller.type'] = kind
    values.update(changes)
    return values


@pytest.mark.parametrize('kind, changes, fragment', [
    ('ren11', {'ren11.c2': 0.0}, 'ren11.c2 = 0.0 must be > 0'),
    ('ren12', {'ren12.c1': 150.0}, 'beyond what control.period'),
    ('bone16', {'bone16.lambda': 120.0}, 'bone16.lambda = 120.0 1/s is beyond'),
    ('bone16', {'bone16.phi': 0.0}, 'bone16.phi = 0.0 must be > 0'),
    ('nguyen14', {'nguyen14.ks2': 3.0}, 'nguyen14.ks2 = 3.0 V must be > 0 and within'),
    ('boubakir21', {'boubakir21.beta1': 10.0}, 'not Hurwitz'),
    ('boubakir21', {'boubakir21.k': 0.0}, 'boubakir21.k = 0.0 1/s must be > 0'),
])
def test_destabilising_baseline_parameters_are_refused_with_the_reason(kind, changes,
                                                                       fragment):
    problems = validate_controller_parameters(_with(kind, **changes))
    assert any(fragment in p for p in problems), problems
    # The same values are not checked for a controller that is not selected.
    assert baseline_violations(_with('absmc', **changes)) == []


@pytest.mark.parametrize('preset', ['default', 'paper', 'tuned'])
@pytest.mark.parametrize('kind', sorted(BASELINE_LAWS))
def test_presets_are_valid_for_every_controller(preset, kind):
    assert validate_controller_parameters(_with(kind) if preset == 'default' else
                                          {**preset_values(preset),
                                           'controller.type': kind}) == []


def test_paper_preset_holds_the_printed_values():
    values = preset_values('paper')
    for name, value in PAPER_VALUES.items():
        assert values[name] == value
    assert values['bone16.m0'] == 5531.3 and values['boubakir21.k0'] == 20.0
    # The default preset replaces [16]'s printed model by the nominal one.
    assert preset_values('default')['bone16.m0'] == 1458.0
