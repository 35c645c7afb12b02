"""
The robustness study: every method on hundreds of randomised rigs, with and without delay.

    python -m pneumatic_servo_bringup.robustness [--rigs N] [--scheduler ADDRESS]
    make robustness

The design is the SPEC ``config/robustness.yaml`` (:mod:`sweep_spec`): the six methods
(preset ``tuned``, each with its own estimator), the three test signals, randomised rigs
from 200 seeds, ``io_delay_steps`` 0 and 1, 20 s runs. It runs on the sweep engine
(:func:`sweep.run_sweep`: Dask, by default a LocalCluster of one worker per core; resumable
from its journal in ``OUT/sweep/``). ``--rigs N`` keeps the first N seeds (a smaller study
with the same rigs, for a scaling measurement).

Outputs in OUT (default ``results/robustness``):

- ``results.csv``: one row per run: controller, signal, seed, io_delay_steps, rmse_mm,
  max_error_mm, du_rms_v, saturated_fraction, fault, and ``flag`` (``fault`` when the law
  faulted, ``saturated`` when the command was clipped more than 5 % of the window: a run
  that diverged never goes unnoticed);
- ``summary.md`` (also written to ``docs/results/robustness.md``): per method, signal and
  delay the median and 90 % quantile of RMSE, median rms command step, the flagged runs,
  and the ranking by median RMSE per signal and delay;
- ``rmse_<signal>.png``: box plots of RMSE per method and delay.
"""

import argparse
import math
import pathlib
import sys
import time

import numpy as np

from pneumatic_servo_bringup import sweep_report

SPEC = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'robustness.yaml'
COLUMNS = ('controller', 'signal', 'seed', 'io_delay_steps', 'rmse_mm', 'max_error_mm',
           'du_rms_v', 'saturated_fraction', 'fault', 'flag')
MAX_SATURATED = 0.05
DOCS_SUMMARY = 'docs/results/robustness.md'


def spec_path():
    """Return the SPEC file: the source tree's, else the installed package's share folder."""
    if SPEC.exists():
        return SPEC
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory('pneumatic_servo_bringup'),
                        'config', 'robustness.yaml')


def load_spec(path=None, rigs=None):
    """Return the checked SPEC; ``rigs`` keeps the first N seeds of its range."""
    import yaml

    from pneumatic_servo_bringup import sweep_spec
    path = pathlib.Path(path or spec_path())
    document = yaml.safe_load(path.read_text())
    if rigs is not None:
        seeds = sweep_spec._levels('seed', document['seed'])
        if not 1 <= rigs <= len(seeds):
            raise sweep_spec.SpecError('seed', f'--rigs {rigs}: the SPEC has {len(seeds)}')
        document['seed'] = {'from': seeds[0], 'to': seeds[rigs - 1]}
    return sweep_spec.parse(document, path.stem)


def flag(row):
    """'fault', 'saturated' or '' for one run."""
    if row['fault']:
        return 'fault'
    if not row['saturated_fraction'] <= MAX_SATURATED or not math.isfinite(row['rmse_mm']):
        return 'saturated'
    return ''


def rows_of(table):
    """Return the study's rows (:data:`COLUMNS`) from the sweep's table."""
    out = []
    for r in table:
        row = {k: r.get(k) for k in COLUMNS if k != 'flag'}
        row['io_delay_steps'] = int(r.get('io_delay_steps', 0))
        row['flag'] = flag(row)
        out.append(row)
    return out


def write_csv(rows, path):
    """results.csv: one row per run, floats exact (repr)."""
    sweep_report.write_rows(COLUMNS, rows, path)


def _q(values, q):
    finite = [v for v in values if math.isfinite(v)]
    return float(np.quantile(finite, q)) if finite else math.nan


def summary(rows):
    """Return [(controller, signal, delay, n, median, q90, median du, flagged)] in order."""
    groups = {}
    for r in rows:
        groups.setdefault((r['controller'], r['signal'], r['io_delay_steps']), []).append(r)
    out = []
    for (controller, signal, delay), runs in groups.items():
        rmse = [r['rmse_mm'] for r in runs]
        out.append((controller, signal, delay, len(runs), _q(rmse, 0.5), _q(rmse, 0.9),
                    _q([r['du_rms_v'] for r in runs], 0.5),
                    sum(1 for r in runs if r['flag'])))
    return out


def _fmt(v):
    return 'nan' if not math.isfinite(v) else f'{v:.3g}'


