"""Real-time closed loop on the HIL emulator: sample-to-command latency and sampling jitter.

``hil_emulator`` (the nonlinear rig behind the serial protocol on a pty, its own process,
as the board is its own hardware) and the rig's four nodes: ``rig_driver`` (serial backend,
10 ms sampling thread), the reference generator, the ABSMC controller (default preset) and
the RMSE evaluator, in one of two layouts:

- composed (``pneumatic_servo_bringup.rig.run_rig``, the way docs/rig.md recommends for a
  rig): the four nodes on one events executor in this process;
- processes: ``rig_driver`` as its own process, the other three on the events executor in
  this process (the two DDS hops of the loop then cross processes).

Sine reference, 60 s per run (as the issue asks), ``use_sim_time`` false.

Figures (JSON lines), from the driver's own measurements over the whole run:

- ``rt_latency_p99_ms``: 99th percentile of the time from the instant sample k is
  requested from the board to the end of writing the command stamped with sample k's
  stamp to the board (the ``R`` transaction, the hops driver -> reference generator ->
  controller -> driver, the controller's step, and writing the ``W`` frame; the board's
  acknowledgement is checked before the next request, not waited for); target <= 2.
- ``rt_jitter_p99_ms``: 99th percentile of |t_k - t_(k-1) - 10 ms| over consecutive
  sampling instants; target <= 1.
- the latency's parts (p50 and p99 over the run): ``rt_read_*`` (t_k to the board's ``P``),
  ``rt_publish_p99_ms`` (conversion, encoding), ``rt_away_*`` (measurement published to the
  command received by the driver: both hops and all of the controller side),
  ``rt_controller_step_*`` (measured here, around the controller's step: pairing the
  samples, the law, publishing the command), ``rt_command_write_*`` (command arrival to the
  ``W`` frame written);
- also p50 and max of both, the overrun count (deadlines missed entirely), I/O errors,
  command timeouts, and the tracking RMSE over [5, 60) s;
- the host-stall probe's figures: a process of its own at SCHED_FIFO 90 wakes every 2 ms
  during each run and notes every gap between its wake-ups; ``rt_host_stalls`` counts gaps
  of 10 ms or more (long enough to cost the loop a period whatever it does),
  ``rt_host_stall_max_ms`` is the longest, and ``rt_overruns_unexplained`` counts the
  overruns that no such gap overlaps (from the deadline before the missed one to the late
  wake-up): those are the loop's own, the rest are the machine's.

Driver settings: a 20 ms serial timeout and 10 failed transactions in a row before a
fault, instead of 8 ms and 3: on this shared two-core virtual machine a process is now and
then not scheduled for tens of milliseconds (seen with every process under SCHED_FIFO,
i.e. outside this bench's control), and with the defaults that latched a fault in about
one 10 s run in three. The I/O errors are reported.

By default three 60 s runs of the recommended configuration (about 6000 samples each, so
one run's p99 rests on about 60 samples; its figures are the median of the three) and one
run of each other configuration, about 6.5 min in all. The runs are interleaved (run 1 of
every configuration, then the further runs of the recommended one), so that a change of the
machine's load does not fall on one configuration only. Four configurations, each layout
under two schedulings:

- unsuffixed (the figures the targets are for): composed, under SCHED_FIFO as a rig runs
  its loop (``run_rig --priority 50``): the process at 50, the sampling thread at 52
  (``realtime.priority``), and the emulator at 60, since it stands for a separate
  microcontroller that the host's load does not delay;
- ``*_composed_normal``: composed, every process under normal scheduling (SCHED_OTHER);
- ``*_processes``: processes under SCHED_FIFO (as ``chrt -f`` starts them): the controller
  side (this process) at 50, the driver process at 51 and its sampling thread at 52, the
  emulator at 60;
- ``*_processes_normal``: processes under normal scheduling.

SCHED_FIFO needs CAP_SYS_NICE; without it those runs fall back to normal scheduling and
say so.

The managed (lifecycle) driver against today's unmanaged one: ``python bench/bench_rt.py
--managed-vs-baseline [seconds] [runs]`` (defaults 60, 2): the driver as its own process
under normal scheduling, this tree's managed driver (brought up through its lifecycle
services) and the unmanaged driver of the commit before the lifecycle one (its package
unpacked from git, ``baseline_tree``), interleaved in one run; figures ``*_managed`` and
``*_baseline``.

Run: ``python bench/bench_rt.py [seconds] [runs] [other_runs]`` with the workspace
environment (defaults 60, 3, 1: ``runs`` of the recommended configuration, ``other_runs`` of
each other one); each line is the median over its configuration's runs, with each run's
value in ``per_run``.
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid

from rclpy.parameter import Parameter

from pneumatic_servo_control.controller_node import AbsmcControllerNode
from pneumatic_servo_control.evaluator_node import RmseEvaluator
from pneumatic_servo_control.reference_node import ReferenceGenerator
from pneumatic_servo_control.ros.testing import RosHarness, unique_domain_id
from pneumatic_servo_sim.hardware_node import percentile
from pneumatic_servo_sim.hil_emulator import start_process


def emit(name, value, unit, target=None, **extra):
    line = {'name': name, 'value': round(value, 3) if isinstance(value, float) else value,
            'unit': unit, 'target': target}
    line.update(extra)
    print(json.dumps(line), flush=True)


#: The host-stall probe: a process of its own at SCHED_FIFO 90 (normal scheduling where that
#: is refused) that sleeps 2 ms at a time and prints every gap longer than 5 ms between two
#: wake-ups as "start end" (time.monotonic, s). At that priority nothing of the loop's
#: delays it: a long gap is the virtual machine or the kernel not running it.
_PROBE = '''
import os, sys, time
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(90))
except (OSError, AttributeError):
    pass
print('ready', flush=True)
previous = time.monotonic()
while True:
    time.sleep(0.002)
    now = time.monotonic()
    if now - previous > 0.005:
        print(f'{previous:.6f} {now:.6f}', flush=True)
    previous = now
'''


class HostStallProbe:
    """Runs the probe during a run; ``stalls``: its (start, end) gaps, s, once stopped."""

    def __enter__(self):
        self._proc = subprocess.Popen([sys.executable, '-c', _PROBE], stdout=subprocess.PIPE,
                                      text=True)
        self._proc.stdout.readline()  # 'ready'
        self.stalls = []
        return self

    def __exit__(self, *exc):
        self._proc.kill()
        out, _ = self._proc.communicate()
        self.stalls = [tuple(map(float, line.split())) for line in out.splitlines() if line]
        return False


def stall_figures(stats, stalls, long_stall=0.01):
    """(host stalls >= long_stall, longest stall ms, overruns with no such stall in their span)."""
    long_ones = [(a, b) for a, b in stalls if b - a >= long_stall]
    unexplained = sum(missed for lo, hi, missed in stats.get('overrun_spans', [])
                      if not any(a < hi and b > lo for a, b in long_ones))
    longest = max((b - a for a, b in stalls), default=0.0) * 1e3
    return len(long_ones), longest, unexplained


def set_scheduling(priority):
    """SCHED_FIFO at `priority` for this process and what it starts (0: normal); True if set."""
    try:
        if priority > 0:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        return True
    except (OSError, AttributeError):
        return False


def _time_controller(controller, out):
    """Record how long each of the controller's steps takes (pairing to command published)."""
    step = controller._try_step

    def timed(stamp_ns):
        began = time.monotonic_ns()
        steps = controller.steps
        step(stamp_ns)
        if controller.steps != steps:  # a step ran (not just half of a pair arriving)
            out.append(time.monotonic_ns() - began)
    controller._try_step = timed


