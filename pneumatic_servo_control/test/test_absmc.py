"""Core tests of the ABSMC law: hand-computed outputs, Theorem 1, adaptation options."""

import dataclasses
import math

import numpy as np
from pneumatic_servo_control.core.absmc import (
    AbsmcGains, AbsmcLaw, AdaptationOptions, GainError, q_matrix, theorem1_violations)
from pneumatic_servo_control.core.references import ReferenceSample
import pytest

PAPER_GAINS = AbsmcGains(c1=60.0, c2=60.0, c3=0.01, c4=0.005, k1=1.0, k2=1.0,
                         beta1=1.0, beta2=1.0, beta3=1.0, lam=1.0)
HAND_GAINS = AbsmcGains(c1=3.0, c2=5.0, c3=0.7, c4=0.05, k1=2.0, k2=4.0,
                        beta1=2.0, beta2=4.0, beta3=5.0, lam=10.0)
HAND_STATE = (0.21, 0.15, -0.3)
HAND_REF = ReferenceSample(t=0.0, position=0.2, velocity=0.1, acceleration=0.5, jerk=-0.2)
NO_ROBUST = AdaptationOptions(enabled=True, projection=False, freeze_on_saturation=False)


def _hand_law(options=NO_ROBUST, **limits):
    # Nominal model a = (0, -100, -10), g = 500: b_hat0 = 0.002, tau_hat0 = (0, -0.2, -0.02).
    return AbsmcLaw(HAND_GAINS, options, a1=0.0, a2=-100.0, a3=-10.0, g=500.0, **limits)


def test_law_matches_hand_computation():
    # By hand, eqs. 3, 7, 12, 14, 16 with x = (0.21, 0.15, -0.3), ym = (0.2, 0.1, 0.5, -0.2):
    # z1 = 0.01; alpha1 = 0.1 - 3*0.01 = 0.07; z2 = 0.15 - 0.07 = 0.08
    # alpha1_dot = 0.5 - 3*(0.15 - 0.1) = 0.35; alpha2 = 0.35 - 5*0.08 - 0.01 = -0.06
    # z3 = -0.3 + 0.06 = -0.24
    # alpha2_dot = -0.2 - 3*(-0.3 - 0.5) - 5*(-0.3 - 0.35) - (0.15 - 0.1) = 5.4
    # s = 2*0.01 + 4*0.08 - 0.24 = 0.10
    # u = -0.002*2*0.05 - 0.002*4*(-0.65) - (0*0.21 - 0.2*0.15 - 0.02*(-0.3))
    #     + 0.002*5.4 - 0.7*0.1 - 0.05*1
    #   = -0.0002 + 0.0052 + 0.024 + 0.0108 - 0.07 - 0.05 = -0.0802
    law = _hand_law()
    out = law.step(HAND_STATE, HAND_REF, 0.01)
    assert out.z1 == pytest.approx(0.01, abs=1e-15)
    assert out.alpha1 == pytest.approx(0.07, abs=1e-15)
    assert out.z2 == pytest.approx(0.08, abs=1e-15)
    assert out.alpha1_dot == pytest.approx(0.35, abs=1e-15)
    assert out.alpha2 == pytest.approx(-0.06, abs=1e-15)
    assert out.z3 == pytest.approx(-0.24, abs=1e-15)
    assert out.alpha2_dot == pytest.approx(5.4, abs=1e-14)
    assert out.s == pytest.approx(0.10, abs=1e-15)
    assert out.u_unsat == pytest.approx(-0.0802, abs=1e-15)
    assert out.u == out.u_unsat and not out.saturated
    assert out.b_hat == pytest.approx(0.002)
    np.testing.assert_allclose(out.tau_hat, [0.0, -0.2, -0.02], atol=1e-17)


def test_adaptation_matches_hand_computed_euler_step():
    # Eq. 17 at the state above, dt = 0.01:
    # tau1' = 0.1*0.21/2 = 0.0105; tau2' = 0.1*0.15/4 = 0.00375; tau3' = 0.1*(-0.3)/5 = -0.006
    # b' = (2*0.05 + 4*(-0.65) - 5.4) * 0.1 / 10 = -0.079
    law = _hand_law()
    law.step(HAND_STATE, HAND_REF, 0.01)
    np.testing.assert_allclose(law.tau_hat, [1.05e-4, -0.2 + 3.75e-5, -0.02 - 6e-5],
                               rtol=0.0, atol=1e-15)
    assert law.b_hat == pytest.approx(0.002 - 0.00079, abs=1e-15)
    law.reset_estimates()
    assert law.b_hat == pytest.approx(0.002)
    np.testing.assert_allclose(law.tau_hat, [0.0, -0.2, -0.02], atol=1e-17)


