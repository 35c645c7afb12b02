"""
Helpers for tests that run nodes: a private rclpy context on its own domain, and spinning.

    with RosHarness() as ros:
        node = ros.add(MyNode(context=ros.context))
        ros.spin_until(lambda: node.count > 3, timeout=5.0)
"""

import fcntl
import itertools
import os
import random
import tempfile
import threading
import time

from pneumatic_servo_control.ros.runner import make_executor
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


#: Domain IDs 1-225 in slots of 25 (232 is the highest a DDS port mapping allows); each
#: process that runs nodes holds one slot, so nine test runs on one host stay apart.
DOMAIN_SLOTS = 9
DOMAINS_PER_SLOT = 25
_slot_lock = threading.Lock()
_slot = {}
_next = itertools.count()


def _process_slot():
    """Claim a slot no other running process holds (an exclusive lock file), once."""
    with _slot_lock:
        if 'index' not in _slot:
            order = list(range(DOMAIN_SLOTS))
            random.Random(os.getpid()).shuffle(order)
            _slot['index'] = order[0]  # every slot taken: share one, as before
            for index in order:
                path = os.path.join(tempfile.gettempdir(),
                                    f'pneumatic_servo_test_domains.{index}.lock')
                handle = open(path, 'a')
                try:
                    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:
                    handle.close()
                    continue
                _slot['index'], _slot['handle'] = index, handle  # held until exit
                break
            _slot['offset'] = random.Random(os.getpid()).randrange(DOMAINS_PER_SLOT)
        return _slot['index'], _slot['offset']


def unique_domain_id():
    """
    Return a ROS_DOMAIN_ID that no concurrent test run uses and this one did not use just now.

    Two test runs on one host (two checkouts, or CI beside a developer) used to pick from
    the same 100 IDs at random, and a collision mixed their graphs. Each process now holds
    a slot of 25 IDs (a lock file in the temp directory) and walks through it in turn, so
    a node left over from the previous test is not on the next test's domain either.
    """
    index, offset = _process_slot()
    return 1 + index * DOMAINS_PER_SLOT + (offset + next(_next)) % DOMAINS_PER_SLOT


class RosHarness:
    """A private context, its executor, and the nodes added to it; closes them all."""

    def __init__(self, domain_id=None, executor_kind='single'):
        self.domain_id = unique_domain_id() if domain_id is None else domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id,
                   args=['--ros-args', '--disable-rosout-logs'])
        # 'events': rclpy's EventsExecutor, which serves each message as it comes (a burst
        # would overrun the queues of the stock executor, which takes one per wait).
        self.executor = (SingleThreadedExecutor(context=self.context)
                         if executor_kind == 'single'
                         else make_executor(self.context, kind=executor_kind))
        self.nodes = []

    def add(self, node):
        """Add a node to the executor; it is destroyed on close."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name, **kwargs):
        """Create, add and return a plain rclpy node in this context."""
        return self.add(rclpy.create_node(name, context=self.context, **kwargs))

    def spin_until(self, predicate, timeout=10.0):
        """Spin until `predicate()` is true; return False on timeout."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds):
        """Spin for a while (to let messages arrive)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, future, timeout=10.0):
        """Spin until a future completes; return its result or raise TimeoutError."""
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f'no result within {timeout} s')
        return future.result()

    def close(self):
        """Destroy the nodes and shut the context down."""
        for node in self.nodes:
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
