"""
Closed-loop estimation errors and ABSMC's sine RMSE per estimator (issue 15 item 2).

    tools/ros_env.sh python bench/bench_estimators.py [--rigs 5] [--presets tuned paper]

For each estimator setting, ABSMC (gains of each preset, unchanged) tracks the sine on the
nonlinear rig simulator through the offline loop: the nominal rig (seed 0) and ``--rigs``
randomised rigs (``rig.randomise``, the comparison study's trial seeds 2017, 2018, ...).
The row 'true state' is a diagnostic, not an estimator: the law gets the simulator's
true x1, x2, x3 (what the law does when the estimator limits nothing). Per run: rms error of the estimator's
velocity (mm/s) and acceleration (m/s^2) against the simulator's true state, and the
tracking RMSE (mm), all over the RMSE window [5, 20) s. Prints a table and one JSON line
per figure ({"name", "value", "unit", "target"}): medians over the random rigs and the
nominal rig's value. Figures, not tests: nothing here passes or fails.
"""

import argparse
import json
import sys
import time

import numpy as np

from pneumatic_servo_bringup.compare import TRIAL_SEED
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.parameters import build_controller
from pneumatic_servo_control.core.references import make_reference
from pneumatic_servo_control.schema.controller import preset_values
from pneumatic_servo_sim.plant_factory import make_plant

#: (label, estimator parameters over the preset's). Each label is one estimator setting.
SETTINGS = (
    ('true state', {}),
    ('model_kf', {'estimator.type': 'model_kf'}),
    ('model_kf q=10', {'estimator.type': 'model_kf', 'estimator.jerk_noise': 10.0}),
    ('model_kf q=1000', {'estimator.type': 'model_kf', 'estimator.jerk_noise': 1000.0}),
    ('kinematic_kf', {'estimator.type': 'kinematic_kf'}),
    ('hgo', {'estimator.type': 'hgo'}),
    ('model_kf_disturbance', {'estimator.type': 'model_kf_disturbance'}),
    ('model_kf_disturbance d=1', {'estimator.type': 'model_kf_disturbance',
                                  'estimator.disturbance_noise': 1.0}),
    ('model_kf_disturbance q=10 d=1e-3', {'estimator.type': 'model_kf_disturbance',
                                          'estimator.jerk_noise': 10.0,
                                          'estimator.disturbance_noise': 1.0e-3}),
    ('eso', {'estimator.type': 'eso'}),
    ('eso w=40', {'estimator.type': 'eso', 'estimator.eso_bandwidth': 40.0}),
    ('eso pure w=100', {'estimator.type': 'eso', 'estimator.eso_model_assisted': False,
                        'estimator.eso_bandwidth': 100.0}),
)
WINDOW = (5.0, 20.0)
#: Issue 15's targets for ABSMC's sine (the paper protocol's nominal rig; the robustness
#: study's median without delay); the estimation errors have none.
TARGETS = {('nominal', 'sine_rmse'): '<= 1.0', ('rigs_median', 'sine_rmse'): '<= 1.5'}


class _TrueState:
    """The simulator's true state in place of an estimate (a diagnostic only)."""

    name = 'true_state'

    def __init__(self, plant):
        self.plant = plant

    def reset(self, position):
        """Nothing to reset."""

    def update(self, y_measured, u_applied_previous, dt):
        """Return the plant's true state at this sample (the loop has not stepped it yet)."""
        sample = self.plant.true_sample()
        return np.array([sample.position, sample.velocity, sample.acceleration])


def run_one(values, seed, randomise, true_state=False):
    """Return (velocity rms mm/s, acceleration rms m/s^2, RMSE mm, fault) of one sine run."""
    plant = make_plant({'model': 'nonlinear', 'seed': seed, 'rig.randomise': randomise})
    controller = build_controller(values)
    if true_state:
        controller.estimator = _TrueState(plant)
    result = run_closed_loop(controller, plant, make_reference('sine'), 20.0, t_window=WINDOW)
    inside = (result.t >= WINDOW[0]) & (result.t < WINDOW[1])
    error = result.x_hat[inside] - result.true_state[inside]
    rms = np.sqrt(np.nanmean(np.square(error), axis=0))
    return 1e3 * rms[1], rms[2], result.rmse_mm, result.fault


def main(argv=None):
    """Run the grid and print the table and the JSON lines."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rigs', type=int, default=5, help='randomised rigs (default 5)')
    parser.add_argument('--presets', nargs='+', default=['tuned', 'paper'])
    parser.add_argument('--only', nargs='*', help='labels of SETTINGS to run (default all)')
    args = parser.parse_args(argv)
    lines = []
    for preset in args.presets:
        for label, overrides in SETTINGS:
            if args.only and label not in args.only:
                continue
            values = {**preset_values(preset), **overrides, 'controller.type': 'absmc'}
            started = time.perf_counter()
            oracle = label == 'true state'
            nominal = run_one(values, 0, False, oracle)
            rigs = [run_one(values, TRIAL_SEED + i, True, oracle)
                    for i in range(1, args.rigs + 1)]
            figures = np.array([r[:3] for r in rigs])
            faults = sum(1 for r in rigs if r[3]) + bool(nominal[3])
            median = np.median(figures, axis=0)
            print(f'{preset:6s} {label:28s} nominal v {nominal[0]:6.2f} mm/s a '
                  f'{nominal[1]:5.2f} m/s2 rmse {nominal[2]:6.3f} mm | rigs median v '
                  f'{median[0]:6.2f} a {median[1]:5.2f} rmse {median[2]:6.3f} '
                  f"[{', '.join(f'{x:.3f}' for x in figures[:, 2])}] faults {faults} "
                  f'({time.perf_counter() - started:.0f} s)', flush=True)
            for where, triple in (('nominal', nominal[:3]), ('rigs_median', median)):
                for what, unit, value in zip(('velocity_rms', 'acceleration_rms', 'sine_rmse'),
                                             ('mm/s', 'm/s^2', 'mm'), triple):
                    lines.append({'name': f'estimator.{preset}.{label}.{where}.{what}',
                                  'value': round(float(value), 4), 'unit': unit,
                                  'target': TARGETS.get((where, what))})
    for line in lines:
        print(json.dumps(line))
    return 0


if __name__ == '__main__':
    sys.exit(main())
