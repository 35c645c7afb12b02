"""
The controller's parameters, described once, and its presets, read from data files.

:data:`CONTROLLER_PARAMETERS` gives every parameter of the controller node: ABSMC's gains
and options, the estimator, the limits, and the five baselines' parameters under each law's
name (``ren11.c1``, ``bone16.phi``, ...). ``controller.type`` (read-only) selects the law.
ROS descriptors, validation (:mod:`pneumatic_servo_control.core.parameters`), the YAML
defaults and the parameter tables are derived from it; the defaults are those of the
``default`` preset.

Presets (:data:`PRESETS`) are complete parameter sets built from the files in
``schema/presets/`` (:mod:`.presets`)::

    default      = the baselines' printed values (paper.yaml)  <- default.yaml
                   <- the baselines' gains of tuned.yaml
    smooth       = default <- smooth.yaml
    paper        = default <- paper.yaml
    tuned        = default <- ABSMC's gains of tuned.yaml
    tuned_smooth = default <- every method's gains of tuned_smooth.yaml

``tuned.yaml`` and ``tuned_smooth.yaml`` are written by ``pneumatic_servo_bringup.tune``.
Their per-method blocks may also hold the method's own estimator settings
(:data:`PER_METHOD_PREFIXES`): in the flat presets above only ABSMC's (the node's default
law) are applied; ``preset_values(name, method)`` applies the method's own.
What each preset is for, and how it was measured, is in ``docs/presets.md``.

Pure data: no ROS, no numpy, nothing of the control core.
"""

from pneumatic_servo_control.schema import presets as preset_files
from pneumatic_servo_control.schema.spec import live, read_only
from pneumatic_servo_control.schema.start import start_gate_parameters

#: Selectable control laws (``controller.type``), ABSMC first; the core's law registry is
#: keyed by these names (a test checks that they agree).
CONTROLLER_TYPES = ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21')
#: The five baselines, whose parameters are named ``<type>.<name>``.
BASELINE_TYPES = CONTROLLER_TYPES[1:]
#: Selectable state estimators (``estimator.type``); the core's registry is keyed by them.
ESTIMATOR_TYPES = ('model_kf', 'kinematic_kf', 'hgo', 'model_kf_disturbance', 'eso')
#: The presets, in the order they are built.
PRESET_NAMES = ('default', 'smooth', 'paper', 'tuned', 'tuned_smooth')


#: Keys of a tuned file's per-method block that belong to that method alone (never merged
#: into the flat presets, which every method shares).
PER_METHOD_PREFIXES = ('estimator.',)


def _shared(values):
    return {k: v for k, v in values.items() if not k.startswith(PER_METHOD_PREFIXES)}


def _is_baseline(name):
    return name.split('.')[0] in BASELINE_TYPES


def build_presets(directory=preset_files.PRESETS_DIR):
    """Every preset as a complete ``{name: value}`` set, from the files in ``directory``."""
    files = {name: preset_files.read(name, directory) for name in PRESET_NAMES}
    printed = files['paper']['values']
    default = {k: v for k, v in printed.items() if _is_baseline(k)}
    default.update(files['default']['values'])
    for kind, tuned in files['tuned']['values'].items():
        if kind != 'absmc':
            default.update(_shared(tuned))
    out = {'default': default}
    for name in ('smooth', 'paper'):
        out[name] = {**default, **files[name]['values']}
    # ABSMC (the node's default law) brings its own estimator into the flat tuned presets.
    out['tuned'] = {**default, **files['tuned']['values'].get('absmc', {})}
    out['tuned_smooth'] = dict(default)
    for tuned in files['tuned_smooth']['values'].values():
        out['tuned_smooth'].update(_shared(tuned))
    out['tuned_smooth'].update(files['tuned_smooth']['values'].get('absmc', {}))
    return out


def _method_blocks(directory=preset_files.PRESETS_DIR):
    """{preset: {method: its block}} of the per-method (tuned) preset files."""
    return {name: dict(preset_files.read(name, directory)['values'])
            for name in ('tuned', 'tuned_smooth')}


#: Named complete parameter sets (see the module docstring for how they are built).
PRESETS = build_presets()
#: The tuned files' per-method blocks, estimator settings included.
METHOD_BLOCKS = _method_blocks()

#: The printed values of the baselines' parameters (the 'paper' preset's), as SI numbers.
PAPER_VALUES = {k: v for k, v in preset_files.read('paper')['values'].items()
                if _is_baseline(k)}

_DEFAULT = PRESETS['default']
#: The projection radii's "unbounded". The adaptation gains, which span decades (tune.py
#: searches them on a log scale), get finite upper bounds instead, about 100 times beyond
#: every preset and the tuning's search box, so that a slider (rqt_reconfigure) over the
#: descriptor's range is usable.
_BIG = 1.0e15


