"""
Rig parameters of the nonlinear plant: one YAML file, read here, used everywhere.

The file ``pneumatic_servo_sim/config/rig_parameters.yaml`` holds, for every parameter, its
default, SI unit, Monte-Carlo range, distribution, source and meaning. This module reads it
(with PyYAML when it is installed, otherwise with the small parser below, which understands
exactly the subset that file uses), offers the values as an immutable
:class:`RigParameters` and draws seeded random rigs with :func:`sample_parameters`.

The file is found, in order, at ``$PNEUMATIC_SERVO_SIM_CONFIG`` (a file path), next to the
source tree (``<package root>/config``), and at ``share/pneumatic_servo_sim/config`` under
every prefix of ``$AMENT_PREFIX_PATH`` and under ``sys.prefix`` (where ``setup.py`` installs
it). No ROS import is needed for this.
"""

import dataclasses
import functools
import math
import os
import sys

import numpy as np

CONFIG_ENV = 'PNEUMATIC_SERVO_SIM_CONFIG'
#: The valve of the defaults before the fit to Festo's curve (one overlap of 0.02 = 0.1 V,
#: a sharp corner, opening proportional to the spool travel, 1 % leakage, 700 l/min): the
#: rig on which the controller presets were tuned (``rig.valve: former``). It is 5.6
#: %-points RMS from the catalogue curve (valve_curve.py); the YAML holds the fitted valve.
FORMER_VALVE = {'spool_overlap': 0.02, 'spool_overlap_asymmetry': 0.0,
                'spool_progressive_width': 0.0, 'port_restriction_ratio': 0.0,
                'leakage_fraction': 0.01, 'nominal_flow': 1.16667e-2}
CONFIG_NAME = 'rig_parameters.yaml'
PACKAGE_NAME = 'pneumatic_servo_sim'


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """
    Description of one rig parameter, as written in the YAML file.

    Attributes:
        name: parameter name (the YAML key).
        default: default value in SI units (int for counts and switches).
        unit: SI unit ('-' when dimensionless).
        range: ``(low, high)`` for Monte-Carlo draws, or ``None`` when not randomised.
        distribution: ``'uniform'`` or ``'log_uniform'``.
        source: where the value comes from.
        description: what it means.

    """

    name: str
    default: float
    unit: str
    range: tuple  # noqa: A003 (the name of the field in rig_parameters.yaml)
    distribution: str
    source: str
    description: str

    @property
    def integer(self):
        """Return True for counts and switches (written without a decimal point in the file)."""
        return isinstance(self.default, int) and not isinstance(self.default, bool)


def find_parameter_file():
    """
    Return the path of ``rig_parameters.yaml`` (see the module docstring for the order).

    Raises:
        FileNotFoundError: naming every place that was searched.

    """
    candidates = []
    env_path = os.environ.get(CONFIG_ENV)
    if env_path:
        candidates.append(env_path)
    here = os.path.dirname(os.path.abspath(__file__))
    candidates.append(os.path.join(here, '..', '..', 'config', CONFIG_NAME))
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    for prefix in prefixes:
        candidates.append(os.path.join(prefix, 'share', PACKAGE_NAME, 'config', CONFIG_NAME))
    for path in candidates:
        if os.path.isfile(path):
            return os.path.normpath(path)
    searched = ', '.join(os.path.normpath(p) for p in candidates)
    raise FileNotFoundError(f'{CONFIG_NAME} not found; searched: {searched}')


def _parse_scalar(text):
    """Turn one YAML flow scalar (or ``[a, b]`` list) of the subset we use into Python."""
    text = text.strip()
    if text.startswith("'"):
        if not text.endswith("'") or len(text) < 2:
            raise ValueError(f'unterminated quoted string: {text!r}')
        return text[1:-1].replace("''", "'")
    if text.startswith('"'):
        return text[1:-1]
    if text.startswith('['):
        if not text.endswith(']'):
            raise ValueError(f'unterminated list: {text!r}')
        inner = text[1:-1].strip()
        return [] if not inner else [_parse_scalar(item) for item in inner.split(',')]
    if text in ('null', '~', ''):
        return None
    if text in ('true', 'false'):
        return text == 'true'
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _strip_comment(line):
    """Remove a ``#`` comment that is not inside a single-quoted string."""
    quoted = False
    for i, char in enumerate(line):
        if char == "'":
            quoted = not quoted
        elif char == '#' and not quoted and (i == 0 or line[i - 1] in ' \t'):
            return line[:i]
    return line


