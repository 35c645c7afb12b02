"""Bag recorder node: the experiment's topics into a rosbag2 directory (MCAP, metadata v9).

    python -m pneumatic_servo_bringup.recorder -o runs/my_bag [--topics /measurement ...]

What it writes (with rosbags, pure Python): ``<bag>/metadata.yaml`` (version 9, storage
``mcap``) and ``<bag>/<bag>.mcap`` with profile ``ros2``, one ``ros2msg`` schema per type (the
project's .msg files with their dependencies), ``cdr`` channels carrying the publishers'
offered QoS profiles, and the messages exactly as received (raw subscriptions: the CDR bytes
are never decoded and re-encoded).

Timestamps: the log time of a message is its ``header.stamp`` when the type starts with a
``std_msgs/Header`` (all loop topics: in lockstep that is the sim time t_k the sample is
for, independent of the order deliveries happen in), the value itself for ``/clock``, and the
recorder's clock otherwise (``/parameter_events``; with ``use_sim_time`` true, which is the
default here, that is sim time, as ``ros2 bag record --use-sim-time`` does).

Crash safety: rosbags writes the MCAP summary, the footer and metadata.yaml only at close.
So that a SIGKILL loses at most ``flush_period`` (default 0.5 s wall) of data, a steady-clock
timer closes the pending MCAP chunk and flushes the file to the kernel; each chunk holds the
schema and channel records of the connections added while it was open, so the file up to the
last flush is readable by the mcap library's non-seeking reader even without a footer
(``bag_reader`` falls back to that and reports the bag as not closed). SIGINT and SIGTERM
close the bag properly.

Composed in one process with the loop (what the experiment runner does)::

    recorder = make_recorder(context, bag_dir)       # after the loop's nodes exist
    executor.add_node(recorder)
    ...spin the run...
    recorder.close()            # before destroy_node and before the context shuts down
    recorder.destroy_node()

``close()`` is idempotent; a recorder that is never closed leaves a bag that is still
readable up to its last flush, but has no metadata.yaml.
"""

import argparse
import importlib
import pathlib
import signal
import struct
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: The experiment's topics and their types (relative names resolve in the node's namespace).
EXPERIMENT_TOPICS = {
    'measurement': 'pneumatic_servo_msgs/msg/Measurement',
    'reference': 'pneumatic_servo_msgs/msg/Reference',
    'valve_command': 'pneumatic_servo_msgs/msg/ValveCommand',
    'controller_state': 'pneumatic_servo_msgs/msg/ControllerState',
    'tracking_error': 'pneumatic_servo_msgs/msg/TrackingError',
    'plant_state': 'pneumatic_servo_msgs/msg/PlantState',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/clock': 'rosgraph_msgs/msg/Clock',
}

#: The stamp of a leading std_msgs/Header (and of /clock): bytes 4..12 of the CDR.
_STAMP = struct.Struct('<iI')
#: MCAP Message record up to its data: opcode, record length, channel id, sequence,
#: log time, publish time (the length counts the 22 bytes after the length field + data).
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')
#: rosbags closes a chunk above 1 MiB; the same here (flushes close them earlier).
_CHUNK_BYTES = 2 ** 20
_NS = 1_000_000_000


def project_typestore():
    """A rosbags typestore with the Jazzy types and the pneumatic_servo_msgs types."""
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(_msg_dir().glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(),
                                        f'pneumatic_servo_msgs/msg/{path.stem}'))
    store.register(types)
    return store


def _msg_dir():
    """Installed .msg files of pneumatic_servo_msgs (the source tree as a fallback)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = pathlib.Path(get_package_share_directory('pneumatic_servo_msgs')) / 'msg'
        if path.is_dir():
            return path
    except Exception:  # noqa: B902 - not on the ament index: use the sources
        pass
    return pathlib.Path(__file__).resolve().parents[2] / 'pneumatic_servo_msgs' / 'msg'


def import_type(type_name):
    """The rclpy message class of 'pkg/msg/Type' (rosidl_runtime_py may be missing here)."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def _has_header(store, type_name):
    fields = store.fielddefs[type_name][1]
    if not fields:
        return False
    _, (kind, detail) = fields[0]
    return detail == 'std_msgs/msg/Header' or (isinstance(detail, tuple)
                                               and detail[0] == 'std_msgs/msg/Header')


