"""The controller's parameters, described once: names, types, defaults, units, ranges.

``controller.type`` selects ABSMC or one of the five baselines; the baselines' parameters
are described in :mod:`.baseline_parameters`. In every preset but ``paper`` the baselines
carry the gains of the common tuning procedure (:mod:`.tuned_presets`,
``pneumatic_servo_bringup.tune``); ``tuned`` gives ABSMC its tuned gains too.

ROS parameter descriptors, validation of proposed changes, the YAML defaults and the README
table are all derived from :data:`CONTROLLER_PARAMETERS`; nothing here imports ROS.

Presets (:data:`PRESETS`), measured with :func:`pneumatic_servo_bringup.offline.run_closed_loop`
at a 10 ms period with position-only feedback through the model Kalman filter, RMSE of
measured - reference over [5, 20) s of 20 s runs, on two plants: the default
:class:`LinearPlant` (M = 2 kg linearisation, 12-bit ADC, 0.05 mm noise; the law's model is
exact) and the :class:`NonlinearPlant` (``make_plant({'model': 'nonlinear', ...})``: valve with
0.1 V spool overlap and leakage, chambers, LuGre friction, 12-bit sensor), on its default rig
and on randomised rigs (``'rig.randomise': True``, M = 1.5-3 kg, overlap 0-0.2 V, friction,
volumes, supply and valve drawn from rig_parameters.yaml).

``'default'`` -- c1 = c2 = 60 1/s, c3 = 0.03 V s^2/m, c4 = 0.08 V, k1 = 1 1/s^2, k2 = 1 1/s;
adaptation beta1 = 1, beta2 = 0.5, beta3 = 1e5, lambda = 1e9 (SI), projection of b_hat to
[2e-4, 3.5e-3] V s^3/m, freezing while saturated, leakage 0.05 1/s towards the initial
values; nominal model = the physical linearisation a1 = 0, a2 = -1217, a3 = -30, g = 1458.

- Linear plant, seeds 0, 1, 2, 2016: sine 0.106-0.112 mm, s_curve (rise_return)
  0.111-0.116 mm, multi_sine (A3 = A1/5) 0.116-0.121 mm; no saturation after 5 s, and none in
  300 s (b_hat and tau_hat do not drift). With a 0.05 V valve null offset 0.48-0.60 mm (1.0 mm
  with adaptation off: tau1_hat x1, x1 > 0 over the whole stroke, is the integral action).
- Nonlinear default rig, seeds 0 / 1 / 2: sine 1.12 / 1.08 / 1.10 mm, s_curve
  0.67 / 0.64 / 0.63 mm, multi_sine 1.59 / 1.53 / 1.54 mm (the paper's rig: 2.04, 0.61,
  1.04 mm). Randomised rigs 0 / 1 / 2: sine 1.98 / 2.53 / 1.26, s_curve 1.59 / 2.13 / 0.86,
  multi_sine 2.59 / 2.79 / 1.91 mm; rigs 3-12, all signals: mean 1.59, max 2.78 mm; sine on
  rigs 13-42: median 1.29, max 2.19 mm; no saturation after 5 s in any of them. The previous
  default (c1 = c2 = 40, c3 = 0.01, c4 = 0.005, beta1 = beta2 = 10, beta3 = 1e4, lambda = 1e8,
  leakage 0.01) gave 0.07-0.09 mm on the linear plant but 4.7 / 6.9 / 5.6 mm on the default
  rig and 3.7-8.3 mm on randomised rigs 0-2.
- Why these gains: with the model cancelled, the loop has a double pole near -c1 = -c2 and
  one at -c3 g (44 rad/s), and its stiffness against a disturbance at the valve input is
  c3 (c1 (c2 + k2) + 1 + k1) V/m: 16 V/m before (the 0.1 V overlap alone then costs about
  6 mm), 110 V/m now. The period and the estimator bound it: c3 = 0.05 or c1 = c2 = 70 with
  c3 = 0.04 chatter into the limits on the linear plant, and every step up excites a 10-20 Hz
  oscillation on light rigs with strong stiction (c3 = 0.04: |u| > 1 V 7 % of the time on
  randomised rig 100). c4 sgn(s) of eq. 16 works against the overlap and the stiction at
  reversals (c4 0.005 -> 0.08 V: -17 % mean RMSE over the default rig and randomised rigs
  0-2; 0.1 V starts bursts on rig 100). tau2_hat is the estimate that pays (beta2 10 -> 0.5:
  -21 %): it moves from b a2 = -0.83 to about -1.9 V s/m on the default rig (to -4 on rigs
  with 0.19 V overlap), supplying the volts the overlap and the friction take, so it
  compensates rather than identifies. b_hat and tau3_hat are held nearly constant on
  purpose: their regressors (w s and x3 s) contain the square of the estimation noise of x3,
  whose mean drives them upwards; with lambda = 1e8 b_hat went from 6.9e-4 to 1.1e-3 in 80 s
  at c1 = c2 = 60, c3 = 0.04 on the linear plant and the loop began to chatter between the
  limits after 25 s. With lambda = 1e9, beta3 = 1e5 and leakage 0.05 they stay within 3 % of
  nominal.
- Nominal model: the model identified from the nonlinear rig (identification.py, M = 2 kg,
  seeds 0-2: a2 = -1391...-1482, a3 = -83...-93, g = 1204...1296, fit 82.7-84.5 %) was
  measured in its place and rejected: with these gains it loses the linear plant (13-22 mm,
  saturated) and makes the default rig's sine oscillate (2.7 mm), presumably because the
  fitted a3 = -87 lumps friction into damping, so the law injects less damping than the plant
  needs. With the earlier gains it was 3.0-4.5 mm on the default rig but 0.6-1.1 mm on the
  linear plant.
- Estimator: model_kf, jerk noise 100 m^2/s^5 (50: +14 % mean RMSE; 200: -12 %, but rig
  100 then oscillates and saturates 26 % of the time).
- Limits of this tuning: (1) on 2 of 30 randomised rigs (light, 1.5-1.7 kg, little viscous
  friction) a bounded 10-20 Hz oscillation rides on the motion (|u| > 1 V 1-6 % of the time)
  while tracking stays at 1.3 mm. (2) The command is busy: rms step change about 0.5 V (0.02-
  0.05 V before), from the high gains on the estimated x3 and the c4 switching. (3) It relies
  on the nominal model for robustness to the payload: with the 2 kg model kept, a 0.6 kg
  plant is lost (linear 15-20 mm, nonlinear sine 9.5 mm, saturated), and so is the sine on a
  10 kg linear plant (64 mm; the 10 kg nonlinear rig, with its friction, still tracks at
  2.2-3.4 mm). The previous default kept 0.10-0.19 mm there. With model.* set to the matching
  linearisation (and c3 scaled to keep c3 g near 44 rad/s for the light one) it works: 0.6 kg,
  c3 = 0.009: linear 0.08-0.12 mm, nonlinear 1.6-3.0 mm; 10 kg, c3 = 0.03: linear 0.11 mm,
  nonlinear 0.4-0.8 mm (saturated at most 1 % of the time).
  (4) What remains of the error comes from the overlap and the stiction at reversals. An
  overlap inverse (u + d0 sgn(u)) or a friction feed-forward would reduce it further but is
  not part of eq. 16 and is not in the law.

``'tuned'`` / ``'tuned_smooth'`` -- every method (ABSMC too) with the gains of the common
tuning procedure, without / with the limit on the command's busyness (tune.py); the
comparison study (compare.py) uses them.

``'paper'`` -- the printed gains c1 = c2 = 60, c3 = 0.01, k1 = k2 = 1, beta1..3 = lambda = 1,
taken as SI numbers; c4, never given in the paper, set to 0.005 V (about two steps of a 12-bit
0-10 V DAC, the smallest switching term that is not lost in the output quantisation); eq. 17
exactly as printed (no projection, no freezing, no leakage). It does not work in SI, on either
plant: the first Euler step of eq. 17 takes b_hat from 6.9e-4 to about 3e2 V s^3/m (it ends
near 5e5-9e5), and the command flips between the +-2 V limits at every sample from
t = 0.01 s. Linear plant: the carriage stays within 1.5 mm of its start; RMSE about 118 mm
(sine), 80-95 mm (s_curve, seed dependent) and 48 mm (multi_sine). Nonlinear default rig,
seeds 0-2: 118 / 91 / 48 mm, the carriage moving at most 9 mm; randomised rigs 0-2:
118-130 / 95-159 / 47-74 mm (the valve offset makes the bang-bang command creep 15-143 mm).
The same gains with adaptation disabled track to 0.072-0.077 mm on the linear plant and
8.2 / 6.2 / 7.3 mm on the nonlinear default rig; with the default robust options but
beta = lambda = 1 they still fail (b_hat pinned at a projection bound, RMSE 130-250 mm): the
slow adaptation of b_hat, not the robust options alone, is what makes the default work.
"""

