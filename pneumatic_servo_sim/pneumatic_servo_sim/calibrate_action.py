"""
The rig driver's calibration as a ROS action (``~/calibrate``, pneumatic_servo_msgs/Calibrate).

A goal is accepted only while the driver is configured and inactive, with no fault latched
and no calibration running (a refusal is logged with its reason: the action protocol
carries none). The routine (``hardware/calibration.py``) then runs in the driver's
sampling thread; this server reports its phase and the potentiometer voltage as feedback
every ``feedback_period``, centres the valve when the goal is cancelled, and ends with the
result: the calibration now in force (the live ``calibration.*`` parameters) or why it
failed. The execute callback is a coroutine that waits on executor timers, so the executor
that spins the driver goes on serving its other callbacks meanwhile.
"""

import time

from pneumatic_servo_msgs.action import Calibrate
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future


class CalibrateServer:
    """
    ``~/calibrate`` of a :class:`~pneumatic_servo_sim.hardware_node.RigDriver`.

    Args:
        driver: the node; its ``calibration_refusal()`` says why a goal cannot start ('' when
            it can), ``start_calibration()`` starts the routine -> (success, message), and
            ``loop`` is its DriverLoop.
        feedback_period: feedback interval, s.

    """

    def __init__(self, driver, feedback_period=0.1):
        self.driver = driver
        self.feedback_period = feedback_period
        self.server = ActionServer(driver, Calibrate, '~/calibrate', self._execute,
                                   goal_callback=self._on_goal,
                                   cancel_callback=lambda goal: CancelResponse.ACCEPT)

    def _on_goal(self, goal):
        refusal = self.driver.calibration_refusal()
        if refusal:
            self.driver.get_logger().warning(f'calibration goal rejected: {refusal}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _pause(self):
        done = Future()
        timer = self.driver.create_timer(self.feedback_period,
                                         lambda: done.done() or done.set_result(True))
        try:
            await done
        finally:
            self.driver.destroy_timer(timer)

    async def _execute(self, goal_handle):
        driver = self.driver
        result = Calibrate.Result()
        started, message = driver.start_calibration()
        if not started:
            goal_handle.abort()
            result.message = message
            return result
        loop = driver.loop
        t0 = time.monotonic()
        while loop.calibrating:
            if goal_handle.is_cancel_requested:
                loop.cancel_calibration()
                goal_handle.canceled()
                result.message = 'cancelled: valve centred'
                return result
            goal_handle.publish_feedback(Calibrate.Feedback(
                phase=loop.calibration_phase, potentiometer_volts=float(loop.volts),
                elapsed=time.monotonic() - t0))
            await self._pause()
        done = loop.calibration_result
        if done is None:
            goal_handle.abort()
            result.message = (f'calibration failed: {loop.calibration_error or "stopped"}; '
                              f'fault: {loop.supervisor.fault_reason or "none"}')
            return result
        cal = done.calibration
        goal_handle.publish_feedback(Calibrate.Feedback(
            phase='done', potentiometer_volts=float(loop.volts), elapsed=time.monotonic() - t0))
        goal_handle.succeed()
        result.success = True
        result.message = (f'calibrated in {done.duration:.1f} s: offset {cal.offset:.4f} V, '
                          f'scale {cal.scale:.6g} m/V, direction {cal.direction:+d}')
        result.offset, result.scale, result.direction = cal.offset, cal.scale, cal.direction
        result.volts_a_end, result.volts_b_end = done.volts_a_end, done.volts_b_end
        result.duration = done.duration
        return result