def _rosbags_qos(profile):
    """rclpy QoSProfile (or a publisher's offered one) -> rosbags Qos."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def duration(d):
        ns = d.nanoseconds if hasattr(d, 'nanoseconds') else 0
        if ns >= 2 ** 63 - 1 or ns < 0:  # "infinite" in rmw: rosbag2 writes 0 as well
            ns = 0
        return QosTime(*divmod(int(ns), _NS))

    return Qos(QosHistory(int(profile.history)), int(profile.depth),
               QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
               duration(profile.deadline), duration(profile.lifespan),
               QosLiveliness(int(profile.liveliness)),
               duration(profile.liveliness_lease_duration),
               bool(profile.avoid_ros_namespace_conventions))


class BagRecorder(Node):
    """Records topics into a rosbag2 MCAP directory through raw subscriptions.

    Args:
        bag_dir: the bag directory to create (must not exist).
        topics: {topic: 'pkg/msg/Type'} or a list of topic names; None = EXPERIMENT_TOPICS.
            A name without a known type (not in EXPERIMENT_TOPICS) is subscribed to once
            the graph shows its type (polled every 0.1 s, as rosbag2 does).
        flush_period: wall seconds between flushes of the file (crash safety).
        depth: history depth of the subscriptions (the loop publishes a burst per step).
        node_name, kwargs: passed to rclpy's Node (context, namespace, parameter_overrides).
    """

    def __init__(self, bag_dir, topics=None, flush_period=0.5, depth=1000,
                 node_name='bag_recorder', **kwargs):
        overrides = list(kwargs.pop('parameter_overrides', []))
        if not any(p.name == 'use_sim_time' for p in overrides):
            overrides.append(Parameter('use_sim_time', value=True))
        super().__init__(node_name, parameter_overrides=overrides, **kwargs)
        from rosbags.rosbag2 import StoragePlugin, Writer
        if topics is None:
            topics = dict(EXPERIMENT_TOPICS)
        elif not isinstance(topics, dict):
            topics = {t: EXPERIMENT_TOPICS.get(t, EXPERIMENT_TOPICS.get(t.lstrip('/')))
                      for t in topics}
        self.bag_dir = pathlib.Path(bag_dir)
        self.depth = depth
        self.store = project_typestore()
        self.writer = Writer(self.bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.closed = False
        self.counts = {}
        self.flushes = 0
        self._pending = {}  # resolved topic -> type name, waiting for discovery
        self._subs = {}
        self._connections = {}
        # Stamp extraction per topic: 'header', 'clock' or None (the recorder's clock).
        for topic, type_name in topics.items():
            resolved = self.resolve_topic_name(topic)
            if type_name is None:
                self._pending[resolved] = None
            else:
                self._subscribe(resolved, type_name)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(flush_period, self.flush, clock=self._steady)
        self._discovery_timer = None
        self.announced_matched = False
        self._matched_timer = self.create_timer(0.05, self._check_matched, clock=self._steady)
        if self._pending:
            self._discovery_timer = self.create_timer(0.1, self._discover, clock=self._steady)
        self.get_logger().info(f'recording {len(topics)} topics into {self.bag_dir}')

    # -- subscriptions ------------------------------------------------------------------------
    def all_matched(self):
        """True when every subscription has a matched publisher (DDS matching, not graph)."""
        return not self._pending and all(s.get_publisher_count() for s in self._subs.values())

    def _check_matched(self):
        # A publisher may start before this side has matched it (its first samples are
        # then lost here); this line lets a supervisor wait for it.
        if self.all_matched():
            self.announced_matched = True
            self._matched_timer.cancel()
            self.get_logger().info(f'all {len(self._subs)} topics matched')

    def _discover(self):
        names_and_types = dict(self.get_topic_names_and_types())
        for topic in list(self._pending):
            types = names_and_types.get(topic)
            if types:
                del self._pending[topic]
                self._subscribe(topic, types[0])
        if not self._pending and self._discovery_timer is not None:
            self._discovery_timer.cancel()

    def _subscribe(self, topic, type_name):
        if type_name not in self.store.fielddefs:
            self.get_logger().warning(f'{topic}: type {type_name} has no definition here; '
                                      'not recorded')
            return
        msg_class = import_type(type_name)
        qos = self._adapted_qos(topic)
        if type_name == 'rosgraph_msgs/msg/Clock':
            stamp = 'clock'
        elif _has_header(self.store, type_name):
            stamp = 'header'
        else:
            stamp = None
        self.counts[topic] = 0
        self._subs[topic] = self.create_subscription(
            msg_class, topic, self._callback(topic, type_name, stamp), qos, raw=True)

    def _adapted_qos(self, topic):
        """Reliable / transient-local only when every current publisher offers it (rosbag2)."""
        offers = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
        durable = bool(offers) and all(
            o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else
            ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if durable else
            DurabilityPolicy.VOLATILE)

    def _offered_profiles(self, topic, fallback):
        offers = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
        return [_rosbags_qos(o) for o in offers] or [_rosbags_qos(fallback)]

    def _callback(self, topic, type_name, stamp):
        # Bound locals: this runs for every message of the run.
        storage_write = None
        counts = self.counts
        unpack = _STAMP.unpack_from
        clock = self.get_clock()

        def on_message(raw):
            nonlocal storage_write
            if self.closed:
                return
            if stamp is not None:
                sec, nanosec = unpack(raw, 4)
                t_ns = sec * _NS + nanosec
            else:
                t_ns = clock.now().nanoseconds
            if storage_write is None:
                storage_write = self._connect(topic, type_name)
            storage_write(t_ns, raw)
            counts[topic] += 1

        return on_message

    def _connect(self, topic, type_name):
        """Add the bag connection at the first message, when the offered QoS are known."""
        sub = self._subs[topic]
        conn = self.writer.add_connection(
            topic, type_name, typestore=self.store,
            offered_qos_profiles=self._offered_profiles(topic, sub.qos_profile))
        self._connections[topic] = conn
        writer = self.writer
        storage = writer.storage
        cid = conn.id
        pack = _MESSAGE_HEAD.pack
        stats = storage.channel_stats
        counts = writer.counts

        def write(t_ns, raw):
            # What rosbags' McapWriter.write does, with one precompiled Struct for the
            # Message record head (opcode 0x05, length, channel id, sequence 0, log and
            # publish time; MCAP spec) instead of five helper calls: the recorder runs
            # inside the loop's thread, so its per-message cost is loop time. The same
            # bookkeeping (chunk index, statistics, bag bounds) is kept, so close() writes
            # the same summary and metadata.
            chunk = storage.chunk
            bio = chunk.bio
            chunk.msgs[cid].append((t_ns, bio.tell()))
            bio.write(pack(5, 22 + len(raw), cid, 0, t_ns, t_ns))
            bio.write(raw)
            if t_ns < chunk.message_start_time:
                chunk.message_start_time = t_ns
            if t_ns > chunk.message_end_time:
                chunk.message_end_time = t_ns
            if t_ns < storage.message_start_time:
                storage.message_start_time = t_ns
            if t_ns > storage.message_end_time:
                storage.message_end_time = t_ns
            stats[cid] += 1
            counts[cid] += 1
            if t_ns < writer.min_timestamp:
                writer.min_timestamp = t_ns
            if t_ns > writer.max_timestamp:
                writer.max_timestamp = t_ns
            if bio.tell() > _CHUNK_BYTES:
                storage.close_chunk()

        return write

    # -- file ---------------------------------------------------------------------------------
    def flush(self):
        """Close the pending MCAP chunk and hand the file to the kernel (survives SIGKILL)."""
        if self.closed:
            return
        storage = self.writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        self.flushes += 1

    def close(self):
        """Write the MCAP summary, footer and metadata.yaml; stop recording. Idempotent."""
        if self.closed:
            return
        self.closed = True
        for timer in (self._flush_timer, self._discovery_timer, self._matched_timer):
            if timer is not None:
                timer.cancel()
        self.writer.close()
        self.get_logger().info(
            f'bag closed: {sum(self.counts.values())} messages in {self.bag_dir}')

    def destroy_node(self):
        """Close the bag first, then destroy the node."""
        self.close()
        super().destroy_node()


def make_recorder(context, bag_dir, topics=None, **kwargs):
    """Return a BagRecorder in `context`, ready to be added to the loop's executor.

    The runner must call ``recorder.close()`` (or ``destroy_node()``, which closes) before
    the context shuts down; otherwise metadata.yaml and the MCAP summary are missing.
    """
    return BagRecorder(bag_dir, topics=topics, context=context, **kwargs)


def run_composed_recorded(params, bag_dir, domain_id=None, timeout=600.0, record=True,
                          hooks=(), **recorder_kwargs):
    """Run the loop composed with a recorder: ``experiment.run_composed`` with ``bag_dir``.

    Returns (figures, recorder). With ``record`` false the run is the same without the
    recorder (the benchmark's baseline) and the recorder is None.
    """
    from pneumatic_servo_bringup.experiment import run_composed
    return run_composed(params, domain_id=domain_id, timeout=timeout,
                        bag_dir=bag_dir if record else None, hooks=hooks,
                        recorder_kwargs=recorder_kwargs, return_recorder=True)


def main(argv=None):
    """Record until SIGINT/SIGTERM, then close the bag."""
    from rclpy.executors import ExternalShutdownException

    from pneumatic_servo_control.ros_util import make_executor, spin_until_done
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_args = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i:]
    parser = argparse.ArgumentParser(description='Record the experiment topics into a '
                                     'rosbag2 MCAP directory.')
    parser.add_argument('-o', '--output', required=True, help='bag directory (must not exist)')
    parser.add_argument('--topics', nargs='+', default=None,
                        help='topics to record (default: the experiment topics)')
    parser.add_argument('--flush-period', type=float, default=0.5, help='wall s')
    parser.add_argument('--no-sim-time', action='store_true',
                        help='stamp untimed messages with the wall clock')
    args = parser.parse_args(args_in)
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'] + ros_args[1:])
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = None
    try:
        overrides = [Parameter('use_sim_time', value=not args.no_sim_time)]
        node = BagRecorder(args.output, topics=args.topics, flush_period=args.flush_period,
                           parameter_overrides=overrides)
        executor = make_executor()
        executor.add_node(node)
        spin_until_done(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()  # closes the bag
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
