"""
Tune every method the same way with Optuna: one search space shape, one budget, hard limits.

    python -m pneumatic_servo_bringup.tune [--write] [--budget N]          (or: make tune)

Procedure (the same for ABSMC and the five baselines):

- **Tuning task:** the tuning signal of :func:`batch.tuning_reference` (a 100 mm, 0.4 Hz
  sine; none of the three test signals), 12 s runs (:data:`TUNING_DURATION`), RMSE over
  [5, 12) s, on the rigs of
  :data:`TUNING_RIGS` (the nominal rig with its own noise seed and randomised rigs drawn from
  seeds that neither the comparison nor the robustness study uses; a test checks it), each
  with zero and one sample of I/O delay (:data:`TUNING_DELAYS`, ``rig.io_delay_steps``, on
  top of the plant's default fractional latency ``rig.io_delay``): 6 runs per trial.
- **Cost:** the mean RMSE (mm) over those runs; a failed run (fault) counts
  :data:`PENALTY_MM`.
- **Hard limits, on every run of a trial:** saturation <= :data:`MAX_SATURATED` (5 %) of
  the window and rms step change of the command <= :data:`MAX_DU_RMS` (0.5 V), and no
  fault. They are Optuna constraints (``Trial.set_constraint``: the TPE sampler ranks an
  infeasible trial behind every feasible one, by its total violation) and the result
  is the best *feasible* trial; a method with no feasible trial keeps its given values and
  the report says so. A parameter set the controller's validation refuses is an infeasible
  trial too.
- **Search space** (:mod:`tune_space`): 3-4 of each method's gains (log scale, tied names
  move together) plus its estimator: the type (``model_kf``, ``model_kf_disturbance``,
  ``eso``) and that type's own settings (a Kalman filter's process noises, whose ratio to the
  fixed measurement noise sets its gain; an observer's bandwidth and model assistance).
  Every method gets the same estimator choices.
- **Sampler and budget:** Optuna's TPE, seeded per method (:data:`SAMPLER_SEED` + index),
  :data:`BUDGET` trials per method: the method's given values first (the printed ones;
  ABSMC's hand-tuned default; the default estimator), then :data:`STARTUP_TRIALS` random
  ones, then TPE. Trials are asked in batches of :data:`BATCH` per method, every method's
  batch together, and run through the batch engine (:func:`batch.run_jobs`).
- **Journal:** each method's study is stored in one journal file (Optuna's JournalStorage,
  file backend; ``results/tune/journal.log`` by default): an interrupted ``make tune``
  resumes where it stopped (finished trials are kept, interrupted ones marked failed and
  asked again). A resumed search is not bit-identical to an uninterrupted one (the sampler's
  random state restarts).

``--write`` saves the best feasible set of each method as preset ``tuned`` (gains and its
estimator) and, from the same trials, the best one whose command steps stay within
:data:`SMOOTH_DU_RMS` on every run as ``tuned_smooth`` (the quieter valve; the same trial
as ``tuned`` when none is quieter), into ``schema/presets/`` of ``pneumatic_servo_control``,
and the report into ``results/tune/``. ``docs/presets.md`` says how the budget was chosen.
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
from pneumatic_servo_bringup.tune_space import (base_values, estimator_types, given_params,
                                                SEARCH_SPACES, searched_names, suggest,
                                                values_of)
from pneumatic_servo_control.schema import presets as preset_files

PENALTY_MM = 1000.0
MAX_SATURATED = 0.05
MAX_DU_RMS = 0.5
#: tuned_smooth: the best trial whose command steps stay within this on every run, V rms.
SMOOTH_DU_RMS = 0.3
#: Where --write puts the preset files (the source tree; `make build` installs them).
PRESETS_SOURCE_DIR = 'pneumatic_servo_control/pneumatic_servo_control/schema/presets'
#: (plant seed, randomised): the nominal rig and two randomised rigs, seeds of no study.
TUNING_RIGS = ((900, False), (901, True), (902, True))
TUNING_DELAYS = (0, 1)
#: Run length of the tuning task, s (RMSE over [5 s, this)): 12 s, not the tests' 20 s, so
#: that make tune fits a shared two-core machine (2.8 periods of the tuning sine per run).
TUNING_DURATION = 12.0
BUDGET = 80
BATCH = 8
STARTUP_TRIALS = 8
SAMPLER_SEED = 1000


def tuning_jobs(values, key, duration=TUNING_DURATION):
    """Return the runs of one trial: every tuning rig with every delay."""
    return [Job(values=values, signal='tuning', seed=seed, randomise=randomise,
                duration=duration, key=(key, seed, delay),
                plant={'rig.io_delay_steps': delay} if delay else None)
            for seed, randomise in TUNING_RIGS for delay in TUNING_DELAYS]


def score(runs):
    """
    Cost (mm) and constraints (feasible when every one is <= 0) of a trial's runs.

    Constraints: [max saturation - 5 %, max rms command step - 0.5 V, number of faults].
    """
    rmses, saturation, steps, faults = [], [], [], 0
    for r in runs:
        failed = bool(r.fault) or not math.isfinite(r.rmse_mm)
        faults += failed
        rmses.append(PENALTY_MM if failed else r.rmse_mm)
        saturation.append(r.saturated_fraction if math.isfinite(r.saturated_fraction) else 1.0)
        steps.append(r.du_rms if math.isfinite(r.du_rms) else 10.0)
    constraints = [max(saturation) - MAX_SATURATED, max(steps) - MAX_DU_RMS, float(faults)]
    return float(np.mean(rmses)), constraints


#: The names of :func:`score`'s constraints, as the trials store them.
CONSTRAINTS = ('saturation', 'du_rms', 'faults')


def _constraints(trial):
    stored = trial.constraints
    return [stored.get(name, 1.0) for name in CONSTRAINTS]


def open_study(kind, storage, index, variant='tuned'):
    """Return the method's study in ``storage`` (created or resumed), seeded TPE sampler."""
    import optuna
    sampler = optuna.samplers.TPESampler(seed=SAMPLER_SEED + index,
                                         n_startup_trials=STARTUP_TRIALS)
    return optuna.create_study(study_name=f'{variant}-{kind}', storage=storage,
                               sampler=sampler, direction='minimize', load_if_exists=True)


