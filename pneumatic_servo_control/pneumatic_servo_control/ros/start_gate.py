"""
A node joins the loop (subscribes to its inputs) only once its output reaches its readers.

DDS matches per side: a writer sends only to the readers it has matched itself, and between
processes that can come well after the reader has matched the writer (seen: 1.5 s). The
lockstep plant sends step 0 once its measurement's readers are matched, but it cannot see
whether the reference generator's ``reference`` or the controller's ``valve_command`` have
reached their readers: an answer to step 0 sent before then is lost, and the plant sends the
sample again after ``lockstep.step_timeout`` (a missed answer, and a duplicate in a bag).

With a gate the start is ordered along the loop: a node's input subscriptions exist only once
its output is connected, so the node upstream, which counts them, cannot go on before. The
plant counts the readers of ``measurement``; the reference generator's and the controller's
readers exist only once ``reference`` and ``valve_command`` have matched theirs (the
controller's and evaluator's; the plant side's). ``start.subscribers`` 0 (the default) joins
at once, as a node started alone or composed in one process needs.
"""

import time

from rclpy.clock import Clock, ClockType

#: How often the gate looks at the matched count (s, steady clock).
POLL_PERIOD = 0.005


class StartGate:
    """Call ``join()`` once ``publisher`` has matched ``wanted`` readers, or after ``timeout``."""

    def __init__(self, node, publisher, wanted, timeout, join):
        self._node = node
        self._publisher = publisher
        self._wanted = int(wanted)
        self._started = time.monotonic()
        self._deadline = self._started + float(timeout)
        self._join = join
        self._timer = None
        #: True once the node has joined the loop.
        self.joined = False
        if self._wanted <= 0:
            self._open()
        else:
            self._timer = node.create_timer(POLL_PERIOD, self._check,
                                            clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check(self):
        matched = self._publisher.get_subscription_count()
        if matched < self._wanted:
            if time.monotonic() < self._deadline:
                return
            self._node.get_logger().warning(
                f'{self._publisher.topic_name} has {matched} of {self._wanted} expected '
                'subscribers matched; joining the loop anyway')
        else:
            self._node.get_logger().info(
                f'{self._publisher.topic_name} matched {matched} subscribers after '
                f'{time.monotonic() - self._started:.2f} s: joining the loop')
        self._timer.cancel()
        self._node.destroy_timer(self._timer)
        self._timer = None
        self._open()

    def _open(self):
        self.joined = True
        self._join()
