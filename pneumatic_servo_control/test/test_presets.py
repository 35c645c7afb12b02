"""The controller's schema and its presets as data: the files, how they combine, the registries."""

import shutil

import pytest
import yaml

from pneumatic_servo_control.core.estimators import ESTIMATORS
from pneumatic_servo_control.core.parameters import LAWS
from pneumatic_servo_control.schema import controller as schema
from pneumatic_servo_control.schema import presets as preset_files


def test_the_core_registries_are_keyed_by_the_schema_choices():
    assert tuple(LAWS) == schema.CONTROLLER_TYPES
    assert sorted(ESTIMATORS) == sorted(schema.ESTIMATOR_TYPES)
    by_name = schema.PARAMETERS_BY_NAME
    assert by_name['controller.type'].choices == schema.CONTROLLER_TYPES
    assert set(by_name['estimator.type'].choices) == set(ESTIMATORS)
    assert set(schema.PRESET_PARAMETER.choices) == set(schema.PRESETS)
    assert set(by_name['gain_preset'].choices) == {''} | set(schema.PRESETS)


@pytest.mark.parametrize('name', schema.PRESET_NAMES)
def test_every_file_names_schema_parameters_with_values_of_their_type(name):
    document = preset_files.read(name)
    assert isinstance(document['description'], str) and document['description']
    values = document['values']
    groups = values.values() if name.startswith('tuned') else [values]
    if name.startswith('tuned'):
        assert set(values) <= set(schema.CONTROLLER_TYPES)
    for group in groups:
        for key, value in group.items():
            spec = schema.PARAMETERS_BY_NAME[key]
            # A double written without '.' or without the exponent's sign would read as an
            # integer or a string.
            kind = {'double': float, 'integer': int, 'bool': bool, 'string': str}[spec.type]
            assert type(value) is kind, (name, key, value)


def _copy_presets(tmp_path):
    directory = tmp_path / 'presets'
    shutil.copytree(preset_files.PRESETS_DIR, directory)
    return directory


def _edit(directory, name, edit):
    path = directory / f'{name}.yaml'
    document = yaml.safe_load(path.read_text())
    edit(document['values'])
    path.write_text(yaml.safe_dump(document))


def test_presets_combine_the_files_as_documented(tmp_path):
    directory = _copy_presets(tmp_path)

    def tuned(values):
        values['absmc']['gains.c1'] = 44.0
        values['ren11']['ren11.c1'] = 33.0

    _edit(directory, 'tuned', tuned)
    _edit(directory, 'tuned_smooth', lambda v: v['ren12'].update({'ren12.c1': 22.0}))
    presets = schema.build_presets(directory)
    printed = preset_files.read('paper', directory)['values']
    own = preset_files.read('default', directory)['values']
    default = presets['default']
    # default: printed baseline values <- default.yaml <- the baselines' tuned gains.
    assert default['ren11.c1'] == 33.0 and default['gains.c1'] == own['gains.c1'] == 60.0
    assert default['nguyen14.xi'] == printed['nguyen14.xi']
    assert default['bone16.m0'] == own['bone16.m0'] != printed['bone16.m0']
    assert presets['tuned']['gains.c1'] == 44.0 and presets['tuned']['ren11.c1'] == 33.0
    assert presets['paper']['ren11.c1'] == printed['ren11.c1'] == 50.0
    assert presets['paper']['gains.c3'] == printed['gains.c3']
    assert presets['smooth']['ren11.c1'] == 33.0 and presets['smooth']['gains.c1'] == 40.0
    assert presets['tuned_smooth']['ren12.c1'] == 22.0
    assert presets['tuned_smooth']['ren11.c1'] != 33.0  # its own tuned gains
    for name, values in presets.items():
        assert set(values) == set(schema.PARAMETERS_BY_NAME), name


def test_a_file_that_is_not_a_preset_is_refused_naming_it(tmp_path):
    (tmp_path / 'broken.yaml').write_text('- gains.c1: 1.0\n')
    with pytest.raises(ValueError, match='broken.yaml: a preset file is a mapping'):
        preset_files.read('broken', tmp_path)
