"""
Validating a controller parameter set and building the controller it describes.

The parameters themselves (names, types, defaults, units, ranges) and the presets are data:
:mod:`pneumatic_servo_control.schema.controller`, re-exported here. This module checks a
whole proposed set (each value against its spec, then the cross-parameter rules: Theorem 1,
the limits, the projection bounds, the estimator's noise, the selected baseline's
stability conditions) and builds the law, the estimator and the
:class:`OutputFeedbackController` from it. Nothing here imports ROS.
"""

from pneumatic_servo_control.schema.controller import (CONTROLLER_PARAMETERS,
                                                       CONTROLLER_TYPES,
                                                       LIVE_LAW_PARAMETERS, live_preset_values,
                                                       NODE_PARAMETERS, PAPER_VALUES,
                                                       PARAMETERS_BY_NAME,
                                                       preset_values, PRESETS)
from pneumatic_servo_control.schema.spec import check_value, ParamSpec

from .absmc import AbsmcGains, AbsmcLaw, AdaptationOptions, theorem1_violations
from .baselines import BASELINE_LAWS
from .controller import OutputFeedbackController
from .estimators import make_estimator

__all__ = [
    'applicable_problems', 'baseline_gains_from_values', 'baseline_violations',
    'build_controller', 'CONTROLLER_PARAMETERS', 'CONTROLLER_TYPES', 'estimator_from_values',
    'gains_from_values', 'LAWS', 'law_from_values', 'live_gains_from_values',
    'LIVE_LAW_PARAMETERS', 'live_preset_values', 'options_from_values', 'PAPER_VALUES',
    'PARAMETERS_BY_NAME', 'ParamSpec', 'preset_values', 'PRESETS',
    'validate_controller_parameters',
]

#: Law classes by ``controller.type`` (the schema's CONTROLLER_TYPES, in that order).
LAWS = {AbsmcLaw.name: AbsmcLaw, **BASELINE_LAWS}

# The designed rate of each baseline that the sampling period must support.
_RATE_NAMES = {
    'ren11': ('ren11.c1', 'ren11.c2', 'ren11.c3'),
    'ren12': ('ren12.c1', 'ren12.c2', 'ren12.c3'),
    'nguyen14': ('nguyen14.omega',),
    'bone16': ('bone16.lambda',),
    'boubakir21': ('boubakir21.k0',),
}

#: The controller node's own parameters (its start gate): in its parameter set, in no law's.
NODE_PARAMETER_NAMES = frozenset(spec.name for spec in NODE_PARAMETERS)


def validate_controller_parameters(values):
    """
    Check a whole proposed parameter set; return one message per problem (empty = ok).

    Checks names (missing, unknown; the node's own, its start gate, are no law's and left
    alone), types, finiteness, ranges and choices of each value,
    then the cross-parameter rules: Theorem 1 (eq. 18) on the gains, u_min < 0 < u_max,
    0 < b_min < b_max, g > 0 and, with projection, b_hat0 = 1/g inside [b_min, b_max]; a
    positive jerk noise and measurement noise for the Kalman filters; and
    :func:`baseline_violations` for the selected baseline.
    """
    problems = []
    for name in values:
        if name not in PARAMETERS_BY_NAME and name not in NODE_PARAMETER_NAMES:
            problems.append(f'unknown parameter {name!r}')
    bad = set()
    for spec in CONTROLLER_PARAMETERS:
        if spec.name not in values:
            problems.append(f'missing parameter {spec.name!r}')
            bad.add(spec.name)
            continue
        problem = check_value(spec, values[spec.name])
        if problem is not None:
            problems.append(problem)
            bad.add(spec.name)

    def usable(*names):
        return not any(n in bad for n in names)

    gain_names = [s.name for s in CONTROLLER_PARAMETERS if s.name.startswith('gains.')]
    if usable(*gain_names):
        problems.extend('gains: ' + v for v in theorem1_violations(gains_from_values(values)))
    if not bad:
        problems.extend(baseline_violations(values))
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
        if values['estimator.type'] in ('model_kf', 'kinematic_kf', 'model_kf_disturbance'):
            if not values['estimator.jerk_noise'] > 0.0:
                problems.append(f"estimator.jerk_noise = {values['estimator.jerk_noise']!r} "
                                'm^2/s^5 must be > 0 for a Kalman filter')
            if not (values['estimator.sigma_y'] > 0.0 or values['estimator.lsb'] > 0.0):
                problems.append('estimator.sigma_y and estimator.lsb are both 0: the Kalman '
                                'filter needs a measurement noise')
    return problems