def journal_storage(path):
    """Optuna's JournalStorage on a file (created with its folder)."""
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(str(path)))


def _finished(study):
    import optuna
    return [t for t in study.get_trials(deepcopy=False)
            if t.state == optuna.trial.TrialState.COMPLETE]


def _fail_interrupted(study):
    """Trials left running by an interrupted tuning are failed (and asked again)."""
    import optuna
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)


def run_batch(asked, workers=None, executor=None, duration=TUNING_DURATION, progress=None):
    """asked: [(kind, trial, values)] -> [(cost, constraints, details)] through run_jobs."""
    from pneumatic_servo_control.core.parameters import validate_controller_parameters
    jobs, owners, out = [], [], [None] * len(asked)
    for i, (_, trial, values) in enumerate(asked):
        problems = validate_controller_parameters(values)
        if problems:
            out[i] = (PENALTY_MM, [1.0, 1.0, 1.0], {'refused': problems[0]})
            continue
        for job in tuning_jobs(values, i, duration):
            jobs.append(job)
            owners.append(i)
    results = run_jobs(jobs, workers=workers, keep_traces=False, progress=progress,
                       executor=executor)
    per = {}
    for owner, result in zip(owners, results):
        per.setdefault(owner, []).append(result)
    for i, runs in per.items():
        cost, constraints = score(runs)
        out[i] = (cost, constraints, {
            'rmse_mm': [r.rmse_mm for r in runs], 'du_rms_v': [r.du_rms for r in runs],
            'saturated_fraction': [r.saturated_fraction for r in runs],
            'faults': [r.fault for r in runs if r.fault]})
    return out