from .absmc import AbsmcGains, AbsmcLaw, AdaptationOptions, theorem1_violations
from .baseline_parameters import (BASELINE_SPEC_ROWS, baseline_gains_from_values,
                                  baseline_law_from_values, baseline_violations,
                                  CONTROLLER_TYPES, LIVE_BASELINE_PARAMETERS, PAPER_VALUES)
from .baselines import BASELINE_LAWS
from .controller import OutputFeedbackController
from .estimators import ESTIMATOR_TYPES, make_estimator
from .tuned_presets import TUNED, TUNED_SMOOTH
from pneumatic_servo_control.schema.spec import check_value, ParamSpec


_BIG = 1.0e15

_DEFAULT_PRESET = {
    'gains.c1': 60.0,
    'gains.c2': 60.0,
    'gains.c3': 0.03,
    'gains.c4': 0.08,
    'gains.k1': 1.0,
    'gains.k2': 1.0,
    'gains.beta1': 1.0,
    'gains.beta2': 0.5,
    'gains.beta3': 1.0e5,
    'gains.lambda': 1.0e9,
    'adaptation.enabled': True,
    'adaptation.projection': True,
    'adaptation.b_min': 2.0e-4,
    'adaptation.b_max': 3.5e-3,
    'adaptation.freeze_on_saturation': True,
    'adaptation.leakage': 0.05,
    'adaptation.tau1_radius': _BIG,
    'adaptation.tau2_radius': _BIG,
    'adaptation.tau3_radius': _BIG,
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
    'gain_preset': '',
    'bumpless.steps': 20,
    # 2 s at 10 ms: above lockstep.step_timeout (1 s), so that in lockstep the plant's
    # re-send of a lost sample comes first; a rig in realtime mode wants it shorter.
    'watchdog.measurement_periods': 200,
    'controller.type': 'absmc',
}

