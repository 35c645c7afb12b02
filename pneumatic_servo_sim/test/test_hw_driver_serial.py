"""One node: the rig driver on the serial backend, against the board emulator in real time.

The emulator (a pty served by a thread of this process, the nonlinear rig behind it) is
the device; the test plays the controller and reads the board's valve voltage directly.
"""

import signal
import threading
import time

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs')
pytest.importorskip('serial')

from action_msgs.msg import GoalStatus  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.hardware import serial_protocol as proto  # noqa: E402
from pneumatic_servo_sim.hardware.backend import BackendError  # noqa: E402
from pneumatic_servo_sim.hardware_node import RigDriver  # noqa: E402
from pneumatic_servo_sim.hil_emulator import HilEmulator, make_board  # noqa: E402

from .rig_harness import Commander, namespace, SerialRig, start_driver_process  # noqa: E402


@pytest.fixture
def make_rig():
    rigs = []
    with RosHarness() as ros:
        def make(initial_position=0.225, board=None, activate=True, **params):
            rig = SerialRig(ros, board or make_board(seed=2, initial_position=initial_position),
                            activate=activate, **params)
            rigs.append(rig)
            return rig
        yield make
        for rig in rigs:
            rig.close()


def test_commands_reach_the_valve_and_the_carriage_moves(make_rig):
    rig = make_rig()
    start = rig.meas[-1].position
    assert start == pytest.approx(0.225, abs=1e-3)
    rig.command(6.0, seconds=0.3)
    assert rig.board.valve_volts == pytest.approx(6.0)
    assert rig.meas[-1].position > start + 0.01  # +1 V (past the dead band): towards B
    assert rig.loop.supervisor.comm_errors == 0 and rig.loop.timing.latency_ns


def test_command_timeout_centres_the_valve(make_rig):
    rig = make_rig()
    rig.command(4.6)
    assert rig.board.valve_volts == pytest.approx(4.6)
    assert rig.ros.spin_until(lambda: rig.board.valve_volts == 5.0, timeout=2.0)
    assert rig.loop.supervisor.command_timeouts == 1 and not rig.driver.fault_reason
    assert rig.board.watchdog_trips == 0  # the driver centred it, not the board's watchdog


def test_soft_limit_centres_the_valve_and_latches(make_rig):
    rig = make_rig(initial_position=0.25, **{'limits.position_max': 0.3})
    rig.command(5.6, seconds=3.0, until=lambda: rig.driver.fault_reason)
    assert 'soft limits' in rig.driver.fault_reason
    assert rig.board.valve_volts == 5.0
    rig.command(5.6, seconds=0.1)
    assert rig.board.valve_volts == 5.0  # commands are ignored while latched
    assert rig.transition('deactivate')
    assert not rig.call('reset_fault').success  # the carriage is still beyond 0.3 m
    assert rig.driver.set_parameters([Parameter('limits.position_max', value=0.445)])[0].successful
    assert rig.call('reset_fault').success
    assert rig.transition('activate')
    rig.ros.spin_for(0.05)
    rig.command(4.8, seconds=0.1)
    assert rig.board.valve_volts == pytest.approx(4.8)


def test_lost_link_latches_a_fault_and_centres_the_valve(make_rig):
    rig = make_rig(**{'serial.timeout': 0.02})
    rig.command(5.4)
    rig.board.silent = True  # the board hears (and obeys) but its replies are lost
    assert rig.ros.spin_until(lambda: rig.driver.fault_reason, timeout=3.0)
    assert 'I/O errors in a row' in rig.driver.fault_reason
    # The fault is known before its centring frame is out (the board obeys it unanswered).
    assert rig.ros.spin_until(lambda: rig.board.valve_volts == 5.0, timeout=1.0)


def test_refused_command_writes_count_as_io_errors(make_rig):
    # The command path does not wait for the board's acknowledgement; a refusal must still
    # be seen (at the next request) and counted.
    rig = make_rig()
    reply = rig.board._reply

    def refuse_writes(line, now):
        frame = proto.decode(line)
        if frame.type == proto.WRITE:
            return proto.encode(proto.ERROR, frame.fields[0], proto.ERR_RANGE)
        return reply(line, now)

    rig.board._reply = refuse_writes
    rig.command(5.5, seconds=0.3, until=lambda: rig.driver.fault_reason)
    assert rig.loop.supervisor.comm_errors >= 3
    assert rig.board.valve_volts == 5.0  # never applied
    # Every read is answered, yet the refused writes alone latch the fault.
    assert 'writing the valve' in rig.driver.fault_reason
    assert rig.driver.position == pytest.approx(0.225, abs=2e-3)


