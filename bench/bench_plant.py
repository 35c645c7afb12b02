"""Speed of the nonlinear plant core: one JSON line per figure on stdout.

Figures (medians of several runs, after one warm-up run that loads or compiles the numba
kernels):

- ``plant_rtf_single``: one ``NonlinearPlant`` alone, simulated seconds per wall second,
  for 20 s of closed loop (2000 samples of 10 ms: ``measure()``, a P controller, ``step``).
- ``plant_batch90_wall_s``: 90 ``BatchPlant`` rows, each a randomly drawn rig with its own
  reference and its own command from a P controller on its measured position, for 2000
  samples of 10 ms (20 s each), wall seconds.

Run: ``python bench/bench_plant.py`` from the repository root (the package source root is
put on ``sys.path`` when the package is not installed).
"""

import importlib.util
import json
import math
import os
import statistics
import sys
import time

if importlib.util.find_spec('pneumatic_servo_sim') is None or \
        importlib.util.find_spec('pneumatic_servo_sim').origin is None:
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(
        __file__))), 'pneumatic_servo_sim'))

import numpy as np  # noqa: E402

from pneumatic_servo_sim.core.batch import BatchPlant  # noqa: E402
from pneumatic_servo_sim.core.plant import NonlinearPlant  # noqa: E402
from pneumatic_servo_sim.core.rig_parameters import sample_parameters  # noqa: E402

DT = 0.01
STEPS = 2000
GAIN = 8.0  # V/m; stabilising for the whole parameter range (crossover ~9 rad/s)


def _reference(k, amplitude=0.15, phase=0.0):
    return 0.225 + amplitude * math.sin(0.5 * math.pi * k * DT + phase)


def run_single():
    """Return wall seconds for 2000 closed-loop samples of one plant."""
    plant = NonlinearPlant(seed=1)
    start = time.perf_counter()
    for k in range(STEPS):
        y = plant.measure()
        u = min(max(GAIN * (_reference(k) - y), -5.0), 5.0)
        plant.step(u, DT)
    return time.perf_counter() - start


def make_batch(n=90, seed=2024):
    """Return a batch of n random rigs plus their reference amplitudes and phases."""
    rng = np.random.default_rng(seed)
    params = [sample_parameters(rng) for _ in range(n)]
    amplitudes = rng.uniform(0.05, 0.15, n)
    phases = rng.uniform(0.0, 2.0 * math.pi, n)
    return BatchPlant(params, seeds=range(n)), amplitudes, phases


def run_batch(group, amplitudes, phases):
    """Return wall seconds for 2000 closed-loop samples of every row of ``group``."""
    group.reset(0.225)
    start = time.perf_counter()
    for k in range(STEPS):
        y = group.measure()
        r = 0.225 + amplitudes * np.sin(0.5 * math.pi * k * DT + phases)
        group.step(np.clip(GAIN * (r - y), -5.0, 5.0), DT)
    return time.perf_counter() - start


def main(repeats=5):
    """Print the figures as JSON lines."""
    run_single()  # warm-up: numba cache load or compile
    single = statistics.median(run_single() for _ in range(repeats))
    print(json.dumps({'name': 'plant_rtf_single', 'value': round(STEPS * DT / single, 1),
                      'unit': 'x real time', 'target': '>= 300'}))
    group, amplitudes, phases = make_batch()
    run_batch(group, amplitudes, phases)
    batch = statistics.median(run_batch(group, amplitudes, phases)
                              for _ in range(max(3, repeats // 2)))
    print(json.dumps({'name': 'plant_batch90_wall_s', 'value': round(batch, 3),
                      'unit': 's', 'target': '<= 5'}))


if __name__ == '__main__':
    main()
