"""Speed of one closed-loop batch row (plant + estimator + law) against the plant alone.

One JSON line per figure, the two measured alternately in one run (medians):

- ``closed_loop_rtf_batch_row``: one chunk of the batch runner (``batch.run_chunk``, as
  ``make compare`` runs it: time series kept) of 18 runs, the six methods (tuned preset) on
  the three signals, 20 s each, the comparison's first trial (``compare.cell_job``); simulated seconds of one row per wall
  second, i.e. 18 x 20 s / the chunk's wall time;
- ``plant_rtf_single_same_run``: ``bench_plant.run_single`` (one NonlinearPlant, a P
  controller in Python) interleaved with the above;
- ``closed_loop_row_over_plant``: their ratio (target >= 0.5).

Run: ``python bench/bench_closed_loop.py`` (``make bench`` runs every bench).
"""

import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_plant import DT, run_single, STEPS  # noqa: E402
from pneumatic_servo_bringup.batch import run_chunk  # noqa: E402
from pneumatic_servo_bringup.compare import cell_job  # noqa: E402

METHODS = ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21')
SIGNALS = ('sine', 's_curve', 'multi_sine')
DURATION = 20.0


def jobs():
    """The 18 runs of one chunk: every method on every signal, one randomised rig each."""
    return [cell_job(m, s, 1, 'tuned', DURATION) for m in METHODS for s in SIGNALS]


def run_row(chunk):
    """Return the row real-time factor of one chunk."""
    start = time.perf_counter()
    run_chunk(chunk, keep_traces=True)
    return len(chunk) * DURATION / (time.perf_counter() - start)


def main(repeats=5):
    """Print the figures as JSON lines."""
    chunk = jobs()
    run_single()
    run_chunk(chunk[:6], keep_traces=False)  # warm-up: kernels loaded or compiled
    rows, plants = [], []
    for _ in range(repeats):
        plants.append(STEPS * DT / run_single())
        rows.append(run_row(chunk))
    ratios = [r / p for r, p in zip(rows, plants)]
    for name, values, unit, target in (
            ('closed_loop_rtf_batch_row', rows, 'x real time', None),
            ('plant_rtf_single_same_run', plants, 'x real time', None),
            ('closed_loop_row_over_plant', ratios, 'row / plant', '>= 0.5')):
        print(json.dumps({'name': name, 'value': round(statistics.median(values), 3),
                          'unit': unit, 'target': target,
                          'runs': [round(v, 3) for v in values]}), flush=True)


if __name__ == '__main__':
    main()
