"""The valve's static flow against Festo's catalogue curve of the MPYE-5 (6 -> 5 bar)."""

import numpy as np
import pytest

from pneumatic_servo_sim import valve_curve
from pneumatic_servo_sim.core import rig_parameters as rp


def test_the_catalogue_curve_ships_with_the_package():
    volts, percent = valve_curve.load_curve()
    assert len(volts) == 42
    assert (volts[0], volts[-1]) == (0.0, 10.0)
    assert percent[0] == pytest.approx(102.904) and np.all(percent >= 0.0)


def test_default_valve_matches_the_catalogue_within_two_points_rms():
    params = rp.default_parameters()
    volts, percent = valve_curve.load_curve()
    model = valve_curve.static_flow_percent(params, volts)
    rms = np.sqrt(np.mean((model - percent) ** 2))
    assert rms <= 2.0, f'static flow {rms:.2f} %-points RMS from the catalogue curve'
    # The check can fail: the former default valve (one overlap of 0.02, sharp, linear,
    # 1 % leakage, 700 l/min) is 5.6 %-points RMS from the curve.
    former = params.replace(spool_overlap=0.02, spool_overlap_asymmetry=0.0,
                            spool_progressive_width=0.0, port_restriction_ratio=0.0,
                            leakage_fraction=0.01, nominal_flow=700e-3 / 60)
    assert valve_curve.rms_difference(former) == pytest.approx(5.6, abs=0.1)


def test_fitted_crossings_are_the_catalogues():
    # The catalogue's 10 % and 50 % points below the centre (linear between its points) and
    # 50 % above; 10 % above falls in the curve's gap (5.58-7.0 V) and is not checked.
    params = rp.default_parameters()
    assert valve_curve.crossing(params, 10.0, 'below') == pytest.approx(0.69, abs=0.05)
    assert valve_curve.crossing(params, 50.0, 'below') == pytest.approx(2.11, abs=0.06)
    assert valve_curve.crossing(params, 50.0, 'above') == pytest.approx(2.30, abs=0.05)


def test_the_yaml_holds_the_fit():
    fitted, residuals = valve_curve.fit()
    assert np.sqrt(np.mean(residuals ** 2)) <= 2.0
    defaults = rp.default_parameters()
    for name in valve_curve.FIT_NAMES:
        assert defaults[name] == pytest.approx(fitted[name], rel=2e-3, abs=1e-4), name


def test_random_rigs_span_the_catalogue_valve():
    specs = rp.load_parameter_specs()
    defaults = rp.default_parameters()
    for name in valve_curve.FIT_NAMES:
        low, high = specs[name].range
        assert low < defaults[name] < high, name
    rng = np.random.default_rng(7)
    rigs = [rp.sample_parameters(rng) for _ in range(300)]
    for name in ('spool_overlap', 'spool_overlap_asymmetry', 'port_restriction_ratio'):
        values = np.array([rig[name] for rig in rigs])
        assert values.min() < defaults[name] < values.max(), name
    # Every drawn valve keeps its centre closed (the corner capped by the overlaps).
    for rig in rigs:
        assert rig.spool_progressive_width <= rp.max_progressive_width(rig.as_dict()) + 1e-12
    with pytest.raises(ValueError, match='spool_progressive_width'):
        rp.default_parameters(spool_overlap=0.03, spool_overlap_asymmetry=0.0,
                              spool_progressive_width=0.05)
    with pytest.raises(ValueError, match='overlap below'):
        rp.default_parameters(spool_overlap=0.01, spool_overlap_asymmetry=0.02)
