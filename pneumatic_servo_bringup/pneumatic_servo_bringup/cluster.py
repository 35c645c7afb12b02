"""
Studies on Dask distributed: a LocalCluster on this machine, or any cluster by address.

:func:`connect` gives a ``distributed.Client``: by default on a new ``LocalCluster`` of one
single-threaded worker process per core (the batch runner's numba kernels then use one
thread each, and the workers share no interpreter), or on an existing scheduler given by
its address (``tcp://host:8786``), whose workers must have this project installed.

:func:`run_chunks` submits chunks of :class:`batch.Job` as tasks, each keyed by the digest
of its jobs (:func:`batch.job_digest`) and of the submission: a task is a pure function of
its jobs, so when a worker dies the scheduler runs its unfinished tasks again on another
worker, and every job comes back exactly once (each chunk's results are placed by job
index, once, when its task completes). Each result names the worker that ran it
(``RunResult.worker``).
"""

import contextlib
import hashlib
import logging
import os
import uuid


#: Worker settings for runs. A worker's run thread shares the interpreter with the worker's
#: event loop, and every time the loop wakes it takes the GIL from the run; on a loaded host
#: the run then also waits for the OS to schedule it again. So the loop wakes less: no
#: statistical profiler (it samples every thread's stack every 10 ms; studies need no
#: profile), the loop's blocked-check tick every 1 s instead of 20 ms, the memory monitor
#: (spilling, pausing) every 1 s instead of 100 ms (a chunk's memory is a few MB), the
#: dashboard's system monitor every 5 s instead of 0.5 s. Measured here on one worker at a
#: load average of 9-12, 16 runs per task: wall 3.9 s a task with these, as in a plain
#: process (3.9 s), 5.1 s with only the profiler off (medians of 6); the same CPU time per task.
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.admin.system-monitor.gil.enabled': False,
                 'distributed.admin.tick.interval': '1s',
                 'distributed.worker.memory.monitor-interval': '1s',
                 'distributed.admin.system-monitor.interval': '5s'}


#: One thread for every numerical library in a worker: a worker is one single-threaded
#: process per core, so a pool of threads per library (numba's, OpenMP's, a BLAS's) would
#: only compete with the other workers for the cores. Dask's nanny sets the OMP/MKL/OpenBLAS
#: ones by default (``distributed.nanny.pre-spawn-environ``); numba's is not among them,
#: and without it each worker starts a numba pool of one thread per core (its parallel
#: launch costs about 8 us more per plant step than a pool of one, measured here).
WORKER_THREADS = {'NUMBA_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
                  'OPENBLAS_NUM_THREADS': '1'}


def worker_environment():
    """Environment of a worker (``dask worker``): :data:`WORKER_CONFIG`, :data:`WORKER_THREADS`."""
    environment = {'DASK_' + key.upper().replace('.', '__').replace('-', '_'): str(value)
                   for key, value in WORKER_CONFIG.items()}
    environment.update(WORKER_THREADS)
    return environment


def local_cluster(workers=None, **options):
    """Return a ``distributed.LocalCluster`` of ``workers`` single-threaded processes."""
    import dask
    from distributed import LocalCluster
    options.setdefault('silence_logs', logging.ERROR)
    options.setdefault('env', worker_environment())
    # The scheduler's HTTP server on a free port: None does not turn it off (dask/distributed
    # issue 8136), and the default 8787 is taken by any other cluster on the host.
    options.setdefault('dashboard_address', ':0')
    with dask.config.set(WORKER_CONFIG):
        return LocalCluster(n_workers=int(workers or os.cpu_count() or 1),
                            threads_per_worker=1, processes=True, host='127.0.0.1', **options)


@contextlib.contextmanager
def connect(scheduler=None, workers=None):
    """
    Yield a ``distributed.Client``; close what was opened here on exit.

    Args:
        scheduler: address of a running scheduler (``tcp://host:port``); None starts a
            :func:`local_cluster` for the duration of the block.
        workers: worker processes of the local cluster (default: one per core).

    """
    from distributed import Client
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    with local_cluster(workers) as cluster, Client(cluster) as client:
        yield client


def worker_count(client):
    """Return the number of workers the scheduler knows now (at least 1)."""
    return max(1, len(client.scheduler_info(n_workers=-1).get('workers', {})))


def chunk_key(index, digests, token):
    """Task key of chunk ``index`` of one submission ``token``, from its jobs' digests."""
    digest = hashlib.sha256(''.join(digests).encode()).hexdigest()[:16]
    return f'run_chunk-{digest}-{token}-{index}'


def worker_address():
    """Address of the Dask worker running the calling task."""
    from distributed import get_worker
    return get_worker().address


def run_chunks(client, task, parts, digests, on_chunk):
    """
    Run ``task(part)`` for each chunk of ``parts`` as one task on ``client``'s cluster.

    ``digests[i]`` lists the digests of the jobs of ``parts[i]`` (the task's key).
    ``on_chunk(i, results)`` is called in this thread once per chunk, as it completes, with
    the chunk's index in ``parts``. A task that raises cancels the rest and the error is
    raised here.
    """
    from distributed import as_completed
    token = uuid.uuid4().hex[:8]
    futures = {}
    for i, part in enumerate(parts):
        future = client.submit(task, part, key=chunk_key(i, digests[i], token))
        futures[future] = i
    try:
        for future in as_completed(list(futures)):
            on_chunk(futures[future], future.result())
    except BaseException:
        client.cancel([f for f in futures if not f.done()])
        raise
