r"""
The rig's closed loop composed in one process: driver, reference, controller, evaluator.

    python -m pneumatic_servo_bringup.rig --port /dev/ttyACM0 --signal sine --duration 60
    python -m pneumatic_servo_bringup.rig --port /tmp/rig_tty --params-file rig.yaml \
        --priority 50 --output run.json

``rig_driver``, ``reference_generator``, ``absmc_controller`` and ``rmse_evaluator`` run on
one events executor in this process, as a ROS 2 component container would hold them; their
topics and parameters are those of the separate processes (``ros2 run pneumatic_servo_sim
rig_driver`` and the others, still supported), so other processes (a recorder,
``ros2 topic echo``) see the same graph. What changes is the loop's two hops, driver ->
reference generator / controller -> driver: in-process deliveries instead of DDS between
processes (``bench/bench_rt.py`` measures both ways).

Parameters: the node-keyed tree of the preset (``--preset``), then ``--params-file`` (e.g.
``config/default.yaml``, which has a ``rig_driver:`` block), then the run's own settings
(``--port``, ``--signal``, ``--duration``, ``--driver-param name=value``). Every node runs on
the wall clock (``use_sim_time`` false).

Threads: the driver's sampling thread (``realtime.priority``) and the executor thread, which
runs the controller's step and writes the command from the driver's subscription callback.
With ``--priority N`` this process runs under SCHED_FIFO at N and the sampling thread at
N + 1 (unless ``realtime.priority`` is given); SCHED_FIFO needs CAP_SYS_NICE. The two
threads share the interpreter lock, and a thread that wants it waits up to the switch
interval (Python's default 5 ms) for the other to let go: ``--switch-interval`` (default
0.2 ms) bounds that wait during the run (measured in ``bench/bench_rt.py``: latency p99
2.2 and 2.0 ms against 3.4 and 2.7 ms with the default, two runs side by side).

Safety is the driver's (command timeout, soft limits, fault latching): SIGINT/SIGTERM shut
the context down, the sampling thread stops and centres the valve, and the driver's
``close`` centres it again; an exception anywhere in the graph ends the run the same way
(``close`` in a ``finally``), then propagates. Exit code 0 when the run ended without a
fault (its duration over, or stopped by a signal), 1 otherwise.
"""

import argparse
import contextlib
import json
import os
import sys

from pneumatic_servo_bringup import config as run_config
from pneumatic_servo_bringup.graph import (CONTROL_SIDE, CONTROLLER, EVALUATOR, REFERENCE, RIG,
                                           RIG_DRIVER)
from pneumatic_servo_control.schema import tree
import yaml

_REFERENCE_HORIZON = 3600.0  # s: the reference's feasibility check for a run with no end
DEFAULT_SWITCH_INTERVAL = 2e-4  # s, sys.setswitchinterval during a run (module docstring)


def rig_parameters(*, preset='default', params_file=None, signal_name='sine', duration=60.0,
                   driver=None, window_start=5.0, given=None):
    """
    Node-keyed parameter tree of the composed rig graph (see the module docstring).

    ``given``: what the user's parameter files give each node (``graph_runner.
    file_parameters``, resolved the rcl way); the evaluator's window, which the run only
    derives from its duration, is left as the user gave it. ``params_file``: a node-keyed
    file merged by exact node name.
    """
    params = run_config.preset_parameters(preset)
    if params_file is not None:
        params = tree.merge(params, tree.load(params_file))
    params = tree.merge(params, given or {})
    evaluator_given = tree.node_parameters(given or {}, EVALUATOR.name)
    duration = float(duration)
    run = {node.name: {'use_sim_time': RIG.uses_sim_time(node)} for node in RIG.nodes}
    run[REFERENCE.name].update(
        signal=signal_name, duration=duration if duration > 0 else _REFERENCE_HORIZON)
    window = {
        'window_start': float(min(window_start, duration / 2) if duration > 0
                              else window_start),
        'window_end': duration if duration > 0 else 1e6}
    run[EVALUATOR.name].update({name: value for name, value in window.items()
                                if name not in evaluator_given})
    # The first sample waits for the listeners of measurement (the control side's three
    # nodes), all in this process.
    run[RIG_DRIVER.name].update(duration=duration, exit_when_done=True)
    run[RIG_DRIVER.name].setdefault('start', {})['subscribers'] = len(CONTROL_SIDE)
    params = tree.merge(params, {k: {'ros__parameters': v} for k, v in run.items()})
    if driver:
        from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
        types = {spec.name: spec.type for spec in DRIVER_PARAMETERS}
        values = {}
        for name, value in driver.items():
            if types.get(name) == 'double' and isinstance(value, int) \
                    and not isinstance(value, bool):
                value = float(value)  # '--driver-param serial.board_watchdog=0'
            values[name] = value
        params = tree.merge(params, {RIG_DRIVER.name: {'ros__parameters': tree.nest(values)}})
    return params


