"""
Identify the third-order linear model (a1, a2, a3, b of paper eq. 2) from input-output data.

    identify_plant                          # excite the nonlinear simulator, fit, report
    identify_plant --mass 10 --seed 3       # another payload / noise seed
    identify_plant --csv run.csv            # recorded: columns t [s], u [V from centre], y [m]
    ros2 run pneumatic_servo_bringup identify --bag runs/<id>/sine/bag   # a recorded bag

Prints the fit next to the numbers printed for ref. [16] (n2 = 29.5, n1 = 218.43, n0 = 0,
m0 = 5531.3, read as a3 = -29.5, a2 = -218.43, a1 = 0, 1/b = 5531.3) and the parameter
lines to paste into a controller parameter file (model.a1 .. model.g).
"""

import argparse
import sys

import numpy as np

from pneumatic_servo_sim.core.identification import (identify_linear_model,
                                                     run_identification_experiment)

REF16 = {'a1': 0.0, 'a2': -218.43, 'a3': -29.5, 'g': 5531.3}


def _load_csv(path):
    try:
        data = np.loadtxt(path, delimiter=',', comments='#', ndmin=2)
    except (OSError, ValueError) as exc:
        raise SystemExit(f'{path}: cannot read t,u,y columns: {exc}')
    if data.shape[1] < 3 or data.shape[0] < 100:
        raise SystemExit(f'{path}: need at least 100 rows of t, u, y; got shape {data.shape}')
    return data[:, 0], data[:, 1], data[:, 2]


def main(argv=None, bag_loader=None):
    """
    Command line entry point (installed as `identify_plant`).

    ``bag_loader(path) -> (t, u, y)`` adds ``--bag BAG`` (the bringup's ``identify``, which
    reads bags; this package does not).
    """
    parser = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--csv', help='recorded data instead of the simulator: columns t [s], '
                        'u [V from the valve centre], y [m]')
    if bag_loader is not None:
        source.add_argument('--bag', help='a recorded bag instead of the simulator: the '
                            'measurement and valve_command of each sample, paired by stamp')
    parser.add_argument('--seed', type=int, default=0, help='simulator noise seed')
    parser.add_argument('--mass', type=float, default=None, help='simulator moving mass, kg')
    parser.add_argument('--randomise', action='store_true',
                        help='simulator rig drawn within its parameter ranges from the seed')
    parser.add_argument('--duration', type=float, default=30.0, help='experiment length, s')
    parser.add_argument('--fit-a1', action='store_true', help='fit a1 too (default a1 = 0)')
    args = parser.parse_args(argv)

    if getattr(args, 'bag', None):
        t, u, y = bag_loader(args.bag)
        source = args.bag
    elif args.csv:
        t, u, y = _load_csv(args.csv)
        source = args.csv
    else:
        from pneumatic_servo_sim.plant_factory import make_plant
        plant = make_plant({'model': 'nonlinear', 'seed': args.seed,
                            'rig.randomise': args.randomise,
                            'rig.moving_mass': args.mass or 0.0})
        record = run_identification_experiment(plant, duration=args.duration, seed=args.seed)
        t, u, y = record.t, record.u, record.y
        source = (f'nonlinear simulator, seed {args.seed}'
                  + (f', M = {args.mass:g} kg' if args.mass else '')
                  + (', randomised rig' if args.randomise else ''))
    model = identify_linear_model(t, u, y, fit_a1=args.fit_a1)
    print(f'identified from {source} ({model.n_samples} samples, dt {model.dt:g} s)')
    print(f"{'':14}{'identified':>14}{'ref. [16]':>14}")
    for name, unit in (('a1', '1/s^3'), ('a2', '1/s^2'), ('a3', '1/s'), ('g', 'm/(s^3 V)')):
        print(f'{name + " [" + unit + "]":14}{getattr(model, name):14.6g}{REF16[name]:14.6g}')
    print(f"{'b = 1/g':14}{model.b:14.6g}{1 / REF16['g']:14.6g}")
    print(f"{'velocity gain':14}{model.velocity_gain:14.4g}{REF16['g'] / -REF16['a2']:14.4g}"
          '  m/s per V')
    print(f'fit {model.fit_percent:.1f} % (1 s windows), '
          f'free run {model.free_run_fit_percent:.1f} %')
    print('controller parameters:')
    for name in ('a1', 'a2', 'a3', 'g'):
        print(f'  model.{name}: {getattr(model, name):.6g}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
