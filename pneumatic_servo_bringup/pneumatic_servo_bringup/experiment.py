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
import sys

from pneumatic_servo_bringup import config as run_config
from pneumatic_servo_bringup import foxglove_cli
from pneumatic_servo_bringup.experiment_processes import run_processes
from pneumatic_servo_bringup.graph import (CONTROLLER, EVALUATOR, SIMULATED, SIMULATOR,
                                           start_gate_counts)
from pneumatic_servo_bringup.run_dirs import new_run_dir
from pneumatic_servo_control.schema import tree
import yaml

SIGNALS = ('sine', 's_curve', 'multi_sine')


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
                 return_recorder=False, tap=True, params_files=(), given=None,
                 handle_signals=False, progress=None, foxglove=None, realtime=False):
    """
    Run the simulated graph on one executor in this process; return the run's figures.

    ``params_files`` go to every node's rcl arguments as with ``ros2 run``; ``params`` (the
    run's complete tree) wins over them except where ``given`` (their resolution) agrees.

    With ``bag_dir`` a recorder node joins the graph and the run is recorded there (the plant
    then waits for one more measurement subscriber, so nothing before step 0 is missed).
    With ``tap`` (default) the recorder takes the loop's topics straight from the nodes'
    publishers (``BagRecorder.tap``) instead of through DDS subscriptions: rclpy has no
    intra-process transport, and a same-process delivery to a Python callback costs about
    as much as the rest of a lockstep step per recorded message; ``/parameter_events`` still
    comes through a subscription. The bag is the same either way (tested).
    ``hooks``: [(step k, fn(nodes))], each called once the plant has reached step k (tests use
    it to change gains mid-run). With ``return_recorder`` the result is (figures, recorder).
    ``handle_signals`` (main thread only): SIGINT/SIGTERM stop the run cleanly, the nodes are
    destroyed and KeyboardInterrupt raised. ``progress``: a ``progress.Progress`` over the
    plant's steps. ``foxglove``: serve the run to the Foxglove app, {'port', 'host'}
    (``foxglove_live.attach``; None: no server). ``realtime``: the plant in ``realtime`` mode
    and every node on the wall clock (``params`` must say so: ``realtime_overrides``).
    """
    from pneumatic_servo_bringup.graph_runner import ComposedGraph
    from pneumatic_servo_bringup.recorder import make_recorder
    topics = (recorder_kwargs or {}).get('topics')
    if bag_dir is not None and (topics is None or any(
            t.strip('/') == 'measurement' for t in topics)):
        params = _with_lockstep(params)
    graph = SIMULATED._replace(sim_time=False) if realtime else SIMULATED
    with ComposedGraph(graph, params, domain_id=domain_id, executor_kind=executor_kind,
                       share_clock=share_clock, params_files=params_files,
                       given=given, handle_signals=handle_signals) as run:
        recorder = None
        if bag_dir is not None:
            kwargs = dict({'use_sim_time': not realtime}, **(recorder_kwargs or {}))
            recorder = run.add(make_recorder(run.context, bag_dir, **kwargs))
            if tap:
                recorder.tap(run.nodes.values())
        if foxglove is not None:
            from pneumatic_servo_bringup.foxglove_live import attach
            attach(run, **foxglove)
        plant, evaluator = run.plant, run.nodes[EVALUATOR.name]
        done = run.spin(hooks=hooks, timeout=timeout,
                        on_progress=None if progress is None else progress.update_to)
        if run.stopped_by_signal:
            raise KeyboardInterrupt(f'stopped by a signal at step {plant.k}')
        if not done:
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


def gate_processes(params, record=False):
    """
    Parameters of a run whose nodes are separate processes (a copy): the loop's start gates.

    Each node of the control side joins the loop once its output has matched its readers,
    a recorder process among them with ``record`` (``graph.start_gate_counts``,
    ``ros.start_gate``), so that nothing the plant's step 0 causes is lost; with ``record``
    the plant also waits for the recorder's announcement that it has matched every publisher
    (``lockstep.wait_for_recorder``) and for one more measurement subscriber.
    """
    params = tree.merge(params, {name: {'ros__parameters': {'start': {'subscribers': count}}}
                                 for name, count in start_gate_counts(record).items()})
    return _with_lockstep(params, wait_for_recorder=True) if record else params


def realtime_overrides():
    """
    Return the overrides of a real-time run: the plant paced by the wall clock, every node on it.

    The plant's ``realtime`` mode samples on a steady-clock timer and applies the latest
    command (``plant_node``); the controller, reference and evaluator are unchanged, on the
    wall clock as on the rig. Node-keyed, for ``run_config.experiment_parameters``.
    """
    out = {node.name: {'ros__parameters': {'use_sim_time': False}} for node in SIMULATED.nodes}
    out[SIMULATOR.name]['ros__parameters']['mode'] = 'realtime'
    return out


def _config_files(config_file):
    """Return the user's parameter files as a list (None, one path or several)."""
    if config_file is None:
        return []
    if isinstance(config_file, (str, os.PathLike)):
        return [config_file]
    return list(config_file)