def _set_fifo(priority):
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER,
                              os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


@contextlib.contextmanager
def _scheduling(priority, switch_interval):
    """
    SCHED_FIFO at `priority` (> 0) and the thread switch interval, for the block's time.

    Yields whether SCHED_FIFO was granted; both are restored afterwards.
    """
    fifo = priority > 0 and _set_fifo(priority)
    previous_switch = sys.getswitchinterval()
    if switch_interval is not None:
        sys.setswitchinterval(switch_interval)
    try:
        yield fifo
    finally:
        if fifo:
            _set_fifo(0)
        sys.setswitchinterval(previous_switch)


def run_rig(params, *, namespace=None, domain_id=None, executor_kind='events', priority=0,
            handle_signals=False, hooks=(), timeout=None, on_started=None,
            switch_interval=DEFAULT_SWITCH_INTERVAL, params_files=(), given=None,
            bag_dir=None, foxglove=None):
    """
    Run the composed rig graph until the driver's run is over or the context shuts down.

    Returns the evaluator's figures with the driver's statistics (``stats``) and
    ``controller_steps``, ``controller_fault``, ``stopped_by_signal``, ``fifo``.
    ``hooks``: [(sample k, fn(nodes))], each called from the spinning thread once the driver
    has taken sample k (tests use it). ``on_started(nodes)`` is called once the graph is
    built. ``handle_signals`` (main thread only): SIGINT/SIGTERM end the run cleanly.
    ``timeout``: longest wall time, s (then the run is stopped, valve centred, and
    ``TimeoutError`` raised). ``switch_interval``: the interpreter's thread switch interval
    during the run, s (None: left as it is); restored afterwards. ``params_files``: handed
    to every node's rcl arguments (``params`` wins where ``given``, their resolution,
    differs). ``bag_dir``: record the run there (a new directory; the recorder taps the
    nodes' publishers in this process and stamps untimed messages with the wall clock, the
    rig's time); the bag is closed when the graph is destroyed, also after a fault.
    ``foxglove``: serve the run to the Foxglove app, {'port', 'host'} (``foxglove_live``:
    topics, wall time, the controller's and the driver's parameters, reset services).
    """
    from pneumatic_servo_bringup.graph_runner import ComposedGraph
    params = tree.merge(params, {})
    driver_tree = params[RIG_DRIVER.name]['ros__parameters']
    if priority > 0 and not driver_tree.get('realtime', {}).get('priority'):
        driver_tree.setdefault('realtime', {})['priority'] = min(99, priority + 1)
    with _scheduling(priority, switch_interval) as fifo, ComposedGraph(
            RIG, params, domain_id=domain_id, namespace=namespace,
            executor_kind=executor_kind, handle_signals=handle_signals,
            params_files=params_files, given=given) as run:
        driver, evaluator = run.plant, run.nodes[EVALUATOR.name]
        if bag_dir is not None:
            from pneumatic_servo_bringup.recorder import make_recorder
            extra = {} if namespace is None else {'namespace': namespace}  # the loop's topics
            recorder = run.add(make_recorder(run.context, bag_dir, use_sim_time=False, **extra))
            recorder.tap(run.nodes.values())
        if foxglove is not None:
            from pneumatic_servo_bringup.foxglove_live import attach
            attach(run, **foxglove)
        try:
            run.start()
            if on_started is not None:
                on_started(run.nodes)
            if not run.spin(hooks=hooks, timeout=timeout) and not run.stopped_by_signal \
                    and run.context.ok():
                raise TimeoutError(f'the rig run did not finish within {timeout:g} s '
                                   f'(sample {driver.k})')
            # Before the loop went quiet.
            controller_fault = run.nodes[CONTROLLER.name].fault_reason
            # The last sample's reference may still be on its way to the evaluator.
            run.spin_while(lambda: evaluator.samples < driver.k, 0.5)
            driver.close()  # stop sampling, centre the valve, write stats_file
            evaluator.close()  # result_file, if set
            result = dict(evaluator.result())
            result['stats'] = driver.stats()
            result['controller_steps'] = run.nodes[CONTROLLER.name].steps
            result['controller_fault'] = controller_fault
            result['stopped_by_signal'] = run.stopped_by_signal
            result['fifo'] = fifo
            return result
        finally:
            driver.close()  # idempotent; centres the valve on an exception too


def _parse_value(text):
    value = yaml.safe_load(text)
    return value if isinstance(value, (bool, int, float, str)) else text


