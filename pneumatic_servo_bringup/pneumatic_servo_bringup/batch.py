"""
Many closed-loop runs at once, without ROS, on the same core objects the nodes use.

Each run is a :class:`Job`: a complete controller parameter set (built with
``build_controller``, as the controller node does), a reference signal, and a nonlinear
rig described exactly as the plant node's parameters describe it (``seed``,
``rig.randomise``, ``initial_position``; ``make_plant``'s rules). The rigs of a chunk of
jobs are rows of one :class:`BatchPlant`, stepped by one compiled call per sample; their
controllers are rows of one :class:`~pneumatic_servo_control.core.rows.ControlRows`, also
one compiled call per sample (the same law and estimator kernels the controller node and
the offline loop call; only the sensors' draws are made per run in Python). A controller
whose estimator has no kernel layout is stepped in Python instead, with the same numbers.
The step order per run is that of :func:`offline.run_closed_loop` (and of the lockstep
graph), and each batch row is
bit-identical to a ``NonlinearPlant``, so a run here gives the same numbers, bit for bit,
as ``run_closed_loop`` or the ROS graph with the same parameters (test_compare.py checks
both).

Each run steps its controller through a :class:`~pneumatic_servo_control.core.loop.ControlLoop`,
the controller node's step order and fault policy: a run whose law fails (non-finite output
from diverged estimates) latches a fault and the valve is held at its centre for the rest of
the run; the run is flagged ``fault`` (with the time it latched) and its figures, over the
one RMSE window of ``core.metrics``, still computed.

Chunks run in this process, in worker processes on this host (``workers``, default: the CPU
count), each on one numba thread, or as tasks on a Dask cluster (``executor``: a LocalCluster
or any scheduler by address, :mod:`cluster`). Every path gives the same numbers, bit for bit.
"""

import concurrent.futures
import contextlib
import dataclasses
import functools
import hashlib
import json
import math
import multiprocessing
import os
import time

import numpy as np

DT = 0.01
DURATION = 20.0
T_WINDOW = (5.0, 20.0)
#: Runs per chunk on Dask and on the in-process path, whatever the worker count: a chunk's
#: rigs are rows of one compiled plant call per step whose fixed cost (about 40 us, against
#: about 1.5 us per row) is shared by the rows, so a run costs less in a larger chunk (CPU
#: per 8-s run measured here: 114 ms alone, 97 in 2, 80 in 4, 58 in 16, 51-54 in 32-64).
#: Chunks are cut to this size, not to a number per worker, so that 1 and 2 workers do the
#: same work per run; a worker lost mid-study costs at most one chunk.
CHUNK_RUNS = 16


@dataclasses.dataclass(frozen=True)
class Job:
    """
    One closed-loop run.

    Attributes:
        values: complete controller parameter set (``controller.type`` selects the law).
        signal: reference signal name ('sine', 's_curve', 'multi_sine' or 'tuning').
        seed: plant seed (sensor noise; with ``randomise`` also the rig's parameters).
        randomise: draw the rig's parameters within their ranges from the seed.
        initial_position: carriage position at t = 0, m (None: the reference's start).
        duration: run length, s (the RMSE window ends at ``min(20 s, duration)``, as the
            evaluator node's ``window_end`` does).
        key: any hashable label the caller uses to find the result.
        plant: further plant node parameters by their ROS names (``rig.moving_mass``,
            ``rig.io_delay_steps``, ``sensor.noise_std``, ...), over ``make_plant``'s defaults.

    """

    values: dict
    signal: str
    seed: int
    randomise: bool = True
    initial_position: float = None
    duration: float = DURATION
    key: object = None
    plant: dict = None


@dataclasses.dataclass
class RunResult:
    """
    Outcome of one :class:`Job` (arrays: one row per control step).

    Figures over the RMSE window: ``rmse_mm``, ``max_error_mm``, ``saturated_fraction``
    (share of steps with the law's output clipped) and ``du_rms`` (rms change of the
    command from one step to the next, V: how busy the valve is).
    """

    key: object
    rmse_mm: float
    max_error_mm: float
    saturated_fraction: float
    fault: str
    du_rms: float = math.nan
    worker: str = ''
    t: np.ndarray = None
    reference: np.ndarray = None
    measured: np.ndarray = None
    u: np.ndarray = None
    s: np.ndarray = None


