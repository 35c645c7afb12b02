"""One node: the rig driver on the IIO backend, against a fake sysfs tree.

The test plays the potentiometer (writes in_voltage0_raw) and the controller (publishes
valve_command), and watches the valve (reads out_voltage0_raw). Both converters are 12-bit
over 0-10 V, so code 2048 is the 5 V centre.
"""

import math
import os
import signal
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')

from pneumatic_servo_msgs.msg import ValveCommand  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.ros.qos import loop_qos  # noqa: E402

from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.hardware.iio import read_fake_raw, write_fake_tree  # noqa: E402
from pneumatic_servo_sim.hardware_node import RigDriver  # noqa: E402

from .rig_harness import Commander, IioRig, namespace, start_driver_process  # noqa: E402

LSB = IioRig.LSB
CENTRE_CODE = IioRig.CENTRE_CODE
code = IioRig.code


@pytest.fixture
def rig(tmp_path):
    with RosHarness() as ros:
        yield IioRig(ros, str(tmp_path))


def test_measurement_is_the_calibrated_potentiometer(tmp_path):
    with RosHarness() as ros:
        rig = IioRig(ros, str(tmp_path), **{'calibration.offset': 9.0,
                                            'calibration.scale': 0.05,
                                            'calibration.direction': -1})
        rig.set_potentiometer(code(3.0))
        n = len(rig.meas)
        assert ros.spin_until(lambda: len(rig.meas) > n + 2)
        # y = -0.05 m/V * (3.0 V - 9.0 V) ... rounded to the ADC code
        assert rig.meas[-1].position == pytest.approx(-0.05 * (code(3.0) * LSB - 9.0))
        sequences = [m.sequence for m in rig.meas]
        assert sequences == list(range(sequences[0], sequences[0] + len(sequences)))


def test_commands_are_applied_within_the_envelope(rig):
    assert rig.valve_code() == CENTRE_CODE
    rig.command(5.4)
    assert rig.valve_code() == code(5.4)
    assert rig.loop.timing.latency_ns  # each answered sample's latency was measured
    rig.command(9.5, seconds=0.02)  # beyond safety.u_max = +2 V: refused, not clipped
    assert rig.valve_code() == code(5.4)
    assert rig.loop.envelope.refused['out_of_envelope'] >= 1
    # Refused commands do not keep the valve from the command timeout.
    assert rig.ros.spin_until(lambda: rig.valve_code() == CENTRE_CODE, timeout=2.0)
    assert not rig.driver.fault_reason


def test_commands_are_clipped_to_the_valve_limits(tmp_path):
    with RosHarness() as ros:
        rig = IioRig(ros, str(tmp_path), **{'valve.u_max': 6.5})
        rig.command(6.9)  # inside the +-2 V envelope, above the valve's own limit
        assert rig.valve_code() == code(6.5)


def test_command_timeout_centres_the_valve_until_commands_return(rig):
    rig.command(5.6)
    assert rig.valve_code() == code(5.6)
    assert rig.ros.spin_until(lambda: rig.valve_code() == CENTRE_CODE, timeout=2.0)
    assert rig.loop.supervisor.command_timeouts == 1 and not rig.driver.fault_reason
    rig.command(4.5)  # not latched: the next command moves the valve again
    assert rig.valve_code() == code(4.5)


def test_soft_limit_latches_a_fault_until_reset(rig):
    rig.command(5.5)
    rig.set_potentiometer(4090)  # 0.4494 m > limits.position_max 0.445 m
    assert rig.ros.spin_until(lambda: rig.driver.fault_reason, timeout=2.0)
    assert 'soft limits' in rig.driver.fault_reason
    assert rig.valve_code() == CENTRE_CODE
    rig.command(5.5)  # ignored while latched
    assert rig.valve_code() == CENTRE_CODE
    response = rig.call('reset_fault')
    assert not response.success and 'while the driver is active' in response.message
    assert rig.transition('deactivate') and rig.valve_code() == CENTRE_CODE
    response = rig.call('reset_fault')
    assert not response.success and 'still outside' in response.message
    rig.set_potentiometer(code(5.0))
    rig.ros.spin_for(0.05)
    assert rig.driver.fault_reason  # back inside, but latched: only the reset clears it
    assert not rig.transition('activate')  # not with a fault latched
    response = rig.call('reset_fault')
    assert response.success and 'soft limits' in response.message
    assert not rig.driver.fault_reason and rig.valve_code() == CENTRE_CODE
    assert rig.transition('activate')
    n = len(rig.meas)
    assert rig.ros.spin_until(lambda: len(rig.meas) > n)
    rig.command(5.3)
    assert rig.valve_code() == code(5.3)


