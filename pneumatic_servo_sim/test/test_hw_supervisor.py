"""The driver's fault policy and its valve output, on a fake backend (no ROS, no waiting)."""

import math

import pytest

from pneumatic_servo_sim.hardware.backend import BackendError
from pneumatic_servo_sim.hardware.supervisor import FaultSupervisor
from pneumatic_servo_sim.hardware.valve_output import ValveOutput

from .fake_io import FakeBackend, MS, RecordingLog

CENTRE = 5.1  # the rig's null, off the nominal 5 V so the offset shows
TIMEOUT = 50 * MS


def _supervisor(max_errors=3, limits=(0.005, 0.445)):
    backend = FakeBackend(centre=CENTRE)
    valve = ValveOutput(backend, CENTRE, 3.0, 7.0)
    latched = []
    supervisor = FaultSupervisor(valve, max_errors=max_errors, command_timeout_ns=TIMEOUT,
                                 limits=limits, log=RecordingLog(),
                                 on_latch=lambda: latched.append(True))
    return supervisor, backend, latched


# -- the valve output -----------------------------------------------------------------------

def test_commands_are_applied_about_the_rig_null_and_clipped_to_the_limits():
    backend = FakeBackend(centre=CENTRE)
    valve = ValveOutput(backend, CENTRE, 3.0, 7.0, nominal_centre=5.0)
    valve.command(5.5)
    assert backend.writes == [pytest.approx(5.6)] and valve.volts == pytest.approx(5.6)
    valve.command(9.5)
    valve.write(1.0)
    assert backend.writes[1:] == [7.0, 3.0]
    valve.centre_valve()
    assert backend.valve == CENTRE == valve.volts


def test_close_centres_then_releases_the_device_and_reports_a_failed_centring():
    backend = FakeBackend(centre=CENTRE)
    valve = ValveOutput(backend, CENTRE, 3.0, 7.0)
    valve.command(6.0)
    assert valve.close() is None
    assert backend.valve == CENTRE and backend.closed and valve.closed
    backend = FakeBackend(centre=CENTRE)
    backend.write_error = 'DAC gone'
    error = ValveOutput(backend, CENTRE, 3.0, 7.0).close()
    assert isinstance(error, BackendError) and 'DAC gone' in str(error) and backend.closed


def test_valve_limits_that_do_not_bracket_the_centre_are_refused():
    with pytest.raises(ValueError, match='u_min < centre < u_max'):
        ValveOutput(FakeBackend(), 5.0, 5.0, 7.0)


# -- the latch ------------------------------------------------------------------------------

def test_a_fault_centres_the_valve_and_keeps_its_first_reason():
    supervisor, backend, latched = _supervisor()
    supervisor.valve.command(6.0)
    supervisor.latch('first')
    supervisor.latch('second')
    assert supervisor.fault_reason == 'first' and supervisor.faults == 1
    assert backend.valve == CENTRE and latched == [True]
    assert supervisor.log.said('error', 'fault latched, valve to centre: first')


def test_a_fault_whose_centring_fails_says_so():
    supervisor, backend, _ = _supervisor()
    backend.write_error = 'no acknowledgement'
    supervisor.latch('position beyond the limits')
    assert supervisor.fault_reason == ('position beyond the limits (and centring the valve '
                                       'failed: no acknowledgement; retrying)')


def test_reset_is_refused_while_outside_the_limits_and_clears_the_fault_inside():
    supervisor, _, _ = _supervisor()
    assert supervisor.reset(0.5) == (True, 'no fault latched')
    supervisor.latch('soft limits')
    ok, message = supervisor.reset(0.45)
    assert not ok and 'still outside' in message and 'fault kept: soft limits' in message
    assert not supervisor.reset(math.nan)[0]
    supervisor.command_applied()
    assert supervisor.reset(0.2) == (True, 'fault cleared: soft limits')
    assert not supervisor.fault_reason and supervisor.stale  # centred until the next command


# -- I/O errors -----------------------------------------------------------------------------