def test_occasional_refused_writes_do_not_latch(make_rig):
    # Refusals with acknowledged writes between them are counted, not a fault.
    rig = make_rig()
    reply = rig.board._reply
    writes = []

    def refuse_every_other_write(line, now):
        frame = proto.decode(line)
        if frame.type == proto.WRITE:
            writes.append(frame)
            if len(writes) % 2:
                return proto.encode(proto.ERROR, frame.fields[0], proto.ERR_RANGE)
        return reply(line, now)

    rig.board._reply = refuse_every_other_write
    rig.command(5.3, seconds=0.4)
    assert len(writes) >= 10 and rig.loop.supervisor.comm_errors >= 4
    assert not rig.driver.fault_reason


def test_board_watchdog_centres_the_valve_when_the_driver_stops_talking(make_rig):
    rig = make_rig(**{'serial.board_watchdog': 0.05})
    rig.command(5.4)
    hang = threading.Event()

    def hung_read():  # the host hangs (no frame at all is sent, not even the centring C)
        hang.wait(5.0)
        raise BackendError('released')
    # On a loaded machine a stall before the hang can already trip the 50 ms watchdog.
    trips = rig.board.watchdog_trips
    rig.driver.backend.read_position_volts = hung_read
    try:
        time.sleep(0.3)
        rig.board.advance()
        assert rig.board.valve_volts == 5.0 and rig.board.watchdog_trips >= trips + 1
    finally:
        hang.set()


def test_driver_refuses_a_board_of_another_version():
    board = make_board(seed=2)
    board.version = proto.PROTOCOL_VERSION + 1
    with HilEmulator(board) as emulator, RosHarness() as ros:
        driver = ros.add(RigDriver(context=ros.context, parameter_overrides=[
            Parameter('serial.port', value=emulator.port)]))
        assert driver.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert 'version' in driver.refusal and driver.backend is None
        assert driver._state_machine.current_state[1] == 'unconfigured'


def test_the_board_watchdog_cannot_be_off_while_active(make_rig):
    rig = make_rig(activate=False, **{'serial.board_watchdog': 0.0})
    assert rig.transition('configure')
    assert not rig.transition('activate')
    assert 'serial.board_watchdog = 0' in rig.driver.refusal
    assert rig.state() == 'inactive' and rig.board.valve_volts == 5.0


def test_calibrate_action_finds_the_range_on_the_emulated_rig(make_rig):
    board = make_board(seed=3, initial_position=0.05, pot_offset=0.5, pot_gain=20.0)
    # Soft limits beyond the B-end stop: the carriage rests there after the calibration.
    rig = make_rig(board=board, **{'calibration.drive': 0.8, 'safety.position_max': 0.46,
                                   'limits.position_max': 0.46})
    rig.command(5.2, seconds=0.05)
    accepted, _, _, _ = rig.calibrate()
    assert not accepted  # not while active
    assert rig.transition('deactivate')
    accepted, feedback, result, status = rig.calibrate()
    assert accepted and status == GoalStatus.STATUS_SUCCEEDED, result
    assert result.success and not rig.driver.fault_reason
    phases = [f.phase for f in feedback]
    assert phases[0] == 'to_a_end' and 'to_b_end' in phases and phases[-1] == 'done'
    values = {name: rig.driver.get_parameter(name).value
              for name in ('calibration.offset', 'calibration.scale', 'calibration.direction')}
    lsb = 20.0 * 0.45 / 4096
    assert values['calibration.offset'] == pytest.approx(0.5, abs=2 * lsb)
    assert values['calibration.scale'] == pytest.approx(1 / 20.0, rel=2e-3)
    assert values['calibration.direction'] == 1
    assert (result.offset, result.scale, result.direction) == (
        values['calibration.offset'], values['calibration.scale'], 1)
    assert rig.board.valve_volts == 5.0  # centred at the end
    assert rig.transition('activate')
    n = len(rig.meas)
    assert rig.ros.spin_until(lambda: len(rig.meas) > n + 2)
    assert rig.meas[-1].position == pytest.approx(0.45, abs=1e-3)  # now in metres
    assert not rig.driver.fault_reason


def test_cancelled_calibration_centres_the_valve(make_rig):
    rig = make_rig(**{'calibration.drive': 0.8})
    assert rig.transition('deactivate')
    accepted, feedback, result, status = rig.calibrate(
        cancel_when=lambda fb: len(fb) >= 3 and rig.board.valve_volts != 5.0)
    assert accepted and status == GoalStatus.STATUS_CANCELED
    assert not result.success and 'cancelled' in result.message
    assert rig.board.valve_volts == 5.0 and not rig.driver.calibrating
    assert not rig.driver.fault_reason


