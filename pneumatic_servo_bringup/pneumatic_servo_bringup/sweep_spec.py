"""
The sweep's SPEC: a factorial design over closed-loop runs, checked whole before any run.

A SPEC is a mapping of keys to lists of levels (a scalar is one level); the sweep runs the
cross product, in the SPEC's key order (the last key varies fastest). Keys:

==================  ======================================================================
``controller``      ``controller.type``: absmc, ren11, ren12, nguyen14, bone16, boubakir21
``preset``          the controller's preset (default ``tuned``)
``signal``          sine, s_curve, multi_sine or tuning (default ``sine``)
``seed``            plant seeds: a list, or ``{from: A, to: B}`` (both included)
``randomise``       draw the rig's parameters from the seed (``rig.randomise``)
``io_delay_steps``  one-sample computation/IO delay, 0 or 1 (``rig.io_delay_steps``)
``payload_kg``      moving mass, kg (``rig.moving_mass``; kept when the rig is randomised)
``duration``        run length, s (default 20; the RMSE window is [5 s, min(20 s, duration)))
any other key       a controller parameter (``absmc.k1``, ``estimator.type``, ...) or plant
                    parameter (``sensor.noise_std``, ``initial_position``, ...) by ROS name
==================  ======================================================================

A bad SPEC raises :class:`SpecError` naming the key and the reason: an unknown key, an
empty list, a repeated level, a value of the wrong type or out of range, a signal that
leaves the stroke within the duration, or a parameter set the controller would refuse.
"""

import itertools
import numbers

#: Largest run length, s (a run keeps one row per step in memory until it ends).
MAX_DURATION = 3600.0
#: SPEC keys that are not ROS names, and the ROS name each stands for.
ALIASES = {'controller': 'controller.type', 'randomise': 'rig.randomise',
           'io_delay_steps': 'rig.io_delay_steps', 'payload_kg': 'rig.moving_mass'}
#: Plant parameters that are not factors of a batch run: the batch runner always runs the
#: nonlinear rig and measures the pressures whenever the law uses them.
PLANT_EXCLUDED = ('model', 'sensor.pressures', 'linear.a1', 'linear.a2', 'linear.a3',
                  'linear.g')
#: Columns every results row has, whether or not the SPEC names them.
CORE_KEYS = ('controller', 'preset', 'signal', 'seed', 'randomise', 'duration')
DEFAULTS = {'controller': 'absmc', 'preset': 'tuned', 'signal': 'sine', 'seed': 0,
            'randomise': False, 'duration': 20.0}


class SpecError(ValueError):
    """A SPEC the sweep refuses: ``key`` and ``reason`` say which entry and why."""

    def __init__(self, key, reason):
        super().__init__(f'SPEC key {key!r}: {reason}')
        self.key = key
        self.reason = reason


def _schemas():
    from pneumatic_servo_control.schema.controller import CONTROLLER_PARAMETERS
    from pneumatic_servo_control.schema.plant import PLANT_PARAMETERS
    controller = {s.name: s for s in CONTROLLER_PARAMETERS if s.name != 'controller.type'}
    plant = {s.name: s for s in PLANT_PARAMETERS
             if s.name not in PLANT_EXCLUDED + ('seed', 'rig.randomise')}
    return controller, plant


def _levels(key, raw):
    if isinstance(raw, dict):
        if key != 'seed':
            raise SpecError(key, f'a mapping ({raw!r}) is only allowed for seed; give a list')
        if set(raw) != {'from', 'to'}:
            raise SpecError(key, f'a seed range needs exactly the keys from and to, got '
                            f'{sorted(raw)}')
        low, high = raw['from'], raw['to']
        for name, v in (('from', low), ('to', high)):
            if not isinstance(v, numbers.Integral) or isinstance(v, bool):
                raise SpecError(key, f'{name} = {v!r} must be an integer')
        if low > high:
            raise SpecError(key, f'from = {low} is above to = {high}: the range is empty')
        return list(range(int(low), int(high) + 1))
    levels = list(raw) if isinstance(raw, (list, tuple)) else [raw]
    if not levels:
        raise SpecError(key, 'the list is empty: give at least one level')
    for v in levels:
        if isinstance(v, (list, tuple, dict)):
            raise SpecError(key, f'level {v!r} is not a scalar')
    for i, v in enumerate(levels):
        if v in levels[:i]:
            raise SpecError(key, f'level {v!r} is given twice (each run must be one row)')
    return levels