def _live(name, type_, unit, description, lo=None, hi=None, choices=None):
    return live(name, type_, _DEFAULT[name], unit, description, lo, hi, choices)


def _fixed(name, type_, unit, description, lo=None, hi=None, choices=None):
    return read_only(name, type_, _DEFAULT[name], unit, description, lo, hi, choices)


_ABSMC_PARAMETERS = (
    _live('gains.c1', 'double', '1/s', 'backstepping gain c1 of alpha1 (eq. 7)', 0.0, 1000.0),
    _live('gains.c2', 'double', '1/s', 'backstepping gain c2 of alpha2 (eq. 12)', 0.0, 1000.0),
    _live('gains.c3', 'double', 'V s^2/m', 'sliding feedback c3 of eq. 16', 0.0, 100.0),
    _live('gains.c4', 'double', 'V', 'switching gain c4 of eq. 16 (not given in the paper)',
          0.0, 5.0),
    _live('gains.k1', 'double', '1/s^2', 'sliding-surface weight k1 on z1 (eq. 14)',
          0.0, 1.0e6),
    _live('gains.k2', 'double', '1/s', 'sliding-surface weight k2 on z2 (eq. 14)',
          0.0, 1.0e3),
    _live('gains.beta1', 'double', 'm^3/(V s)', 'adaptation gain beta1 of tau1_hat (eq. 17)',
          0.0, 1.0e4),
    _live('gains.beta2', 'double', 'm^3/(V s^3)', 'adaptation gain beta2 of tau2_hat '
          '(eq. 17)', 0.0, 1.0e4),
    _live('gains.beta3', 'double', 'm^3/(V s^5)', 'adaptation gain beta3 of tau3_hat '
          '(eq. 17)', 0.0, 1.0e8),
    _live('gains.lambda', 'double', 'm^3/(V s^7)', 'adaptation gain lambda of b_hat (eq. 17)',
          0.0, 1.0e12),
    _live('adaptation.enabled', 'bool', '', 'integrate the adaptive law (eq. 17)'),
    _live('adaptation.projection', 'bool', '',
          'keep b_hat in [b_min, b_max] (not in the paper)'),
    _live('adaptation.b_min', 'double', 'V s^3/m', 'lower projection bound of b_hat '
          '(> 0: Assumption 1)', 0.0, 1.0),
    _live('adaptation.b_max', 'double', 'V s^3/m', 'upper projection bound of b_hat',
          0.0, 1.0),
    _live('adaptation.freeze_on_saturation', 'bool', '',
          'hold the estimates while the command is saturated (not in the paper)'),
    _live('adaptation.leakage', 'double', '1/s', 'sigma-modification towards the initial '
          'estimates, 1/s (0 = off; not in the paper)', 0.0, 100.0),
    _live('adaptation.tau1_radius', 'double', 'V/m', 'with projection, tau1_hat stays within '
          'this of its initial value (1e15: unbounded; not in the paper)', 0.0, _BIG),
    _live('adaptation.tau2_radius', 'double', 'V s/m', 'with projection, tau2_hat stays within '
          'this of its initial value (1e15: unbounded)', 0.0, _BIG),
    _live('adaptation.tau3_radius', 'double', 'V s^2/m', 'with projection, tau3_hat stays '
          'within this of its initial value (1e15: unbounded)', 0.0, _BIG),
    _fixed('model.a1', 'double', '1/s^3', 'nominal a1 of eq. 2 (initial tau_hat, Kalman '
           'model)', -1.0e6, 1.0e6),
    _fixed('model.a2', 'double', '1/s^2', 'nominal a2 of eq. 2', -1.0e6, 1.0e6),
    _fixed('model.a3', 'double', '1/s', 'nominal a3 of eq. 2', -1.0e4, 1.0e4),
    _fixed('model.g', 'double', 'm/(V s^3)', 'nominal g = 1/b of eq. 2 (> 0; initial b_hat = '
           '1/g)', 0.0, 1.0e6),
    _fixed('estimator.type', 'string', '', 'state estimator (model_kf recommended; '
           'the disturbance-state ones: docs/estimators.md)',
           choices=sorted(ESTIMATOR_TYPES)),
    _fixed('estimator.jerk_noise', 'double', 'm^2/s^5', 'Kalman process noise intensity '
           '(white jerk)', 0.0, 1.0e9),
    _fixed('estimator.sigma_y', 'double', 'm', 'position noise standard deviation', 0.0, 0.01),
    _fixed('estimator.lsb', 'double', 'm', 'position ADC step (variance lsb^2/12 added)',
           0.0, 0.01),
    _fixed('estimator.hgo_epsilon', 'double', 's', 'high-gain observer time constant',
           1.0e-4, 10.0),
    _fixed('estimator.disturbance_noise', 'double', 'V^2/s', 'model_kf_disturbance: '
           'intensity of the random walk of the input-disturbance state (0 = a constant '
           'offset)', 0.0, 1.0e6),
    _fixed('estimator.eso_bandwidth', 'double', 'rad/s', 'eso: observer bandwidth, every '
           'pole of the extended-state observer at -eso_bandwidth', 0.1, 1000.0),
    _fixed('estimator.eso_model_assisted', 'bool', '', 'eso: keep the nominal model '
           '(model.a1..a3) in the prediction, so that the extended state is only what the '
           'model misses'),
    _fixed('limits.u_min', 'double', 'V', 'lower command limit relative to the 5 V valve '
           'centre', -5.0, 0.0),
    _fixed('limits.u_max', 'double', 'V', 'upper command limit relative to the 5 V valve '
           'centre', 0.0, 5.0),
    _fixed('control.period', 'double', 's', 'control period', 1.0e-4, 1.0),
    _live('gain_preset', 'string', '', "apply this preset's gains.* and adaptation.* in one "
          "step (also at start-up); '' = none. The others stay as they are",
          choices=('',) + tuple(sorted(PRESET_NAMES))),
    _live('bumpless.steps', 'integer', '', 'bumpless transfer over N steps after a change: '
          'the command moves from what the previous set would command to the new law, adding '
          'at most (u_max - u_min)/N V per step (0 = changes apply at once)', 0, 1000),
    _fixed('watchdog.measurement_periods', 'integer', '', 'wall-clock periods without a '
           'measurement after which the valve goes to its centre and a fault latches '
           '(0 = off; cleared by ~/reset_fault)', 0, 100000),
    _fixed('controller.type', 'string', '', "control law: 'absmc' (the paper's) or one of its "
           'five comparison controllers (refs. [11], [12], [14], [16], [21])',
           choices=CONTROLLER_TYPES),
)

