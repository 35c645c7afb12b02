"""Bag recorder node: the experiment's topics into a rosbag2 directory (MCAP, metadata v9).

    python -m pneumatic_servo_bringup.recorder -o runs/my_bag [--topics /measurement ...]

What it writes (with rosbags, pure Python): ``<bag>/metadata.yaml`` (version 9, storage
``mcap``) and ``<bag>/<bag>.mcap`` with profile ``ros2``, one ``ros2msg`` schema per type (the
project's .msg files with their dependencies), ``cdr`` channels carrying the publishers'
offered QoS profiles, and the messages exactly as published (raw subscriptions or taps: the
CDR bytes are never decoded and re-encoded). ``ros_distro`` in the metadata is ``jazzy``.

Timestamps: the log time of a message is its ``header.stamp`` when the type starts with a
``std_msgs/Header`` (all loop topics: in lockstep that is the sim time t_k the sample is
for, independent of the order deliveries happen in), the value itself for ``/clock``, and the
recorder's clock otherwise (``/parameter_events``; with ``use_sim_time`` true, which is the
default here, that is sim time, as ``ros2 bag record --use-sim-time`` does).

How messages reach it. Stand-alone (``python -m ...recorder``, any graph): one raw DDS
subscription per topic, as ``ros2 bag record`` does. Composed with the loop in one process
(what the experiment runner does): ``tap(nodes)`` wraps the nodes' publishers of the
recorded topics, so that each publish also hands its CDR bytes to the recorder in the same
call. Why: rclpy has no intra-process transport, so a subscription in the same process still
costs a DDS delivery and a Python callback per message, 10-15 us each here, with seven
recorded messages per 10 ms lockstep step; that made the loop about a third slower. rosbag2
likewise offers its recorder as a composable node, to record inside the process of the nodes
it records; the tap is the rclpy counterpart. ``/parameter_events`` still comes
through a subscription (rare, and also published by nodes in other processes). The bag is the
same either way: same topics, types, schemas, offered QoS (from the graph), stamps and bytes
(tested).

Writes are batched: every message goes into a list first (the bytes, plus the recorder
clock's time for a type without a stamp); the flush writes the batch into the MCAP chunk.

Crash safety: rosbags writes the MCAP summary, the footer and metadata.yaml only at close.
So that a SIGKILL loses at most ``flush_period`` (default 0.5 s wall) of data, a steady-clock
timer writes the batch, closes the pending MCAP chunk and flushes the file to the kernel;
each chunk holds the schema and channel records of the connections added while it was open,
so the file up to the last flush is readable by the mcap library's non-seeking reader even
without a footer (``bag_reader`` falls back to that and reports the bag as not closed).
SIGINT and SIGTERM close the bag properly.

Composed in one process with the loop (what the experiment runner does)::

    recorder = make_recorder(context, bag_dir)       # after the loop's nodes exist
    recorder.tap(nodes)                              # optional: record without DDS
    executor.add_node(recorder)
    ...spin the run...
    recorder.close()            # before destroy_node and before the context shuts down
    recorder.destroy_node()

``close()`` is idempotent; a recorder that is never closed leaves a bag that is still
readable up to its last flush, but has no metadata.yaml.
"""

import argparse
from collections import defaultdict
import importlib
from io import BytesIO
from itertools import chain
import json
import pathlib
import re
import signal
import struct
import sys
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, String

from pneumatic_servo_control.ros.qos import MATCH_REPORT_TOPIC, ready_qos, READY_TOPIC
from pneumatic_servo_control.ros.stamps import fq_node_name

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
#: Stopping the recorder process: how long nothing must have come, and the longest wait (s).
QUIET_S = 0.3
DRAIN_S = 5.0
_NS = 1_000_000_000
#: What rosbag2 puts in metadata's ``ros_distro``: the distribution whose bag layout this is.
ROS_DISTRO = 'jazzy'
_DISTRO_LINE = re.compile(r'^(\s*)ros_distro: rosbags$', re.MULTILINE)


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


