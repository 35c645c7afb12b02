"""
The paper's comparison (Tables 1-3): six methods x three signals x five trials.

    python -m pneumatic_servo_bringup.compare [--preset tuned]      (or: make compare)

The paper's protocol: each method runs five times on one rig, the NOMINAL rig simulator
(``rig.randomise = false``), without DDS, on the same core objects the nodes use
(:mod:`batch`), 20 s per run, RMSE (eq. 31) of measured - reference over [5, 20) s, in mm.
Trials differ as the paper's repeated experiments do, in noise and initial conditions:
trial i uses plant seed ``TRIAL_SEED + i`` (sensor noise) and an initial position up to
5 mm from the reference's start. Every method meets the same five trials (a paired
comparison). Randomised rigs are the robustness study's (:mod:`robustness`).

``--preset`` picks the gains: ``tuned`` (default: every method from the one tuning
procedure of :mod:`tune`, each with its own estimator), ``paper`` (the printed values, as
SI numbers) or ``default`` (ABSMC hand-tuned; baselines tuned). ``--io-delay-steps`` adds
whole samples of I/O delay to the rig. Every cell is also rerun with the adaptation frozen
(:mod:`adaptation_check`), and a row whose adaptation is inert says so. Writes
``tables.md``, ``tables.csv``, ``runs.json`` and PNG plots to ``docs/results/`` (``--out``)
and prints the tables.

One cell can also run through the ROS graph (:func:`graph_parameters`); the test suite
checks that both give the same RMSE.
"""

import argparse
import csv
import json
import math
import pathlib
import sys
import time

import numpy as np

from pneumatic_servo_bringup import adaptation_check
from pneumatic_servo_bringup.batch import (Job, make_signal, plant_values, rmse_window,
                                           run_jobs, T_WINDOW)
from pneumatic_servo_control.schema import tree

METHODS = ('ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21', 'absmc')
LABELS = {'ren11': 'Ref.[11]', 'ren12': 'Ref.[12]', 'nguyen14': 'Ref.[14]',
          'bone16': 'Ref.[16]', 'boubakir21': 'Ref.[21]', 'absmc': 'Proposed'}
SIGNALS = ('sine', 's_curve', 'multi_sine')
SIGNAL_TITLES = {'sine': 'reference signal 1 (sine)', 's_curve': 'reference signal 2 '
                 '(s-curve, rise and return)', 'multi_sine': 'reference signal 3 (multi-sine)'}
TRIALS = 5
TRIAL_SEED = 2016
INITIAL_OFFSET_M = 0.005
#: Where make compare writes the tables (kept in the repository).
OUT_DIR = 'docs/results'


def trial_conditions(trial):
    """(seed, initial position offset in m) of trial ``trial`` (1-based)."""
    seed = TRIAL_SEED + int(trial)
    offset = float(np.random.default_rng([seed, 2]).uniform(-INITIAL_OFFSET_M,
                                                            INITIAL_OFFSET_M))
    return seed, offset


def method_values(method, preset='tuned'):
    """Complete controller parameter set of ``method`` under ``preset`` (its own estimator)."""
    from pneumatic_servo_control.schema.controller import preset_values
    return preset_values(preset, method)


def cell_job(method, signal, trial, preset='tuned', duration=20.0, io_delay_steps=0,
             freeze_adaptation=False):
    """Return the :class:`Job` of one cell of the study (nominal rig, the paper's protocol)."""
    seed, offset = trial_conditions(trial)
    start = make_signal(signal).evaluate(0.0).position
    values = method_values(method, preset)
    if freeze_adaptation:
        values = adaptation_check.frozen(values)
    plant = {'rig.io_delay_steps': int(io_delay_steps)} if io_delay_steps else None
    return Job(values=values, signal=signal, seed=seed, randomise=False,
               initial_position=start + offset, duration=duration,
               key=(method, signal, int(trial)) + (('frozen',) if freeze_adaptation else ()),
               plant=plant)


