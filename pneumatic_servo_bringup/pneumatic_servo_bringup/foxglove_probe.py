"""
A minimal Foxglove WebSocket client on the standard library, for the tests and the benchmark.

    python -m pneumatic_servo_bringup.foxglove_probe PORT

connects to ws://127.0.0.1:PORT (subprotocol ``foxglove.sdk.v1``), subscribes to every
channel the server advertises, prints ``subscribed N`` once it has, then reads until the
server closes and prints ``messages M`` (message-data frames received). It reads as fast as
it can, a subscribed app at its best; the Foxglove app itself is tested with Foxglove's own
client (``test_foxglove_client``). The functions let a test misbehave as no real client
does (garbage frames, never reading, resetting the connection). RFC 6455 framing: client
frames masked, no fragmentation, no extensions.
"""

import base64
import json
import os
import socket
import struct
import sys

SUBPROTOCOL = 'foxglove.sdk.v1'
TEXT, BINARY = 1, 2
MESSAGE_DATA = 1  # the server's binary opcode of a channel message


def connect(port, host='127.0.0.1', protocol=SUBPROTOCOL, timeout=5.0):
    """Open a WebSocket to the server; return the socket after the handshake."""
    sock = socket.create_connection((host, port), timeout=timeout)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(f'GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n'
                 f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                 f'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: {protocol}\r\n\r\n'
                 .encode())
    head = b''
    while b'\r\n\r\n' not in head:  # byte by byte: the frames after it stay in the socket
        byte = sock.recv(1)
        if not byte:
            raise ConnectionError(f'closed during the handshake: {head!r}')
        head += byte
    if b' 101 ' not in head.split(b'\r\n')[0]:
        raise ConnectionError(f'handshake refused: {head.splitlines()[0]!r}')
    return sock


def send(sock, payload, opcode=TEXT):
    """Send one masked frame (text for a str)."""
    if isinstance(payload, str):
        payload = payload.encode()
    mask, n = os.urandom(4), len(payload)
    if n < 126:
        size = bytes([0x80 | n])
    elif n < 1 << 16:
        size = bytes([0x80 | 126]) + struct.pack('>H', n)
    else:
        size = bytes([0x80 | 127]) + struct.pack('>Q', n)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    sock.sendall(bytes([0x80 | opcode]) + size + mask + masked)


def _exact(sock, n):
    data = bytearray()
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError('closed by the server')
        data += chunk
    return bytes(data)


def receive(sock):
    """Return (opcode, payload) of the next frame from the server (unmasked)."""
    b0, b1 = _exact(sock, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack('>H', _exact(sock, 2))[0]
    elif n == 127:
        n = struct.unpack('>Q', _exact(sock, 8))[0]
    return b0 & 0x0F, _exact(sock, n)


def subscribe_all(sock):
    """Read until the server advertises its channels, subscribe to each; return how many."""
    while True:
        opcode, data = receive(sock)
        if opcode != TEXT:
            continue
        message = json.loads(data)
        if message.get('op') == 'advertise':
            ids = [channel['id'] for channel in message['channels']]
            send(sock, json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': i, 'channelId': c} for i, c in enumerate(ids)]}))
            return len(ids)


def main(argv=None):
    """Subscribe to everything and count until the server closes (see the module)."""
    port = int((argv or sys.argv[1:])[0])
    sock = connect(port, timeout=30.0)
    print(f'subscribed {subscribe_all(sock)}', flush=True)
    count = 0
    try:
        while True:
            opcode, data = receive(sock)
            if opcode == 8:  # close
                break
            if opcode == BINARY and data[:1] == bytes([MESSAGE_DATA]):
                count += 1
    except (ConnectionError, OSError):
        pass
    print(f'messages {count}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
