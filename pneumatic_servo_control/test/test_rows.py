"""ControlRows (the batch runner's compiled rows) against one ControlLoop per run, faults too."""

import math

import numpy as np
from pneumatic_servo_control.core.loop import ControlLoop, RunRecord
from pneumatic_servo_control.core.parameters import build_controller, preset_values
from pneumatic_servo_control.core.references import make_reference
from pneumatic_servo_control.core.rows import ControlRows, supported
from pneumatic_servo_control.core.supervisor import FaultSupervisor

STEPS = 80
CENTRE = 5.0


def _loops():
    """Six runs: every law; one gets a NaN measurement, one diverges, one lacks pressures."""
    loops = []
    for method in ('absmc', 'ren11', 'ren12', 'nguyen14', 'bone16', 'boubakir21'):
        values = dict(preset_values('tuned'), **{'controller.type': method})
        loops.append(ControlLoop(build_controller(values), 0.01, CENTRE))
    return loops


def _measurements(i, k, ref):
    if i == 1 and k == 30:
        return math.nan  # a measurement fault
    return ref.position + 2e-3 * math.sin(0.2 * k + i)


def _pressures(i, k):
    return (math.nan, math.nan) if i == 3 and k >= 40 else (3.0e5 + 100.0 * k, 2.9e5)


def test_rows_equal_one_control_loop_per_run_bit_for_bit_faults_included():
    reference = make_reference('s_curve')
    samples = [reference.evaluate(0.01 * k) for k in range(STEPS)]
    steps = [STEPS, STEPS, STEPS, STEPS, STEPS - 20, STEPS]
    loops, rows_loops = _loops(), _loops()
    assert all(supported(loop) for loop in rows_loops)
    rows = ControlRows(rows_loops, [samples] * 6, steps)
    records = [RunRecord(m) for m in steps]
    commands = np.zeros(6)
    for k in range(STEPS):
        if k == 20:  # the ren12 run's estimates diverge
            loops[2].controller.law._theta = [math.inf, 0.0, 0.0]
            rows.ls[2, 0:3] = [math.inf, 0.0, 0.0]
        ys = [_measurements(i, k, samples[k]) for i in range(6)]
        pressures = [_pressures(i, k) for i in range(6)]
        for i, loop in enumerate(loops):
            if k < steps[i]:
                p = pressures[i] if loop.uses_pressures else None
                records[i].add(k, 0.01 * k, ys[i], samples[k], loop.step(ys[i], samples[k], p))
        pas = np.array([p[0] if loop.uses_pressures else math.nan
                        for p, loop in zip(pressures, rows_loops)])
        pbs = np.array([p[1] if loop.uses_pressures else math.nan
                        for p, loop in zip(pressures, rows_loops)])
        rows.step(k, np.array(ys), pas, pbs, commands)
    times = [0.01 * k for k in range(STEPS)]
    for i, expected in enumerate(records):
        got = rows.run_record(i, times)
        assert got.fault == expected.fault, i
        for name in ('t', 'reference', 'measured', 'u', 'command', 'u_unsat', 'saturated',
                     's', 'x_hat', 'b_hat', 'tau_hat'):
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name),
                                          err_msg=f'run {i}: {name}')
    assert 'measurement nan m' in records[1].fault
    assert 'have diverged' in records[2].fault
    assert 'needs the two measured chamber pressures' in records[3].fault
    assert not records[0].fault and not records[5].fault


def test_a_loop_with_a_watchdog_or_already_started_is_not_a_row():
    values = preset_values('default')
    watched = ControlLoop(build_controller(values), 0.01, CENTRE, FaultSupervisor(3, 0.01))
    started = ControlLoop(build_controller(values), 0.01, CENTRE)
    started.started = True
    assert not supported(watched) and not supported(started)
