"""
Bag recorder node: the experiment's topics into a rosbag2 bag (MCAP, metadata v9).

    python -m pneumatic_servo_bringup.recorder -o runs/my_bag [--topics /measurement ...]

The file is written by ``bag_writer.BagWriter``; this node takes the messages exactly as
published (the CDR bytes are never decoded and re-encoded), each topic's definition and hash
from the project's typestore, and the publishers' offered QoS profiles from the graph.

Timestamps: the log time of a message is its ``header.stamp`` when the type starts with a
``std_msgs/Header`` (all loop topics: in lockstep that is the sim time t_k the sample is
for, independent of the order deliveries happen in), the value itself for ``/clock``, and the
recorder's clock otherwise (``/parameter_events``; with ``use_sim_time`` true, which is the
default here, that is sim time, as ``ros2 bag record --use-sim-time`` does).

How messages reach it. Stand-alone (``record``): one raw DDS subscription per topic, as
``ros2 bag record`` does; a payload of a flat type (the loop's and ``/clock``) that does not
decode (``ros.cdr``) is dropped, counted in ``dropped_messages`` and logged, never written
(its log time could not be read, nor could any tool read it back). Composed with the loop:
``tap(nodes)`` wraps the nodes' publishers (``publisher_tap`` says why);
``/parameter_events`` still comes through a subscription. The bag is the same either way
(topics, types, schemas, offered QoS, stamps, bytes; tested).

Writes are batched; the MCAP summary, footer and metadata.yaml are written at close. So that
a SIGKILL loses at most ``flush_period`` (default 0.5 s wall), a steady-clock timer writes the
batch, closes the MCAP chunk and flushes the file; the file up to the last flush is readable
without a footer (``bag_reader`` says the bag was not closed). SIGINT/SIGTERM close it.

Composed with the loop (``graph_runner``): ``make_recorder(context, bag_dir)`` once the loop's
nodes exist, optionally ``recorder.tap(nodes)``, add it to the executor, spin the run, then
``recorder.close()`` (idempotent; ``destroy_node`` closes too) before the context shuts down.
A recorder that is never closed leaves a bag readable up to its last flush, but without
metadata.yaml.
"""

import argparse
import json
import pathlib
import signal
import sys
import time

from pneumatic_servo_bringup import publisher_tap
from pneumatic_servo_bringup.bag_writer import BagWriter
from pneumatic_servo_bringup.graph import RECORDER
from pneumatic_servo_bringup.recorded_topic import offered_qos, RecordedTopic
from pneumatic_servo_bringup.typestore import has_header, import_type, project_typestore
from pneumatic_servo_control.ros.qos import MATCH_REPORT_TOPIC, ready_qos, READY_TOPIC
from pneumatic_servo_control.ros.raw_subscription import DroppedMessages, subscribe_decoded
from pneumatic_servo_control.ros.stamps import fq_node_name
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Bool, String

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

#: Stopping the recorder process: how long nothing must have come, and the longest wait (s).
QUIET_S = 0.3
DRAIN_S = 5.0


class BagRecorder(Node):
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
        node_name, kwargs: passed to rclpy's Node (context, namespace, parameter_overrides).
    """

    def __init__(self, bag_dir, topics=None, flush_period=0.5, depth=1000,
                 ready_topic=READY_TOPIC, confirm_publishers=False,
                 node_name=RECORDER.name, **kwargs):
        overrides = list(kwargs.pop('parameter_overrides', []))
        if not any(p.name == 'use_sim_time' for p in overrides):
            overrides.append(Parameter('use_sim_time', value=True))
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
        self.flushes = 0
        self.received = 0  # messages taken by the subscriptions (not the taps)
        self.dropped_messages = DroppedMessages(self.get_logger())
        self._buffer = []  # (bag channel, raw CDR, t_ns or None when the CDR has the stamp)
        self._topics = {}  # resolved name -> RecordedTopic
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

    # -- the ready handshake ------------------------------------------------------------------
    def all_matched(self):
        """
        Return True when every recorded topic has all its publishers matched (or is tapped).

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
        """Return the latest publishers_matched report of a node ({} before the first)."""
        if node not in self._reports:
            self._reports[node] = {}
            topic = node + '/' + MATCH_REPORT_TOPIC.lstrip('~/')

            def on_report(msg, node=node):
                try:
                    report = json.loads(msg.data)
                except ValueError as exc:
                    report = exc
                if not (isinstance(report, dict)
                        and all(isinstance(v, list) for v in report.values())):
                    self.dropped_messages.drop(topic, msg.data.encode(),
                                               f'not a report ({{topic: [nodes]}}): {report}')
                    return
                self._reports[node] = report

            self.create_subscription(String, topic, on_report, ready_qos())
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
        timed = type_name == 'rosgraph_msgs/msg/Clock' or has_header(self.store, type_name)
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
            publisher_tap.install(pub, self._buffer.append, rec.channel,
                                  None if rec.timed else now)
            self._taps.append(pub)
        for topic in tapped:
            sub = self._subs.pop(topic, None)
            if sub is not None:
                self.destroy_subscription(sub)
        if tapped:
            self.get_logger().info(f'tapped in process: {", ".join(tapped)}')
        return tapped

    def _untap(self):
        for pub in self._taps:
            publisher_tap.remove(pub)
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
        self.writer.write_batch(items)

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
        self.writer.flush()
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
        self.writer.close()
        self.get_logger().info(
            f'bag closed: {self.writer.message_count} messages in {self.bag_dir}')
        if self.dropped_messages.total:
            self.get_logger().warning(f'not recorded: {self.dropped_messages.summary()}')

    def destroy_node(self):
        """Close the bag first, then destroy the node."""
        self.close()
        super().destroy_node()


def make_recorder(context, bag_dir, topics=None, **kwargs):
    """Return a BagRecorder in `context`; close it before the context shuts down (above)."""
    return BagRecorder(bag_dir, topics=topics, context=context, **kwargs)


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
                        "report having matched this recorder (the project's nodes do)")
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