def parse_simple_yaml(text):
    """
    Parse the YAML subset of ``rig_parameters.yaml`` without PyYAML.

    Supported: nested block mappings by indentation, ``#`` comments, plain and single-quoted
    scalars (a quoted scalar may continue on following lines and is folded with spaces, as
    YAML does), numbers, ``null``, booleans and one-line ``[a, b]`` lists. Anything else
    raises ``ValueError`` naming the line.
    """
    root = {}
    stack = [(-1, root)]
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        number = i + 1
        line = _strip_comment(lines[i]).rstrip()
        i += 1
        if not line.strip():
            continue
        indent = len(line) - len(line.lstrip(' '))
        key, sep, rest = line.strip().partition(':')
        if not sep or not key or ' ' in key:
            raise ValueError(f'line {number}: expected "key: value", got {line.strip()!r}')
        rest = rest.strip()
        # Fold a single-quoted scalar that goes on over the following lines.
        while rest.startswith("'") and (rest.count("'") - 2 * rest.count("''")) % 2 == 1:
            if i >= len(lines):
                raise ValueError(f'line {number}: unterminated quoted string')
            rest += ' ' + lines[i].strip()
            i += 1
        while stack[-1][0] >= indent:
            stack.pop()
        parent = stack[-1][1]
        if key in parent:
            raise ValueError(f'line {number}: duplicate key {key!r}')
        if rest:
            parent[key] = _parse_scalar(rest)
        else:
            child = {}
            parent[key] = child
            stack.append((indent, child))
    return root


def _read_yaml(path):
    with open(path, encoding='utf-8') as stream:
        text = stream.read()
    try:
        import yaml
    except ImportError:
        return parse_simple_yaml(text)
    return yaml.safe_load(text)


@functools.lru_cache(maxsize=8)
def _load_specs_cached(path):
    document = _read_yaml(path)
    if not isinstance(document, dict) or 'parameters' not in document:
        raise ValueError(f'{path}: top-level key "parameters" missing')
    specs = {}
    for name, entry in document['parameters'].items():
        missing = {'default', 'unit', 'range', 'distribution', 'source',
                   'description'} - set(entry)
        if missing:
            raise ValueError(f'{path}: parameter {name!r} lacks {sorted(missing)}')
        default = entry['default']
        if not isinstance(default, (int, float)) or isinstance(default, bool):
            raise ValueError(f'{path}: {name}.default must be a number, got {default!r}')
        rng = entry['range']
        if rng is not None:
            if len(rng) != 2 or not float(rng[0]) <= float(rng[1]):
                raise ValueError(f'{path}: {name}.range must be [low, high], got {rng!r}')
            if not float(rng[0]) <= default <= float(rng[1]):
                raise ValueError(f'{path}: {name}.default {default!r} outside range {rng!r}')
            rng = (float(rng[0]), float(rng[1]))
        distribution = entry['distribution']
        if distribution not in ('uniform', 'log_uniform'):
            raise ValueError(f'{path}: {name}.distribution must be uniform or log_uniform, '
                             f'got {distribution!r}')
        if distribution == 'log_uniform' and rng is not None and rng[0] <= 0.0:
            raise ValueError(f'{path}: {name}: log_uniform needs a positive range, got {rng!r}')
        specs[name] = ParameterSpec(name=name, default=default, unit=str(entry['unit']),
                                    range=rng, distribution=distribution,
                                    source=str(entry['source']),
                                    description=str(entry['description']))
    return specs


def load_parameter_specs(path=None):
    """Return ``{name: ParameterSpec}`` read from the YAML file (cached per path)."""
    return dict(_load_specs_cached(os.path.abspath(path or find_parameter_file())))