def test_saturation_clips_and_flags():
    law = _hand_law(u_min=-0.05, u_max=0.05)
    out = law.step(HAND_STATE, HAND_REF, 0.01)
    assert out.saturated and out.u == -0.05
    assert out.u_unsat == pytest.approx(-0.0802, abs=1e-15)


def test_paper_gains_are_accepted():
    assert theorem1_violations(PAPER_GAINS) == []
    assert np.all(np.linalg.eigvalsh(q_matrix(PAPER_GAINS)) > 0.0)


def test_broken_det_q_is_rejected_with_its_numbers():
    gains = dataclasses.replace(PAPER_GAINS, c1=1.0, c2=1.0)
    # det Q = 0.01 + 0.01 - 0.25 - 0.0025 = -0.2325
    problems = theorem1_violations(gains)
    assert len(problems) == 1
    assert problems[0].startswith('det Q = c1 c2 c3 + c1 c3 k2 - c1/4 - c3 k1^2/4 = -0.2325')
    assert 'must be > 0' in problems[0] and 'c1=1' in problems[0] and 'c3=0.01' in problems[0]


@pytest.mark.parametrize('field, value, fragment', [
    ('c1', math.nan, 'c1 = nan must be finite'),
    ('lam', math.inf, 'lambda = inf must be finite'),
    ('c4', -0.1, 'c4 = -0.1 V must be > 0'),
    ('beta2', 0.0, 'beta2 = 0 m^3/(V s^3) must be > 0'),
    ('k1', -1.0, 'k1 = -1 1/s^2 must be > 0'),
])
def test_non_finite_and_non_positive_gains_are_rejected(field, value, fragment):
    problems = theorem1_violations(dataclasses.replace(PAPER_GAINS, **{field: value}))
    assert any(fragment in p for p in problems), problems


def test_sylvester_minors_agree_with_eigenvalues():
    rng = np.random.default_rng(20160412)
    agree = 0
    accepted = 0
    for _ in range(3000):
        c1, c2, c3, k1, k2 = np.exp(rng.uniform(np.log(1e-3), np.log(1e2), 5))
        signs = rng.choice([1.0, -1.0], size=5, p=[0.9, 0.1])
        c1, c2, c3, k1, k2 = (float(v) for v in np.array([c1, c2, c3, k1, k2]) * signs)
        gains = AbsmcGains(c1=c1, c2=c2, c3=c3, c4=1.0, k1=k1, k2=k2,
                           beta1=1.0, beta2=1.0, beta3=1.0, lam=1.0)
        q = q_matrix(gains)
        eig = np.linalg.eigvalsh(q)
        if np.min(np.abs(eig)) < 1e-9 * np.max(np.abs(eig)):
            continue  # too close to the boundary for either test to be meaningful
        positive_definite = bool(np.all(eig > 0.0))
        # The leading-minor part of the reasons must agree with the eigenvalues exactly.
        minor_problems = [p for p in theorem1_violations(gains)
                          if p.startswith(('Q11', '2x2 minor', 'det Q'))]
        assert (not minor_problems) == positive_definite, (gains, eig, minor_problems)
        assert np.linalg.det(q) == pytest.approx(
            c1 * c2 * c3 + c1 * c3 * k2 - c1 / 4 - c3 * k1 ** 2 / 4, rel=1e-9, abs=1e-12)
        agree += 1
        accepted += positive_definite and min(c1, c2, c3, k1, k2) > 0.0
    assert agree > 2500 and 100 < accepted < agree - 100


def test_fingerprint_is_stable_and_value_sensitive():
    same = AbsmcGains(**PAPER_GAINS.as_dict())
    assert same.fingerprint() == PAPER_GAINS.fingerprint()
    assert len(PAPER_GAINS.fingerprint()) == 12
    int(PAPER_GAINS.fingerprint(), 16)
    assert dataclasses.replace(PAPER_GAINS, c4=0.006).fingerprint() != PAPER_GAINS.fingerprint()


def test_set_gains_failure_keeps_previous_gains():
    law = AbsmcLaw(PAPER_GAINS)
    bad = dataclasses.replace(PAPER_GAINS, c1=1.0, c2=1.0)
    with pytest.raises(GainError, match='det Q'):
        law.set_gains(bad)
    assert law.gains is PAPER_GAINS
    good = dataclasses.replace(PAPER_GAINS, c1=40.0, c2=40.0)
    law.set_gains(good)
    assert law.gains is good
    with pytest.raises(GainError):
        AbsmcLaw(bad)
    assert issubclass(GainError, ValueError)


