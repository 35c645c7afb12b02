"""
Replay a recorded bag: publish its topics with their recorded timing, /clock included.

    python -m pneumatic_servo_bringup.replay BAG [--rate 1.0] [--topics /measurement ...]

Messages are published in log-time order as the CDR bytes stored in the bag (no decoding),
each at wall time (log_time - first log_time) / rate after the start; ``--rate 0`` publishes
as fast as the subscribers take them. ``/clock`` is replayed from the bag like any other
topic, so nodes with ``use_sim_time`` follow the recorded sim time (do not run a second
/clock source).

Streaming: a first pass counts the topics (and checks ``--topics``: a name the bag does not
have is an error, with the names it has), the second publishes while it reads; messages are
put in log-time order through a window of ``REORDER_NS`` of log time (a bag is written in
arrival order, nearly sorted), so memory stays bounded by that window, not the bag.

Types: a publisher needs the installed message class of each type. It is imported only for
a type the project knows (ROS 2 Jazzy's and pneumatic_servo_msgs'), whose package the ament
index lists as an interface package, and whose definition stored in the bag equals the
installed one (both read with rosbags); a topic of any other type is named and not replayed.
No module named in a bag is imported (a schema named ``this/msg/Zen`` imports nothing).

The rig: while a rig driver is on the graph (a node named ``graph.RIG_DRIVER``, or one of
that name subscribing to a replayed topic), the topics that drive the loop (``LOOP_INPUTS``:
valve_command, measurement, reference, /clock) are not replayed, neither at the start nor
once a driver appears during playback, unless ``allow_rig`` (``--allow-rig``) says so.

Publishing is done from a 1 ms steady-clock timer in bursts of at most ``burst`` messages,
so that subscribers on the same executor are served between bursts; the publishers keep the
last ``depth`` messages, reliable, so a subscriber that keeps up loses nothing.
"""

import heapq
import re
import time

from pneumatic_servo_bringup.bag_reader import open_bag, printable
from pneumatic_servo_bringup.graph import RIG_DRIVER
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

#: Log-time window within which the player restores time order (ns).
REORDER_NS = 2_000_000_000
#: Topics (last name) that make the loop move: never replayed onto a rig unless allowed.
LOOP_INPUTS = ('valve_command', 'measurement', 'reference', 'clock')
_TYPE_NAME = re.compile(r'[a-z][a-z0-9_]*/msg/[A-Z][A-Za-z0-9]*')


class ReplayError(Exception):
    """The bag cannot be replayed as asked; the message says why."""


def _installed_interface(package, name):
    """Tell whether the ament index lists pkg/msg/Name as an installed interface."""
    try:
        from ament_index_python.packages import PackageNotFoundError  # noqa: F401
        from ament_index_python.resources import get_resource
    except ImportError:
        return True  # no ament index here: the project's type list alone decides
    try:
        content, _ = get_resource('rosidl_interfaces', package)
    except LookupError:
        return False
    return any(line.strip() in (f'msg/{name}.msg', f'msg/{name}.idl')
               for line in content.splitlines())


def message_class(type_name, schema, known):
    """
    Return the rclpy class of a recorded type, or raise a ReplayError saying why not.

    ``schema``: the bag's mcap Schema of it; ``known``: the project's rosbags typestore.
    """
    from pneumatic_servo_bringup.bag_reader import _parse_schema
    from pneumatic_servo_bringup.typestore import import_type
    shown = printable(type_name)
    if not isinstance(type_name, str) or not _TYPE_NAME.fullmatch(type_name) or \
            type_name not in known.fielddefs:
        raise ReplayError(f'type {shown} is not a ROS 2 message type known here (Jazzy '
                          'or pneumatic_servo_msgs); nothing is imported for it')
    package, _, name = type_name.split('/')
    if not _installed_interface(package, name):
        raise ReplayError(f'type {shown}: {package} is not an installed interface package')
    if schema is None or schema.encoding != 'ros2msg':
        raise ReplayError(f'type {shown}: the bag stores no ros2msg definition of it')
    types, error = _parse_schema(type_name, schema.data.decode('utf8', 'replace'))
    if error is not None:
        raise ReplayError(f'type {shown}: the definition stored in the bag does not parse '
                          f'({printable(error)})')
    differs = sorted(n for n, d in types.items() if known.fielddefs.get(n) != d)
    if differs:
        raise ReplayError(f'type {shown}: the bag defines {printable(", ".join(differs))} '
                          'otherwise than the installed interfaces (recorded with another '
                          'version?)')
    return import_type(type_name)


def _ordered(bag, topics):
    """(log time, seq, topic, data) in log-time order, within REORDER_NS (module docs)."""
    heap = []
    newest = None
    for seq, m in enumerate(bag.messages(topics=topics, decode=False)):
        heapq.heappush(heap, (m.log_time_ns, seq, m.topic, m.data))
        newest = m.log_time_ns if newest is None else max(newest, m.log_time_ns)
        while heap and heap[0][0] <= newest - REORDER_NS:
            yield heapq.heappop(heap)
    while heap:
        yield heapq.heappop(heap)