def run(seconds, priority=0, mode='composed', baseline=None):
    """One closed-loop run; return ((driver stats, evaluator result, step times), fifo).

    With ``priority`` > 0 everything runs under SCHED_FIFO: the controller side at
    ``priority``, the driver process at ``priority + 1`` (processes mode), the sampling thread
    at ``priority + 2``, the emulator at ``priority + 10`` (see the module docstring).
    """
    fifo = set_scheduling(priority) and priority > 0
    try:
        with HostStallProbe() as probe:
            if mode == 'composed':
                stats, result, steps = _run_composed(seconds, priority if fifo else 0)
            else:
                stats, result, steps = _run_processes(seconds, priority if fifo else 0,
                                                      baseline=baseline)
        stats = dict(stats)
        stats['host_stalls'], stats['host_stall_max_ms'], stats['overruns_unexplained'] = \
            stall_figures(stats, probe.stalls)
        return (stats, result, steps), fifo
    finally:
        set_scheduling(0)


_DRIVER_SETTINGS = {'serial.timeout': 0.02, 'io.max_consecutive_errors': 10}


def _run_composed(seconds, priority):
    from pneumatic_servo_bringup.rig import rig_parameters, run_rig
    steps = []
    with tempfile.TemporaryDirectory() as tmp:
        link = os.path.join(tmp, 'rig_tty')
        emulator = start_process(link, '--seed', 0,
                                 *(('--priority', priority + 10) if priority else ()))
        try:
            params = rig_parameters(signal_name='sine', duration=seconds, driver=dict(
                _DRIVER_SETTINGS, **{'serial.port': link,
                                     'realtime.priority': priority + 2 if priority else 0}))
            result = run_rig(params, namespace='/hw_' + uuid.uuid4().hex[:12],
                             domain_id=unique_domain_id(), timeout=seconds + 60.0,
                             on_started=lambda nodes: _time_controller(
                                 nodes['absmc_controller'], steps))
        finally:
            emulator.terminate()
            emulator.wait(timeout=10.0)
    return result['stats'], result, steps


