"""Core tests of the state estimators on simulated position samples."""

import math

import numpy as np
from pneumatic_servo_control.core.estimators import (
    HighGainObserver, KinematicKalmanFilter, make_estimator, ModelKalmanFilter)
from pneumatic_servo_control.core.references import SineReference
from pneumatic_servo_sim.core import LinearPlant, PositionSensor
import pytest

DT = 0.01


def _open_loop_run(sensor, steps=1500):
    """Drive the default linear plant with a zero-mean voltage; return y, true x, u."""
    plant = LinearPlant(sensor=sensor)
    plant.reset(0.225)
    t = np.arange(steps) * DT
    u = 0.15 * np.sin(math.pi * t) + 0.05 * np.sin(2.3 * math.pi * t)
    measured, true = np.empty(steps), np.empty((steps, 3))
    for k in range(steps):
        sample = plant.true_sample()
        true[k] = (sample.position, sample.velocity, sample.acceleration)
        measured[k] = plant.measure()
        plant.step(u[k], DT)
    return measured, true, u


def _estimate(estimator, measured, u):
    estimator.reset(measured[0])
    out = np.empty((measured.size, 3))
    previous = 0.0
    for k, y in enumerate(measured):
        out[k] = estimator.update(y, previous, DT)
        previous = u[k]
    return out


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_model_kf_velocity_beats_raw_difference_noiseless_then_noisy():
    clean, true, u = _open_loop_run(PositionSensor(noise_std=0.0, adc_bits=None, rng=0))
    est = _estimate(ModelKalmanFilter(), clean, u)
    settled = slice(100, None)
    assert _rms(est[settled, 1] - true[settled, 1]) < 1e-4  # < 0.1 mm/s with exact data
    assert _rms(est[settled, 2] - true[settled, 2]) < 1e-2

    noisy, true, u = _open_loop_run(PositionSensor(rng=5))
    raw_velocity = np.diff(noisy) / DT  # backward difference: velocity at the later sample
    raw_velocity_error = _rms(raw_velocity[99:] - true[100:, 1])
    raw_acceleration_error = _rms(np.diff(noisy, 2)[98:] / DT ** 2 - true[100:, 2])
    assert raw_velocity_error > 5e-3  # about 8 mm/s of noise
    assert raw_acceleration_error > 1.0  # about 1.4 m/s^2: useless
    # A trusted model (small jerk noise): the velocity error is a fraction of the raw one.
    trusted = _estimate(ModelKalmanFilter(jerk_noise=1.0), noisy, u)
    assert _rms(trusted[settled, 1] - true[settled, 1]) < 0.25 * raw_velocity_error
    assert _rms(trusted[settled, 2] - true[settled, 2]) < 0.05
    # The default jerk noise (100 m^2/s^5) follows the data more, for robustness to model
    # error: still better than differences, most of all in acceleration.
    default = _estimate(ModelKalmanFilter(), noisy, u)
    assert _rms(default[settled, 1] - true[settled, 1]) < 0.8 * raw_velocity_error
    assert _rms(default[settled, 2] - true[settled, 2]) < 0.3 * raw_acceleration_error


def _sine_measurements(seed, steps=1000):
    reference = SineReference()
    sensor = PositionSensor(rng=seed)
    t = np.arange(steps) * DT
    truth = reference.evaluate(t)
    measured = np.array([sensor.measure(y) for y in truth.position])
    return measured, truth


@pytest.mark.parametrize('estimator', [KinematicKalmanFilter(), HighGainObserver()],
                         ids=['kinematic_kf', 'hgo'])
def test_kinematic_estimators_converge_on_a_sine(estimator):
    measured, truth = _sine_measurements(seed=9)
    est = _estimate(estimator, measured, np.zeros(measured.size))
    settled = slice(300, None)
    # The sine has 263 mm/s and 413 mm/s^2 peaks; after 3 s the errors are a few percent.
    assert _rms(est[settled, 0] - truth.position[settled]) < 2e-4
    assert _rms(est[settled, 1] - truth.velocity[settled]) < 1e-2
    assert _rms(est[settled, 2] - truth.acceleration[settled]) < 0.15
    # Starting at rest against a reference at full speed, the early error is larger.
    assert abs(est[0, 1] - truth.velocity[0]) > 0.2


def test_zoh_hold_of_the_high_gain_observer_lags_half_a_sample():
    measured, truth = _sine_measurements(seed=9)
    settled = slice(300, None)
    foh = _estimate(HighGainObserver(hold='foh'), measured, np.zeros(measured.size))
    zoh = _estimate(HighGainObserver(hold='zoh'), measured, np.zeros(measured.size))
    foh_error = _rms(foh[settled, 0] - truth.position[settled])
    zoh_error = _rms(zoh[settled, 0] - truth.position[settled])
    # Half a sample at up to 0.26 m/s: about 0.9 mm rms over a sine period.
    assert 0.5e-3 < zoh_error < 1.5e-3 and foh_error < 0.1e-3


def test_van_loan_matches_closed_form_for_a_pure_integrator_chain():
    model = ModelKalmanFilter(a1=0.0, a2=0.0, a3=0.0, g=1.0, jerk_noise=3.0)
    kinematic = KinematicKalmanFilter(jerk_noise=3.0)
    f_model, g_model, q_model = model._matrices(DT)
    f_kin, _, q_kin = kinematic._matrices(DT)
    np.testing.assert_allclose(f_model, f_kin, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q_model, q_kin, rtol=1e-9, atol=1e-22)
    np.testing.assert_allclose(g_model, [DT ** 3 / 6, DT ** 2 / 2, DT], rtol=1e-12)


def test_discretisation_is_cached_per_dt():
    kf = ModelKalmanFilter()
    assert kf._matrices(DT) is kf._matrices(DT)
    assert kf._matrices(0.005) is not kf._matrices(DT)


def test_measurement_variance_includes_quantisation():
    kf = ModelKalmanFilter(sigma_y=0.05e-3, lsb=0.45 / 4096)
    assert kf.measurement_variance == pytest.approx(0.05e-3 ** 2 + (0.45 / 4096) ** 2 / 12)


def test_make_estimator_names_and_errors():
    assert isinstance(make_estimator('model_kf'), ModelKalmanFilter)
    assert isinstance(make_estimator('kinematic_kf', jerk_noise=2.0), KinematicKalmanFilter)
    assert make_estimator('hgo', epsilon=0.05).epsilon == 0.05
    with pytest.raises(ValueError, match=r"'levant'.*'hgo', 'kinematic_kf', 'model_kf'"):
        make_estimator('levant')
    with pytest.raises(ValueError, match='jerk_noise'):
        ModelKalmanFilter(jerk_noise=0.0)