class _Topic:
    """One recorded topic: its type, how its log time is found, its bag connection."""

    __slots__ = ('name', 'type_name', 'msgdef', 'rihs01', 'timed', 'cid', 'qos', 'batch_count')

    def __init__(self, name, type_name, store, timed, qos):
        self.name = name
        self.type_name = type_name
        # Worked out now, not at the first message (some ms per type, in the loop's time).
        self.msgdef = store.generate_msgdef(type_name, ros_version=2)[0]
        self.rihs01 = store.hash_rihs01(type_name)
        #: True when the log time is read from the CDR (header stamp or /clock value).
        self.timed = timed
        #: The bag connection's (MCAP channel's) id; None until the first message.
        self.cid = None
        #: QoS to put in the metadata when the graph lists no publisher any more.
        self.qos = qos
        self.batch_count = 0


class BagRecorder(Node):
    """Records topics into a rosbag2 MCAP directory, through raw subscriptions or taps.

    Stand-alone (its own process, or any graph): one raw subscription per topic. Composed
    with the loop's nodes in one process, ``tap(nodes)`` records the topics those nodes
    publish straight from their publishers instead (see the module docs for why).

    Every message goes into a buffer first (the CDR bytes, and the recorder clock's time
    when the type carries no stamp of its own); ``flush()``, on a steady-clock timer every
    ``flush_period``, writes the buffer into the MCAP chunk, closes the chunk and hands the
    file to the kernel. ``counts`` and ``close()`` drain the buffer first.

    Args:
        bag_dir: the bag directory to create (must not exist).
        topics: {topic: 'pkg/msg/Type'} or a list of topic names; None = EXPERIMENT_TOPICS.
            A name without a known type (not in EXPERIMENT_TOPICS) is subscribed to once
            the graph shows its type (polled every 0.1 s, as rosbag2 does).
        flush_period: wall seconds between flushes of the file (crash safety).
        depth: history depth of the subscriptions (the loop publishes a burst per step).
        ready_topic: where to announce, once, that every recorded topic has all its
            publishers matched (std_msgs/Bool, reliable, transient local: a plant started
            with ``lockstep.wait_for_recorder`` waits for it); None = not announced.
        confirm_publishers: count a topic as matched only once each node publishing it
            has also reported that its publisher matched this recorder (see all_matched;
            the node processes of this project report, others do not).
        node_name, kwargs: passed to rclpy's Node (context, namespace, parameter_overrides).
    """

    def __init__(self, bag_dir, topics=None, flush_period=0.5, depth=1000,
                 ready_topic=READY_TOPIC, confirm_publishers=False,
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
        self._counts = {}
        self.flushes = 0
        self.received = 0  # messages taken by the subscriptions (not the taps)
        self._buffer = []  # (_Topic, raw CDR, t_ns or None when the CDR has the stamp)
        self._topics = {}  # resolved name -> _Topic
        self._pending = {}  # resolved topic -> type name, waiting for discovery
        self._subs = {}
        self._taps = []  # publishers with the tap installed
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
        self.confirm_publishers = bool(confirm_publishers)
        self._reports = {}  # node -> its latest publishers_matched report
        self._ready_pub = None
        if ready_topic:
            self._ready_pub = self.create_publisher(Bool, ready_topic, ready_qos())
        self._matched_timer = self.create_timer(0.05, self._check_matched, clock=self._steady)
        if self._pending:
            self._discovery_timer = self.create_timer(0.1, self._discover, clock=self._steady)
        self.get_logger().info(f'recording {len(topics)} topics into {self.bag_dir}')

    # -- subscriptions ------------------------------------------------------------------------
    def all_matched(self):
        """True when every recorded topic has all its publishers matched (or is tapped).

        DDS matching, not the graph: a publisher can be listed before this side has matched
        it, and its samples until then would be lost here. A subscription counts as matched
        when it has at least one matched publisher and no fewer than the graph lists. With
        ``confirm_publishers``, also the other side: matching is per side, and a writer in
        another process can match this reader later than this reader matched it (seen
        here: more than a second later, the first 30 steps of a run lost); so every node
        publishing a recorded topic must also report (``ros.runner.MatchReporter``) that its
        publisher has matched this node. ``/parameter_events`` is left out of that (every
        node publishes it, mostly at start-up, and not every node reports).
        """
        if self._pending:
            return False
        for topic, sub in self._subs.items():
            matched = sub.get_publisher_count()
            if not matched or matched < self.count_publishers(topic):
                return False
        if self.confirm_publishers:
            me = fq_node_name(self.get_namespace(), self.get_name())
            for topic in self._subs:
                if topic == '/parameter_events':
                    continue
                writers = {fq_node_name(i.node_namespace, i.node_name)
                           for i in self.get_publishers_info_by_topic(topic)} - {me}
                if not writers:
                    return False
                for writer in writers:
                    if me not in self._match_report(writer).get(topic, ()):
                        return False
        return True

    def _match_report(self, node):
        """The latest publishers_matched report of a node ({} before the first)."""
        if node not in self._reports:
            self._reports[node] = {}

            def on_report(msg, node=node):
                self._reports[node] = json.loads(msg.data)

            self.create_subscription(String, node + '/' + MATCH_REPORT_TOPIC.lstrip('~/'),
                                     on_report, ready_qos())
        return self._reports[node]

    def _check_matched(self):
        # A publisher may start before this side has matched it (its first samples are
        # then lost here); the log line and the ready message let a supervisor, or the
        # plant (lockstep.wait_for_recorder), wait for it.
        if self.closed or not self.all_matched():
            return
        self.announced_matched = True
        self._matched_timer.cancel()
        if self._ready_pub is not None:
            self._ready_pub.publish(Bool(data=True))
        self.get_logger().info(f'all {len(self._topics)} topics matched')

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
        timed = type_name == 'rosgraph_msgs/msg/Clock' or _has_header(self.store, type_name)
        rec = _Topic(topic, type_name, self.store, timed, qos)
        self._topics[topic] = rec
        self._counts[topic] = 0
        self._subs[topic] = self.create_subscription(
            msg_class, topic, self._callback(rec), qos, raw=True)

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

    def _callback(self, rec):
        # Bound locals: this runs for every message of the run.
        append = self._buffer.append
        now = self.get_clock().now
        timed = rec.timed

        def on_message(raw):
            if self.closed:
                return
            self.received += 1
            if rec.cid is None:  # the offered QoS, while the publisher is surely there
                self._connect(rec)
            append((rec, raw, None) if timed else (rec, raw, now().nanoseconds))

        return on_message

    # -- in-process taps ----------------------------------------------------------------------
    def tap(self, nodes):
        """Record what these nodes (in this process) publish straight from their publishers.

        For each publisher of a recorded topic, except ``/parameter_events`` (rare, and
        published by nodes in other processes too), ``publish`` is wrapped: it publishes as
        before (skipped when DDS has no matched subscriber and the publisher is volatile:
        it would reach no one), then puts the serialised message (loop topics publish CDR
        bytes already) in the recorder's buffer; ``get_subscription_count`` counts the
        recorder as one subscriber, so messages that are only built for a listener
        (controller_state, tracking_error, plant_state) are built. The recorder's
        subscription of a tapped
        topic is destroyed: a publisher of that topic outside these nodes is then not
        recorded. Stamps, connections, offered QoS and file layout are those of the
        subscription path. ``close()`` removes the taps. Returns the tapped topics.
        """
        from rclpy.serialization import serialize_message
        tapped = set()
        for node in nodes:
            for pub in list(node.publishers):
                topic = pub.topic_name
                rec = self._topics.get(topic)
                if rec is None or topic == '/parameter_events' or pub is self._ready_pub:
                    continue
                self._install_tap(pub, rec, serialize_message)
                tapped.add(topic)
        for topic in sorted(tapped):
            # Now, not at the first message: a connection costs about 1 ms (graph query,
            # QoS to YAML), which would be the loop's time. A tapped topic is therefore in
            # the bag even if its publisher never publishes (rosbag2 also adds a topic when
            # it subscribes).
            if self._topics[topic].cid is None:
                self._connect(self._topics[topic])
        for topic in tapped:
            sub = self._subs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)
        if tapped:
            self.get_logger().info(f'tapped in process: {", ".join(sorted(tapped))}')
        return sorted(tapped)

    def _install_tap(self, pub, rec, serialize_message):
        publish = pub.publish  # the bound original
        # The handle's own count, without rclpy's wrapper: this runs for every message.
        count = pub.handle.get_subscription_count
        heard = count
        if pub.qos_profile.durability != DurabilityPolicy.VOLATILE:
            heard = _always  # a late joiner gets the history: always publish
        append = self._buffer.append
        now = self.get_clock().now
        timed = rec.timed
        rec.qos = pub.qos_profile  # the metadata's fallback: the publisher's own QoS

        def tapped_publish(msg):
            if heard():  # nobody matched: DDS would deliver it to no one (volatile)
                publish(msg)
            if msg.__class__ is not bytes:
                msg = serialize_message(msg)
            append((rec, msg, None) if timed else (rec, msg, now().nanoseconds))

        def subscription_count():
            return count() + 1

        # Instance attributes shadow the class's methods; deleting them restores those.
        pub.publish = tapped_publish
        pub.get_subscription_count = subscription_count
        self._taps.append(pub)

    def _untap(self):
        for pub in self._taps:
            for name in ('publish', 'get_subscription_count'):
                pub.__dict__.pop(name, None)
        self._taps = []

    # -- file ---------------------------------------------------------------------------------
    def _connect(self, rec):
        """Add the bag connection (schema and channel records go into the open chunk)."""
        conn = self.writer.add_connection(
            rec.name, rec.type_name, msgdef=rec.msgdef, rihs01=rec.rihs01,
            offered_qos_profiles=self._offered_profiles(rec.name, rec.qos))
        rec.cid = conn.id

    def drain(self):
        """Write the buffered messages into the open MCAP chunk, in arrival order.

        What rosbags' McapWriter.write does per message (a Message record: opcode 0x05,
        length, channel id, sequence 0, log and publish time, data; the chunk's message
        index, statistics and time bounds), done for the whole batch at once with one
        precompiled Struct and one write: in composed mode this runs in the loop's thread,
        so its cost is loop time. The bookkeeping is rosbags', so close() writes the same
        summary and metadata.
        """
        buffer = self._buffer
        n = len(buffer)
        if not n or self.writer.storage is None:
            return
        items = buffer[:n]
        del buffer[:n]  # what another thread appended meanwhile stays for the next drain
        for rec, _, _ in items:
            if rec.cid is None:  # first message of a tapped topic
                self._connect(rec)
        writer = self.writer
        storage = writer.storage
        unpack = _STAMP.unpack_from
        pack = _MESSAGE_HEAD.pack
        head_size = _MESSAGE_HEAD.size
        lo, hi = storage.message_start_time, storage.message_end_time
        touched = set()
        start = 0
        while start < n:
            chunk = storage.chunk
            msgs = chunk.msgs
            offset = chunk.bio.tell()
            chunk_lo, chunk_hi = chunk.message_start_time, chunk.message_end_time
            parts = []
            i = start
            while i < n and offset <= _CHUNK_BYTES:
                rec, raw, t_ns = items[i]
                i += 1
                if t_ns is None:
                    sec, nanosec = unpack(raw, 4)
                    t_ns = sec * _NS + nanosec
                cid = rec.cid
                msgs[cid].append((t_ns, offset))
                parts.append(pack(5, head_size - 9 + len(raw), cid, 0, t_ns, t_ns))
                parts.append(raw)
                offset += head_size + len(raw)
                if t_ns < chunk_lo:
                    chunk_lo = t_ns
                if t_ns > chunk_hi:
                    chunk_hi = t_ns
                rec.batch_count += 1
                touched.add(rec)
            chunk.bio.write(b''.join(parts))
            chunk.message_start_time, chunk.message_end_time = chunk_lo, chunk_hi
            lo, hi = min(lo, chunk_lo), max(hi, chunk_hi)
            if offset > _CHUNK_BYTES:
                _close_chunk(storage)
            start = i
        storage.message_start_time, storage.message_end_time = lo, hi
        writer.min_timestamp = min(writer.min_timestamp, lo)
        writer.max_timestamp = max(writer.max_timestamp, hi)
        for rec in touched:
            storage.channel_stats[rec.cid] += rec.batch_count
            writer.counts[rec.cid] += rec.batch_count
            self._counts[rec.name] += rec.batch_count
            rec.batch_count = 0

    @property
    def counts(self):
        """{topic: messages recorded so far} (drains the buffer first)."""
        self.drain()
        return self._counts

    def flush(self):
        """Write the buffer, close the pending MCAP chunk, hand the file to the kernel."""
        if self.closed:
            return
        self.drain()
        storage = self.writer.storage
        if storage.chunk.bio.tell():
            _close_chunk(storage)
        storage.bio.flush()
        self.flushes += 1

    def close(self):
        """Write the MCAP summary, footer and metadata.yaml; stop recording. Idempotent."""
        if self.closed:
            return
        self._untap()
        self.drain()
        self.closed = True
        for timer in (self._flush_timer, self._discovery_timer, self._matched_timer):
            if timer is not None:
                timer.cancel()
        _close_writer(self.writer)
        self.get_logger().info(
            f'bag closed: {sum(self._counts.values())} messages in {self.bag_dir}')

    def destroy_node(self):
        """Close the bag first, then destroy the node."""
        self.close()
        super().destroy_node()