def _check_spec_value(key, spec, v):
    from pneumatic_servo_control.schema.spec import check_value
    problem = check_value(spec, v)
    if problem is not None:
        raise SpecError(key, problem)
    return float(v) if spec.type == 'double' else v


def _check_choice(key, v, choices):
    if v not in choices:
        raise SpecError(key, f'{v!r} is unknown; valid: ' + ', '.join(map(str, choices)))
    return v


def _check_core(key, levels):
    from pneumatic_servo_control.schema.controller import CONTROLLER_TYPES, PRESET_NAMES
    if key == 'controller':
        return [_check_choice(key, v, CONTROLLER_TYPES) for v in levels]
    if key == 'preset':
        return [_check_choice(key, v, PRESET_NAMES) for v in levels]
    if key == 'signal':
        from pneumatic_servo_control.core.references import REFERENCE_TYPES
        return [_check_choice(key, v, tuple(sorted(REFERENCE_TYPES)) + ('tuning',))
                for v in levels]
    if key == 'seed':
        for v in levels:
            if not isinstance(v, numbers.Integral) or isinstance(v, bool) \
                    or not 0 <= v <= 2 ** 31 - 1:
                raise SpecError(key, f'{v!r} must be an integer in [0, 2^31 - 1]')
        return [int(v) for v in levels]
    if key == 'randomise':
        for v in levels:
            if not isinstance(v, bool):
                raise SpecError(key, f'{v!r} must be true or false')
        return levels
    if key == 'duration':
        out = []
        for v in levels:
            if not isinstance(v, numbers.Real) or isinstance(v, bool) \
                    or not 5.0 < v <= MAX_DURATION:
                raise SpecError(key, f'{v!r} must be a number of seconds in (5, '
                                f'{MAX_DURATION:g}] (the RMSE window starts at 5 s)')
            out.append(float(v))
        return out
    raise AssertionError(key)


class Spec:
    """
    A checked SPEC: ``factors`` maps each key (SPEC order, core keys added) to its levels.

    Use :func:`load` or :func:`parse`; :meth:`runs` gives the cross product.
    """

    def __init__(self, factors, name='sweep'):
        self.factors = factors
        self.name = name
        self._values = {}

    def __len__(self):
        n = 1
        for levels in self.factors.values():
            n *= len(levels)
        return n

    def varied(self):
        """Keys with more than one level."""
        return [k for k, v in self.factors.items() if len(v) > 1]

    def runs(self):
        """Yield one ``{key: level}`` row per run, in the SPEC's order."""
        keys = list(self.factors)
        for combo in itertools.product(*(self.factors[k] for k in keys)):
            yield dict(zip(keys, combo))

    def controller_values(self, row):
        """
        Complete controller parameter set of a row (preset, type, then the row's gains).

        Rows with the same set share one dict (read only): a chunk of jobs then pickles
        each set once, not once per run.
        """
        from pneumatic_servo_control.schema.controller import preset_values
        controller, _ = _schemas()
        gains = tuple((k, v) for k, v in row.items() if k in controller)
        key = (row['preset'], row['controller'], gains)
        if key not in self._values:
            values = preset_values(row['preset'], row['controller'])  # its own estimator
            values.update(gains)
            self._values[key] = values
        return self._values[key]

    def job(self, row, key=None):
        """Return the :class:`batch.Job` of one row."""
        from pneumatic_servo_bringup.batch import Job
        _, plant = _schemas()
        overrides = {ALIASES.get(k, k): v for k, v in row.items()
                     if ALIASES.get(k, k) in plant and k != 'initial_position'}
        return Job(values=self.controller_values(row), signal=row['signal'],
                   seed=row['seed'], randomise=row['randomise'],
                   initial_position=row.get('initial_position'), duration=row['duration'],
                   key=key, plant=overrides or None)


