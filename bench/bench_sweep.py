"""Throughput of the sweep's runs on Dask LocalClusters of 1 and 2 workers, and Dask's overhead.

The same 64 closed-loop runs (absmc and boubakir21 on 32 randomised rigs, 6 s each, the
sweep's path: ``batch.run_jobs`` without traces, its default chunks: 4 of 16 runs on every
path) run on five paths, interleaved in each repetition (the order rotating): in this
process; on a LocalCluster of one worker and on one of two workers (both started and warmed
up before any timing: the workers' imports and kernel loading are not timed); and, as the
pure-CPU baseline that tells the machine's load apart from Dask's cost, the same chunks on
a plain process pool (spawn) of one and of two processes. One JSON line per figure, each
with the raw values, the number of runs and the 1-minute load average at start and end:

- sweep_runs_per_s_in_process, _1worker, _2workers, pool_runs_per_s_1proc, _2procs:
  runs / wall, median over REPEATS;
- sweep_speedup_2_vs_1: median of the per-repetition ratios 2 workers / 1 worker (target
  >= 1.8 on 2 cores); pool_speedup_2_vs_1: the same ratio for the process pool, measured in
  the same repetitions (what the machine gives two processes at that moment);
  sweep_scaling_vs_pool: the Dask ratio over the pool ratio per repetition (1 = Dask scales
  as well as plain processes do on this machine now);
- sweep_dask_overhead_pct: median of the per-repetition (1-worker wall / in-process wall
  - 1) x 100 (target <= 10 %); sweep_dask_overhead_vs_pool_pct: the same against the
  1-process pool (the same runs in a process of their own, with no event loop beside them);
- sweep_cpu_ms_per_run_in_process, _1worker, _2workers: CPU time (user + system) of this
  process and all its children (schedulers, clients, nannies, workers, pools, busy or idle)
  during the pass, per run; the load-independent view: sweep_dask_cpu_overhead_pct, the
  median per-repetition (1-worker CPU / in-process CPU - 1) x 100, is the CPU a run costs
  more on Dask, and sweep_cpu_2_vs_1_workers the 2-worker CPU over the 1-worker CPU (1 =
  two workers do no more work per run; the wall speed-up is then a matter of free cores,
  which pool_speedup_2_vs_1 shows), pool_cpu_2_vs_1_procs the same for the pool (how much
  more CPU a run costs when two processes share the host's cores, without Dask);
- sweep_outside_task_ms: per task, the 1-worker wall minus the time the worker spent
  computing its tasks (Dask's task stream): submission, scheduling, transfers, gaps;
- sweep_cluster_start_s_1worker, _2workers: a LocalCluster started and warmed up (spawned
  workers importing the project and loading every kernel), not part of any other figure;
- sweep_task_overhead_ms: wall per task of 200 empty tasks on the 2-worker cluster;
- sweep_job_bytes_per_run, sweep_result_bytes_per_run: a chunk's jobs and its results,
  pickled, per run (what goes to and comes back from a worker);
- sweep_task_compute_s_per_run: the worker's compute time per run (1-worker cluster).

The results of every path are checked equal, bit for bit.

Run: ``python bench/bench_sweep.py`` (``make bench`` runs every bench);
``BENCH_SWEEP_REPEATS`` sets the repetitions (default 3).
"""

import concurrent.futures
import contextlib
import json
import multiprocessing
import os
import pickle
import statistics
import time

from pneumatic_servo_bringup import batch, cluster
from pneumatic_servo_bringup.sweep_spec import parse

REPEATS = int(os.environ.get('BENCH_SWEEP_REPEATS', '3'))
SPEC = {'controller': ['absmc', 'boubakir21'], 'seed': {'from': 1, 'to': 32},
        'randomise': [True], 'duration': 6}


def _figures(results):
    return [(r.rmse_mm, r.du_rms, r.max_error_mm, r.fault) for r in results]


def _on_pool(pool, parts, index, n):
    results = [None] * n
    futures = {pool.submit(batch._run_chunk_tagged, part, False): idx
               for part, idx in zip(parts, index)}
    for future in concurrent.futures.as_completed(futures):
        for j, r in zip(futures[future], future.result()):
            results[j] = r
    return results