def markdown(rows, spec, wall=None, estimators=None):
    """Return the summary table and the ranking per signal and delay."""
    from pneumatic_servo_bringup.compare import LABELS
    stats = summary(rows)
    seeds = spec.factors['seed']
    lines = ['# Robustness study', '',
             f'{len(rows)} runs: {len(spec.factors["controller"])} methods x '
             f'{len(spec.factors["signal"])} signals x {len(seeds)} randomised rigs (seeds '
             f'{seeds[0]}-{seeds[-1]}) x io_delay_steps {spec.factors["io_delay_steps"]}, '
             f'preset `{spec.factors["preset"][0]}`, 20 s runs, RMSE over [5, 20) s'
             + (f'; {wall:.0f} s wall for the runs made now' if wall else '') + '.',
             'Flagged: runs whose law faulted or whose command was clipped more than 5 % of '
             'the window.', '']
    if estimators:
        lines += ['Estimators: ' + '; '.join(f'{LABELS.get(m, m)} {e}'
                                             for m, e in estimators.items()) + '.', '']
    lines += ['| Method | Signal | Delay (samples) | Runs | Median RMSE (mm) | '
              'q90 RMSE (mm) | Median rms command step (V) | Flagged |',
              '|---|---|---|---|---|---|---|---|']
    for controller, signal, delay, n, med, q90, du, flagged in stats:
        lines.append(f'| {LABELS.get(controller, controller)} | {signal} | {delay} | {n} | '
                     f'{_fmt(med)} | {_fmt(q90)} | {_fmt(du)} | {flagged} |')
    lines += ['', '## Ranking by median RMSE', '']
    for signal in spec.factors['signal']:
        for delay in spec.factors['io_delay_steps']:
            ranked = sorted((s for s in stats if s[1] == signal and s[2] == delay),
                            key=lambda s: (not math.isfinite(s[4]), s[4]))
            names = [s[0] for s in ranked]
            place = names.index('absmc') + 1 if 'absmc' in names else None
            lines.append(f'- {signal}, delay {delay}: ' + ' < '.join(
                f'{LABELS.get(s[0], s[0])} {_fmt(s[4])}' for s in ranked)
                + (f' (ABSMC {"first" if place == 1 else f"number {place}"})'
                   if place else ''))
    lines.append('')
    return '\n'.join(lines)


def box_plots(rows, spec, out):
    """PNG per signal: RMSE per method, delay 0 and 1 side by side; return the paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from pneumatic_servo_bringup.compare import LABELS
    controllers = spec.factors['controller']
    delays = spec.factors['io_delay_steps']
    paths = []
    for signal in spec.factors['signal']:
        fig, ax = plt.subplots(figsize=(11, 4.5))
        data, positions, labels = [], [], []
        for i, controller in enumerate(controllers):
            for j, delay in enumerate(delays):
                values = [r['rmse_mm'] for r in rows if r['controller'] == controller
                          and r['signal'] == signal and r['io_delay_steps'] == delay
                          and math.isfinite(r['rmse_mm']) and r['rmse_mm'] > 0]
                data.append(values or [math.nan])
                positions.append(i * (len(delays) + 1) + j)
                labels.append(f'{LABELS.get(controller, controller)}\ndelay {delay}')
        ax.boxplot(data, positions=positions, widths=0.7)
        ax.set_xticks(positions)
        ax.set_xticklabels(labels, fontsize=7)
        ax.set_yscale('log')
        ax.set_ylabel('RMSE (mm)')
        ax.set_title(f'{signal}: RMSE on {len(spec.factors["seed"])} randomised rigs')
        fig.tight_layout()
        path = pathlib.Path(out) / f'rmse_{signal}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def run(spec, out, executor='local', workers=None, progress=None, docs=DOCS_SUMMARY):
    """Run (or resume) the study and write its outputs; return (rows, new runs, wall s)."""
    from pneumatic_servo_bringup import sweep
    from pneumatic_servo_bringup.compare import estimator_of, method_values
    out = pathlib.Path(out)
    start = time.perf_counter()
    table, new = sweep.run_sweep(spec, out / 'sweep', executor, workers, progress)
    wall = time.perf_counter() - start
    rows = rows_of(table)
    write_csv(rows, out / 'results.csv')
    estimators = {m: estimator_of(method_values(m, spec.factors['preset'][0]))
                  for m in spec.factors['controller']}
    text = markdown(rows, spec, wall if new else None, estimators)
    (out / 'summary.md').write_text(text)
    if docs:
        pathlib.Path(docs).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(docs).write_text(text)
    try:
        box_plots(rows, spec, out)
    except ModuleNotFoundError as exc:
        from pneumatic_servo_bringup.dependencies import describe
        print(f'robustness: no plots: {describe(exc)}', file=sys.stderr)
    return rows, new, wall


def main(argv=None):
    """Command line entry point (``make robustness``)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--spec', default=None, help='SPEC file (default: config/robustness'
                        '.yaml)')
    parser.add_argument('--rigs', type=int, default=None,
                        help="the SPEC's first N rig seeds only (default: all)")
    parser.add_argument('--out', default='results/robustness', help='output folder')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help='Dask scheduler (default: a LocalCluster here)')
    parser.add_argument('--workers', type=int, default=None,
                        help='LocalCluster worker processes (default: one per core)')
    parser.add_argument('--no-docs', dest='docs', action='store_const', const=None,
                        default=DOCS_SUMMARY, help=f'do not write {DOCS_SUMMARY}')
    args = parser.parse_args(argv)
    from pneumatic_servo_bringup.sweep import ConsoleProgress, OutputError
    from pneumatic_servo_bringup.sweep_spec import SpecError
    try:
        spec = load_spec(args.spec, args.rigs)
    except (SpecError, OSError) as error:
        print(f'robustness: {error}', file=sys.stderr)
        return 2
    print(f'robustness: {len(spec)} runs ({len(spec.factors["seed"])} rigs) into '
          f'{args.out}', flush=True)
    progress = ConsoleProgress()
    try:
        rows, new, wall = run(spec, args.out, args.scheduler or 'local', args.workers,
                              progress, args.docs)
    except OutputError as error:
        print(f'robustness: {error} (a study with another --rigs: give another --out)',
              file=sys.stderr)
        return 2
    finally:
        progress.close()
    print(f'{new} runs in {wall:.1f} s wall ({len(rows) - new} already done)')
    print((pathlib.Path(args.out) / 'summary.md').read_text())
    return 0


if __name__ == '__main__':
    sys.exit(main())