def baseline_tree(tmp):
    """
    The unmanaged driver of today's main, to measure beside the managed one in one run.

    It is the ``pneumatic_servo_sim`` Python package of the commit before the one that made
    the driver a lifecycle node (``git log -S LifecycleNode``), unpacked under ``tmp``: put
    first on PYTHONPATH, the driver process runs that code, with everything else (the
    messages, ``pneumatic_servo_control``) from this workspace. Returns the directory and
    the commit.
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    node = 'pneumatic_servo_sim/pneumatic_servo_sim/hardware_node.py'
    first = subprocess.run(['git', '-C', root, 'log', '--format=%H', '--reverse', '-S',
                            'LifecycleNode', '--', node], capture_output=True, text=True,
                           check=True).stdout.split()
    commit = subprocess.run(['git', '-C', root, 'rev-parse', f'{first[0]}^'],
                            capture_output=True, text=True, check=True).stdout.strip()
    archive = subprocess.run(['git', '-C', root, 'archive', commit,
                              'pneumatic_servo_sim/pneumatic_servo_sim'],
                             capture_output=True, check=True).stdout
    subprocess.run(['tar', '-x', '-C', tmp], input=archive, check=True)
    return os.path.join(tmp, 'pneumatic_servo_sim'), commit[:10]


def _bring_up(ros, ns, driver):
    """Configure and activate the driver process as ``ros2 lifecycle set`` would."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    client = ros.node('lifecycle_client', namespace=ns).create_client(
        ChangeState, 'rig_driver/change_state')
    if not client.wait_for_service(timeout_sec=30.0):
        raise RuntimeError(f'rig_driver has no change_state: {driver.stderr.read()}')
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        request = ChangeState.Request(transition=Transition(id=transition))
        if not ros.wait(client.call_async(request), timeout=30.0).success:
            raise RuntimeError(f'rig_driver refused transition {transition}')


