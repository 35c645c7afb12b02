"""
Launch the closed loop: reference generator, ABSMC controller, plant simulator, evaluator.

    ros2 launch pneumatic_servo_bringup closed_loop.launch.py signal:=sine preset:=default
    ros2 launch pneumatic_servo_bringup closed_loop.launch.py params_file:=/path/to/my.yaml
    ros2 launch pneumatic_servo_bringup closed_loop.launch.py plant:=rig params_file:=rig.yaml
    ros2 launch pneumatic_servo_bringup closed_loop.launch.py record:=true bag:=runs/my_bag

The parameter file is node-keyed (config/<preset>.yaml, one per preset: default, paper,
smooth, tuned, tuned_smooth; docs/presets.md); `signal`, `seed` and `duration` are applied
on top. rcl matches its keys to the nodes (``node:``, ``/node:``, ``/**:``); with a
``namespace``, key the nodes ``/**/node:`` or ``/ns/node:`` (a plain ``node:`` key names the
node in the root namespace only, so the preset files do not apply in a namespace). The
simulator runs in lockstep sim time and owns /clock (``mode:=realtime``: paced by the steady
clock). The launch ends when the plant side's process exits (its run is over): every node
is stopped, and the evaluator logs its final RMSE as it stops. ``record:=true`` starts a bag
recorder first (``bag``: its output directory), which the lockstep plant waits for.
``log_level`` is every node's (debug, info, warn, error).
The carriage starts at mid-stroke, where the sine and the multi-sine start; for the s-curve
set `plant_simulator.initial_position` in the parameter file (the experiment runner,
`ros2 run pneumatic_servo_bringup run_experiment`, does that by itself).

``plant:=rig`` starts the rig driver (``rig_driver``, real time) in place of the simulator and
runs the other nodes with ``use_sim_time`` false; its parameters (backend, port,
calibration) go under ``rig_driver:`` in the parameter file. The driver is a managed
(lifecycle) node: the launch configures it, and activates it once it is inactive after
configuring (as ``ros2 lifecycle set /rig_driver configure`` then ``activate`` would); a
later ``deactivate`` is left alone.

DDS discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the
variable is already set in the environment `ros2 launch` runs in; see docs/security.md for
opening it to a lab network.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, RegisterEventHandler,
                            SetEnvironmentVariable, Shutdown)
from launch.conditions import IfCondition, UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import matches_action
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition

# The graph's nodes, names and executables (plain data: no ROS imported with it).
from pneumatic_servo_bringup.graph import (CONTROL_SIDE, GRAPHS, RECORDER, REFERENCE, RIG,
                                           SIMULATED, start_gate_counts)

#: The controller presets (pneumatic_servo_control/schema/presets, docs/presets.md).
PRESETS = {
    'default': 'ABSMC hand-tuned on the nonlinear rig (c1 = c2 = 60, c3 = 0.03)',
    'paper': "the paper's printed gains taken as SI numbers",
    'smooth': 'the first default, tuned on the linear plant: a smooth command, soft against '
              'the valve overlap',
    'tuned': 'every method by the common tuning procedure (make tune), lowest RMSE',
    'tuned_smooth': 'as tuned, with a penalty on a busy command (rms step change > 0.5 V)',
}


def generate_launch_description():
    """Describe the four nodes (plant side: simulator or rig) with the chosen parameter file."""
    config_dir = os.path.join(get_package_share_directory('pneumatic_servo_bringup'), 'config')
    args = [
        DeclareLaunchArgument('preset', default_value='default', choices=list(PRESETS),
                              description='parameter preset (config/<preset>.yaml): ' + '; '.join(
                                  f'{name}: {text}' for name, text in PRESETS.items())),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([config_dir, [LaunchConfiguration('preset'),
                                                             '.yaml']]),
            description='node-keyed parameter file'),
        DeclareLaunchArgument('signal', default_value='sine',
                              description='sine, s_curve or multi_sine'),
        DeclareLaunchArgument('seed', default_value='0', description='plant noise seed'),
        DeclareLaunchArgument('duration', default_value='20.0', description='run length, s'),
        DeclareLaunchArgument('plant', default_value=SIMULATED.plant, choices=list(GRAPHS),
                              description="plant side: 'simulator' (lockstep sim time) or "
                              "'rig' (rig_driver on the hardware, real time)"),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node (default: the root); '
                              'parameter files then need /**/node: keys'),
        DeclareLaunchArgument('mode', default_value='lockstep', choices=['lockstep', 'realtime'],
                              description="the simulator's timing: 'lockstep' (sim time, "
                              "/clock) or 'realtime' (steady clock)"),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record the run to a bag (the bag argument)'),
        DeclareLaunchArgument('bag', default_value='closed_loop_bag',
                              description='output directory of the bag with record:=true '
                              '(must not exist)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              choices=['debug', 'info', 'warn', 'error', 'fatal'],
                              description="every node's log level"),
    ]
    record = LaunchConfiguration('record')
    on_rig = PythonExpression(["'", LaunchConfiguration('plant'), f"' == '{RIG.plant}'"])
    # The control side follows the simulator's /clock, and the wall clock on the rig.
    sim_time = PythonExpression(["'", LaunchConfiguration('plant'), f"' != '{RIG.plant}'"])
    run_values = {node.name: {'use_sim_time': sim_time} for node in CONTROL_SIDE
                  if node.follows_clock}
    run_values[REFERENCE.name].update(signal=LaunchConfiguration('signal'),
                                      duration=LaunchConfiguration('duration'))
    # Each node joins the loop once its output has matched its readers in the loop (and a
    # recorder's): the plant's first sample is then answered, not sent again.
    for name, count in start_gate_counts().items():
        run_values.setdefault(name, {})['start.subscribers'] = PythonExpression(
            [f"{count + 1} if '", record, f"' == 'true' else {count}"])
    run_values[SIMULATED.plant_node.name] = {
        'seed': LaunchConfiguration('seed'), 'duration': LaunchConfiguration('duration'),
        'mode': LaunchConfiguration('mode'),
        # Recorded: the plant waits for the recorder (one more listener of measurement).
        'lockstep.wait_for_recorder': record,
        'lockstep.expected_subscribers': PythonExpression(
            ["4 if '", record, "' == 'true' else 3"])}
    run_values[RIG.plant_node.name] = {'duration': LaunchConfiguration('duration')}
    environment = []
    if 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in os.environ:
        environment.append(SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                  'LOCALHOST'))
    params_file = LaunchConfiguration('params_file')

    namespace = LaunchConfiguration('namespace')
    log_level = ['--log-level', LaunchConfiguration('log_level')]

    def node(spec, kind=Node, **kwargs):
        return kind(package=spec.package, executable=spec.executable, name=spec.name,
                    namespace=namespace, output='screen', ros_arguments=log_level,
                    parameters=[params_file, run_values.get(spec.name, {})], **kwargs)

    def change_state(target, transition):
        return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(target),
                                           transition_id=transition))

    recorder = Node(package=RECORDER.package, executable=RECORDER.executable,
                    name=RECORDER.name, namespace=namespace, output='screen',
                    arguments=['-o', LaunchConfiguration('bag'), '--confirm-publishers'],
                    ros_arguments=log_level, condition=IfCondition(record))
    nodes = [node(spec) for spec in CONTROL_SIDE]
    # The plant side: one of the two, chosen by the `plant` argument; the rig driver
    # configured, then activated once configuring has left it inactive.
    rig = node(RIG.plant_node, kind=LifecycleNode, condition=IfCondition(on_rig))
    plant_sides = [node(SIMULATED.plant_node, condition=UnlessCondition(on_rig)), rig]
    lifecycle = [
        RegisterEventHandler(OnStateTransition(
            target_lifecycle_node=rig, start_state='configuring', goal_state='inactive',
            entities=[change_state(rig, Transition.TRANSITION_ACTIVATE)]),
            condition=IfCondition(on_rig)),
        EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(rig),
                                    transition_id=Transition.TRANSITION_CONFIGURE),
                  condition=IfCondition(on_rig))]
    # The plant side's process ends when its run is over: so does the launch (every node is
    # stopped; the evaluator logs its final RMSE as it stops).
    ends = [RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=[
        LogInfo(msg=['the plant side exited (signal ', LaunchConfiguration('signal'),
                     '): stopping the launch']),
        Shutdown(reason='the plant side finished')])) for plant in plant_sides]
    # The environment first: the node processes inherit it when they are started.
    return LaunchDescription(environment + args + [recorder] + nodes + plant_sides
                             + lifecycle + ends)
