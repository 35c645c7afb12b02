"""Core tests of the disturbance-state estimators (model_kf_disturbance, eso)."""

import math

import numpy as np
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.estimators import (ESTIMATORS, KinematicKalmanFilter,
                                                     make_estimator, ModelKalmanFilter)
from pneumatic_servo_control.core.estimators_augmented import (
    current_observer_gain, DisturbanceKalmanFilter, ExtendedStateObserver, kalman_correct,
    kalman_predict)
from pneumatic_servo_control.core.parameters import (build_controller, estimator_from_values,
                                                     validate_controller_parameters)
from pneumatic_servo_control.core.references import make_reference
from pneumatic_servo_control.schema.controller import ESTIMATOR_TYPES, preset_values
from pneumatic_servo_sim.core import LinearPlant, PositionSensor
from pneumatic_servo_sim.plant_factory import make_plant
import pytest

DT = 0.01
OFFSET_V = 0.1  # the valve's null offset the estimators do not know
G = 1458.0


def _offset_run(sensor, steps=1500):
    """
    The nominal third-order model with an input offset, driven by a zero-mean excitation.

    The plant adds OFFSET_V to what it is given; the estimators are told the command
    ``u = excitation - OFFSET_V``, so that the plant moves with the zero-mean excitation
    (as a loop that has compensated the offset would) and stays inside its stroke.
    Returns the samples, the true states and the commands the estimators see.
    """
    plant = LinearPlant(u_offset=OFFSET_V, sensor=sensor)
    plant.reset(0.225)
    t = np.arange(steps) * DT
    command = 0.15 * np.sin(math.pi * t) + 0.05 * np.sin(2.3 * math.pi * t) - OFFSET_V
    measured, true = np.empty(steps), np.empty((steps, 3))
    for k in range(steps):
        sample = plant.true_sample()
        true[k] = (sample.position, sample.velocity, sample.acceleration)
        measured[k] = plant.measure()
        plant.step(command[k], DT)
    return measured, true, command


def _estimate(estimator, measured, command):
    estimator.reset(measured[0])
    out, disturbance = np.empty((measured.size, 3)), np.empty(measured.size)
    previous = 0.0
    for k, y in enumerate(measured):
        out[k] = estimator.update(y, previous, DT)
        disturbance[k] = getattr(estimator, 'disturbance', math.nan)
        previous = command[k]
    return out, disturbance


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def _exact():
    return PositionSensor(noise_std=0.0, adc_bits=None, rng=0)


SETTLED = slice(300, None)


def test_disturbance_kf_estimates_the_offset_and_removes_the_bias():
    clean, true, command = _offset_run(_exact())
    est, d = _estimate(DisturbanceKalmanFilter(), clean, command)
    assert d[-1] == pytest.approx(OFFSET_V, abs=1e-6)
    assert _rms(est[SETTLED, 1] - true[SETTLED, 1]) < 1e-6
    assert _rms(est[SETTLED, 2] - true[SETTLED, 2]) < 1e-4
    # model_kf on the same data is biased by the offset it cannot represent.
    biased, _ = _estimate(ModelKalmanFilter(), clean, command)
    assert _rms(biased[SETTLED, 1] - true[SETTLED, 1]) > 5e-3

    # With noise: a trusted model (jerk noise 1 m^2/s^5) against model_kf's, as in
    # test_estimators.py; the offset alone costs model_kf most of its accuracy.
    noisy, true, command = _offset_run(PositionSensor(rng=5))
    est, d = _estimate(DisturbanceKalmanFilter(jerk_noise=1.0), noisy, command)
    biased, _ = _estimate(ModelKalmanFilter(jerk_noise=1.0), noisy, command)
    assert abs(np.mean(d[SETTLED]) - OFFSET_V) < 0.005
    velocity, acceleration = (_rms(est[SETTLED, i] - true[SETTLED, i]) for i in (1, 2))
    assert velocity < 6e-3 and acceleration < 0.3  # m/s, m/s^2
    assert velocity < 0.2 * _rms(biased[SETTLED, 1] - true[SETTLED, 1])
    assert acceleration < 0.25 * _rms(biased[SETTLED, 2] - true[SETTLED, 2])
    # The default jerk noise (100) follows the data more: noisier, still unbiased.
    est, d = _estimate(DisturbanceKalmanFilter(), noisy, command)
    biased, _ = _estimate(ModelKalmanFilter(), noisy, command)
    assert abs(np.mean(d[SETTLED]) - OFFSET_V) < 0.005
    assert (_rms(est[SETTLED, 1] - true[SETTLED, 1])
            < 0.6 * _rms(biased[SETTLED, 1] - true[SETTLED, 1]))