def baseline_violations(values):
    """
    Problems of the selected baseline's parameters that would break its loop.

    Checks, for ``controller.type`` only: the rates that must be > 0 for the law to
    converge (backstepping c_i, surface bandwidths), the sampling limit (each designed rate
    r with r * control.period <= 1: a 10 ms loop cannot place a pole beyond 100 rad/s),
    the boundary layer phi > 0 of [16], the relay amplitude of [14] within the command
    limits, and for [21] a Hurwitz sliding polynomial p^3 + beta3 K0 p^2 + beta2 K0^2 p +
    beta1 K0^3 (Routh: all coefficients > 0 and beta3 beta2 > beta1) and K > 0.
    """
    kind = values.get('controller.type')
    if kind not in BASELINE_LAWS:
        return []
    problems = []
    period = values.get('control.period', 0.01)
    for name in _RATE_NAMES[kind]:
        rate = values[name]
        if not rate > 0.0:
            problems.append(f'{name} = {rate!r} must be > 0 for the {kind} loop to converge')
        elif rate * period > 1.0:
            problems.append(f'{name} = {rate!r} 1/s is beyond what control.period = '
                            f'{period!r} s supports ({name} * period = {rate * period:.3g} '
                            '> 1)')
    if kind == 'nguyen14':
        ks2 = values['nguyen14.ks2']
        u_min, u_max = values.get('limits.u_min', -2.0), values.get('limits.u_max', 2.0)
        if not 0.0 < ks2 <= min(u_max, -u_min):
            problems.append(f'nguyen14.ks2 = {ks2!r} V must be > 0 and within the command '
                            f'limits [{u_min!r}, {u_max!r}] V')
        if values['nguyen14.acceleration_source'] not in ('pressure', 'estimator'):
            problems.append('nguyen14.acceleration_source = '
                            f"{values['nguyen14.acceleration_source']!r} must be 'pressure' "
                            "or 'estimator'")
        if not values['nguyen14.xi'] > 0.0:
            problems.append(f"nguyen14.xi = {values['nguyen14.xi']!r} must be > 0")
    elif kind == 'bone16':
        if not values['bone16.phi'] > 0.0:
            problems.append(f"bone16.phi = {values['bone16.phi']!r} must be > 0 (boundary "
                            'layer)')
        if not values['bone16.m0'] > 0.0:
            problems.append(f"bone16.m0 = {values['bone16.m0']!r} m/(V s^3) must be > 0")
    elif kind == 'boubakir21':
        b1, b2, b3 = (values[f'boubakir21.beta{i}'] for i in (1, 2, 3))
        if not (b1 > 0.0 and b2 > 0.0 and b3 > 0.0 and b3 * b2 > b1):
            problems.append(f'boubakir21: p^3 + beta3 K0 p^2 + beta2 K0^2 p + beta1 K0^3 is '
                            f'not Hurwitz (beta1 = {b1!r}, beta2 = {b2!r}, beta3 = {b3!r}; '
                            'need all > 0 and beta3 beta2 > beta1)')
        if not values['boubakir21.k'] > 0.0:
            problems.append(f"boubakir21.k = {values['boubakir21.k']!r} 1/s must be > 0")
    return problems


def applicable_problems(values):
    """
    :func:`validate_controller_parameters`, then building the live objects it would apply.

    A set with no problems here can be swapped into a running law without an error.
    """
    problems = validate_controller_parameters(values)
    if not problems:
        try:
            gains_from_values(values)
            live_gains_from_values(values)
            options_from_values(values)
        except ValueError as exc:
            problems.append(str(exc))
    return problems


def gains_from_values(values):
    """Return the :class:`AbsmcGains` named by ``gains.*`` in ``values`` (not validated)."""
    return AbsmcGains(
        c1=float(values['gains.c1']), c2=float(values['gains.c2']),
        c3=float(values['gains.c3']), c4=float(values['gains.c4']),
        k1=float(values['gains.k1']), k2=float(values['gains.k2']),
        beta1=float(values['gains.beta1']), beta2=float(values['gains.beta2']),
        beta3=float(values['gains.beta3']), lam=float(values['gains.lambda']))


