"""Fail-safe behaviour of the controller, each fault injected: silence, bad samples, saturation."""

import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')
pytest.importorskip('std_srvs')
pytest.importorskip('pneumatic_servo_sim')

from pneumatic_servo_msgs.msg import ControllerState, Measurement, Reference  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.controller_node import AbsmcControllerNode  # noqa: E402
from pneumatic_servo_control.ros.loop_driver import LoopDriver  # noqa: E402
from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402
from pneumatic_servo_control.ros.stamps import stamp_to_ns  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_control.schema.controller import preset_values  # noqa: E402
from pneumatic_servo_sim.plant_node import PlantSimulator  # noqa: E402


#: Watchdog of the node under test, periods: 0.2 s, long against a loaded machine's stalls
#: between two driver steps (5 periods fired spuriously under load) and short for a test.
WATCHDOG_PERIODS = 20


@pytest.fixture
def loop():
    with RosHarness() as ros:
        controller = ros.add(AbsmcControllerNode(context=ros.context, parameter_overrides=[
            Parameter('watchdog.measurement_periods', value=WATCHDOG_PERIODS)]))
        # The carriage 1 mm off a reference at rest at mid-stroke.
        yield ros, controller, LoopDriver(ros, offset=0.001)


def test_no_measurement_for_n_periods_centres_the_valve_and_latches(loop):
    ros, controller, driver = loop
    ros.spin_for(0.5)  # not armed before the first measurement (the plant may wait)
    assert not controller.fault_reason
    for _ in range(3):
        # The node's silence counts from when it took the last measurement, which is after
        # it was sent: the wait measured from before the send can never be shorter.
        start = time.monotonic()
        assert not driver.step().command.fault
    sent = len(driver.commands)
    assert ros.spin_until(lambda: len(driver.commands) > sent, timeout=2.0)
    waited = time.monotonic() - start
    cmd = driver.commands[-1]
    assert cmd.fault and cmd.voltage == 5.0 and cmd.u == 0.0
    assert waited >= WATCHDOG_PERIODS * 0.01  # never early; how late is load (bench's job)
    assert 'no measurement' in controller.fault_reason
    # Latched: a measurement arriving again is answered with the valve at centre.
    cmd = driver.step().command
    assert cmd.fault and cmd.voltage == 5.0
    assert driver.states[-1].fault and 'no measurement' in driver.states[-1].fault_reason
    # Cleared on request; the loop resumes.
    response = driver.trigger('reset_fault')
    assert response.success and 'no measurement' in response.message
    cmd = driver.step().command
    assert not cmd.fault and cmd.voltage != 5.0
    assert not driver.states[-1].fault
    # The watchdog counts again from the reset: silence latches it again.
    sent = len(driver.commands)
    assert ros.spin_until(lambda: len(driver.commands) > sent, timeout=2.0)
    assert driver.commands[-1].fault and driver.commands[-1].voltage == 5.0


def test_reset_fault_without_a_fault_changes_nothing(loop):
    _, controller, driver = loop
    driver.step()
    response = driver.trigger('reset_fault')
    assert response.success and response.message == 'no fault latched'
    assert not driver.step().command.fault


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf, 0.6, -0.05])
def test_bad_measurement_latches_until_reset(loop, bad):
    _, controller, driver = loop
    for _ in range(3):
        driver.step()
    cmd = driver.step(position=bad).command
    assert cmd.fault and cmd.voltage == 5.0
    for _ in range(3):  # good samples do not clear it
        cmd = driver.step().command
        assert cmd.fault and cmd.voltage == 5.0
    assert 'not finite or outside the stroke' in driver.states[-1].fault_reason
    assert driver.trigger('reset_fault').success
    cmd = driver.step().command
    assert not cmd.fault and math.isfinite(cmd.voltage) and cmd.voltage != 5.0
    # After the reset the controller restarted at the measured position, estimates initial.
    b0 = 1.0 / preset_values('default')['model.g']
    assert driver.states[-1].b_hat == b0
    assert abs(driver.states[-1].position_estimate - 0.226) < 1e-3
    assert controller.faults == 1
    assert driver.step(position=bad).command.fault  # and the next one latches again


