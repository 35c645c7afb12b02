"""
A factorial study of closed-loop runs on Dask distributed, resumable.

    python -m pneumatic_servo_bringup.sweep SPEC.yaml [--scheduler ADDRESS] [--out DIR]
    sweep SPEC.yaml                    (the installed executable; or: make sweep)

SPEC (:mod:`sweep_spec`) maps each factor to its levels; the sweep runs the cross product on
the batch runner (:mod:`batch`: the nodes' own core objects, bit-identical to the ROS graph
with the same parameters), by default on a ``LocalCluster`` of one single-threaded worker
process per core, or on the Dask scheduler at ``--scheduler``; ``--in-process`` runs here.

Output in DIR (default ``results/sweep/<SPEC name>``):

- ``results.csv`` and ``results.parquet``: one row per run, a column per SPEC key (and
  controller, preset, signal, seed, randomise, duration), the figures over the RMSE window
  (``rmse_mm``, ``max_error_mm``, ``saturated_fraction``, ``du_rms_v``, ``fault``), the
  ``worker`` that ran it and ``job_hash`` (:func:`batch.job_digest`);
- ``summary.md``: medians and quantiles of the figures per factor and controller;
- ``rmse_by_<factor>.png``: box plots of RMSE per controller and level;
- ``runs.jsonl``: the journal, one line per finished run as it finishes.

Re-running the same SPEC into the same DIR runs only the jobs whose hash is not in the
journal (or in ``results.csv``): an interrupted sweep resumes, and a SPEC extended by more
levels runs only the new runs. A DIR holding runs that the SPEC does not contain is
refused, as is a bad SPEC, before any job starts.
"""

import argparse
import csv
import json
import math
import pathlib
import sys
import time

from pneumatic_servo_bringup import sweep_report
from pneumatic_servo_bringup.sweep_spec import load, SpecError

FIGURES = ('rmse_mm', 'max_error_mm', 'saturated_fraction', 'du_rms_v', 'fault', 'worker')
JOURNAL = 'runs.jsonl'


class OutputError(ValueError):
    """The output directory holds runs of another study."""


def _figures(result):
    return {'rmse_mm': float(result.rmse_mm), 'max_error_mm': float(result.max_error_mm),
            'saturated_fraction': float(result.saturated_fraction),
            'du_rms_v': float(result.du_rms), 'fault': result.fault or '',
            'worker': result.worker}


def read_done(out):
    """``{job_hash: figures}`` of the runs already in ``out`` (journal and results.csv)."""
    out = pathlib.Path(out)
    done = {}
    path = out / 'results.csv'
    if path.exists():
        with open(path, newline='') as f:
            for row in csv.DictReader(f):
                try:
                    done[row['job_hash']] = {
                        **{k: float(row[k]) for k in FIGURES[:4]},
                        'fault': row['fault'], 'worker': row['worker']}
                except (KeyError, TypeError, ValueError):
                    continue  # not a complete row of a results file: run it again
    path = out / JOURNAL
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                entry = json.loads(line)
                done.setdefault(entry['job_hash'], {k: entry[k] for k in FIGURES})
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by an interrupted sweep: run it again
    return done


class ConsoleProgress:
    """Runs done, rate and time left: a tqdm bar on a terminal, plain lines when piped."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.last = -math.inf
        self.bar = None

    def __call__(self, done, total, seconds):
        if self.bar is None and self.stream.isatty():
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit='run', file=self.stream, smoothing=0.1)
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            return
        if done < total and seconds - self.last < 2.0:
            return
        self.last = seconds
        rate = done / seconds if seconds > 0 else 0.0
        left = (total - done) / rate if rate > 0 else math.nan
        print(f'  {done}/{total} runs, {seconds:.1f} s, {rate:.2f} runs/s, '
              f'{left:.0f} s left', file=self.stream, flush=True)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def run_sweep(spec, out, executor='local', workers=None, progress=None, chunks=None):
    """
    Run the SPEC's runs not yet in ``out``; write the outputs; return (rows, new_count).

    Args:
        spec: a checked :class:`sweep_spec.Spec`.
        out: output directory (created).
        executor: as for :func:`batch.run_jobs`: ``'local'`` (a LocalCluster), a
            ``distributed.Client``, a scheduler address or ``'in-process'``.
        workers: worker processes of a LocalCluster started here (default: one per core).
        progress: callable(done, total, seconds), or None.
        chunks: number of tasks (default: :func:`batch.run_jobs`'s choice).

    Raises:
        OutputError: ``out`` holds runs that are not in this SPEC.

    """
    from pneumatic_servo_bringup.batch import job_digest, run_jobs
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = list(spec.runs())
    jobs = [spec.job(row, key=i) for i, row in enumerate(rows)]
    hashes = [job_digest(job) for job in jobs]
    done = read_done(out)
    foreign = set(done) - set(hashes)
    if foreign:
        raise OutputError(f'{out} holds {len(foreign)} runs that are not in this SPEC (another '
                          'study?); give another --out or remove them')
    todo = [i for i, h in enumerate(hashes) if h not in done]
    start = time.perf_counter()
    if todo:
        with open(out / JOURNAL, 'a') as journal:
            def record(chunk):
                for j, result in chunk:
                    entry = {'job_hash': hashes[todo[j]], **_figures(result)}
                    journal.write(json.dumps(entry) + '\n')
                journal.flush()
                for j, result in chunk:
                    done.setdefault(hashes[todo[j]], _figures(result))

            run_jobs([jobs[i] for i in todo], workers=workers, chunks=chunks,
                     keep_traces=False, progress=progress, executor=executor,
                     on_results=record)
    wall = time.perf_counter() - start
    table = [{**row, 'job_hash': h, **done[h]} for row, h in zip(rows, hashes)]
    sweep_report.write_all(spec, table, out, new=len(todo), wall=wall)
    return table, len(todo)


def main(argv=None):
    """Command line entry point (``sweep``, ``make sweep``)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('spec', help='SPEC file (YAML)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='Dask scheduler to run on (default: a LocalCluster here)')
    parser.add_argument('--out', metavar='DIR', help='output directory (default: '
                        'results/sweep/<SPEC name>)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default: one per core)')
    parser.add_argument('--in-process', action='store_true',
                        help='run every job in this process (debugging)')
    parser.add_argument('--chunks', type=int, default=None, help='number of tasks')
    args = parser.parse_args(argv)
    try:
        spec = load(args.spec)
    except (SpecError, OSError) as error:
        print(f'sweep: {error}', file=sys.stderr)
        return 2
    out = pathlib.Path(args.out or pathlib.Path('results', 'sweep', spec.name))
    executor = 'in-process' if args.in_process else (args.scheduler or 'local')
    where = {'in-process': 'this process', 'local': 'a LocalCluster'}.get(
        executor, f'the scheduler at {executor}')
    print(f'sweep {spec.name!r}: {len(spec)} runs ('
          + ' x '.join(f'{len(v)} {k}' for k, v in spec.factors.items() if len(v) > 1)
          + f') on {where}, into {out}', flush=True)
    progress = ConsoleProgress()
    try:
        rows, new = run_sweep(spec, out, executor, args.workers, progress, args.chunks)
    except OutputError as error:
        print(f'sweep: {error}', file=sys.stderr)
        return 2
    finally:
        progress.close()
    print(f'{new} runs done, {len(rows) - new} already in {out}; '
          f"summary: {out / 'summary.md'}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
