"""Random parameter changes through the services while the whole loop runs in lockstep.

The four real nodes (reference generator, controller, evaluator, nonlinear plant) run on one
executor; a fuzzer node sends a few hundred changes, valid and invalid, through
~/set_parameters and ~/set_parameters_atomically. Every accepted set must satisfy
Theorem 1 (checked here with core.absmc.theorem1_violations, independently of the node's
own validation) and be the set the law runs with; every refused one must change nothing;
the loop must never stop and the tracking error must stay bounded.
"""

import math
import random
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')
pytest.importorskip('std_srvs')
pytest.importorskip('pneumatic_servo_sim')
pytest.importorskip('pneumatic_servo_bringup')

from pneumatic_servo_msgs.msg import TrackingError  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.graph import SIMULATED  # noqa: E402
from pneumatic_servo_bringup.graph_runner import make_nodes  # noqa: E402
from pneumatic_servo_control.core.absmc import theorem1_violations  # noqa: E402
from pneumatic_servo_control.core.parameters import (CONTROLLER_PARAMETERS,  # noqa: E402
                                                     gains_from_values, LIVE_LAW_PARAMETERS,
                                                     options_from_values, preset_values)
from pneumatic_servo_control.core.references import SINE_AMPLITUDE  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402

DEFAULT = preset_values('default')
SPECS = {s.name: s for s in CONTROLLER_PARAMETERS}
GAINS = [n for n in LIVE_LAW_PARAMETERS if n.startswith('gains.')]
READ_ONLY = ['preset'] + [s.name for s in CONTROLLER_PARAMETERS if s.read_only]
CHANGES = 300


def _valid_change(rng):
    """1-3 live values near the default preset (may still fail Theorem 1 together)."""
    out = []
    for name in rng.sample(LIVE_LAW_PARAMETERS, rng.randint(1, 3)):
        spec = SPECS[name]
        if spec.type == 'bool':
            value = rng.random() < 0.5
        elif name.endswith('_radius'):
            value = rng.choice([1.0e15, 10.0, 5.0])
        elif name == 'adaptation.b_max':
            value = DEFAULT[name] * rng.uniform(0.5, 2.0)
        else:
            value = DEFAULT[name] * 10 ** rng.uniform(-0.25, 0.25)
            if name.startswith('gains.') and value >= 10.0 and rng.random() < 0.3:
                value = int(round(value))  # an INTEGER, as `ros2 param set` sends
        out.append(Parameter(name, value=value))
    if rng.random() < 0.1:
        out.append(Parameter('bumpless.steps', value=rng.randint(0, 50)))
    return out


def _unstable_change(rng, current):
    """A set violating det Q > 0 of Theorem 1 (all gains positive and in range)."""
    c1, c2, k1, k2 = (current[n] for n in ('gains.c1', 'gains.c2', 'gains.k1', 'gains.k2'))
    c3 = rng.uniform(0.05, 0.5) * (c1 / 4) / (c1 * c2 + c1 * k2 - k1 ** 2 / 4)
    return [Parameter('gains.c3', value=c3)]


def _invalid_change(rng):
    """One value no check may let through, with the name of its class."""
    kind = rng.choice(['nan', 'inf', 'negative', 'zero', 'huge', 'string', 'bool', 'array',
                       'float_for_int', 'read_only', 'undeclared', 'bad_preset', 'b_order',
                       'b_excludes_b0', 'radius'])
    name = rng.choice(GAINS)
    value = {'nan': math.nan, 'inf': rng.choice([math.inf, -math.inf]),
             'negative': -abs(DEFAULT[name]), 'zero': 0.0, 'huge': 1.0e300,
             'string': 'fast', 'bool': True, 'array': [1.0, 2.0]}.get(kind)
    if kind == 'float_for_int':
        return kind, [Parameter('bumpless.steps', value=10.5)]
    if kind == 'read_only':
        name = rng.choice(READ_ONLY)
        spec = SPECS.get(name)
        if spec is None or spec.type == 'string':
            value = 'hgo' if name == 'estimator.type' else 'smooth'
        elif spec.type == 'integer':
            value = 0
        else:  # widen a limit, halve a period, ... all refused
            value = float(DEFAULT[name]) * 0.5 if DEFAULT[name] else 1.0
        return kind, [Parameter(name, value=value)]
    if kind == 'undeclared':
        return kind, [Parameter('gains.c5', value=1.0)]
    if kind == 'bad_preset':
        return kind, [Parameter('gain_preset', value=rng.choice(['fast', 'Default', 'paper ']))]
    if kind == 'b_order':
        return kind, [Parameter('adaptation.b_min', value=2.0e-3),
                      Parameter('adaptation.b_max', value=1.0e-3)]
    if kind == 'b_excludes_b0':  # 1/g = 6.9e-4 must stay inside the projection bounds
        return kind, [Parameter('adaptation.projection', value=True),
                      Parameter('adaptation.b_min', value=8.0e-4)]
    if kind == 'radius':
        return kind, [Parameter('adaptation.tau2_radius', value=-1.0)]
    return kind, [Parameter(name, value=value)]


def _controller_values(controller):
    return dict(controller._params.values)


