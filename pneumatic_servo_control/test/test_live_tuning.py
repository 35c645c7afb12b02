"""Live tuning of the controller node: preset switches, bumpless transfer, estimates, limits."""

import math

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')
pytest.importorskip('std_srvs')

from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.ros.loop_driver import LoopDriver  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_control.schema.controller import (LIVE_LAW_PARAMETERS,  # noqa: E402
                                                       preset_values)


def _sine(t, w=1.5, a=0.05):
    """A 50 mm sine about mid-stroke and its derivatives."""
    return (0.225 + a * math.sin(w * t), a * w * math.cos(w * t),
            -a * w * w * math.sin(w * t), -a * w ** 3 * math.cos(w * t))


def _loop(overrides=()):
    ros = RosHarness()
    controller = ros.add(AbsmcControllerNode(context=ros.context, parameter_overrides=[
        Parameter(name, value=value) for name, value in overrides]))
    driver = LoopDriver(ros, reference=_sine, offset=-0.002)  # the carriage 2 mm behind
    return ros, controller, driver, driver.parameter_client()


@pytest.fixture
def loop():
    ros, controller, driver, client = _loop()
    try:
        yield ros, controller, driver, client
    finally:
        ros.close()


def _live(controller):
    return {name: controller.get_parameter(name).value for name in LIVE_LAW_PARAMETERS}


def test_gain_preset_switch_applies_every_live_value_in_one_step(loop):
    ros, controller, driver, client = loop
    driver.run(5)
    revision = driver.state_at(4).gains_revision
    # One parameter through ~/set_parameters, as `ros2 param set` sends it.
    results = ros.wait(client.set_parameters([Parameter('gain_preset', value='smooth')]))
    assert [r.successful for r in results.results] == [True]
    smooth = preset_values('smooth')
    assert _live(controller) == {name: smooth[name] for name in LIVE_LAW_PARAMETERS}
    assert controller.get_parameter('gain_preset').value == 'smooth'
    _, state = driver.step()
    assert state.gains_revision == revision + 1  # one change, not one per member
    gains = controller.controller.law.gains
    assert (gains.c1, gains.c3, gains.c4, gains.lam) == (40.0, 0.01, 0.005, 1.0e8)
    assert controller.controller.law.options.leakage == 0.01
    # Structural parameters are not part of a preset switch.
    assert controller.get_parameter('limits.u_max').value == 2.0


def test_unknown_preset_is_refused_and_nothing_changes(loop):
    ros, controller, driver, client = loop
    before = _live(controller)
    result = ros.wait(client.set_parameters_atomically(
        [Parameter('gain_preset', value='fast')])).result
    assert not result.successful and 'gain_preset' in result.reason
    assert _live(controller) == before
    assert controller.get_parameter('gain_preset').value == ''
    driver.run(2)


def test_explicit_value_in_the_same_request_wins_over_the_preset(loop):
    ros, controller, _, client = loop
    result = ros.wait(client.set_parameters_atomically(
        [Parameter('gain_preset', value='smooth'), Parameter('gains.c1', value=45.0)])).result
    assert result.successful, result.reason
    assert controller.get_parameter('gains.c1').value == 45.0
    assert controller.get_parameter('gains.c2').value == 40.0


def test_gain_preset_in_the_params_file_applies_at_start_up():
    ros, controller, driver, _ = _loop([('gain_preset', 'smooth'), ('gains.c1', 70.0)])
    try:
        # The preset is applied over the file's live values, as a runtime switch would be.
        assert controller.controller.law.gains.c1 == 40.0
        assert controller.get_parameter('preset').value == 'default'
        driver.run(2)
    finally:
        ros.close()


def test_estimates_are_kept_on_a_gain_change_and_reset_on_request(loop):
    ros, controller, driver, client = loop
    driver.run(40)  # the 2 mm lag makes the estimates move away from their initial values
    law = controller.controller.law
    tau, b = law.tau_hat.copy(), law.b_hat
    initial = preset_values('default')
    b0 = 1.0 / initial['model.g']
    assert abs(tau[1] - b0 * initial['model.a2']) > 1e-6  # they did move
    result = ros.wait(client.set_parameters_atomically(
        [Parameter('gain_preset', value='smooth')])).result
    assert result.successful, result.reason
    _, state = driver.step()  # the state reports the estimates used at this step
    assert list(state.tau_hat) == pytest.approx(list(tau), rel=0, abs=0)
    assert state.b_hat == b
    response = driver.trigger('reset_estimates')
    assert response.success and 'b_hat' in response.message
    _, state = driver.step()
    assert state.b_hat == b0
    assert list(state.tau_hat) == pytest.approx([b0 * initial['model.a1'],
                                                 b0 * initial['model.a2'],
                                                 b0 * initial['model.a3']], rel=1e-12)