def test_close_centres_the_valve(make_rig):
    rig = make_rig()
    rig.command(5.7)
    assert rig.board.valve_volts == pytest.approx(5.7)
    rig.driver.close()
    assert rig.board.valve_volts == 5.0 and rig.board.watchdog_trips == 0


def test_exception_in_the_sampling_thread_centres_the_valve(make_rig):
    rig = make_rig()
    rig.command(4.4)

    def broken():
        raise RuntimeError('firmware answered nonsense')
    rig.driver.backend.read_position_volts = broken
    assert rig.ros.spin_until(lambda: rig.driver.fault_reason, timeout=2.0)
    assert 'firmware answered nonsense' in rig.driver.fault_reason
    # The fault is known before its centring frame is out: wait for that (10 ms periods).
    assert rig.ros.spin_until(lambda: rig.board.valve_volts == 5.0, timeout=1.0)


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_centres_the_valve_before_the_process_exits(sig):
    board = make_board(seed=2)
    with HilEmulator(board) as emulator, RosHarness() as ros:
        ns = namespace()
        commander = Commander(ros, ns)
        proc = start_driver_process(ros, ns, {
            'serial.port': emulator.port, 'serial.timeout': 0.5,
            'io.max_consecutive_errors': 20,  # the emulator shares this process: load
            # The board's watchdog long enough not to be what centres the valve here.
            'command_timeout': 1.0, 'serial.board_watchdog': 10.0,
            'safety.max_command_age': 1.0})
        try:
            assert commander.activate(), proc.stderr.read1().decode()

            def moved():
                commander.publish(5.3)
                return board.valve_volts == pytest.approx(5.3)
            assert ros.spin_until(moved, timeout=20.0), proc.stderr.read1().decode()
            proc.send_signal(sig)
            assert proc.wait(timeout=10.0) == 0, proc.stderr.read().decode()
        finally:
            if proc.poll() is None:
                proc.kill()
        # The driver centred it (the board's watchdog did not trip).
        assert board.valve_volts == 5.0 and board.watchdog_trips == 0


def test_lifecycle_transitions_and_the_valve_at_each(make_rig):
    rig = make_rig(activate=False)
    board = rig.board
    assert rig.state() == 'unconfigured' and not board.hello  # nothing opened yet
    assert rig.transition('configure')
    assert rig.state() == 'inactive' and board.hello and board.valve_volts == 5.0
    rig.ros.spin_for(0.1)
    assert not rig.meas  # sampled, not published while inactive
    assert rig.transition('activate') and rig.state() == 'active'
    assert rig.ros.spin_until(lambda: rig.meas)
    rig.command(5.6)
    assert board.valve_volts == pytest.approx(5.6)
    assert rig.transition('deactivate') and rig.state() == 'inactive'
    assert board.valve_volts == 5.0
    rig.command(5.6, seconds=0.05, stamp=rig.meas[-1].header.stamp)
    assert board.valve_volts == 5.0 and rig.loop.envelope.refused['inactive'] > 0
    assert rig.transition('activate')
    n = len(rig.meas)
    assert rig.ros.spin_until(lambda: len(rig.meas) > n)
    rig.command(4.7)
    assert board.valve_volts == pytest.approx(4.7)
    assert rig.transition('deactivate') and rig.transition('cleanup')
    assert rig.state() == 'unconfigured' and board.valve_volts == 5.0
    assert rig.driver.backend is None
    assert rig.transition('configure') and rig.transition('activate')  # again, from scratch
    n = len(rig.meas)
    assert rig.ros.spin_until(lambda: len(rig.meas) > n)
    rig.command(5.3)
    assert board.valve_volts == pytest.approx(5.3)
    assert rig.transition('deactivate') and rig.transition('cleanup')
    assert rig.transition('shutdown') and rig.state() == 'finalized'
    assert board.valve_volts == 5.0


def test_an_error_in_a_transition_centres_the_valve_and_closes_the_device(make_rig):
    rig = make_rig()
    rig.command(5.6)
    assert rig.board.valve_volts == pytest.approx(5.6)

    def broken():
        raise RuntimeError('transition bug')
    rig.loop.deactivate = broken  # on_deactivate raises
    assert not rig.transition('deactivate')
    assert rig.state() == 'unconfigured'  # through errorprocessing
    assert rig.board.valve_volts == 5.0 and rig.driver.backend is None