@pytest.mark.parametrize('model_assisted', [True, False], ids=['model_assisted', 'pure'])
def test_eso_estimates_the_total_disturbance(model_assisted):
    clean, true, command = _offset_run(_exact())
    bandwidth = 70.0 if model_assisted else 150.0
    eso = ExtendedStateObserver(bandwidth=bandwidth, model_assisted=model_assisted)
    est, f = _estimate(eso, clean, command)
    # What the model misses: g d, plus the model's own terms when it is not kept.
    total = G * OFFSET_V + (0.0 if model_assisted else -1217.0 * true[:, 1] - 30.0 * true[:, 2])
    if model_assisted:
        # A constant disturbance is estimated exactly (an integrator in the observer).
        assert f[-1] / G == pytest.approx(OFFSET_V, abs=1e-9)
        assert _rms(est[SETTLED, 1] - true[SETTLED, 1]) < 1e-9
        assert _rms(est[SETTLED, 2] - true[SETTLED, 2]) < 1e-7
    else:
        # A moving one with a lag: a few percent of its swing at this bandwidth.
        assert _rms(f[SETTLED] - total[SETTLED]) < 0.1 * np.ptp(total[SETTLED])
        assert _rms(est[SETTLED, 1] - true[SETTLED, 1]) < 0.01 * np.ptp(true[SETTLED, 1])

    noisy, true, command = _offset_run(PositionSensor(rng=5))
    est, f = _estimate(ExtendedStateObserver(bandwidth=bandwidth, model_assisted=model_assisted),
                       noisy, command)
    velocity, acceleration = (_rms(est[SETTLED, i] - true[SETTLED, i]) for i in (1, 2))
    if model_assisted:
        assert velocity < 8e-3 and acceleration < 0.3  # m/s, m/s^2
        assert abs(np.mean(f[SETTLED]) / G - OFFSET_V) < 0.005
    else:
        assert velocity < 0.02 and acceleration < 2.0


def test_eso_gain_places_every_pole_at_the_bandwidth():
    for bandwidth, assisted in ((30.0, True), (70.0, True), (100.0, False)):
        eso = ExtendedStateObserver(bandwidth=bandwidth, model_assisted=assisted)
        phi, _, gain = eso._matrices(DT)
        error_dynamics = phi - np.outer(gain, phi[0])  # (I - L H) phi
        beta = math.exp(-bandwidth * DT)
        np.testing.assert_allclose(np.poly(error_dynamics), np.poly([beta] * 4), atol=1e-9)
    # The observer of a double integrator with both poles at 0 (dead-beat), by hand:
    # phi = [[1, T], [0, 1]], H phi = [1, T]; (I - L H) phi nilpotent gives L = [1, 1/T].
    np.testing.assert_allclose(current_observer_gain(np.array([[1.0, DT], [0.0, 1.0]]), 0.0),
                               [1.0, 1.0 / DT], rtol=1e-12)


def test_disturbance_kf_discretisation_matches_closed_form():
    kf = DisturbanceKalmanFilter(a1=0.0, a2=0.0, a3=0.0, g=2.0, jerk_noise=3.0,
                                 disturbance_noise=0.0)
    f, g, qd = kf._matrices(DT)
    t = DT
    np.testing.assert_allclose(f, [[1, t, t * t / 2, 2 * t ** 3 / 6], [0, 1, t, 2 * t * t / 2],
                                   [0, 0, 1, 2 * t], [0, 0, 0, 1]], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(g, [2 * t ** 3 / 6, 2 * t * t / 2, 2 * t, 0.0], rtol=1e-12)
    _, _, q_kinematic = KinematicKalmanFilter(jerk_noise=3.0)._matrices(DT)
    np.testing.assert_allclose(qd[:3, :3], q_kinematic, rtol=1e-9, atol=1e-22)
    np.testing.assert_allclose(qd[3], 0.0, atol=1e-22)
    assert kf._matrices(DT) is kf._matrices(DT)


def test_disturbance_kf_with_a_pinned_zero_disturbance_is_model_kf():
    noisy, _, command = _offset_run(PositionSensor(rng=2), steps=400)
    pinned = DisturbanceKalmanFilter(disturbance_noise=0.0,
                                     initial_std=(0.01, 0.01, 0.1, 1e-15))
    ours, d = _estimate(pinned, noisy, command)
    theirs, _ = _estimate(ModelKalmanFilter(), noisy, command)
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(d)) < 1e-12


