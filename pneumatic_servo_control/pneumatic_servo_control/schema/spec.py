"""
The parameter-spec type: one description per parameter, from which everything is derived.

A spec gives a parameter's name, type, default, SI unit, range, description and whether it
may change while the node runs. ROS descriptors (:mod:`pneumatic_servo_control.ros.parameters`),
per-value validation (:func:`check_value`), the YAML defaults and the parameter tables in
``docs/parameters.md`` are all generated from specs, never written twice. The unit lives in
``unit`` only; consumers add it where they show the description.

Two constructors, with the same argument order::

    live('gains.c1', 'double', 60.0, '1/s', 'backstepping gain c1 of alpha1 (eq. 7)', 0, 1000)
    read_only('period', 'double', 0.01, 's', 'sampling period', 1e-4, 1.0)

Pure Python: importing it needs neither ROS nor numpy.
"""

import dataclasses
import math
import numbers

TYPES = ('double', 'integer', 'bool', 'string')


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """
    One parameter of a node.

    Attributes:
        name: full ROS parameter name, e.g. 'gains.c1'.
        type: 'double', 'integer', 'bool' or 'string'.
        default: the schema default (a preset may give another).
        unit: SI unit ('' if dimensionless or not a number); never repeated in
            ``description``.
        description: one line, without the unit.
        min: inclusive lower bound, or None.
        max: inclusive upper bound, or None.
        read_only: True when the value cannot change while the node runs.
        choices: allowed values, or None.

    """

    name: str
    type: str  # noqa: A003 (the ROS descriptor's field names)
    default: object
    unit: str
    description: str
    min: float = None  # noqa: A003
    max: float = None  # noqa: A003
    read_only: bool = False
    choices: tuple = None

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: type {self.type!r} is not one of {TYPES}')
        if self.unit and self.description.endswith(f', {self.unit}'):
            raise ValueError(f'{self.name}: the unit {self.unit!r} belongs in unit, not at the '
                             'end of the description')


def live(name, type_, default, unit, description, lo=None, hi=None, choices=None):
    """Spec of a parameter that may change while the node runs."""
    return ParamSpec(name=name, type=type_, default=default, unit=unit,
                     description=description, min=lo, max=hi, read_only=False,
                     choices=None if choices is None else tuple(choices))


def read_only(name, type_, default, unit, description, lo=None, hi=None, choices=None):
    """Spec of a parameter fixed once the node has started."""
    return ParamSpec(name=name, type=type_, default=default, unit=unit,
                     description=description, min=lo, max=hi, read_only=True,
                     choices=None if choices is None else tuple(choices))


def defaults(specs):
    """``{name: default}`` of a tuple of specs."""
    return {spec.name: spec.default for spec in specs}


def check_value(spec, value):
    """Return the problem of one value of ``spec`` (type, finiteness, range, choices), or None."""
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
    unit = f' {spec.unit}' if spec.unit else ''
    if spec.min is not None and value < spec.min:
        return f'{spec.name} = {value!r}{unit} is below the minimum {spec.min!r}'
    if spec.max is not None and value > spec.max:
        return f'{spec.name} = {value!r}{unit} is above the maximum {spec.max!r}'
    return None
