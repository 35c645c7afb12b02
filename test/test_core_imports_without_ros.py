"""The cores import with ROS made unimportable (DESIGN.md §1)."""

import os
import subprocess
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_PROBE = """
import sys
for name in ('rclpy', 'rclpy.node', 'rosidl_runtime_py', 'pneumatic_servo_msgs'):
    sys.modules[name] = None  # any import of these now raises ImportError
import pneumatic_servo_control
import pneumatic_servo_control.core
import pneumatic_servo_control.core.parameters
import pneumatic_servo_sim.core
import pneumatic_servo_bringup.offline
loaded = sorted(n for n, m in sys.modules.items()
                if m is not None and n.split('.')[0] in ('rclpy', 'rcl', 'rosidl_runtime_py'))
assert not loaded, loaded
print('ok')
"""


def test_cores_import_without_ros():
    env = dict(os.environ)
    roots = [os.path.join(_ROOT, p) for p in
             ('pneumatic_servo_control', 'pneumatic_servo_sim', 'pneumatic_servo_bringup')]
    env['PYTHONPATH'] = os.pathsep.join(roots + [env.get('PYTHONPATH', '')])
    result = subprocess.run([sys.executable, '-c', _PROBE], env=env, capture_output=True,
                            text=True, timeout=60, cwd=_ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'


def test_core_sources_do_not_mention_rclpy():
    core_dirs = [os.path.join(_ROOT, 'pneumatic_servo_control', 'pneumatic_servo_control', 'core'),
                 os.path.join(_ROOT, 'pneumatic_servo_sim', 'pneumatic_servo_sim', 'core')]
    for folder in core_dirs:
        for name in os.listdir(folder):
            if name.endswith('.py'):
                with open(os.path.join(folder, name), encoding='utf-8') as source:
                    assert 'rclpy' not in source.read(), name
