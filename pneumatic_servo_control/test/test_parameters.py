"""Core tests of the parameter schema, presets, validation and controller building."""

import math

from pneumatic_servo_control.core.absmc import AdaptationOptions
from pneumatic_servo_control.core.controller import OutputFeedbackController
from pneumatic_servo_control.core.estimators import HighGainObserver, ModelKalmanFilter
from pneumatic_servo_control.core.parameters import (
    build_controller, CONTROLLER_PARAMETERS, gains_from_values, options_from_values,
    PARAMETERS_BY_NAME, preset_values, PRESETS, validate_controller_parameters)
import pytest

REQUIRED = (
    ['gains.' + n for n in ('c1', 'c2', 'c3', 'c4', 'k1', 'k2', 'beta1', 'beta2', 'beta3',
                            'lambda')]
    + ['adaptation.' + n for n in ('enabled', 'projection', 'b_min', 'b_max',
                                   'freeze_on_saturation', 'leakage')]
    + ['model.a1', 'model.a2', 'model.a3', 'model.g', 'estimator.type',
       'limits.u_min', 'limits.u_max', 'control.period'])


def test_schema_covers_the_required_names_once():
    names = [spec.name for spec in CONTROLLER_PARAMETERS]
    assert len(names) == len(set(names))
    for name in REQUIRED:
        assert name in names


def test_specs_are_well_formed():
    for spec in CONTROLLER_PARAMETERS:
        assert spec.type in ('double', 'integer', 'bool', 'string'), spec
        assert spec.description, spec
        assert spec.default == PRESETS['default'][spec.name]
        if spec.min is not None and spec.max is not None:
            assert spec.min <= spec.max, spec
    for name in ('estimator.type', 'limits.u_min', 'limits.u_max', 'control.period'):
        assert PARAMETERS_BY_NAME[name].read_only
    for name in ('gains.c1', 'gains.lambda', 'adaptation.enabled', 'adaptation.leakage'):
        assert not PARAMETERS_BY_NAME[name].read_only
    assert PARAMETERS_BY_NAME['estimator.type'].choices == (
        'eso', 'hgo', 'kinematic_kf', 'model_kf', 'model_kf_disturbance')
    assert PARAMETERS_BY_NAME['control.period'].default == 0.01
    assert PARAMETERS_BY_NAME['gains.c3'].unit == 'V s^2/m'


@pytest.mark.parametrize('preset', sorted(PRESETS))
def test_presets_are_complete_and_valid(preset):
    values = preset_values(preset)
    assert set(values) == set(PARAMETERS_BY_NAME)
    assert validate_controller_parameters(values) == []
    assert isinstance(build_controller(values), OutputFeedbackController)


def test_paper_preset_is_the_printed_gains_with_exact_adaptation():
    values = preset_values('paper')
    gains = gains_from_values(values)
    assert (gains.c1, gains.c2, gains.c3, gains.k1, gains.k2) == (60.0, 60.0, 0.01, 1.0, 1.0)
    assert (gains.beta1, gains.beta2, gains.beta3, gains.lam) == (1.0, 1.0, 1.0, 1.0)
    assert gains.c4 > 0.0
    options = options_from_values(values)
    exact = AdaptationOptions.paper_exact()
    assert (options.enabled, options.projection, options.freeze_on_saturation,
            options.leakage) == (exact.enabled, exact.projection, exact.freeze_on_saturation,
                                 exact.leakage)


def test_default_preset_uses_robust_adaptation_and_the_model_kf():
    values = preset_values('default')
    options = options_from_values(values)
    assert options.projection and options.freeze_on_saturation and options.b_min > 0.0
    controller = build_controller(values)
    assert isinstance(controller.estimator, ModelKalmanFilter)
    assert controller.law.b_hat == pytest.approx(1.0 / 1458.0)
    hgo = dict(values, **{'estimator.type': 'hgo'})
    assert isinstance(build_controller(hgo).estimator, HighGainObserver)


def _problems(**changes):
    values = preset_values('default')
    for key, value in changes.items():
        values[key.replace('__', '.')] = value
    return validate_controller_parameters(values)


@pytest.mark.parametrize('changes, fragment', [
    ({'gains__c1': 'fast'}, "gains.c1 = 'fast' must be of type double"),
    ({'gains__c2': math.nan}, 'gains.c2 = nan must be finite'),
    ({'gains__c3': 1e3}, 'gains.c3 = 1000.0 V s^2/m is above the maximum 100.0'),
    ({'gains__k1': -1.0}, 'gains.k1 = -1.0 1/s^2 is below the minimum 0.0'),
    ({'adaptation__enabled': 1}, 'adaptation.enabled = 1 must be of type bool'),
    ({'estimator__type': 'levant'}, "estimator.type = 'levant' is not one of"),
    ({'gains__c1': 1.0, 'gains__c2': 1.0}, 'gains: det Q = c1 c2 c3 + c1 c3 k2'),
    ({'gains__c4': 0.0}, 'gains: c4 = 0 V must be > 0'),
    ({'limits__u_min': 0.0}, 'must satisfy u_min < 0 < u_max'),
    ({'adaptation__b_min': 0.0}, 'adaptation.b_min = 0.0 V s^3/m must be > 0'),
    ({'adaptation__b_min': 2e-3, 'adaptation__b_max': 1e-3},
     'adaptation.b_min = 0.002 must be < adaptation.b_max = 0.001'),
    ({'model__g': 100.0}, 'initial b_hat = 1/model.g = 0.01 V s^3/m is outside'),
    ({'model__g': 0.0}, 'model.g = 0.0 m/(V s^3) must be > 0'),
    ({'estimator__jerk_noise': 0.0}, 'estimator.jerk_noise = 0.0 m^2/s^5 must be > 0'),
])
def test_validation_names_the_parameter_and_the_problem(changes, fragment):
    problems = _problems(**changes)
    assert any(fragment in p for p in problems), problems


def test_missing_and_unknown_names_are_reported():
    values = preset_values('default')
    del values['gains.c1']
    values['gains.c5'] = 1.0
    problems = validate_controller_parameters(values)
    assert "missing parameter 'gains.c1'" in problems
    assert "unknown parameter 'gains.c5'" in problems


def test_integers_are_accepted_for_doubles_but_bools_are_not():
    assert _problems(gains__c1=40) == []
    assert any('must be of type double' in p for p in _problems(gains__c1=True))


def test_build_controller_refuses_an_invalid_set_with_all_reasons():
    values = preset_values('default')
    values.update({'gains.c1': 1.0, 'gains.c2': 1.0, 'limits.u_max': -1.0})
    with pytest.raises(ValueError) as info:
        build_controller(values)
    assert 'det Q' in str(info.value) and 'limits.u_max' in str(info.value)


def test_unknown_preset():
    with pytest.raises(ValueError, match="'fast'.*'default', 'paper', 'smooth'"):
        preset_values('fast')


def test_every_live_gain_has_a_finite_slider_range_that_holds_every_preset():
    """rqt_reconfigure draws a slider over a descriptor's range: 1e15 makes it useless."""
    sentinels = {'adaptation.tau1_radius', 'adaptation.tau2_radius', 'adaptation.tau3_radius'}
    for spec in CONTROLLER_PARAMETERS:
        if spec.type != 'double' or spec.read_only or spec.name in sentinels:
            continue
        assert spec.min is not None and spec.max is not None, spec.name
        assert spec.max <= 1e12, f'{spec.name}: max {spec.max:g}'
        for name, values in PRESETS.items():
            assert spec.min <= values[spec.name] <= spec.max, (name, spec.name)
