"""The serial backend against a misbehaving board: every transaction ends, BackendError or success.

The emulated board (a pty served by a thread of this process) is switched into each fault
of ``hil_faults.py`` in turn, then into a seeded random mix of all of them. A transaction
runs in a worker thread, so that a hang fails the test instead of stalling the suite; the
bound on how long one may take is a liveness bound (seconds, against a 20 ms timeout: the
floods below never stop by themselves, so a read that waited for the line to go quiet would
never end). How long they really take is ``bench/bench_serial_link.py``'s.
"""

import random
import threading
import time

import pytest

pytest.importorskip('serial')

from pneumatic_servo_sim.hardware import serial_protocol as proto  # noqa: E402
from pneumatic_servo_sim.hardware.backend import BackendError  # noqa: E402
from pneumatic_servo_sim.hardware.serial_backend import SerialBackend  # noqa: E402
from pneumatic_servo_sim.hil_emulator import HilEmulator, make_board  # noqa: E402

TIMEOUT = 0.02
LIVENESS = 5.0  # s: a transaction that has not ended by then hangs


@pytest.fixture
def board():
    board = make_board(seed=4, initial_position=0.2)
    with HilEmulator(board) as emulator:
        board.port = emulator.port
        yield board
        board.flooding = False


@pytest.fixture
def backend(board):
    backend = SerialBackend(board.port, timeout=TIMEOUT, handshake_timeout=0.5)
    backend.open()
    yield backend
    backend.close()


def run(transaction):
    """Run one transaction; return what it returned or the BackendError it raised."""
    outcome = {}

    def target():
        try:
            outcome['value'] = transaction()
        except BackendError as exc:
            outcome['value'] = exc
        except BaseException as exc:  # noqa: B902 (anything else is the failure sought)
            outcome['other'] = exc

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(LIVENESS)
    assert not worker.is_alive(), 'the transaction hangs'
    assert 'other' not in outcome, f'not a BackendError: {outcome["other"]!r}'
    return outcome['value']


def failure(transaction, match):
    """Run a transaction that must fail with a BackendError matching ``match``."""
    value = run(transaction)
    assert isinstance(value, BackendError), f'succeeded: {value!r}'
    assert match in str(value), str(value)
    return value


def recovers(backend, tries=4):
    """Whether a read succeeds again within ``tries`` reads."""
    return any(not isinstance(run(backend.read_position_volts), BackendError)
               for _ in range(tries))


@pytest.mark.parametrize('switch, value, match', [
    ('silent', True, 'no reply'),
    ('drop_replies', 1, 'no reply'),
    ('drop_requests', 1, 'no reply'),
    ('stale_replies', 1, 'no reply'),
    ('corrupt_replies', 1, 'checksum'),
    ('truncate_replies', 1, 'no reply'),
    ('garbage', b'\x00\xff+1 2_500_000\t*0x29\n', 'bad reply'),
    ('status_bits', 0x80, 'does not define'),
])
def test_a_fault_fails_the_transaction_and_the_link_recovers(board, backend, switch, value,
                                                            match):
    setattr(board, switch, value)
    failure(backend.read_position_volts, match)
    setattr(board, switch, type(value)())  # off again (False, 0 or b'')
    assert recovers(backend)
    if switch == 'stale_replies':
        assert backend.stale_replies >= 1


def test_a_reply_behind_a_flood_of_stale_frames_is_found(board):
    backend = SerialBackend(board.port, timeout=0.5)  # the flood is decoded, not raced
    backend.open()
    try:
        board.flood = 64
        assert 3.0 < run(backend.read_position_volts) < 6.0
        assert backend.stale_replies == 64
    finally:
        backend.close()


def test_an_endless_flood_cannot_hold_a_read_past_its_deadline(board, backend):
    board.silent = True
    board.flooding = True  # stale frames as fast as the backend drains them, no reply
    failure(backend.read_position_volts, 'no reply')
    assert board.flooding and backend.stale_replies > 0  # the deadline ended it, not the flood
    failure(backend.safe, 'no reply')
    board.flooding = board.silent = False
    assert recovers(backend)


def test_an_endless_flood_cannot_hold_the_handshake_past_its_timeout(board):
    board.silent = True
    board.flooding = True
    backend = SerialBackend(board.port, timeout=TIMEOUT, handshake_timeout=0.3)
    failure(backend.open, 'no answer to HELLO within 0.3 s')
    assert board.flooding
    backend.close()


def test_garbage_during_the_handshake_is_skipped_until_the_answer(board):
    board.garbage = b'\x00junk \t+1 *0x29\n' * 20
    backend = SerialBackend(board.port, timeout=TIMEOUT, handshake_timeout=0.5)
    try:
        assert run(backend.open) is None and backend.board_id == board.board_id
    finally:
        backend.close()


def test_an_acknowledgement_of_another_voltage_is_an_error(board, backend):
    board.wrong_ack_uv = 200_000  # the board reports 0.2 V off what it was asked
    failure(lambda: backend.write_valve_volts(5.25), 'not the 5250000 uV requested')
    failure(backend.safe, 'acknowledged C')
    backend.pipelined_writes = True
    assert run(lambda: backend.write_valve_volts(5.5)) == 5.5  # sent; its ack comes later
    assert not isinstance(run(backend.read_position_volts), BackendError)
    assert 'acknowledged W' in str(backend.take_write_error())
    board.wrong_ack_uv = 0
    assert run(lambda: backend.write_valve_volts(5.5)) == 5.5
    assert run(backend.safe) == pytest.approx(5.0)
    assert backend.take_write_error() is None


@pytest.mark.parametrize('dac_bits, accepted', [(16, True), (8, False)])
def test_an_acknowledgement_is_checked_within_the_dac_resolution(board, backend, dac_bits,
                                                                  accepted):
    board.dac_bits = dac_bits  # the board applies (and reports) the nearest DAC code
    value = run(lambda: backend.write_valve_volts(5.123457))
    if accepted:  # 16 bits: within 76 uV of the request
        assert value == pytest.approx(5.123457, abs=proto.DAC_RESOLUTION_UV * 1e-6)
    else:  # 8 bits: 39 mV steps, another voltage than the one asked for
        assert isinstance(value, BackendError) and 'acknowledged W' in str(value)


def test_a_voltage_that_cannot_be_sent_is_a_backend_error(backend):
    for volts in (float('nan'), float('inf'), -float('inf'), 1e308):
        failure(lambda: backend.write_valve_volts(volts), 'cannot')


def test_random_faults_end_every_transaction_with_success_or_a_backend_error(board, backend):
    rng = random.Random(20261216)
    board.chaos = (random.Random(7), 0.4)
    transactions = (backend.read_position_volts, backend.safe,
                    lambda: backend.write_valve_volts(rng.uniform(4.0, 6.0)))
    outcomes = {'ok': 0, 'failed': 0}
    for count in range(1, 201):
        backend.pipelined_writes = rng.random() < 0.5
        if rng.random() < 0.03:
            board.flooding = not board.flooding
        if rng.random() < 0.03:
            board.silent = not board.silent
        started = time.monotonic()
        value = run(rng.choice(transactions))
        assert time.monotonic() - started < LIVENESS
        outcomes['failed' if isinstance(value, BackendError) else 'ok'] += 1
        backend.take_write_error()
    assert count == 200 and outcomes['ok'] > 30 and outcomes['failed'] > 30, outcomes
    board.chaos, board.flooding, board.silent = None, False, False
    assert recovers(backend, tries=6)