def tuning_reference():
    """
    Return the tuning signal: a 100 mm, 0.4 Hz sine about mid-stroke (none of the test signals).

    Faster than signals 1 and 3 (peak acceleration 0.63 m/s^2 against 0.41-0.42), with a
    different amplitude and frequency from all three.
    """
    from pneumatic_servo_control.core.references import SineReference
    return SineReference(amplitude=0.10, omega=2.0 * math.pi * 0.4)


def make_signal(name):
    """Return a test signal by name, or the tuning signal for 'tuning'."""
    from pneumatic_servo_control.core.references import make_reference
    return tuning_reference() if name == 'tuning' else make_reference(name)


def plant_values(job):
    """Return the plant node's parameters that build this job's rig (make_plant's schema)."""
    reference = make_signal(job.signal)
    start = reference.evaluate(0.0).position
    values = dict(job.plant or {})
    values.update({'model': 'nonlinear', 'seed': int(job.seed),
                   'rig.randomise': bool(job.randomise),
                   'initial_position': start if job.initial_position is None
                   else float(job.initial_position)})
    return values


def rmse_window(duration):
    """Return the RMSE window of a run of ``duration`` s: [5 s, min(20 s, duration))."""
    return T_WINDOW[0], min(T_WINDOW[1], float(duration))


def run_chunk(jobs, keep_traces=True):
    """Run ``jobs`` in this process on one :class:`BatchPlant`; return RunResults in order."""
    from pneumatic_servo_control.core.loop import ControlLoop, period_ns, RunRecord, sample_time
    from pneumatic_servo_control.core.parameters import build_controller
    from pneumatic_servo_control.core.rows import supported
    from pneumatic_servo_sim.core.batch import BatchPlant
    from pneumatic_servo_sim.core.plant import S_PA, S_PB, S_Y
    from pneumatic_servo_sim.core.valve import COMMAND_CENTRE
    from pneumatic_servo_sim.plant_factory import make_rig_parameters

    jobs = list(jobs)
    if not jobs:
        return []
    plants = [plant_values(j) for j in jobs]
    batch = BatchPlant([make_rig_parameters(p) for p in plants], [p['seed'] for p in plants],
                       positions=[p['initial_position'] for p in plants])
    # One loop per run, each with its own fault latch; the valve centre is the simulated
    # valve's, as in offline.run_closed_loop.
    loops = [ControlLoop(build_controller(j.values), DT, COMMAND_CENTRE) for j in jobs]
    references = {}
    for job in jobs:
        if job.signal not in references:
            references[job.signal] = make_signal(job.signal)
        references[job.signal].check_feasible(job.duration)
    steps = [int(round(j.duration / DT)) for j in jobs]
    k_max = max(steps)
    dt_ns = period_ns(DT)
    times = [sample_time(k, dt_ns) for k in range(k_max)]
    samples = {name: [ref.evaluate(t) for t in times] for name, ref in references.items()}
    rows = [(loop, samples[j.signal], RunRecord(m), loop.uses_pressures, m)
            for loop, j, m in zip(loops, jobs, steps)]
    pressure_sensors = batch.pressure_sensors
    position_sensors = batch.position_sensors
    commands = np.zeros(len(jobs))
    states = batch._states  # read in place: positions and pressures of every row
    if all(supported(loop) for loop in loops):
        records = _run_rows(loops, rows, times, batch, commands)
    else:  # a loop without kernel layouts: every run stepped in Python
        for k, t_k in enumerate(times):
            for i, (loop, row_samples, record, uses_pressures, m) in enumerate(rows):
                if k >= m:
                    commands[i] = 0.0
                    continue
                y = position_sensors[i].measure(states[i, S_Y])
                p = None
                if uses_pressures:
                    pa, pb = pressure_sensors[i]
                    p = (pa.measure(states[i, S_PA]), pb.measure(states[i, S_PB]))
                r = row_samples[k]
                step = loop.step(y, r, p)
                record.add(k, t_k, y, r, step)
                commands[i] = step.command
            batch.step(commands, DT)
        records = [row[2] for row in rows]
    results = []
    for job, record in zip(jobs, records):
        figures = record.figures(rmse_window(job.duration))
        result = RunResult(key=job.key, rmse_mm=1e3 * figures.rmse,
                           max_error_mm=1e3 * figures.max_error,
                           saturated_fraction=figures.saturated_fraction, fault=record.fault,
                           du_rms=figures.du_rms)
        if keep_traces:
            result.t, result.reference = record.t, record.reference
            result.measured, result.u, result.s = record.measured, record.command, record.s
        results.append(result)
    return results


