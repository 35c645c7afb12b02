"""The serial line protocol: codec (pure), and the host backend against the board emulator."""

import time

import pytest

from pneumatic_servo_sim.hardware import serial_protocol as proto


def test_crc_is_ccitt_false():
    assert proto.crc16(b'123456789') == 0x29B1  # the published check value
    assert proto.encode(proto.READ, 17) == b'R 17*EA45\n'  # the example of the docs


def test_frames_round_trip():
    for frame_type, fields in [(proto.HELLO, (1, 100, 5_000_000)), (proto.READ, (0,)),
                               (proto.WRITE, (65535, 7_250_000)), (proto.POSITION, (3, -12, 1)),
                               (proto.ERROR, (0, proto.ERR_CRC))]:
        frame = proto.decode(proto.encode(frame_type, *fields))
        assert frame == proto.Frame(frame_type, fields)


@pytest.mark.parametrize('line, error', [
    (b'R 17*EA46', proto.ChecksumError),       # one bit of the CRC wrong
    (b'R 18*EA45', proto.ChecksumError),       # the body changed under the CRC
    (b'R 17', proto.ProtocolError),            # no checksum
    (b'R 17*EA4', proto.ProtocolError),        # short checksum
    (b'R 17*ZZZZ', proto.ProtocolError),       # not hex
])
def test_bad_frames_are_rejected(line, error):
    with pytest.raises(error):
        proto.decode(line)


def _framed(body):
    return body + b'*%04X' % proto.crc16(body)


@pytest.mark.parametrize('body', [b'X 1', b'R', b'R 1 2', b'W 1 5.0', b'R \xff'])
def test_well_checksummed_nonsense_is_rejected(body):
    with pytest.raises(proto.ProtocolError) as info:
        proto.decode(_framed(body))
    assert not isinstance(info.value, proto.ChecksumError)


@pytest.mark.parametrize('body', [
    b'R +1', b'W 1 2_500_000', b'R\t1', b'W 1 \t5000000', b'R 1\t', b'W 1\t5000000', b'R 01', b'R -0', b'R  1', b'R 1 ',
    b' R 1', b'r 1', b'W 1 5e6', b'W 1 5000000.0', b'R \xd9\xa1',
])
def test_non_canonical_numbers_and_spacing_are_rejected(body):
    with pytest.raises(proto.ProtocolError, match='canonical|upper-case word'):
        proto.decode(_framed(body))


@pytest.mark.parametrize('line', [
    b'R 6882*0x29',  # the CRC of 'R 6882' is 0x0029: right value, wrong form
    b'R 17*ea45', b'R 17*+EA4', b'R 17* EA4', b'R 17*EA_4', b'R 17*EA45 ', b'R 17*0XEA45',
])
def test_a_checksum_in_another_form_is_rejected(line):
    with pytest.raises(proto.ProtocolError, match='four upper-case hex digits'):
        proto.decode(line)


@pytest.mark.parametrize('body, problem', [
    (b'R 65536', 'seq = 65536 is outside 0..65535'),
    (b'R -1', 'seq = -1 is outside'),
    (b'P 70000 4000000 0', 'seq = 70000'),
    (b'P 1 4000000 2', 'bits that version 1 does not define'),
    (b'A 1 5000000 129', 'bits that version 1 does not define'),
    (b'A 1 10000001 0', 'applied_uV = 10000001 is outside 0..10000000'),
    (b'E 1 7', 'code = 7 is outside 1..6'),
    (b'W 1 9999999999', 'valve_uV = 9999999999 is outside'),
    (b'HELLO', 'HELLO frame has 0 fields'),
])
def test_fields_out_of_their_range_are_rejected(body, problem):
    with pytest.raises(proto.ProtocolError, match=problem):
        proto.decode(_framed(body))


def test_an_acknowledgement_must_report_the_requested_voltage():
    proto.check_applied(proto.WRITE, 3, 5_250_000, 5_250_000 + proto.DAC_RESOLUTION_UV)
    with pytest.raises(proto.ProtocolError, match='5400000 uV applied, not the 5250000'):
        proto.check_applied(proto.WRITE, 3, 5_250_000, 5_400_000)


def test_line_buffer_splits_frames_and_resynchronises_after_noise():
    buffer = proto.LineBuffer()
    a, b = proto.encode(proto.READ, 1), proto.encode(proto.READ, 2)
    assert buffer.feed(a[:3]) == []
    assert buffer.feed(a[3:] + b) == [a[:-1], b[:-1]]
    assert buffer.feed(b'\x00' * 200) == []  # noise with no newline: dropped
    assert buffer.feed(b'garbage\n' + a) == [a[:-1]]  # the noise's end, then a good frame
    assert buffer.dropped == 1


def test_version_check():
    assert proto.check_hello_reply(proto.Frame(proto.HELLO, (proto.PROTOCOL_VERSION, 7))) == 7
    with pytest.raises(proto.VersionError):
        proto.check_hello_reply(proto.Frame(proto.HELLO, (proto.PROTOCOL_VERSION + 1, 7)))
    with pytest.raises(proto.VersionError):
        proto.check_hello_reply(proto.Frame(proto.ERROR, (0, proto.ERR_VERSION)))


# -- host backend against the emulated board (pty in this process) ------------------------

pytest.importorskip('serial')

