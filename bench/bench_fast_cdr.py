"""Cost of one message conversion: FlatCodec next to rclpy's serializer, in the same run.

One JSON line per figure, the median over several batches of the microseconds per call:

- ``fast_cdr_decode_<msg>_us`` / ``rclpy_deserialize_<msg>_us``: CDR bytes to a record, and
  to an rclpy message (what a typed subscription callback gets);
- ``fast_cdr_encode_<msg>_us`` / ``rclpy_serialize_<msg>_us``: field values to CDR bytes, and
  an already filled rclpy message to CDR bytes;
- ``rclpy_build_serialize_<msg>_us``: building and filling the message, then serializing it,
  which is what a typed publish costs a node that makes a fresh message per step;
- ``*_speedup``: rclpy figure / fast_cdr figure (decode vs deserialize, encode vs
  build + serialize).

for <msg> in measurement and controller_state, with the values a running loop sends (empty
frame_id; ControllerState with its controller, estimator and gains hash strings set).

Run: ``tools/ros_env.sh python bench/bench_fast_cdr.py`` from the repository root (the
package source root is put on ``sys.path`` when the package is not installed).
"""

import importlib.util
import json
import os
import statistics
import sys
import time

if importlib.util.find_spec('pneumatic_servo_control') is None or \
        importlib.util.find_spec('pneumatic_servo_control').origin is None:
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(
        __file__))), 'pneumatic_servo_control'))

from pneumatic_servo_msgs.msg import ControllerState, Measurement  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from pneumatic_servo_control.ros.cdr import FlatCodec  # noqa: E402

STAMP_NS = 12_340_000_000
MEASUREMENT = {'position': 0.2314, 'sequence': 1234}
CONTROLLER_STATE = {
    'controller': 'absmc', 'estimator': 'model_kf', 'reference_position': 0.23,
    'measured_position': 0.2314, 'position_estimate': 0.2312, 'velocity_estimate': 0.051,
    'acceleration_estimate': -0.31, 'z1': 0.0012, 'z2': -0.004, 'z3': 0.02, 's': 0.13,
    'tau_hat': (10.5, 2.25, 0.125), 'b_hat': 0.0021, 'u_unsaturated': 0.42,
    'u_applied': 0.42, 'saturated': False, 'gains_hash': '9f2c4e1ab07d3356',
    'gains_revision': 1, 'fault': False, 'fault_reason': ''}


def per_call_us(function, calls=2000, batches=15):
    """Median over batches of the wall time of one call, in microseconds."""
    function()  # warm-up
    times = []
    for _ in range(batches):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)


def build_message(msg_class, fields):
    """Build and fill an rclpy message the way a node does it before publishing."""
    msg = msg_class()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(STAMP_NS, 1_000_000_000)
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


def emit(name, value, unit='us'):
    print(json.dumps({'name': name, 'value': round(value, 3), 'unit': unit, 'target': None}),
          flush=True)


def bench(label, msg_class, fields):
    codec = FlatCodec(msg_class)
    msg = build_message(msg_class, fields)
    data = serialize_message(msg)
    # same message both ways (bytes may differ in rclpy's unwritten padding)
    assert codec.decode(codec.encode(STAMP_NS, **fields)) == codec.decode(data)
    figures = {
        'fast_cdr_decode': per_call_us(lambda: codec.decode(data)),
        'rclpy_deserialize': per_call_us(lambda: deserialize_message(data, msg_class)),
        'fast_cdr_encode': per_call_us(lambda: codec.encode(STAMP_NS, **fields)),
        'rclpy_serialize': per_call_us(lambda: serialize_message(msg)),
        'rclpy_build_serialize': per_call_us(
            lambda: serialize_message(build_message(msg_class, fields))),
    }
    for name, value in figures.items():
        emit(f'{name}_{label}_us', value)
    emit(f'decode_speedup_{label}',
         figures['rclpy_deserialize'] / figures['fast_cdr_decode'], 'x')
    emit(f'encode_speedup_vs_serialize_{label}',
         figures['rclpy_serialize'] / figures['fast_cdr_encode'], 'x')
    emit(f'encode_speedup_vs_build_serialize_{label}',
         figures['rclpy_build_serialize'] / figures['fast_cdr_encode'], 'x')


def main():
    """Print the figures as JSON lines."""
    bench('measurement', Measurement, MEASUREMENT)
    bench('controller_state', ControllerState, CONTROLLER_STATE)


if __name__ == '__main__':
    main()