class SaturationRig:
    """Controller and the real plant node (linear model) in lockstep; a step reference."""

    def __init__(self, ros, controller_overrides, duration):
        self.ros = ros
        self.node = ros.node('reference_driver')
        self.states = []
        self.ref_pub = self.node.create_publisher(Reference, 'reference', loop_qos())
        self.node.create_subscription(Measurement, 'measurement', self._on_measurement,
                                      loop_qos())
        self.node.create_subscription(ControllerState, 'controller_state', self.states.append,
                                      loop_qos())
        self.controller = ros.add(AbsmcControllerNode(context=ros.context, parameter_overrides=[
            Parameter(n, value=v) for n, v in controller_overrides.items()]))
        self.plant = ros.add(PlantSimulator(context=ros.context, parameter_overrides=[
            Parameter('model', value='linear'), Parameter('duration', value=duration),
            Parameter('lockstep.expected_subscribers', value=2),
            Parameter('initial_position', value=0.225), Parameter('seed', value=1)]))

    @staticmethod
    def reference(t):
        return 0.225 if t < 0.5 else 0.4  # 175 mm: seconds at a small valve opening

    def _on_measurement(self, msg):
        t = stamp_to_ns(msg.header.stamp) / 1e9
        self.ref_pub.publish(Reference(position=self.reference(t), time=t, header=msg.header))

    def run(self, timeout=60.0):
        assert self.ros.spin_until(lambda: self.plant.done, timeout=timeout)
        self.ros.spin_until(lambda: len(self.states) >= self.plant.k, timeout=2.0)
        assert self.plant.missed_answers == 0
        return self.states


RADII = {'adaptation.tau1_radius': 0.2, 'adaptation.tau2_radius': 2.0,
         'adaptation.tau3_radius': 0.01}


@pytest.mark.parametrize('options', [
    {},  # default: frozen while saturated (b_hat projected, leakage)
    {'adaptation.freeze_on_saturation': False, **RADII},  # adapting, projected
], ids=['freeze', 'project'])
def test_saturated_valve_for_seconds_does_not_wind_up_and_recovers(options):
    # +-0.05 V: the linear plant's 1.2 m/s per volt gives 60 mm/s, so the 175 mm step
    # keeps the valve saturated for about 3 s.
    limits = {'limits.u_min': -0.05, 'limits.u_max': 0.05}
    with RosHarness() as ros:
        rig = SaturationRig(ros, {**limits, **options}, duration=9.0)
        states = rig.run()
    t = [stamp_to_ns(s.header.stamp) / 1e9 for s in states]
    sat = [s.saturated for s in states]
    during = [i for i, ti in enumerate(t) if 0.6 <= ti < 3.0]
    assert all(sat[i] for i in during)  # the valve cannot follow: saturated for seconds
    values = preset_values('default')
    b_min, b_max = values['adaptation.b_min'], values['adaptation.b_max']
    b0 = 1.0 / values['model.g']
    tau0 = [b0 * values[f'model.a{i}'] for i in (1, 2, 3)]
    first = during[0]
    if not options:  # frozen: not a single update while saturated
        assert all(states[i].b_hat == states[first].b_hat for i in during)
        assert all(list(states[i].tau_hat) == list(states[first].tau_hat) for i in during)
    else:  # adapting all along, but inside the configured bounds
        assert any(list(states[i].tau_hat) != list(states[first].tau_hat) for i in during)
        for i in (1, 2, 3):
            radius = options[f'adaptation.tau{i}_radius']
            assert all(abs(s.tau_hat[i - 1] - tau0[i - 1]) <= radius * (1 + 1e-12)
                       for s in states)
    assert all(b_min <= s.b_hat <= b_max for s in states)
    drift = [max(abs(s.tau_hat[i] - tau0[i]) for s in states) for i in range(3)]
    spread = max(abs(s.b_hat - b0) for s in states)
    # Recovery: back on the reference once it is reachable. (The valve still touches the
    # +-0.05 V limits: the law's own switching term c4 = 0.08 V is larger than them.)
    tail = [i for i, ti in enumerate(t) if ti >= 7.0]
    err = max(abs(states[i].measured_position - states[i].reference_position) for i in tail)
    assert err < 1e-3
    print(f'{options or "freeze"}: saturated {sum(sat) * 0.01:.2f} s of 9 s; '
          f'max |tau_hat - tau_hat0| {[f"{d:.3g}" for d in drift]}, max |b_hat - b_hat0| '
          f'{spread:.3g} (b_hat0 {b0:.3g}); error in the last 2 s {err * 1e3:.3f} mm')
