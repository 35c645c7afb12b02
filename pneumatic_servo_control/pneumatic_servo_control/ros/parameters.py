"""
ROS side of the parameter schema: descriptors, declaration and whole-set validation.

The schema itself (:mod:`pneumatic_servo_control.schema`) knows nothing of ROS. This module turns a
tuple of specs into declared ROS parameters with descriptors (description with the SI unit,
range, read_only), and installs the three Jazzy parameter callbacks:

1. pre-set: an integer given for a double parameter becomes a double (`ros2 param set node
   k1 5` sends an INTEGER, which rclpy would otherwise refuse with a type error); the node's
   optional `expand` hook may then add members to the change (a named preset expanding into
   its values), so that they are validated and applied as one atomic set;
2. on-set: the proposed change is overlaid on the current values and the *whole* set is
   validated (ranges, finiteness, cross-parameter conditions such as Theorem 1). It has no
   side effects: a rejected change changes nothing;
3. post-set: the accepted set is handed to the node, which swaps in a new snapshot.
"""

import math
from typing import Callable, Dict, Iterable, List, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

_ROS_TYPES = {
    'double': ParameterType.PARAMETER_DOUBLE,
    'integer': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'string': ParameterType.PARAMETER_STRING,
}


def describe(spec) -> ParameterDescriptor:
    """Build the ROS descriptor of one spec (unit in the description, range, read_only)."""
    text = spec.description + (f' [{spec.unit}]' if spec.unit else '')
    constraints = []
    if spec.choices:
        constraints.append('one of: ' + ', '.join(str(c) for c in spec.choices))
    descriptor = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPES[spec.type], description=text,
        read_only=bool(spec.read_only))
    has_range = spec.min is not None and spec.max is not None
    if has_range and spec.type == 'double':
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(spec.min), to_value=float(spec.max), step=0.0)]
    elif has_range and spec.type == 'integer':
        descriptor.integer_range = [IntegerRange(
            from_value=int(spec.min), to_value=int(spec.max), step=1)]
    else:
        if spec.min is not None:
            constraints.append(f'>= {spec.min}')
        if spec.max is not None:
            constraints.append(f'<= {spec.max}')
    descriptor.additional_constraints = '; '.join(constraints)
    return descriptor


def _coerce(spec, value):
    """Make a YAML/CLI value match the spec type where that is lossless (int -> double)."""
    if spec.type == 'double' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


class DeclaredParameters:
    """
    Declare `specs` on `node` and keep them validated as a whole set.

    `defaults` overrides the specs' defaults (a preset); values from a params file or `-p`
    still win, as usual in ROS. `validate(values) -> list of problems` checks a complete
    proposed set; `on_applied(values)` receives each accepted set (also the initial one);
    `expand(parameters) -> parameters` may add entries to a change before it is checked.
    """

    def __init__(self, node: Node, specs: Sequence, *, defaults: Dict = None,
                 validate: Callable[[Dict], List[str]] = None,
                 on_applied: Callable[[Dict], None] = None,
                 expand: Callable[[List[Parameter]], List[Parameter]] = None):
        if getattr(node, '_declared_parameters', None) is not None:
            # rclpy concatenates the outputs of all pre-set callbacks: two would duplicate
            # every parameter of a change.
            raise RuntimeError(f'{node.get_name()}: declare all parameters in one '
                               'DeclaredParameters')
        node._declared_parameters = self
        self._node = node
        self._specs = {spec.name: spec for spec in specs}
        self._validate = validate or (lambda values: [])
        self._on_applied = on_applied
        self._expand = expand
        defaults = defaults or {}
        node.add_pre_set_parameters_callback(self._pre_set)
        values = {}
        for spec in specs:
            default = _coerce(spec, defaults.get(spec.name, spec.default))
            descriptor = describe(spec)
            overrides = node._parameter_overrides  # values from params files / -p / tests
            if spec.name in overrides:
                # Accept `k1: 5` in YAML for a double parameter, as the pre-set hook does.
                given = overrides[spec.name]
                if given.type_ == Parameter.Type.INTEGER and spec.type == 'double':
                    overrides[spec.name] = Parameter(
                        spec.name, Parameter.Type.DOUBLE, float(given.value))
            param = node.declare_parameter(spec.name, default, descriptor)
            values[spec.name] = param.value
        problems = self._validate(values)
        if problems:
            raise ValueError(f'{node.get_name()}: invalid parameters: ' + '; '.join(problems))
        self.values = values
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)
        if on_applied is not None:
            on_applied(dict(values))

    def _pre_set(self, parameters: List[Parameter]) -> List[Parameter]:
        out = []
        for p in parameters:
            spec = self._specs.get(p.name)
            if spec is not None and spec.type == 'double' and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        if self._expand is not None:
            out = self._expand(out)
        return out

    def proposed(self, parameters: Iterable[Parameter]) -> Dict:
        """Return the current values overlaid with `parameters` (only names we own)."""
        values = dict(self.values)
        for p in parameters:
            if p.name in self._specs:
                values[p.name] = p.value
        return values

    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        ours = [p for p in parameters if p.name in self._specs]
        if not ours:
            return SetParametersResult(successful=True)
        problems = []
        for p in ours:
            if p.type_ == Parameter.Type.NOT_SET:
                problems.append(f'{p.name}: cannot be undeclared')
            elif isinstance(p.value, float) and not math.isfinite(p.value):
                problems.append(f'{p.name} = {p.value} is not finite')
        if not problems:
            problems = self._validate(self.proposed(ours))
        if problems:
            reason = 'rejected, previous values kept: ' + '; '.join(problems)
            self._node.get_logger().warning(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: List[Parameter]) -> None:
        ours = [p for p in parameters if p.name in self._specs]
        if not ours:
            return
        self.values = self.proposed(ours)
        if self._on_applied is not None:
            self._on_applied(dict(self.values))
