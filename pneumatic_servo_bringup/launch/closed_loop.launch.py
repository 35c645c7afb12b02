"""Launch the closed loop: reference generator, ABSMC controller, plant simulator, evaluator.

    ros2 launch pneumatic_servo_bringup closed_loop.launch.py signal:=sine preset:=default
    ros2 launch pneumatic_servo_bringup closed_loop.launch.py params_file:=/path/to/my.yaml
    ros2 launch pneumatic_servo_bringup closed_loop.launch.py plant:=rig params_file:=rig.yaml

The parameter file is node-keyed (config/default.yaml, config/paper.yaml); `signal`, `seed`
and `duration` are applied on top. The simulator runs in lockstep sim time and owns /clock.
The carriage starts at mid-stroke, where the sine and the multi-sine start; for the s-curve
set `plant_simulator.initial_position` in the parameter file (the experiment runner,
`ros2 run pneumatic_servo_bringup run_experiment`, does that by itself).

``plant:=rig`` starts the rig driver (``rig_driver``, real time) in place of the simulator and
runs the other nodes with ``use_sim_time`` false; its parameters (backend, port,
calibration) go under ``rig_driver:`` in the parameter file.

DDS discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the
variable is already set in the environment `ros2 launch` runs in; see docs/security.md for
opening it to a lab network.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node

NODES = (
    ('pneumatic_servo_control', 'reference_generator', 'reference_generator'),
    ('pneumatic_servo_control', 'absmc_controller', 'absmc_controller'),
    ('pneumatic_servo_control', 'rmse_evaluator', 'rmse_evaluator'),
)
# The plant side: one of the two, chosen by the `plant` argument.
SIMULATOR = ('pneumatic_servo_sim', 'plant_simulator', 'plant_simulator')
RIG = ('pneumatic_servo_sim', 'rig_driver', 'rig_driver')


def generate_launch_description():
    """Describe the four nodes (plant side: simulator or rig) with the chosen parameter file."""
    config_dir = os.path.join(get_package_share_directory('pneumatic_servo_bringup'), 'config')
    args = [
        DeclareLaunchArgument('preset', default_value='default',
                              description='parameter preset: default or paper'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([config_dir, [LaunchConfiguration('preset'),
                                                             '.yaml']]),
            description='node-keyed parameter file'),
        DeclareLaunchArgument('signal', default_value='sine',
                              description='sine, s_curve or multi_sine'),
        DeclareLaunchArgument('seed', default_value='0', description='plant noise seed'),
        DeclareLaunchArgument('duration', default_value='20.0', description='run length, s'),
        DeclareLaunchArgument('plant', default_value='simulator', choices=['simulator', 'rig'],
                              description="plant side: 'simulator' (lockstep sim time) or "
                              "'rig' (rig_driver on the hardware, real time)"),
    ]
    on_rig = PythonExpression(["'", LaunchConfiguration('plant'), "' == 'rig'"])
    sim_time = PythonExpression(["'", LaunchConfiguration('plant'), "' != 'rig'"])
    run_values = {
        'reference_generator': {'signal': LaunchConfiguration('signal'),
                                'duration': LaunchConfiguration('duration'),
                                'use_sim_time': sim_time},
        'absmc_controller': {'use_sim_time': sim_time},
        'rmse_evaluator': {'use_sim_time': sim_time},
        'plant_simulator': {'seed': LaunchConfiguration('seed'),
                            'duration': LaunchConfiguration('duration')},
        'rig_driver': {'duration': LaunchConfiguration('duration')},
    }
    environment = []
    if 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ:
        environment.append(SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                  'LOCALHOST'))
    def node(package, executable, name, **kwargs):
        return Node(package=package, executable=executable, name=name, output='screen',
                    parameters=[LaunchConfiguration('params_file'), run_values.get(name, {})],
                    **kwargs)
    nodes = [node(*entry) for entry in NODES]
    nodes += [node(*SIMULATOR, condition=UnlessCondition(on_rig)),
              node(*RIG, condition=IfCondition(on_rig))]
    # The environment first: the node processes inherit it when they are started.
    return LaunchDescription(environment + args + nodes)