def _run_rows(loops, rows, times, batch, commands):
    """Step every run as a row of one compiled control call per step; return the records."""
    from pneumatic_servo_control.core.rows import ControlRows
    from pneumatic_servo_sim.core.plant import S_PA, S_PB, S_Y

    steps = [row[4] for row in rows]
    control = ControlRows(loops, [row[1] for row in rows], steps)
    n = len(loops)
    ys, pas, pbs = np.zeros(n), np.full(n, math.nan), np.full(n, math.nan)
    states = batch._states
    sensors = list(zip(batch.position_sensors, batch.pressure_sensors, control.uses_pressures,
                       steps))
    for k in range(len(times)):
        for i, (position, (pa, pb), uses_pressures, m) in enumerate(sensors):
            if k < m:  # the same draws, in the same order, as a ControlLoop per run
                ys[i] = position.measure(states[i, S_Y])
                if uses_pressures:
                    pas[i] = pa.measure(states[i, S_PA])
                    pbs[i] = pb.measure(states[i, S_PB])
        control.step(k, ys, pas, pbs, commands)
        batch.step(commands, DT)
    return [control.run_record(i, times) for i in range(n)]


def job_digest(job):
    """
    Hex digest of everything that decides a job's outcome (not its ``key``).

    Equal digests mean equal runs, bit for bit: the sweep resumes by it and the Dask tasks
    are keyed by it.
    """
    fields = {'values': job.values, 'signal': job.signal, 'seed': int(job.seed),
              'randomise': bool(job.randomise), 'duration': float(job.duration),
              'initial_position': None if job.initial_position is None
              else float(job.initial_position), 'plant': job.plant or {}}
    text = json.dumps(fields, sort_keys=True, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunk_count(runs, workers=1, chunks=None):
    """
    Return how many chunks ``runs`` jobs are cut into for ``workers`` workers.

    ``chunks`` if given, else chunks of at most :data:`CHUNK_RUNS` runs, and at least one
    chunk per worker (a small study on many workers: smaller chunks, each worker busy).
    """
    if chunks:
        return max(1, min(runs, int(chunks)))
    return max(1, min(runs, max(int(workers), -(-runs // CHUNK_RUNS))))


def _numba():
    """Return numba, its threading layer chosen first (the plant's module picks workqueue)."""
    import numba

    import pneumatic_servo_sim.core.batch  # noqa: F401 (sets numba's threading layer)
    return numba


@contextlib.contextmanager
def numba_threads(count):
    """Run the block with ``count`` numba threads in this thread; restore the count after."""
    numba = _numba()
    before = numba.get_num_threads()
    numba.set_num_threads(min(count, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _worker_init():
    _numba().set_num_threads(1)


def _run_chunk_tagged(jobs, keep_traces):
    results = run_chunk(jobs, keep_traces)
    worker = f'pid {os.getpid()}'
    for result in results:
        result.worker = worker
    return results


def run_jobs(jobs, workers=None, chunks=None, keep_traces=True, progress=None, executor=None,
             on_results=None):
    """
    Run every job; return the RunResults in the order of ``jobs``.

    Args:
        jobs: sequence of :class:`Job`.
        workers: worker processes of the local paths (default: CPU count; 1 = in this
            process) and of a LocalCluster started here for ``executor='local'``.
        chunks: how many chunks to split the jobs into (default on Dask and in this
            process: :func:`chunk_count`, chunks of :data:`CHUNK_RUNS` runs; on the process
            pool: 3 per worker).
        keep_traces: keep the time series of each run (for plots).
        progress: callable(done_runs, total_runs, seconds) called as chunks finish.
        executor: None (a process pool on this host, or this process for ``workers=1``),
            ``'in-process'``, a ``distributed.Client``, ``'local'`` (a LocalCluster for this
            call) or the address of a Dask scheduler (:mod:`cluster`).
        on_results: callable([(index in jobs, RunResult), ...]) called as chunks finish.

    """
    jobs = list(jobs)
    if executor is None or executor == 'in-process':
        workers = 1 if executor else (workers or os.cpu_count() or 1)
        return _run_local(jobs, workers, chunks, keep_traces, progress, on_results)
    from pneumatic_servo_bringup import cluster
    if isinstance(executor, str):
        with cluster.connect(None if executor == 'local' else executor, workers) as client:
            return run_jobs(jobs, chunks=chunks, keep_traces=keep_traces, progress=progress,
                            executor=client, on_results=on_results)
    parts, index = _split(jobs, chunk_count(len(jobs), cluster.worker_count(executor), chunks))
    results = [None] * len(jobs)
    start = time.perf_counter()
    done = [0]

    def on_chunk(i, chunk_results):
        _place(results, index[i], chunk_results, on_results)
        done[0] += len(chunk_results)
        if progress:
            progress(done[0], len(jobs), time.perf_counter() - start)

    digests = [[repr(bool(keep_traces))] + [job_digest(j) for j in part] for part in parts]
    task = functools.partial(run_chunk_on_worker, keep_traces=keep_traces)
    cluster.run_chunks(executor, task, parts, digests, on_chunk)
    return results


def run_chunk_on_worker(jobs, keep_traces):
    """Dask task: run one chunk on this worker with one numba thread; tag each result."""
    from pneumatic_servo_bringup.cluster import worker_address
    _numba().set_num_threads(1)
    results = run_chunk(jobs, keep_traces)
    worker = worker_address()
    for result in results:
        result.worker = worker
    return results


def warm_up_jobs(duration=0.05):
    """One short run per law (every controller type, the default preset): loads every kernel."""
    from pneumatic_servo_control.schema.controller import CONTROLLER_TYPES, preset_values
    return [Job(values={**preset_values('default'), 'controller.type': kind}, signal='sine',
                seed=0, duration=duration) for kind in CONTROLLER_TYPES]


def _warm(duration):
    _numba().set_num_threads(1)
    run_chunk(warm_up_jobs(duration), False)
    return os.getpid()


def warm_up_workers(client, duration=0.05):
    """
    Import the project and load every law's and the plant's kernels on every Dask worker.

    Returns the workers' pids. A new worker pays this once (seconds: imports, and numba
    loading or compiling each kernel in its own process) with its first task; benches call
    it first so that they time the runs, not the start-up.
    """
    return client.run(_warm, duration)


def _split(jobs, count):
    """Chunks of every count-th job (neighbours in a study differ, so chunks cost alike)."""
    parts = [jobs[i::count] for i in range(count)]
    index = [list(range(i, len(jobs), count)) for i in range(count)]
    return parts, index


def _place(results, idx, chunk_results, on_results):
    if len(chunk_results) != len(idx):
        raise RuntimeError(f'a chunk of {len(idx)} jobs returned {len(chunk_results)} results')
    for j, r in zip(idx, chunk_results):
        if results[j] is not None:
            raise RuntimeError(f'job {j} came back twice')
        results[j] = r
    if on_results:
        on_results(list(zip(idx, chunk_results)))


def _run_local(jobs, workers, chunks, keep_traces, progress, on_results):
    """
    Run on the in-process path (``workers=1``) or a process pool on this host.

    The in-process path runs as one Dask worker does: chunks of :func:`chunk_count`, one
    numba thread (the plant's row loop on more threads waits for them at every step, which
    costs more than it saves on a chunk's few rows, and far more on a loaded host).
    """
    if workers == 1:
        parts, index = _split(jobs, chunk_count(len(jobs), 1, chunks))
    else:
        parts, index = _split(jobs, max(1, min(len(jobs), chunks or 3 * workers)))
    results = [None] * len(jobs)
    start = time.perf_counter()
    done = 0
    if workers == 1:
        with numba_threads(1):
            for part, idx in zip(parts, index):
                _place(results, idx, _run_chunk_tagged(part, keep_traces), on_results)
                done += len(part)
                if progress:
                    progress(done, len(jobs), time.perf_counter() - start)
        return results
    context = multiprocessing.get_context('fork' if 'fork' in
                                          multiprocessing.get_all_start_methods() else 'spawn')
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                                initializer=_worker_init) as pool:
        futures = {pool.submit(_run_chunk_tagged, part, keep_traces): idx
                   for part, idx in zip(parts, index)}
        for future in concurrent.futures.as_completed(futures):
            chunk_results = future.result()
            _place(results, futures[future], chunk_results, on_results)
            done += len(chunk_results)
            if progress:
                progress(done, len(jobs), time.perf_counter() - start)
    return results
