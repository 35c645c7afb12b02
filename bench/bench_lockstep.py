"""Real-time factor of the four-node graph in lockstep sim time (sine, 20 s, default preset).

One JSON line per figure, each the median of several runs:
- lockstep_rtf_composed: all four nodes on one EventsExecutor in one process (target >= 50);
- lockstep_rtf_processes: four processes, as `ros2 run` starts them;
and, to show where the time goes, measured side by side in the same session:
- lockstep_rtf_composed_single_threaded: the stock SingleThreadedExecutor instead;
- lockstep_rtf_composed_own_clock_subscriptions: each node with its own /clock subscription
  (rclpy's default) instead of one shared by the composed nodes;
- lockstep_rtf_composed_no_sim_time: without /clock subscriptions in the three other nodes;
- core_step_us: the same closed loop with no ROS at all (offline loop), per 10 ms step;
- lockstep_floor_ratio: lockstep_rtf_composed over the real-time factor of the graph's
  messaging floor (``lockstep_floor.py``: four nodes on one EventsExecutor exchanging the
  same messages per step, raw CDR, one shared /clock subscription, no computation),
  the two measured interleaved, run for run; ``lockstep_rtf_floor`` is the floor's median.
"""

import json
import os
import statistics
import sys
import tempfile
import time

from pneumatic_servo_bringup import experiment
from pneumatic_servo_bringup.experiment import run_signal
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.parameters import build_controller, preset_values
from pneumatic_servo_control.core.references import make_reference
from pneumatic_servo_control.ros.testing import unique_domain_id
from pneumatic_servo_sim.plant_factory import make_plant

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lockstep_floor import run_floor  # noqa: E402

NO_SIM_TIME = {node: {'ros__parameters': {'use_sim_time': False}}
               for node in ('reference_generator', 'absmc_controller', 'rmse_evaluator')}


def emit(name, value, unit, target=None, runs=None):
    line = {'name': name, 'value': round(value, 1), 'unit': unit, 'target': target}
    if runs is not None:
        line['runs'] = [round(v, 1) for v in runs]
    print(json.dumps(line), flush=True)


def rtf(runs, mode='composed', overrides=None, executor_kind='events', share_clock=True):
    values = []
    original = experiment.run_composed
    if executor_kind != 'events' or not share_clock:
        def run_with(params, **kwargs):
            return original(params, executor_kind=executor_kind, share_clock=share_clock,
                            **kwargs)
        experiment.run_composed = run_with
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for i in range(runs):
                result = run_signal('sine', mode=mode, run_dir=f'{tmp}/{i}',
                                    domain_id=unique_domain_id(), overrides=overrides)
                values.append(result['sim_time_s'] / result['wall_s'])
    finally:
        experiment.run_composed = original
    return statistics.median(values), values


def core_step_us(runs):
    values = []
    for _ in range(runs):
        controller = build_controller(preset_values('default'))
        plant = make_plant({'initial_position': 0.225})
        start = time.perf_counter()
        run_closed_loop(controller, plant, make_reference('sine'), 20.0)
        values.append(1e6 * (time.perf_counter() - start) / 2000)
    return statistics.median(values), values


def floor_ratio(runs):
    """Composed and floor graphs run alternately; return (ratios, composed, floor)."""
    composed, floor = [], []
    for _ in range(runs):
        composed.append(rtf(1)[0])
        floor.append(run_floor(domain_id=unique_domain_id()))
    return [c / f for c, f in zip(composed, floor)], composed, floor


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    rtf(1)  # warm-up: imports, the plant's compiled kernels, DDS start-up
    run_floor(domain_id=unique_domain_id())
    ratios, composed, floor = floor_ratio(runs)
    emit('lockstep_rtf_composed', statistics.median(composed), 'x real time', 50, composed)
    emit('lockstep_rtf_floor', statistics.median(floor), 'x real time', None, floor)
    line = {'name': 'lockstep_floor_ratio', 'value': round(statistics.median(ratios), 3),
            'unit': 'composed / floor', 'target': '>= 0.4',
            'runs': [round(r, 3) for r in ratios]}
    print(json.dumps(line), flush=True)
    if os.environ.get('BENCH_LOCKSTEP_QUICK'):
        return
    median, values = rtf(max(3, runs // 2), mode='processes')
    emit('lockstep_rtf_processes', median, 'x real time', None, values)
    median, values = rtf(max(3, runs // 2), executor_kind='single')
    emit('lockstep_rtf_composed_single_threaded', median, 'x real time', None, values)
    median, values = rtf(max(3, runs // 2), share_clock=False)
    emit('lockstep_rtf_composed_own_clock_subscriptions', median, 'x real time', None, values)
    median, values = rtf(max(3, runs // 2), overrides=NO_SIM_TIME)
    emit('lockstep_rtf_composed_no_sim_time', median, 'x real time', None, values)
    median, values = core_step_us(runs)
    emit('core_step_us', median, 'us per 10 ms step', None, values)


if __name__ == '__main__':
    main()
