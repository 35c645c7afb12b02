"""The hardware layer and the HIL emulator import with ROS made unimportable.

The backends, the protocol codec, the calibration and the driver's loop, sampler, fault
supervisor and timing statistics are plain Python (the driver node is the only ROS part),
and the emulator is a plain process: a bench PC without ROS can run it.
"""

import os
import subprocess
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_PROBE = """
import sys
for name in ('rclpy', 'rclpy.node', 'rosidl_runtime_py', 'pneumatic_servo_msgs'):
    sys.modules[name] = None  # any import of these now raises ImportError
import pneumatic_servo_sim.hardware.backend
import pneumatic_servo_sim.hardware.calibration
import pneumatic_servo_sim.hardware.daqmx
import pneumatic_servo_sim.hardware.driver_loop
import pneumatic_servo_sim.hardware.factory
import pneumatic_servo_sim.hardware.iio
import pneumatic_servo_sim.hardware.sampler
import pneumatic_servo_sim.hardware.serial_backend
import pneumatic_servo_sim.hardware.serial_protocol
import pneumatic_servo_sim.hardware.supervisor
import pneumatic_servo_sim.hardware.timing
import pneumatic_servo_sim.hardware.valve_output
import pneumatic_servo_sim.hil_emulator
loaded = sorted(n for n, m in sys.modules.items()
                if m is not None and n.split('.')[0] in ('rclpy', 'rcl', 'rosidl_runtime_py'))
assert not loaded, loaded
print('ok')
"""


def test_hardware_layer_and_emulator_import_without_ros():
    env = dict(os.environ)
    roots = [os.path.join(_ROOT, p) for p in ('pneumatic_servo_control', 'pneumatic_servo_sim')]
    env['PYTHONPATH'] = os.pathsep.join(roots + [env.get('PYTHONPATH', '')])
    result = subprocess.run([sys.executable, '-c', _PROBE], env=env, capture_output=True,
                            text=True, timeout=60, cwd=_ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'ok'
