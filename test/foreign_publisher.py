"""A publisher in a process of its own, for tests: any bytes on any topic, as anyone could.

    with RosHarness() as ros, ForeignPublisher(ros) as foreign:
        foreign.publish('/measurement', Measurement, [b'\\x00\\x01\\x00\\x00', ...])

:meth:`ForeignPublisher.publish` hands the payloads to the process (one JSON line on its
stdin), which publishes them raw (``publisher.publish(bytes)``, rclpy's publish of a
serialized message) on a reliable loop-QoS publisher once that has matched a subscriber, and
answers once every reader has acknowledged them; the test's executor spins meanwhile, so
the nodes under test take the messages as they come. Run as a script, this file is that
process: ``python foreign_publisher.py DOMAIN_ID``.
"""

import json
import os
import queue
import sys
import threading
import time

MATCH_TIMEOUT_S = 30.0
ACK_TIMEOUT_S = 30.0


class ForeignPublisher:
    """The test's side: starts the process on ``ros``'s domain, sends it payloads."""

    def __init__(self, ros):
        import subprocess
        self.ros = ros
        self.proc = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), str(ros.domain_id)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            env=dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id)))
        self._lines = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.sent = 0

    def _read(self):
        for line in self.proc.stdout:
            self._lines.put(line)
        self._lines.put(None)

    def publish(self, topic, msg_class, payloads, latched=False,
                timeout=MATCH_TIMEOUT_S + ACK_TIMEOUT_S + 30):
        """
        Publish ``payloads`` (bytes) on ``topic`` (absolute) from the process; spin till done.

        ``latched``: with the ready topics' QoS (transient local) instead of the loop's.
        """
        type_name = f'{msg_class.__module__.split(".")[0]}/msg/{msg_class.__name__}'
        self.proc.stdin.write(json.dumps({'topic': topic, 'type': type_name, 'latched': latched,
                                          'payloads': [p.hex() for p in payloads]}) + '\n')
        self.proc.stdin.flush()
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                assert time.monotonic() < deadline, f'the publisher process hangs on {topic}'
                self.ros.spin_for(0.02)
                continue
            assert line is not None, f'the publisher process ended (exit {self.proc.wait()})'
            answer = json.loads(line)
            assert 'error' not in answer, answer['error']
            self.sent += answer['sent']
            return answer['sent']

    def close(self):
        """End the process (it exits when its stdin closes)."""
        if self.proc.stdin and not self.proc.stdin.closed:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=15)
        except Exception:  # noqa: BLE001 - a hung process is killed
            self.proc.kill()
            self.proc.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _serve(domain_id):
    import importlib

    import rclpy
    from rclpy.duration import Duration

    from pneumatic_servo_control.ros.qos import loop_qos, ready_qos
    rclpy.init(domain_id=domain_id, args=['--ros-args', '--disable-rosout-logs'])
    node = rclpy.create_node('foreign_publisher')
    publishers = {}
    try:
        for line in sys.stdin:
            request = json.loads(line)
            package, kind, name = request['type'].split('/')
            msg_class = getattr(importlib.import_module(f'{package}.{kind}'), name)
            key = (request['topic'], request['type'], request['latched'])
            if key not in publishers:
                qos = ready_qos() if request['latched'] else loop_qos()
                publishers[key] = node.create_publisher(msg_class, request['topic'], qos)
            pub = publishers[key]
            deadline = time.monotonic() + MATCH_TIMEOUT_S
            while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.01)
            if pub.get_subscription_count() < 1:
                answer = {'error': f'no subscriber matched {request["topic"]}'}
            else:
                for payload in request['payloads']:
                    pub.publish(bytes.fromhex(payload))
                if pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                    answer = {'sent': len(request['payloads'])}
                else:
                    answer = {'error': f'{request["topic"]}: not acknowledged'}
            print(json.dumps(answer), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    _serve(int(sys.argv[1]))