def graph_parameters(method, signal, trial, preset='tuned', duration=20.0):
    """Node-keyed parameters that run the same cell through the ROS graph (lockstep)."""
    from pneumatic_servo_bringup import config as run_config
    job = cell_job(method, signal, trial, preset, duration)
    plant = plant_values(job)
    own = {k: v for k, v in job.values.items() if k.startswith('estimator.')}
    overrides = {
        'absmc_controller': {'ros__parameters': tree.nest({'controller.type': method, **own})},
        'plant_simulator': {'ros__parameters': {
            'model': 'nonlinear', 'rig': {'randomise': False},
            'initial_position': plant['initial_position'],
            'sensor': {'pressures': method == 'nguyen14'}}},
    }
    return run_config.experiment_parameters(signal, preset=preset, seed=plant['seed'],
                                            duration=duration, overrides=overrides)


def run_study(methods=METHODS, signals=SIGNALS, trials=TRIALS, preset='tuned', workers=None,
              keep_traces=True, progress=None, executor=None, io_delay_steps=0,
              check_adaptation=False):
    """
    Run the study; return {(method, signal, trial): RunResult}.

    With ``check_adaptation`` every cell is also run with the adaptation frozen, under the
    key ``(method, signal, trial, 'frozen')``. ``executor`` as for
    :func:`batch.run_jobs`: None (default) is the process pool on this host, which starts
    in milliseconds; a Dask client, ``'local'`` or a scheduler address give the same
    results, bit for bit.
    """
    jobs = [cell_job(m, s, t, preset, io_delay_steps=io_delay_steps, freeze_adaptation=f)
            for f in ((False, True) if check_adaptation else (False,))
            for s in signals for m in methods for t in range(1, trials + 1)]
    results = run_jobs(jobs, workers=workers, keep_traces=keep_traces,
                       progress=progress, executor=executor)
    return {job.key: result for job, result in zip(jobs, results)}


def adaptation_rows(results, methods=METHODS, signals=SIGNALS, trials=TRIALS, preset='tuned',
                    io_delay_steps=0, workers=None, duration=20.0):
    """Return the :class:`adaptation_check.Inertness` of every method and signal."""
    cells = [(m, s, t) for s in signals for m in methods for t in range(1, trials + 1)
             if m in adaptation_check.ADAPTIVE]
    jobs = [cell_job(m, s, t, preset, duration, io_delay_steps) for m, s, t in cells]
    shares = dict(zip(cells, adaptation_check.command_shares(jobs, rmse_window(duration),
                                                             workers)))
    trial_range = range(1, trials + 1)
    return [adaptation_check.assess(
        m, s, [results[(m, s, t)] for t in trial_range],
        [results[(m, s, t, 'frozen')] for t in trial_range],
        [shares.get((m, s, t), math.nan) for t in trial_range])
        for s in signals for m in methods]


def estimator_of(values):
    """Short description of a parameter set's estimator (type and its own settings)."""
    kind = values['estimator.type']
    parts = [kind]
    for key in ESTIMATOR_SETTINGS.get(kind, ()):
        value = values.get(f'estimator.{key}')
        if isinstance(value, bool):
            parts.append(f'{key} {str(value).lower()}')
        elif value is not None:
            parts.append(f'{key} {value:.3g}')
    return ', '.join(parts)


#: The settings of each estimator type that the tables name.
ESTIMATOR_SETTINGS = {'model_kf': ('jerk_noise',), 'kinematic_kf': ('jerk_noise',),
                      'hgo': ('hgo_epsilon',),
                      'model_kf_disturbance': ('jerk_noise', 'disturbance_noise'),
                      'eso': ('eso_bandwidth', 'eso_model_assisted')}


def _fmt(value):
    return 'nan' if not math.isfinite(value) else f'{value:.4f}'


