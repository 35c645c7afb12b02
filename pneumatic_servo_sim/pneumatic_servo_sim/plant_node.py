"""
Plant simulator node: the plant side of the loop, in lockstep sim time or paced by the wall.

Lockstep (default): the node owns ``/clock``. For step k it publishes ``/clock = t_k``, the
measurement stamped t_k and the true state; it then waits for the valve command stamped t_k
and only then integrates to t_k + period with that command held. Nothing is skipped: if no
answer arrives within ``lockstep.step_timeout`` seconds of wall time, the same sample is sent
again and the miss is counted (``missed_answers``). The run is deterministic: the same seed
gives the same run, bit for bit, at whatever speed the graph allows.

Realtime: a steady-clock timer samples every ``period``; the most recent command is applied
(the valve goes to its centre when no command arrived within ``realtime.command_timeout``:
the plant side's own fail-safe when the controller stops; each such stop is counted in
``command_timeouts`` and logged once). Lockstep needs no such timeout: without an answer
sim time stops and nothing is integrated, the sample is only sent again.

Bad commands: a payload on ``valve_command`` that does not decode is dropped, counted in
``dropped_commands`` and logged (rate-limited); a command whose voltage is not finite is the
loop's fault for that period: the valve is held at its centre instead (as a missing command
holds it in realtime; in lockstep the step is taken with the centre, so the run goes on),
counted in ``non_finite_commands`` and logged. A finite voltage outside 0-10 V saturates in
the valve model, as the real valve does.

Start gate (lockstep): step 0 is sent once ``lockstep.expected_subscribers`` readers of the
measurement and a command writer are matched, and, with ``lockstep.wait_for_recorder``, once
a bag recorder has announced on ``_recorder_ready`` that it has matched every publisher it
records (a recorder in another process would otherwise miss the first samples of a topic it
had not matched yet). Waiting ends after ``lockstep.start_timeout`` with a warning.

Topics (relative names; ``/clock`` is absolute):
    publishes  ``measurement`` (Measurement), ``plant_state`` (PlantState), ``/clock``
    subscribes ``valve_command`` (ValveCommand), ``_recorder_ready`` (std_msgs/Bool, latched;
               only with ``lockstep.wait_for_recorder``)
"""

import json
import math
import time

from builtin_interfaces.msg import Time
from pneumatic_servo_control.ros.cdr import get_codec
from pneumatic_servo_control.ros.parameters import DeclaredParameters
from pneumatic_servo_control.ros.qos import loop_qos, ready_qos, READY_TOPIC
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.runner import run_node
from pneumatic_servo_control.schema.plant import PLANT_PARAMETERS
from pneumatic_servo_control.schema.simulator import SIMULATOR_PARAMETERS
from pneumatic_servo_msgs.msg import Measurement, PlantState, ValveCommand
from pneumatic_servo_sim.plant_factory import make_plant
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Bool

#: A lockstep watchdog tick this late (s; it runs every 5 ms) means the process was stalled.
STALL_GAP = 0.05