class RigParameters:
    """
    Immutable set of rig parameter values (SI units), validated on construction.

    Values are read as attributes (``params.moving_mass``) or by name
    (``params['moving_mass']``). Every name of the YAML file must be present and no other.
    Use :meth:`replace` for a modified copy and :func:`default_parameters` /
    :func:`sample_parameters` to create one.

    Raises:
        ValueError: naming the first value that is unknown, missing, not finite or
            physically impossible.

    """

    __slots__ = ('_values',)

    def __init__(self, values, specs=None):
        specs = load_parameter_specs() if specs is None else specs
        unknown = set(values) - set(specs)
        if unknown:
            raise ValueError(f'unknown rig parameter(s): {sorted(unknown)}')
        missing = set(specs) - set(values)
        if missing:
            raise ValueError(f'missing rig parameter(s): {sorted(missing)}')
        clean = {}
        for name, spec in specs.items():
            value = values[name]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f'{name} must be a number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
            if spec.integer:
                if value != round(value):
                    raise ValueError(f'{name} must be an integer, got {value!r}')
                value = int(round(value))
            clean[name] = value
        _check_physics(clean)
        object.__setattr__(self, '_values', clean)

    def __getattr__(self, name):
        try:
            return object.__getattribute__(self, '_values')[name]
        except KeyError:
            raise AttributeError(f'no rig parameter named {name!r}') from None

    def __setattr__(self, name, value):
        raise AttributeError('RigParameters is immutable; use replace()')

    def __reduce__(self):
        # Rebuild through __init__ (validated), e.g. for multiprocessing.
        return (RigParameters, (dict(self._values),))

    def __getitem__(self, name):
        return self._values[name]

    def __eq__(self, other):
        return isinstance(other, RigParameters) and self._values == other._values

    def __hash__(self):
        return hash(tuple(sorted(self._values.items())))

    def __repr__(self):
        inner = ', '.join(f'{k}={v!r}' for k, v in self._values.items())
        return f'RigParameters({inner})'

    def as_dict(self):
        """Return a plain ``{name: value}`` copy."""
        return dict(self._values)

    def replace(self, **changes):
        """Return a copy with the named values changed (validated again)."""
        values = dict(self._values)
        values.update(changes)
        return RigParameters(values)


def _check_physics(v):
    """Reject values that the model cannot run with; say which and why."""
    positive = ('bore', 'stroke', 'dead_volume_a', 'dead_volume_b', 'moving_mass',
                'supply_pressure', 'atmospheric_pressure', 'temperature', 'gas_constant',
                'polytropic_exponent', 'reference_density', 'reference_temperature',
                'nominal_flow', 'nominal_flow_upstream', 'nominal_flow_downstream',
                'spool_natural_frequency', 'spool_damping', 'stop_stiffness',
                'karnopp_velocity', 'karnopp_time_constant', 'max_substep',
                'pressure_sensor_span')
    for name in positive:
        if not v[name] > 0.0:
            raise ValueError(f'{name} must be > 0, got {v[name]!r}')
    non_negative = ('stop_damping', 'leakage_fraction', 'coulomb_friction', 'static_friction',
                    'viscous_friction', 'bristle_stiffness', 'bristle_damping',
                    'position_noise_std', 'position_linearity_error', 'pressure_noise_std',
                    'dac_bits', 'position_adc_bits', 'pressure_adc_bits')
    for name in non_negative:
        if v[name] < 0.0:
            raise ValueError(f'{name} must be >= 0, got {v[name]!r}')
    if not v['supply_pressure'] > v['atmospheric_pressure']:
        raise ValueError(f'supply_pressure {v["supply_pressure"]!r} Pa must exceed '
                         f'atmospheric_pressure {v["atmospheric_pressure"]!r} Pa')
    if not v['nominal_flow_upstream'] > v['nominal_flow_downstream']:
        raise ValueError('nominal_flow_upstream must exceed nominal_flow_downstream')
    b = v['critical_pressure_ratio']
    if not 0.0 < b < 1.0:
        raise ValueError(f'critical_pressure_ratio must be in (0, 1), got {b!r}')
    r_lin = v['laminar_pressure_ratio']
    if not b < r_lin < 1.0:
        raise ValueError(f'laminar_pressure_ratio must be in (critical_pressure_ratio, 1), '
                         f'got {r_lin!r} with b = {b!r}')
    ratio = v['nominal_flow_downstream'] / v['nominal_flow_upstream']
    if ratio >= r_lin:
        raise ValueError('the q_nN rating pressures fall inside the laminar segment; '
                         'lower laminar_pressure_ratio')
    _check_valve_opening(v)
    if v['static_friction'] < v['coulomb_friction']:
        raise ValueError(f'static_friction {v["static_friction"]!r} N must be >= '
                         f'coulomb_friction {v["coulomb_friction"]!r} N')
    if v['friction_model'] == 0 and v['coulomb_friction'] > 0.0:
        if not v['stribeck_velocity'] > 0.0:
            raise ValueError('stribeck_velocity must be > 0 m/s for friction with F_c > 0')
    if v['friction_model'] not in (0, 1, 2):
        raise ValueError(f'friction_model must be 0 (LuGre), 1 (static) or 2 (viscous), '
                         f'got {v["friction_model"]!r}')
    if v['io_delay_steps'] not in (0, 1):
        raise ValueError(f'io_delay_steps must be 0 or 1, got {v["io_delay_steps"]!r}')
    if v['io_delay'] < 0.0:
        raise ValueError(f'io_delay must be >= 0 s, got {v["io_delay"]!r}')
    for name in ('dac_bits', 'position_adc_bits', 'pressure_adc_bits'):
        if v[name] > 32:
            raise ValueError(f'{name} must be <= 32, got {v[name]!r}')


