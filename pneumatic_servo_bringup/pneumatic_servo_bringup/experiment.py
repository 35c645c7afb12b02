"""
Experiment runner: the four-node closed loop, composed in one process or as four processes.

    run_experiment --signals sine s_curve multi_sine --preset default --seed 0

For each signal it writes the complete parameter set of the run (node-keyed ``ros__parameters``)
to ``runs/<run-id>/<signal>/params.yaml``, starts reference generator, controller, plant
simulator and RMSE evaluator with it, runs the loop in lockstep sim time until the plant's
duration is over, stops the nodes cleanly and prints the RMSE per signal. The summary goes to
``runs/<run-id>/summary.json``.

``--mode composed`` (default) puts the nodes on one executor in this process;
``--mode processes`` starts the installed executables, as ``ros2 run`` would. Runs are
recorded unless ``--no-record`` (composed: a recorder node tapping the nodes' publishers;
processes: a recorder process that the plant waits for before step 0).
"""

import argparse
import datetime
import json
import math
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

from pneumatic_servo_bringup import config as run_config
from pneumatic_servo_bringup.graph import CONTROLLER, EVALUATOR, RECORDER, SIMULATED, SIMULATOR
from pneumatic_servo_bringup.run_dirs import new_run_dir
from pneumatic_servo_control.schema import tree
import yaml

SIGNALS = ('sine', 's_curve', 'multi_sine')
#: The evaluator's output, relative (what the processes-mode runner follows).
EVALUATOR_TOPIC = 'tracking_error'


def _with_lockstep(params, **values):
    """
    Copy the tree with the plant's lockstep settings changed and one more listener.

    The plant starts step 0 once ``lockstep.expected_subscribers`` nodes subscribe to the
    measurement; a recorder is one more.
    """
    listeners = tree.node_parameters(params, SIMULATOR.name).get(
        'lockstep.expected_subscribers', 3)
    lockstep = dict(values, expected_subscribers=int(listeners) + 1)
    return tree.merge(params, {SIMULATOR.name: {'ros__parameters': {'lockstep': lockstep}}})


def run_composed(params, domain_id=None, timeout=600.0, executor_kind='events',
                 share_clock=True, bag_dir=None, hooks=(), recorder_kwargs=None,
                 return_recorder=False, tap=True):
    """
    Run the simulated graph on one executor in this process; return the run's figures.

    With ``bag_dir`` a recorder node joins the graph and the run is recorded there (the plant
    then waits for one more measurement subscriber, so nothing before step 0 is missed).
    With ``tap`` (default) the recorder takes the loop's topics straight from the nodes'
    publishers (``BagRecorder.tap``) instead of through DDS subscriptions: rclpy has no
    intra-process transport, and a same-process delivery to a Python callback costs about
    as much as the rest of a lockstep step per recorded message; ``/parameter_events`` still
    comes through a subscription. The bag is the same either way (tested).
    ``hooks``: [(step k, fn(nodes))], each called once the plant has reached step k (tests use
    it to change gains mid-run). With ``return_recorder`` the result is (figures, recorder).
    """
    from pneumatic_servo_bringup.graph_runner import ComposedGraph
    from pneumatic_servo_bringup.recorder import make_recorder
    topics = (recorder_kwargs or {}).get('topics')
    if bag_dir is not None and (topics is None or any(
            t.strip('/') == 'measurement' for t in topics)):
        params = _with_lockstep(params)
    with ComposedGraph(SIMULATED, params, domain_id=domain_id, executor_kind=executor_kind,
                       share_clock=share_clock) as run:
        recorder = None
        if bag_dir is not None:
            kwargs = dict({'use_sim_time': True}, **(recorder_kwargs or {}))
            recorder = run.add(make_recorder(run.context, bag_dir, **kwargs))
            if tap:
                recorder.tap(run.nodes.values())
        plant, evaluator = run.plant, run.nodes[EVALUATOR.name]
        if not run.spin(hooks=hooks, timeout=timeout):
            raise RuntimeError(f'the run did not finish within {timeout:g} s of wall time '
                               f'(step {plant.k})')

        def settled():  # the last sample may still be in flight to the evaluator / recorder
            if evaluator.samples < plant.k:
                return False
            if recorder is None:
                return True
            topic = recorder.resolve_topic_name('tracking_error')
            return recorder.counts.get(topic, plant.k) >= evaluator.samples

        run.spin_while(lambda: not settled(), 5.0)
        result = dict(evaluator.result())
        result.update(plant.stats())
        result['controller_steps'] = run.nodes[CONTROLLER.name].steps
        if recorder is not None:
            recorder.close()
            result['bag'] = str(bag_dir)
        return (result, recorder) if return_recorder else result


