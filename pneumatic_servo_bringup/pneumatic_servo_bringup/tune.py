"""
Tune every method the same way: one bounded search with one budget, then save presets.

    python -m pneumatic_servo_bringup.tune [--write] [--variant smooth]     (or: make tune)

Procedure (the same for ABSMC and the five baselines):

- **Tuning task:** the tuning signal of :func:`batch.tuning_reference` (a 100 mm, 0.4 Hz
  sine; none of the three test signals), 20 s runs, RMSE over [5, 20) s, on two rigs that
  the study never uses: the nominal rig (seed 900) and one randomised rig (seed 901).
  Position-only feedback through the default estimator (model Kalman filter) and the
  default adaptation options, for every method.
- **Cost:** the mean RMSE over the two runs, in mm; a parameter set the controller's
  validation refuses, a run whose law fails (diverged estimates), or a run whose command
  is saturated more than :data:`MAX_SATURATED` (5 %) of the window costs
  :data:`PENALTY_MM` + its RMSE, so that the search cannot trade a bang-bang command a real
  valve would not survive for a few tenths of a millimetre.
- **Variants:** ``rmse`` (preset ``tuned``) as above; ``smooth`` (preset
  ``tuned_smooth``) also penalises a run whose command changes by more than 0.5 V rms from
  one step to the next (:data:`MAX_DU_RMS`), the busyness of ABSMC's hand-tuned default.
- **Search space:** 3-4 of each method's gains (:data:`SEARCH_SPACES`), each within a
  bounded range, on a log scale; the others stay at the printed values.
- **Budget:** :data:`BUDGET` = 128 evaluations per method (256 runs): the method's given
  values (the printed ones; ABSMC's hand-tuned default), 63 scrambled Sobol points over the
  box, then 32 points drawn around the best so far with a spread of 10 % of each range (in
  the unit box), then 32 with 3 %. Seeds are fixed, so the search is repeatable.
- **Ranges:** every designed rate (ABSMC's c1 = c2, the backstepping c's, the surface
  bandwidths) is searched up to 100 1/s = 1/period, the limit the baselines' validation
  enforces; the other ranges span several decades around the printed values or the values
  that make the adaptation rates sensible in SI.

``--write`` saves the best set of each method into the variant's preset file,
``schema/presets/tuned.yaml`` or ``tuned_smooth.yaml`` of ``pneumatic_servo_control`` (the
``tuned`` presets; the baselines' gains in the others), keeping the methods it did not tune,
and the report into ``results/tune/``. How the budget and the limits were chosen is in
``docs/presets.md``.
"""

import argparse
import datetime
import json
import math
import pathlib
import sys
import time

import numpy as np
from pneumatic_servo_bringup.batch import Job, run_jobs
from pneumatic_servo_control.schema import presets as preset_files

PENALTY_MM = 1000.0
MAX_SATURATED = 0.05
#: Variants: the limit on the rms step change of the command (V) a run may have.
#: 'rmse' has none; 'smooth' holds every method to the busyness of ABSMC's hand-tuned
#: default (0.3-0.64 V in the study), which the 'rmse' sets exceed 2-6 times.
MAX_DU_RMS = {'rmse': math.inf, 'smooth': 0.5}
#: Variants: the preset file each writes and the preset's one-line description.
VARIANT_PRESETS = {
    'rmse': ('tuned', 'every method tuned by the common procedure'),
    'smooth': ('tuned_smooth', 'every method tuned by the common procedure, the command '
               'busyness limited'),
}
#: Where --write puts the preset files (the source tree; `make build` installs them).
PRESETS_SOURCE_DIR = 'pneumatic_servo_control/pneumatic_servo_control/schema/presets'
#: [16]'s model for the search: the nominal model every method uses (as in the presets).
NOMINAL_BONE16_MODEL = {'bone16.n2': 30.0, 'bone16.n1': 1217.0, 'bone16.n0': 0.0,
                        'bone16.m0': 1458.0}
BUDGET = 128
TUNING_SEEDS = ((900, False), (901, True))
ROUNDS = ((63, None), (32, 0.10), (32, 0.03))

#: Per method: [(parameter names set together, low, high)], all on a log scale.
SEARCH_SPACES = {
    'absmc': [(('gains.c1', 'gains.c2'), 10.0, 100.0), (('gains.c3',), 0.003, 0.3),
              (('gains.c4',), 0.001, 0.3), (('gains.beta2',), 1e-4, 100.0)],
    'ren11': [(('ren11.c1', 'ren11.c2', 'ren11.c3'), 5.0, 100.0),
              (('ren11.gamma',), 1e-4, 1e6), (('ren11.lambda',), 1e-16, 1e-2)],
    'ren12': [(('ren12.c1', 'ren12.c2', 'ren12.c3'), 5.0, 100.0),
              (('ren12.beta0', 'ren12.beta1', 'ren12.beta2'), 1e-4, 1e6),
              (('ren12.lambda',), 1e-2, 1e7)],
    'nguyen14': [(('nguyen14.omega',), 5.0, 100.0), (('nguyen14.ks2',), 0.1, 2.0),
                 (('nguyen14.delta',), 0.01, 10.0)],
    'bone16': [(('bone16.lambda',), 5.0, 100.0), (('bone16.ks1',), 1.0, 1e5),
               (('bone16.phi',), 1e-3, 100.0)],
    'boubakir21': [(('boubakir21.k0',), 2.0, 100.0), (('boubakir21.k',), 0.1, 1000.0),
                   (('boubakir21.eta0',), 1e-6, 1e8)],
}