def test_repeated_io_errors_latch_a_fault(rig):
    rig.command(5.5)
    with open(rig.adc, 'w') as f:
        f.write('garbage\n')
    assert rig.ros.spin_until(lambda: rig.driver.fault_reason, timeout=2.0)
    assert 'I/O errors in a row' in rig.driver.fault_reason
    assert rig.valve_code() == CENTRE_CODE and rig.loop.supervisor.comm_errors >= 3


def test_a_dac_refusing_writes_latches_a_fault_while_reads_still_work(rig):
    rig.command(5.5)
    assert rig.valve_code() == code(5.5)
    # The DAC's attribute can no longer be written (a real one answers EIO), the ADC reads.
    backend = rig.driver.backend
    writable, backend._dac_fd = backend._dac_fd, os.open(rig.dac, os.O_RDONLY)
    try:
        rig.command(5.3, seconds=0.3)
    finally:
        os.close(backend._dac_fd)
        backend._dac_fd = writable
    assert 'writing the valve' in rig.driver.fault_reason
    # Said, not hidden: the centring was retried for safety.centre_retry_time, then the
    # driver stopped talking to the device (a serial board's watchdog would centre it).
    assert rig.ros.spin_until(lambda: rig.loop.supervisor.silent, timeout=2.0)
    assert 'not confirmed centred' in rig.driver.fault_reason
    assert 'all traffic to the device stopped' in rig.driver.fault_reason
    assert rig.loop.supervisor.centre_retries >= 2


def test_exception_in_the_sampling_thread_centres_the_valve(rig):
    rig.command(5.5)

    def broken():
        raise RuntimeError('ADC driver bug')
    rig.driver.backend.read_position_volts = broken
    # The fault latches (valve centred) first, then the thread ends the run: wait for both.
    assert rig.ros.spin_until(lambda: rig.driver.fault_reason and rig.driver.done, timeout=2.0)
    assert 'ADC driver bug' in rig.driver.fault_reason
    assert rig.valve_code() == CENTRE_CODE


