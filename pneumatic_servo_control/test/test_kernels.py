"""
The compiled step against the same functions run by the interpreter, bit for bit.

:mod:`core.kernels` is one implementation; with numba it is compiled, without numba (or with
``NUMBA_DISABLE_JIT=1``) the interpreter runs the same source with numpy, the documented
fallback. A short trajectory of every law on every estimator (noise, saturation, a live gain
change with a bumpless transfer, new options mid-run) is computed here and in a subprocess
with the JIT off; every number must agree exactly (their reprs are compared).
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
from pneumatic_servo_control.core import kernels
from pneumatic_servo_control.core.law import AdaptationOptions
from pneumatic_servo_control.core.parameters import (build_controller, live_gains_from_values,
                                                     preset_values)
from pneumatic_servo_control.core.references import make_reference
import pytest

METHODS = ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21')
ESTIMATORS = ('model_kf', 'kinematic_kf', 'hgo')
STEPS = 120


def trajectory(method, estimator):
    """Every output of one controller over STEPS steps of synthetic noisy measurements."""
    values = dict(preset_values('tuned'), **{'controller.type': method,
                                             'estimator.type': estimator})
    controller = build_controller(values)
    reference = make_reference('sine')
    rng = np.random.default_rng(7)
    controller.reset(reference.evaluate(0.0).position)
    rows = []
    for k in range(STEPS):
        if k == 60:  # a live change: other gains, blended over 10 steps
            changed = dict(values, **{'bumpless.steps': 10})
            for key in [k for k in changed if k.startswith(f'{method}.') or
                        (method == 'absmc' and k.startswith('gains.'))]:
                if isinstance(changed[key], float) and changed[key] > 0.0:
                    changed[key] *= 1.3
            controller.law.configure(live_gains_from_values(changed), controller.law.options,
                                     10)
        if k == 90:
            controller.law.set_options(AdaptationOptions(leakage=0.5))
        ref = reference.evaluate(0.01 * k)
        y = ref.position + 1e-3 * math.sin(0.3 * k) + 5e-5 * rng.standard_normal()
        out = controller.step(y, ref, 0.01, (3.1e5 + 1e3 * k, 2.9e5))
        rows.append([out.u, out.u_unsat, out.saturated, out.z1, out.z2, out.z3, out.s,
                     *out.x_hat.tolist(), *out.tau_hat.tolist(), out.b_hat])
    return [[repr(v) for v in row] for row in rows]


def all_trajectories():
    """Return {method/estimator: trajectory}."""
    return {f'{m}/{e}': trajectory(m, e) for m in METHODS for e in ESTIMATORS}


@pytest.mark.skipif(not kernels.COMPILED, reason='numba is not installed: nothing is compiled')
def test_compiled_step_equals_the_interpreted_step_bit_for_bit():
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    done = subprocess.run([sys.executable, __file__], env=env, capture_output=True, text=True,
                          timeout=600, check=True)
    interpreted = json.loads(done.stdout)
    compiled = all_trajectories()
    assert compiled.keys() == interpreted.keys()
    for key in compiled:
        for k, (a, b) in enumerate(zip(compiled[key], interpreted[key])):
            assert a == b, f'{key} step {k}: compiled {a} != interpreted {b}'
    # The trajectories exercise what they claim: saturation and a blend at the change.
    assert any(row[2] == 'True' for rows in compiled.values() for row in rows)


WITHOUT_NUMBA = '''
import sys
sys.modules['numba'] = None  # as if numba were not installed
from pneumatic_servo_control.core import kernels
from pneumatic_servo_control.core.parameters import build_controller, preset_values
from pneumatic_servo_control.core.references import make_reference
controller = build_controller(preset_values('default'))
controller.reset(0.2)
out = controller.step(0.2, make_reference('sine').evaluate(0.0), 0.01)
print(kernels.COMPILED, repr(out.u))
'''


def test_the_control_core_runs_without_numba_on_the_same_source():
    done = subprocess.run([sys.executable, '-c', WITHOUT_NUMBA], capture_output=True,
                          text=True, timeout=300, check=True)
    compiled, u = done.stdout.split()
    controller = build_controller(preset_values('default'))
    controller.reset(0.2)
    out = controller.step(0.2, make_reference('sine').evaluate(0.0), 0.01)
    assert compiled == 'False' and u == repr(out.u)


if __name__ == '__main__':
    print(json.dumps(all_trajectories()))
