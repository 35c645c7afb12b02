"""
Replay a recorded bag: publish its topics with their recorded timing, /clock included.

    python -m pneumatic_servo_bringup.replay BAG [--rate 1.0] [--topics /measurement ...]

Messages are published in log-time order as the CDR bytes stored in the bag (no decoding),
each at wall time (log_time - first log_time) / rate after the start; ``--rate 0`` publishes
as fast as the subscribers take them. ``/clock`` is replayed from the bag like any other
topic, so nodes with ``use_sim_time`` follow the recorded sim time (do not run a second
/clock source). The message types must be importable (source the workspace), as for
``ros2 bag play``.

Publishing is done from a 1 ms steady-clock timer in bursts of at most ``burst`` messages,
so that subscribers on the same executor are served between bursts; the publishers keep the
last ``depth`` messages, reliable, so a subscriber that keeps up loses nothing.
"""

import argparse
import signal
import sys
import time

from pneumatic_servo_bringup.bag_reader import open_bag
from pneumatic_servo_bringup.typestore import import_type
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future


class BagPlayer(Node):
    """
    Publishes the messages of one bag with their recorded timing.

    Args:
        bag_path: bag directory or .mcap file (an unclosed bag replays up to its last flush).
        rate: playback speed factor (2.0 = twice as fast); <= 0 means as fast as possible.
        topics: only these topics (None = all).
        wait_for: topics whose publishers must have a subscriber before playback starts
            (for lockstep consumers that would otherwise miss the first messages).
        start_timeout: wall seconds to wait for them at most.
        burst: most messages published per timer tick.
    """

    def __init__(self, bag_path, rate=1.0, topics=None, wait_for=(), start_timeout=10.0,
                 burst=20, depth=1000, node_name='bag_player', **kwargs):
        super().__init__(node_name, **kwargs)
        bag = open_bag(bag_path)
        self.bag = bag
        self.rate = float(rate)
        self.burst = int(burst)
        messages = [(m.log_time_ns, i, m.topic, m.type, m.data)
                    for i, m in enumerate(bag.messages(topics=topics, decode=False))]
        messages.sort()  # by log time; the recording order breaks ties
        self._messages = messages
        self.problems = list(bag.problems)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self._pubs = {}
        for _, _, topic, type_name, _ in messages:
            if topic not in self._pubs:
                self._pubs[topic] = self.create_publisher(import_type(type_name), topic, qos)
        self._wait_for = [self._pubs[t] for t in wait_for if t in self._pubs]
        self._start_deadline = time.monotonic() + start_timeout
        self.index = 0
        self.published = 0
        self.done_future = Future()
        self._t0_wall = None
        self._t0_bag = messages[0][0] if messages else 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(0.001, self._tick, clock=self._steady)
        if not messages:
            self.done_future.set_result(True)
        self.get_logger().info(f'replaying {len(messages)} messages on {len(self._pubs)} '
                               f'topics from {bag_path} at rate {self.rate:g}')

    def _tick(self):
        if self.done_future.done():
            self._timer.cancel()
            return
        now = time.monotonic()
        if self._t0_wall is None:
            ready = all(p.get_subscription_count() for p in self._wait_for)
            if not ready and now < self._start_deadline:
                return
            self._t0_wall = now
        limit = None
        if self.rate > 0:
            limit = self._t0_bag + (now - self._t0_wall) * self.rate * 1e9
        messages = self._messages
        for _ in range(self.burst):
            if self.index >= len(messages):
                break
            t_ns, _, topic, _, data = messages[self.index]
            if limit is not None and t_ns > limit:
                break
            self._pubs[topic].publish(data)
            self.index += 1
            self.published += 1
        if self.index >= len(messages):
            self.done_future.set_result(True)


def main(argv=None):
    """Command line entry point (installed as `replay`)."""
    from rclpy.executors import ExternalShutdownException

    from pneumatic_servo_control.ros.runner import make_executor, spin_until_done
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_args = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i + 1:]
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bag', metavar='BAG')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed factor (0: as fast as possible)')
    parser.add_argument('--topics', nargs='+', default=None)
    parser.add_argument('--wait-for', nargs='+', default=(), metavar='TOPIC',
                        help='start once these topics have a subscriber')
    args = parser.parse_args(args_in)
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'] + ros_args)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        node = BagPlayer(args.bag, rate=args.rate, topics=args.topics, wait_for=args.wait_for)
        for problem in node.problems:
            print(f'replay: {problem}', file=sys.stderr)
        executor = make_executor()
        executor.add_node(node)
        spin_until_done(executor, node.done_future)
        print(f'replay: published {node.published} messages')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
