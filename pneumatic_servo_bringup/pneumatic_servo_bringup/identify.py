"""
Identify the plant's linear model (paper eq. 2) from a recorded bag, or as ``identify_plant``.

    ros2 run pneumatic_servo_bringup identify --bag runs/<run-id>/sine/bag
    python -m pneumatic_servo_bringup.identify --csv run.csv      # as identify_plant

The bag's ``measurement`` (position y) and ``valve_command`` (u, V from the valve centre) are
paired by header stamp: the command answering sample k is held until sample k + 1, as the
identification assumes. The bag is only read (``bag_reader``); every other option is
``identify_plant``'s (pneumatic_servo_sim.identify).
"""

import sys

import numpy as np

from pneumatic_servo_sim import identify as plant_identify

MIN_SAMPLES = 100


def _stamp_ns(msg):
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def load_bag(path):
    """Return (t [s], u [V from centre], y [m]) of the one loop recorded in the bag at `path`."""
    from pneumatic_servo_bringup.bag_reader import BagError, open_bag
    from pneumatic_servo_bringup.dependencies import describe
    try:
        bag = open_bag(path)
        loops = {}  # namespace -> ({stamp: y}, {stamp: u})
        for m in bag.messages():
            namespace, _, name = m.topic.rpartition('/')
            if m.msg is None or name not in ('measurement', 'valve_command'):
                continue
            y, u = loops.setdefault(namespace, ({}, {}))
            if name == 'measurement' and m.type.endswith('/Measurement'):
                y[_stamp_ns(m.msg)] = float(m.msg.position)
            elif name == 'valve_command' and m.type.endswith('/ValveCommand'):
                u[_stamp_ns(m.msg)] = float(m.msg.u)
    except (BagError, OSError) as exc:
        raise SystemExit(f'{path}: {exc}')
    except ModuleNotFoundError as exc:
        raise SystemExit(f'identify --bag: {describe(exc)}')
    if len(loops) > 1:
        raise SystemExit(f'{path}: several loops recorded ({", ".join(sorted(loops))}); '
                         'identify needs one')
    y, u = next(iter(loops.values()), ({}, {}))
    stamps = sorted(set(y) & set(u))
    if len(stamps) < MIN_SAMPLES:
        raise SystemExit(f'{path}: need at least {MIN_SAMPLES} samples with both a measurement '
                         f'and a valve_command; found {len(stamps)}')
    t = (np.array(stamps, dtype=np.int64) - stamps[0]) * 1e-9
    return t, np.array([u[s] for s in stamps]), np.array([y[s] for s in stamps])


def main(argv=None):
    """Command line entry point (installed as ``identify``)."""
    return plant_identify.main(argv, bag_loader=load_bag)


if __name__ == '__main__':
    sys.exit(main())
