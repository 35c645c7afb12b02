"""The launch file, read without a full ROS install: its nodes, executables and parameters.

`ros2 launch` is not available here, so `launch`/`launch_ros` are replaced by recorders that
keep what the file asks for; on an apt install the real ones are used instead.
"""

import importlib.util
import pathlib
import re
import sys
import types

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
LAUNCH = ROOT / 'pneumatic_servo_bringup' / 'launch' / 'closed_loop.launch.py'


class _Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _fake_modules(monkeypatch):
    launch = types.ModuleType('launch')
    launch.LaunchDescription = _Recorder
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = _Recorder
    actions.SetEnvironmentVariable = _Recorder
    actions.EmitEvent = type('EmitEvent', (_Recorder,), {})
    actions.RegisterEventHandler = type('RegisterEventHandler', (_Recorder,), {})
    actions.Shutdown = type('Shutdown', (_Recorder,), {})
    actions.LogInfo = type('LogInfo', (_Recorder,), {})
    events = types.ModuleType('launch.events')
    events.matches_action = lambda action: ('matches', action)
    launch_handlers = types.ModuleType('launch.event_handlers')
    launch_handlers.OnProcessExit = type('OnProcessExit', (_Recorder,), {})
    subs = types.ModuleType('launch.substitutions')
    subs.LaunchConfiguration = _Recorder
    subs.PathJoinSubstitution = _Recorder
    subs.PythonExpression = _Recorder
    conditions = types.ModuleType('launch.conditions')
    conditions.IfCondition = type('IfCondition', (_Recorder,), {})
    conditions.UnlessCondition = type('UnlessCondition', (_Recorder,), {})
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = _Recorder
    ros_actions.LifecycleNode = type('LifecycleNode', (_Recorder,), {})
    handlers = types.ModuleType('launch_ros.event_handlers')
    handlers.OnStateTransition = type('OnStateTransition', (_Recorder,), {})
    lifecycle = types.ModuleType('launch_ros.events.lifecycle')
    lifecycle.ChangeState = type('ChangeState', (_Recorder,), {})
    ament = types.ModuleType('ament_index_python.packages')
    ament.get_package_share_directory = lambda pkg: f'/share/{pkg}'
    for name, module in {'launch': launch, 'launch.actions': actions, 'launch.events': events,
                         'launch_ros.event_handlers': handlers,
                         'launch_ros.events': types.ModuleType('launch_ros.events'),
                         'launch_ros.events.lifecycle': lifecycle,
                         'launch.substitutions': subs, 'launch.conditions': conditions,
                         'launch.event_handlers': launch_handlers,
                         'launch_ros': launch_ros,
                         'launch_ros.actions': ros_actions,
                         'ament_index_python.packages': ament}.items():
        monkeypatch.setitem(sys.modules, name, module)


def _console_scripts(package):
    text = (ROOT / package / 'setup.py').read_text()
    return set(re.findall(r"'(\w+) = ", text))