def run_composed_recorded(params, bag_dir, domain_id=None, timeout=600.0, record=True,
                          hooks=(), tap=True, **recorder_kwargs):
    """
    Run the loop composed with a recorder: ``run_composed`` with ``bag_dir``.

    Returns (figures, recorder). With ``record`` false the run is the same without the
    recorder (the benchmark's baseline) and the recorder is None. ``tap`` false records
    through DDS subscriptions only, as a recorder in another process does.
    """
    return run_composed(params, domain_id=domain_id, timeout=timeout,
                        bag_dir=bag_dir if record else None, hooks=hooks,
                        recorder_kwargs=recorder_kwargs, return_recorder=True, tap=tap)


def executable_path(package, executable):
    """Installed executable of a package, where `ros2 run` looks for it (lib/<package>/)."""
    from ament_index_python.packages import get_package_prefix
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: is the workspace built and sourced?')
    return str(path)


def gate_on_recorder(params):
    """
    Parameters of a processes-mode run recorded by a recorder process (a copy).

    The plant waits for the recorder's announcement that it has matched every publisher
    (``lockstep.wait_for_recorder``), and for one more measurement subscriber.
    """
    return _with_lockstep(params, wait_for_recorder=True)


class _EvaluatorProgress:
    """
    Follow the evaluator's answers in processes mode, to stop it only once it has caught up.

    The evaluator is the one node the lockstep plant does not wait for: on a loaded machine
    its process can run behind the plant, and stopped when the plant is done it would never
    answer the last samples (nor would a recorder see their tracking errors). A raw
    subscription to ``tracking_error`` in this process tells how far it has got.
    """

    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from pneumatic_servo_control.ros.cdr import get_codec
        from pneumatic_servo_control.ros.qos import loop_qos
        from pneumatic_servo_msgs.msg import TrackingError
        self._rclpy = rclpy
        self.context = Context()
        kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
        rclpy.init(context=self.context, args=['--ros-args', '--disable-rosout-logs'],
                   **kwargs)
        self.node = rclpy.create_node('run_experiment_progress', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        codec = get_codec(TrackingError)
        self.last_ns = -1

        def on_error(raw):
            self.last_ns = max(self.last_ns, codec.decode(raw).stamp_ns)

        self.node.create_subscription(TrackingError, EVALUATOR_TOPIC, on_error, loop_qos(),
                                      raw=True)

    def spin(self, seconds):
        """Serve the subscription for up to ``seconds`` (s)."""
        self.executor.spin_once(timeout_sec=seconds)

    def wait_for(self, stamp_ns, patience=5.0):
        """Spin until an answer stamped ``stamp_ns`` or later came, or none for ``patience``."""
        last, since = self.last_ns, time.monotonic()
        while self.last_ns < stamp_ns and time.monotonic() - since < patience:
            self.spin(0.05)
            if self.last_ns != last:
                last, since = self.last_ns, time.monotonic()
        return self.last_ns >= stamp_ns

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def run_processes(params_file, result_file, stats_file, domain_id=None, timeout=600.0,
                  log_dir=None, bag_dir=None):
    """
    Run each node as its own process (the installed executables); return the figures.

    With ``bag_dir`` a recorder process (``record``) starts first and records the run there;
    the parameters must then gate the plant on it (``gate_on_recorder``). It is stopped
    last, after the nodes, and takes what is still queued before it closes the bag.
    """
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    procs = {}
    logs = {}
    commands = {}
    if bag_dir is not None:
        commands[RECORDER.name] = [
            sys.executable, executable_path(RECORDER.package, RECORDER.executable), '-o',
            str(bag_dir), '--confirm-publishers', '--use-sim-time', '--ros-args',
            '--disable-rosout-logs']
    for node in SIMULATED.nodes:
        # Through this interpreter: the script's own shebang may name another Python
        # (an apt install builds with /usr/bin/python3) without this one's packages.
        commands[node.name] = [sys.executable, executable_path(node.package, node.executable),
                               '--ros-args', '--params-file', str(params_file),
                               '--disable-rosout-logs']
    progress = _EvaluatorProgress(domain_id)
    try:
        for name, cmd in commands.items():
            out = subprocess.DEVNULL
            if log_dir is not None:
                logs[name] = open(pathlib.Path(log_dir) / f'{name}.log', 'w')
                out = logs[name]
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
        start = time.monotonic()
        plant_name = SIMULATED.plant_node.name
        plant = procs[plant_name]
        while plant.poll() is None:
            if time.monotonic() - start > timeout:
                raise RuntimeError(f'the run did not finish within {timeout:g} s of wall time')
            for name, proc in procs.items():
                if proc.poll() not in (None, 0):
                    raise RuntimeError(f'{name} exited with code {proc.returncode}'
                                       + (f'; see {log_dir}/{name}.log' if log_dir else ''))
            progress.spin(0.01)
        wall = time.monotonic() - start
        if plant.returncode != 0:
            raise RuntimeError(f'{plant_name} exited with code {plant.returncode}')
        # Stop the evaluator only once it has answered the plant's last sample (it runs open
        # loop, possibly behind): on its progress, not after a guessed wall time.
        with open(stats_file) as f:
            steps = int(json.load(f).get('steps', 0))
        values = tree.node_parameters(yaml.safe_load(pathlib.Path(params_file).read_text()),
                                      SIMULATOR.name)
        period_ns = round(float(values.get('period', 0.01)) * 1e9)
        if steps and not progress.wait_for((steps - 1) * period_ns):
            print(f'warning: the evaluator answered up to {progress.last_ns * 1e-9:.2f} s of '
                  f'{(steps - 1) * period_ns * 1e-9:.2f} s', file=sys.stderr)
    finally:
        progress.close()
        # The recorder last: it takes whatever the nodes published until they stopped.
        recorder = procs.pop(RECORDER.name, None)
        for group in (procs, {RECORDER.name: recorder} if recorder else {}):
            for name, proc in group.items():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            for name, proc in group.items():
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        if recorder is not None:
            procs[RECORDER.name] = recorder
        for f in logs.values():
            f.close()
    with open(result_file) as f:
        result = json.load(f)
    with open(stats_file) as f:
        result.update(json.load(f))
    result['wall_s_processes'] = wall
    result['exit_codes'] = {name: proc.returncode for name, proc in procs.items()}
    if bag_dir is not None:
        code = procs[RECORDER.name].returncode
        if code != 0:
            raise RuntimeError(f'the recorder exited with code {code}'
                               + (f'; see {log_dir}/{RECORDER.name}.log' if log_dir else ''))
        result['bag'] = str(bag_dir)
    return result


def run_signal(signal_name, *, preset='default', seed=0, duration=20.0, mode='composed',
               run_dir, config_file=None, domain_id=None, overrides=None, record=False):
    """
    Run one signal; write params.yaml (and the evaluator's result) into run_dir.

    With ``record`` the run is recorded to ``run_dir/bag``, a rosbag2 MCAP directory, beside
    params.yaml: composed, by a recorder node tapping the nodes' publishers; as processes,
    by a recorder process the plant waits for before step 0.
    """
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    result_file = run_dir / 'evaluator_result.json'
    stats_file = run_dir / 'plant_stats.json'
    params = run_config.experiment_parameters(
        signal_name, preset=preset, seed=seed, duration=duration, config_file=config_file,
        overrides=overrides, result_file=str(result_file.resolve()),
        stats_file=str(stats_file.resolve()))
    if mode == 'processes' and record:
        params = gate_on_recorder(params)
    params_file = run_dir / 'params.yaml'
    with open(params_file, 'w') as f:
        yaml.safe_dump(params, f, sort_keys=False)
    if mode == 'composed':
        bag_dir = run_dir / 'bag' if record else None
        result = run_composed(params, domain_id=domain_id, bag_dir=bag_dir)
    elif mode == 'processes':
        result = run_processes(params_file, result_file, stats_file, domain_id=domain_id,
                               log_dir=run_dir, bag_dir=run_dir / 'bag' if record else None)
    else:
        raise ValueError(f"mode {mode!r} is unknown; use 'composed' or 'processes'")
    result['params_file'] = str(params_file)
    return result


def main(argv=None):
    """Command line entry point (installed as `run_experiment`)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--signals', nargs='+', default=list(SIGNALS), choices=SIGNALS)
    parser.add_argument('--preset', default='default', help='controller gain preset')
    parser.add_argument('--controller', default=None,
                        choices=('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21'),
                        help="controller.type (default: the preset's or --config's, absmc); "
                        "nguyen14 also turns on the plant's pressure sensors")
    parser.add_argument('--config', default=None,
                        help='node-keyed params YAML applied on top of the preset')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--duration', type=float, default=20.0, help='s')
    parser.add_argument('--mode', default='composed', choices=('composed', 'processes'))
    parser.add_argument('--runs-dir', default='runs')
    parser.add_argument('--run-id', default=None)
    parser.add_argument('--no-record', dest='record', action='store_false',
                        help='do not record the runs (default: a bag beside params.yaml)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS_DOMAIN_ID for the run (default: the environment's)")
    args = parser.parse_args(argv)

    run_id = args.run_id or (datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
                             + f'-{random.randrange(16 ** 4):04x}')
    try:
        run_root = new_run_dir(args.runs_dir, run_id)
    except (ValueError, FileExistsError) as exc:
        parser.error(str(exc))
    overrides = None
    if args.controller is not None:
        overrides = {CONTROLLER.name: {'ros__parameters': tree.nest(
            {'controller.type': args.controller})}}
        if args.controller == 'nguyen14':
            overrides[SIMULATOR.name] = {'ros__parameters': tree.nest(
                {'sensor.pressures': True})}
    summary = {'run_id': run_id, 'controller': args.controller or 'absmc',
               'preset': args.preset,
               'plant': None, 'seed': args.seed, 'duration_s': args.duration,
               'mode': args.mode, 'timing': 'lockstep sim time', 'signals': {}}
    print(f"run {run_id}: controller {args.controller or '(from the parameters)'}, preset "
          f'{args.preset!r}, seed {args.seed}, {args.duration:g} s per signal, {args.mode}, '
          'lockstep sim time')
    failed = False
    for name in args.signals:
        try:
            result = run_signal(name, preset=args.preset, seed=args.seed,
                                duration=args.duration, mode=args.mode,
                                run_dir=run_root / name, config_file=args.config,
                                domain_id=args.domain_id, record=args.record,
                                overrides=overrides)
        except Exception as exc:  # report per signal and carry on with the others
            print(f'  {name:<11} FAILED: {exc}', file=sys.stderr)
            summary['signals'][name] = {'error': str(exc)}
            failed = True
            continue
        with open(result['params_file']) as f:
            params = yaml.safe_load(f)
        controller = tree.node_parameters(params, CONTROLLER.name)
        summary['plant'] = tree.node_parameters(params, SIMULATOR.name)['model']
        summary['controller'] = controller['controller.type']
        summary['estimator'] = controller['estimator.type']
        summary['signals'][name] = result
        rtf = result['sim_time_s'] / result['wall_s'] if result.get('wall_s') else math.nan
        print(f"  {name:<11} RMSE {result['rmse_mm']:8.3f} mm over "
              f"[{result['window_s'][0]:g}, {result['window_s'][1]:g}) s, "
              f"max |e| {result['max_abs_error_mm']:7.3f} mm, real-time factor {rtf:6.1f}, "
              f"missed answers {result['missed_answers']}")
        if result.get('bag'):
            print(f"  {'':<11} bag {result['bag']}  (analyze: tools/ros_env.sh python -m "
                  f"pneumatic_servo_bringup.analyze {result['bag']})")
    run_root.mkdir(parents=True, exist_ok=True)
    with open(run_root / 'summary.json', 'w') as f:
        json.dump(summary, f, indent=2)
    print(f'summary: {run_root / "summary.json"}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
