"""
The recorder's ready handshake: announce once that every recorded topic is matched.

A publisher may start before the recorder has matched it, and its samples until then would
be lost; the log line and the ready message (std_msgs/Bool on ``ready_topic``, reliable,
transient local) let a supervisor, or the plant (``lockstep.wait_for_recorder``), wait for it.
``ReadyHandshake`` is a mixin of ``recorder.BagRecorder`` (an rclpy Node with ``_subs``,
``_pending``, ``_topics``, ``closed`` and a steady clock ``_steady``).
"""

import json

from pneumatic_servo_control.ros.qos import MATCH_REPORT_TOPIC, ready_qos
from pneumatic_servo_control.ros.stamps import fq_node_name
from std_msgs.msg import Bool, String


class ReadyHandshake:
    """The matched check and the ready announcement of a recorder node (module docs)."""

    def _start_handshake(self, ready_topic, confirm_publishers):
        self.announced_matched = False
        self.confirm_publishers = bool(confirm_publishers)
        self._reports = {}  # node -> its latest publishers_matched report
        self._ready_pub = None
        if ready_topic:
            self._ready_pub = self.create_publisher(Bool, ready_topic, ready_qos())
        self._matched_timer = self.create_timer(0.05, self._check_matched, clock=self._steady)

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
