"""The controller's parameters, described once: names, types, defaults, units, ranges.

ROS parameter descriptors, validation of proposed changes, the YAML defaults and the README
table are all derived from :data:`CONTROLLER_PARAMETERS`; nothing here imports ROS.

Presets (:data:`PRESETS`), measured with :func:`pneumatic_servo_bringup.offline.run_closed_loop`
on the default :class:`LinearPlant` (M = 2 kg linearisation, 12-bit ADC, 0.05 mm noise),
10 ms period, position-only feedback through the model Kalman filter, RMSE of
measured - reference over [5, 20) s, seeds 0, 1, 2:

``'default'`` -- SI-tuned gains c1 = c2 = 40 1/s, c3 = 0.01 V s^2/m, c4 = 0.005 V,
k1 = 1 1/s^2, k2 = 1 1/s; slow adaptation (beta1 = beta2 = 10, beta3 = 1e4, lambda = 1e8 in
SI) with projection of b_hat to [2e-4, 3.5e-3] V s^3/m (the 0.6-10 kg range of moving mass),
freezing while saturated and leakage 0.01 1/s towards the identified values.

- sine (signal 1): 0.085 / 0.088 / 0.088 mm; s_curve (rise_return): 0.073 / 0.076 / 0.076 mm;
  multi_sine (A3 = A1/5): 0.081 / 0.086 / 0.083 mm. On this plant the figure is close to the
  sensor's own noise (0.05 mm electrical plus 0.032 mm quantisation rms); the 0-5 s start
  transient (the sine starts at full speed from rest) peaks at about 7 mm.
- Robustness checked on mismatched plants with the 2 kg nominal model kept in the law and the
  filter: 0.6 kg 0.11-0.13 mm, 10 kg 0.14-0.19 mm; with a 0.05 V valve null offset 2.4 mm
  (5.3 mm with adaptation off: tau1_hat acts as the missing integral action).
- Faster adaptation is not safe here: with lambda <= 1e7 or beta3 <= 1e3 the estimates,
  driven by estimated (not true) x2 and x3, drift and the 10 kg case loses stability; c3 = 0.02
  also loses the 10 kg case. Kinematic estimators (kinematic KF, HGO) destabilise these gains
  (RMSE 50-100 mm, valve saturated most of the time), as DESIGN.md §5 predicted.

``'paper'`` -- the printed gains c1 = c2 = 60, c3 = 0.01, k1 = k2 = 1, beta1..3 = lambda = 1,
taken as SI numbers; c4, never given in the paper, set to 0.005 V (about two steps of a 12-bit
0-10 V DAC, the smallest switching term that is not lost in the output quantisation); eq. 17
exactly as printed (no projection, no freezing, no leakage). It does not work in SI: the first
Euler step of eq. 17 takes b_hat from 6.9e-4 to about 3e2 V s^3/m (it ends near 5e5), the
command flips between the +-2 V limits at every sample from t = 0.01 s, the carriage stays
within 1.5 mm of its start, and the RMSE is about 118 mm (sine), 80-95 mm (s_curve, seed
dependent) and 48 mm (multi_sine). The same gains with adaptation disabled track to
0.074-0.077 mm on all three signals; with the default robust options but beta = lambda = 1
they still fail (b_hat pinned at b_max, RMSE 100-230 mm): the slow adaptation gains, not
the robust options alone, are what makes the default preset work.
"""

import dataclasses
import math
import numbers