def tune(methods=None, workers=None, budget=BUDGET, batch=BATCH, journal='results/tune/'
         'journal.log', executor=None, duration=TUNING_DURATION, progress=True):
    """Run (or resume) the procedure for ``methods``; return the report (dict)."""
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    methods = list(methods or SEARCH_SPACES)
    storage = journal_storage(journal)
    bases = {kind: base_values(kind) for kind in methods}
    studies = {}
    for index, kind in enumerate(SEARCH_SPACES):
        if kind not in methods:
            continue
        study = open_study(kind, storage, index)
        _fail_interrupted(study)
        if not study.get_trials(deepcopy=False):
            study.enqueue_trial(given_params(kind, bases[kind]))
        studies[kind] = study
    start = time.perf_counter()
    round_index = 0
    while True:
        asked = []
        for kind, study in studies.items():
            left = budget - len(_finished(study))
            for _ in range(max(0, min(batch, left))):
                trial = study.ask()
                asked.append((kind, trial, suggest(trial, kind, bases[kind])))
        if not asked:
            break
        round_index += 1
        done = {k: len(_finished(s)) for k, s in studies.items()}
        label = f'batch {round_index}: {len(asked)} trials (' + ', '.join(
            f'{k} {n}/{budget}' for k, n in done.items()) + ')'
        from pneumatic_servo_bringup.progress import job_callback, Progress
        with Progress(len(asked) * len(TUNING_RIGS) * len(TUNING_DELAYS), desc=label,
                      unit='run', enabled=progress) as bar:
            outcomes = run_batch(asked, workers, executor, duration, job_callback(bar))
        for (kind, trial, _), (cost, constraints, details) in zip(asked, outcomes):
            for name, value in zip(CONSTRAINTS, constraints):
                trial.set_constraint(name, value)
            trial.set_user_attr('details', details)
            studies[kind].tell(trial, cost)
    report = {'procedure': procedure(budget, batch, duration), 'methods': {},
              'wall_s': time.perf_counter() - start,
              'date': datetime.date.today().isoformat(), 'journal': str(journal)}
    for kind, study in studies.items():
        report['methods'][kind] = summarise(kind, _finished(study), bases[kind])
    return report


def procedure(budget, batch, duration):
    """Return the procedure's description, as the report and the preset files hold it."""
    return {'signal': f'tuning sine, 100 mm, 0.4 Hz, {duration:g} s, RMSE over [5, '
            f'{min(duration, 20.0):g}) s',
            'rigs': [f'seed {s}' + (' randomised' if r else ' nominal') for s, r in TUNING_RIGS],
            'io_delay_steps': list(TUNING_DELAYS), 'budget': budget, 'batch': batch,
            'sampler': f'optuna TPE, seed {SAMPLER_SEED} + method index, '
            f'{STARTUP_TRIALS} random trials after the given values',
            'limits': f'every run: saturation <= {MAX_SATURATED}, rms command step <= '
            f'{MAX_DU_RMS} V, no fault (optuna constraints; best feasible trial)',
            'estimators': estimator_types(), 'smooth_du_rms_v': SMOOTH_DU_RMS}


def feasible(trial, du_limit=MAX_DU_RMS):
    """Every constraint met, and every run's command steps within ``du_limit``."""
    c = _constraints(trial)
    steps = trial.user_attrs.get('details', {}).get('du_rms_v', [math.inf])
    return all(v <= 0.0 for v in c) and max(steps) <= du_limit


def summarise(kind, trials, base):
    """Return the method's entry of the report: given, best feasible, best smooth."""
    given = next((t for t in trials if t.number == 0), None)
    out = {'evaluations': len(trials),
           'infeasible': sum(1 for t in trials if not feasible(t)),
           'given_cost_mm': given.value if given else math.nan}
    for name, limit in (('tuned', MAX_DU_RMS), ('tuned_smooth', SMOOTH_DU_RMS)):
        ok = [t for t in trials if feasible(t, limit)]
        best = min(ok, key=lambda t: t.value) if ok else None
        if best is None and name == 'tuned_smooth':
            out[name] = dict(out['tuned'], note='no trial quieter: the tuned set')
            continue
        if best is None:
            out[name] = {'feasible': False, 'cost_mm': math.nan,
                         'values': {n: base[n] for n in searched_names(kind, base)},
                         'note': 'no feasible trial: the given values'}
            continue
        out[name] = {'feasible': True, 'trial': best.number, 'cost_mm': best.value,
                     'runs': best.user_attrs.get('details'),
                     'values': values_of(kind, base, best)}
    return out


