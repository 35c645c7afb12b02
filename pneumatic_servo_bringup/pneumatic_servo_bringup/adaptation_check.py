"""
Is a tuned law's adaptation doing anything? The same runs again with the adaptation frozen.

Each cell of the comparison is run a second time with ``adaptation.enabled = false`` (the
estimates stay at their initial values: ABSMC's tau_hat, b_hat from the nominal model,
[11]/[12]'s parameter estimates, [21]'s PID gains) on the same rig, noise and start. Two
measures per method and signal, over the RMSE window, averaged over the trials:

- ``rmse_change``: (RMSE frozen - RMSE adapted) / RMSE adapted;
- ``command_share``: the adapted terms' share of the command, measured inside the adapted
  run: at every step the law is evaluated twice on the same estimated state, reference and
  gains, once with its current estimates and once with the initial ones (what it starts
  from and what the frozen run keeps); share = rms(u - u_initial) / rms(u), both clipped to
  the limits, over the window. (The difference between the two runs' commands is no measure:
  a busy high-gain command differs from step to step for any tiny change of the trajectory.)

The adaptation of a row is **inert** when both stay below :data:`INERT_RMSE` and
:data:`INERT_SHARE`: freezing it changes neither the result nor the command measurably.
Laws with no adapted terms ([14], [16]) are labelled ``fixed law`` instead.
"""

import dataclasses
import math

import numpy as np

#: Laws whose output holds adapted estimates (core.baselines.ESTIMATE_MEANINGS).
ADAPTIVE = ('absmc', 'ren11', 'ren12', 'boubakir21')
#: Thresholds of "contributes nothing measurable": 2 % of the RMSE, 2 % of the command.
INERT_RMSE = 0.02
INERT_SHARE = 0.02


def frozen(values):
    """Return the same parameter set with the adaptation frozen at the initial estimates."""
    out = dict(values)
    out['adaptation.enabled'] = False
    return out


@dataclasses.dataclass
class Inertness:
    """One method on one signal: the measures above and the verdict."""

    method: str
    signal: str
    rmse_adapted_mm: float
    rmse_frozen_mm: float
    rmse_change: float
    command_share: float
    label: str  # 'adaptation inert', 'adaptation active' or 'fixed law'


def command_share(job, window):
    """
    Return the adapted terms' share of the command in the run of ``job`` (a :class:`batch.Job`).

    Runs it through :func:`offline.run_closed_loop` (the batch runner's numbers, bit for
    bit) with the law's step wrapped: before each step the law's compiled step also runs on a
    copy of its state holding the initial estimates (the copy is discarded). Returns
    rms(u - u_initial) / rms(u) over ``window``; NaN for a law that holds no estimates.
    """
    from pneumatic_servo_bringup.batch import make_signal, plant_values
    from pneumatic_servo_bringup.offline import run_closed_loop
    from pneumatic_servo_control.core.parameters import build_controller
    from pneumatic_servo_sim.plant_factory import make_plant
    from pneumatic_servo_control.core import kernels
    controller = build_controller(job.values)
    law = controller.law
    original = law.step
    pairs = []
    theta0, rho0 = law._initial()
    probe_out = np.zeros(kernels.N_OUT)

    def step(x, ref, dt, pressures=None):
        # The law's own compiled step on a copy of its state with the initial estimates:
        # the command it would give now had it never adapted (the copy is thrown away).
        _, packed = law._current_packed()
        state = law.kernel_state.copy()
        state[kernels.S_THETA:kernels.S_THETA + 3] = theta0
        state[kernels.S_RHO] = rho0
        pa, pb = (float(pressures[0]), float(pressures[1])) if pressures else (math.nan,
                                                                               math.nan)
        kernels.law_step(packed, packed, False, state, float(x[0]), float(x[1]), float(x[2]),
                         float(ref.position), float(ref.velocity), float(ref.acceleration),
                         float(ref.jerk), pa, pb, float(dt), probe_out)
        out = original(x, ref, dt, pressures)
        pairs.append((float(ref.t), out.u, float(probe_out[kernels.O_U])))
        return out

    law.step = step
    run_closed_loop(controller, make_plant(plant_values(job)), make_signal(job.signal),
                    job.duration, initial_position=job.initial_position)
    data = np.array([p for p in pairs if window[0] <= p[0] < window[1]])
    if data.size == 0:
        return math.nan
    u, u0 = data[:, 1], data[:, 2]
    norm = float(np.sqrt(np.mean(u ** 2)))
    if not (norm > 0.0 and np.all(np.isfinite(u0))):
        return math.nan
    return float(np.sqrt(np.mean((u - u0) ** 2))) / norm


def command_shares(jobs, window, workers=None):
    """:func:`command_share` of each job, in a process pool (fork) of ``workers``."""
    import concurrent.futures
    import functools
    import multiprocessing
    import os
    workers = workers or os.cpu_count() or 1
    task = functools.partial(command_share, window=window)
    if workers == 1 or len(jobs) < 2:
        return [task(j) for j in jobs]
    context = multiprocessing.get_context('fork')
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
        return list(pool.map(task, jobs))


def assess(method, signal, adapted_runs, frozen_runs, shares):
    """Return the :class:`Inertness` of one row: its paired runs and the adapted shares."""
    a = float(np.mean([r.rmse_mm for r in adapted_runs]))
    f = float(np.mean([r.rmse_mm for r in frozen_runs]))
    change = float(np.mean([(fr.rmse_mm - ar.rmse_mm) / ar.rmse_mm
                            for ar, fr in zip(adapted_runs, frozen_runs)]))
    share = float(np.mean(shares)) if method in ADAPTIVE else 0.0
    if method not in ADAPTIVE:
        label = 'fixed law'
    elif abs(change) < INERT_RMSE and share < INERT_SHARE:
        label = 'adaptation inert'
    else:
        label = 'adaptation active'
    return Inertness(method, signal, a, f, change, share, label)


def markdown(rows):
    """Return the check as a markdown table (one row per method and signal)."""
    lines = ['Adaptation check: each cell rerun with adaptation.enabled = false (same rig, '
             'noise and start). Inert = RMSE change below '
             f'{100 * INERT_RMSE:g} % and adapted share of the command below '
             f'{100 * INERT_SHARE:g} %.', '',
             '| Method | Signal | RMSE adapted (mm) | RMSE frozen (mm) | change | '
             'share of command | verdict |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r.method} | {r.signal} | {r.rmse_adapted_mm:.4f} | '
                     f'{r.rmse_frozen_mm:.4f} | {100 * r.rmse_change:+.2f} % | '
                     f'{100 * r.command_share:.2f} % | {r.label} |')
    return '\n'.join(lines)
