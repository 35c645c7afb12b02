"""
A sweep's outputs: results.csv, results.parquet, summary.md and box plots of RMSE.

Floats are written exactly (``repr`` in the CSV, float64 in Parquet), so a row read back
equals the run's figures bit for bit.
"""

import csv
import math
import pathlib
import re

import numpy as np

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
FIGURE_COLUMNS = ('rmse_mm', 'max_error_mm', 'saturated_fraction', 'du_rms_v', 'fault',
                  'worker')


def columns(spec):
    """Column order of the results: the SPEC's keys, the job hash, then the figures."""
    return list(spec.factors) + ['job_hash'] + list(FIGURE_COLUMNS)


def write_csv(spec, table, path):
    """One row per run; floats as ``repr`` (exact)."""
    write_rows(columns(spec), table, path)


def write_rows(names, table, path):
    """Write the ``names`` columns of each row (dicts) as CSV; floats as ``repr`` (exact)."""
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for row in table:
            writer.writerow([repr(row[k]) if isinstance(row[k], float) else row[k]
                             for k in names])


def write_parquet(spec, table, path):
    """Write the same table as Parquet (pyarrow), one typed column per key and figure."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    names = columns(spec)
    data = {k: [row[k] for row in table] for k in names}
    pq.write_table(pa.table(data), path)


def _stats(values):
    finite = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if finite.size == 0:
        return [math.nan] * len(QUANTILES)
    return list(np.quantile(finite, QUANTILES))


def _fmt(v):
    return 'nan' if not math.isfinite(v) else f'{v:.4g}'


def factor_table(table, factor):
    """Rows (controller, level, n, faults, RMSE quantiles, median max error and du_rms)."""
    groups = {}
    for row in table:
        key = (row['controller'], row[factor]) if factor != 'controller' else \
            (row['controller'], row['controller'])
        groups.setdefault(key, []).append(row)
    out = []
    for (controller, level), rows in groups.items():
        rmse = _stats([r['rmse_mm'] for r in rows])
        max_error = _stats([r['max_error_mm'] for r in rows])[2]
        du = _stats([r['du_rms_v'] for r in rows])[2]
        faults = sum(1 for r in rows if r['fault'])
        out.append((controller, level, len(rows), faults, rmse, max_error, du))
    return out


def summary_markdown(spec, table, new=None, wall=None):
    """Medians and quantiles of the figures per controller and per varied factor."""
    workers = sorted({row['worker'] for row in table if row['worker']})
    lines = [f'# Sweep `{spec.name}`', '',
             f'{len(table)} runs' + (f' ({new} of them run now, in {wall:.1f} s)' if new else '')
             + f', on {len(workers)} worker(s); faults: '
             f"{sum(1 for r in table if r['fault'])}.", '', 'Factors:', '']
    for key, levels in spec.factors.items():
        shown = ', '.join(map(str, levels[:12])) + (', ...' if len(levels) > 12 else '')
        lines.append(f'- `{key}` ({len(levels)}): {shown}')
    quantiles = ' | '.join(f'RMSE q{int(100 * q):02d}' for q in QUANTILES)
    factors = ['controller'] + [k for k in spec.varied() if k not in ('controller', 'seed')]
    for factor in factors:
        title = f'## RMSE (mm) by `{factor}`'
        lines += ['', title + (' and controller' if factor != 'controller' else ''), '']
        head = ['controller'] + ([factor] if factor != 'controller' else [])
        lines.append('| ' + ' | '.join(head) + ' | runs | faults | ' + quantiles
                     + ' | median max error (mm) | median du_rms (V) |')
        lines.append('|' + '---|' * (len(head) + 4 + len(QUANTILES)))
        for controller, level, n, faults, rmse, max_error, du in factor_table(table, factor):
            cells = [controller] + ([str(level)] if factor != 'controller' else [])
            cells += [str(n), str(faults)] + [_fmt(v) for v in rmse]
            cells += [_fmt(max_error), _fmt(du)]
            lines.append('| ' + ' | '.join(cells) + ' |')
    lines += ['', 'Quantiles over the runs of each group with a finite RMSE (a run whose '
              'law faulted keeps its figures up to the fault; see `fault`).', '']
    return '\n'.join(lines)


def _safe(name):
    return re.sub(r'[^A-Za-z0-9_-]+', '_', name)


def box_plots(spec, table, out):
    """PNG per factor: box plot of RMSE per controller (and level); return the paths."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = pathlib.Path(out)
    controllers = spec.factors['controller']
    paths = []
    for factor in ['controller'] + [k for k in spec.varied() if k not in ('controller',
                                                                          'seed')]:
        levels = [None] if factor == 'controller' else spec.factors[factor]
        fig, ax = plt.subplots(figsize=(max(6.0, 0.6 * len(controllers) * len(levels) + 2),
                                        4.5))
        data, positions, labels = [], [], []
        for i, level in enumerate(levels):
            for j, controller in enumerate(controllers):
                values = [r['rmse_mm'] for r in table if r['controller'] == controller
                          and (level is None or r[factor] == level)
                          and math.isfinite(r['rmse_mm'])]
                data.append(values or [math.nan])
                positions.append(i * (len(controllers) + 1) + j)
                labels.append(controller if level is None else f'{controller}\n{level}')
        ax.boxplot(data, positions=positions, widths=0.7)
        ax.set_xticks(positions)
        ax.set_xticklabels(labels, fontsize=7, rotation=90 if len(labels) > 12 else 0)
        ax.set_ylabel('RMSE (mm)')
        finite = [v for d in data for v in d if math.isfinite(v) and v > 0]
        if finite and max(finite) > 20 * min(finite):
            ax.set_yscale('log')
        ax.set_title(f'{spec.name}: RMSE per controller' + (
            f' and {factor}' if factor != 'controller' else '') + f' ({len(table)} runs)')
        fig.tight_layout()
        path = out / f'rmse_by_{_safe(factor)}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def write_all(spec, table, out, new=None, wall=None):
    """Write results.csv, results.parquet, summary.md and the box plots into ``out``."""
    out = pathlib.Path(out)
    write_csv(spec, table, out / 'results.csv')
    write_parquet(spec, table, out / 'results.parquet')
    (out / 'summary.md').write_text(summary_markdown(spec, table, new, wall))
    return box_plots(spec, table, out)
