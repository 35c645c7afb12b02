"""Real-time factor of the four-node graph in lockstep sim time (sine, 20 s, default preset).

Prints one JSON line per figure: lockstep_rtf_composed (all nodes on one executor in one
process) and lockstep_rtf_processes (four processes, as `ros2 run` starts them), each the
median of several runs; plus the per-step wall time for reference.
"""

import json
import statistics
import sys
import tempfile

from pneumatic_servo_bringup.experiment import run_signal
from pneumatic_servo_control.testing import unique_domain_id


def rtf(mode, runs, duration=20.0):
    values = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            result = run_signal('sine', mode=mode, duration=duration, run_dir=f'{tmp}/{i}',
                                domain_id=unique_domain_id())
            values.append(result['sim_time_s'] / result['wall_s'])
    return statistics.median(values), values


def main():
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    for mode, target in (('composed', 50), ('processes', None)):
        median, values = rtf(mode, runs if mode == 'composed' else max(3, runs // 2))
        print(json.dumps({'name': f'lockstep_rtf_{mode}', 'value': round(median, 1),
                          'unit': 'x real time', 'target': target,
                          'runs': [round(v, 1) for v in values]}))
        print(json.dumps({'name': f'lockstep_step_us_{mode}',
                          'value': round(1e6 * 0.01 / median, 1), 'unit': 'us per 10 ms step',
                          'target': 200 if target else None}))


if __name__ == '__main__':
    main()
