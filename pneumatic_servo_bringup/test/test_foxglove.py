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


class _Base:
    def __init__(self, subscribed=True):
        self.sent, self.subscribed = [], subscribed

    def log(self, cdr, stamp):
        self.sent.append(stamp)

    def has_sinks(self):
        return self.subscribed


def _message(k, nanosec=5):  # the CDR header, then header.stamp = (k s, nanosec)
    return ('topic', bytes(4) + struct.pack('<iI', k, nanosec) + bytes(8), None)


def test_lockstep_thinning_sends_at_most_one_message_per_gap(monkeypatch):
    from pneumatic_servo_bringup import foxglove_live
    clock = iter([0, 10, 40, 99, 100, 150, 250])
    monkeypatch.setattr(foxglove_live.time, 'monotonic_ns', lambda: next(clock))
    base, latest = _Base(), [0]
    sink = foxglove_live._Sink(base, latest, min_gap_ns=100)
    for k in range(7):
        sink(_message(k))
    assert base.sent == [5, 4_000_000_005, 6_000_000_005]  # at 0, 100 and 250 ns
    assert latest == [6_000_000_005]  # the server's time follows every message
    every = _Base()
    sink = foxglove_live._Sink(every, [0])
    for k in range(3):
        sink(_message(k, 0))
    assert len(every.sent) == 3
    sink(('topic', b'short', None))  # a payload too short for a stamp: dropped, no raise


def test_a_message_built_for_listeners_is_asked_for_only_when_watched_and_due(monkeypatch):
    from pneumatic_servo_bringup import foxglove_live
    now = [0]
    monkeypatch.setattr(foxglove_live.time, 'monotonic_ns', lambda: now[0])
    base = _Base(subscribed=False)
    sink = foxglove_live._Sink(base, [0], min_gap_ns=100)
    assert not sink.wanted()  # nobody subscribed: the node need not build it
    base.subscribed = True
    assert sink.wanted()
    sink(_message(1))
    now[0] = 50
    assert not sink.wanted()  # not due: it would not be sent
    now[0] = 100
    assert sink.wanted()


def test_taps_share_a_publisher_and_count_as_their_wanted_says():
    from pneumatic_servo_bringup import publisher_tap
    from rclpy.qos import DurabilityPolicy

    class Handle:
        def get_subscription_count(self):
            return 0

    class Publisher:
        handle = Handle()
        qos_profile = type('Q', (), {'durability': DurabilityPolicy.VOLATILE})()

        def __init__(self):
            self.published = []

        def publish(self, msg):
            self.published.append(msg)

        def get_subscription_count(self):
            return 0

    pub, first, second, watched = Publisher(), [], [], [False]
    tap_a = publisher_tap.install(pub, first.append, 'a', wanted=lambda: watched[0])
    assert pub.get_subscription_count() == 0  # the only tap is not watching
    watched[0] = True
    assert pub.get_subscription_count() == 1
    tap_b = publisher_tap.install(pub, second.append, 'b')
    pub.publish(b'cdr')
    assert first == [('a', b'cdr', None)] and second == [('b', b'cdr', None)]
    assert pub.published == []  # DDS had no subscriber: not published
    publisher_tap.remove(pub, tap_b)
    watched[0] = False
    assert pub.get_subscription_count() == 0
    publisher_tap.remove(pub, tap_a)
    assert 'publish' not in pub.__dict__ and pub.get_subscription_count() == 0


def test_a_port_in_use_is_refused_in_one_line():
    import rclpy
    from rclpy.context import Context
    from pneumatic_servo_bringup.foxglove_live import FoxgloveLive
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    try:
        with socket.socket() as busy:
            busy.bind(('127.0.0.1', 0))
            busy.listen()
            port = busy.getsockname()[1]
            with pytest.raises(RuntimeError, match=f'cannot serve on 127.0.0.1:{port}'):
                FoxgloveLive(context, [], sim_time=True, port=port)
    finally:
        rclpy.try_shutdown(context=context)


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
    params = experiment_parameters('sine', duration=20.0)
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

    steps = 2000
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


def _ask_rig(port, seen):
    """Connect; note the channels, services and every parameter name the server lists."""
    import json
    sock = connect(port)
    send(sock, json.dumps({'op': 'getParameters', 'parameterNames': [], 'id': 'all'}))
    while 'parameters' not in seen or 'services' not in seen or 'channels' not in seen:
        opcode, data = receive(sock)
        if opcode != 1:
            continue
        message = json.loads(data)
        if message['op'] == 'advertise':
            seen['channels'] = sorted(c['topic'] for c in message['channels'])
        elif message['op'] == 'advertiseServices':
            seen['services'] = sorted(s['name'] for s in message['services'])
        elif message['op'] == 'parameterValues' and message.get('id') == 'all':
            seen['parameters'] = {p['name']: p.get('value') for p in message['parameters']}
    sock.close()


def test_the_rig_runner_serves_the_driver_and_the_controller():
    pytest.importorskip('serial')
    from pneumatic_servo_bringup.rig import rig_parameters, run_rig
    from pneumatic_servo_sim.hil_emulator import HilEmulator, make_board
    port, seen, threads = _free_port(), {}, []
    namespace = '/rig_' + os.urandom(6).hex()

    def on_started(nodes):
        threads.append(threading.Thread(target=_ask_rig, args=(port, seen), daemon=True))
        threads[0].start()

    with HilEmulator(make_board(seed=3)) as emulator:
        params = rig_parameters(signal_name='sine', duration=2.0, driver={
            'serial.port': emulator.port, 'serial.timeout': 0.05})
        result = run_rig(params, namespace=namespace, domain_id=unique_domain_id(),
                         timeout=40.0, on_started=on_started, foxglove={'port': port})
    threads[0].join(5.0)
    assert not result['stats']['fault_reason'] and not result['controller_fault']
    assert seen['channels'] == sorted(f'{namespace}/{t}' for t in (
        'controller_state', 'measurement', 'reference', 'tracking_error', 'valve_command'))
    assert seen['services'] == [f'{namespace}/absmc_controller/reset_estimates',
                                f'{namespace}/absmc_controller/reset_fault',
                                f'{namespace}/rig_driver/reset_fault']
    parameters = seen['parameters']
    assert parameters[f'{namespace}/absmc_controller.gains.c1'] == 60.0
    assert parameters[f'{namespace}/rig_driver.serial.port'] == emulator.port
    assert parameters[f'{namespace}/rig_driver.serial.timeout'] == 0.05
