"""One node: the RMSE evaluator pairs samples by stamp and reports eq. 31 over its window."""

import json

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

import numpy as np  # noqa: E402
from pneumatic_servo_msgs.msg import Measurement, Reference, TrackingError  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.core.metrics import rmse  # noqa: E402
from pneumatic_servo_control.evaluator_node import RmseEvaluator  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.stamps import ns_to_stamp  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402


def test_running_rmse_matches_the_batch_metric(tmp_path):
    result_file = tmp_path / 'result.json'
    rng = np.random.default_rng(5)
    errors = rng.normal(0.0, 1e-3, 40)
    times = np.arange(40) * 0.01
    with RosHarness() as ros:
        evaluator = ros.add(RmseEvaluator(context=ros.context, parameter_overrides=[
            Parameter('window_start', value=0.1), Parameter('window_end', value=0.3),
            Parameter('result_file', value=str(result_file))]))
        driver = ros.node('driver')
        got = []
        driver.create_subscription(TrackingError, 'tracking_error', got.append, loop_qos())
        meas_pub = driver.create_publisher(Measurement, 'measurement', loop_qos())
        ref_pub = driver.create_publisher(Reference, 'reference', loop_qos())
        assert ros.spin_until(lambda: meas_pub.get_subscription_count() >= 1
                              and ref_pub.get_subscription_count() >= 1
                              and driver.count_publishers('tracking_error') >= 1)
        for k, (t, e) in enumerate(zip(times, errors)):
            stamp = ns_to_stamp(k * 10_000_000)
            ref = Reference(position=0.2, time=(k * 10_000_000) / 1e9)
            ref.header.stamp = stamp
            meas = Measurement(position=0.2 + e, sequence=k)
            meas.header.stamp = stamp
            # Either order: the evaluator pairs by stamp.
            (ref_pub if k % 2 else meas_pub).publish(ref if k % 2 else meas)
            (meas_pub if k % 2 else ref_pub).publish(meas if k % 2 else ref)
        assert ros.spin_until(lambda: len(got) == 40)
        measured = np.array([m.error for m in got])
        window_times = np.array([m.time for m in got])
        expected = rmse(measured, window_times, 0.1, 0.3)
        assert got[-1].rmse == expected
        assert got[-1].window_samples == 20
        assert [m.in_window for m in got] == [0.1 - 1e-9 <= t < 0.3 - 1e-9 for t in
                                              window_times]
        assert np.allclose(measured, errors, atol=1e-15)
        evaluator.close()
    assert json.loads(result_file.read_text())['rmse_m'] == expected