def _close_chunk(storage):
    """rosbags' McapWriter.close_chunk, with each channel's message index packed at once.

    Same records, same bytes (tested against rosbags' own): the Chunk (0x06), one Message
    Index (0x07) per channel, and the Chunk Index kept for the summary; rosbags writes the
    index two integers at a time, which costs about as much as writing the messages.
    """
    from rosbags.rosbag2.storage_mcap import PendingChunk
    chunk = storage.chunk
    data = chunk.bio.getvalue()
    compressed = storage.compressor(data)
    compression = storage.compression.encode()
    bio = storage.bio
    chunk_start = bio.tell()
    head = struct.pack(f'<QQQII{len(compression)}sQ', chunk.message_start_time,
                       chunk.message_end_time, len(data), 0, len(compression), compression,
                       len(compressed))
    bio.write(struct.pack('<BQ', 0x06, len(head) + len(compressed)))
    bio.write(head)
    bio.write(compressed)
    chunk_end = bio.tell()
    offsets = []
    for cid, msgs in chunk.msgs.items():
        offsets.append((cid, bio.tell()))
        flat = list(chain.from_iterable(msgs))
        bio.write(struct.pack(f'<BQHI{len(flat)}Q', 0x07, 6 + 8 * len(flat), cid,
                              8 * len(flat), *flat))
    index = [struct.pack('<QQQQI', chunk.message_start_time, chunk.message_end_time,
                         chunk_start, chunk_end - chunk_start, len(offsets) * 10)]
    index += [struct.pack('<HQ', cid, offset) for cid, offset in offsets]
    index.append(struct.pack(f'<QI{len(compression)}sQQ', bio.tell() - chunk_end,
                             len(compression), compression, len(compressed), len(data)))
    rec = BytesIO()
    rec.write(b''.join(index))
    storage.chunks.append(rec)
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _always():
    return 1