class BagPlayer(Node):
    """
    Publishes the messages of one bag with their recorded timing.

    Args:
        bag_path: bag directory or .mcap file (an unclosed bag replays up to its last flush).
        rate: playback speed factor (2.0 = twice as fast); <= 0 means as fast as possible.
        topics: only these topics (None = all); a name not in the bag is a ReplayError.
        wait_for: topics whose publishers must have a subscriber before playback starts
            (for lockstep consumers that would otherwise miss the first messages).
        start_timeout: wall seconds to wait for them at most.
        burst: most messages published per timer tick.
        allow_rig: replay the loop's inputs even with a rig driver on the graph.
        discovery_s: wall seconds of graph discovery before the rig check and the start.

    Raises:
        BagError (not a bag), ReplayError (unknown topic, nothing to replay).
    """

    def __init__(self, bag_path, rate=1.0, topics=None, wait_for=(), start_timeout=10.0,
                 burst=20, depth=1000, allow_rig=False, discovery_s=0.3,
                 node_name='bag_player', **kwargs):
        super().__init__(node_name, **kwargs)
        from pneumatic_servo_bringup.typestore import project_typestore
        self.bag = bag = open_bag(bag_path)
        self.rate = float(rate)
        self.burst = int(burst)
        self.allow_rig = bool(allow_rig)
        counts = {}
        for m in bag.messages(decode=False):
            counts[m.topic] = counts.get(m.topic, 0) + 1
        if topics is not None:
            unknown = [t for t in topics if t not in counts]
            if unknown:
                raise ReplayError(f'{printable(bag_path)}: no topic '
                                  f'{printable(", ".join(unknown))} in the bag; it has '
                                  f'{printable(", ".join(sorted(counts))) or "none"}')
        selected = sorted(counts) if topics is None else list(dict.fromkeys(topics))
        self.problems = list(bag.problems)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        known = project_typestore()
        self._pubs = {}
        for topic in selected:
            schema = bag.topic_schemas.get(topic)
            type_name = schema.name if schema is not None else None
            try:
                cls = message_class(type_name, schema, known)
            except ReplayError as exc:
                self.problems.append(f'topic {printable(topic)} not replayed: {exc}')
                continue
            try:
                self._pubs[topic] = self.create_publisher(cls, topic, qos)
            except Exception as exc:  # noqa: B902 - rclpy's InvalidTopicNameException & co.
                self.problems.append(f'topic {printable(topic)} not replayed: not a valid '
                                     f'topic name here ({type(exc).__name__})')
        if not self._pubs:
            raise ReplayError(f'{printable(bag_path)}: nothing to replay'
                              + ('' if not self.problems else ': ' + '; '.join(self.problems)))
        #: Messages to publish (of the topics replayed).
        self.total = sum(counts[t] for t in self._pubs)
        self._stream = _ordered(bag, list(self._pubs))
        self._next = next(self._stream, None)
        self._wait_for = [self._pubs[t] for t in wait_for if t in self._pubs]
        self._created = time.monotonic()
        self._discovery_s = float(discovery_s)
        self._start_deadline = self._created + start_timeout
        self._next_rig_check = 0.0
        #: Why the player stopped before the end (a rig driver appeared), or None.
        self.refused = None
        self.index = 0
        self.published = 0
        self.done_future = Future()
        self._t0_wall = None
        self._t0_bag = self._next[0] if self._next is not None else 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(0.001, self._tick, clock=self._steady)
        if self._next is None:
            self.done_future.set_result(True)
        self.get_logger().info(f'replaying {self.total} messages on {len(self._pubs)} '
                               f'topics from {printable(bag_path)} at rate {self.rate:g}')

    @property
    def bag_time_s(self):
        """Return the bag time published up to, from the first message (s)."""
        if self._next is None:
            return None
        return (self._next[0] - self._t0_bag) / 1e9

    def rig_drivers(self):
        """Fully qualified names of rig drivers on the graph (see the module docs)."""
        found = {f"{ns.rstrip('/')}/{name}" for name, ns in
                 self.get_node_names_and_namespaces() if name == RIG_DRIVER.name}
        for topic in self._pubs:
            for info in self.get_subscriptions_info_by_topic(topic):
                if info.node_name == RIG_DRIVER.name:
                    found.add(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return sorted(found)

    def _check_rig(self):
        """Drop the loop's inputs while a rig driver is present; False when nothing is left."""
        if self.allow_rig:
            return True
        drivers = self.rig_drivers()
        if not drivers:
            return True
        inputs = [t for t in self._pubs if t.rsplit('/', 1)[-1] in LOOP_INPUTS]
        if inputs:
            self.refused = (f'a rig driver is on the graph ({", ".join(drivers)}): the loop '
                            f'inputs {", ".join(inputs)} are not replayed onto it (stop the '
                            'driver, use another ROS_DOMAIN_ID, or pass --allow-rig)')
            self.get_logger().error(self.refused)
            for topic in inputs:
                self.destroy_publisher(self._pubs.pop(topic))
        return bool(self._pubs)

    def _finish(self):
        self._timer.cancel()
        if not self.done_future.done():
            self.done_future.set_result(True)

    def _tick(self):
        if self.done_future.done():
            self._timer.cancel()
            return
        now = time.monotonic()
        if now >= self._next_rig_check and now - self._created >= self._discovery_s:
            self._next_rig_check = now + 0.5
            if not self._check_rig():
                self._finish()
                return
        if self._t0_wall is None:
            if now - self._created < self._discovery_s:
                return
            ready = all(p.get_subscription_count() for p in self._wait_for)
            if not ready and now < self._start_deadline:
                return
            self._t0_wall = now
        limit = None
        if self.rate > 0:
            limit = self._t0_bag + (now - self._t0_wall) * self.rate * 1e9
        for _ in range(self.burst):
            item = self._next
            if item is None:
                break
            t_ns, _, topic, data = item
            if limit is not None and t_ns > limit:
                break
            pub = self._pubs.get(topic)
            if pub is not None:
                pub.publish(data)
                self.published += 1
            self.index += 1
            self._next = next(self._stream, None)
        if self._next is None:
            self.problems.extend(p for p in self.bag.problems if p not in self.problems)
            self._finish()


class _Progress:
    """Progress on stderr: one line updated in place on a terminal, a line each 5 s if not."""

    def __init__(self, player, stream):
        self.player, self.stream = player, stream
        self.tty = stream.isatty()
        self.every = 0.5 if self.tty else 5.0
        self.next = time.monotonic() + self.every

    def line(self):
        p = self.player
        share = 100.0 * p.index / p.total if p.total else 100.0
        bag_t = p.bag_time_s
        at = '' if bag_t is None else f', bag time {bag_t:.1f} s'
        return f'replay: {p.index}/{p.total} messages ({share:.0f} %){at}'

    def update(self, final=False):
        now = time.monotonic()
        if not final and now < self.next:
            return
        self.next = now + self.every
        if self.tty:
            self.stream.write('\r' + self.line() + ('\n' if final else ''))
        else:
            self.stream.write(self.line() + '\n')
        self.stream.flush()


def main(argv=None):
    """
    Command line entry point (installed as `replay`).

    Exit status: 0 when everything asked for was published, 1 when the bag is damaged, a
    topic could not be replayed or a rig driver stopped it, 2 for a bad command line, a
    missing or unreadable bag or an unknown topic.
    """
    import argparse
    import signal
    import sys

    import rclpy
    from rclpy.executors import ExternalShutdownException

    from pneumatic_servo_bringup.bag_reader import BagError
    from pneumatic_servo_control.ros.runner import make_executor
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_args = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i + 1:]
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='speed factor (0: as fast as possible)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these topics (each must be in the bag)')
    parser.add_argument('--wait-for', nargs='+', default=(), metavar='TOPIC',
                        help='start once these topics have a subscriber')
    parser.add_argument('--allow-rig', action='store_true',
                        help='replay valve_command, measurement, reference and /clock even '
                        'with a rig driver on the graph (it would move the rig)')
    parser.add_argument('--no-progress', action='store_true', help='no progress on stderr')
    args = parser.parse_args(args_in)
    from pneumatic_servo_bringup.typestore import MissingDependency, require_rosbags
    try:
        require_rosbags()
    except MissingDependency as exc:
        parser.error(str(exc))
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'] + ros_args)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    code = 0
    try:
        try:
            node = BagPlayer(args.bag, rate=args.rate, topics=args.topics,
                             wait_for=args.wait_for, allow_rig=args.allow_rig)
        except (BagError, ReplayError) as exc:
            print(f'replay: error: {printable(exc)}', file=sys.stderr)
            return 2
        for problem in node.problems:
            print(f'replay: {printable(problem)}', file=sys.stderr)
        progress = None if args.no_progress else _Progress(node, sys.stderr)
        executor = make_executor()
        executor.add_node(node)
        reported = len(node.problems)
        while not node.done_future.done() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            if progress is not None:
                progress.update()
        if progress is not None:
            progress.update(final=True)
        for problem in node.problems[reported:]:
            print(f'replay: {printable(problem)}', file=sys.stderr)
        print(f'replay: published {node.published} messages')
        if node.refused:
            print(f'replay: stopped: {node.refused}', file=sys.stderr)
        code = 1 if (node.problems or node.refused) else 0
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    import sys
    sys.exit(main())