def run_signal(signal_name, *, preset='default', seed=None, duration=None, mode='composed',
               run_dir, config_file=None, domain_id=None, overrides=None, record=False,
               progress=False, handle_signals=False, foxglove=None, realtime=False):
    """
    Run one signal; write params.yaml (and the evaluator's result) into run_dir.

    ``config_file``: the user's parameter file(s), resolved the rcl way for each node
    (``graph_runner.file_parameters``: ``node:``, ``/node:``, ``/**:``, dump output); composed,
    they are also every node's own ``--params-file``. ``seed``, ``duration`` None: the
    plant's in the files, else 0 and 20 s. params.yaml holds the run's complete parameter
    set with exact node names (what processes mode starts the nodes with).
    With ``record`` the run is recorded to ``run_dir/bag``, a rosbag2 MCAP directory, beside
    params.yaml: composed, by a recorder node tapping the nodes' publishers; as processes,
    by a recorder process the plant waits for before step 0. ``progress``: show the run's
    progress on stderr. ``handle_signals``: SIGINT/SIGTERM stop the run cleanly and raise
    KeyboardInterrupt (main thread only). ``foxglove``: serve the run to the Foxglove app
    ({'port', 'host'}; composed only). ``realtime``: paced by the wall clock
    (``realtime_overrides``; composed only).
    """
    from pneumatic_servo_bringup.graph_runner import file_parameters
    from pneumatic_servo_bringup.progress import Progress
    files = _config_files(config_file)
    given = file_parameters(files, SIMULATED.names(), domain_id=domain_id) if files else {}
    for warning in run_config.undeclared_warnings(given, SIMULATED.names()):
        print(f'warning: {warning}', file=sys.stderr)
    plant_given = tree.node_parameters(given, SIMULATOR.name)
    seed = plant_given.get('seed', 0) if seed is None else seed
    duration = plant_given.get('duration', 20.0) if duration is None else duration
    run_dir = pathlib.Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    result_file = run_dir / 'evaluator_result.json'
    stats_file = run_dir / 'plant_stats.json'
    if mode != 'composed' and (foxglove is not None or realtime):
        raise ValueError('--foxglove and --realtime need --mode composed')
    if realtime:
        overrides = tree.merge(overrides or {}, realtime_overrides())
    params = run_config.experiment_parameters(
        signal_name, preset=preset, seed=seed, duration=duration, given=given,
        overrides=overrides, result_file=str(result_file.resolve()),
        stats_file=str(stats_file.resolve()))
    if mode == 'processes':
        params = gate_processes(params, record)
    params_file = run_dir / 'params.yaml'
    with open(params_file, 'w') as f:
        yaml.safe_dump(params, f, sort_keys=False)
    if mode not in ('composed', 'processes'):
        raise ValueError(f"mode {mode!r} is unknown; use 'composed' or 'processes'")
    period = float(tree.node_parameters(params, SIMULATOR.name).get('period', 0.01))
    with Progress(round(float(duration) / period), desc=signal_name, unit='step',
                  enabled=progress) as bar:
        if mode == 'composed':
            bag_dir = run_dir / 'bag' if record else None
            result = run_composed(params, domain_id=domain_id, bag_dir=bag_dir,
                                  params_files=files, given=given,
                                  handle_signals=handle_signals, progress=bar,
                                  foxglove=foxglove, realtime=realtime,
                                  timeout=max(600.0, 2.0 * float(duration) + 60.0)
                                  if realtime else 600.0)
        else:
            result = run_processes(params_file, result_file, stats_file, domain_id=domain_id,
                                   log_dir=run_dir, bag_dir=run_dir / 'bag' if record else None,
                                   on_progress=lambda ns: bar.update_to(ns * 1e-9 / period))
    result['params_file'] = str(params_file)
    return result


def _report(name, result):
    rtf = result['sim_time_s'] / result['wall_s'] if result.get('wall_s') else math.nan
    print(f"  {name:<11} RMSE {result['rmse_mm']:8.3f} mm over "
          f"[{result['window_s'][0]:g}, {result['window_s'][1]:g}) s, "
          f"max |e| {result['max_abs_error_mm']:7.3f} mm, real-time factor {rtf:6.1f}, "
          f"missed answers {result['missed_answers']}", flush=True)
    if result.get('bag'):
        print(f"  {'':<11} bag {result['bag']}  (analyze: tools/ros_env.sh python -m "
              f"pneumatic_servo_bringup.analyze {result['bag']})")