def _close_writer(writer):
    """Close a rosbags Writer with ``ros_distro: jazzy`` in both copies of the metadata.

    rosbags writes the literal ``ros_distro: rosbags`` into metadata.yaml and into the MCAP
    ``rosbag2``/``serialized_metadata`` record, and has no option for it; rosbag2 on Jazzy
    writes the distribution's name. The one line is rewritten in both places (the storage's
    close() gets the YAML text, metadata.yaml is replaced atomically); nothing else changes.
    """
    storage = writer.storage
    close_storage = storage.close
    storage.close = lambda version, text: close_storage(version, _with_distro(text))
    writer.close()
    meta = writer.metapath
    tmp = meta.with_suffix('.yaml.tmp')
    tmp.write_text(_with_distro(meta.read_text()), 'utf8')
    tmp.replace(meta)


def _with_distro(text):
    fixed, n = _DISTRO_LINE.subn(rf'\g<1>ros_distro: {ROS_DISTRO}', text)
    return fixed if n == 1 else text


def make_recorder(context, bag_dir, topics=None, **kwargs):
    """Return a BagRecorder in `context`, ready to be added to the loop's executor.

    The runner must call ``recorder.close()`` (or ``destroy_node()``, which closes) before
    the context shuts down; otherwise metadata.yaml and the MCAP summary are missing.
    """
    return BagRecorder(bag_dir, topics=topics, context=context, **kwargs)