def side_overlaps(v):
    """``(d_lo, d_hi)``: the overlaps below and above the 5 V centre of values ``v``."""
    return (v['spool_overlap'] - v['spool_overlap_asymmetry'],
            v['spool_overlap'] + v['spool_overlap_asymmetry'])


def max_progressive_width(v):
    """Largest ``spool_progressive_width`` that keeps the centre closed (valve.spool_opening)."""
    return min(d / (1.0 - d) for d in side_overlaps(v))


def _check_valve_opening(v):
    for side, d in zip(('below', 'above'), side_overlaps(v)):
        if not 0.0 <= d < 1.0:
            raise ValueError(f'the overlap {side} the centre, spool_overlap -+ '
                             f'spool_overlap_asymmetry = {d!r}, must be in [0, 1)')
    width = v['spool_progressive_width']
    if not 0.0 <= width <= max_progressive_width(v) * (1.0 + 1e-12):
        raise ValueError(f'spool_progressive_width {width!r} must be in [0, d / (1 - d)] of '
                         f'the smaller overlap d (else the centre opens), here '
                         f'[0, {max_progressive_width(v)!r}]')
    if v['port_restriction_ratio'] < 0.0:
        raise ValueError(f'port_restriction_ratio must be >= 0, got '
                         f'{v["port_restriction_ratio"]!r}')


def default_parameters(**overrides):
    """Return the YAML defaults as :class:`RigParameters`, with optional overrides."""
    specs = load_parameter_specs()
    values = {name: spec.default for name, spec in specs.items()}
    values.update(overrides)
    return RigParameters(values, specs)


def _draw(rng, spec, low=None, high=None):
    low = spec.range[0] if low is None else low
    high = spec.range[1] if high is None else high
    if spec.distribution == 'log_uniform':
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))
    return float(rng.uniform(low, high))


def sample_parameters(rng, base=None, fixed=()):
    """
    Draw one random rig: every parameter with a range, inside that range.

    Parameters are drawn in the YAML order, one variate each, so the same generator state
    gives the same rig. Two draws depend on earlier ones so that the model stays physical,
    still inside the stated ranges: ``static_friction`` is drawn from
    ``[max(low, coulomb_friction), high]``, ``bristle_damping`` is capped at 0.9 of the
    critical value ``2 sqrt(bristle_stiffness * moving_mass)`` (notes §4.2), and
    ``spool_progressive_width`` at the widest corner that keeps the centre closed
    (:func:`max_progressive_width`).

    Args:
        rng: ``numpy.random.Generator`` (or a seed for ``numpy.random.default_rng``).
        base: :class:`RigParameters` whose unranged values are kept (default: the YAML
            defaults).
        fixed: names whose ``base`` value is kept although they have a range (a payload's
            ``moving_mass``); their variate is still drawn, so the other draws stay the same.

    Returns:
        RigParameters: the drawn rig.

    """
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    specs = load_parameter_specs()
    values = (base or default_parameters()).as_dict()
    unknown = sorted(set(fixed) - set(specs))
    if unknown:
        raise ValueError(f'fixed names unknown rig parameter(s): {unknown}')
    for name, spec in specs.items():
        if spec.range is None:
            continue
        if name in fixed:
            _draw(rng, spec)
        elif name == 'static_friction':
            values[name] = _draw(rng, spec, low=max(spec.range[0], values['coulomb_friction']))
        elif name == 'spool_progressive_width':
            high = min(spec.range[1], max_progressive_width(values))
            values[name] = _draw(rng, spec, high=max(high, spec.range[0]))
        elif name == 'bristle_damping':
            critical = 2.0 * math.sqrt(values['bristle_stiffness'] * values['moving_mass'])
            high = min(spec.range[1], 0.9 * critical)
            values[name] = _draw(rng, spec, high=max(high, spec.range[0]))
        else:
            values[name] = _draw(rng, spec)
        if spec.integer:
            values[name] = int(round(values[name]))
    return RigParameters(values, specs)