def _decode(space, point):
    """Unit-cube point -> {parameter: value} (log scale)."""
    out = {}
    for (names, low, high), x in zip(space, point):
        value = float(math.exp(math.log(low) + float(x) * (math.log(high) - math.log(low))))
        for name in names:
            out[name] = value
    return out


def _encode(space, values):
    point = []
    for names, low, high in space:
        v = min(max(values[names[0]], low), high)
        point.append((math.log(v) - math.log(low)) / (math.log(high) - math.log(low)))
    return np.array(point)


def _base_values(kind):
    """
    Start of the search: ABSMC's hand-tuned default, the baselines' printed values.

    Never the result of an earlier tuning, so that the procedure does not depend on it.
    """
    from pneumatic_servo_control.schema.controller import PAPER_VALUES, preset_values
    values = preset_values('default')
    values.update(PAPER_VALUES)
    values.update(NOMINAL_BONE16_MODEL)
    values['controller.type'] = kind
    return values


def _evaluate(candidates, workers, progress_label, max_du_rms=math.inf):
    """candidates: [(kind, values)] -> costs (mm) and per-run RMSEs."""
    from pneumatic_servo_control.core.parameters import validate_controller_parameters
    jobs, owners = [], []
    costs = [None] * len(candidates)
    details = [None] * len(candidates)
    for i, (kind, values) in enumerate(candidates):
        problems = validate_controller_parameters(values)
        if problems:
            costs[i] = PENALTY_MM
            details[i] = {'refused': problems[0]}
            continue
        for seed, randomise in TUNING_SEEDS:
            jobs.append(Job(values=values, signal='tuning', seed=seed, randomise=randomise,
                            key=(i, seed)))
            owners.append(i)

    from pneumatic_servo_bringup.progress import job_callback, Progress
    with Progress(len(jobs), desc=f'  {progress_label}', unit='run') as bar:
        results = run_jobs(jobs, workers=workers, keep_traces=False,
                           progress=job_callback(bar))
    per = {}
    for owner, result in zip(owners, results):
        per.setdefault(owner, []).append(result)
    for i, runs in per.items():
        rmses = []
        for r in runs:
            value = r.rmse_mm
            if r.fault or not math.isfinite(value):
                value = PENALTY_MM
            elif r.saturated_fraction > MAX_SATURATED or not r.du_rms <= max_du_rms:
                value = PENALTY_MM + value
            rmses.append(value)
        costs[i] = float(np.mean(rmses))
        details[i] = {'rmse_mm': [r.rmse_mm for r in runs],
                      'faults': [r.fault for r in runs if r.fault]}
    return costs, details


def tune(methods=None, workers=None, variant='rmse'):
    """Run the procedure for ``methods``; return the report (dict)."""
    from scipy.stats import qmc
    methods = list(methods or SEARCH_SPACES)
    report = {'procedure': {
        'signal': 'tuning sine, 100 mm, 0.4 Hz, 20 s, RMSE over [5, 20) s',
        'rigs': [f'seed {s}' + (' randomised' if r else ' nominal') for s, r in TUNING_SEEDS],
        'budget': BUDGET, 'rounds': 'start + 63 Sobol + 32 (10 %) + 32 (3 %)',
        'penalty_mm': PENALTY_MM, 'max_saturated_fraction': MAX_SATURATED,
        'variant': variant,
        'max_du_rms_v': MAX_DU_RMS[variant] if math.isfinite(MAX_DU_RMS[variant]) else None},
        'methods': {}}
    state = {}
    for kind in methods:
        base = _base_values(kind)
        state[kind] = {'base': base, 'tried': [], 'best': None}
    start = time.perf_counter()
    # Round 0: the given values; then the rounds, every method together (one batch each).
    for round_index, (count, spread) in enumerate(((1, 'given'),) + ROUNDS):
        candidates = []
        for m_index, kind in enumerate(methods):
            space = SEARCH_SPACES[kind]
            base = state[kind]['base']
            if spread == 'given':
                points = [_encode(space, base)]
            elif spread is None:
                sobol = qmc.Sobol(d=len(space), scramble=True, seed=1000 + m_index)
                points = list(sobol.random(64)[:count])
            else:
                rng = np.random.default_rng([2000 + m_index, round_index])
                centre = state[kind]['best'][2]
                points = [np.clip(centre + spread * rng.standard_normal(len(space)), 0.0, 1.0)
                          for _ in range(count)]
            for point in points:
                values = dict(base)
                if spread != 'given':
                    values.update(_decode(space, point))
                candidates.append((kind, values, point))
        costs, details = _evaluate([(k, v) for k, v, _ in candidates], workers,
                                   f'round {round_index} ({len(candidates)} sets)',
                                   MAX_DU_RMS[variant])
        for (kind, values, point), cost, detail in zip(candidates, costs, details):
            state[kind]['tried'].append((cost, values, point, detail))
            best = state[kind]['best']
            if best is None or cost < best[0]:
                state[kind]['best'] = (cost, values, point, detail)
    for kind in methods:
        tried = state[kind]['tried']
        assert len(tried) == BUDGET, (kind, len(tried))
        cost, values, _, detail = state[kind]['best']
        names = [n for names, _, _ in SEARCH_SPACES[kind] for n in names]
        report['methods'][kind] = {
            'given_cost_mm': tried[0][0], 'best_cost_mm': cost, 'best_runs': detail,
            'evaluations': len(tried),
            'refused_or_failed': sum(1 for t in tried if t[0] >= PENALTY_MM),
            'values': {n: values[n] for n in names}}
    report['wall_s'] = time.perf_counter() - start
    report['date'] = datetime.date.today().isoformat()
    return report