def parse_args(argv=None):
    """Parse the command line; refuse a missing parameter file before anything starts."""
    from pneumatic_servo_control.schema.controller import PRESETS
    parser = argparse.ArgumentParser(prog='run_experiment',
                                     description=__doc__.strip().split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--signals', nargs='+', default=list(SIGNALS), choices=SIGNALS,
                        help='reference signals to run, one run each (default: all three)')
    parser.add_argument('--preset', default='default', choices=sorted(PRESETS),
                        help='controller gain preset (docs/presets.md; default: default)')
    parser.add_argument('--controller', default=None,
                        choices=('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21'),
                        help="controller.type (default: the preset's or --config's, absmc); "
                        "nguyen14 also turns on the plant's pressure sensors")
    parser.add_argument('--config', action='append', default=None, metavar='FILE',
                        help='parameter file on top of the preset, matched to the nodes as '
                        'rcl does (node:, /node:, /**:, ros2 param dump output); repeatable, '
                        'a later file wins')
    parser.add_argument('--seed', type=int, default=None,
                        help="plant's random seed (parameters, noise; default: the --config "
                        "file's plant_simulator seed, else 0)")
    parser.add_argument('--duration', type=float, default=None,
                        help="s of sim time per signal (default: the --config file's "
                        'plant_simulator duration, else 20)')
    parser.add_argument('--mode', default='composed', choices=('composed', 'processes'),
                        help='composed: every node on one executor in this process (default); '
                        'processes: the installed executables, as ros2 run starts them')
    parser.add_argument('--runs-dir', default='runs',
                        help='folder of the runs (default: runs)')
    parser.add_argument('--run-id', default=None,
                        help='name of this run under --runs-dir (default: date-time-random)')
    parser.add_argument('--no-record', dest='record', action='store_false',
                        help='do not record the runs (default: a bag beside params.yaml)')
    parser.add_argument('--no-progress', dest='progress', action='store_false',
                        help='no progress on stderr (default: a bar on a terminal, a line per '
                        'tenth of a run otherwise)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help="ROS_DOMAIN_ID for the run (default: the environment's)")
    parser.add_argument('--realtime', action='store_true',
                        help='pace the simulator by the wall clock (every node on it), to '
                        'watch and tune the run live; default: lockstep sim time')
    foxglove_cli.add_arguments(parser)
    args = parser.parse_args(argv)
    for path in args.config or ():
        if not pathlib.Path(path).is_file():
            parser.error(f'--config {path}: no such file')
    return args


def main(argv=None):
    """Command line entry point (installed as `run_experiment`)."""
    args = parse_args(argv)
    run_id = args.run_id or (datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
                             + f'-{random.randrange(16 ** 4):04x}')
    try:
        run_root = new_run_dir(args.runs_dir, run_id)
    except (ValueError, FileExistsError) as exc:
        print(f'run_experiment: error: {exc}', file=sys.stderr)
        raise SystemExit(2) from None  # as a bad argument: nothing has run
    overrides = None
    if args.controller is not None:
        overrides = {CONTROLLER.name: {'ros__parameters': tree.nest(
            {'controller.type': args.controller})}}
        if args.controller == 'nguyen14':
            overrides[SIMULATOR.name] = {'ros__parameters': tree.nest(
                {'sensor.pressures': True})}
    summary = {'run_id': run_id, 'controller': args.controller or 'absmc',
               'preset': args.preset,
               'plant': None,
               'seed': args.seed if args.seed is not None or args.config else 0,
               'duration_s': args.duration if args.duration is not None or args.config
               else 20.0,
               'mode': args.mode, 'signals': {},
               'timing': 'real time (wall clock)' if args.realtime else 'lockstep sim time'}
    seed = args.seed if args.seed is not None else "--config's or 0" if args.config else 0
    duration = (f'{args.duration:g}' if args.duration is not None
                else "--config's or 20" if args.config else '20')
    print(f"run {run_id}: controller {args.controller or '(from the parameters)'}, preset "
          f'{args.preset!r}, seed {seed}, {duration} s per signal, {args.mode}, '
          f"{summary['timing']}", flush=True)
    failed = interrupted = False
    for name in args.signals:
        try:
            result = run_signal(name, preset=args.preset, seed=args.seed,
                                duration=args.duration, mode=args.mode,
                                run_dir=run_root / name, config_file=args.config,
                                domain_id=args.domain_id, record=args.record,
                                overrides=overrides, progress=args.progress,
                                handle_signals=True, foxglove=foxglove_cli.options(args),
                                realtime=args.realtime)
        except KeyboardInterrupt:  # Ctrl-C / SIGTERM: the nodes are stopped; keep what ran
            print(f'  {name:<11} interrupted', file=sys.stderr)
            summary['signals'][name] = {'error': 'interrupted'}
            interrupted = True
            break
        except Exception as exc:  # report per signal and carry on with the others
            from pneumatic_servo_bringup.dependencies import describe
            print(f'  {name:<11} FAILED: {describe(exc)}', file=sys.stderr)
            summary['signals'][name] = {'error': describe(exc)}
            failed = True
            continue
        with open(result['params_file']) as f:
            params = yaml.safe_load(f)
        controller = tree.node_parameters(params, CONTROLLER.name)
        plant = tree.node_parameters(params, SIMULATOR.name)
        summary['plant'] = plant['model']
        summary['seed'], summary['duration_s'] = plant['seed'], plant['duration']
        summary['controller'] = controller['controller.type']
        summary['estimator'] = controller['estimator.type']
        summary['signals'][name] = result
        _report(name, result)
    run_root.mkdir(parents=True, exist_ok=True)
    with open(run_root / 'summary.json', 'w') as f:
        json.dump(summary, f, indent=2)
    print(f'summary: {run_root / "summary.json"}')
    if interrupted:
        return 130
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
