"""A latched fault ends centred: the 150 ms link glitch at 9 V, repeated.

The rig driver (serial backend) against the board emulator (a thread of this process) with
the board's watchdog at 0.5 s; each repetition commands 9 V, loses the link both ways for
150 ms (``rig_harness.glitch_once``), notes when the board's valve went back to its centre
(from the board's own valve history), then deactivates, resets the fault and activates the
driver again (``rig_harness.recover``). The pass/fail version (3 repetitions) is
``pneumatic_servo_sim/test/test_hw_glitch.py``.

Figures (JSON lines): ``glitch_repetitions``, ``glitch_centred_within_watchdog`` (how many
were centred within the 0.5 s watchdog time; target: all), ``glitch_centre_p50_ms`` and
``glitch_centre_max_ms`` (glitch start to the valve centred), ``glitch_faults_latched``.

Run: ``python bench/bench_glitch.py [repetitions]`` (default 20) with the workspace
environment.
"""

import json
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'pneumatic_servo_sim', 'test'))

from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.hil_emulator import make_board  # noqa: E402
from rig_harness import GLITCH_PARAMS, glitch_once, recover, SerialRig  # noqa: E402


def emit(name, value, unit, target=None, **extra):
    line = {'name': name, 'value': round(value, 3) if isinstance(value, float) else value,
            'unit': unit, 'target': target}
    line.update(extra)
    print(json.dumps(line), flush=True)


def main():
    repetitions = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    watchdog = GLITCH_PARAMS['serial.board_watchdog']
    times, faults = [], 0
    with RosHarness() as ros:
        rig = SerialRig(ros, make_board(seed=4, initial_position=0.1), **GLITCH_PARAMS)
        try:
            for i in range(repetitions):
                took, reason = glitch_once(rig)
                faults += bool(reason)
                times.append(took)
                print(f'# repetition {i + 1}: centred after '
                      f"{'never' if took is None else f'{took * 1e3:.1f} ms'}; {reason}",
                      file=sys.stderr, flush=True)
                if not recover(rig):
                    raise RuntimeError(f'repetition {i + 1}: the driver did not recover')
        finally:
            rig.close()
    centred = [t for t in times if t is not None]
    emit('glitch_repetitions', repetitions, 'runs')
    emit('glitch_faults_latched', faults, 'runs', repetitions)
    emit('glitch_centred_within_watchdog', sum(t <= watchdog for t in centred), 'runs',
         repetitions, watchdog_s=watchdog)
    emit('glitch_centre_p50_ms', statistics.median(centred) * 1e3, 'ms', f'<= {watchdog * 1e3:g}')
    emit('glitch_centre_max_ms', max(centred) * 1e3, 'ms', f'<= {watchdog * 1e3:g}',
         per_run=[None if t is None else round(t * 1e3, 1) for t in times])


if __name__ == '__main__':
    main()
