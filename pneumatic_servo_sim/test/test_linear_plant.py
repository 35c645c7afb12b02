"""Core tests of the linear plant (paper eq. 2) and the position sensor."""

import math

import numpy as np
from pneumatic_servo_sim.core import LinearPlant, PlantSample, PositionSensor
import pytest
import scipy.signal

DT = 0.01


def _ideal_sensor():
    return PositionSensor(noise_std=0.0, adc_bits=None, rng=0)


def _step_response(plant, u, steps, start=0.15):
    plant.reset(start)
    states = []
    for _ in range(steps):
        plant.step(u, DT)
        sample = plant.true_sample()
        states.append((sample.position, sample.velocity, sample.acceleration))
    return np.array(states)


def test_step_response_matches_lsim_of_eq2():
    plant = LinearPlant(sensor=_ideal_sensor())
    states = _step_response(plant, 0.1, 100)
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1217.0, -30.0]])
    system = scipy.signal.StateSpace(a, np.array([[0.0], [0.0], [1458.0]]), np.eye(3),
                                     np.zeros((3, 1)))
    t = np.arange(101) * DT
    _, _, expected = scipy.signal.lsim(system, np.full(t.size, 0.1), t, X0=[0.15, 0.0, 0.0],
                                       interp=False)
    np.testing.assert_allclose(states, expected[1:], rtol=1e-9, atol=1e-12)


def test_step_response_matches_closed_form_velocity():
    # x2'' = a2 x2 + a3 x2' + g u from rest: x2 = (g u/-a2)(1 - e^(-z w t)(cos wd t
    # + z w / wd sin wd t)), with w^2 = 1217, 2 z w = 30 (underdamped).
    plant = LinearPlant(sensor=_ideal_sensor())
    states = _step_response(plant, 0.1, 50)
    wn = math.sqrt(1217.0)
    sigma = 15.0
    wd = math.sqrt(wn ** 2 - sigma ** 2)
    t = np.arange(1, 51) * DT
    steady = 1458.0 * 0.1 / 1217.0
    velocity = steady * (1 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)))
    np.testing.assert_allclose(states[:, 1], velocity, rtol=1e-9, atol=1e-12)


def test_steady_velocity_per_volt_is_g_over_a2():
    plant = LinearPlant(sensor=_ideal_sensor())
    states = _step_response(plant, 0.1, 100, start=0.1)
    assert states[-1, 1] / 0.1 == pytest.approx(1458.0 / 1217.0, rel=1e-6)
    assert 1458.0 / 1217.0 == pytest.approx(1.2, abs=0.01)


def test_end_stops_clamp_position_and_stop_the_carriage():
    plant = LinearPlant(sensor=_ideal_sensor())
    states = _step_response(plant, 1.0, 100, start=0.3)
    assert states[-1, 0] == 0.45 and states[-1, 1] == 0.0 and states[-1, 2] == 0.0
    states = _step_response(plant, -1.0, 100, start=0.1)
    assert states[-1, 0] == 0.0 and states[-1, 1] == 0.0


def test_input_saturates_at_the_valve_range():
    high = _step_response(LinearPlant(sensor=_ideal_sensor()), 50.0, 5)
    full = _step_response(LinearPlant(sensor=_ideal_sensor()), 5.0, 5)
    np.testing.assert_array_equal(high, full)
    with pytest.raises(ValueError, match='finite'):
        LinearPlant().step(math.nan, DT)


def test_zoh_matrices_are_cached():
    plant = LinearPlant()
    assert plant.discretise(DT) is plant.discretise(DT)


def test_true_sample_has_no_pressures():
    plant = LinearPlant()
    plant.reset(0.2, velocity=0.1)
    sample = plant.true_sample()
    assert isinstance(sample, PlantSample)
    assert (sample.t, sample.position, sample.velocity) == (0.0, 0.2, 0.1)
    assert math.isnan(sample.pressure_a) and math.isnan(sample.pressure_b)


def test_sensor_quantises_to_the_adc_step_and_clips_to_the_span():
    sensor = PositionSensor(noise_std=0.0, rng=0)
    lsb = 0.45 / 4096
    assert sensor.lsb == pytest.approx(lsb)
    for y in (0.0, 0.1234567, 0.225, 0.3999):
        value = sensor.measure(y)
        assert abs(value - y) <= lsb / 2 + 1e-15
        assert (value / lsb) == pytest.approx(round(value / lsb), abs=1e-9)
    assert sensor.measure(-0.01) == 0.0
    assert sensor.measure(0.5) == pytest.approx(4095 * lsb)


def test_sensor_noise_level_and_linearity_error():
    sensor = PositionSensor(rng=1)
    errors = np.array([sensor.measure(0.2) - 0.2 for _ in range(20000)])
    expected = math.sqrt(0.05e-3 ** 2 + (0.45 / 4096) ** 2 / 12)
    assert np.std(errors) == pytest.approx(expected, rel=0.1)
    bent = PositionSensor(noise_std=0.0, adc_bits=None, linearity_error=1e-4, rng=0)
    assert bent.measure(0.225) == pytest.approx(0.225 + 1e-4, abs=1e-15)
    assert bent.measure(0.0) == pytest.approx(0.0, abs=1e-15)


def test_same_seed_same_measurements_bit_for_bit():
    def readings(seed):
        plant = LinearPlant(seed=seed)
        plant.reset(0.225)
        out = []
        for k in range(300):
            out.append(plant.measure())
            plant.step(0.2 * math.sin(0.05 * k), DT)
        return out

    assert readings(42) == readings(42)
    assert readings(42) != readings(43)