def write_presets(report, directory):
    """
    Write ``tuned.yaml`` and ``tuned_smooth.yaml`` from the report into ``directory``.

    The methods the report did not tune keep their entries from the files already there.
    Returns the paths.
    """
    paths = []
    for name, description in (
            ('tuned', 'every method tuned by the common procedure (hard limits on the valve)'),
            ('tuned_smooth', 'the same trials, the best with rms command steps <= '
             f'{SMOOTH_DU_RMS} V')):
        path = pathlib.Path(directory).expanduser().resolve() / f'{name}.yaml'
        path.parent.mkdir(parents=True, exist_ok=True)
        previous = preset_files.read(name, directory) if path.exists() else {}
        values = dict(previous.get('values', {}))
        costs = dict(previous.get('cost_mm', {}))
        for kind, e in report['methods'].items():
            values[kind] = e[name]['values']
            costs[kind] = {'given': _round(e['given_cost_mm']),
                           'tuned': _round(e[name]['cost_mm'])}
        preset_files.write_tuned(path, {
            'description': description, 'variant': name, 'procedure': report['procedure'],
            'date': report['date'], 'cost_mm': costs, 'values': values})
        paths.append(path)
    return paths


def _round(v):
    return round(float(v), 4) if math.isfinite(v) else None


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
    parser.add_argument('--budget', type=int, default=BUDGET,
                        help=f'trials per method (default: {BUDGET})')
    parser.add_argument('--batch', type=int, default=BATCH,
                        help=f'trials per method asked together (default: {BATCH})')
    parser.add_argument('--workers', type=int, default=None,
                        help='worker processes (default: one per CPU)')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help="run the trials on Dask ('local' or a scheduler's address)")
    parser.add_argument('--write', action='store_true',
                        help='save the tuned sets as presets tuned and tuned_smooth')
    parser.add_argument('--presets-dir', default=None,
                        help='where --write puts the preset files (created if missing; '
                        f'default: {PRESETS_SOURCE_DIR} of the source tree this is run in)')
    parser.add_argument('--out', default='results/tune',
                        help='folder of report.json and journal.log (default: results/tune)')
    parser.add_argument('--journal', default=None,
                        help='journal file of the studies (default: OUT/journal.log); an '
                        'existing one is resumed')
    args = parser.parse_args(argv)
    presets_dir = args.presets_dir
    if args.write and presets_dir is None:
        presets_dir = source_presets_dir()
        if presets_dir is None:
            parser.error(f'--write: no {PRESETS_SOURCE_DIR} in {pathlib.Path.cwd()} or above; '
                         'run it in the source tree or give --presets-dir')
    out = pathlib.Path(args.out)
    journal = args.journal or out / 'journal.log'
    runs = len(TUNING_RIGS) * len(TUNING_DELAYS)
    print(f'tuning {", ".join(args.methods or SEARCH_SPACES)}: {args.budget} trials x {runs} '
          f'runs per method, batches of {args.batch}; journal {journal}', flush=True)
    try:
        report = tune(args.methods, args.workers, args.budget, args.batch, journal,
                      args.scheduler)
    except KeyboardInterrupt:
        print(f'tune: interrupted; the finished trials are in {journal} (run again to '
              'resume)', file=sys.stderr)
        return 130
    except ModuleNotFoundError as exc:
        from pneumatic_servo_bringup.dependencies import describe
        print(f'tune: {describe(exc)}', file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'report.json', 'w') as f:
        json.dump(report, f, indent=2, default=str)
    print(f"\n{'method':<12} {'given (mm)':>11} {'tuned (mm)':>11} {'smooth (mm)':>12} "
          f"{'infeasible':>11}")
    for kind, e in report['methods'].items():
        print(f"{kind:<12} {e['given_cost_mm']:11.3f} {e['tuned']['cost_mm']:11.3f} "
              f"{e['tuned_smooth']['cost_mm']:12.3f} {e['infeasible']:>7}/{e['evaluations']}")
        print('             ' + ', '.join(f'{k} = {v:.4g}' if isinstance(v, float) else
                                          f'{k} = {v}' for k, v in e['tuned']['values'].items()))
    print(f"wall {report['wall_s']:.1f} s; report {out / 'report.json'}")
    if args.write:
        for path in write_presets(report, presets_dir):
            print(f'preset written to {path} (make build installs it)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