def tables(results, methods=METHODS, signals=SIGNALS, trials=TRIALS, inert=None):
    """
    Rows of the three tables: {signal: [(method, [rmse per trial], avg, flags)]}.

    ``inert``: the :func:`adaptation_rows` (a row whose adaptation is inert is flagged).
    """
    verdicts = {(r.method, r.signal): r.label for r in inert or ()}
    out = {}
    for signal in signals:
        rows = []
        for method in methods:
            runs = [results[(method, signal, t)] for t in range(1, trials + 1)]
            values = [r.rmse_mm for r in runs]
            flags = []
            if any(r.fault for r in runs):
                flags.append('fault')
            if any(r.saturated_fraction > 0.05 for r in runs):
                flags.append('saturated')
            if any(not r.du_rms <= 0.5 for r in runs):
                flags.append('busy valve')
            if verdicts.get((method, signal)) == 'adaptation inert':
                flags.append('adaptation inert')
            rows.append((method, values, float(np.mean(values)), flags))
        out[signal] = rows
    return out


def ranking(rows):
    """Methods sorted by average RMSE (NaN last)."""
    return sorted(rows, key=lambda row: (not math.isfinite(row[2]), row[2]))


def markdown(table_rows, preset, trials=TRIALS, estimators=None, io_delay_steps=0):
    """
    Tables 1-3 as markdown, in the paper's layout, and the estimator each method used.

    ``estimators``: {method: description} (:func:`estimator_of`).
    """
    estimators = estimators or {}
    lines = []
    for number, (signal, rows) in enumerate(table_rows.items(), start=1):
        lines.append(f'Table {number}. RMSE (mm) of six methods tracking '
                     f'{SIGNAL_TITLES.get(signal, signal)}; preset `{preset}`, nominal rig, '
                     f'io_delay_steps {io_delay_steps}')
        lines.append('')
        tests = [f'Test {t}' for t in range(1, trials + 1)]
        header = ['Method'] + tests + ['Avg.', 'Estimator']
        lines.append('| ' + ' | '.join(header) + ' |')
        lines.append('|' + '---|' * len(header))
        for method, values, avg, flags in rows:
            label = LABELS.get(method, method) + (f" ({', '.join(flags)})" if flags else '')
            lines.append('| ' + ' | '.join([label] + [_fmt(v) for v in values]
                                           + [_fmt(avg), estimators.get(method, '')]) + ' |')
        order = ranking(rows)
        names = [row[0] for row in order]
        lines.append('')
        verdict = ''
        if 'absmc' in names:
            place = names.index('absmc') + 1
            verdict = ' ABSMC ranks ' + ('first.' if place == 1 else f'number {place}.')
        lines.append('Ranking by Avg.: ' + ' < '.join(
            f'{LABELS.get(m, m)} {_fmt(a)}' for m, _, a, _ in order) + '.' + verdict)
        lines.append('')
    return '\n'.join(lines)


def write_csv(table_rows, path, preset, trials=TRIALS):
    """Tables 1-3 as CSV (one row per table row, the paper's columns)."""
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['table', 'signal', 'preset', 'method', 'label']
                        + [f'test_{t}_mm' for t in range(1, trials + 1)] + ['avg_mm', 'flags'])
        for number, (signal, rows) in enumerate(table_rows.items(), start=1):
            for method, values, avg, flags in rows:
                writer.writerow([number, signal, preset, method, LABELS.get(method, method)]
                                + [repr(float(v)) for v in values] + [repr(avg),
                                                                      ';'.join(flags)])


