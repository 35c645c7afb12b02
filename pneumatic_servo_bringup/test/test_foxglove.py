"""The run's Foxglove server: parameter conversions, and clients that misbehave never hurt the loop."""

import base64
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


# -- a minimal WebSocket client (RFC 6455), to misbehave as the npm client cannot --------------
def ws_connect(port, protocol='foxglove.sdk.v1'):
    sock = socket.create_connection(('127.0.0.1', port), timeout=5.0)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(f'GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                 f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                 f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {protocol}\r\n\r\n'
                 .encode())
    head = b''
    while b'\r\n\r\n' not in head:  # byte by byte: the frames after it stay in the socket
        byte = sock.recv(1)
        assert byte, f'closed during the handshake: {head!r}'
        head += byte
    assert b' 101 ' in head.split(b'\r\n')[0], head
    return sock


def ws_send(sock, payload, opcode=1):
    if isinstance(payload, str):
        payload = payload.encode()
    mask, n = os.urandom(4), len(payload)
    size = bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack('>H', n)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    sock.sendall(bytes([0x80 | opcode]) + size + mask + masked)


def ws_recv(sock):
    def exact(n):
        data = b''
        while len(data) < n:
            chunk = sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError('closed')
            data += chunk
        return data
    b0, b1 = exact(2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack('>H', exact(2))[0]
    elif n == 127:
        n = struct.unpack('>Q', exact(8))[0]
    return b0 & 0x0F, exact(n)


def subscribe_all(sock):
    """Read until the server advertises its channels; subscribe to each; return how many."""
    import json
    while True:
        opcode, data = ws_recv(sock)
        if opcode == 1:
            message = json.loads(data)
            if message.get('op') == 'advertise':
                ids = [ch['id'] for ch in message['channels']]
                ws_send(sock, json.dumps({'op': 'subscribe', 'subscriptions': [
                    {'id': i, 'channelId': c} for i, c in enumerate(ids)]}))
                return len(ids)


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
    sock = ws_connect(port)
    for text in GARBAGE_TEXT:
        ws_send(sock, text)
    ws_send(sock, os.urandom(300), opcode=2)  # binary of no known op
    ws_send(sock, b'\x02' + struct.pack('<III', 12345, 1, 3) + b'cdr' + os.urandom(40), 2)
    ws_send(sock, os.urandom(20), opcode=3)  # a reserved opcode: a protocol error
    sock.close()
    log.append('garbage')
    slow = ws_connect(port)
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    log.append(f'slow subscribed to {subscribe_all(slow)}')
    slow_sockets.append(slow)  # never read again until the run is over
    lost = ws_connect(port)
    subscribe_all(lost)
    for _ in range(50):
        ws_recv(lost)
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
                              foxglove={'port': port}, hooks=[(1, start),
                                                              (steps - 1, at_end)])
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
