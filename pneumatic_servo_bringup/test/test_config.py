"""The bringup's parameter files and docs/parameters.md tables come from the schemas; no drift."""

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


def test_parameter_page_tables_are_current():
    page = (ROOT / config.PARAMETERS_PAGE).read_text()
    assert config.table_in(page) == config.markdown_table().strip(), (
        f'{config.PARAMETERS_PAGE} drifted from the schemas: run python -m '
        f'pneumatic_servo_bringup.config --docs {config.PARAMETERS_PAGE}')


def test_docs_writer_replaces_only_the_tables(tmp_path):
    page = tmp_path / 'parameters.md'
    page.write_text(f'# intro\n\n{config.TABLE_BEGIN}\n| stale | row |\n'
                    f'{config.TABLE_END}\n\nafter\n')
    assert config.table_in(page.read_text()) != config.markdown_table().strip()
    assert config.main(['--docs', str(page)]) == 0
    text = page.read_text()
    assert config.table_in(text) == config.markdown_table().strip()
    assert text.startswith('# intro\n\n') and text.endswith(f'{config.TABLE_END}\n\nafter\n')
    assert '| stale | row |' not in text


def test_docs_writer_refuses_a_page_without_markers(tmp_path):
    page = tmp_path / 'parameters.md'
    page.write_text('# no markers here\n')
    with pytest.raises(ValueError, match='marker'):
        config.main(['--docs', str(page)])
    assert page.read_text() == '# no markers here\n'


def test_experiment_parameters_start_the_carriage_on_the_reference():
    params = config.experiment_parameters('s_curve', seed=4, duration=12.0)
    plant = params['plant_simulator']['ros__parameters']
    assert plant['seed'] == 4 and plant['duration'] == 12.0
    assert abs(plant['initial_position'] - (0.225 - 0.5 * 0.14216)) < 1e-4
    assert params['rmse_evaluator']['ros__parameters']['window_end'] == 12.0