def write_runs(path, results, preset, wall, io_delay_steps, estimators, inert=None):
    """runs.json: the protocol and one entry per run (frozen reruns marked)."""
    runs = []
    for key, r in results.items():
        runs.append({'method': key[0], 'signal': key[1], 'trial': key[2],
                     'adaptation': 'frozen' if len(key) > 3 else 'on',
                     'seed': trial_conditions(key[2])[0], 'randomise': False,
                     'io_delay_steps': int(io_delay_steps),
                     'estimator': estimators.get(key[0], ''),
                     'rmse_mm': r.rmse_mm, 'max_error_mm': r.max_error_mm,
                     'du_rms_v': r.du_rms, 'saturated_fraction': r.saturated_fraction,
                     'fault': r.fault})
    with open(path, 'w') as f:
        json.dump({'protocol': 'paper: nominal rig, five repeats (noise seed, start offset)',
                   'preset': preset, 'wall_s': wall, 'trial_seed': TRIAL_SEED,
                   'io_delay_steps': int(io_delay_steps), 'estimators': estimators,
                   'adaptation_check': [vars(r) for r in inert or ()], 'runs': runs},
                  f, indent=1)


def plot(results, out_dir, methods=METHODS, signals=SIGNALS, trials=TRIALS):
    """PNG per signal (tracking, error and valve command of trial 1 per method) and a summary."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from pneumatic_servo_control.core.metrics import window_mask
    paths = []
    for signal in signals:
        fig, axes = plt.subplots(3, 1, figsize=(11, 9))
        first = results[(methods[0], signal, 1)]
        axes[0].plot(first.t, 1e3 * first.reference, 'k', lw=2.0, label='reference')
        for method in methods:
            r = results[(method, signal, 1)]
            label = f'{LABELS.get(method, method)} ({_fmt(r.rmse_mm)} mm)'
            axes[0].plot(r.t, 1e3 * r.measured, lw=0.9, label=label)
            axes[1].plot(r.t, 1e3 * (r.measured - r.reference), lw=0.8,
                         label=LABELS.get(method, method))
            zoom = (r.t >= 10.0) & (r.t < 12.0)
            axes[2].plot(r.t[zoom], 5.0 + r.u[zoom], lw=0.8, drawstyle='steps-post',
                         label=LABELS.get(method, method))
        axes[0].set_ylabel('position (mm)')
        axes[0].legend(fontsize=8, ncol=2)
        axes[1].set_ylabel('error (mm)')
        errors = [1e3 * (results[(m, signal, 1)].measured - results[(m, signal, 1)].reference)
                  for m in methods]
        window = window_mask(first.t, *T_WINDOW)
        bound = max(float(np.nanmax(np.abs(e[window]))) for e in errors)
        if math.isfinite(bound) and bound > 0:
            axes[1].set_ylim(-1.1 * min(bound, 20.0), 1.1 * min(bound, 20.0))
        axes[1].axvspan(0.0, T_WINDOW[0], color='0.9')
        axes[2].set_ylabel('valve command (V)\n10-12 s')
        axes[2].set_xlabel('t (s)')
        fig.suptitle(f'{SIGNAL_TITLES.get(signal, signal)}: trial 1 (grey: outside the RMSE '
                     'window)')
        fig.tight_layout()
        path = pathlib.Path(out_dir) / f'{signal}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        avgs = [np.mean([results[(method, s, t)].rmse_mm for t in range(1, trials + 1)])
                for s in signals]
        ax.bar(np.arange(len(signals)) + j * width, avgs, width, label=LABELS.get(method, method))
    ax.set_xticks(np.arange(len(signals)) + 0.4 - width / 2)
    ax.set_xticklabels(signals)
    ax.set_ylabel('average RMSE (mm)')
    ax.set_yscale('log')
    ax.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    path = pathlib.Path(out_dir) / 'summary.png'
    fig.savefig(path, dpi=90)
    plt.close(fig)
    paths.append(path)
    return paths


def main(argv=None):
    """Command line entry point (``make compare``)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--preset', default='tuned',
                        choices=('tuned', 'tuned_smooth', 'paper', 'default'),
                        help='gain preset of every method (docs/presets.md; default: tuned)')
    parser.add_argument('--trials', type=int, default=TRIALS,
                        help=f'repeats per method and signal on the nominal rig (default: '
                        f'{TRIALS})')
    parser.add_argument('--io-delay-steps', type=int, default=0, choices=(0, 1, 2),
                        help='whole samples of I/O delay on the rig (default: 0)')
    parser.add_argument('--no-adaptation-check', dest='adaptation_check',
                        action='store_false',
                        help='skip the reruns with the adaptation frozen (no inert labels)')
    parser.add_argument('--methods', nargs='+', choices=METHODS, default=list(METHODS),
                        help='controllers to compare (default: all six)')
    parser.add_argument('--signals', nargs='+', choices=SIGNALS, default=list(SIGNALS),
                        help='reference signals, one table each (default: all three)')
    parser.add_argument('--workers', type=int, default=None,
                        help='worker processes (default: one per CPU)')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help="run on Dask: a scheduler's address, or 'local' for a "
                        'LocalCluster (default: a process pool here)')
    parser.add_argument('--out', default=OUT_DIR,
                        help='folder of the tables, runs.json and plots (created; default: '
                        f'{OUT_DIR})')
    parser.add_argument('--no-plots', dest='plots', action='store_false',
                        help='no plots (and no traces kept: faster)')
    parser.add_argument('--no-progress', dest='progress', action='store_false',
                        help='no progress on stderr')
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error(f'--trials {args.trials}: must be at least 1')
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(args.methods) * len(args.signals) * args.trials * (
        2 if args.adaptation_check else 1)
    print(f'comparison: {len(args.methods)} methods x {len(args.signals)} signals x '
          f'{args.trials} trials' + (' x (adapted, frozen)' if args.adaptation_check else '')
          + f' = {total} runs of 20 s on the nominal nonlinear rig, preset {args.preset!r}, '
          f'io_delay_steps {args.io_delay_steps}')

    from pneumatic_servo_bringup.progress import job_callback, Progress
    start = time.perf_counter()
    try:
        with Progress(total, desc='comparison', unit='run', enabled=args.progress) as bar:
            results = run_study(args.methods, args.signals, args.trials, args.preset,
                                args.workers, keep_traces=args.plots,
                                progress=job_callback(bar), executor=args.scheduler,
                                io_delay_steps=args.io_delay_steps,
                                check_adaptation=args.adaptation_check)
    except KeyboardInterrupt:
        print(f'compare: interrupted after {bar.n} of {total} runs; no tables written',
              file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:
        from pneumatic_servo_bringup.dependencies import describe
        print(f'compare: {describe(exc)}', file=sys.stderr)
        return 1
    wall = time.perf_counter() - start
    print(f'  {total} runs in {wall:.1f} s wall')
    inert = None
    if args.adaptation_check:
        print("adaptation check: the adapted terms' share of the command, per adaptive cell")
        inert = adaptation_rows(results, args.methods, args.signals, args.trials, args.preset,
                                args.io_delay_steps, args.workers)
    rows = tables(results, args.methods, args.signals, args.trials, inert)
    estimators = {m: estimator_of(method_values(m, args.preset)) for m in args.methods}
    text = markdown(rows, args.preset, args.trials, estimators, args.io_delay_steps)
    if inert:
        text += '\n' + adaptation_check.markdown(inert) + '\n'
    (out / 'tables.md').write_text(text + '\n')
    write_csv(rows, out / 'tables.csv', args.preset, args.trials)
    write_runs(out / 'runs.json', results, args.preset, wall, args.io_delay_steps, estimators,
               inert)
    print()
    print(text)
    if args.plots:
        try:
            for path in plot(results, out, args.methods, args.signals, args.trials):
                print(f'plot: {path}')
        except ModuleNotFoundError as exc:  # the tables are written; only the plots need it
            from pneumatic_servo_bringup.dependencies import describe
            print(f'compare: no plots: {describe(exc)}', file=sys.stderr)
    print(f"tables: {out / 'tables.md'}, {out / 'tables.csv'}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
