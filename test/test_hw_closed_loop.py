"""The real driver, controller and reference generator against the HIL emulator process.

Real time, not lockstep (``use_sim_time`` false): ``hil_emulator`` runs the nonlinear rig
in its own process behind the serial protocol on a pty; ``rig_driver`` samples it every
10 ms; the ABSMC controller and the reference generator answer over DDS as they would on
the rig. Pass/fail is behaviour (tracking, no faults, the valve centred at the end) with
generous liveness bounds; the timing figures are measured by bench/bench_rt.py.
"""

import json
import os
import subprocess
import sys
import time
import uuid

import pytest

pytest.importorskip('serial')

from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from pneumatic_servo_bringup.graph import (CONTROL_SIDE, CONTROLLER, EVALUATOR,  # noqa: E402
                                           REFERENCE, RIG_DRIVER)
from pneumatic_servo_bringup.graph_runner import make_nodes  # noqa: E402
from pneumatic_servo_control.ros.testing import RosHarness  # noqa: E402
from pneumatic_servo_sim.hil_emulator import start_process  # noqa: E402

RUN_S = 4.0
PARAMS = {REFERENCE.name: {'ros__parameters': {'signal': 'sine', 'duration': RUN_S}},
          EVALUATOR.name: {'ros__parameters': {'window_start': 1.5, 'window_end': RUN_S}}}


def test_sine_tracks_in_real_time_on_the_emulated_rig(tmp_path):
    link, stats_file = tmp_path / 'rig_tty', tmp_path / 'driver_stats.json'
    emulator = start_process(link, '--seed', 5)
    # A namespace of its own: another graph on this host may have drawn the same domain id.
    ns = '/hw_' + uuid.uuid4().hex[:12]
    driver = None
    try:
        # The events executor, as run_node uses: it serves each message as it comes.
        with RosHarness(executor_kind='events') as ros:
            # The control side of the rig's graph, composed here.
            nodes = make_nodes(CONTROL_SIDE, PARAMS, ros.context, namespace=ns)
            for node in nodes.values():
                ros.add(node)
            controller, evaluator = nodes[CONTROLLER.name], nodes[EVALUATOR.name]
            # The driver as its own process, as it runs on the rig; a generous I/O timeout,
            # since three processes share a loaded two-core machine here.
            driver = subprocess.Popen(
                [sys.executable, '-m', RIG_DRIVER.module, '--ros-args',
                 '-r', f'__ns:={ns}',
                 '-p', 'backend:=serial', '-p', f'serial.port:={link}',
                 '-p', 'serial.timeout:=0.05', '-p', f'duration:={RUN_S + 0.5}',
                 '-p', 'start.subscribers:=3',
                 '-p', f'stats_file:={stats_file}'],
                env=dict(os.environ, ROS_DOMAIN_ID=str(ros.domain_id)),
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            # Brought up as a ROS user would (ros2 lifecycle set ... configure / activate).
            client = ros.node('lifecycle_client', namespace=ns).create_client(
                ChangeState, 'rig_driver/change_state')
            assert client.wait_for_service(timeout_sec=30.0), driver.stderr.read1()
            for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
                reply = ros.wait(client.call_async(ChangeState.Request(
                    transition=Transition(id=transition))), timeout=30.0)
                assert reply.success, driver.stderr.read1()
            started = time.monotonic()
            assert ros.spin_until(lambda: driver.poll() is not None, timeout=RUN_S + 30.0)
            wall = time.monotonic() - started
            result = evaluator.result()
            log = driver.stderr.read()
        assert driver.returncode == 0, log
        stats = json.loads(stats_file.read_text())
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
        emulator.terminate()
        emulator.wait(timeout=10.0)
    assert not stats['fault_reason'] and not controller.fault_reason
    assert stats['samples'] == round((RUN_S + 0.5) / 0.01)
    assert wall < 3 * (RUN_S + 0.5) + 10.0  # liveness only (start-up of the process included)
    assert stats['latency_samples'] > 0.9 * stats['samples']  # the controller answered them
    assert result['window_samples'] > 200
    # Measured 1.3-1.6 mm here (lockstep: about 1.1 mm; real time adds up to a sample of
    # delay, and on a loaded machine the odd late command, or a host stall's transient:
    # 19.8 mm seen once on the composed rig). The bound is for liveness: it fails a loop
    # that does not control (the sine's amplitude is 167 mm, RMSE 118 mm).
    assert result['rmse_mm'] < 50.0, (result, stats)