class PlantSimulator(Node):
    """Simulated plant side: publishes measurements, applies valve commands."""

    def __init__(self, **kwargs):
        super().__init__('plant_simulator', **kwargs)
        values = DeclaredParameters(self, PLANT_PARAMETERS + SIMULATOR_PARAMETERS).values
        plant_values = {spec.name: values[spec.name] for spec in PLANT_PARAMETERS}
        self.mode = values['mode']
        self.period = values['period']
        self.period_ns = int(round(self.period * 1e9))
        duration = values['duration']
        self.total_steps = int(round(duration / self.period)) if duration > 0 else None
        if self.mode != 'lockstep' and plant_values['rig.io_delay'] < 0.0:
            # On the wall clock the loop's own latency delays each command already (the
            # measured default of rig_parameters.yaml stands in for it in lockstep runs).
            plant_values['rig.io_delay'] = 0.0
        self.plant = make_plant(plant_values)
        self.model = plant_values['model']
        self.done_future = Future() if values['exit_when_done'] else None
        self.done = False
        self.k = 0
        self.missed_answers = 0
        self.command_timeouts = 0
        self.non_finite_commands = 0
        self._stale = False
        self.wall_start = None
        self.wall_end = None
        # CPU time of this node's thread over the run: in composed mode the whole loop's,
        # a figure that other load on the machine disturbs less than the wall time.
        self._cpu_start = None
        self._cpu_end = None
        self._values = values
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Raw (serialized) messages on the loop topics: see ros.cdr for why. /clock's CDR is
        # that of its only field, a builtin_interfaces/Time.
        self._meas_codec = get_codec(Measurement)
        self._clock_codec = get_codec(Time)
        self._truth_codec = get_codec(PlantState)
        self._u = 0.0
        self._pressures = plant_values['sensor.pressures']
        self._p = (0.0, 0.0)  # 0 Pa in the message: not measured
        self._last_command_wall = None
        self._sent_wall = None
        self._meas_pub = self.create_publisher(Measurement, 'measurement', loop_qos())
        self._truth_pub = self.create_publisher(PlantState, 'plant_state', loop_qos())
        self.dropped_messages = DroppedMessages(self.get_logger())
        self._cmd_sub = subscribe_decoded(self, ValveCommand, 'valve_command', self._on_command,
                                          loop_qos(), self.dropped_messages)
        self.recorder_ready = None  # None: not waited for; then False until announced
        if self.mode == 'lockstep' and values['lockstep.wait_for_recorder']:
            self.recorder_ready = False
            self.create_subscription(Bool, READY_TOPIC, self._on_recorder_ready, ready_qos())
        if self.mode == 'lockstep':
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', loop_qos(depth=10))
            self._wait_started = self._last_watch = time.monotonic()
            self._timer = self.create_timer(0.005, self._lockstep_watchdog, clock=self._steady)
        else:
            self._clock_pub = None
            self._timer = self.create_timer(self.period, self._realtime_tick, clock=self._steady)
        self.get_logger().info(
            f"plant '{self.model}', mode {self.mode}, period {self.period:g} s, "
            f"duration {duration:g} s, seed {plant_values['seed']}")

    # -- lockstep ---------------------------------------------------------------------------
    def _lockstep_watchdog(self):
        if self.done:
            return
        now = time.monotonic()
        gap, self._last_watch = now - self._last_watch, now
        if self._sent_wall is None:  # not started: wait for the graph to be connected
            # Matched endpoints, not the graph's list: a node can appear in the graph before
            # DDS has connected it, and a sample sent then would be lost to it.
            ready = (self._meas_pub.get_subscription_count()
                     >= self._values['lockstep.expected_subscribers']
                     and self._cmd_sub.get_publisher_count() >= 1
                     and self._recorder_connected())
            waited = now - self._wait_started
            if ready or waited > self._values['lockstep.start_timeout']:
                if not ready:
                    self.get_logger().warning(
                        f'starting after {waited:.1f} s without the full graph connected'
                        + (' (no bag recorder ready: the run is not fully recorded)'
                           if self.recorder_ready is False else ''))
                self.wall_start = now
                self._cpu_start = time.thread_time()
                self._sample()
                self._publish_sample()
            return
        # The wait counts the time this node was running: after a stall of the process
        # itself (this tick late by far more than its 5 ms), an answer that came meanwhile
        # is still queued behind this tick, and the stalled time is no wait for it.
        if gap > STALL_GAP:
            self._sent_wall = min(now, self._sent_wall + gap)
        if now - self._sent_wall > self._values['lockstep.step_timeout']:
            self.missed_answers += 1
            self.get_logger().warning(
                f'no valve command for t = {self.k * self.period:.3f} s within '
                f"{self._values['lockstep.step_timeout']:g} s; sending the sample again "
                f'(missed answers: {self.missed_answers})')
            self._publish_sample()

    def _on_recorder_ready(self, msg):
        if msg.data and not self.recorder_ready:
            self.recorder_ready = True
            self.get_logger().info('bag recorder ready')

    def _recorder_connected(self):
        """
        Tell whether the recorder has matched its publishers, and this node's have matched it.

        Matching is per side: the recorder's announcement says its readers have matched
        every writer; this side's writers must also have matched the readers (the graph's
        list of subscribers is the reference), or their first samples never reach it.
        """
        if self.recorder_ready is None:
            return True
        if not self.recorder_ready:
            return False
        return all(pub.get_subscription_count() >= self.count_subscribers(pub.topic_name)
                   for pub in (self._meas_pub, self._truth_pub, self._clock_pub))

    def _publish_sample(self):
        """Publish /clock, the measurement and the true state for the current step k."""
        stamp_ns = self.k * self.period_ns
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        self._clock_pub.publish(self._clock_codec.encode(sec=sec, nanosec=nanosec))
        self._publish_measurement(stamp_ns)
        self._sent_wall = time.monotonic()

    def _sample(self):
        """Read the sensors: position, then (with sensor.pressures) the chamber pressures."""
        self._y = self.plant.measure()
        if self._pressures:
            self._p = self.plant.measure_pressures()

    def _publish_measurement(self, stamp_ns):
        self._meas_pub.publish(self._meas_codec.encode(
            stamp_ns, position=self._y, sequence=self.k, pressure_a=float(self._p[0]),
            pressure_b=float(self._p[1])))
        if self._truth_pub.get_subscription_count():  # analysis only: skip when unheard
            truth = self.plant.true_sample()
            self._truth_pub.publish(self._truth_codec.encode(
                stamp_ns, position=float(truth.position), velocity=float(truth.velocity),
                acceleration=float(truth.acceleration), pressure_a=float(truth.pressure_a),
                pressure_b=float(truth.pressure_b), valve_voltage=ValveCommand.CENTRE + self._u,
                model=self.model))

    def _on_command(self, msg):
        u = self._command_volts(msg.voltage)
        if self.mode != 'lockstep':
            self._u = u
            self._last_command_wall = time.monotonic()
            return
        if self.done or self._sent_wall is None:
            return
        if msg.stamp_ns != self.k * self.period_ns:
            return  # an answer to a sample sent twice, already applied
        self._u = u
        self.plant.step(self._u, self.period)
        self.k += 1
        if self.total_steps is not None and self.k >= self.total_steps:
            self._finish()
            return
        self._sample()
        self._publish_sample()

    def _command_volts(self, voltage):
        """Return the valve command from the centre, V: 0 (the centre) for a non-finite one."""
        if math.isfinite(voltage):
            return voltage - ValveCommand.CENTRE
        self.non_finite_commands += 1
        self.get_logger().warning(
            f'valve command {voltage!r} V is not finite: valve at its centre for this period '
            f'({self.non_finite_commands} so far)', throttle_duration_sec=1.0)
        return 0.0

    # -- realtime ---------------------------------------------------------------------------
    def _realtime_tick(self):
        if self.done:
            return
        now = time.monotonic()
        if self.wall_start is None:
            self.wall_start = now
        else:
            stale = (self._last_command_wall is None or now - self._last_command_wall
                     > self._values['realtime.command_timeout'])
            if stale:
                self._u = 0.0  # no fresh command: valve to its safe centre
                if not self._stale and self._last_command_wall is not None:
                    self.command_timeouts += 1
                    self.get_logger().warning(
                        f"no valve command for {self._values['realtime.command_timeout']:g} "
                        's: valve to its centre until commands come again')
            self._stale = stale
            self.plant.step(self._u, self.period)
            self.k += 1
        if self.total_steps is not None and self.k >= self.total_steps:
            self._finish()
            return
        self._sample()
        self._publish_measurement(self.get_clock().now().nanoseconds)

    def _finish(self):
        self.done = True
        self.wall_end = time.monotonic()
        if self._cpu_start is not None:
            self._cpu_end = time.thread_time()
        wall = self.wall_end - self.wall_start
        self.get_logger().info(
            f'run complete: {self.k} steps ({self.k * self.period:g} s) in {wall:.2f} s wall, '
            f'real-time factor {self.k * self.period / max(wall, 1e-9):.1f}, '
            f'missed answers {self.missed_answers}')
        if self.done_future is not None:
            self.done_future.set_result(True)

    def close(self):
        """Write the statistics file, if one was asked for."""
        if self._values['stats_file']:
            with open(self._values['stats_file'], 'w') as f:
                json.dump(self.stats(), f, indent=2)

    def stats(self):
        """Run statistics for reports."""
        wall = None
        if self.wall_start is not None and self.wall_end is not None:
            wall = self.wall_end - self.wall_start
        return {'steps': self.k, 'sim_time_s': self.k * self.period, 'wall_s': wall,
                'thread_cpu_s': (None if self._cpu_end is None
                                 else self._cpu_end - self._cpu_start),
                'missed_answers': self.missed_answers,
                'command_timeouts': self.command_timeouts,
                'non_finite_commands': self.non_finite_commands,
                'dropped_commands': self.dropped_messages.total}


def main(args=None):
    """Run the plant simulator as its own process."""
    run_node(PlantSimulator, args)


if __name__ == '__main__':
    main()