# The baselines' gains are live like ABSMC's; their model numbers and structural switches
# are read-only. Values the paper does not print are marked in the descriptions.
_BASELINE_PARAMETERS = (
    _live('ren11.c1', 'double', '1/s', '[11] backstepping gain c1', 0.0, 1000.0),
    _live('ren11.c2', 'double', '1/s', '[11] backstepping gain c2', 0.0, 1000.0),
    _live('ren11.c3', 'double', '1/s', '[11] backstepping gain c3 (not printed; read as c1)',
          0.0, 1000.0),
    _live('ren11.gamma', 'double', 'SI', '[11] adaptation gain, Gamma = gamma I on (a1, a2, '
          'a3): units 1/(m^2 s^2), 1/m^2, s^2/m^2 per component', 0.0, 1.0e8),
    _live('ren11.lambda', 'double', 'V s^7/m^3', '[11] adaptation gain of rho_hat (estimate '
          'of b)', 0.0, 1.0e3),
    _live('ren12.c1', 'double', '1/s', '[12] backstepping gain c1', 0.0, 1000.0),
    _live('ren12.c2', 'double', '1/s', '[12] backstepping gain c2', 0.0, 1000.0),
    _live('ren12.c3', 'double', '1/s', '[12] backstepping gain c3 (not printed; read as c1)',
          0.0, 1000.0),
    _live('ren12.beta0', 'double', '1/(m^2 s^2)', '[12] adaptation gain of the a1 estimate',
          0.0, 1.0e8),
    _live('ren12.beta1', 'double', '1/m^2', '[12] adaptation gain of the a2 estimate',
          0.0, 1.0e8),
    _live('ren12.beta2', 'double', 's^2/m^2', '[12] adaptation gain of the a3 estimate',
          0.0, 1.0e8),
    _live('ren12.lambda', 'double', '1/(V^2 s^2)', '[12] adaptation gain of g_hat', 0.0, 1.0e9),
    _live('nguyen14.omega', 'double', 'rad/s', '[14] sliding-surface bandwidth omega',
          0.0, 1000.0),
    _live('nguyen14.xi', 'double', '', '[14] sliding-surface damping ratio xi', 0.0, 100.0),
    _live('nguyen14.ks2', 'double', 'V', '[14] relay amplitude ks2 about the valve centre',
          0.0, 5.0),
    _live('nguyen14.delta', 'double', 'm/s^2', '[14] relay dead band on s (not printed)',
          0.0, 1.0e4),
    _fixed('nguyen14.acceleration_source', 'string', '', '[14] acceleration from the chamber '
           "'pressure' sensors (the plant must publish them) or from the 'estimator'",
           choices=('pressure', 'estimator')),
    _fixed('nguyen14.mass', 'double', 'kg', '[14] moving mass M of the pressure-to-'
           'acceleration model', 1.0e-3, 1.0e3),
    _fixed('nguyen14.piston_area', 'double', 'm^2', '[14] piston area A', 1.0e-6, 1.0),
    _fixed('nguyen14.viscous', 'double', 'N s/m', '[14] viscous friction of the acceleration '
           'model', 0.0, 1.0e5),
    _live('bone16.lambda', 'double', '1/s', '[16] sliding-surface bandwidth lambda',
          0.0, 1000.0),
    _live('bone16.ks1', 'double', 'm/s^3', '[16] switching gain ks1 (divided by m0 into '
          'volts)', 0.0, 1.0e7),
    _live('bone16.phi', 'double', 'm/s^2', '[16] boundary-layer width phi, m/s^2 (m with '
          'bone16.normalised_surface)', 0.0, 1.0e4),
    _fixed('bone16.normalised_surface', 'bool', '', '[16] divide s by lambda^2 so that phi is '
           'in metres (the printed scaling is ambiguous)'),
    _fixed('bone16.n2', 'double', '1/s', '[16] model n2 of Y/U = m0/(s^3 + n2 s^2 + n1 s + '
           'n0)', -1.0e4, 1.0e4),
    _fixed('bone16.n1', 'double', '1/s^2', '[16] model n1', -1.0e6, 1.0e6),
    _fixed('bone16.n0', 'double', '1/s^3', '[16] model n0', -1.0e6, 1.0e6),
    _fixed('bone16.m0', 'double', 'm/(V s^3)', '[16] model gain m0', 0.0, 1.0e7),
    _live('boubakir21.beta1', 'double', '', '[21] coefficient of K0^3 xi in s', 0.0, 1.0e3),
    _live('boubakir21.beta2', 'double', '', '[21] coefficient of K0^2 e in s', 0.0, 1.0e3),
    _live('boubakir21.beta3', 'double', '', "[21] coefficient of K0 e' in s", 0.0, 1.0e3),
    _live('boubakir21.k0', 'double', 'rad/s', '[21] bandwidth K0 of the error polynomial',
          0.0, 1000.0),
    _live('boubakir21.k', 'double', '1/s', '[21] linear gain K on s', 0.0, 1.0e4),
    _live('boubakir21.eta0', 'double', 'SI', '[21] adaptation gain of the PID gains: units '
          '1/(m^2 s^2), 1/(m^2 s^4), 1/m^2 for P, I, D', 0.0, 1.0e10),
    _live('boubakir21.sigma', 'double', '1/s', '[21] sigma-modification (leakage to 0)',
          0.0, 1.0e3),
)

