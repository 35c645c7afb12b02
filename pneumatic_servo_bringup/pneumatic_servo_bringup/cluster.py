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


#: Worker settings for runs: Dask's statistical profiler samples every thread's stack every
#: 10 ms from another thread, and on a loaded host each sample can leave the run's thread
#: waiting for the GIL while the sampler waits for a core; studies need no profile.
WORKER_CONFIG = {'distributed.worker.profile.enabled': False,
                 'distributed.admin.system-monitor.gil.enabled': False}


def worker_environment():
    """Environment variables that give a worker :data:`WORKER_CONFIG` (``dask worker``)."""
    return {'DASK_' + key.upper().replace('.', '__').replace('-', '_'): str(value)
            for key, value in WORKER_CONFIG.items()}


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