def run_composed_recorded(params, bag_dir, domain_id=None, timeout=600.0, record=True,
                          hooks=(), tap=True, **recorder_kwargs):
    """Run the loop composed with a recorder: ``experiment.run_composed`` with ``bag_dir``.

    Returns (figures, recorder). With ``record`` false the run is the same without the
    recorder (the benchmark's baseline) and the recorder is None. ``tap`` false records
    through DDS subscriptions only, as a recorder in another process does.
    """
    from pneumatic_servo_bringup.experiment import run_composed
    return run_composed(params, domain_id=domain_id, timeout=timeout,
                        bag_dir=bag_dir if record else None, hooks=hooks,
                        recorder_kwargs=recorder_kwargs, return_recorder=True, tap=tap)


def main(argv=None):
    """Record until SIGINT/SIGTERM, take what is still queued, then close the bag."""
    from rclpy.signals import SignalHandlerOptions

    from pneumatic_servo_control.ros.runner import make_executor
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
    parser.add_argument('--confirm-publishers', action='store_true',
                        help='count a topic as matched only when its publishing nodes also '
                        'report having matched this recorder (the project\'s nodes do)')
    parser.add_argument('--no-sim-time', action='store_true',
                        help='stamp untimed messages with the wall clock')
    args = parser.parse_args(args_in)
    # Own signal handling: rclpy's would shut the context down at once, and the messages
    # already delivered to this process but not yet taken would be lost.
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'] + ros_args[1:],
               signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _: stop.append(signum))
    node = None
    try:
        overrides = [Parameter('use_sim_time', value=not args.no_sim_time)]
        node = BagRecorder(args.output, topics=args.topics, flush_period=args.flush_period,
                           confirm_publishers=args.confirm_publishers,
                           parameter_overrides=overrides)
        executor = make_executor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        # Take what is queued: spin until nothing has come for QUIET_S (at most DRAIN_S).
        deadline = time.monotonic() + DRAIN_S
        last, quiet_since = node.received, time.monotonic()
        while rclpy.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if node.received != last:
                last, quiet_since = node.received, time.monotonic()
            elif time.monotonic() - quiet_since > QUIET_S:
                break
    finally:
        if node is not None:
            node.destroy_node()  # closes the bag
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