#: Every parameter of the controller node, in declaration order.
CONTROLLER_PARAMETERS = _ABSMC_PARAMETERS + _BASELINE_PARAMETERS
#: The node's own, outside the control law's parameter sets (and the presets): its start gate.
NODE_PARAMETERS = start_gate_parameters('valve_command', 'the plant side')

PARAMETERS_BY_NAME = {spec.name: spec for spec in CONTROLLER_PARAMETERS}

#: The parameters a ``gain_preset`` switch sets: every live law parameter.
LIVE_LAW_PARAMETERS = tuple(
    spec.name for spec in CONTROLLER_PARAMETERS
    if spec.name.startswith(('gains.', 'adaptation.'))
    or (_is_baseline(spec.name) and not spec.read_only))

#: Declared before the others, which take their defaults from the preset it names.
PRESET_PARAMETER = read_only(
    'preset', 'string', 'default', '', 'Gain preset giving the defaults of every other '
    'parameter; values from a params file still override it (switch at runtime: '
    'gain_preset)', choices=sorted(PRESET_NAMES))


def preset_values(name='default', method=None):
    """
    Return a copy of the named preset (one of :data:`PRESET_NAMES`).

    With ``method`` (a controller type) the set is that method's: ``controller.type`` set,
    and for a tuned preset the method's whole block laid over it, its own estimator
    settings included.
    """
    if name not in PRESETS:
        raise ValueError(f'unknown preset {name!r}; valid presets: '
                         + ', '.join(repr(p) for p in sorted(PRESETS)))
    values = dict(PRESETS[name])
    if method is not None:
        if method not in CONTROLLER_TYPES:
            raise ValueError(f'unknown controller type {method!r}')
        values.update(METHOD_BLOCKS.get(name, {}).get(method, {}))
        values['controller.type'] = method
    return values


def live_preset_values(name):
    """Return the named preset's values of :data:`LIVE_LAW_PARAMETERS` (what a switch sets)."""
    values = preset_values(name)
    return {key: values[key] for key in LIVE_LAW_PARAMETERS}