def test_diagnostics_report_timing_and_state(rig):
    rig.command(5.2, seconds=0.3)
    assert rig.ros.spin_until(lambda: rig.diag, timeout=2.0)
    status = rig.diag[-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    for key in ('jitter_p99_ms', 'overruns', 'latency_p99_ms', 'command_timeouts', 'io_errors',
                'fault_reason', 'valve_volts'):
        assert key in values
    assert int(values['samples']) > 0 and 'iio' in status.hardware_id
    assert values['state'] == 'active' and values['refused_out_of_envelope'] == '0'
    assert values['command_publishers'] == f'{rig.ns}/controller_stand_in'


def test_diagnostics_show_a_second_commander(rig):
    intruder = rig.ros.node('intruder', namespace=rig.ns)
    intruder.create_publisher(ValveCommand, 'valve_command', loop_qos())
    n = len(rig.diag)

    def seen():
        if len(rig.diag) <= n:
            return False
        values = {kv.key: kv.value for kv in rig.diag[-1].status[0].values}
        return values['command_publisher_count'] == '2'
    assert rig.ros.spin_until(seen, timeout=10.0)
    status = rig.diag[-1].status[0]
    assert status.level == status.WARN and '2 publishers of valve_command' in status.message
    values = {kv.key: kv.value for kv in status.values}
    assert f'{rig.ns}/intruder' in values['command_publishers'].split()


def test_close_centres_the_valve(rig):
    rig.command(6.0)
    assert rig.valve_code() == code(6.0)
    rig.driver.close()
    assert rig.valve_code() == CENTRE_CODE


@pytest.mark.parametrize('params, reason', [
    ({'valve.u_min': 5.0}, 'u_min < centre < u_max'),
    ({'limits.position_min': 0.3, 'limits.position_max': 0.2}, 'position_min < position_max'),
    ({'calibration.direction': 0}, 'direction'),
    ({'command_timeout': 0.005}, 'must exceed the period'),
])
def test_inconsistent_parameters_are_refused_with_the_reason(tmp_path, params, reason):
    write_fake_tree(str(tmp_path))
    overrides = {'backend': 'iio', 'iio.root': str(tmp_path)}
    overrides.update(params)
    with RosHarness() as ros:
        with pytest.raises(ValueError, match=reason.replace('(', r'\(').replace(')', r'\)')):
            RigDriver(context=ros.context, parameter_overrides=[
                Parameter(k, value=v) for k, v in overrides.items()])


def test_live_changes_are_validated_as_a_whole(rig):
    result = rig.driver.set_parameters([Parameter('limits.position_max', value=0.001)])[0]
    assert not result.successful and 'position_min < position_max' in result.reason
    result = rig.driver.set_parameters([Parameter('limits.position_max', value=0.5)])[0]
    assert not result.successful and 'within the safety envelope' in result.reason


def test_changes_that_widen_the_rig_wait_for_inactive(rig):
    def change(name, value):
        return rig.driver.set_parameters([Parameter(name, value=value)])[0]
    # Active: narrowing the soft limits is fine, widening them or recalibrating is not.
    assert change('limits.position_max', 0.40).successful
    result = change('limits.position_max', 0.445)
    assert not result.successful and 'widens the soft limits' in result.reason
    assert 'only while the driver is inactive' in result.reason
    result = change('calibration.scale', 0.05)
    assert not result.successful and 'changes the calibration' in result.reason
    assert rig.loop.calibration.scale == 0.045 and rig.loop.supervisor.limits[1] == 0.40
    result = change('safety.u_max', 5.0)
    assert not result.successful  # read-only: never while running
    assert rig.transition('deactivate')
    assert change('limits.position_max', 0.445).successful
    assert change('calibration.scale', 0.05).successful and rig.loop.calibration.scale == 0.05


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_centres_the_valve_before_the_process_exits(tmp_path, sig):
    root = str(tmp_path)
    _, dac = write_fake_tree(root)
    with RosHarness() as ros:
        ns = namespace()
        commander = Commander(ros, ns)
        proc = start_driver_process(ros, ns, {'backend': 'iio', 'iio.root': root,
                                              'command_timeout': 1.0,
                                              'safety.max_command_age': 1.0})
        try:
            assert commander.activate(), proc.stderr.read1().decode()

            def moved():
                commander.publish(6.5)
                return read_fake_raw(dac) == code(6.5)
            assert ros.spin_until(moved, timeout=20.0), proc.stderr.read1().decode()
            proc.send_signal(sig)
            assert proc.wait(timeout=10.0) == 0, proc.stderr.read().decode()
        finally:
            if proc.poll() is None:
                proc.kill()
        assert read_fake_raw(dac) == CENTRE_CODE


def test_unsafe_commands_from_another_process_never_leave_the_envelope(tmp_path):
    # The driver is a process of its own; this process is the foreign publisher on the
    # same domain (as anyone there could be).
    root = str(tmp_path)
    _, dac = write_fake_tree(root)
    with RosHarness() as ros:
        ns = namespace()
        commander = Commander(ros, ns)
        proc = start_driver_process(ros, ns, {'backend': 'iio', 'iio.root': root,
                                              'command_timeout': 1.0,
                                              'safety.max_command_age': 1.0})
        try:
            assert commander.activate(), proc.stderr.read1().decode()
            codes = []

            def send(voltage, seconds=0.3):
                deadline = time.monotonic() + seconds
                while time.monotonic() < deadline:
                    commander.publish(voltage)
                    ros.spin_for(0.01)
                    codes.append(read_fake_raw(dac))
            def moved():  # the first command waits for discovery to match the two ends
                commander.publish(6.0)
                return read_fake_raw(dac) == code(6.0)
            assert ros.spin_until(moved, timeout=20.0), proc.stderr.read1().decode()
            for voltage in (10.0, 1e308, -1e308):
                send(voltage)
                assert proc.poll() is None, proc.stderr.read().decode()
            assert read_fake_raw(dac) == code(6.0)  # refused, not clipped: still 6 V
            for voltage in (math.inf, math.nan, -math.inf):
                # A broken commander: a fault latches, the valve centred.
                send(voltage)
                assert proc.poll() is None and read_fake_raw(dac) == CENTRE_CODE
            send(6.5)  # ignored while latched
            assert read_fake_raw(dac) == CENTRE_CODE
            assert max(codes) <= code(7.0) and min(codes) >= code(3.0)
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=10.0)