def baseline_gains_from_values(kind, values):
    """Return the ``BaselineGains`` of the baseline ``kind`` from a parameter set."""
    cls = BASELINE_LAWS[kind]
    return cls.make_gains(**{g: float(values[f'{kind}.{g}']) for g in cls.GAINS})


def live_gains_from_values(values):
    """Gains of the law ``controller.type`` selects: AbsmcGains or BaselineGains."""
    kind = values.get('controller.type', 'absmc')
    if kind in BASELINE_LAWS:
        return baseline_gains_from_values(kind, values)
    return gains_from_values(values)


def options_from_values(values):
    """
    Return the :class:`AdaptationOptions` named by ``adaptation.*`` in ``values``.

    With projection, tau_hat is bounded to its initial value (b_hat0 a_i of the nominal
    model) plus or minus ``adaptation.tau<i>_radius``.
    """
    projection = bool(values['adaptation.projection'])
    tau_min = tau_max = None
    if projection:
        b0 = 1.0 / float(values['model.g'])
        centre = [b0 * float(values[f'model.a{i}']) for i in (1, 2, 3)]
        radius = [float(values[f'adaptation.tau{i}_radius']) for i in (1, 2, 3)]
        tau_min = tuple(c - r for c, r in zip(centre, radius))
        tau_max = tuple(c + r for c, r in zip(centre, radius))
    return AdaptationOptions(
        enabled=bool(values['adaptation.enabled']), projection=projection,
        b_min=float(values['adaptation.b_min']), b_max=float(values['adaptation.b_max']),
        freeze_on_saturation=bool(values['adaptation.freeze_on_saturation']),
        leakage=float(values['adaptation.leakage']), tau_min=tau_min, tau_max=tau_max)


def estimator_from_values(values):
    """Build the state estimator named by ``estimator.type`` with its options."""
    kind = values['estimator.type']
    if kind == 'hgo':
        return make_estimator(kind, epsilon=float(values['estimator.hgo_epsilon']))
    model = {'a1': float(values['model.a1']), 'a2': float(values['model.a2']),
             'a3': float(values['model.a3']), 'g': float(values['model.g'])}
    if kind == 'eso':
        return make_estimator(kind, bandwidth=float(values['estimator.eso_bandwidth']),
                              model_assisted=bool(values['estimator.eso_model_assisted']),
                              **model)
    options = {'jerk_noise': float(values['estimator.jerk_noise']),
               'sigma_y': float(values['estimator.sigma_y']),
               'lsb': float(values['estimator.lsb'])}
    if kind in ('model_kf', 'model_kf_disturbance'):
        options.update(model)
    if kind == 'model_kf_disturbance':
        options['disturbance_noise'] = float(values['estimator.disturbance_noise'])
    return make_estimator(kind, **options)


def law_from_values(values):
    """
    Build the law of a parameter set (not validated): ABSMC or a baseline.

    A baseline's read-only parameters (``bone16.m0``, ``nguyen14.mass``, ...) are passed to
    its class as keyword arguments of the same names.
    """
    kind = values.get('controller.type', 'absmc')
    if kind not in LAWS:
        raise ValueError(f'controller.type = {kind!r} is not one of '
                         + ', '.join(repr(k) for k in LAWS))
    structure = {spec.name.split('.', 1)[1]: values[spec.name]
                 for spec in CONTROLLER_PARAMETERS
                 if kind != 'absmc' and spec.read_only and spec.name.startswith(kind + '.')}
    law = LAWS[kind](live_gains_from_values(values), options_from_values(values),
                     a1=float(values['model.a1']), a2=float(values['model.a2']),
                     a3=float(values['model.a3']), g=float(values['model.g']),
                     u_min=float(values['limits.u_min']), u_max=float(values['limits.u_max']),
                     **structure)
    law.configure(law.gains, law.options, int(values.get('bumpless.steps', 0)))
    return law


def build_controller(values):
    """
    Validate ``values`` and build the :class:`OutputFeedbackController` they describe.

    Raises:
        ValueError: listing every problem found by :func:`validate_controller_parameters`.

    """
    problems = validate_controller_parameters(values)
    if problems:
        raise ValueError('invalid controller parameters: ' + '; '.join(problems))
    return OutputFeedbackController(law_from_values(values), estimator_from_values(values))