def _run_processes(seconds, priority, baseline=None):
    """The driver as its own process: this tree's managed one, or ``baseline`` (a path)."""
    steps = []
    with tempfile.TemporaryDirectory() as tmp:
        link, stats_file = os.path.join(tmp, 'rig_tty'), os.path.join(tmp, 'stats.json')
        emulator = start_process(link, '--seed', 0,
                                 *(('--priority', priority + 10) if priority else ()))
        driver = None
        # A namespace of its own: another graph on this host may have drawn the same domain.
        ns = '/hw_' + uuid.uuid4().hex[:12]
        try:
            with RosHarness(executor_kind='events') as ros:
                ros.add(ReferenceGenerator(context=ros.context, namespace=ns, parameter_overrides=[
                    Parameter('signal', value='sine'), Parameter('duration', value=seconds)]))
                controller = ros.add(AbsmcControllerNode(context=ros.context, namespace=ns))
                _time_controller(controller, steps)
                evaluator = ros.add(RmseEvaluator(
                    context=ros.context, namespace=ns, parameter_overrides=[
                        Parameter('window_start', value=min(5.0, seconds / 2)),
                        Parameter('window_end', value=float(seconds))]))
                settings = [arg for name, value in _DRIVER_SETTINGS.items()
                            for arg in ('-p', f'{name}:={value}')]
                env = dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id))
                if baseline is not None:
                    env['PYTHONPATH'] = os.pathsep.join([baseline, env.get('PYTHONPATH', '')])
                driver = subprocess.Popen(
                    [sys.executable, '-m', 'pneumatic_servo_sim.hardware_node', '--ros-args',
                     '-r', f'__ns:={ns}',
                     '-p', 'backend:=serial', '-p', f'serial.port:={link}',
                     '-p', f'duration:={float(seconds)}', '-p', 'start.subscribers:=3',
                     *settings,
                     '-p', f'realtime.priority:={priority + 2 if priority else 0}',
                     '-p', f'stats_file:={stats_file}',
                     '--disable-rosout-logs'],
                    env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                    preexec_fn=(lambda: set_scheduling(priority + 1)) if priority else None)
                if baseline is None:
                    _bring_up(ros, ns, driver)
                ros.spin_until(lambda: driver.poll() is not None, timeout=seconds + 60.0)
                result = evaluator.result()
            log = driver.stderr.read()
            if driver.returncode != 0:
                raise RuntimeError(f'rig_driver exited with {driver.returncode}: {log}')
            with open(stats_file) as f:
                stats = json.load(f)
        finally:
            if driver is not None and driver.poll() is None:
                driver.kill()
            emulator.terminate()
            emulator.wait(timeout=10.0)
    return stats, result, steps


_FIGURES = (  # (name, stats key, or 'rmse' / 'step_pNN' for the bench's own, unit, target)
    ('rt_latency_p99_ms', 'latency_p99_ms', 'ms', '<= 2'),
    ('rt_jitter_p99_ms', 'jitter_p99_ms', 'ms', '<= 1'),
    ('rt_latency_p50_ms', 'latency_p50_ms', 'ms', None),
    ('rt_latency_max_ms', 'latency_max_ms', 'ms', None),
    # The latency's parts, each over the run (the p99s of parts do not add up to the
    # latency's p99): board read, conversion and publish, away (hops to the reference
    # generator and the controller, the controller's step, the hop back), command write.
    ('rt_read_p50_ms', 'read_p50_ms', 'ms', None),
    ('rt_read_p99_ms', 'read_p99_ms', 'ms', None),
    ('rt_publish_p99_ms', 'publish_p99_ms', 'ms', None),
    ('rt_away_p50_ms', 'away_p50_ms', 'ms', None),
    ('rt_away_p99_ms', 'away_p99_ms', 'ms', None),
    ('rt_controller_step_p50_ms', 'step_p50', 'ms', None),
    ('rt_controller_step_p99_ms', 'step_p99', 'ms', None),
    ('rt_command_write_p50_ms', 'write_p50_ms', 'ms', None),
    ('rt_command_write_p99_ms', 'write_p99_ms', 'ms', None),
    ('rt_jitter_p50_ms', 'jitter_p50_ms', 'ms', None),
    ('rt_jitter_max_ms', 'jitter_max_ms', 'ms', None),
    ('rt_overruns', 'overruns', 'deadlines missed', 0),
    # The host-stall probe's view of the same run: gaps of 10 ms or more in which the probe
    # (SCHED_FIFO 90, its own process) did not run, the longest gap, and the overruns with
    # no such gap between their previous deadline and the late wake-up (the loop's own).
    ('rt_host_stalls', 'host_stalls', 'gaps >= 10 ms', None),
    ('rt_host_stall_max_ms', 'host_stall_max_ms', 'ms', None),
    ('rt_overruns_unexplained', 'overruns_unexplained', 'deadlines missed', 0),
    ('rt_io_errors', 'io_errors', 'transactions', 0),
    ('rt_command_timeouts', 'command_timeouts', 'events', 0),
    ('rt_sine_rmse_mm', 'rmse', 'mm', None),
)


def _value(outcome, key):
    stats, result, steps = outcome
    if key == 'rmse':
        return result['rmse_mm']
    if key.startswith('step_p'):
        return percentile(steps, int(key[len('step_p'):])) * 1e-6
    return stats[key]


