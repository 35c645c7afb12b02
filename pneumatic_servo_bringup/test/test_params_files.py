"""Parameter files reach the composed nodes as rcl gives them to ``ros2 run`` nodes.

Every key form (``node:``, ``/node:``, ``/**:``, ``ros2 param dump`` output, a namespaced
``/ns/node:``) resolves to the same values (``file_parameters``, rcl itself); a composed node
takes them from its own ``--params-file``; what the runner only derives (``window_end``)
yields to the user's value; a name that no node declares is reported with the closest one.
"""

import pytest

pytest.importorskip('rclpy')

from pneumatic_servo_bringup import config  # noqa: E402
from pneumatic_servo_bringup.graph import SIMULATED  # noqa: E402
from pneumatic_servo_bringup.graph_runner import file_parameters, make_nodes  # noqa: E402
from pneumatic_servo_control.ros.testing import unique_domain_id  # noqa: E402
from pneumatic_servo_control.schema import tree  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
import yaml  # noqa: E402

GAINS = {'gains': {'c1': 40.0, 'c2': 40.0, 'c3': 0.02}}
FORMS = {
    'plain': 'absmc_controller',
    'slash': '/absmc_controller',
    'wildcard': '/**',
    'namespaced': '/axis1/absmc_controller',
}


def _write(path, key, values):
    path.write_text(yaml.safe_dump({key: {'ros__parameters': values}}))
    return str(path)


def _dump(path):
    """A file as ``ros2 param dump /absmc_controller`` writes it (every parameter)."""
    values = tree.merge(config.preset_parameters()['absmc_controller']['ros__parameters'],
                        GAINS)
    return _write(path, '/absmc_controller', values)


@pytest.mark.parametrize('form', sorted(FORMS) + ['dump'])
def test_every_key_form_gives_the_controller_its_gains(tmp_path, form):
    path = _dump(tmp_path / 'dump.yaml') if form == 'dump' else _write(
        tmp_path / f'{form}.yaml', FORMS[form], GAINS)
    namespace = 'axis1' if form == 'namespaced' else None
    given = file_parameters([path], SIMULATED.names(), namespace, unique_domain_id())
    controller = tree.node_parameters(given, 'absmc_controller')
    assert {k: controller[k] for k in ('gains.c1', 'gains.c2', 'gains.c3')} == {
        'gains.c1': 40.0, 'gains.c2': 40.0, 'gains.c3': 0.02}
    # A plain key names the node in the root namespace only, as in rcl.
    if form == 'plain':
        assert not file_parameters([path], ['absmc_controller'], 'axis1', unique_domain_id())


def test_a_composed_node_takes_the_file_from_its_own_params_file(tmp_path):
    path = _write(tmp_path / 'wild.yaml', '/**', GAINS)
    given = file_parameters([path], SIMULATED.names(), domain_id=unique_domain_id())
    params = config.experiment_parameters('sine', given=given)
    context = Context()
    rclpy.init(context=context, domain_id=unique_domain_id())
    nodes = {}
    try:
        make_nodes(SIMULATED.nodes[1:2], params, context, into=nodes, params_files=[path],
                   given=given)
        controller = nodes['absmc_controller']
        assert controller.get_parameter('gains.c1').value == 40.0
        assert controller.get_parameter('gains.c3').value == 0.02
        # rcl handed them over from the file, not the runner's overrides.
        assert controller._parameter_overrides['gains.c1'].value == 40.0
    finally:
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_runner_keeps_a_window_end_the_user_gave(tmp_path):
    path = _write(tmp_path / 'window.yaml', '/**', {'window_end': 10.0})
    given = file_parameters([path], SIMULATED.names(), domain_id=unique_domain_id())
    params = config.experiment_parameters('sine', duration=20.0, given=given)
    assert tree.node_parameters(params, 'rmse_evaluator')['window_end'] == 10.0
    assert tree.node_parameters(config.experiment_parameters('sine', duration=12.0),
                                'rmse_evaluator')['window_end'] == 12.0


def test_a_name_no_node_declares_is_reported_with_the_closest():
    given = {'absmc_controller': {'ros__parameters': {'gains': {'c44': 1.0, 'c1': 2.0}}},
             'rmse_evaluator': {'ros__parameters': {'window_end': 10.0}}}
    warnings = config.undeclared_warnings(given, SIMULATED.names())
    assert len(warnings) == 1 and "'gains.c44'" in warnings[0] and "'gains.c4'" in warnings[0]
    # A wildcard's name that some node declares is that node's; one none declares is
    # reported once.
    wild = {name: {'ros__parameters': {'window_end': 9.0, 'windw_start': 1.0}}
            for name in SIMULATED.names()}
    warnings = config.undeclared_warnings(wild, SIMULATED.names())
    assert len(warnings) == 1 and "'window_start'" in warnings[0]
    # A parameter given to the wrong node names its owner.
    misplaced = {'absmc_controller': {'ros__parameters': {'window_end': 9.0}}}
    assert "rmse_evaluator" in config.undeclared_warnings(misplaced, SIMULATED.names())[0]


def test_a_missing_or_broken_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match='nowhere.yaml'):
        file_parameters([str(tmp_path / 'nowhere.yaml')], ['absmc_controller'])
    broken = tmp_path / 'broken.yaml'
    broken.write_text('a: [\n')
    with pytest.raises(ValueError, match='broken.yaml'):
        file_parameters([str(broken)], ['absmc_controller'], domain_id=unique_domain_id())