# Baselines: the printed values, with [16]'s model replaced by the nominal model every
# other method uses (the printed n's and m0 stay in the 'paper' preset), then the gains of
# the common tuning procedure where it has run (tuned_presets.py).
_DEFAULT_PRESET.update(PAPER_VALUES)
_DEFAULT_PRESET.update({'bone16.n2': 30.0, 'bone16.n1': 1217.0, 'bone16.n0': 0.0,
                        'bone16.m0': 1458.0})
for _kind, _tuned in TUNED.items():
    if _kind != 'absmc':
        _DEFAULT_PRESET.update(_tuned)

_PAPER_PRESET = dict(_DEFAULT_PRESET)
_PAPER_PRESET.update(PAPER_VALUES)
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

# The first default, tuned on the linear plant: a smooth command (rms step change 0.02-0.05 V)
# and robust to the payload with the 2 kg model (0.6 kg 0.11-0.13 mm, 10 kg 0.14-0.19 mm on
# the linear plant), but soft against the valve overlap: 4.7 / 6.9 / 5.6 mm on the nonlinear
# default rig (see 'default' above).
_SMOOTH_PRESET = dict(_DEFAULT_PRESET)
_SMOOTH_PRESET.update({
    'gains.c1': 40.0,
    'gains.c2': 40.0,
    'gains.c3': 0.01,
    'gains.c4': 0.005,
    'gains.beta1': 10.0,
    'gains.beta2': 10.0,
    'gains.beta3': 1.0e4,
    'gains.lambda': 1.0e8,
    'adaptation.leakage': 0.01,
})

# Every method with the gains of the common tuning procedure (ABSMC's too; tune.py).
_TUNED_PRESET = dict(_DEFAULT_PRESET)
_TUNED_PRESET.update(TUNED.get('absmc', {}))

# Every method from the same procedure with the command's busyness limited (tune.py).
_TUNED_SMOOTH_PRESET = dict(_DEFAULT_PRESET)
for _tuned in TUNED_SMOOTH.values():
    _TUNED_SMOOTH_PRESET.update(_tuned)

#: Named complete parameter sets (see the module docstring for what each one does).
PRESETS = {'default': _DEFAULT_PRESET, 'smooth': _SMOOTH_PRESET, 'paper': _PAPER_PRESET,
           'tuned': _TUNED_PRESET, 'tuned_smooth': _TUNED_SMOOTH_PRESET}


def _spec(name, type_, unit, description, min_=None, max_=None, read_only=False,
          choices=None):
    return ParamSpec(name=name, type=type_, default=_DEFAULT_PRESET[name], unit=unit,
                     description=description, min=min_, max=max_, read_only=read_only,
                     choices=choices)