@pytest.fixture
def graph():
    params = experiment_parameters('sine', seed=0, duration=600.0)
    # The rig the default preset was tuned on (the former valve, no I/O delay), whose 1.1 mm
    # the settled check below expects; on the valve fitted to Festo's curve it gives 4.3 mm.
    params['plant_simulator']['ros__parameters'].setdefault('rig', {}).update(
        {'valve': 'former', 'io_delay': 0.0})
    with RosHarness() as ros:
        nodes = make_nodes(SIMULATED.nodes, params, ros.context)
        for node in nodes.values():
            ros.add(node)
        fuzzer = ros.node('fuzzer')
        errors = []
        fuzzer.create_subscription(TrackingError, 'tracking_error',
                                   lambda m: errors.append((m.time, m.error)), loop_qos())
        client = AsyncParameterClient(fuzzer, 'absmc_controller')
        assert client.wait_for_services(timeout_sec=10.0)
        yield ros, nodes, client, errors


def test_random_parameter_changes_never_break_the_running_loop(graph):
    ros, nodes, client, errors = graph
    plant, controller = nodes['plant_simulator'], nodes['absmc_controller']
    assert ros.spin_until(lambda: plant.k >= 300, timeout=60.0)  # 3 s: past the start
    rng = random.Random(2016)
    counts = {'accepted': 0, 'refused': 0}
    refused_kinds = {}
    progress = [plant.k]
    t_start = plant.k * 0.01
    start = time.monotonic()
    for i in range(CHANGES):
        before = _controller_values(controller)
        roll = rng.random()
        must_refuse = None
        if roll < 0.4:
            change = _valid_change(rng)
        elif roll < 0.5:
            change = [Parameter('gain_preset', value=rng.choice(['default', 'smooth']))]
        elif roll < 0.6:
            must_refuse, change = 'unstable', _unstable_change(rng, before)
        else:
            must_refuse, change = _invalid_change(rng)
        if len(change) == 1 and rng.random() < 0.5:  # as `ros2 param set` does
            result = ros.wait(client.set_parameters(change)).results[0]
        else:
            result = ros.wait(client.set_parameters_atomically(change)).result
        after = _controller_values(controller)
        gains = gains_from_values(after)
        # Whatever happened, the set in force satisfies Theorem 1 and is the law's.
        assert theorem1_violations(gains) == [], (change, result.reason)
        assert controller.controller.law.gains == gains
        assert controller.controller.law.options == options_from_values(after)
        if result.successful:
            counts['accepted'] += 1
            assert must_refuse is None, (must_refuse, change)
            for p in change:
                if p.name in after and p.name != 'gain_preset':
                    assert after[p.name] == p.value, p.name
        else:
            counts['refused'] += 1
            assert result.reason, change
            assert after == before, change  # no side effect of a refused change
            if must_refuse is not None:
                refused_kinds[must_refuse] = refused_kinds.get(must_refuse, 0) + 1
        if i % 20 == 19:
            # Let the loop run between bursts, and at least until it has advanced: on a busy
            # machine a tenth of a second may see no step (the bound ends a stalled loop).
            ros.spin_for(0.1)
            assert ros.spin_until(lambda: plant.k > progress[-1], timeout=30.0), progress
            progress.append(plant.k)
    elapsed = time.monotonic() - start
    ros.spin_for(0.2)
    assert ros.spin_until(lambda: plant.k > progress[-1], timeout=30.0), progress
    progress.append(plant.k)
    # The loop never stopped: it advanced through every burst, nothing was re-sent, no fault.
    assert plant.missed_answers == 0
    assert not controller.fault_reason
    assert not plant.done
    # Every class of invalid change was tried and refused.
    assert set(refused_kinds) >= {'unstable', 'nan', 'read_only', 'string', 'huge'}
    assert counts['accepted'] >= 50 and counts['refused'] >= 100
    # Bounded tracking over the whole fuzz. Theorem 1 does not promise performance: random
    # accepted sets near the default (the smooth preset, adaptation off, ...) were measured
    # at 11-32 mm, and how long each set acts depends on how fast this machine answers the
    # parameter services (up to 109 mm seen on a fresh clone). A loop that lost control
    # (a diverging set, such as the paper's printed adaptation gains, left in force) goes to
    # the end stops: more than the sine's 167 mm amplitude from the reference.
    during = [abs(e) for t, e in errors if t >= t_start]
    assert len(during) >= progress[-1] - progress[0] - 10
    max_error = max(during)
    assert max_error < SINE_AMPLITUDE, max_error
    # And it is not left worse: back on the default preset, the default's tracking returns.
    result = ros.wait(client.set_parameters([Parameter('gain_preset', value='default')]))
    assert result.results[0].successful
    t_back = plant.k * 0.01
    assert ros.spin_until(lambda: plant.k * 0.01 > t_back + 8.0, timeout=60.0)
    # The RMSE over 5 s once the estimates have had 3 s to return: the default preset's
    # sine is at about 1.1 mm. Not the peak error: the fuzz leaves the adaptive estimates
    # wherever its last sets drove them, and the peak 2 s after the switch (5.1 mm once,
    # against 4.2 mm in steady state) depends on how long those sets acted on this machine.
    settled = [e for t, e in errors if t >= t_back + 3.0]
    settled = float(np.sqrt(np.mean(np.square(settled))))
    assert settled < 0.002, settled
    print(f"{CHANGES} changes in {elapsed:.1f} s while the loop ran "
          f"{(progress[-1] - progress[0]) * 0.01:.1f} s of sim time: {counts['accepted']} "
          f"accepted, {counts['refused']} refused ({sum(refused_kinds.values())} of them "
          f"invalid by construction: {dict(sorted(refused_kinds.items()))}); max |e| "
          f'{max_error * 1e3:.2f} mm; back on the default preset {settled * 1e3:.2f} mm RMSE')
