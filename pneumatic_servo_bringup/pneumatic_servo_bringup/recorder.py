"""
Bag recorder node: the experiment's topics into a rosbag2 bag (MCAP, metadata v9).

    python -m pneumatic_servo_bringup.recorder -o runs/my_bag [--topics /measurement ...]

The file is written by ``bag_writer.BagWriter``; this node takes the messages exactly as
published (the CDR bytes are never decoded and re-encoded), each topic's definition and hash
from the project's typestore, and the publishers' offered QoS profiles from the graph.

Timestamps: the log time of a message is its ``header.stamp`` when the type starts with a
``std_msgs/Header`` (all loop topics: in lockstep that is the sim time t_k the sample is
for, independent of the order deliveries happen in), the value itself for ``/clock``, and the
recorder's clock otherwise (``/parameter_events``). That clock is the wall clock unless a
``/clock`` publisher exists (the graph is polled; the switch is logged), as ``ros2 bag
record`` reads it; ``use_sim_time`` (``--use-sim-time``, ``--no-sim-time``) fixes it either
way. A real-time loop (the rig, a simulator paced by the wall clock) is thus recorded on one
timeline.

How messages reach it. Stand-alone (``record``): one raw DDS subscription per topic, as
``ros2 bag record`` does; a payload of a flat type (the loop's and ``/clock``) that does not
decode (``ros.cdr``) is dropped, counted in ``dropped_messages`` and logged, never written
(its log time could not be read, nor could any tool read it back). Composed with the loop:
``tap(nodes)`` wraps the nodes' publishers (``publisher_tap`` says why);
``/parameter_events`` still comes through a subscription. The bag is the same either way
(topics, types, schemas, offered QoS, stamps, bytes; tested).

Writes are batched; the MCAP summary, footer and metadata.yaml are written at close. So that
a SIGKILL loses at most one second, the buffer is written into the bag and its chunk closed
and flushed (one write; fsync in a thread) every ``flush_period`` of wall time (at most 1 s,
default 0.5 s, on a steady-clock timer) and, on sim time, whenever ``/clock`` has advanced
by a second since the last flush (the writer also bounds each chunk to 1 s of log time). The
file up to the last flush is readable without a footer (``bag_reader`` says the bag was not
closed). SIGINT/SIGTERM close it. A write error (disk full) ends the recording: the bag is
closed with what was written before it (``bag_writer``), the error is logged and kept in
``error``, and ``flush``/``drain`` raise it (``BagWriteError``), so that a composed run stops
and its nodes are destroyed; ``close`` and ``destroy_node`` never raise it again.

Composed with the loop (``graph_runner``): ``make_recorder(context, bag_dir)`` once the loop's
nodes exist, optionally ``recorder.tap(nodes)``, add it to the executor, spin the run, then
``recorder.close()`` (idempotent; ``destroy_node`` closes too) before the context shuts down.
A recorder that is never closed leaves a bag readable up to its last flush, but without
metadata.yaml.
"""

import pathlib
import struct

from pneumatic_servo_bringup import publisher_tap
from pneumatic_servo_bringup.bag_writer import BagWriteError, BagWriter
from pneumatic_servo_bringup.graph import LOOP_TOPIC_TYPES, RECORDER
from pneumatic_servo_bringup.recorded_topic import offered_qos, RecordedTopic
from pneumatic_servo_bringup.recorder_ready import ReadyHandshake
from pneumatic_servo_bringup.typestore import has_header, import_type, project_typestore
from pneumatic_servo_control.ros.qos import READY_TOPIC
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: The experiment's topics and their types (relative names resolve in the node's namespace).
EXPERIMENT_TOPICS = {
    **LOOP_TOPIC_TYPES,
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    '/clock': 'rosgraph_msgs/msg/Clock',
}

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
_CLOCK = struct.Struct('<iI')  # rosgraph_msgs/Clock's CDR: header, then sec, nanosec


