"""The tuning objective, its journal, the paper-protocol comparison and the robustness SPEC."""

import json
import math

import pytest

from pneumatic_servo_bringup import compare, robustness, tune, tune_space
from pneumatic_servo_bringup.batch import RunResult


def _run(rmse=1.0, saturated=0.0, du=0.2, fault=''):
    return RunResult(key=None, rmse_mm=rmse, max_error_mm=2.0 * rmse,
                     saturated_fraction=saturated, fault=fault, du_rms=du)


def test_the_objective_averages_the_runs_and_the_limits_are_hard_constraints():
    cost, constraints = tune.score([_run(1.0), _run(3.0)])
    assert cost == 2.0 and all(c <= 0.0 for c in constraints)
    # 6 % of the window saturated on one run: infeasible, whatever the RMSE.
    _, constraints = tune.score([_run(0.1), _run(0.1, saturated=0.06)])
    assert constraints[0] == pytest.approx(0.01) and constraints[1] < 0.0
    # A busy valve on one run: rms command step 0.6 V > 0.5 V.
    _, constraints = tune.score([_run(0.1, du=0.6), _run(0.1)])
    assert constraints[1] == pytest.approx(0.1) and constraints[0] <= 0.0
    # A fault costs the penalty and is a violated constraint of its own.
    cost, constraints = tune.score([_run(math.nan, fault='law failed at 6 s'), _run(1.0)])
    assert cost == pytest.approx((tune.PENALTY_MM + 1.0) / 2) and constraints[2] == 1.0


def test_tuning_resumes_from_its_journal_and_keeps_only_feasible_results(tmp_path):
    journal = tmp_path / 'journal.log'
    first = tune.tune(['absmc'], workers=1, budget=1, batch=1, journal=journal,
                      duration=6.0, progress=False)
    entry = first['methods']['absmc']
    assert entry['evaluations'] == 1 and journal.stat().st_size > 0
    # Trial 0 is the method's given values (ABSMC's hand-tuned default, model_kf).
    assert entry['given_cost_mm'] > 0.0
    study = tune.open_study('absmc', tune.journal_storage(journal), 0)
    (trial,) = study.get_trials()
    assert trial.params['gains.c1'] == tune_space.base_values('absmc')['gains.c1']
    assert set(trial.constraints) == set(tune.CONSTRAINTS)
    again = tune.tune(['absmc'], workers=1, budget=2, batch=1, journal=journal,
                      duration=6.0, progress=False)
    assert again['methods']['absmc']['evaluations'] == 2  # one more, the first kept
    trials = tune.open_study('absmc', tune.journal_storage(journal), 0).get_trials()
    assert [t.number for t in trials] == [0, 1]
    assert trials[0].value == trial.value
    best = again['methods']['absmc']['tuned']
    feasible = [t for t in trials if tune.feasible(t)]
    if feasible:
        assert best['feasible'] and best['cost_mm'] == min(t.value for t in feasible)
    else:
        assert not best['feasible'] and 'given values' in best['note']


def test_tuning_rigs_are_disjoint_from_the_comparison_and_the_robustness_rigs():
    spec = robustness.load_spec()
    robust = set(spec.factors['seed'])
    trials = {compare.trial_conditions(t)[0] for t in range(1, compare.TRIALS + 1)}
    tuning = {seed for seed, _ in tune.TUNING_RIGS}
    assert not tuning & robust and not tuning & trials and not trials & robust
    assert spec.factors['randomise'] == [True]


def test_the_robustness_spec_is_the_full_design_and_valid():
    spec = robustness.load_spec()
    assert len(spec.factors['seed']) >= 200
    assert sorted(spec.factors['controller']) == sorted(compare.METHODS)
    assert spec.factors['signal'] == list(compare.SIGNALS)
    assert spec.factors['io_delay_steps'] == [0, 1]
    assert len(spec) == len(spec.factors['seed']) * 6 * 3 * 2
    small = robustness.load_spec(rigs=3)
    assert small.factors['seed'] == spec.factors['seed'][:3]
    # Each method runs with its own tuned set, estimator included.
    row = next(small.runs())
    assert small.job(row).values == compare.method_values(row['controller'], 'tuned')


def test_robustness_rows_flag_faults_and_saturated_runs(tmp_path):
    table = [{'controller': 'absmc', 'signal': 'sine', 'seed': 1, 'io_delay_steps': d,
              'rmse_mm': r, 'max_error_mm': 2.0, 'du_rms_v': 0.3, 'saturated_fraction': s,
              'fault': f, 'preset': 'tuned'}
             for d, r, s, f in ((0, 1.0, 0.0, ''), (1, 9.0, 0.4, ''),
                                (1, math.nan, 0.0, 'law failed'))]
    rows = robustness.rows_of(table)
    assert [r['flag'] for r in rows] == ['', 'saturated', 'fault']
    robustness.write_csv(rows, tmp_path / 'results.csv')
    header = (tmp_path / 'results.csv').read_text().splitlines()[0]
    assert header == ','.join(robustness.COLUMNS)
    stats = robustness.summary(rows)
    assert [(s[2], s[3], s[7]) for s in stats] == [(0, 1, 0), (1, 2, 2)]


def test_compare_writes_the_paper_protocol_per_run(tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert compare.main(['--trials', '1', '--methods', 'absmc', '--signals', 'sine',
                         '--out', str(out), '--workers', '1', '--no-plots',
                         '--no-progress']) == 0
    printed = capsys.readouterr().out
    document = json.loads((out / 'runs.json').read_text())
    runs = document['runs']
    assert [r['adaptation'] for r in runs] == ['on', 'frozen']
    for r in runs:
        assert r['randomise'] is False and r['io_delay_steps'] == 0
        for key in ('rmse_mm', 'du_rms_v', 'saturated_fraction'):
            assert math.isfinite(r[key]), key
        assert r['estimator'].startswith(compare.method_values('absmc')['estimator.type'])
    (check,) = document['adaptation_check']
    assert check['label'] in ('adaptation inert', 'adaptation active')
    assert 0.0 <= check['command_share']
    assert '| Estimator |' in printed and 'Adaptation check' in printed
