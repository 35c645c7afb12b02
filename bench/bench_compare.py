"""Wall time of the full comparison study (6 methods x 3 signals x 5 trials, 20 s runs).

One JSON line per figure:
- compare_wall_s: median over 3 repetitions of ``compare.run_study`` (90 closed-loop runs
  on the nonlinear rig, both cores, time series kept as ``make compare`` keeps them for its
  plots), after one warm-up repetition that loads the numba kernels; target <= 3 s;
- compare_runs_per_s: 90 / compare_wall_s.

Run: ``python bench/bench_compare.py`` (``make bench`` runs every bench).
"""

import json
import statistics
import time

from pneumatic_servo_bringup import compare

REPEATS = 3


def main():
    compare.run_study(methods=('absmc',), signals=('sine',), trials=1)  # warm-up
    walls = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        results = compare.run_study()
        walls.append(time.perf_counter() - start)
        assert len(results) == 90
    wall = statistics.median(walls)
    print(json.dumps({'name': 'compare_wall_s', 'value': round(wall, 2), 'unit': 's',
                      'target': 3.0, 'runs': [round(w, 2) for w in walls]}), flush=True)
    print(json.dumps({'name': 'compare_runs_per_s', 'value': round(90 / wall, 1),
                      'unit': 'runs/s', 'target': None}), flush=True)


if __name__ == '__main__':
    main()
