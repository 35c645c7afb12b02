"""Throughput of the sweep's runs on Dask LocalClusters of 1 and 2 workers, and Dask's overhead.

The same 12 closed-loop runs (absmc and boubakir21 on six randomised rigs, 8 s each, the
sweep's path: ``batch.run_jobs`` without traces) are run, interleaved in each repetition
(the order rotating), on three paths: in this process, on a LocalCluster of one worker and
on a LocalCluster of two workers (both clusters started and warmed up before timing: the
workers' imports and kernel loading are not timed). One JSON line per figure:

- sweep_runs_per_s_1worker, sweep_runs_per_s_2workers: runs / wall, median over REPEATS;
- sweep_speedup_2_vs_1: median of the per-repetition ratios 2 workers / 1 worker; target
  >= 1.8 on 2 cores (only reachable on an otherwise idle machine);
- sweep_task_overhead_ms: wall per task of 200 empty tasks on the 2-worker cluster (the
  scheduler's round trip per task, which a chunk of runs pays once);
- sweep_dask_overhead_pct: median of the per-repetition (1-worker Dask wall / in-process
  wall - 1) x 100, same chunks on both paths: what a task costs over running the chunk
  here (submission, pickling the jobs and results, scheduling); target <= 10 %.

Each line carries ``load`` (the 1-minute load average when the bench ended) and the raw
values. The results of the three paths are checked equal, bit for bit.

Run: ``python bench/bench_sweep.py`` (``make bench`` runs every bench).
"""

import json
import os
import statistics
import time

from pneumatic_servo_bringup import batch, cluster
from pneumatic_servo_bringup.sweep_spec import parse

REPEATS = int(os.environ.get('BENCH_SWEEP_REPEATS', '3'))
SPEC = {'controller': ['absmc', 'boubakir21'], 'seed': {'from': 1, 'to': 6},
        'randomise': [True], 'duration': 8}


def _timed(jobs, executor):
    start = time.perf_counter()
    results = batch.run_jobs(jobs, keep_traces=False, executor=executor)
    return time.perf_counter() - start, [(r.rmse_mm, r.du_rms, r.max_error_mm) for r in results]


def _noop(i):
    return i


def _task_overhead_ms(client, count=200):
    """Wall per task of ``count`` empty tasks on ``client``: the scheduler's round trip."""
    from distributed import wait
    start = time.perf_counter()
    futures = client.map(_noop, range(count), pure=False)
    wait(futures)
    wall = time.perf_counter() - start
    del futures
    return 1e3 * wall / count


def main():
    from distributed import Client
    spec = parse(SPEC, 'bench')
    jobs = [spec.job(row, key=i) for i, row in enumerate(spec.runs())]
    batch.run_jobs(jobs[:1], executor='in-process', keep_traces=False)  # load the kernels
    walls = {'in-process': [], '1': [], '2': []}
    with cluster.local_cluster(1) as one, Client(one) as c1, \
            cluster.local_cluster(2) as two, Client(two) as c2:
        batch.warm_up_workers(c1)
        batch.warm_up_workers(c2)
        paths = [('in-process', 'in-process'), ('1', c1), ('2', c2)]
        reference = None
        for repeat in range(REPEATS):
            for name, executor in paths[repeat % 3:] + paths[:repeat % 3]:
                wall, figures = _timed(jobs, executor)
                reference = reference or figures
                assert figures == reference, f'{name}: results differ from the other paths'
                walls[name].append(wall)
        task_ms = statistics.median(_task_overhead_ms(c2) for _ in range(3))
    load = round(os.getloadavg()[0], 2)
    n = len(jobs)
    speedups = [a / b for a, b in zip(walls['1'], walls['2'])]
    overheads = [100.0 * (d / p - 1.0) for d, p in zip(walls['1'], walls['in-process'])]
    lines = [
        ('sweep_runs_per_s_1worker', n / statistics.median(walls['1']), 'runs/s', None,
         'walls_s', walls['1']),
        ('sweep_runs_per_s_2workers', n / statistics.median(walls['2']), 'runs/s', None,
         'walls_s', walls['2']),
        ('sweep_runs_per_s_in_process', n / statistics.median(walls['in-process']), 'runs/s',
         None, 'walls_s', walls['in-process']),
        ('sweep_speedup_2_vs_1', statistics.median(speedups), 'x', 1.8, 'per_repeat',
         speedups),
        ('sweep_dask_overhead_pct', statistics.median(overheads), '%', 10.0, 'per_repeat',
         overheads),
    ]
    print(json.dumps({'name': 'sweep_task_overhead_ms', 'value': round(task_ms, 3),
                      'unit': 'ms', 'target': None, 'load': load}), flush=True)
    for name, value, unit, target, label, raw in lines:
        print(json.dumps({'name': name, 'value': round(value, 3), 'unit': unit,
                          'target': target, 'runs': n, 'load': load,
                          label: [round(v, 3) for v in raw]}), flush=True)


if __name__ == '__main__':
    main()