#: Every parameter of the controller node, in declaration order.
CONTROLLER_PARAMETERS = (
    _spec('gains.c1', 'double', '1/s', 'backstepping gain c1 of alpha1 (eq. 7)',
          0.0, 1000.0),
    _spec('gains.c2', 'double', '1/s', 'backstepping gain c2 of alpha2 (eq. 12)',
          0.0, 1000.0),
    _spec('gains.c3', 'double', 'V s^2/m', 'sliding feedback c3 of eq. 16',
          0.0, 100.0),
    _spec('gains.c4', 'double', 'V', 'switching gain c4 of eq. 16 (not given in the paper)',
          0.0, 5.0),
    _spec('gains.k1', 'double', '1/s^2', 'sliding-surface weight k1 on z1 (eq. 14)',
          0.0, 1.0e6),
    _spec('gains.k2', 'double', '1/s', 'sliding-surface weight k2 on z2 (eq. 14)',
          0.0, 1.0e3),
    _spec('gains.beta1', 'double', 'm^3/(V s)', 'adaptation gain beta1 of tau1_hat (eq. 17)', 0.0, _BIG),
    _spec('gains.beta2', 'double', 'm^3/(V s^3)', 'adaptation gain beta2 of tau2_hat '
          '(eq. 17)', 0.0, _BIG),
    _spec('gains.beta3', 'double', 'm^3/(V s^5)', 'adaptation gain beta3 of tau3_hat '
          '(eq. 17)', 0.0, _BIG),
    _spec('gains.lambda', 'double', 'm^3/(V s^7)', 'adaptation gain lambda of b_hat (eq. 17)', 0.0, _BIG),
    _spec('adaptation.enabled', 'bool', '', 'integrate the adaptive law (eq. 17)'),
    _spec('adaptation.projection', 'bool', '',
          'keep b_hat in [b_min, b_max] (not in the paper)'),
    _spec('adaptation.b_min', 'double', 'V s^3/m', 'lower projection bound of b_hat '
          '(> 0: Assumption 1)', 0.0, 1.0),
    _spec('adaptation.b_max', 'double', 'V s^3/m', 'upper projection bound of b_hat',
          0.0, 1.0),
    _spec('adaptation.freeze_on_saturation', 'bool', '',
          'hold the estimates while the command is saturated (not in the paper)'),
    _spec('adaptation.leakage', 'double', '1/s', 'sigma-modification towards the initial '
          'estimates, 1/s (0 = off; not in the paper)', 0.0, 100.0),
    _spec('adaptation.tau1_radius', 'double', 'V/m', 'with projection, tau1_hat stays within '
          'this of its initial value (1e15: unbounded; not in the paper)', 0.0, _BIG),
    _spec('adaptation.tau2_radius', 'double', 'V s/m', 'with projection, tau2_hat stays within '
          'this of its initial value (1e15: unbounded)', 0.0, _BIG),
    _spec('adaptation.tau3_radius', 'double', 'V s^2/m', 'with projection, tau3_hat stays '
          'within this of its initial value (1e15: unbounded)', 0.0, _BIG),
    _spec('model.a1', 'double', '1/s^3', 'nominal a1 of eq. 2 (initial tau_hat, Kalman '
          'model)', -1.0e6, 1.0e6, read_only=True),
    _spec('model.a2', 'double', '1/s^2', 'nominal a2 of eq. 2', -1.0e6, 1.0e6,
          read_only=True),
    _spec('model.a3', 'double', '1/s', 'nominal a3 of eq. 2', -1.0e4, 1.0e4,
          read_only=True),
    _spec('model.g', 'double', 'm/(V s^3)', 'nominal g = 1/b of eq. 2 (> 0; initial b_hat = '
          '1/g)', 0.0, 1.0e6, read_only=True),
    _spec('estimator.type', 'string', '', 'state estimator (model_kf recommended)',
          read_only=True, choices=tuple(sorted(ESTIMATOR_TYPES))),
    _spec('estimator.jerk_noise', 'double', 'm^2/s^5', 'Kalman process noise intensity '
          '(white jerk)', 0.0, 1.0e9, read_only=True),
    _spec('estimator.sigma_y', 'double', 'm', 'position noise standard deviation',
          0.0, 0.01, read_only=True),
    _spec('estimator.lsb', 'double', 'm', 'position ADC step (variance lsb^2/12 added)',
          0.0, 0.01, read_only=True),
    _spec('estimator.hgo_epsilon', 'double', 's', 'high-gain observer time constant',
          1.0e-4, 10.0, read_only=True),
    _spec('limits.u_min', 'double', 'V', 'lower command limit relative to the 5 V valve '
          'centre', -5.0, 0.0, read_only=True),
    _spec('limits.u_max', 'double', 'V', 'upper command limit relative to the 5 V valve '
          'centre', 0.0, 5.0, read_only=True),
    _spec('control.period', 'double', 's', 'control period', 1.0e-4, 1.0, read_only=True),
    _spec('gain_preset', 'string', '', "apply this preset's gains.* and adaptation.* in one "
          "step (also at start-up); '' = none. The others stay as they are",
          choices=('',) + tuple(sorted(PRESETS))),
    _spec('bumpless.steps', 'integer', '', 'bumpless transfer over N steps after a change: '
          'the command moves from what the previous set would command to the new law, adding '
          'at most (u_max - u_min)/N V per step (0 = changes apply at once)', 0, 1000),
    _spec('watchdog.measurement_periods', 'integer', '', 'wall-clock periods without a '
          'measurement after which the valve goes to its centre and a fault latches '
          '(0 = off; cleared by ~/reset_fault)', 0, 100000, read_only=True),
    _spec('controller.type', 'string', '', "control law: 'absmc' (the paper's) or one of its "
          'five comparison controllers (refs. [11], [12], [14], [16], [21])', read_only=True,
          choices=CONTROLLER_TYPES),
) + tuple(_spec(name, type_, unit, description, lo, hi, read_only=ro,
                choices=('pressure', 'estimator') if type_ == 'string' else None)
          for name, type_, unit, description, lo, hi, ro in BASELINE_SPEC_ROWS)

