"""Identification of the paper's eq. 2 from sampled data (simulator now, rig later)."""

import numpy as np
import pytest
import scipy.signal

from pneumatic_servo_sim.core import identification as ident
from pneumatic_servo_sim.core import plant as pl
from pneumatic_servo_sim.core import rig_parameters as rp
from pneumatic_servo_sim.core.linear import LinearPlant

# Printed in the paper for ref. [16] (Bone & Ning), read as a1 = 0, a2 = -n1, a3 = -n2,
# 1/b = m0 (notes §1.1).
REF16 = {'a2': -218.43, 'a3': -29.5, 'g': 5531.3}


def test_discretisation_is_exact_zoh():
    ad, bd = ident.discretise(0.0, -1217.0, -30.0, 1458.0, 0.01)
    a = np.array([[0, 1, 0], [0, 0, 1], [0, -1217.0, -30.0]])
    b = np.array([[0.0], [0.0], [1458.0]])
    system = (a, b, np.eye(3), np.zeros((3, 1)))
    ad_ref, bd_ref, *_ = scipy.signal.cont2discrete(system, 0.01, method='zoh')
    assert np.allclose(ad, ad_ref, rtol=1e-12, atol=1e-14)
    assert np.allclose(bd, bd_ref[:, 0], rtol=1e-12, atol=1e-14)


def test_recovers_a_linear_plant_from_noisy_closed_loop_data():
    plant = LinearPlant(a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0, seed=1)
    record = ident.run_identification_experiment(plant, duration=20.0)
    model = ident.identify_linear_model(record.t, record.u, record.y)
    assert model.a2 == pytest.approx(-1217.0, rel=0.01)
    assert model.a3 == pytest.approx(-30.0, rel=0.03)
    assert model.g == pytest.approx(1458.0, rel=0.01)
    assert model.b == pytest.approx(1.0 / model.g)
    assert model.fit_percent > 99.0
    assert model.free_run_fit_percent > 95.0
    with_a1 = ident.identify_linear_model(record.t, record.u, record.y, fit_a1=True)
    assert abs(with_a1.a1) < 1.0
    assert with_a1.a2 == pytest.approx(-1217.0, rel=0.01)


def test_identifies_the_nonlinear_rig_and_the_model_fits():
    """Measured (seed 1, defaults, M = 2 kg): a2 = -1398, a3 = -87, g = 1221, velocity
    gain 0.87 m/s/V, fit 84.5 %; for M = 10 kg a2 = -259, a3 = -14, g = 218 against ref.
    [16]'s a2 = -218.43, a3 = -29.5, 1/b = 5531.3 (its gain fits no consistent unit)."""
    # On the former valve (0.1 V overlap), for which the experiment was designed: its 0.3 V
    # dither and 10 V/m loop stay inside the catalogue valve's dead band (0.35 / 0.6 V), where
    # it identifies no usable model (g ~ 0 at M = 2 kg; 0.7-0.9 V dithers gave fits of
    # 29-60 %): an experiment for that valve is open work.
    results = {}
    for mass in (2.0, 10.0):
        plant = pl.NonlinearPlant(rp.default_parameters(moving_mass=mass, **rp.FORMER_VALVE),
                                  seed=1)
        record = ident.run_identification_experiment(plant, duration=30.0)
        model = ident.identify_linear_model(record.t, record.u, record.y)
        results[mass] = model
        assert model.a2 < 0.0 and model.a3 < 0.0 and model.g > 0.0
        assert 0.6 < model.velocity_gain < 1.4
        assert model.fit_percent > 75.0
        # The model's simulated response over the fit windows tracks the data closely.
        assert model.rmse < 8e-3
        print(f'M = {mass} kg: a2 = {model.a2:.1f}, a3 = {model.a3:.1f}, g = {model.g:.1f}, '
              f'fit = {model.fit_percent:.1f} %, free run = {model.free_run_fit_percent:.1f} %'
              f'; ref [16]: {REF16}')
    assert results[10.0].a2 == pytest.approx(REF16['a2'], rel=0.4)
    assert results[10.0].g < REF16['g'] / 10.0
    assert results[2.0].natural_frequency > 2.0 * results[10.0].natural_frequency


def test_model_simulation_uses_the_identified_coefficients():
    model = ident.IdentifiedModel(0.0, -1000.0, -40.0, 1000.0, 1e-3, 0.0, 0.0, 0.0, 0.01,
                                  300, 1.0, 0, (0.0,) * 4)
    y = model.simulate(np.ones(300))
    assert y[-1] - y[-2] == pytest.approx(model.velocity_gain * 0.01, rel=1e-3)
    assert model.damping_ratio == pytest.approx(40.0 / (2.0 * np.sqrt(1000.0)))


def test_bad_records_are_rejected():
    t = np.arange(200) * 0.01
    with pytest.raises(ValueError, match='equal length'):
        ident.identify_linear_model(t, np.zeros(199), np.zeros(200))
    with pytest.raises(ValueError, match='uniformly'):
        ident.identify_linear_model(t ** 2, np.zeros(200), np.zeros(200))
    with pytest.raises(ValueError, match='at least'):
        ident.identify_linear_model(t[:50], np.zeros(50), np.zeros(50))
