"""Cost of recording the lockstep loop, and speed of the analysis tool.

One JSON line per figure:
- recorder_overhead_pct: slow-down of the composed lockstep real-time factor (sine, 20 s)
  with the recorder on all experiment topics, as the runner records (in-process taps on the
  nodes' publishers, /parameter_events by subscription): the median over the iterations of
  100 * (1 - RTF on / RTF off), both runs of the same iteration. Each iteration runs every
  variant once, in an order rotated from one iteration to the next, in this process, so
  that the variants compared see the same machine state; ``runs`` lists each iteration's
  figure (in the line's unit);
- recorder_overhead_pct_always_published_topics: the same recording only the topics the
  loop publishes anyway (measurement, reference, valve_command, /clock), to separate the
  recorder's own cost from that of the messages the nodes only build for a subscriber
  (controller_state, tracking_error, plant_state);
- recorder_overhead_pct_analysis_messages_unrecorded: no recorder, but the nodes build and
  publish the three messages they only build for a subscriber (their publishers report a
  subscriber): the part of the first figure that is the nodes' own work, not the recorder's;
- recorder_overhead_pct_subscriptions: the composed recorder through DDS subscriptions
  only (no taps), as before the taps;
- recorder_overhead_pct_cpu: the first figure from the CPU time of the loop's thread per
  step instead of the wall time (median of 100 * (1 - CPU off / CPU on) per iteration),
  which the other load on a shared machine disturbs less;
- recorder_overhead_pct_recorder_process: the recorder in its own process (as
  ``ros2 bag record`` runs), the loop composed in this one: the loop then pays only the
  extra publications, the deliveries run on another core;
- lockstep_rtf_recording / lockstep_rtf_not_recording: the real-time factors behind the
  first line (medians; each run's in ``runs``);
- analyze_msgs_per_s: messages per second through analyze.RunData + summarize
  (read, decode, pair, RMSE) on a recorded 20 s run.
"""

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from pneumatic_servo_bringup import analyze
from pneumatic_servo_bringup.config import experiment_parameters
from pneumatic_servo_bringup.experiment import gate_processes, run_composed_recorded
from pneumatic_servo_control.ros.testing import unique_domain_id

ALWAYS_PUBLISHED = ['measurement', 'reference', 'valve_command', '/clock']
ANALYSIS_ONLY = ('controller_state', 'tracking_error', 'plant_state')


def emit(name, value, unit, target=None, runs=None):
    line = {'name': name, 'value': round(value, 1), 'unit': unit, 'target': target}
    if runs is not None:
        line['runs'] = [round(v, 1) for v in runs]
    print(json.dumps(line), flush=True)


def _listened_to(nodes):
    """Make the nodes build their analysis-only messages (no one receives them)."""
    for node in nodes.values():
        for pub in node.publishers:
            if pub.topic_name.lstrip('/') in ANALYSIS_ONLY:
                pub.get_subscription_count = lambda: 1


def rtf(tmp, tag, i, record, topics=None, tap=True, cpu=None, hooks=()):
    params = experiment_parameters('sine')
    result, _ = run_composed_recorded(params, f'{tmp}/{tag}{i}', domain_id=unique_domain_id(),
                                      record=record, topics=topics, tap=tap, hooks=hooks)
    if cpu is not None:
        cpu.append(1e6 * result['thread_cpu_s'] / result['steps'])
    return result['sim_time_s'] / result['wall_s']


def rtf_recorder_process(tmp, i):
    domain_id = unique_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    proc = subprocess.Popen([sys.executable, '-m', 'pneumatic_servo_bringup.recorder', '-o',
                             f'{tmp}/proc{i}'], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        params = gate_processes(experiment_parameters('sine'), record=True)  # the recorder's
        result, _ = run_composed_recorded(params, None, domain_id=domain_id, record=False)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    return result['sim_time_s'] / result['wall_s']


def _overhead(values, reference):
    """Per-iteration slow-down, %: 100 * (1 - value_i / reference_i), side by side."""
    return [100 * (1 - v / r) for v, r in zip(values, reference)]


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 7
    with tempfile.TemporaryDirectory() as tmp:
        rtf(tmp, 'warm', 0, True)  # imports, compiled kernels, DDS start-up
        cpu_off, cpu_on = [], []
        variants = {
            'off': lambda i: rtf(tmp, 'off', i, False, cpu=cpu_off),
            'on': lambda i: rtf(tmp, 'on', i, True, cpu=cpu_on),
            'sub': lambda i: rtf(tmp, 'sub', i, True, ALWAYS_PUBLISHED),
            # (a hook for step 0 runs at the first turn of the executor)
            'built': lambda i: rtf(tmp, 'built', i, False, hooks=[(0, _listened_to)]),
            'dds': lambda i: rtf(tmp, 'dds', i, True, tap=False),
            'process': lambda i: rtf_recorder_process(tmp, i),
        }
        names = list(variants)
        rtfs = {name: [] for name in names}
        for i in range(runs):
            # One run of every variant per iteration, the order rotated from one iteration
            # to the next, so that no variant always follows the same one.
            for name in names[i % len(names):] + names[:i % len(names)]:
                rtfs[name].append(variants[name](i))
        off = rtfs['off']
        for name, key, target in (
                ('recorder_overhead_pct', 'on', 10),
                ('recorder_overhead_pct_always_published_topics', 'sub', None),
                ('recorder_overhead_pct_analysis_messages_unrecorded', 'built', None),
                ('recorder_overhead_pct_subscriptions', 'dds', None),
                ('recorder_overhead_pct_recorder_process', 'process', None)):
            pct = _overhead(rtfs[key], off)
            emit(name, statistics.median(pct), '%', target, pct)
        cpu_pct = [100 * (1 - c_off / c_on) for c_off, c_on in zip(cpu_off, cpu_on)]
        emit('recorder_overhead_pct_cpu', statistics.median(cpu_pct), '%', None, cpu_pct)
        emit('loop_cpu_us_per_step_recording', statistics.median(cpu_on), 'us', None, cpu_on)
        emit('loop_cpu_us_per_step_not_recording', statistics.median(cpu_off), 'us', None,
             cpu_off)
        emit('lockstep_rtf_recording', statistics.median(rtfs['on']), 'x real time', None,
             rtfs['on'])
        emit('lockstep_rtf_not_recording', statistics.median(off), 'x real time', None, off)
        rates = []
        for _ in range(3):
            start = time.perf_counter()
            run = analyze.RunData(f'{tmp}/on0')
            analyze.summarize(run)
            rates.append(sum(run.counts.values()) / (time.perf_counter() - start))
        emit('analyze_msgs_per_s', statistics.median(rates), 'messages/s', None, rates)


if __name__ == '__main__':
    main()
