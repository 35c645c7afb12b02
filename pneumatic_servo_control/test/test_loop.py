"""Core tests of the control loop: one period's step order, the wire's rounding, faults."""

import math
import types

import numpy as np
import pytest

from pneumatic_servo_control.core.controller import ControlOutput
from pneumatic_servo_control.core.loop import (ControlLoop, run_closed_loop, RunRecord,
                                               sample_time)
from pneumatic_servo_control.core.metrics import window_figures
from pneumatic_servo_control.core.parameters import build_controller, preset_values
from pneumatic_servo_control.core.references import ReferenceSample, SineReference

CENTRE = 5.0


class ScriptedController:
    """Answers u = 0.1 V; raises at the steps listed in ``fail_at``; logs every call."""

    uses_pressures = False
    name = 'scripted'
    estimator = types.SimpleNamespace(name='none')
    gains_fingerprint = '0' * 12

    def __init__(self, fail_at=()):
        self.fail_at = set(fail_at)
        self.calls = []

    def reset(self, position):
        self.calls.append(('reset', position))

    def step(self, y, ref, dt, pressures=None):
        self.calls.append(('step', y, dt))
        if len([c for c in self.calls if c[0] == 'step']) - 1 in self.fail_at:
            raise ValueError('absmc law output u = inf V is not finite')
        x = np.array([y, 0.0, 0.0])
        return ControlOutput(u=0.1, u_unsat=0.3, saturated=True, z1=y - ref.position, z2=0.0,
                             z3=0.0, s=1.0, x_hat=x, tau_hat=np.zeros(3), b_hat=1e-3,
                             gains_fingerprint=self.gains_fingerprint)


class Integrator:
    """A carriage that moves at 1 m/s per volt; measured exactly; logs what it is sent."""

    name = 'integrator'

    def reset(self, position):
        self.x, self.sent = float(position), []

    def measure(self):
        return self.x

    def true_sample(self):
        return types.SimpleNamespace(position=self.x, velocity=0.0, acceleration=0.0)

    def step(self, u, dt):
        self.sent.append(u)
        self.x += u * dt


def _ref(position=0.2):
    return ReferenceSample(t=0.0, position=position, velocity=0.0, acceleration=0.0, jerk=0.0)


def test_first_step_starts_the_controller_on_the_reference_and_rounds_through_volts():
    controller = ScriptedController()
    loop = ControlLoop(controller, 0.01, CENTRE)
    step = loop.step(0.21, _ref(0.2))
    assert controller.calls == [('reset', 0.2), ('step', 0.21, 0.01)]
    assert step.u == 0.1 and step.voltage == CENTRE + 0.1 and step.saturated
    # The valve gets the command through the wire's volts, not the law's float itself.
    assert step.command == (CENTRE + 0.1) - CENTRE and step.command != 0.1
    loop.step(0.22, _ref(0.3))
    assert [c[0] for c in controller.calls] == ['reset', 'step', 'step']
    assert loop.steps == 2 and step.fault == ''


def test_a_failing_step_centres_the_valve_until_reset_then_restarts_from_the_measurement():
    controller = ScriptedController(fail_at={1})
    loop = ControlLoop(controller, 0.01, CENTRE)
    loop.step(0.21, _ref())
    step = loop.step(0.22, _ref())
    assert step.fault.startswith('control step failed: absmc law output u = inf')
    assert (step.u, step.voltage, step.command, step.saturated, step.output) == (
        0.0, CENTRE, 0.0, False, None)
    calls = len(controller.calls)
    assert loop.step(0.23, _ref()).fault  # latched: the controller is not asked
    assert len(controller.calls) == calls
    assert loop.supervisor.reset() == step.fault
    step = loop.step(0.24, _ref())
    assert controller.calls[calls:] == [('reset', 0.24), ('step', 0.24, 0.01)]
    assert not step.fault and step.u == 0.1


def test_a_bad_measurement_is_never_handed_to_the_controller():
    controller = ScriptedController()
    loop = ControlLoop(controller, 0.01, CENTRE)
    step = loop.step(math.nan, _ref())
    assert 'not finite or outside the stroke' in step.fault and step.command == 0.0
    assert controller.calls == [('reset', 0.2)]


def test_closed_loop_records_the_fault_with_its_time_and_holds_the_centre():
    plant = Integrator()
    result = run_closed_loop(ScriptedController(fail_at={3}), plant,
                             SineReference(amplitude=0.01), 0.1, 0.01, CENTRE,
                             t_window=(0.0, 0.1))
    assert result.fault.startswith('t = 0.03 s: control step failed')
    assert plant.sent[:3] == [(CENTRE + 0.1) - CENTRE] * 3 and plant.sent[3:] == [0.0] * 7
    assert np.all(result.u[3:] == 0.0) and np.all(np.isnan(result.s[3:]))
    assert not result.saturated[3:].any() and result.saturated[:3].all()
    assert math.isfinite(result.rmse_m)  # the figures still cover the whole window


def test_sample_times_come_from_integer_nanoseconds():
    accumulated = 0.0
    for _ in range(10):
        accumulated += 0.01
    assert sample_time(10, 10_000_000) == 0.1 != accumulated  # 0.09999999999999999
    assert sample_time(35, 10_000_000) == 0.35 != 35 * 0.01  # 0.35000000000000003


def test_the_record_keeps_one_row_per_step_and_its_figures_are_the_window_figures():
    controller = build_controller(preset_values('default'))
    loop = ControlLoop(controller, 0.01, CENTRE)
    record = RunRecord(50)
    reference = SineReference()
    for k in range(50):
        t = sample_time(k, 10_000_000)
        r = reference.evaluate(t)
        record.add(k, t, r.position + 1e-3, r, loop.step(r.position + 1e-3, r))
    assert np.all(np.isfinite(record.x_hat)) and record.fault == ''
    assert record.error == pytest.approx(np.full(50, 1e-3), abs=1e-15)
    assert record.figures((0.1, 0.4)) == window_figures(
        record.t, record.error, record.command, record.saturated, 0.1, 0.4)
    assert record.figures((0.1, 0.4)).samples == 30
