"""The start gate's parameters (``ros.start_gate``), the same on every node that has one."""

from pneumatic_servo_control.schema.spec import read_only


def start_gate_parameters(topic, readers):
    """Return the specs ``start.subscribers`` and ``start.timeout`` (output: ``topic``)."""
    return (
        read_only('start.subscribers', 'integer', 0, '', f'Subscribers of {topic} ({readers}) '
                  'to be matched before the node subscribes to its inputs, so that the lockstep '
                  'plant, which waits for its measurement subscribers, cannot start before '
                  'they get what this node publishes (0: subscribe at once)', 0, 100),
        read_only('start.timeout', 'double', 30.0, 's', 'Wall time to wait for them before '
                  'subscribing anyway (with a warning)', 0.0, 3600.0),
    )