from .absmc import AbsmcGains, AbsmcLaw, AdaptationOptions, theorem1_violations
from .controller import OutputFeedbackController
from .estimators import ESTIMATOR_TYPES, make_estimator


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One controller parameter.

    Attributes:
        name: full ROS parameter name, e.g. 'gains.c1'.
        type: 'double', 'integer', 'bool' or 'string'.
        default: value of the 'default' preset.
        unit: SI unit ('' if dimensionless or not a number).
        description: one line, unit included.
        min: inclusive lower bound, or None.
        max: inclusive upper bound, or None.
        read_only: True when the value cannot change while the node runs.
        choices: allowed values (strings), or None.

    """

    name: str
    type: str
    default: object
    unit: str
    description: str
    min: float = None
    max: float = None
    read_only: bool = False
    choices: tuple = None


_DEFAULT_PRESET = {
    'gains.c1': 40.0,
    'gains.c2': 40.0,
    'gains.c3': 0.01,
    'gains.c4': 0.005,
    'gains.k1': 1.0,
    'gains.k2': 1.0,
    'gains.beta1': 10.0,
    'gains.beta2': 10.0,
    'gains.beta3': 1.0e4,
    'gains.lambda': 1.0e8,
    'adaptation.enabled': True,
    'adaptation.projection': True,
    'adaptation.b_min': 2.0e-4,
    'adaptation.b_max': 3.5e-3,
    'adaptation.freeze_on_saturation': True,
    'adaptation.leakage': 0.01,
    'model.a1': 0.0,
    'model.a2': -1217.0,
    'model.a3': -30.0,
    'model.g': 1458.0,
    'estimator.type': 'model_kf',
    'estimator.jerk_noise': 100.0,
    'estimator.sigma_y': 0.05e-3,
    'estimator.lsb': 0.45 / 4096,
    'estimator.hgo_epsilon': 0.04,
    'limits.u_min': -2.0,
    'limits.u_max': 2.0,
    'control.period': 0.01,
}

_PAPER_PRESET = dict(_DEFAULT_PRESET)
_PAPER_PRESET.update({
    'gains.c1': 60.0,
    'gains.c2': 60.0,
    'gains.c3': 0.01,
    'gains.c4': 0.005,
    'gains.k1': 1.0,
    'gains.k2': 1.0,
    'gains.beta1': 1.0,
    'gains.beta2': 1.0,
    'gains.beta3': 1.0,
    'gains.lambda': 1.0,
    'adaptation.enabled': True,
    'adaptation.projection': False,
    'adaptation.freeze_on_saturation': False,
    'adaptation.leakage': 0.0,
})

#: Named complete parameter sets (see the module docstring for what each one does).
PRESETS = {'default': _DEFAULT_PRESET, 'paper': _PAPER_PRESET}

_BIG = 1.0e15


def _spec(name, type_, unit, description, min_=None, max_=None, read_only=False,
          choices=None):
    return ParamSpec(name=name, type=type_, default=_DEFAULT_PRESET[name], unit=unit,
                     description=description, min=min_, max=max_, read_only=read_only,
                     choices=choices)


#: Every parameter of the controller node, in declaration order.
CONTROLLER_PARAMETERS = (
    _spec('gains.c1', 'double', '1/s', 'backstepping gain c1 of alpha1 (eq. 7), 1/s',
          0.0, 1000.0),
    _spec('gains.c2', 'double', '1/s', 'backstepping gain c2 of alpha2 (eq. 12), 1/s',
          0.0, 1000.0),
    _spec('gains.c3', 'double', 'V s^2/m', 'sliding feedback c3 of eq. 16, V s^2/m',
          0.0, 100.0),
    _spec('gains.c4', 'double', 'V', 'switching gain c4 of eq. 16 (not given in the paper), V',
          0.0, 5.0),
    _spec('gains.k1', 'double', '1/s^2', 'sliding-surface weight k1 on z1 (eq. 14), 1/s^2',
          0.0, 1.0e6),
    _spec('gains.k2', 'double', '1/s', 'sliding-surface weight k2 on z2 (eq. 14), 1/s',
          0.0, 1.0e3),
    _spec('gains.beta1', 'double', 'm^3/(V s)', 'adaptation gain beta1 of tau1_hat (eq. 17), '
          'm^3/(V s)', 0.0, _BIG),
    _spec('gains.beta2', 'double', 'm^3/(V s^3)', 'adaptation gain beta2 of tau2_hat '
          '(eq. 17), m^3/(V s^3)', 0.0, _BIG),
    _spec('gains.beta3', 'double', 'm^3/(V s^5)', 'adaptation gain beta3 of tau3_hat '
          '(eq. 17), m^3/(V s^5)', 0.0, _BIG),
    _spec('gains.lambda', 'double', 'm^3/(V s^7)', 'adaptation gain lambda of b_hat (eq. 17), '
          'm^3/(V s^7)', 0.0, _BIG),
    _spec('adaptation.enabled', 'bool', '', 'integrate the adaptive law (eq. 17)'),
    _spec('adaptation.projection', 'bool', '',
          'keep b_hat in [b_min, b_max] (not in the paper)'),
    _spec('adaptation.b_min', 'double', 'V s^3/m', 'lower projection bound of b_hat '
          '(> 0: Assumption 1), V s^3/m', 0.0, 1.0),
    _spec('adaptation.b_max', 'double', 'V s^3/m', 'upper projection bound of b_hat, V s^3/m',
          0.0, 1.0),
    _spec('adaptation.freeze_on_saturation', 'bool', '',
          'hold the estimates while the command is saturated (not in the paper)'),
    _spec('adaptation.leakage', 'double', '1/s', 'sigma-modification towards the initial '
          'estimates, 1/s (0 = off; not in the paper)', 0.0, 100.0),
    _spec('model.a1', 'double', '1/s^3', 'nominal a1 of eq. 2 (initial tau_hat, Kalman '
          'model), 1/s^3', -1.0e6, 1.0e6, read_only=True),
    _spec('model.a2', 'double', '1/s^2', 'nominal a2 of eq. 2, 1/s^2', -1.0e6, 1.0e6,
          read_only=True),
    _spec('model.a3', 'double', '1/s', 'nominal a3 of eq. 2, 1/s', -1.0e4, 1.0e4,
          read_only=True),
    _spec('model.g', 'double', 'm/(V s^3)', 'nominal g = 1/b of eq. 2 (> 0; initial b_hat = '
          '1/g), m/(V s^3)', 0.0, 1.0e6, read_only=True),
    _spec('estimator.type', 'string', '', 'state estimator (model_kf recommended)',
          read_only=True, choices=tuple(sorted(ESTIMATOR_TYPES))),
    _spec('estimator.jerk_noise', 'double', 'm^2/s^5', 'Kalman process noise intensity '
          '(white jerk), m^2/s^5', 0.0, 1.0e9, read_only=True),
    _spec('estimator.sigma_y', 'double', 'm', 'position noise standard deviation, m',
          0.0, 0.01, read_only=True),
    _spec('estimator.lsb', 'double', 'm', 'position ADC step (variance lsb^2/12 added), m',
          0.0, 0.01, read_only=True),
    _spec('estimator.hgo_epsilon', 'double', 's', 'high-gain observer time constant, s',
          1.0e-4, 10.0, read_only=True),
    _spec('limits.u_min', 'double', 'V', 'lower command limit relative to the 5 V valve '
          'centre, V', -5.0, 0.0, read_only=True),
    _spec('limits.u_max', 'double', 'V', 'upper command limit relative to the 5 V valve '
          'centre, V', 0.0, 5.0, read_only=True),
    _spec('control.period', 'double', 's', 'control period, s', 1.0e-4, 1.0, read_only=True),
)

PARAMETERS_BY_NAME = {spec.name: spec for spec in CONTROLLER_PARAMETERS}


def preset_values(name='default'):
    """Return a copy of the named preset ('default' or 'paper')."""
    if name not in PRESETS:
        raise ValueError(f'unknown preset {name!r}; valid presets: '
                         + ', '.join(repr(p) for p in sorted(PRESETS)))
    return dict(PRESETS[name])


def _check_one(spec, value):
    """Return the problem with one value, or None."""
    if spec.type == 'double':
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if ok and not math.isfinite(value):
            return f'{spec.name} = {value!r} must be finite'
    elif spec.type == 'integer':
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    elif spec.type == 'bool':
        ok = isinstance(value, bool)
    else:
        ok = isinstance(value, str)
    if not ok:
        return f'{spec.name} = {value!r} must be of type {spec.type}'
    if spec.choices is not None and value not in spec.choices:
        return (f'{spec.name} = {value!r} is not one of '
                + ', '.join(repr(c) for c in spec.choices))
    if spec.min is not None and value < spec.min:
        return f'{spec.name} = {value!r} {spec.unit} is below the minimum {spec.min!r}'
    if spec.max is not None and value > spec.max:
        return f'{spec.name} = {value!r} {spec.unit} is above the maximum {spec.max!r}'
    return None


def validate_controller_parameters(values):
    """Check a whole proposed parameter set; return one message per problem (empty = ok).

    Checks names (missing, unknown), types, finiteness, ranges and choices of each value,
    then the cross-parameter rules: Theorem 1 (eq. 18) on the gains, u_min < 0 < u_max,
    0 < b_min < b_max, g > 0 and, with projection, b_hat0 = 1/g inside [b_min, b_max]; and a
    positive jerk noise and measurement noise for the Kalman filters.
    """
    problems = []
    for name in values:
        if name not in PARAMETERS_BY_NAME:
            problems.append(f'unknown parameter {name!r}')
    bad = set()
    for spec in CONTROLLER_PARAMETERS:
        if spec.name not in values:
            problems.append(f'missing parameter {spec.name!r}')
            bad.add(spec.name)
            continue
        problem = _check_one(spec, values[spec.name])
        if problem is not None:
            problems.append(problem)
            bad.add(spec.name)

    def usable(*names):
        return not any(n in bad for n in names)

    gain_names = [s.name for s in CONTROLLER_PARAMETERS if s.name.startswith('gains.')]
    if usable(*gain_names):
        problems.extend('gains: ' + v for v in theorem1_violations(gains_from_values(values)))
    if usable('limits.u_min', 'limits.u_max'):
        u_min, u_max = values['limits.u_min'], values['limits.u_max']
        if not u_min < 0.0 < u_max:
            problems.append(f'limits.u_min = {u_min!r} V and limits.u_max = {u_max!r} V must '
                            'satisfy u_min < 0 < u_max')
    if usable('adaptation.b_min', 'adaptation.b_max'):
        b_min, b_max = values['adaptation.b_min'], values['adaptation.b_max']
        if not b_min > 0.0:
            problems.append(f'adaptation.b_min = {b_min!r} V s^3/m must be > 0 '
                            '(Assumption 1: the sign of b is known)')
        if not b_min < b_max:
            problems.append(f'adaptation.b_min = {b_min!r} must be < adaptation.b_max = '
                            f'{b_max!r} V s^3/m')
    if usable('model.g'):
        g = values['model.g']
        if not g > 0.0:
            problems.append(f'model.g = {g!r} m/(V s^3) must be > 0 (Assumption 1)')
        elif (usable('adaptation.projection', 'adaptation.b_min', 'adaptation.b_max')
              and values['adaptation.projection']
              and not values['adaptation.b_min'] <= 1.0 / g <= values['adaptation.b_max']):
            bounds = (values['adaptation.b_min'], values['adaptation.b_max'])
            problems.append(f'initial b_hat = 1/model.g = {1.0 / g:.6g} V s^3/m is outside '
                            f'[adaptation.b_min, adaptation.b_max] = [{bounds[0]!r}, '
                            f'{bounds[1]!r}]')
    if usable('estimator.type', 'estimator.jerk_noise', 'estimator.sigma_y', 'estimator.lsb'):
        if values['estimator.type'] in ('model_kf', 'kinematic_kf'):
            if not values['estimator.jerk_noise'] > 0.0:
                problems.append(f"estimator.jerk_noise = {values['estimator.jerk_noise']!r} "
                                'm^2/s^5 must be > 0 for a Kalman filter')
            if not (values['estimator.sigma_y'] > 0.0 or values['estimator.lsb'] > 0.0):
                problems.append('estimator.sigma_y and estimator.lsb are both 0: the Kalman '
                                'filter needs a measurement noise')
    return problems


def gains_from_values(values):
    """Return the :class:`AbsmcGains` named by ``gains.*`` in ``values`` (not validated)."""
    return AbsmcGains(
        c1=float(values['gains.c1']), c2=float(values['gains.c2']),
        c3=float(values['gains.c3']), c4=float(values['gains.c4']),
        k1=float(values['gains.k1']), k2=float(values['gains.k2']),
        beta1=float(values['gains.beta1']), beta2=float(values['gains.beta2']),
        beta3=float(values['gains.beta3']), lam=float(values['gains.lambda']))


def options_from_values(values):
    """Return the :class:`AdaptationOptions` named by ``adaptation.*`` in ``values``."""
    return AdaptationOptions(
        enabled=bool(values['adaptation.enabled']),
        projection=bool(values['adaptation.projection']),
        b_min=float(values['adaptation.b_min']), b_max=float(values['adaptation.b_max']),
        freeze_on_saturation=bool(values['adaptation.freeze_on_saturation']),
        leakage=float(values['adaptation.leakage']))


def estimator_from_values(values):
    """Build the state estimator named by ``estimator.type`` with its options."""
    kind = values['estimator.type']
    if kind == 'hgo':
        return make_estimator(kind, epsilon=float(values['estimator.hgo_epsilon']))
    options = {'jerk_noise': float(values['estimator.jerk_noise']),
               'sigma_y': float(values['estimator.sigma_y']),
               'lsb': float(values['estimator.lsb'])}
    if kind == 'model_kf':
        options.update(a1=float(values['model.a1']), a2=float(values['model.a2']),
                       a3=float(values['model.a3']), g=float(values['model.g']))
    return make_estimator(kind, **options)


def law_from_values(values):
    """Build the :class:`AbsmcLaw` of a parameter set (not validated)."""
    return AbsmcLaw(gains_from_values(values), options_from_values(values),
                    a1=float(values['model.a1']), a2=float(values['model.a2']),
                    a3=float(values['model.a3']), g=float(values['model.g']),
                    u_min=float(values['limits.u_min']), u_max=float(values['limits.u_max']))


def build_controller(values):
    """Validate ``values`` and build the :class:`OutputFeedbackController` they describe.

    Raises:
        ValueError: listing every problem found by :func:`validate_controller_parameters`.

    """
    problems = validate_controller_parameters(values)
    if problems:
        raise ValueError('invalid controller parameters: ' + '; '.join(problems))
    return OutputFeedbackController(law_from_values(values), estimator_from_values(values))