def _compute_s(stream):
    return sum(s['stop'] - s['start'] for task in stream
               for s in task.get('startstops', ()) if s['action'] == 'compute')


def _cpu_s(processes):
    """CPU time (user + system) of ``processes`` so far, s."""
    return sum(sum(p.cpu_times()[:2]) for p in processes)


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


def _median_ratio(a, b):
    return statistics.median(x / y for x, y in zip(a, b))


def main():
    """Run the five paths side by side; print one JSON line per figure."""
    from distributed import Client, get_task_stream
    import psutil  # a dependency of distributed
    load_start = round(os.getloadavg()[0], 2)
    spec = parse(SPEC, 'bench')
    jobs = [spec.job(row, key=i) for i, row in enumerate(spec.runs())]
    n = len(jobs)
    parts, index = batch._split(jobs, batch.chunk_count(n, 1))
    batch.run_jobs(batch.warm_up_jobs(), executor='in-process', keep_traces=False)
    walls = {k: [] for k in ('in-process', 'dask1', 'dask2', 'pool1', 'pool2')}
    cpus = {k: [] for k in walls}
    compute = []
    spawn = multiprocessing.get_context('spawn')
    startup, clients = {}, {}
    with contextlib.ExitStack() as stack:
        for workers in (1, 2):
            start = time.perf_counter()
            local = stack.enter_context(cluster.local_cluster(workers))
            client = stack.enter_context(Client(local))
            batch.warm_up_workers(client)
            startup[workers] = time.perf_counter() - start
            clients[workers] = client
        c1, c2 = clients[1], clients[2]
        p1 = stack.enter_context(concurrent.futures.ProcessPoolExecutor(
            1, spawn, batch._worker_init))
        p2 = stack.enter_context(concurrent.futures.ProcessPoolExecutor(
            2, spawn, batch._worker_init))
        # The pool's processes start now, with the workers' thread settings.
        saved = dict(os.environ)
        os.environ.update(cluster.WORKER_THREADS)
        try:
            for pool, count in ((p1, 1), (p2, 2)):
                list(pool.map(batch._run_chunk_tagged, [batch.warm_up_jobs()] * count,
                              [False] * count))
        finally:
            os.environ.clear()
            os.environ.update(saved)

        def dask1():
            with get_task_stream(client=c1) as stream:
                results = batch.run_jobs(jobs, keep_traces=False, executor=c1)
            compute.append(_compute_s(stream.data))
            return results

        paths = [
            ('in-process', lambda: batch.run_jobs(jobs, keep_traces=False,
                                                  executor='in-process')),
            ('dask1', dask1),
            ('pool1', lambda: _on_pool(p1, parts, index, n)),
            ('dask2', lambda: batch.run_jobs(jobs, keep_traces=False, executor=c2)),
            ('pool2', lambda: _on_pool(p2, parts, index, n)),
        ]
        tree = [psutil.Process()] + psutil.Process().children(recursive=True)
        reference = None
        for repeat in range(REPEATS):
            turn = repeat % len(paths)
            for name, run in paths[turn:] + paths[:turn]:
                cpu_start = _cpu_s(tree)
                start = time.perf_counter()
                results = run()
                walls[name].append(time.perf_counter() - start)
                cpus[name].append(_cpu_s(tree) - cpu_start)
                figures = _figures(results)
                reference = reference or figures
                assert figures == reference, f'{name}: results differ from the other paths'
        task_ms = statistics.median(_task_overhead_ms(c2) for _ in range(3))
    load = {'load_start': load_start, 'load_end': round(os.getloadavg()[0], 2)}
    tasks = len(parts)
    job_bytes = statistics.mean(len(pickle.dumps(p)) / len(p) for p in parts)
    result_bytes = len(pickle.dumps(batch.run_chunk(parts[0], False))) / len(parts[0])
    dask_ratio = [a / b for a, b in zip(walls['dask1'], walls['dask2'])]
    pool_ratio = [a / b for a, b in zip(walls['pool1'], walls['pool2'])]
    outside = [1e3 * (w - c) / tasks for w, c in zip(walls['dask1'], compute)]
    over_in_process = [a / b for a, b in zip(walls['dask1'], walls['in-process'])]
    over_pool = [a / b for a, b in zip(walls['dask1'], walls['pool1'])]
    cpu_over = [a / b for a, b in zip(cpus['dask1'], cpus['in-process'])]
    cpu_two = [a / b for a, b in zip(cpus['dask2'], cpus['dask1'])]
    pool_two = [a / b for a, b in zip(cpus['pool2'], cpus['pool1'])]
    lines = [
        ('sweep_runs_per_s_in_process', n / statistics.median(walls['in-process']),
         'runs/s', None, [n / w for w in walls['in-process']]),
        ('sweep_runs_per_s_1worker', n / statistics.median(walls['dask1']), 'runs/s', None,
         [n / w for w in walls['dask1']]),
        ('sweep_runs_per_s_2workers', n / statistics.median(walls['dask2']), 'runs/s',
         None, [n / w for w in walls['dask2']]),
        ('pool_runs_per_s_1proc', n / statistics.median(walls['pool1']), 'runs/s', None,
         [n / w for w in walls['pool1']]),
        ('pool_runs_per_s_2procs', n / statistics.median(walls['pool2']), 'runs/s', None,
         [n / w for w in walls['pool2']]),
        ('sweep_speedup_2_vs_1', statistics.median(dask_ratio), 'x', 1.8, dask_ratio),
        ('pool_speedup_2_vs_1', statistics.median(pool_ratio), 'x', None, pool_ratio),
        ('sweep_scaling_vs_pool', _median_ratio(dask_ratio, pool_ratio), 'x', None,
         [a / b for a, b in zip(dask_ratio, pool_ratio)]),
        ('sweep_dask_overhead_pct', 100.0 * (statistics.median(over_in_process) - 1.0),
         '%', 10.0, [100.0 * (r - 1.0) for r in over_in_process]),
        ('sweep_dask_overhead_vs_pool_pct', 100.0 * (statistics.median(over_pool) - 1.0),
         '%', None, [100.0 * (r - 1.0) for r in over_pool]),
        ('sweep_cpu_ms_per_run_in_process', 1e3 * statistics.median(cpus['in-process']) / n,
         'ms', None, [1e3 * c / n for c in cpus['in-process']]),
        ('sweep_cpu_ms_per_run_1worker', 1e3 * statistics.median(cpus['dask1']) / n, 'ms',
         None, [1e3 * c / n for c in cpus['dask1']]),
        ('sweep_cpu_ms_per_run_2workers', 1e3 * statistics.median(cpus['dask2']) / n, 'ms',
         None, [1e3 * c / n for c in cpus['dask2']]),
        ('sweep_dask_cpu_overhead_pct', 100.0 * (statistics.median(cpu_over) - 1.0), '%',
         10.0, [100.0 * (r - 1.0) for r in cpu_over]),
        ('sweep_cpu_2_vs_1_workers', statistics.median(cpu_two), 'x', None, cpu_two),
        ('pool_cpu_2_vs_1_procs', statistics.median(pool_two), 'x', None, pool_two),
        ('sweep_outside_task_ms', statistics.median(outside), 'ms', None, outside),
        ('sweep_task_compute_s_per_run', statistics.median(compute) / n, 's', None,
         [c / n for c in compute]),
    ]
    for name, value, unit in (('sweep_cluster_start_s_1worker', startup[1], 's'),
                              ('sweep_cluster_start_s_2workers', startup[2], 's'),
                              ('sweep_task_overhead_ms', task_ms, 'ms'),
                              ('sweep_job_bytes_per_run', job_bytes, 'B'),
                              ('sweep_result_bytes_per_run', result_bytes, 'B')):
        print(json.dumps({'name': name, 'value': round(value, 3), 'unit': unit,
                          'target': None, **load}), flush=True)
    for name, value, unit, target, raw in lines:
        print(json.dumps({'name': name, 'value': round(value, 4), 'unit': unit,
                          'target': target, 'runs': n, 'tasks': tasks, **load,
                          'per_repeat': [round(v, 4) for v in raw]}), flush=True)


if __name__ == '__main__':
    main()
