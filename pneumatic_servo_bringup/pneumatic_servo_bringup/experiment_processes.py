"""
The experiment's processes mode: each node of the loop as its own process, as ``ros2 run``.

``run_processes`` starts the installed executables with one parameter file, follows the
evaluator's answers, and stops the nodes (a recorder process last) once the plant is done.
"""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

from pneumatic_servo_bringup.graph import RECORDER, SIMULATED, SIMULATOR
from pneumatic_servo_control.schema import tree
import yaml

#: The evaluator's output, relative (what the processes-mode runner follows).
EVALUATOR_TOPIC = 'tracking_error'


def executable_path(package, executable):
    """Installed executable of a package, where `ros2 run` looks for it (lib/<package>/)."""
    from ament_index_python.packages import get_package_prefix
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(f'{path} not found: is the workspace built and sourced?')
    return str(path)


class _EvaluatorProgress:
    """
    Follow the evaluator's answers in processes mode, to stop it only once it has caught up.

    The evaluator is the one node the lockstep plant does not wait for: on a loaded machine
    its process can run behind the plant, and stopped when the plant is done it would never
    answer the last samples (nor would a recorder see their tracking errors). A raw
    subscription to ``tracking_error`` in this process tells how far it has got.
    """

    def __init__(self, domain_id):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from pneumatic_servo_control.ros.qos import loop_qos
        from pneumatic_servo_control.ros.raw_subscription import (DroppedMessages,
                                                                  subscribe_decoded)
        from pneumatic_servo_msgs.msg import TrackingError
        self._rclpy = rclpy
        self.context = Context()
        kwargs = {} if domain_id is None else {'domain_id': int(domain_id)}
        rclpy.init(context=self.context, args=['--ros-args', '--disable-rosout-logs'],
                   **kwargs)
        self.node = rclpy.create_node('_run_experiment_progress', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.last_ns = -1

        def on_error(msg):
            self.last_ns = max(self.last_ns, msg.stamp_ns)

        self.dropped_messages = DroppedMessages(self.node.get_logger())
        subscribe_decoded(self.node, TrackingError, EVALUATOR_TOPIC, on_error, loop_qos(),
                          self.dropped_messages)

    def spin(self, seconds):
        """Serve the subscription for up to ``seconds`` (s)."""
        self.executor.spin_once(timeout_sec=seconds)

    def wait_for(self, stamp_ns, patience=5.0):
        """Spin until an answer stamped ``stamp_ns`` or later came, or none for ``patience``."""
        last, since = self.last_ns, time.monotonic()
        while self.last_ns < stamp_ns and time.monotonic() - since < patience:
            self.spin(0.05)
            if self.last_ns != last:
                last, since = self.last_ns, time.monotonic()
        return self.last_ns >= stamp_ns

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def run_processes(params_file, result_file, stats_file, domain_id=None, timeout=600.0,
                  log_dir=None, bag_dir=None, on_progress=None):
    """
    Run each node as its own process (the installed executables); return the figures.

    With ``bag_dir`` a recorder process (``record``) starts first and records the run there;
    the parameters must then gate the loop on it (``experiment.gate_processes``, ``record``).
    It is stopped last, after the nodes, and takes what is still queued before it closes
    the bag.
    ``on_progress(stamp_ns)``: called with the stamp of the evaluator's latest answer.
    Ctrl-C (KeyboardInterrupt) stops every process the same way, then propagates.
    """
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(int(domain_id))
    procs = {}
    logs = {}
    commands = {}
    if bag_dir is not None:
        commands[RECORDER.name] = [
            sys.executable, executable_path(RECORDER.package, RECORDER.executable), '-o',
            str(bag_dir), '--confirm-publishers', '--use-sim-time', '--ros-args',
            '--disable-rosout-logs']
    for node in SIMULATED.nodes:
        # Through this interpreter: the script's own shebang may name another Python
        # (an apt install builds with /usr/bin/python3) without this one's packages.
        commands[node.name] = [sys.executable, executable_path(node.package, node.executable),
                               '--ros-args', '--params-file', str(params_file),
                               '--disable-rosout-logs']
    progress = _EvaluatorProgress(domain_id)
    try:
        for name, cmd in commands.items():
            out = subprocess.DEVNULL
            if log_dir is not None:
                logs[name] = open(pathlib.Path(log_dir) / f'{name}.log', 'w')
                out = logs[name]
            procs[name] = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
        start = time.monotonic()
        plant_name = SIMULATED.plant_node.name
        plant = procs[plant_name]
        while plant.poll() is None:
            if time.monotonic() - start > timeout:
                raise RuntimeError(f'the run did not finish within {timeout:g} s of wall time')
            for name, proc in procs.items():
                if proc.poll() not in (None, 0):
                    raise RuntimeError(f'{name} exited with code {proc.returncode}'
                                       + (f'; see {log_dir}/{name}.log' if log_dir else ''))
            progress.spin(0.01)
            if on_progress is not None and progress.last_ns >= 0:
                on_progress(progress.last_ns)
        wall = time.monotonic() - start
        if plant.returncode != 0:
            raise RuntimeError(f'{plant_name} exited with code {plant.returncode}')
        # Stop the evaluator only once it has answered the plant's last sample (it runs open
        # loop, possibly behind): on its progress, not after a guessed wall time.
        with open(stats_file) as f:
            steps = int(json.load(f).get('steps', 0))
        values = tree.node_parameters(yaml.safe_load(pathlib.Path(params_file).read_text()),
                                      SIMULATOR.name)
        period_ns = round(float(values.get('period', 0.01)) * 1e9)
        if steps and not progress.wait_for((steps - 1) * period_ns):
            print(f'warning: the evaluator answered up to {progress.last_ns * 1e-9:.2f} s of '
                  f'{(steps - 1) * period_ns * 1e-9:.2f} s', file=sys.stderr)
    finally:
        progress.close()
        # The recorder last: it takes whatever the nodes published until they stopped.
        recorder = procs.pop(RECORDER.name, None)
        for group in (procs, {RECORDER.name: recorder} if recorder else {}):
            for name, proc in group.items():
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
            for name, proc in group.items():
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        if recorder is not None:
            procs[RECORDER.name] = recorder
        for f in logs.values():
            f.close()
    with open(result_file) as f:
        result = json.load(f)
    with open(stats_file) as f:
        result.update(json.load(f))
    result['wall_s_processes'] = wall
    result['exit_codes'] = {name: proc.returncode for name, proc in procs.items()}
    if bag_dir is not None:
        code = procs[RECORDER.name].returncode
        if code != 0:
            raise RuntimeError(f'the recorder exited with code {code}'
                               + (f'; see {log_dir}/{RECORDER.name}.log' if log_dir else ''))
        result['bag'] = str(bag_dir)
    return result
