"""The shipped Foxglove and PlotJuggler layouts name only topics and fields the loop has."""

import json
import pathlib
import re
import xml.etree.ElementTree as ElementTree

import pytest

pytest.importorskip('pneumatic_servo_msgs.msg')

from pneumatic_servo_bringup.graph import LOOP_TOPIC_TYPES  # noqa: E402
from pneumatic_servo_bringup.typestore import import_type  # noqa: E402

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'config'
FOXGLOVE = CONFIG / 'foxglove_layout.json'
PLOTJUGGLER = CONFIG / 'plotjuggler_layout.xml'
#: What both layouts must show (issue 17): topic -> fields.
WANTED = {
    'reference': {'position'}, 'measurement': {'position'},
    'tracking_error': {'error', 'rmse'}, 'valve_command': {'voltage'},
    'controller_state': {'tau_hat[0]', 'tau_hat[1]', 'tau_hat[2]', 'b_hat'},
}
_ARRAY = re.compile(r'^(\w+)\[(\d+)\]$')
_BOUNDED = re.compile(r'^(.+)\[(\d*)\]$')


def field_problem(topic, fields):
    """Return why ``topic``'s message has no field ``fields`` (a list of names), or None."""
    if topic not in LOOP_TOPIC_TYPES:
        return f'/{topic} is not a loop topic'
    cls = import_type(LOOP_TOPIC_TYPES[topic])
    for i, part in enumerate(fields):
        match = _ARRAY.match(part)
        name, index = (match.group(1), int(match.group(2))) if match else (part, None)
        types = cls.get_fields_and_field_types()
        if name not in types:
            return f'/{topic}: {cls.__name__} has no field {name!r}'
        kind = types[name]
        bounded = _BOUNDED.match(kind)
        if index is not None:
            if not bounded:
                return f'/{topic}: {name} is not an array'
            if bounded.group(2) and index >= int(bounded.group(2)):
                return f'/{topic}: {name}[{index}] is out of {kind}'
            kind = bounded.group(1)
        elif bounded:
            return f'/{topic}: {name} is an array: name an element'
        if i < len(fields) - 1:
            if '/' not in kind:
                return f'/{topic}: {name} ({kind}) has no fields'
            package, _, type_name = kind.partition('/')
            cls = import_type(f'{package}/msg/{type_name}')
        elif '/' in kind:
            return f'/{topic}: {name} is a message ({kind}), not a number'
    return None


def foxglove_paths():
    layout = json.loads(FOXGLOVE.read_text())
    out = []
    for panel, config in layout['configById'].items():
        if panel.startswith('Plot!'):
            out += [p['value'] for p in config['paths']]
    return out


def plotjuggler_curves():
    return [c.get('name') for c in ElementTree.parse(PLOTJUGGLER).getroot().iter('curve')]


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node['first']) + _panels(node['second'])


def test_the_foxglove_layout_names_only_what_exists():
    paths = foxglove_paths()
    assert paths
    seen = {}
    for value in paths:  # Foxglove's message paths: /topic.field[.field...]
        topic, _, rest = value.lstrip('/').partition('.')
        problem = field_problem(topic, rest.split('.'))
        assert problem is None, f'{FOXGLOVE.name}: {value}: {problem}'
        seen.setdefault(topic, set()).add(rest)
    for topic, fields in WANTED.items():
        assert fields <= seen.get(topic, set()), (topic, fields - seen.get(topic, set()))


def test_the_foxglove_layout_is_whole_and_has_a_parameters_panel():
    layout = json.loads(FOXGLOVE.read_text())
    panels = _panels(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])  # each panel placed, once
    assert any(p.startswith('Parameters!') for p in panels)
    valve = [c for p, c in layout['configById'].items() if p.startswith('Plot!') and any(
        path['value'] == '/valve_command.voltage' for path in c['paths'])]
    assert valve and (valve[0]['minYValue'], valve[0]['maxYValue']) == (0, 10)


def test_the_plotjuggler_layout_names_only_what_exists():
    curves = plotjuggler_curves()
    assert curves and None not in curves
    seen = {}
    for name in curves:  # PlotJuggler's ROS 2 names: /topic/field[/field...]
        topic, *fields = name.lstrip('/').split('/')
        problem = field_problem(topic, fields)
        assert problem is None, f'{PLOTJUGGLER.name}: {name}: {problem}'
        seen.setdefault(topic, set()).add('.'.join(fields))
    for topic, fields in WANTED.items():
        assert fields <= seen.get(topic, set()), (topic, fields - seen.get(topic, set()))


def test_the_check_finds_a_wrong_name():
    assert 'no field' in field_problem('measurement', ['positon'])
    assert 'not a loop topic' in field_problem('measurements', ['position'])
    assert 'out of' in field_problem('controller_state', ['tau_hat[3]'])
    assert 'name an element' in field_problem('controller_state', ['tau_hat'])
    assert 'not a number' in field_problem('measurement', ['header'])
    assert field_problem('measurement', ['header', 'stamp', 'sec']) is None
