"""
Closed-loop estimation errors and ABSMC's sine figures per estimator (issue 15 item 2).

    tools/ros_env.sh python bench/bench_estimators.py [--rigs 5] [--presets tuned paper]

For each estimator setting, ABSMC (gains of each preset, unchanged) tracks the sine on the
nonlinear rig simulator for 20 s through the offline loop, in three groups of runs:
``nominal`` (the nominal rig, seed 0), ``protocol`` (the paper's protocol: the nominal rig,
five noise seeds and start offsets, the comparison's ``trial_conditions``) and ``rigs``
(``--rigs`` randomised rigs, ``rig.randomise``, the comparison's trial seeds 2017, ...).
Per run, over the RMSE window [5, 20) s: rms error of the estimator's velocity (mm/s) and
acceleration (m/s^2) against the simulator's true state, the tracking RMSE (mm), the rms
step change of the command (V) and the saturated fraction. The row 'true state' is a
diagnostic, not an estimator: the law gets the simulator's true x1, x2, x3 (what the law
does when the estimator limits nothing). Prints a table of medians per group and one JSON
line per figure ({"name", "value", "unit", "target"}). Figures, not tests.
"""

import argparse
import json
import sys
import time

import numpy as np

from pneumatic_servo_bringup.compare import TRIAL_SEED, trial_conditions
from pneumatic_servo_bringup.offline import run_closed_loop
from pneumatic_servo_control.core.metrics import window_figures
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
FIGURES = (('velocity_rms', 'mm/s'), ('acceleration_rms', 'm/s^2'), ('sine_rmse', 'mm'),
           ('du_rms', 'V'), ('saturated_fraction', ''))
#: Issue 15's targets for ABSMC's sine: the paper protocol's average and limits, the
#: robustness study's median without delay; the estimation errors have none.
TARGETS = {('protocol', 'sine_rmse'): '<= 1.0', ('protocol', 'du_rms'): '<= 0.5',
           ('protocol', 'saturated_fraction'): '<= 0.05', ('rigs', 'sine_rmse'): '<= 1.5'}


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


def run_one(values, seed, randomise, true_state=False, offset=0.0, signal='sine'):
    """Return the FIGURES of one run (and its fault, '' = none)."""
    plant = make_plant({'model': 'nonlinear', 'seed': seed, 'rig.randomise': randomise})
    controller = build_controller(values)
    if true_state:
        controller.estimator = _TrueState(plant)
    reference = make_reference(signal)
    result = run_closed_loop(controller, plant, reference, 20.0, t_window=WINDOW,
                             initial_position=reference.evaluate(0.0).position + offset)
    inside = (result.t >= WINDOW[0]) & (result.t < WINDOW[1])
    error = result.x_hat[inside] - result.true_state[inside]
    rms = np.sqrt(np.nanmean(np.square(error), axis=0))
    figures = window_figures(result.t, result.error, result.u, result.saturated, *WINDOW)
    return (1e3 * rms[1], rms[2], result.rmse_mm, figures.du_rms,
            figures.saturated_fraction), result.fault


def groups(rigs):
    """(group name, [(seed, randomise, start offset m)]) of the three groups of runs."""
    protocol = [(seed, False, offset) for seed, offset in map(trial_conditions, range(1, 6))]
    return (('nominal', [(0, False, 0.0)]), ('protocol', protocol),
            ('rigs', [(TRIAL_SEED + i, True, 0.0) for i in range(1, rigs + 1)]))


def main(argv=None):
    """Run the grid and print the table and the JSON lines."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rigs', type=int, default=5, help='randomised rigs (default 5)')
    parser.add_argument('--presets', nargs='+', default=['tuned', 'paper'])
    parser.add_argument('--only', nargs='*', help='labels of SETTINGS to run (default all)')
    parser.add_argument('--signal', default='sine', choices=('sine', 's_curve', 'multi_sine'),
                        help="reference signal (default 'sine'; the figures keep the name "
                        'sine_rmse)')
    args = parser.parse_args(argv)
    lines = []
    for preset in args.presets:
        print(f'preset {preset}: medians per group (v mm/s, a m/s^2, RMSE mm, du_rms V, '
              'saturated fraction; RMSE of each run in brackets)')
        for label, overrides in SETTINGS:
            if args.only and label not in args.only:
                continue
            values = {**preset_values(preset), **overrides, 'controller.type': 'absmc'}
            started = time.perf_counter()
            cells, faults = [], 0
            for group, runs in groups(args.rigs):
                results = [run_one(values, seed, randomise, label == 'true state', offset,
                                   args.signal)
                           for seed, randomise, offset in runs]
                faults += sum(1 for _, fault in results if fault)
                figures = np.array([r for r, _ in results])
                median = np.median(figures, axis=0)
                cells.append(f'{group} {median[0]:.1f} {median[1]:.2f} {median[2]:.3f} '
                             f'{median[3]:.2f} {median[4]:.3f}'
                             + (f" [{', '.join(f'{x:.2f}' for x in figures[:, 2])}]"
                                if len(runs) > 1 else ''))
                for (what, unit), value in zip(FIGURES, median):
                    lines.append({'name': f'estimator.{preset}.{label}.{group}.{what}',
                                  'value': round(float(value), 4), 'unit': unit,
                                  'target': TARGETS.get((group, what))})
            print(f'  {label:34s} ' + ' | '.join(cells)
                  + f' | faults {faults} ({time.perf_counter() - started:.0f} s)', flush=True)
    for line in lines:
        print(json.dumps(line))
    return 0


if __name__ == '__main__':
    sys.exit(main())