def test_failed_reads_latch_only_when_they_come_in_a_row():
    supervisor, _, _ = _supervisor(max_errors=3)
    for _ in range(2):
        supervisor.read_failed(BackendError('timeout'))
    supervisor.read_succeeded()
    for _ in range(2):
        supervisor.read_failed(BackendError('timeout'))
    assert not supervisor.fault_reason and supervisor.comm_errors == 4
    supervisor.read_failed(BackendError('timeout'))
    assert supervisor.fault_reason == '3 I/O errors in a row, last: timeout'


def test_failed_writes_are_counted_apart_from_reads():
    # A device that answers every read but refuses every write must latch.
    supervisor, _, _ = _supervisor(max_errors=2)
    for _ in range(2):
        supervisor.read_succeeded()
        supervisor.write_failed(BackendError('ERR range'))
    assert supervisor.fault_reason == '2 I/O errors in a row writing the valve, last: ERR range'


def test_late_acknowledgements_end_a_run_of_failed_writes():
    supervisor, _, _ = _supervisor(max_errors=2)
    supervisor.unconfirmed_writes(BackendError('refused'), acknowledged=0)
    supervisor.unconfirmed_writes(None, acknowledged=1)  # the device confirmed one since
    supervisor.unconfirmed_writes(BackendError('refused'), acknowledged=1)
    assert not supervisor.fault_reason and supervisor.comm_errors == 2
    supervisor.unconfirmed_writes(None, acknowledged=1)  # no progress: the run goes on
    supervisor.unconfirmed_writes(BackendError('refused'), acknowledged=1)
    assert 'writing the valve' in supervisor.fault_reason


# -- position and commands ------------------------------------------------------------------

@pytest.mark.parametrize('position', [0.0, 0.4494, math.nan, math.inf])
def test_a_position_outside_the_soft_limits_latches(position):
    supervisor, backend, _ = _supervisor()
    supervisor.valve.command(5.5)
    supervisor.supervise(position, t_ns=0)
    assert 'outside the soft limits [0.005, 0.445] m' in supervisor.fault_reason
    assert backend.valve == CENTRE


def test_live_limits_are_read_at_each_check():
    supervisor, _, _ = _supervisor()
    supervisor.limits = (0.1, 0.2)
    supervisor.supervise(0.3, t_ns=0)
    assert '[0.1, 0.2] m' in supervisor.fault_reason


def test_no_command_for_the_timeout_centres_the_valve_once_until_the_next_command():
    supervisor, backend, _ = _supervisor()
    supervisor.supervise(0.2, t_ns=10 * TIMEOUT)  # no command ever: nothing to time out
    assert supervisor.command_timeouts == 0 and not backend.writes
    supervisor.command_arrived(0)
    supervisor.valve.command(5.4)
    supervisor.command_applied()
    supervisor.supervise(0.2, t_ns=TIMEOUT)  # exactly the timeout: still fresh
    assert backend.valve == pytest.approx(5.5) and not supervisor.stale
    supervisor.supervise(0.2, t_ns=TIMEOUT + 1)
    supervisor.supervise(0.2, t_ns=TIMEOUT + 2)
    assert backend.valve == CENTRE and supervisor.stale and supervisor.command_timeouts == 1
    assert not supervisor.fault_reason  # not a fault
    assert supervisor.log.said('warning', 'no valve command for 0.05 s')
    supervisor.command_arrived(TIMEOUT + 3)
    supervisor.command_applied()
    assert not supervisor.stale and supervisor.commands == 2


def test_a_failed_centring_on_timeout_counts_as_a_write_error():
    supervisor, backend, _ = _supervisor(max_errors=1)
    supervisor.command_arrived(0)
    supervisor.command_applied()
    backend.write_error = 'link down'
    supervisor.supervise(0.2, t_ns=TIMEOUT + 1)
    assert supervisor.command_timeouts == 1
    assert supervisor.fault_reason.startswith('1 I/O errors in a row writing the valve')