@pytest.mark.parametrize('name', ['model_kf_disturbance', 'eso'])
def test_reset_and_call_sequence_like_the_others(name):
    estimator = make_estimator(name)
    noisy, _, command = _offset_run(PositionSensor(rng=4), steps=200)
    first, first_d = _estimate(estimator, noisy, command)
    again, again_d = _estimate(estimator, noisy, command)  # reset() restores everything
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first_d, again_d)
    # The first update after a reset only corrects: the command is not used.
    estimator.reset(0.2)
    a = estimator.update(0.2001, 5.0, DT)
    estimator.reset(0.2)
    b = estimator.update(0.2001, -5.0, DT)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (3,)
    a[:] = 99.0  # the returned array is a copy
    np.testing.assert_array_equal(estimator.state, b)
    estimator.reset(0.3)
    np.testing.assert_array_equal(estimator.state, [0.3, 0.0, 0.0])
    assert estimator.disturbance == 0.0


def test_pure_step_functions_do_not_touch_their_inputs():
    x, p = np.array([1.0, 2.0, 3.0, 4.0]), np.diag([1.0, 2.0, 3.0, 4.0])
    f, g, q = np.eye(4) * 1.5, np.ones(4), np.eye(4) * 0.1
    copies = [a.copy() for a in (x, p, f, g, q)]
    x1, p1 = kalman_predict(x, p, f, g, q, 0.5)
    np.testing.assert_allclose(x1, 1.5 * x + 0.5)
    x2, p2 = kalman_correct(x1, p1, 0.0, 0.01)
    for before, now in zip(copies, (x, p, f, g, q)):
        np.testing.assert_array_equal(before, now)
    np.testing.assert_allclose(p2, p2.T, rtol=1e-14)
    assert p2[0, 0] < min(p1[0, 0], 0.01)


def test_registry_schema_and_parameters_build_them():
    assert {'model_kf_disturbance', 'eso'} <= set(ESTIMATORS) == set(ESTIMATOR_TYPES)
    values = preset_values('default')
    assert values['estimator.type'] == 'model_kf'  # the default is unchanged
    values.update({'estimator.type': 'model_kf_disturbance', 'estimator.jerk_noise': 7.0,
                   'estimator.disturbance_noise': 0.5})
    assert validate_controller_parameters(values) == []
    kf = estimator_from_values(values)
    assert isinstance(kf, DisturbanceKalmanFilter)
    assert (kf.jerk_noise, kf.disturbance_noise) == (7.0, 0.5)
    assert kf.a_matrix[2, 3] == values['model.g']
    values.update({'estimator.type': 'eso', 'estimator.eso_bandwidth': 55.0,
                   'estimator.eso_model_assisted': False})
    assert validate_controller_parameters(values) == []
    eso = estimator_from_values(values)
    assert (eso.bandwidth, eso.model_assisted, eso.g) == (55.0, False, values['model.g'])
    values['estimator.eso_bandwidth'] = 0.0
    assert any('estimator.eso_bandwidth' in p for p in validate_controller_parameters(values))
    with pytest.raises(ValueError, match='bandwidth'):
        ExtendedStateObserver(bandwidth=-1.0)
    with pytest.raises(ValueError, match='disturbance_noise'):
        DisturbanceKalmanFilter(disturbance_noise=-1.0)
    with pytest.raises(ValueError, match='initial_std'):
        DisturbanceKalmanFilter(initial_std=(0.01, 0.01, 0.1))


@pytest.mark.parametrize('name', ['model_kf_disturbance', 'eso'])
def test_absmc_closed_loop_on_the_rig_simulator(name):
    """The tuned ABSMC on the nominal nonlinear rig: tracks, and the estimates follow.

    On the rig the preset was tuned on (``rig.valve: former``, no I/O delay; 0.44 / 0.46 mm
    measured). On the nominal rig now (the valve fitted to Festo's curve, 1.2 ms delay) the
    same gains give 1.72 / 2.66 mm: they were not tuned for its wider, asymmetric dead band.
    """
    values = {**preset_values('tuned'), 'estimator.type': name}
    plant = make_plant({'model': 'nonlinear', 'seed': 0, 'rig.valve': 'former',
                        'rig.io_delay': 0.0})
    result = run_closed_loop(build_controller(values), plant, make_reference('sine'), 20.0)
    assert result.fault == '' and result.estimator == name
    assert result.rmse_mm < 1.5
    inside = result.t >= 5.0
    error = result.x_hat[inside] - result.true_state[inside]
    assert _rms(error[:, 1]) < 0.03  # m/s; the sine's peak velocity is 0.26 m/s
    assert _rms(error[:, 2]) < 5.0  # m/s^2
