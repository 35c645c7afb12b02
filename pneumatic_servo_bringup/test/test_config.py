"""The bringup's parameter files and README table are derived from the schemas; no drift."""

import pathlib

import pytest
import yaml

pytest.importorskip('rclpy')

from pneumatic_servo_bringup import config  # noqa: E402
from pneumatic_servo_control.core.parameters import (PRESETS,  # noqa: E402
                                                     validate_controller_parameters)
from pneumatic_servo_sim.hardware_node import validate_driver_parameters  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'pneumatic_servo_bringup' / 'config'


@pytest.mark.parametrize('preset', sorted(PRESETS))
def test_config_file_equals_the_schema(preset):
    path = CONFIG / f'{preset}.yaml'
    assert path.read_text() == config.render(preset), (
        f'{path} drifted from the schema: run python -m pneumatic_servo_bringup.config '
        '--write pneumatic_servo_bringup/config')


@pytest.mark.parametrize('preset', sorted(PRESETS))
def test_config_file_is_node_keyed_and_valid(preset):
    tree = yaml.safe_load((CONFIG / f'{preset}.yaml').read_text())
    assert set(tree) == {'reference_generator', 'absmc_controller', 'rmse_evaluator',
                         'plant_simulator', 'rig_driver'}
    values = config.node_values(tree, 'absmc_controller')
    assert values['preset'] == preset
    del values['preset']
    assert validate_controller_parameters(values) == []
    assert validate_driver_parameters(config.node_values(tree, 'rig_driver')) == []
    assert tree['rig_driver']['ros__parameters']['use_sim_time'] is False


def test_readme_parameter_table_is_current():
    readme = (ROOT / 'README.md').read_text()
    begin, end = '<!-- parameters:begin -->', '<!-- parameters:end -->'
    assert begin in readme and end in readme
    table = readme.split(begin)[1].split(end)[0].strip()
    assert table == config.markdown_table().strip(), (
        'README parameter table drifted: python -m pneumatic_servo_bringup.config --table')


def test_experiment_parameters_start_the_carriage_on_the_reference():
    params = config.experiment_parameters('s_curve', seed=4, duration=12.0)
    plant = params['plant_simulator']['ros__parameters']
    assert plant['seed'] == 4 and plant['duration'] == 12.0
    assert abs(plant['initial_position'] - (0.225 - 0.5 * 0.14216)) < 1e-4
    assert params['rmse_evaluator']['ros__parameters']['window_end'] == 12.0