def parse(document, name='sweep'):
    """Check a SPEC mapping (as read from YAML); return a :class:`Spec` or raise SpecError."""
    if not isinstance(document, dict):
        raise SpecError('(top level)', f'a SPEC is a mapping of keys to lists, got '
                        f'{type(document).__name__}')
    controller, plant = _schemas()
    name_of = {v: k for k, v in ALIASES.items()}
    factors = {}
    given = {}
    for key, raw in document.items():
        if not isinstance(key, str):
            raise SpecError(key, 'keys are strings')
        canonical = name_of.get(key, key)
        if canonical in given:
            raise SpecError(key, f'the same factor as {given[canonical]!r}; give one of them')
        given[canonical] = key
        levels = _levels(key, raw)
        ros_name = ALIASES.get(canonical, canonical)
        if canonical in DEFAULTS:
            factors[canonical] = _check_core(canonical, levels)
        elif ros_name in plant:
            factors[canonical] = [_check_spec_value(key, plant[ros_name], v) for v in levels]
            if canonical == 'payload_kg' and 0.0 in factors[canonical]:
                raise SpecError(key, '0 kg is not a payload (the mass must be > 0)')
        elif canonical in controller:
            factors[canonical] = [_check_spec_value(key, controller[canonical], v)
                                  for v in levels]
        elif key in PLANT_EXCLUDED:
            raise SpecError(key, 'not a factor of a batch run (it always runs the nonlinear '
                            'rig and measures the pressures when the law uses them)')
        else:
            raise SpecError(key, 'unknown key; valid: ' + ', '.join(
                list(DEFAULTS) + [k for k in ALIASES if k not in DEFAULTS])
                + ', or a controller or plant parameter by its ROS name')
    for key in CORE_KEYS:
        factors.setdefault(key, [DEFAULTS[key]])
    ordered = {k: factors[k] for k in list(given) + [k for k in CORE_KEYS if k not in given]}
    spec = Spec(ordered, name)
    _check_signals(spec)
    _check_controllers(spec, controller)
    return spec


def _check_signals(spec):
    from pneumatic_servo_bringup.batch import make_signal
    from pneumatic_servo_control.core.references import InfeasibleReferenceError
    for signal in spec.factors['signal']:
        for duration in spec.factors['duration']:
            try:
                make_signal(signal).check_feasible(duration)
            except InfeasibleReferenceError as error:
                raise SpecError('signal', f'{signal!r} is infeasible for duration = '
                                f'{duration:g} s: {error}') from None


def _check_controllers(spec, controller):
    """Every distinct controller parameter set of the design, as the controller checks it."""
    from pneumatic_servo_control.core.parameters import validate_controller_parameters
    keys = ['controller', 'preset'] + [k for k in spec.factors if k in controller]
    for combo in itertools.product(*(spec.factors[k] for k in keys)):
        row = dict(zip(keys, combo))
        problems = validate_controller_parameters(spec.controller_values(row))
        if problems:
            varied = [k for k in keys if k in controller] or ['controller']
            where = ', '.join(f'{k} = {row[k]!r}' for k in keys)
            raise SpecError(varied[0], f'the controller refuses the set {where}: '
                            + '; '.join(problems))


def load(path):
    """Read and check a SPEC file (YAML); the Spec's name is the file's stem."""
    import pathlib

    import yaml
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise SpecError('(file)', f'{path} is not valid YAML: {error}') from None
    return parse(document, path.stem)
