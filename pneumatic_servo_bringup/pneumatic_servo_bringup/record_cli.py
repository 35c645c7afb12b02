"""
The ``record`` command: the recorder node in a process of its own, as ``ros2 bag record``.

    record -o runs/my_bag [--topics /measurement ...] [--use-sim-time | --no-sim-time]

Records until SIGINT/SIGTERM, then takes what is still queued and closes the bag
(``recorder.BagRecorder`` says how; ``python -m pneumatic_servo_bringup.recorder`` is the
same command).
"""

import argparse
import os
import signal
import sys
import time

from pneumatic_servo_bringup.bag_writer import BagWriteError
from pneumatic_servo_bringup.recorder import BagRecorder
import rclpy

#: Stopping the recorder process: how long nothing must have come, and the longest wait (s).
QUIET_S = 0.3
DRAIN_S = 5.0


def main(argv=None):
    """
    Record until SIGINT/SIGTERM, take what is still queued, then close the bag.

    Exit status: 0, 1 when writing the bag failed (what was written before is kept and the
    bag closed as far as the disk let it), 2 for a bad command line or output directory.
    """
    from rclpy.signals import SignalHandlerOptions

    from pneumatic_servo_control.ros.runner import make_executor
    args_in = sys.argv[1:] if argv is None else list(argv)
    ros_args = []
    if '--ros-args' in args_in:
        i = args_in.index('--ros-args')
        args_in, ros_args = args_in[:i], args_in[i:]
    parser = argparse.ArgumentParser(prog='record', description='Record the experiment '
                                     'topics into a rosbag2 MCAP directory.')
    parser.add_argument('-o', '--output', required=True,
                        help='bag directory to create (refused when it exists)')
    parser.add_argument('--topics', nargs='+', default=None,
                        help='topics to record (default: the experiment topics)')
    parser.add_argument('--flush-period', type=float, default=0.5,
                        help='wall s between flushes, at most 1 (what a crash can lose)')
    parser.add_argument('--confirm-publishers', action='store_true',
                        help='count a topic as matched only when its publishing nodes also '
                        "report having matched this recorder (the project's nodes do)")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument('--use-sim-time', dest='sim_time', action='store_const', const=True,
                       default=None, help='stamp untimed messages with /clock (default: '
                       'only once a /clock publisher exists)')
    clock.add_argument('--no-sim-time', dest='sim_time', action='store_const', const=False,
                       help='stamp untimed messages with the wall clock, /clock or not')
    args = parser.parse_args(args_in)
    from pneumatic_servo_bringup.typestore import MissingDependency, require_rosbags
    try:
        require_rosbags()
    except MissingDependency as exc:
        parser.error(str(exc))
    if os.path.lexists(args.output):
        parser.error(f'output directory {args.output} exists already; choose another (a bag '
                     'is never overwritten)')
    if not 0 < args.flush_period <= 1.0:
        parser.error(f'--flush-period {args.flush_period:g}: must be in (0, 1] s')
    # Own signal handling: rclpy's would shut the context down at once, and the messages
    # already delivered to this process but not yet taken would be lost.
    rclpy.init(args=['--ros-args', '--disable-rosout-logs'] + ros_args[1:],
               signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _: stop.append(signum))
    node = None
    try:
        node = BagRecorder(args.output, topics=args.topics, flush_period=args.flush_period,
                           confirm_publishers=args.confirm_publishers,
                           use_sim_time=args.sim_time, raise_write_errors=False)
        executor = make_executor()
        executor.add_node(node)
        while not stop and rclpy.ok() and node.error is None:
            executor.spin_once(timeout_sec=0.1)
        # Take what is queued: spin until nothing has come for QUIET_S (at most DRAIN_S).
        deadline = time.monotonic() + DRAIN_S
        last, quiet_since = node.received, time.monotonic()
        while rclpy.ok() and time.monotonic() < deadline and node.error is None:
            executor.spin_once(timeout_sec=0.02)
            if node.received != last:
                last, quiet_since = node.received, time.monotonic()
            elif time.monotonic() - quiet_since > QUIET_S:
                break
    except BagWriteError as exc:
        print(f'record: error: {exc}', file=sys.stderr)
        return 1
    except FileExistsError as exc:
        print(f'record: error: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()  # closes the bag
        rclpy.try_shutdown()
    if node.error is not None:
        print(f'record: error: {node.error}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