def _excite(law, steps, seed=1):
    """Drive the law with random states and references; return the b_hat history."""
    rng = np.random.default_rng(seed)
    history = []
    for _ in range(steps):
        x = rng.normal(0.0, [0.1, 0.3, 3.0])
        ref = ReferenceSample(0.0, *rng.normal(0.0, [0.1, 0.3, 3.0, 10.0]))
        law.step(x, ref, 0.01)
        history.append(law.b_hat)
    return np.array(history)


def test_projection_keeps_b_hat_in_bounds():
    options = AdaptationOptions(projection=True, b_min=5e-4, b_max=1e-3,
                                freeze_on_saturation=False)
    history = _excite(AbsmcLaw(PAPER_GAINS, options), 500)
    assert np.all(history >= 5e-4) and np.all(history <= 1e-3)
    assert history.min() == 5e-4 or history.max() == 1e-3  # the bounds were actually hit
    free = _excite(AbsmcLaw(PAPER_GAINS, AdaptationOptions.paper_exact()), 500)
    assert free.min() < 5e-4 or free.max() > 1e-3


def test_freeze_on_saturation_stops_adaptation():
    frozen = _hand_law(dataclasses.replace(NO_ROBUST, freeze_on_saturation=True),
                       u_min=-0.05, u_max=0.05)
    out = frozen.step(HAND_STATE, HAND_REF, 0.01)
    assert out.saturated and not out.adapted
    assert frozen.b_hat == pytest.approx(0.002)
    np.testing.assert_allclose(frozen.tau_hat, [0.0, -0.2, -0.02], atol=1e-17)
    moving = _hand_law(NO_ROBUST, u_min=-0.05, u_max=0.05)
    assert moving.step(HAND_STATE, HAND_REF, 0.01).adapted
    assert moving.b_hat != pytest.approx(0.002)


def test_disabled_adaptation_keeps_initial_estimates():
    law = _hand_law(AdaptationOptions(enabled=False))
    law.step(HAND_STATE, HAND_REF, 0.01)
    assert law.b_hat == pytest.approx(0.002)


def test_leakage_pulls_estimates_back_to_initial_values():
    law = _hand_law(dataclasses.replace(NO_ROBUST, leakage=2.0))
    law.step(HAND_STATE, HAND_REF, 0.01)
    b_offset = law.b_hat - 0.002
    # On the reference (x = ym, ym', ym'') every error and s are 0: only leakage acts.
    on_ref = (HAND_REF.position, HAND_REF.velocity, HAND_REF.acceleration)
    for _ in range(50):
        out = law.step(on_ref, HAND_REF, 0.01)
    assert out.s == 0.0
    assert law.b_hat - 0.002 == pytest.approx(b_offset * (1.0 - 2.0 * 0.01) ** 50, rel=1e-9)


def test_options_are_checked_and_paper_exact_is_plain_eq17():
    exact = AdaptationOptions.paper_exact()
    assert exact.enabled and not exact.projection and not exact.freeze_on_saturation
    assert exact.leakage == 0.0
    with pytest.raises(ValueError, match='b_min'):
        AdaptationOptions(projection=True, b_min=0.0)
    with pytest.raises(ValueError, match='b_max'):
        AdaptationOptions(projection=True, b_min=1e-3, b_max=1e-4)
    with pytest.raises(ValueError, match='leakage'):
        AdaptationOptions(leakage=-1.0)
    with pytest.raises(ValueError, match='outside the projection bounds'):
        AbsmcLaw(PAPER_GAINS, AdaptationOptions(b_min=1e-2, b_max=2e-2), g=1458.0)
    with pytest.raises(ValueError, match='u_min < 0 < u_max'):
        AbsmcLaw(PAPER_GAINS, u_min=0.1, u_max=1.0)


def test_tau_bounds_clip_the_estimates():
    options = dataclasses.replace(NO_ROBUST, tau_min=(-1e-5, -1.0, -1.0),
                                  tau_max=(1e-5, 1.0, 1.0))
    law = _hand_law(options)
    law.step(HAND_STATE, HAND_REF, 0.01)
    assert law.tau_hat[0] == 1e-5


def test_non_finite_state_is_refused():
    law = _hand_law()
    with pytest.raises(ValueError, match='non-finite'):
        law.step((math.nan, 0.0, 0.0), HAND_REF, 0.01)


def test_diverged_estimates_are_reported_not_applied():
    law = _hand_law()
    law._rho = math.inf  # the template keeps b_hat as rho
    with pytest.raises(ValueError, match='diverged'):
        law.step(HAND_STATE, HAND_REF, 0.01)
