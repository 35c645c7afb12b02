"""
ROS parameters as the Foxglove WebSocket protocol carries them, and back; pure functions.

Names follow foxglove_bridge: a node's fully qualified name, a dot, the parameter's name
(``/absmc_controller.gains.c1``, ``/rig/rig_driver.serial.timeout``). A node name has no
dots, so the first dot splits the two.

Values: a ROS double goes out with the Float64 type hint (so that 60.0 stays a float in the
app), a double array with Float64Array, a byte array as ByteArray; the other types carry
their type in the value. A value coming back from the app is converted to the parameter's
ROS type as declared (an app may send 50 for a double); what cannot be converted exactly
(2.5 for an integer, a string for a double, a bool for a number) raises ValueError naming
the parameter, so that it is refused before it reaches the node.
"""

import math

from rcl_interfaces.msg import ParameterType as RosType
from rclpy.parameter import Parameter as RosParameter, parameter_value_to_python

__all__ = ['split_name', 'full_name', 'to_foxglove', 'from_foxglove']


def full_name(node_fqn, name):
    """Return foxglove_bridge's name of a node's parameter: ``/node.param``."""
    return f'{node_fqn}.{name}'


def split_name(fox_name):
    """Return (node fully qualified name, parameter name) of ``/node.param``; ValueError if not."""
    node, dot, name = fox_name.partition('.')
    if not dot or not node.startswith('/') or not name:
        raise ValueError(f'{fox_name!r} is not a parameter name of the form /node.parameter')
    return node, name


def to_foxglove(fox, fox_name, value_msg):
    """Return the ``foxglove.Parameter`` of an rcl_interfaces ParameterValue."""
    kind = value_msg.type
    hint = fox.ParameterType
    if kind == RosType.PARAMETER_NOT_SET:
        return fox.Parameter(fox_name)
    value = parameter_value_to_python(value_msg)
    if kind == RosType.PARAMETER_DOUBLE:
        return fox.Parameter(fox_name, value=float(value), type=hint.Float64)
    if kind == RosType.PARAMETER_DOUBLE_ARRAY:
        return fox.Parameter(fox_name, value=[float(v) for v in value], type=hint.Float64Array)
    if kind == RosType.PARAMETER_BYTE_ARRAY:
        raw = bytes(b[0] if isinstance(b, bytes) else b for b in value)
        return fox.Parameter(fox_name, value=raw, type=hint.ByteArray)
    if kind in (RosType.PARAMETER_BOOL_ARRAY, RosType.PARAMETER_INTEGER_ARRAY,
                RosType.PARAMETER_STRING_ARRAY):
        return fox.Parameter(fox_name, value=list(value))
    return fox.Parameter(fox_name, value=value)


def _number(fox_name, value, integer):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{fox_name}: {value!r} is not a number')
    if integer:
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise ValueError(f'{fox_name}: {value!r} is not an integer')
        return int(value)
    return float(value)


def _scalar(fox_name, value, kind):
    if kind == RosType.PARAMETER_DOUBLE:
        return _number(fox_name, value, integer=False)
    if kind == RosType.PARAMETER_INTEGER:
        return _number(fox_name, value, integer=True)
    if kind == RosType.PARAMETER_BOOL:
        if not isinstance(value, bool):
            raise ValueError(f'{fox_name}: {value!r} is not true or false')
        return value
    if kind == RosType.PARAMETER_STRING:
        if not isinstance(value, str):
            raise ValueError(f'{fox_name}: {value!r} is not a string')
        return value
    raise ValueError(f'{fox_name}: parameters of ROS type {kind} cannot be set from Foxglove')


_ELEMENT = {RosType.PARAMETER_DOUBLE_ARRAY: RosType.PARAMETER_DOUBLE,
            RosType.PARAMETER_INTEGER_ARRAY: RosType.PARAMETER_INTEGER,
            RosType.PARAMETER_BOOL_ARRAY: RosType.PARAMETER_BOOL,
            RosType.PARAMETER_STRING_ARRAY: RosType.PARAMETER_STRING}


def from_foxglove(fox_name, value, kind):
    """
    Return the rcl_interfaces Parameter message that sets one parameter to ``value``.

    ``value``: what the app sent (``foxglove.Parameter.get_value()``); ``kind``: the
    parameter's ROS type (rcl_interfaces ParameterType) as the node declared it.
    """
    _, name = split_name(fox_name)
    if value is None:
        raise ValueError(f'{fox_name}: a parameter cannot be unset from Foxglove')
    if kind in _ELEMENT:
        if not isinstance(value, (list, tuple)):
            raise ValueError(f'{fox_name}: {value!r} is not an array')
        python = [_scalar(fox_name, v, _ELEMENT[kind]) for v in value]
    elif kind == RosType.PARAMETER_BYTE_ARRAY:
        if not isinstance(value, (bytes, bytearray)):
            raise ValueError(f'{fox_name}: {value!r} is not a byte array')
        python = [bytes([b]) for b in value]
    else:
        python = _scalar(fox_name, value, kind)
    return RosParameter(name, RosParameter.Type(kind), python).to_parameter_msg()