def main(argv=None):
    """Command line entry point (installed as ``run_rig``)."""
    parser = argparse.ArgumentParser(prog='run_rig', description=__doc__.strip().split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from pneumatic_servo_control.schema.controller import PRESETS
    parser.add_argument('--port', default=None, help='serial port of the I/O board '
                        "(serial.port; default: the parameter file's or /dev/ttyACM0)")
    parser.add_argument('--backend', default=None, choices=('serial', 'iio', 'nidaqmx'),
                        help="the driver's I/O backend (default: the parameter file's or "
                        'serial)')
    parser.add_argument('--signal', default='sine', choices=('sine', 's_curve', 'multi_sine'),
                        help='reference signal (default: sine)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='s; 0 runs until SIGINT/SIGTERM')
    parser.add_argument('--preset', default='default', choices=sorted(PRESETS),
                        help='controller gain preset (docs/presets.md; default: default)')
    parser.add_argument('--params-file', action='append', default=None, metavar='FILE',
                        help='parameter file on top of the preset, matched to the nodes as '
                        'rcl does (node:, /node:, /**:, namespaces, ros2 param dump output); '
                        'repeatable, a later file wins')
    parser.add_argument('--driver-param', action='append', default=[], metavar='NAME=VALUE',
                        help='a rig_driver parameter (repeatable), e.g. serial.timeout=0.02')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority of this process (sampling thread + 1); '
                        '0: normal scheduling')
    parser.add_argument('--switch-interval', type=float, default=DEFAULT_SWITCH_INTERVAL,
                        help='s: Python thread switch interval during the run (bounds how '
                        'long the sampling thread can wait for the interpreter lock)')
    parser.add_argument('--namespace', default=None,
                        help='namespace of every node (default: the root)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS_DOMAIN_ID of the run (default: the environment's)")
    parser.add_argument('--output', default=None, help='write the figures here as JSON')
    parser.add_argument('--record', default=None, metavar='DIR',
                        help='record the run into this new bag directory (rosbag2 MCAP, wall '
                        'time; never overwritten)')
    from pneumatic_servo_bringup import foxglove_cli
    foxglove_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.record is not None and os.path.lexists(args.record):
        parser.error(f'--record {args.record}: exists already; choose another (a bag is '
                     'never overwritten)')
    for path in args.params_file or ():
        if not os.path.isfile(path):
            parser.error(f'--params-file {path}: no such file')

    driver = {}
    for item in args.driver_param:
        name, sep, value = item.partition('=')
        if not sep:
            parser.error(f'--driver-param {item!r}: expected NAME=VALUE')
        driver[name.strip()] = _parse_value(value.strip())
    if args.port is not None:
        driver['serial.port'] = args.port
    if args.backend is not None:
        driver['backend'] = args.backend
    try:
        from pneumatic_servo_bringup.graph_runner import file_parameters
        files = args.params_file or []
        given = file_parameters(files, RIG.names(), args.namespace, args.domain_id)
        for warning in run_config.undeclared_warnings(
                tree.merge(given, {RIG_DRIVER.name: {'ros__parameters': tree.nest(driver)}}),
                RIG.names()):
            print(f'run_rig: warning: {warning}', file=sys.stderr)
        params = rig_parameters(preset=args.preset, signal_name=args.signal,
                                duration=args.duration, driver=driver, given=given)
        result = run_rig(params, namespace=args.namespace, domain_id=args.domain_id,
                         priority=args.priority, handle_signals=True,
                         switch_interval=args.switch_interval, params_files=files,
                         given=given, bag_dir=args.record,
                         foxglove=foxglove_cli.options(args))
    except Exception as exc:  # start-up refusal or a failure mid-run: the valve is centred
        from pneumatic_servo_bringup.dependencies import describe
        print(f'run_rig: {describe(exc)}', file=sys.stderr)
        return 1
    stats = result['stats']
    print(f"run_rig: {stats['samples']} samples, RMSE {result['rmse_mm']:.3f} mm, latency "
          f"p50/p99 {stats['latency_p50_ms']:.2f}/{stats['latency_p99_ms']:.2f} ms, jitter "
          f"p99 {stats['jitter_p99_ms']:.2f} ms, {stats['overruns']} overruns, "
          f"{stats['io_errors']} I/O errors"
          + (f", fault: {stats['fault_reason']}" if stats['fault_reason'] else '')
          + (' (stopped by a signal)' if result['stopped_by_signal'] else ''), flush=True)
    if args.output:
        with open(args.output, 'w') as f:
            json.dump(result, f, indent=2, default=str)
    return 1 if (stats['fault_reason'] or result['controller_fault']) else 0


if __name__ == '__main__':
    sys.exit(main())
