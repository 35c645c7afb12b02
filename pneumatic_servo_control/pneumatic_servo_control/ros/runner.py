"""Executors and process ownership: the executor choice, shared sim time, spinning, main()."""

import json
import signal
import sys
import time

from pneumatic_servo_control.ros.qos import MATCH_REPORT_TOPIC, ready_qos
from pneumatic_servo_control.ros.raw_subscription import log_dropped
from pneumatic_servo_control.ros.stamps import fq_node_name
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.task import Future


class MatchReporter:
    """
    Reports, for each of a node's publishers, which subscribing nodes it has matched.

    DDS matching is per side: a subscriber in another process (a bag recorder) can see its
    reader matched to a writer while that writer has not matched the reader yet, and the
    writer's samples until then never reach it. Only the writer's side can tell, so each node
    process reports on ``~/_publishers_matched`` (std_msgs/String, JSON, latched):
    ``{topic: [fully qualified names of the subscribing nodes]}``, listing a topic's
    subscribers once the publisher's matched count has reached the number of subscriptions
    the graph lists for it (before that, an empty list). Sent whenever it changes; polled on
    the steady clock every ``period`` seconds.
    """

    def __init__(self, node, period=0.05):
        from std_msgs.msg import String
        self._string = String
        self.node = node
        self.report = None
        self._pub = node.create_publisher(String, MATCH_REPORT_TOPIC, ready_qos())
        node.create_timer(period, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self):
        """Publish the report if it changed; return it."""
        node = self.node
        report = {}
        for pub in list(node.publishers):
            if pub is self._pub:
                continue
            infos = node.get_subscriptions_info_by_topic(pub.topic_name)
            matched = pub.get_subscription_count() >= len(infos)
            report[pub.topic_name] = sorted(
                {fq_node_name(i.node_namespace, i.node_name) for i in infos}) if matched else []
        if report != self.report:
            self.report = report
            self._pub.publish(self._string(data=json.dumps(report, sort_keys=True)))
        return report


def make_executor(context=None, kind='events'):
    """
    Return an executor: rclpy's experimental EventsExecutor (default) or the stock one.

    The EventsExecutor does a same-process publish/receive round trip about ten times faster
    than the SingleThreadedExecutor here, and the lockstep loop is a chain of such trips.
    """
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:  # older rclpy: fall back to the stock executor
            pass
    return SingleThreadedExecutor(context=context)


def share_sim_time(nodes):
    """
    Let nodes composed in one process follow /clock through one subscription.

    Each rclpy node with ``use_sim_time`` subscribes to /clock on its own, and in lockstep
    every /clock message then costs one delivery per node (about a quarter of a lockstep
    step with three such nodes). Here the first node's time source keeps its subscription and
    drives the clocks of the others; their own subscriptions are removed. Their parameters
    and their clocks' behaviour are unchanged (ROS time follows /clock). Returns the number
    of /clock subscriptions removed. Uses rclpy's TimeSource internals; when they are not
    there, nothing is changed.
    """
    shared = None
    removed = 0
    for node in nodes:
        source = getattr(node, '_time_source', None)
        if source is None or not source.ros_time_is_active:
            continue
        if shared is None:
            shared = source
            continue
        if getattr(source, '_clock_sub', None) is None or not hasattr(shared, 'attach_clock'):
            continue
        source.detach_node()  # destroys this node's /clock subscription
        shared.attach_clock(node.get_clock())
        removed += 1
    return removed


def spin_until_done(executor, future=None, context=None, timeout=None):
    """
    Spin until `future` completes (never, if None), the context shuts down or `timeout`.

    Spins in slices: the experimental EventsExecutor's spin_until_future_complete without a
    timeout does not return here even when the future completes.
    """
    future = future if future is not None else Future()
    deadline = None if timeout is None else time.monotonic() + timeout
    while not future.done() and (context.ok() if context is not None else rclpy.ok()):
        slice_s = 0.5
        if deadline is not None:
            slice_s = min(slice_s, deadline - time.monotonic())
            if slice_s <= 0:
                break
        executor.spin_until_future_complete(future, timeout_sec=slice_s)
    return future.done()


def _deliver_last_messages(node, timeout_s=0.5):
    """
    Wait (at most ``timeout_s`` per publisher) until every reader acknowledged what was sent.

    A reliable writer that goes away takes the samples its readers have not yet acknowledged
    with it: a recorder process, slower than the node it records, lost the last tracking
    errors of a run when the evaluator's process stopped right after publishing them.
    """
    from rclpy.duration import Duration
    for publisher in list(node.publishers):
        try:
            publisher.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:  # noqa: B902 - best effort on the way out (a closed context)
            pass


def run_node(node_class, args=None, executor_kind='events'):
    """Own the process: init, spin one node until SIGINT/SIGTERM, then clean up (Jazzy idiom)."""
    rclpy.init(args=args)
    node = None
    executor = None
    exit_code = 0
    # SIGTERM (as sent by process managers) ends the spin like SIGINT does.
    holder = {}

    def on_sigterm(*_):
        request_stop = getattr(holder.get('node'), 'request_stop', None)
        if request_stop is not None:  # a node with its own thread hears of the stop first
            request_stop()
        rclpy.try_shutdown()

    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        node = holder['node'] = node_class()
        # A node process tells a recorder process when its publishers have matched it.
        MatchReporter(node)
        executor = make_executor(kind=executor_kind)
        executor.add_node(node)
        spin_until_done(executor, getattr(node, 'done_future', None))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        if node is not None and not rclpy.ok():
            # A signal shut the context down while a callback was running, and it failed
            # on the closed context: that is the stop, not an error.
            pass
        else:  # a start-up refusal or a failure while running: report it, exit non-zero
            print(f'{node_class.__name__}: {exc}', file=sys.stderr)
            exit_code = 1
    finally:
        if executor is not None:
            # Stop the executor's own threads (the events executor has a timer thread)
            # before the node goes: left to interpreter exit, a process could hang there.
            try:
                executor.shutdown(timeout_sec=2.0)
            except Exception as exc:  # noqa: BLE001 - shutting down anyway
                print(f'{node_class.__name__}: executor shutdown: {exc}', file=sys.stderr)
        if node is not None:
            log_dropped(node)
            _deliver_last_messages(node)
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(exit_code)
