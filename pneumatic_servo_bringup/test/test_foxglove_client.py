"""
Foxglove's own protocol client against the run's server, as the Foxglove app would connect.

The client is ``foxglove_client.js`` on node with Foxglove's npm packages (ws-protocol, and
the ros2msg parser and CDR reader the app uses), installed on first use into the worktree's
gitignored ``.cache/node``. Skipped, saying why, without node (or a node without WebSocket),
npm, the registry, or foxglove-sdk.
"""

import json
import math
import os
import pathlib
import shutil
import socket
import subprocess

import pytest

pytest.importorskip('rclpy')
pytest.importorskip('pneumatic_servo_msgs.msg')
pytest.importorskip('foxglove', reason='foxglove-sdk is not installed (pip install '
                    'foxglove-sdk==0.30.3)')

from pneumatic_servo_bringup.config import experiment_parameters  # noqa: E402
from pneumatic_servo_bringup.experiment import realtime_overrides, run_composed  # noqa: E402
from pneumatic_servo_bringup.graph import LOOP_TOPIC_TYPES  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
CACHE = pathlib.Path(os.environ.get('FOXGLOVE_NODE_CACHE', ROOT / '.cache' / 'node'))
CLIENT = pathlib.Path(__file__).with_name('foxglove_client.js')
NPM_PACKAGES = ('@foxglove/ws-protocol@0.8.0', '@foxglove/rosmsg@5.0.5',
                '@foxglove/rosmsg2-serialization@3.1.0')


def _installed():
    for spec in NPM_PACKAGES:
        name, _, version = spec.rpartition('@')
        package = CACHE / 'node_modules' / name / 'package.json'
        if not package.is_file() or json.loads(package.read_text())['version'] != version:
            return False
    return True


def node_command():
    """Return [node, flags...] able to run the client; skip the test saying what is missing."""
    node = shutil.which('node')
    if node is None:
        pytest.skip('node is not installed: the independent client runs on it (apt-get '
                    'install nodejs npm)')
    flags = []
    for candidate in ([], ['--experimental-websocket']):
        probe = subprocess.run([node, *candidate, '-e',
                                'process.exit(typeof WebSocket === "function" ? 0 : 1)'],
                               capture_output=True, timeout=30)
        if probe.returncode == 0:
            flags = candidate
            break
    else:
        pytest.skip('this node has no WebSocket (node >= 22, or >= 20.10 with '
                    '--experimental-websocket)')
    if not _installed():
        npm = shutil.which('npm')
        if npm is None:
            pytest.skip(f'npm is not installed: the client needs {", ".join(NPM_PACKAGES)}')
        CACHE.mkdir(parents=True, exist_ok=True)
        try:
            done = subprocess.run([npm, 'install', '--prefix', str(CACHE), '--no-audit',
                                   '--no-fund', '--no-save', *NPM_PACKAGES],
                                  capture_output=True, text=True, timeout=300)
        except subprocess.TimeoutExpired:
            pytest.skip('npm install of the client packages took over 300 s')
        if done.returncode != 0 or not _installed():
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ['']
            pytest.skip(f'npm could not install {", ".join(NPM_PACKAGES)}: {tail[0]}')
    return [node, *flags]


def _free_port():
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def test_foxglove_s_own_client_watches_the_loop_and_tunes_it():
    """A real-time run (the demo's), its server, and the client for 3 s of wall time."""
    command = node_command()
    params = experiment_parameters('sine', duration=7.0, overrides=realtime_overrides())
    port = _free_port()
    client = {}

    def start(nodes):
        client['proc'] = subprocess.Popen(
            [*command, str(CLIENT), f'ws://127.0.0.1:{port}', '3'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env=dict(os.environ, NODE_PATH=str(CACHE / 'node_modules')))

    try:
        result = run_composed(params, domain_id=unique_domain_id(), foxglove={'port': port},
                              realtime=True, hooks=[(1, start)], timeout=60.0)
        out, err = client['proc'].communicate(timeout=30)
    finally:
        if 'proc' in client and client['proc'].poll() is None:
            client['proc'].kill()
    assert out.strip(), f'the client printed nothing: {err[-2000:]}'
    seen = json.loads(out.strip().splitlines()[-1])
    figures = {key: seen[key] for key in (
        'measurement_in_window', 'counts', 'decode_errors', 'time_messages', 'parameters',
        'c1_before', 'c1_after_valid', 'hash_before', 'hash_after', 'c3_before',
        'c3_after_invalid', 'reset_estimates', 'errors')}
    print('foxglove client:', json.dumps(figures))  # pytest -s: the figures of the run

    assert result['steps'] == 700 and result['samples'] == 700
    assert seen['subprotocol'] == 'foxglove.sdk.v1'
    assert set(seen['channels']) == {f'/{topic}' for topic in LOOP_TOPIC_TYPES}
    for topic, channel in seen['channels'].items():
        assert channel['encoding'] == 'cdr' and channel['schemaEncoding'] == 'ros2msg'
        assert channel['schemaName'] == LOOP_TOPIC_TYPES[topic.lstrip('/')]
        assert channel['schemaBytes'] > 0
    # Decoded with the advertised schema, by the app's own reader.
    assert seen['decode_errors'] == 0 and not seen['errors'], seen['errors']
    assert seen['measurement_in_window'] >= 50
    first = seen['first_measurement']
    assert 0.0 < first['position'] < 0.5 and first['sequence'] >= 1
    assert seen['time_messages'] > 0
    assert seen['parameters'] > 20  # the controller's (and rclpy's own)
    # A valid gain set is applied: the law's gains hash changes.
    assert seen['c1_before'] == 60.0 and seen['c1_after_valid'] == 50.0
    assert seen['hash_after'] and seen['hash_after'] != seen['hash_before']
    # One that violates Theorem 1 is refused with the node's reason; the value stays.
    assert seen['c3_before'] == 0.03 and seen['c3_after_invalid'] == 0.03
    refusals = [s for s in seen['statuses'] if 'gains.c3' in s]
    assert refusals and 'det Q' in refusals[0] and 'must be > 0' in refusals[0], seen['statuses']
    assert {'/absmc_controller/reset_fault', '/absmc_controller/reset_estimates'} <= \
        set(seen['services'])
    assert seen['reset_estimates'] == {'success': True, 'message': seen['reset_estimates'][
        'message']}
    assert math.isfinite(result['rmse_mm'])