from pneumatic_servo_sim.hardware.backend import BackendError  # noqa: E402
from pneumatic_servo_sim.hardware.serial_backend import SerialBackend  # noqa: E402
from pneumatic_servo_sim.hil_emulator import HilEmulator, make_board  # noqa: E402


@pytest.fixture
def board():
    board = make_board(seed=1, initial_position=0.2)
    with HilEmulator(board) as emulator:
        board.port = emulator.port
        yield board


def _backend(board, **kwargs):
    kwargs.setdefault('timeout', 0.2)
    backend = SerialBackend(board.port, **kwargs)
    backend.open()
    return backend


def test_backend_reads_the_potentiometer_and_drives_the_valve(board):
    backend = _backend(board)
    try:
        assert backend.board_id == board.board_id
        # 0.2 m through the emulator's default characteristic, 22.2 V/m: 4.44 V
        assert backend.read_position_volts() == pytest.approx(0.2 * 10 / 0.45, abs=0.01)
        assert backend.write_valve_volts(5.25) == pytest.approx(5.25)
        assert board.valve_volts == pytest.approx(5.25)
        assert backend.safe() == pytest.approx(5.0) and board.valve_volts == 5.0
    finally:
        backend.close()


def test_backend_refuses_a_board_of_another_version(board):
    board.version = proto.PROTOCOL_VERSION + 1
    with pytest.raises(BackendError, match='version'):
        _backend(board)


def test_backend_rejects_a_reply_with_a_bad_checksum(board):
    backend = _backend(board)
    try:
        board.corrupt_replies = 1
        with pytest.raises(BackendError, match='checksum'):
            backend.read_position_volts()
        assert backend.read_position_volts() > 0.0  # the next exchange is fine again
    finally:
        backend.close()


def test_board_rejects_a_request_with_a_bad_checksum(board):
    backend = _backend(board)
    try:
        reply = board.handle(b'W 5 9000000*0000')
        assert proto.decode(reply) == proto.Frame(proto.ERROR, (0, proto.ERR_CRC))
        assert board.valve_volts == 5.0  # nothing applied
        assert board.bad_frames == 1
    finally:
        backend.close()


def test_silent_board_times_out_and_late_replies_are_skipped(board):
    backend = _backend(board, timeout=0.02)
    try:
        board.silent = True
        with pytest.raises(BackendError, match='no reply'):
            backend.read_position_volts()
        board.silent = False
        # A reply to the timed-out request may still be in flight; it must not be taken
        # for the answer to this one.
        backend._send(proto.encode(proto.READ, (backend._seq + 1) % proto.SEQ_MODULO))
        backend._seq = (backend._seq + 1) % proto.SEQ_MODULO
        assert backend.write_valve_volts(5.5) == pytest.approx(5.5)
        assert backend.stale_replies == 1
    finally:
        backend.close()


def test_board_watchdog_centres_the_valve_when_the_host_goes_quiet(board):
    backend = _backend(board, board_watchdog=0.05)
    try:
        backend.write_valve_volts(5.2)
        time.sleep(0.15)
        board.advance()
        assert board.valve_volts == 5.0 and board.watchdog_trips == 1
        backend.read_position_volts()
        assert backend.board_watchdog_trips == 1  # reported in the status bits
    finally:
        backend.close()


def test_board_refuses_requests_before_the_handshake():
    board = make_board(seed=1)
    reply = board.handle(proto.encode(proto.WRITE, 1, 8_000_000), now=board._t)
    assert proto.decode(reply) == proto.Frame(proto.ERROR, (1, proto.ERR_NO_HELLO))
    assert board.valve_volts == 5.0


# -- pipelined command writes (the driver's command path) -----------------------------------

def test_pipelined_write_returns_at_once_and_the_next_request_checks_its_ack(board):
    backend = _backend(board, pipelined_writes=True)
    try:
        assert not backend.write_confirmed
        assert backend.write_valve_volts(5.25) == pytest.approx(5.25)  # what was sent
        assert backend.read_position_volts() > 0.0  # collects the A first, then R
        assert backend.applied_volts == pytest.approx(5.25)
        assert board.valve_volts == pytest.approx(5.25)
        assert backend.take_write_error() is None
        assert backend.write_valve_volts(5.5) == pytest.approx(5.5)
        assert backend.safe() == pytest.approx(5.0)  # centring waits for its own ack
        assert board.valve_volts == 5.0 and backend.take_write_error() is None
    finally:
        backend.close()


def test_a_refused_pipelined_write_is_reported_once(board):
    backend = _backend(board, pipelined_writes=True)
    try:
        backend.write_valve_volts(10.5)  # the board refuses it (RANGE)
        assert backend.read_position_volts() > 0.0  # the read itself is fine
        error = backend.take_write_error()
        assert isinstance(error, BackendError) and 'error 4' in str(error)
        assert backend.take_write_error() is None
        assert board.valve_volts == 5.0  # nothing applied
    finally:
        backend.close()


def test_a_lost_pipelined_ack_is_reported_and_the_link_recovers(board):
    backend = _backend(board, pipelined_writes=True, timeout=0.02)
    try:
        board.silent = True
        backend.write_valve_volts(5.3)
        time.sleep(0.05)
        board.silent = False
        assert backend.read_position_volts() > 0.0
        assert 'no reply to W' in str(backend.take_write_error())
        assert board.valve_volts == pytest.approx(5.3)  # heard and obeyed, answer lost
    finally:
        backend.close()
