"""Speed of one closed-loop batch row (plant + estimator + law) against the plant alone.

One JSON line per figure, the two measured alternately in one run (medians):

- ``closed_loop_rtf_batch_row``: one chunk of the batch runner (``batch.run_chunk``, as
  ``make compare`` runs it: time series kept) of 18 runs, the six methods (tuned preset) on
  the three signals, 20 s each, the comparison's first trial (``compare.cell_job``); simulated seconds of one row per wall
  second, i.e. 18 x 20 s / the chunk's wall time;
- ``plant_rtf_single_same_run``: ``bench_plant.run_single`` (one NonlinearPlant, a P
  controller in Python) interleaved with the above;
- ``closed_loop_row_over_plant``: their ratio (target >= 0.5);
- ``plant_rtf_batch_row_replayed``: the same 18 rigs alone (a ``BatchPlant``, their sensors
  read as the runs read them) driven by the commands the closed loops sent, interleaved
  too: the plant's own cost in this workload (sliding-mode chatter and randomised rigs cost
  the integrator more than plant_rtf_single's P controller on the default rig);
- ``closed_loop_row_over_replayed_plant``: the row against that plant alone;
- ``control_kernels_cold_compile_s`` and ``control_kernels_cached_load_s``: compiling the
  control kernels into an empty numba cache, then loading them from it (fresh processes).

Run: ``python bench/bench_closed_loop.py`` (``make bench`` runs every bench).
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_plant import DT, run_single, STEPS  # noqa: E402
from pneumatic_servo_bringup.batch import plant_values, run_chunk  # noqa: E402
from pneumatic_servo_bringup.compare import cell_job  # noqa: E402

METHODS = ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21')
SIGNALS = ('sine', 's_curve', 'multi_sine')
DURATION = 20.0


def jobs():
    """The 18 runs of one chunk: every method on every signal, one randomised rig each."""
    return [cell_job(m, s, 1, 'tuned', DURATION) for m in METHODS for s in SIGNALS]


def run_row(chunk):
    """Return the row real-time factor of one chunk, and its results."""
    start = time.perf_counter()
    results = run_chunk(chunk, keep_traces=True)
    return len(chunk) * DURATION / (time.perf_counter() - start), results


def replay(chunk, results):
    """Return the row real-time factor of the chunk's rigs alone, on the runs' commands."""
    from pneumatic_servo_sim.core.batch import BatchPlant
    from pneumatic_servo_sim.core.plant import S_PA, S_PB, S_Y
    from pneumatic_servo_sim.plant_factory import make_rig_parameters
    plants = [plant_values(j) for j in chunk]
    batch = BatchPlant([make_rig_parameters(p) for p in plants], [p['seed'] for p in plants],
                       positions=[p['initial_position'] for p in plants])
    commands = np.array([r.u for r in results])
    reads = [(position, pressures if j.values['controller.type'] == 'nguyen14' else None)
             for position, pressures, j in zip(batch.position_sensors, batch.pressure_sensors,
                                                chunk)]
    states = batch._states
    start = time.perf_counter()
    for k in range(commands.shape[1]):
        for i, (position, pressures) in enumerate(reads):
            position.measure(states[i, S_Y])
            if pressures is not None:
                pressures[0].measure(states[i, S_PA])
                pressures[1].measure(states[i, S_PB])
        batch.step(commands[:, k], DT)
    return len(chunk) * DURATION / (time.perf_counter() - start)


COMPILE = 'import pneumatic_servo_control.core.kernels as k, time; t = time.perf_counter(); ' \
          'k.warm_up(); print(time.perf_counter() - t)'


def compile_times():
    """Return (cold compile, cached load) of the control kernels, s, in fresh processes."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        return [float(subprocess.run([sys.executable, '-c', COMPILE], env=env, check=True,
                                     capture_output=True, text=True).stdout)
                for _ in range(2)]


def main(repeats=5):
    """Print the figures as JSON lines."""
    chunk = jobs()
    import numba
    numba.set_num_threads(1)  # as the batch runner's workers run
    run_single()
    run_chunk(chunk[:6], keep_traces=False)  # warm-up: kernels loaded or compiled
    rows, plants, replayed = [], [], []
    for _ in range(repeats):
        plants.append(STEPS * DT / run_single())
        row, results = run_row(chunk)
        rows.append(row)
        replayed.append(replay(chunk, results))
    for name, values, unit, target in (
            ('closed_loop_rtf_batch_row', rows, 'x real time', None),
            ('plant_rtf_single_same_run', plants, 'x real time', None),
            ('closed_loop_row_over_plant', [r / p for r, p in zip(rows, plants)],
             'row / plant', '>= 0.5'),
            ('plant_rtf_batch_row_replayed', replayed, 'x real time', None),
            ('closed_loop_row_over_replayed_plant', [r / p for r, p in zip(rows, replayed)],
             'row / plant', None)):
        print(json.dumps({'name': name, 'value': round(statistics.median(values), 3),
                          'unit': unit, 'target': target,
                          'runs': [round(v, 3) for v in values]}), flush=True)
    cold, cached = compile_times()
    print(json.dumps({'name': 'control_kernels_cold_compile_s', 'value': round(cold, 2),
                      'unit': 's', 'target': None}), flush=True)
    print(json.dumps({'name': 'control_kernels_cached_load_s', 'value': round(cached, 2),
                      'unit': 's', 'target': None}), flush=True)


if __name__ == '__main__':
    main()
