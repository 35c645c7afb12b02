"""
RMSE evaluator node: tracking error and the running RMSE of paper eq. 31.

Pairs measurement and reference by stamp, publishes e_k = y_k - y_m(t_k) with the RMSE over
the window [window_start, window_end) accumulated so far. The window is in reference time
(seconds since the first sample). A sample whose position or time is not finite is left out
(the sample of the same stamp that is finite still pairs) and counted in
``non_finite_samples``; a payload that does not decode is dropped and counted in
``dropped_messages`` (both in the result). At shutdown it logs the final RMSE (what a
``ros2 launch`` user sees); with ``result_file`` set, the final figures are also written
there as JSON, so a runner in another process can read them.

Topics (relative names):
    subscribes ``measurement`` (Measurement), ``reference`` (Reference); with
               ``start.subscribers`` > 0 only once tracking_error has matched that many
               readers (``ros.start_gate``)
    publishes  ``tracking_error`` (TrackingError)
"""

import json
import math

from pneumatic_servo_control.core.metrics import RunningRmse
from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters
from pneumatic_servo_control.ros.qos import loop_qos
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.ros.start_gate import StartGate
from pneumatic_servo_control.schema.evaluator import EVALUATOR_PARAMETERS
from pneumatic_servo_msgs.msg import Measurement, Reference, TrackingError
from rclpy.node import Node


class RmseEvaluator(Node):
    """Publishes the tracking error and the running RMSE for each paired sample."""

    def __init__(self, **kwargs):
        super().__init__('rmse_evaluator', **kwargs)

        def check(values):
            if not values['window_start'] < values['window_end']:
                return [f"window_start = {values['window_start']} s must be < window_end = "
                        f"{values['window_end']} s"]
            return []

        values = DeclaredParameters(self, EVALUATOR_PARAMETERS, validate=check).values
        self.window = (values['window_start'], values['window_end'])
        self.result_file = values['result_file']
        self.rmse = RunningRmse(*self.window)
        self.samples = 0
        self.non_finite_samples = 0
        self.max_abs_error = 0.0
        self._measurements = {}
        self._references = {}
        self._last_stamp_ns = -1
        self._error_codec = get_codec(TrackingError)
        self._pub = self.create_publisher(TrackingError, 'tracking_error', loop_qos())
        self.dropped_messages = DroppedMessages(self.get_logger())
        # Joins the loop once tracking_error has matched its readers (ros.start_gate): a
        # recorder in another process then gets it from the first sample.
        self.start_gate = StartGate(self, self._pub, values['start.subscribers'],
                                    values['start.timeout'], self._join_loop)

    def _join_loop(self):
        # Raw (serialized) messages on the loop topics: see ros.cdr for why; payloads that
        # do not decode are dropped and counted (ros.raw_subscription).
        subscribe_decoded(self, Measurement, 'measurement', self._on_measurement, loop_qos(),
                          self.dropped_messages)
        subscribe_decoded(self, Reference, 'reference', self._on_reference, loop_qos(),
                          self.dropped_messages)

    def _on_measurement(self, msg):
        stamp_ns = msg.stamp_ns
        if stamp_ns > self._last_stamp_ns and self._finite('measurement', msg.position):
            self._measurements[stamp_ns] = msg.position
            self._try_pair(stamp_ns)

    def _on_reference(self, msg):
        stamp_ns = msg.stamp_ns
        if stamp_ns > self._last_stamp_ns and self._finite('reference', msg.position,
                                                           msg.time):
            self._references[stamp_ns] = (msg.time, msg.position)
            self._try_pair(stamp_ns)

    def _finite(self, topic, *values):
        """Tell whether a sample's values are finite; count and log (throttled) one that is not."""
        if all(math.isfinite(v) for v in values):
            return True
        self.non_finite_samples += 1
        self.get_logger().warning(
            f'{topic} sample with a non-finite value {values!r} left out of the RMSE '
            f'({self.non_finite_samples} so far)', throttle_duration_sec=1.0)
        return False

    def _try_pair(self, stamp_ns):
        if stamp_ns not in self._measurements or stamp_ns not in self._references:
            return
        y = self._measurements.pop(stamp_ns)
        t, ym = self._references.pop(stamp_ns)
        self._last_stamp_ns = stamp_ns
        error = y - ym
        in_window = self.rmse.add(t, error)
        if in_window:
            self.max_abs_error = max(self.max_abs_error, abs(error))
        self.samples += 1
        if not self._pub.get_subscription_count():
            return  # the figures are kept; the message is only built when someone listens
        self._pub.publish(self._error_codec.encode(
            stamp_ns, error=error, reference_position=ym, measured_position=y, time=t,
            in_window=in_window, window_start=self.window[0], window_end=self.window[1],
            window_samples=self.rmse.count, rmse=self.rmse.value))

    def result(self):
        """Figures so far: RMSE over the window (m), samples, max |e| in the window (m)."""
        return {
            'rmse_m': self.rmse.value,
            'rmse_mm': 1e3 * self.rmse.value,
            'max_abs_error_mm': 1e3 * self.max_abs_error,
            'window_s': list(self.window),
            'window_samples': self.rmse.count,
            'samples': self.samples,
            'non_finite_samples': self.non_finite_samples,
            'dropped_messages': self.dropped_messages.total,
        }

    def close(self):
        """Log the final figures (a launch user sees them); write the result file, if set."""
        result = self.result()
        self.get_logger().info(
            f"final RMSE {result['rmse_mm']:.3f} mm over [{self.window[0]:g}, "
            f"{self.window[1]:g}) s ({result['window_samples']} samples in the window, "
            f"{self.samples} in all), max |e| {result['max_abs_error_mm']:.3f} mm")
        if self.result_file:
            with open(self.result_file, 'w') as f:
                json.dump(self.result(), f, indent=2)


def main(args=None):
    """Run the evaluator as its own process."""
    run_node(RmseEvaluator, args)


if __name__ == '__main__':
    main()