#: The parameters a `gain_preset` switch sets: every live law parameter.
LIVE_LAW_PARAMETERS = tuple(spec.name for spec in CONTROLLER_PARAMETERS
                            if spec.name.startswith(('gains.', 'adaptation.'))) \
    + LIVE_BASELINE_PARAMETERS

PARAMETERS_BY_NAME = {spec.name: spec for spec in CONTROLLER_PARAMETERS}


def preset_values(name='default'):
    """Return a copy of the named preset ('default', 'smooth', 'paper' or 'tuned')."""
    if name not in PRESETS:
        raise ValueError(f'unknown preset {name!r}; valid presets: '
                         + ', '.join(repr(p) for p in sorted(PRESETS)))
    return dict(PRESETS[name])


def live_preset_values(name):
    """Return the named preset's values of :data:`LIVE_LAW_PARAMETERS` (what a switch sets)."""
    values = preset_values(name)
    return {key: values[key] for key in LIVE_LAW_PARAMETERS}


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
    """Return the :class:`AdaptationOptions` named by ``adaptation.*`` in ``values``.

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
    options = {'jerk_noise': float(values['estimator.jerk_noise']),
               'sigma_y': float(values['estimator.sigma_y']),
               'lsb': float(values['estimator.lsb'])}
    if kind == 'model_kf':
        options.update(a1=float(values['model.a1']), a2=float(values['model.a2']),
                       a3=float(values['model.a3']), g=float(values['model.g']))
    return make_estimator(kind, **options)


def live_gains_from_values(values):
    """Gains of the law ``controller.type`` selects: AbsmcGains or BaselineGains."""
    kind = values.get('controller.type', 'absmc')
    if kind in BASELINE_LAWS:
        return baseline_gains_from_values(kind, values)
    return gains_from_values(values)


def law_from_values(values):
    """Build the law of a parameter set (not validated): ABSMC or a baseline."""
    kind = values.get('controller.type', 'absmc')
    if kind in BASELINE_LAWS:
        nominal = {k: float(values[f'model.{k}']) for k in ('a1', 'a2', 'a3', 'g')}
        law = baseline_law_from_values(
            kind, values, options_from_values(values), nominal,
            (float(values['limits.u_min']), float(values['limits.u_max'])))
        law.configure(law.gains, law.options, int(values.get('bumpless.steps', 0)))
        return law
    law = AbsmcLaw(gains_from_values(values), options_from_values(values),
                   a1=float(values['model.a1']), a2=float(values['model.a2']),
                   a3=float(values['model.a3']), g=float(values['model.g']),
                   u_min=float(values['limits.u_min']), u_max=float(values['limits.u_max']))
    law.configure(law.gains, law.options, int(values.get('bumpless.steps', 0)))
    return law


def build_controller(values):
    """Validate ``values`` and build the :class:`OutputFeedbackController` they describe.

    Raises:
        ValueError: listing every problem found by :func:`validate_controller_parameters`.

    """
    problems = validate_controller_parameters(values)
    if problems:
        raise ValueError('invalid controller parameters: ' + '; '.join(problems))
    return OutputFeedbackController(law_from_values(values), estimator_from_values(values))