def _commands_around_a_switch(blend_steps, switch_at, n, preset='smooth'):
    """Run the same inputs; switch to `preset` before sample `switch_at` (None: never)."""
    ros, controller, driver, client = _loop([('bumpless.steps', blend_steps)])
    try:
        out = []
        for k in range(n):
            if k == switch_at:
                result = ros.wait(client.set_parameters_atomically(
                    [Parameter('gain_preset', value=preset)])).result
                assert result.successful, result.reason
            out.append(driver.step())
        return out
    finally:
        ros.close()


def test_gain_change_is_bumpless_within_the_documented_bound():
    n, k0, blend = 120, 80, 20
    reference = _commands_around_a_switch(blend, None, n)
    abrupt = _commands_around_a_switch(0, k0, n)
    blended = _commands_around_a_switch(blend, k0, n)
    volts = [[c.voltage for c, _ in run] for run in (reference, abrupt, blended)]
    # Same inputs, same commands until the change.
    assert volts[0][:k0] == volts[1][:k0] == volts[2][:k0]
    jump_abrupt = abs(volts[1][k0] - volts[0][k0])
    jump_blended = abs(volts[2][k0] - volts[0][k0])
    # Without blending this change moves the valve at once (0.07 V here; 0.16 V median,
    # 0.31 V max on the closed loop of the nonlinear rig, see docs).
    assert jump_abrupt > 1e-3
    assert jump_blended < 1e-12  # the first step after the change is the old law's command
    # The change's share of the command (applied minus the new law's own) decays by at
    # most (u_max - u_min) / N per step, and is gone after N steps.
    bound = (2.0 - (-2.0)) / blend
    offsets = [c.u - min(max(s.u_unsaturated, -2.0), 2.0) for c, s in blended[k0:]]
    assert abs(offsets[0]) == pytest.approx(jump_abrupt, rel=1e-9)
    steps = [abs(b - a) for a, b in zip(offsets, offsets[1:])]
    assert max(steps) <= bound + 1e-12
    assert all(abs(o) < 1e-12 for o in offsets[blend:])
    print(f'gain change default -> smooth at a 2 mm lag on a sine: valve jump '
          f'{jump_abrupt:.3f} V at once, {jump_blended:.3g} V with a {blend}-step blend '
          f'(largest per-step change of the offset {max(steps):.3f} V, bound {bound:.3f} V)')


@pytest.mark.parametrize('name, value', [('limits.u_min', -4.0), ('limits.u_max', 4.0),
                                         ('watchdog.measurement_periods', 0),
                                         ('control.period', 0.02)])
def test_safety_limits_cannot_change_at_runtime(loop, name, value):
    ros, controller, driver, client = loop
    before = controller.get_parameter(name).value
    single = ros.wait(client.set_parameters([Parameter(name, value=value)])).results[0]
    atomic = ros.wait(client.set_parameters_atomically(
        [Parameter(name, value=value), Parameter('gains.c1', value=50.0)])).result
    for result in (single, atomic):
        assert not result.successful and 'read-only' in result.reason
    assert controller.get_parameter(name).value == before
    assert controller.get_parameter('gains.c1').value == 60.0  # all or nothing
    law = controller.controller.law
    assert (law.u_min, law.u_max) == (-2.0, 2.0)
    cmd, _ = driver.step()
    assert 3.0 <= cmd.voltage <= 7.0


def test_no_stroke_limit_is_a_parameter(loop):
    # The usable stroke (core.references.STROKE_MIN/MAX, the out-of-stroke fault) is a
    # constant of the code: nothing in the parameter services can move it.
    ros, _, _, client = loop
    names = ros.wait(client.list_parameters([], 0)).result.names
    assert 'limits.u_min' in names
    assert not [n for n in names if 'stroke' in n]


def test_a_baseline_controller_is_tuned_live_and_refuses_a_destabilising_gain():
    ros, controller, driver, client = _loop([('controller.type', 'bone16')])
    try:
        _, state = driver.step()
        assert state.controller == 'bone16'
        revision, hash_before = state.gains_revision, state.gains_hash
        refused = ros.wait(client.set_parameters([Parameter('bone16.lambda', value=150.0)]))
        assert not refused.results[0].successful
        assert 'bone16.lambda = 150.0 1/s is beyond' in refused.results[0].reason
        assert controller.get_parameter('bone16.lambda').value != 150.0
        _, state = driver.step()
        assert (state.gains_revision, state.gains_hash) == (revision, hash_before)
        accepted = ros.wait(client.set_parameters([Parameter('bone16.phi', value=0.2)]))
        assert accepted.results[0].successful
        _, state = driver.step()
        assert state.gains_revision == revision + 1 and state.gains_hash != hash_before
        assert controller.controller.law.gains.phi == 0.2
        # The law type itself cannot change while the node runs.
        result = ros.wait(client.set_parameters([Parameter('controller.type',
                                                           value='absmc')]))
        assert not result.results[0].successful and 'read-only' in result.results[0].reason
    finally:
        ros.close()
