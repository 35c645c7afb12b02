"""
Speed of each estimator type: batch runs per second and the offline loop's step.

    tools/ros_env.sh python bench/bench_estimator_kernels.py [repeats] [--types model_kf eso]

One JSON line per figure (medians over ``repeats``, default 3), for every estimator type:

- ``batch_runs_per_s/<type>``: a compare-like batch of 30 runs (the six methods, tuned
  preset, five trials of the comparison, the sine, 20 s; ``compare.cell_job`` with the
  estimator type set) through ``batch.run_jobs`` in this process (``executor='in-process'``,
  no time series kept); 30 / its wall time;
- ``core_step_us/<type>``: ``bench_lockstep.core_step_us``'s loop (the default preset,
  ``offline.run_closed_loop`` on the nominal rig, sine, 20 s: plant included) with the
  estimator type set, per 10 ms step;
- ``estimator_update_us/<type>``: the estimator object's ``update`` alone (what the
  controller node and the offline loop call), per sample, over 2000 samples of a noisy
  sine with a command.

``--no-batch`` leaves the batch out (it is the slow part: the plant dominates it).

The types are measured interleaved, repeat by repeat, so that the machine's load falls on
all of them alike. Figures, not tests.
"""

import argparse
import dataclasses
import json
import math
import statistics
import time

from pneumatic_servo_bringup.batch import run_jobs
from pneumatic_servo_bringup.compare import cell_job
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.estimators import make_estimator
from pneumatic_servo_control.core.parameters import build_controller, preset_values
from pneumatic_servo_control.core.references import make_reference
from pneumatic_servo_sim.plant_factory import make_plant

TYPES = ('model_kf', 'kinematic_kf', 'hgo', 'model_kf_disturbance', 'eso')
METHODS = ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21')
TRIALS = (1, 2, 3, 4, 5)


def batch_jobs(estimator):
    """The 30 runs of one batch: every method, five trials, the sine, 20 s."""
    jobs = []
    for method in METHODS:
        for trial in TRIALS:
            job = cell_job(method, 'sine', trial, 'tuned', 20.0)
            values = dict(job.values, **{'estimator.type': estimator})
            jobs.append(dataclasses.replace(job, values=values))
    return jobs


def batch_runs_per_s(estimator):
    """Return runs per second of one in-process batch of 30 runs."""
    jobs = batch_jobs(estimator)
    start = time.perf_counter()
    results = run_jobs(jobs, executor='in-process', keep_traces=False)
    wall = time.perf_counter() - start
    assert len(results) == len(jobs)
    return len(jobs) / wall


def core_step_us(estimator):
    """Return the offline loop's wall time per 10 ms step (plant included), us."""
    values = dict(preset_values('default'), **{'estimator.type': estimator})
    controller = build_controller(values)
    plant = make_plant({'initial_position': 0.225})
    start = time.perf_counter()
    run_closed_loop(controller, plant, make_reference('sine'), 20.0)
    return 1e6 * (time.perf_counter() - start) / 2000


def estimator_update_us(estimator, samples=2000):
    """Return the wall time of one ``update`` of a default estimator of the type, us."""
    est = make_estimator(estimator)
    ys = [0.2 + 0.1 * math.sin(0.01 * k) + 1e-4 * math.sin(7.0 * k) for k in range(samples)]
    us = [0.2 * math.sin(0.013 * k) for k in range(samples)]
    est.reset(ys[0])
    update, previous = est.update, 0.0
    start = time.perf_counter()
    for y, u in zip(ys, us):
        update(y, previous, 0.01)
        previous = u
    return 1e6 * (time.perf_counter() - start) / samples


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('repeats', nargs='?', type=int, default=3)
    parser.add_argument('--types', nargs='+', default=list(TYPES))
    parser.add_argument('--no-batch', action='store_true')
    args = parser.parse_args()
    for estimator in args.types:  # warm-up: imports, kernels, the discretisations
        if not args.no_batch:
            run_jobs(batch_jobs(estimator)[:2], executor='in-process', keep_traces=False)
        core_step_us(estimator)
        estimator_update_us(estimator)
    rates = {e: [] for e in args.types}
    steps = {e: [] for e in args.types}
    updates = {e: [] for e in args.types}
    for _ in range(args.repeats):
        for estimator in args.types:
            if not args.no_batch:
                rates[estimator].append(batch_runs_per_s(estimator))
            steps[estimator].append(core_step_us(estimator))
            updates[estimator].append(estimator_update_us(estimator))
    for estimator in args.types:
        for name, values, unit in (('batch_runs_per_s', rates[estimator], 'runs/s'),
                                   ('core_step_us', steps[estimator], 'us per 10 ms step'),
                                   ('estimator_update_us', updates[estimator], 'us per sample')):
            if not values:
                continue
            print(json.dumps({'name': f'{name}/{estimator}',
                              'value': round(statistics.median(values), 2), 'unit': unit,
                              'target': None, 'runs': [round(v, 2) for v in values]}),
                  flush=True)


if __name__ == '__main__':
    main()