def write_presets(report, directory):
    """
    Write the report's variant preset file into ``directory``; return its path.

    The methods the report did not tune keep their values and costs from the file already
    there.
    """
    variant = report['procedure']['variant']
    name, description = VARIANT_PRESETS[variant]
    path = pathlib.Path(directory).expanduser().resolve() / f'{name}.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    previous = preset_files.read(name, directory) if path.exists() else {}
    values = dict(previous.get('values', {}))
    costs = dict(previous.get('cost_mm', {}))
    for kind, e in report['methods'].items():
        values[kind] = e['values']
        costs[kind] = {'given': round(e['given_cost_mm'], 4),
                       'tuned': round(e['best_cost_mm'], 4)}
    preset_files.write_tuned(path, {
        'description': description, 'variant': variant, 'procedure': report['procedure'],
        'date': report['date'], 'cost_mm': costs, 'values': values})
    return path


def source_presets_dir(start=None):
    """Return the source tree's preset folder at or above ``start`` (cwd), or None."""
    here = pathlib.Path(start or pathlib.Path.cwd()).resolve()
    for folder in (here, *here.parents):
        candidate = folder / PRESETS_SOURCE_DIR
        if candidate.is_dir():
            return candidate
    return None


def main(argv=None):
    """Command line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--methods', nargs='+', choices=sorted(SEARCH_SPACES), default=None,
                        help='methods to tune (default: all six)')
    parser.add_argument('--workers', type=int, default=None,
                        help='worker processes (default: one per CPU)')
    parser.add_argument('--variant', choices=sorted(MAX_DU_RMS), default='rmse',
                        help="'rmse' (preset tuned) or 'smooth' (preset tuned_smooth: rms "
                        'step change of the command <= 0.5 V)')
    parser.add_argument('--write', action='store_true',
                        help="save the tuned sets into the variant's preset file")
    parser.add_argument('--presets-dir', default=None,
                        help='where --write puts the preset file (created if missing; '
                        f'default: {PRESETS_SOURCE_DIR} of the source tree this is run in)')
    parser.add_argument('--out', default='results/tune',
                        help='folder of report.json, per variant (created; default: '
                        'results/tune)')
    args = parser.parse_args(argv)
    presets_dir = args.presets_dir
    if args.write and presets_dir is None:
        presets_dir = source_presets_dir()
        if presets_dir is None:
            parser.error(f'--write: no {PRESETS_SOURCE_DIR} in {pathlib.Path.cwd()} or above; '
                         'run it in the source tree or give --presets-dir')
    print(f'tuning {", ".join(args.methods or SEARCH_SPACES)}: budget {BUDGET} evaluations '
          f'x {len(TUNING_SEEDS)} runs per method')
    try:
        report = tune(args.methods, args.workers, args.variant)
    except KeyboardInterrupt:
        print('tune: interrupted; no report or preset written', file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:
        from pneumatic_servo_bringup.dependencies import describe
        print(f'tune: {describe(exc)}', file=sys.stderr)
        return 1
    out = pathlib.Path(args.out) / args.variant
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'report.json', 'w') as f:
        json.dump(report, f, indent=2, default=str)
    print(f"\n{'method':<12} {'given (mm)':>11} {'tuned (mm)':>11} {'refused/failed':>15}")
    for kind, e in report['methods'].items():
        print(f"{kind:<12} {e['given_cost_mm']:11.3f} {e['best_cost_mm']:11.3f} "
              f"{e['refused_or_failed']:>15}")
        print('             ' + ', '.join(f'{k} = {v:.4g}' for k, v in e['values'].items()))
    print(f"wall {report['wall_s']:.1f} s; report {out / 'report.json'}")
    if args.write:
        path = write_presets(report, presets_dir)
        print(f'presets written to {path} (make build installs them)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