def report(outcomes, suffix='', seconds=60.0, configuration=''):
    """One line per figure: the median over the runs, and each run's value."""
    for name, key, unit, target in _FIGURES:
        values = [_value(outcome, key) for outcome in outcomes]
        extra = {'configuration': configuration, 'runs': f'{len(values)} x {seconds:g} s',
                 'per_run': [round(v, 3) if isinstance(v, float) else v for v in values]}
        if key in ('latency_p99_ms', 'jitter_p99_ms'):
            extra['samples_per_run'] = outcomes[0][0][key.split('_')[0] + '_samples']
        if key == 'rmse':
            extra['faults'] = [stats['fault_reason'] for stats, _, _ in outcomes]
        emit(name + suffix, statistics.median(values), unit, target, **extra)


#: (suffix, mode, SCHED_FIFO priority of the controller side; 0 = normal scheduling). The
#: unsuffixed figures are the configuration docs/rig.md recommends for a rig.
CONFIGURATIONS = (
    ('', 'composed', 50),
    ('_composed_normal', 'composed', 0),
    ('_processes', 'processes', 50),
    ('_processes_normal', 'processes', 0),
)


def managed_against_baseline(seconds, runs):
    """
    The managed driver against today's unmanaged one, side by side in one run (interleaved).

    Both as their own process under normal scheduling (the layout where the driver's own
    code is all that differs: the controller side is this process in both), ``runs`` runs
    each; figures suffixed ``_managed`` and ``_baseline``.
    """
    with tempfile.TemporaryDirectory() as tmp:
        baseline, commit = baseline_tree(tmp)
        outcomes = {'_managed': [], '_baseline': []}
        for i in range(runs):
            for suffix, path in (('_managed', None), ('_baseline', baseline)):
                outcome, _ = run(seconds, priority=0, mode='processes', baseline=path)
                print(f'# bench_rt: run {i + 1}{suffix}: latency p50/p99 '
                      f"{outcome[0]['latency_p50_ms']:.3f}/{outcome[0]['latency_p99_ms']:.3f}"
                      ' ms', file=sys.stderr, flush=True)
                outcomes[suffix].append(outcome)
    report(outcomes['_managed'], suffix='_managed', seconds=seconds,
           configuration='processes, normal scheduling, managed (lifecycle) driver')
    report(outcomes['_baseline'], suffix='_baseline', seconds=seconds,
           configuration=f'processes, normal scheduling, unmanaged driver of {commit}')


def main():
    if len(sys.argv) > 1 and sys.argv[1] == '--managed-vs-baseline':
        seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 60.0
        managed_against_baseline(seconds, int(sys.argv[3]) if len(sys.argv) > 3 else 2)
        return
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    other_runs = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    started = time.monotonic()
    # Interleaved (run 1 of every configuration, then run 2, ...): the load of a shared
    # machine drifts over minutes, and it should not fall on one configuration only.
    outcomes = {suffix: [] for suffix, _, _ in CONFIGURATIONS}
    refused = set()
    for i in range(max(runs, other_runs)):
        for suffix, mode, priority in CONFIGURATIONS:
            if i >= (runs if suffix == '' else other_runs):
                continue
            outcome, fifo = run(seconds, priority=priority, mode=mode)
            print(f'# bench_rt: run {i + 1}, {mode}, priority {priority}: latency p99 '
                  f"{outcome[0]['latency_p99_ms']:.3f} ms", file=sys.stderr, flush=True)
            outcomes[suffix].append(outcome)
            if priority and not fifo:
                refused.add(suffix)
    for suffix, mode, priority in CONFIGURATIONS:
        label = f"{mode}, {'SCHED_FIFO' if priority else 'normal scheduling'}"
        if suffix in refused:
            print(f'# SCHED_FIFO refused here: the {mode} runs used normal scheduling',
                  flush=True)
            label = f'{mode}, normal scheduling (SCHED_FIFO refused)'
        report(outcomes[suffix], suffix=suffix, seconds=seconds, configuration=label)
    print(f'# bench_rt: {time.monotonic() - started:.0f} s', file=sys.stderr)


if __name__ == '__main__':
    main()
