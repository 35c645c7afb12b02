"""Batch of rigs: same physics code as the single plant, bit for bit."""

import numpy as np
import pytest

from pneumatic_servo_sim.core import batch
from pneumatic_servo_sim.core import plant as pl
from pneumatic_servo_sim.core import rig_parameters as rp


def _params(n, seed=3):
    rng = np.random.default_rng(seed)
    return [rp.sample_parameters(rng) for _ in range(n)]


def test_rows_are_bit_identical_to_single_plants():
    params = _params(5)
    params[2] = params[2].replace(friction_model=1, io_delay_steps=1)
    # Fractional I/O delays, alone and on top of a whole sample, and none.
    params[0] = params[0].replace(io_delay=0.0)
    params[1] = params[1].replace(io_delay=0.0043)
    params[3] = params[3].replace(io_delay_steps=1, io_delay=0.01)
    seeds = [10, 11, 12, 13, 14]
    group = batch.BatchPlant(params, seeds, positions=0.2)
    singles = [pl.NonlinearPlant(p, seed=s) for p, s in zip(params, seeds)]
    for plant in singles:
        plant.reset(0.2)
    refs = np.linspace(0.1, 0.35, 5)
    for _ in range(150):
        y_group = group.measure()
        y_single = np.array([plant.measure() for plant in singles])
        assert np.array_equal(y_group, y_single)
        u = np.clip(12.0 * (refs - y_group), -5.0, 5.0)
        group.step(u, 0.01)
        for plant, command in zip(singles, u):
            plant.step(command, 0.01)
    assert np.array_equal(group.states, np.array([plant.state for plant in singles]))
    samples = group.true_samples()
    assert samples.position[4] == singles[4].true_sample().position
    assert samples.t[0] == pytest.approx(1.5)
    pressures = group.measure_pressures()
    assert pressures.shape == (5, 2)


def test_plants_are_independent():
    params = _params(3)
    a = batch.BatchPlant(params, [0, 1, 2])
    b = batch.BatchPlant(params, [0, 1, 2])
    for _ in range(50):
        a.step(np.array([0.5, 0.3, -0.3]), 0.01)
        b.step(np.array([-2.0, 0.3, -0.3]), 0.01)
    assert np.array_equal(a.states[1:], b.states[1:])
    assert not np.array_equal(a.states[0], b.states[0])


def test_shapes_are_checked():
    group = batch.BatchPlant(_params(2), [0, 1])
    assert len(group) == 2
    with pytest.raises(ValueError, match='shape'):
        group.step(np.zeros(3), 0.01)
    with pytest.raises(ValueError, match='finite'):
        group.step(np.array([0.0, np.nan]), 0.01)
    with pytest.raises(ValueError, match='seeds'):
        batch.BatchPlant(_params(2), [0])
    with pytest.raises(ValueError, match='io_delay'):
        group.step(np.zeros(2), 0.5e-3)  # shorter than the default io_delay
    with pytest.raises(ValueError, match='positions'):
        group.reset([0.1, 0.2, 0.3])