class BagRecorder(ReadyHandshake, Node):
    """
    Records topics into a rosbag2 MCAP directory, through raw subscriptions or taps.

    Every message goes into a buffer first (the CDR bytes, and the recorder clock's time when
    the type carries no stamp of its own); ``flush()``, on a steady-clock timer, writes it into
    the bag (see the module docs). ``counts`` and ``close()`` drain the buffer first.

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
        use_sim_time: stamp untimed messages with sim time (True) or the wall clock
            (False); None: the wall clock until a /clock publisher exists (module docs).
        raise_write_errors: ``flush``/``drain`` raise a write error (a composed run then
            stops); False: only ``error`` holds it (a process polls it).
        node_name, kwargs: passed to rclpy's Node (context, namespace, parameter_overrides).
    """

    def __init__(self, bag_dir, topics=None, flush_period=0.5, depth=1000,
                 ready_topic=READY_TOPIC, confirm_publishers=False, use_sim_time=None,
                 raise_write_errors=True, node_name=RECORDER.name, **kwargs):
        if not 0 < flush_period <= 1.0:
            raise ValueError(f'flush_period {flush_period!r} s: must be in (0, 1] (a crash '
                             'loses at most one flush period)')
        overrides = list(kwargs.pop('parameter_overrides', []))
        forced = [p.value for p in overrides if p.name == 'use_sim_time']
        if use_sim_time is not None:
            overrides = [p for p in overrides if p.name != 'use_sim_time']
            overrides.append(Parameter('use_sim_time', value=bool(use_sim_time)))
        elif not forced:
            overrides.append(Parameter('use_sim_time', value=False))
        #: True while the clock follows whether a /clock publisher exists (not fixed).
        self.auto_sim_time = use_sim_time is None and not forced
        super().__init__(node_name, parameter_overrides=overrides, **kwargs)
        if topics is None:
            topics = dict(EXPERIMENT_TOPICS)
        elif not isinstance(topics, dict):
            topics = {t: EXPERIMENT_TOPICS.get(t, EXPERIMENT_TOPICS.get(t.lstrip('/')))
                      for t in topics}
        self.bag_dir = pathlib.Path(bag_dir)
        self.depth = depth
        self.store = project_typestore()
        self.writer = BagWriter(self.bag_dir)
        self.closed = False
        #: The write error that ended the recording (bag_writer.BagWriteError), or None.
        self.error = None
        self.raise_write_errors = bool(raise_write_errors)
        self._span_ns = self.writer.chunk_span_ns
        self._flushed_clock_ns = None  # /clock's value at the last flush
        self.flushes = 0
        self.received = 0  # messages taken by the subscriptions (not the taps)
        self.dropped_messages = DroppedMessages(self.get_logger())
        self._buffer = []  # (bag channel, raw CDR, t_ns or None when the CDR has the stamp)
        self._topics = {}  # resolved name -> RecordedTopic
        self._pending = {}  # resolved topic -> type name, waiting for discovery
        self._subs = {}
        self._taps = []  # (publisher, tap) of each tap installed
        for topic, type_name in topics.items():
            resolved = self.resolve_topic_name(topic)
            if type_name is None:
                self._pending[resolved] = None
            else:
                self._subscribe(resolved, type_name)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(flush_period, self.flush, clock=self._steady)
        self._clock_timer = None
        if self.auto_sim_time:
            self._clock_timer = self.create_timer(0.2, self._follow_clock, clock=self._steady)
            self._follow_clock()
        self._discovery_timer = None
        self._start_handshake(ready_topic, confirm_publishers)
        if self._pending:
            self._discovery_timer = self.create_timer(0.1, self._discover, clock=self._steady)
        self.get_logger().info(f'recording {len(topics)} topics into {self.bag_dir}')

    # -- the clock ----------------------------------------------------------------------------
    def _follow_clock(self):
        """Switch to sim time once a /clock publisher exists (auto mode; never back)."""
        if self.closed or not self.count_publishers('/clock'):
            return
        self._clock_timer.cancel()
        self.auto_sim_time = False
        self.set_parameters([Parameter('use_sim_time', value=True)])
        self.get_logger().info('a /clock publisher exists: untimed messages are stamped '
                               'with sim time from now on')

    def _clock_append(self, append):
        """Wrap the buffer's append for /clock: flush once sim time has gone on by a second."""
        unpack = _CLOCK.unpack_from

        def append_clock(item):
            append(item)
            sec, nanosec = unpack(item[1], 4)
            t_ns = sec * 1_000_000_000 + nanosec
            last = self._flushed_clock_ns
            if last is None:
                self._flushed_clock_ns = t_ns
            elif t_ns - last >= self._span_ns or t_ns < last:
                self._flushed_clock_ns = t_ns
                self.flush()

        return append_clock

    # -- subscriptions ------------------------------------------------------------------------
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
        timed = type_name == CLOCK_TYPE or has_header(self.store, type_name)
        rec = RecordedTopic(topic, type_name, self.store, timed, qos)
        self._topics[topic] = rec
        if rec.codec is None:  # not read here, so taken as it comes
            self._subs[topic] = self.create_subscription(
                msg_class, topic, self._callback(rec), qos, raw=True)
        else:  # kept as it came, once it has decoded: a payload that does not is dropped
            self._subs[topic] = subscribe_decoded(
                self, msg_class, topic, self._callback(rec), qos, self.dropped_messages,
                codec=rec.codec, pass_bytes=True)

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
        return [offered_qos(o) for o in offers] or [offered_qos(fallback)]

    def _callback(self, rec):
        # Bound locals: this runs for every message of the run.
        append = self._buffer.append
        if rec.type_name == CLOCK_TYPE:
            append = self._clock_append(append)
        now = self.get_clock().now
        timed = rec.timed

        def on_message(raw):
            if self.closed:
                return
            self.received += 1
            if rec.channel is None:  # the offered QoS, while the publisher is surely there
                self._connect(rec)
            channel = rec.channel
            append((channel, raw, None) if timed else (channel, raw, now().nanoseconds))

        return on_message

    # -- in-process taps ----------------------------------------------------------------------
    def tap(self, nodes):
        """
        Record what these nodes (in this process) publish straight from their publishers.

        Each publisher of a recorded topic but ``/parameter_events`` (rare, and published by
        other processes too) gets a ``publisher_tap``, and messages only built for a listener
        (controller_state, tracking_error, plant_state) are then built. The subscription of a
        tapped topic is destroyed: a publisher of it outside these nodes is not recorded.
        Stamps, connections, offered QoS and layout are the subscription path's. ``close()``
        removes the taps. Returns the tapped topics.
        """
        taps = []
        for node in nodes:
            for pub in list(node.publishers):
                topic = pub.topic_name
                rec = self._topics.get(topic)
                if rec is None or topic == '/parameter_events' or pub is self._ready_pub:
                    continue
                rec.qos = pub.qos_profile  # the metadata's fallback: the publisher's own QoS
                taps.append((pub, rec))
        tapped = sorted({rec.name for _, rec in taps})
        for topic in tapped:
            # Now, not at the first message: a connection costs about 1 ms (graph query,
            # QoS to YAML), which would be the loop's time. A tapped topic is therefore in
            # the bag even if its publisher never publishes (rosbag2 also adds a topic when
            # it subscribes).
            if self._topics[topic].channel is None:
                self._connect(self._topics[topic])
        now = self.get_clock().now
        for pub, rec in taps:
            append = self._buffer.append
            if rec.type_name == CLOCK_TYPE:
                append = self._clock_append(append)
            self._taps.append((pub, publisher_tap.install(
                pub, append, rec.channel, None if rec.timed else now)))
        for topic in tapped:
            sub = self._subs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)
        if tapped:
            self.get_logger().info(f'tapped in process: {", ".join(tapped)}')
        return tapped

    def _untap(self):
        for pub, tap in self._taps:
            publisher_tap.remove(pub, tap)
        self._taps = []

    # -- file ---------------------------------------------------------------------------------
    def _connect(self, rec):
        """Add the bag connection (schema and channel records go into the open chunk)."""
        rec.channel = self.writer.add_connection(
            rec.name, rec.type_name, msgdef=rec.msgdef, rihs01=rec.rihs01,
            offered_qos=self._offered_profiles(rec.name, rec.qos))

    def drain(self):
        """
        Write the buffered messages into the bag, in arrival order.

        In composed mode this runs in the loop's thread, so its cost is loop time: one batch
        write (``BagWriter.write_batch``) for everything buffered since the last drain.
        """
        buffer = self._buffer
        n = len(buffer)
        if not n or self.writer.closed:
            return
        items = buffer[:n]
        del buffer[:n]  # what another thread appended meanwhile stays for the next drain
        try:
            self.writer.write_batch(items)
        except BagWriteError as exc:
            self._failed(exc)

    def _failed(self, exc):
        """Stop recording after a write error (the writer has closed the bag); raise it."""
        self.error = exc
        self._buffer.clear()
        self._stop()
        self.get_logger().error(f'recording stopped: {exc}')
        if self.raise_write_errors:
            raise exc

    @property
    def counts(self):
        """{topic: messages recorded so far} (drains the buffer first)."""
        self.drain()
        return {name: rec.channel.count if rec.channel is not None else 0
                for name, rec in self._topics.items()}

    def flush(self):
        """Write the buffer, close the pending MCAP chunk, hand the file to the kernel."""
        if self.closed:
            return
        self.drain()
        try:
            self.writer.flush()
        except BagWriteError as exc:
            self._failed(exc)
        self.flushes += 1

    def _stop(self):
        self._untap()
        self.closed = True
        for timer in (self._flush_timer, self._discovery_timer, self._matched_timer,
                      self._clock_timer):
            if timer is not None:
                timer.cancel()

    def close(self):
        """
        Write the MCAP summary, footer and metadata.yaml; stop recording. Idempotent.

        A write error is logged and kept in ``error``, not raised: the bag is then closed as
        far as the disk let the writer (see the module docs).
        """
        if self.closed:
            return
        self._untap()
        try:
            self.drain()
            self._stop()
            self.writer.close()
        except BagWriteError as exc:
            self.error = self.error or exc
            self._stop()
            self.get_logger().error(f'closing the bag: {exc}')
            return
        self.get_logger().info(
            f'bag closed: {self.writer.message_count} messages in {self.bag_dir}')
        if self.dropped_messages.total:
            self.get_logger().warning(f'not recorded: {self.dropped_messages.summary()}')

    def destroy_node(self):
        """Close the bag first (never raising a write error), then destroy the node."""
        try:
            self.close()
        except BagWriteError:
            pass  # logged and kept in ``error`` by close/drain
        super().destroy_node()


def make_recorder(context, bag_dir, topics=None, **kwargs):
    """Return a BagRecorder in `context`; close it before the context shuts down (above)."""
    return BagRecorder(bag_dir, topics=topics, context=context, **kwargs)


if __name__ == '__main__':  # the ``record`` command (``record_cli``), by its old name
    import runpy
    runpy.run_module('pneumatic_servo_bringup.record_cli', run_name='__main__')
