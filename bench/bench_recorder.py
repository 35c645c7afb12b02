"""Cost of recording the lockstep loop, and speed of the analysis tool.

One JSON line per figure:
- recorder_overhead_pct: slow-down of the composed lockstep real-time factor (sine, 20 s)
  with the recorder on all experiment topics, as the runner records (in-process taps on the
  nodes' publishers, /parameter_events by subscription), 100 * (1 - median RTF on / median
  RTF off); runs of every variant alternate in this process, so all see the same machine
  state;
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
  step instead of the wall time (100 * (1 - median CPU off / median CPU on)), which the other
  load on a shared machine disturbs less;
- recorder_overhead_pct_recorder_process: the recorder in its own process (as
  ``ros2 bag record`` runs), the loop composed in this one: the loop then pays only the
  extra publications, the deliveries run on another core;
- lockstep_rtf_recording / lockstep_rtf_not_recording: the medians behind the first line;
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
from pneumatic_servo_bringup.experiment import gate_on_recorder
from pneumatic_servo_bringup.recorder import run_composed_recorded
from pneumatic_servo_control.testing import unique_domain_id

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
        params = gate_on_recorder(experiment_parameters('sine'))  # wait for the recorder
        result, _ = run_composed_recorded(params, None, domain_id=domain_id, record=False)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    return result['sim_time_s'] / result['wall_s']


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 7
    with tempfile.TemporaryDirectory() as tmp:
        rtf(tmp, 'warm', 0, True)  # imports, compiled kernels, DDS start-up
        off, on, subset, built, dds, process = [], [], [], [], [], []
        cpu_off, cpu_on = [], []
        for i in range(runs):
            off.append(rtf(tmp, 'off', i, False, cpu=cpu_off))
            on.append(rtf(tmp, 'on', i, True, cpu=cpu_on))
            subset.append(rtf(tmp, 'sub', i, True, ALWAYS_PUBLISHED))
            # (a hook for step 0 runs at the first turn of the executor)
            built.append(rtf(tmp, 'built', i, False, hooks=[(0, _listened_to)]))
            dds.append(rtf(tmp, 'dds', i, True, tap=False))
            process.append(rtf_recorder_process(tmp, i))
        m_off, m_on, m_sub, m_built, m_dds, m_proc = (
            statistics.median(v) for v in (off, on, subset, built, dds, process))
        emit('recorder_overhead_pct', 100 * (1 - m_on / m_off), '%', 10)
        emit('recorder_overhead_pct_cpu',
             100 * (1 - statistics.median(cpu_off) / statistics.median(cpu_on)), '%', None)
        emit('loop_cpu_us_per_step_recording', statistics.median(cpu_on), 'us', None, cpu_on)
        emit('loop_cpu_us_per_step_not_recording', statistics.median(cpu_off), 'us', None,
             cpu_off)
        emit('recorder_overhead_pct_always_published_topics', 100 * (1 - m_sub / m_off), '%',
             None, subset)
        emit('recorder_overhead_pct_analysis_messages_unrecorded',
             100 * (1 - m_built / m_off), '%', None, built)
        emit('recorder_overhead_pct_subscriptions', 100 * (1 - m_dds / m_off), '%', None, dds)
        emit('recorder_overhead_pct_recorder_process', 100 * (1 - m_proc / m_off), '%', 10,
             process)
        emit('lockstep_rtf_recording', m_on, 'x real time', None, on)
        emit('lockstep_rtf_not_recording', m_off, 'x real time', None, off)
        rates = []
        for _ in range(3):
            start = time.perf_counter()
            run = analyze.RunData(f'{tmp}/on0')
            analyze.summarize(run)
            rates.append(sum(run.counts.values()) / (time.perf_counter() - start))
        emit('analyze_msgs_per_s', statistics.median(rates), 'messages/s', None, rates)


if __name__ == '__main__':
    main()
