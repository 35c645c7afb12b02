"""The run's Foxglove server: parameter conversions, and clients that misbehave never hurt the loop."""

import math
import os
import socket
import struct
import threading

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs.msg')
fox = pytest.importorskip('foxglove', reason='foxglove-sdk is not installed (pip install '
                          'foxglove-sdk==0.30.3)')

from pneumatic_servo_bringup import foxglove_params  # noqa: E402
from pneumatic_servo_bringup.foxglove_probe import connect, receive, send  # noqa: E402
from pneumatic_servo_bringup.foxglove_probe import subscribe_all  # noqa: E402
from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.experiment import run_composed  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402


# -- parameters as the protocol carries them -----------------------------------------------------
def test_names_are_foxglove_bridges():
    assert foxglove_params.full_name('/absmc_controller', 'gains.c1') == \
        '/absmc_controller.gains.c1'
    assert foxglove_params.split_name('/rig/rig_driver.serial.timeout') == \
        ('/rig/rig_driver', 'serial.timeout')
    for bad in ('gains.c1', '/absmc_controller', '/absmc_controller.', 'nonsense'):
        with pytest.raises(ValueError, match='not a parameter name'):
            foxglove_params.split_name(bad)


def test_a_double_keeps_its_float_hint_and_comes_back_as_a_double():
    out = foxglove_params.to_foxglove(fox, '/n.gains.c1', ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=60.0))
    assert out.type == fox.ParameterType.Float64 and out.get_value() == 60.0
    msg = foxglove_params.from_foxglove('/n.gains.c1', 50, ParameterType.PARAMETER_DOUBLE)
    assert msg.name == 'gains.c1' and msg.value.type == ParameterType.PARAMETER_DOUBLE
    assert msg.value.double_value == 50.0
    arr = foxglove_params.to_foxglove(fox, '/n.a', ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0, 2.0]))
    assert arr.type == fox.ParameterType.Float64Array and arr.get_value() == [1.0, 2.0]


@pytest.mark.parametrize('value, kind, match', [
    ('abc', ParameterType.PARAMETER_DOUBLE, 'not a number'),
    (True, ParameterType.PARAMETER_DOUBLE, 'not a number'),
    (2.5, ParameterType.PARAMETER_INTEGER, 'not an integer'),
    (1, ParameterType.PARAMETER_BOOL, 'not true or false'),
    (3, ParameterType.PARAMETER_STRING, 'not a string'),
    ([1.0, 'x'], ParameterType.PARAMETER_DOUBLE_ARRAY, 'not a number'),
    (None, ParameterType.PARAMETER_DOUBLE, 'cannot be unset'),
])
def test_a_value_of_the_wrong_type_is_refused_naming_the_parameter(value, kind, match):
    with pytest.raises(ValueError, match=match) as info:
        foxglove_params.from_foxglove('/absmc_controller.gains.c1', value, kind)
    assert '/absmc_controller.gains.c1' in str(info.value)


def test_lockstep_thinning_sends_at_most_one_message_per_gap(monkeypatch):
    from pneumatic_servo_bringup import foxglove_live
    clock = iter([0, 10, 40, 99, 100, 150, 250])
    monkeypatch.setattr(foxglove_live.time, 'monotonic_ns', lambda: next(clock))
    sent, latest = [], [0]
    append = foxglove_live._sink(lambda cdr, t: sent.append(t), latest, min_gap_ns=100)
    for k in range(7):  # CDR header, then header.stamp = (k s, 5 ns)
        append(('topic', bytes(4) + struct.pack('<iI', k, 5) + bytes(8), None))
    assert sent == [5, 4_000_000_005, 6_000_000_005]  # at 0, 100 and 250 ns
    assert latest == [6_000_000_005]  # the server's time follows every message
    every = []
    append = foxglove_live._sink(lambda cdr, t: every.append(t), [0])
    for k in range(3):
        append(('topic', bytes(4) + struct.pack('<iI', k, 0) + bytes(8), None))
    assert len(every) == 3
    append(('topic', b'short', None))  # a payload too short for a stamp: dropped, no raise


# -- clients that misbehave ---------------------------------------------------------------------
GARBAGE_TEXT = [
    '{not json',
    '{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999999}]}',
    '{"op": "setParameters", "parameters": [{"name": "/absmc_controller.gains.c1", '
    '"value": "abc"}, {"name": "nonsense", "value": 1}, {"name": '
    '"/absmc_controller.no_such_parameter", "value": 1.0}], "id": "x"}',
    '{"op": "getParameters", "parameterNames": ["junk", "/nobody.x"], "id": "y"}',
    '{"op": "callService"}',
]


def misbehave(port, slow_sockets, log):
    """Garbage, a slow reader and a lost connection, one after the other (a thread)."""
    raw = socket.create_connection(('127.0.0.1', port), timeout=5.0)  # not even HTTP
    raw.sendall(b'\x00\xffgarbage\r\n\r\n' + os.urandom(256))
    raw.close()
    log.append('raw')
    sock = connect(port)
    for text in GARBAGE_TEXT:
        send(sock, text)
    send(sock, os.urandom(300), opcode=2)  # binary of no known op
    send(sock, b'\x02' + struct.pack('<III', 12345, 1, 3) + b'cdr' + os.urandom(40), 2)
    send(sock, os.urandom(20), opcode=3)  # a reserved opcode: a protocol error
    sock.close()
    log.append('garbage')
    slow = connect(port)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    log.append(f'slow subscribed to {subscribe_all(slow)}')
    slow_sockets.append(slow)  # never read again until the run is over
    lost = connect(port)
    subscribe_all(lost)
    for _ in range(5):
        receive(lost)
    lost.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
    lost.close()  # a reset, as when a laptop's Wi-Fi goes
    log.append('lost')


def test_clients_that_misbehave_never_stall_or_change_the_loop():
    """
    Garbage, a slow client and a lost connection during a lockstep run.

    Each step waits for the controller's answer, so a stall would show as a missed answer
    (1 s without an answer) and any change of the loop in its figures: the run with the
    server and its clients must be that without a server, bit for bit.
    """
    params = experiment_parameters('sine', duration=30.0)
    params['plant_simulator']['ros__parameters']['model'] = 'linear'
    port = _free_port()
    slow_sockets, log, done = [], [], {}
    threads = []

    def start(nodes):
        thread = threading.Thread(target=misbehave, args=(port, slow_sockets, log))
        thread.start()
        threads.append(thread)

    def at_end(nodes):  # the clients have done their worst by now (milliseconds' work)
        threads[0].join(5.0)
        done['k_scenario'] = None if threads[0].is_alive() else 'finished'
        done['c1'] = nodes['absmc_controller'].get_parameter('gains.c1').value

    steps = 3000
    try:
        served = run_composed(params, domain_id=unique_domain_id(),
                              foxglove={'port': port, 'lockstep_rate_hz': 0},  # all
                              hooks=[(1, start), (steps - 1, at_end)])
    finally:
        for thread in threads:
            thread.join(10.0)
        for sock in slow_sockets:
            sock.close()
    plain = run_composed(params, domain_id=unique_domain_id())
    assert log[:3] == ['raw', 'garbage', 'slow subscribed to 6'] and log[3] == 'lost', log
    assert done == {'k_scenario': 'finished', 'c1': 60.0}, done
    assert served['steps'] == steps and served['missed_answers'] == 0
    assert served['controller_steps'] == steps and served['samples'] == steps
    for key in ('rmse_mm', 'max_abs_error_mm', 'window_samples', 'steps'):
        assert served[key] == plain[key], key
    assert math.isfinite(served['rmse_mm'])


def _free_port():
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]
