"""The graph description: its nodes exist as installed executables and as classes."""

import pathlib
import re

import pytest

from pneumatic_servo_bringup import graph

ROOT = pathlib.Path(__file__).resolve().parents[2]
EVERY_NODE = sorted(set(graph.SIMULATED.nodes + graph.RIG.nodes + (graph.RECORDER,)))


def _entry_points(package):
    """{console script: 'module:function'} from a package's setup.py."""
    text = (ROOT / package / 'setup.py').read_text()
    return dict(re.findall(r"'(\w+) = ([\w.]+:\w+)'", text))


def test_the_loop_on_each_plant_side():
    assert graph.SIMULATED.names() == ['reference_generator', 'absmc_controller',
                                       'rmse_evaluator', 'plant_simulator']
    assert graph.RIG.names() == ['reference_generator', 'absmc_controller',
                                 'rmse_evaluator', 'rig_driver']
    assert graph.GRAPHS == {'simulator': graph.SIMULATED, 'rig': graph.RIG}
    # lockstep: the control side follows the simulator's /clock; on the rig nobody does
    assert [graph.SIMULATED.uses_sim_time(n) for n in graph.SIMULATED.nodes] == [
        True, True, True, False]
    assert not any(graph.RIG.uses_sim_time(n) for n in graph.RIG.nodes)


@pytest.mark.parametrize('node', EVERY_NODE, ids=lambda node: node.name)
def test_each_node_is_a_console_script_of_its_module(node):
    assert _entry_points(node.package)[node.executable].partition(':')[0] == (
        node.script_module or node.module)


@pytest.mark.parametrize('node', EVERY_NODE, ids=lambda node: node.name)
def test_each_node_class_loads(node):
    pytest.importorskip('rclpy')
    pytest.importorskip('pneumatic_servo_msgs.msg')
    cls = node.load_class()
    assert cls.__name__ == node.node_class.partition(':')[2]
    assert cls.__module__ == node.module


def test_the_generated_parameter_files_agree_on_sim_time():
    """The presets have the simulated graph's use_sim_time, and the wall clock on the rig."""
    pytest.importorskip('rclpy')
    from pneumatic_servo_bringup.config import preset_parameters
    tree = preset_parameters('default')
    for node in graph.SIMULATED.nodes:
        assert tree[node.name]['ros__parameters']['use_sim_time'] is \
            graph.SIMULATED.uses_sim_time(node), node.name
    assert tree[graph.RIG_DRIVER.name]['ros__parameters']['use_sim_time'] is False