def _describe(monkeypatch):
    _fake_modules(monkeypatch)
    spec = importlib.util.spec_from_file_location('closed_loop_launch', LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description().args[0]


def test_launch_file_starts_the_four_installed_executables(monkeypatch):
    entities = _describe(monkeypatch)
    nodes = [e.kwargs for e in entities if 'executable' in e.kwargs]
    assert {(n['package'], n['executable']) for n in nodes} == {
        ('pneumatic_servo_control', 'reference_generator'),
        ('pneumatic_servo_control', 'absmc_controller'),
        ('pneumatic_servo_control', 'rmse_evaluator'),
        ('pneumatic_servo_sim', 'plant_simulator'),
        ('pneumatic_servo_sim', 'rig_driver'),
        ('pneumatic_servo_bringup', 'record')}  # with record:=true
    for node in nodes:
        assert node['executable'] in _console_scripts(node['package'])
        if node['executable'] != 'record':  # the params file is keyed by node name
            assert node['name'] == node['executable']
    arguments = {e.args[0] for e in entities if e.args}
    assert {'preset', 'params_file', 'signal', 'seed', 'duration', 'plant', 'namespace',
            'mode', 'record', 'bag', 'log_level'} <= arguments
    for e in entities:
        if 'default_value' in e.kwargs:  # a DeclareLaunchArgument
            assert e.kwargs.get('description'), f'launch argument {e.args[0]} is undescribed'


def test_preset_argument_names_and_describes_every_preset(monkeypatch):
    from pneumatic_servo_control.schema.controller import PRESETS
    entities = _describe(monkeypatch)
    preset = next(e for e in entities if e.args and e.args[0] == 'preset')
    assert sorted(preset.kwargs['choices']) == sorted(PRESETS)
    for name in PRESETS:
        assert f'{name}:' in preset.kwargs['description']
        assert (ROOT / 'pneumatic_servo_bringup' / 'config' / f'{name}.yaml').exists()


def test_the_launch_ends_when_the_plant_side_exits(monkeypatch):
    entities = _describe(monkeypatch)
    plants = [e for e in entities if e.kwargs.get('executable') in ('plant_simulator',
                                                                    'rig_driver')]
    handlers = [e.args[0] for e in entities if type(e).__name__ == 'RegisterEventHandler'
                and type(e.args[0]).__name__ == 'OnProcessExit']
    assert {id(h.kwargs['target_action']) for h in handlers} == {id(p) for p in plants}
    for handler in handlers:
        assert any(type(a).__name__ == 'Shutdown' for a in handler.kwargs['on_exit'])


def test_namespace_log_level_and_record_reach_the_nodes(monkeypatch):
    entities = _describe(monkeypatch)
    nodes = {e.kwargs['executable']: e.kwargs for e in entities if 'executable' in e.kwargs}
    for name, node in nodes.items():
        assert node['namespace'].args == ('namespace',), name
        level = node['ros_arguments']
        assert level[0] == '--log-level' and level[1].args == ('log_level',), name
    recorder = nodes['record']
    assert type(recorder['condition']).__name__ == 'IfCondition'
    assert recorder['condition'].args[0].args == ('record',)
    simulator = nodes['plant_simulator']['parameters'][1]
    assert simulator['mode'].args == ('mode',)
    assert simulator['lockstep.wait_for_recorder'].args == ('record',)


def test_each_control_side_node_joins_the_loop_once_its_output_reaches_its_readers(monkeypatch):
    """As separate processes, the start is ordered along the loop (ros.start_gate)."""
    entities = _describe(monkeypatch)
    nodes = {e.kwargs['executable']: e.kwargs['parameters'][1] for e in entities
             if 'executable' in e.kwargs and e.kwargs['executable'] != 'record'}
    # reference: read by the controller and the evaluator; valve_command: by the plant side;
    # tracking_error: by nothing in the loop. A recorder is one more reader of each.
    for name, count in {'reference_generator': 2, 'absmc_controller': 1,
                        'rmse_evaluator': 0}.items():
        expression = nodes[name]['start.subscribers'].args[0]
        assert expression[0] == f"{count + 1} if '" and expression[1].args == ('record',)
        assert expression[2] == f"' == 'true' else {count}"


def test_plant_argument_swaps_the_simulator_for_the_rig_driver(monkeypatch):
    entities = _describe(monkeypatch)
    nodes = {e.kwargs['executable']: e.kwargs for e in entities if 'executable' in e.kwargs}
    simulator, rig = nodes['plant_simulator']['condition'], nodes['rig_driver']['condition']
    assert type(simulator).__name__ == 'UnlessCondition'
    assert type(rig).__name__ == 'IfCondition'
    # One predicate, `plant == 'rig'`, starts one and suppresses the other.
    assert simulator.args[0] is rig.args[0]
    parts = [getattr(p, 'args', (p,))[0] for p in rig.args[0].args[0]]
    assert parts == ["'", 'plant', "' == 'rig'"]
    for name in ('reference_generator', 'absmc_controller', 'rmse_evaluator'):
        assert 'condition' not in nodes[name]
        run_values = nodes[name]['parameters'][1]
        assert 'use_sim_time' in run_values  # false on the rig: no /clock there


def test_the_rig_driver_is_configured_then_activated(monkeypatch):
    from lifecycle_msgs.msg import Transition
    entities = _describe(monkeypatch)
    rig = next(e for e in entities if e.kwargs.get('executable') == 'rig_driver')
    assert type(rig).__name__ == 'LifecycleNode'
    emits = [e for e in entities if type(e).__name__ == 'EmitEvent']
    assert [e.kwargs['event'].kwargs['transition_id'] for e in emits] == [
        Transition.TRANSITION_CONFIGURE]
    assert emits[0].kwargs['event'].kwargs['lifecycle_node_matcher'] == ('matches', rig)
    register = next(e for e in entities if type(e).__name__ == 'RegisterEventHandler'
                    and type(e.args[0]).__name__ == 'OnStateTransition')
    handler = register.args[0]
    assert handler.kwargs['target_lifecycle_node'] is rig
    assert (handler.kwargs['start_state'], handler.kwargs['goal_state']) == (
        'configuring', 'inactive')  # not after a later deactivate
    activate = handler.kwargs['entities'][0].kwargs['event'].kwargs
    assert activate['transition_id'] == Transition.TRANSITION_ACTIVATE
    for entity in (rig, emits[0], register):
        assert type(entity.kwargs['condition']).__name__ == 'IfCondition'


def test_discovery_stays_on_the_host_unless_the_user_chose(monkeypatch):
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    entities = _describe(monkeypatch)
    assert entities[0].args == ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    entities = _describe(monkeypatch)
    assert not any(e.args and e.args[0] == 'ROS_AUTOMATIC_DISCOVERY_RANGE' for e in entities)


@pytest.mark.parametrize('preset', ['default', 'paper', 'smooth', 'tuned', 'tuned_smooth'])
def test_launch_default_params_files_exist(preset):
    assert (ROOT / 'pneumatic_servo_bringup' / 'config' / f'{preset}.yaml').exists()
