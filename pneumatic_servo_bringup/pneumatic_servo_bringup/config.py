"""
Parameter files of the bringup, derived from the nodes' schemas (one source of truth).

`preset_parameters(preset)` is the node-keyed parameter tree of the whole graph with every
parameter at its schema default and the controller at the named preset; the YAML files in
``config/`` are written from it (`python -m pneumatic_servo_bringup.config --write`) and a
test fails when they drift apart. `experiment_parameters` adds what one run needs (signal,
seed, duration, initial position, result files).

The schemas are plain data (``pneumatic_servo_control.schema``; the controller's presets are
its data files): nothing here needs ROS.
"""

import argparse
import difflib
import pathlib
import sys

from pneumatic_servo_control.core.references import reference_from_values
from pneumatic_servo_control.schema import tree as tree_util
from pneumatic_servo_control.schema.driver import DRIVER_PARAMETERS
from pneumatic_servo_control.schema.evaluator import EVALUATOR_PARAMETERS
from pneumatic_servo_control.schema.plant import PLANT_PARAMETERS
from pneumatic_servo_control.schema.reference import REFERENCE_PARAMETERS
from pneumatic_servo_control.schema.simulator import SIMULATOR_PARAMETERS
import yaml

HEADER = ('# Generated from the parameter schemas by\n'
          '#   python -m pneumatic_servo_bringup.config --write pneumatic_servo_bringup/config\n'
          '# Do not edit by hand (a test compares). Units: SI (m, s, V); see the parameter '
          'tables in docs/parameters.md.\n')


def _defaults(specs, values=None):
    flat = {spec.name: spec.default for spec in specs}
    flat.update(values or {})
    return flat


def schemas():
    """Parameter specs per node name."""
    from pneumatic_servo_control.schema.controller import (CONTROLLER_PARAMETERS,
                                                           NODE_PARAMETERS, PRESET_PARAMETER)
    return {
        'reference_generator': REFERENCE_PARAMETERS,
        'absmc_controller': ((PRESET_PARAMETER,) + tuple(CONTROLLER_PARAMETERS)
                             + tuple(NODE_PARAMETERS)),
        'rmse_evaluator': EVALUATOR_PARAMETERS,
        'plant_simulator': tuple(PLANT_PARAMETERS) + tuple(SIMULATOR_PARAMETERS),
        'rig_driver': DRIVER_PARAMETERS,  # the plant side on the hardware (launch plant:=rig)
    }


def preset_parameters(preset='default'):
    """Node-keyed parameter tree of the graph with the controller at `preset`."""
    from pneumatic_servo_control.schema.controller import PRESETS
    if preset not in PRESETS:
        raise ValueError(f'preset {preset!r} is unknown; valid presets: '
                         + ', '.join(sorted(PRESETS)))
    tree = {}
    for node, specs in schemas().items():
        values = {}
        if node == 'absmc_controller':
            values = dict(PRESETS[preset])
            values['preset'] = preset
        flat = _defaults(specs, values)
        # The plant side keeps the wall clock: the simulator owns /clock, the rig has none.
        flat = {'use_sim_time': node not in ('plant_simulator', 'rig_driver'), **flat}
        tree[node] = {'ros__parameters': tree_util.nest(flat)}
    return tree


merge = tree_util.merge


def experiment_parameters(signal, *, preset='default', seed=0, duration=20.0,
                          config_file=None, overrides=None, result_file='', stats_file='',
                          given=None):
    """
    Complete parameter tree of one lockstep run of `signal`.

    ``given``: what the user's parameter files give each node, node-keyed with exact names
    (``graph_runner.file_parameters`` resolves them the rcl way: ``/**``, ``/node``,
    namespaces). It goes on top of the preset; the run's own settings (signal, seed, duration,
    result files, lockstep) then win, and what the runner only derives (the evaluator's
    ``window_end``, the plant's ``initial_position``) is set only where the user gave nothing.
    ``config_file``: a node-keyed file merged by exact node name (no rcl matching).
    """
    params = preset_parameters(preset)
    if config_file is not None:
        params = merge(params, tree_util.load(config_file))
    given = given or {}
    params = merge(params, given)

    def user_gave(node, name):
        return name in tree_util.node_parameters(given, node) or name in \
            tree_util.node_parameters(overrides or {}, node)

    # Lockstep: the control side follows the simulator's /clock (a dump of a node run on the
    # wall clock must not change that).
    run = {
        'reference_generator': {'signal': signal, 'duration': float(duration),
                                'use_sim_time': True},
        'absmc_controller': {'use_sim_time': True},
        'plant_simulator': {'seed': int(seed), 'duration': float(duration),
                            'mode': 'lockstep', 'exit_when_done': True,
                            'stats_file': stats_file, 'use_sim_time': False},
        'rmse_evaluator': {'result_file': result_file, 'use_sim_time': True},
    }
    if not user_gave('rmse_evaluator', 'window_end'):
        run['rmse_evaluator']['window_end'] = float(min(20.0, duration))
    params = merge(params, {k: {'ros__parameters': v} for k, v in run.items()})
    params = merge(params, overrides or {})
    # Start the carriage on the reference (the paper: "the slider is forced to reach the
    # middle point"; the references start at mid-stroke except the s-curve).
    reference = reference_from_values(node_values(params, 'reference_generator'))
    plant = params['plant_simulator']['ros__parameters']
    plant.setdefault('initial_position', None)
    if not user_gave('plant_simulator', 'initial_position'):
        plant['initial_position'] = float(reference.evaluate(0.0).position)
    return params


#: Parameters every node has besides its schema's (rclpy's own).
ROS_NODE_PARAMETERS = ('use_sim_time', 'start_type_description_service')


def undeclared_warnings(given, node_names):
    """
    Warnings for the parameters in ``given`` (node-keyed) that their node does not declare.

    Each names the closest declared parameter (difflib). A name that reaches every node (a
    ``/**`` wildcard) is only reported when no node declares it; ``qos_overrides.*`` are
    rclpy's and not checked.
    """
    declared = {node: {spec.name for spec in schemas()[node]} | set(ROS_NODE_PARAMETERS)
                for node in node_names}
    everywhere = set.intersection(*(set(tree_util.node_parameters(given, node))
                                    for node in node_names)) if node_names else set()
    every_name = sorted(set().union(*declared.values()))
    warnings = []
    for node in node_names:
        for name in tree_util.node_parameters(given, node):
            if name in declared[node] or name.startswith('qos_overrides.'):
                continue
            owners = [other for other in node_names if name in declared[other]]
            if name in everywhere and (owners or node != node_names[0]):
                continue  # a wildcard's: for whichever node has it (reported once)
            if owners:
                warnings.append(f"{node}: no parameter '{name}' (it is {owners[0]}'s); "
                                'ignored')
                continue
            wildcard = name in everywhere and len(node_names) > 1
            closest = difflib.get_close_matches(
                name, every_name if wildcard else sorted(declared[node]), n=1, cutoff=0.0)
            hint = f"; did you mean '{closest[0]}'?" if closest else ''
            where = 'no node' if wildcard else node
            warnings.append(f"{where}: no parameter '{name}'{hint} (ignored)")
    return warnings


def node_values(params, node_name):
    """Complete flat values of one node's schema from a node-keyed tree (defaults filled in)."""
    flat = tree_util.node_parameters(params, node_name)
    specs = schemas()[node_name]
    return {spec.name: flat.get(spec.name, spec.default) for spec in specs}


def render(preset):
    """YAML text of a preset's parameter file."""
    return HEADER + f'# Preset: {preset}\n' + yaml.safe_dump(preset_parameters(preset),
                                                             sort_keys=False)


TABLE_BEGIN = '<!-- parameters:begin -->'
TABLE_END = '<!-- parameters:end -->'
PARAMETERS_PAGE = 'docs/parameters.md'  # where the tables live, relative to the repository


def markdown_table():
    """Parameter tables of every node (docs/parameters.md): name, type, default, unit, range."""
    from pneumatic_servo_control.schema.controller import PRESETS
    lines = []
    for node, specs in schemas().items():
        lines += [f'**{node}**', '',
                  '| parameter | type | default | unit | range | runtime | description |',
                  '|---|---|---|---|---|---|---|']
        for spec in specs:
            default = PRESETS['default'].get(spec.name, spec.default)
            if spec.choices:
                bounds = ' / '.join(str(c) for c in spec.choices)
            elif spec.min is not None or spec.max is not None:
                lo = '' if spec.min is None else f'{spec.min:g}'
                hi = '' if spec.max is None else f'{spec.max:g}'
                bounds = f'[{lo}, {hi}]'
            else:
                bounds = ''
            runtime = 'read-only' if spec.read_only else 'live'
            shown = f'{default:g}' if isinstance(default, float) else f'{default}'
            text = spec.description
            lines.append(f'| `{spec.name}` | {spec.type} | {shown} | {spec.unit} | {bounds} '
                         f'| {runtime} | {text} |')
        lines.append('')
    return '\n'.join(lines)


def table_in(text):
    """Return the generated part of a page: the text between the two markers, stripped."""
    if text.count(TABLE_BEGIN) != 1 or text.count(TABLE_END) != 1:
        raise ValueError(f'expected one {TABLE_BEGIN} and one {TABLE_END} marker')
    return text.split(TABLE_BEGIN)[1].split(TABLE_END)[0].strip()


def with_current_table(text):
    """`text` with the part between the markers replaced by the current tables."""
    table_in(text)  # the markers must be there, once each
    head, rest = text.split(TABLE_BEGIN)
    _, tail = rest.split(TABLE_END)
    return f'{head}{TABLE_BEGIN}\n{markdown_table().strip()}\n{TABLE_END}{tail}'


def main(argv=None):
    """Print or (--write) regenerate the config files, or (--docs) the parameter tables."""
    from pneumatic_servo_control.schema.controller import PRESETS
    parser = argparse.ArgumentParser(description='Generate the bringup parameter files.')
    parser.add_argument('--write', metavar='DIR', help='write <preset>.yaml files into DIR')
    parser.add_argument('--table', action='store_true', help='print the parameter tables')
    parser.add_argument('--docs', metavar='PATH',
                        help=f'rewrite the tables between the markers of this page '
                        f'({PARAMETERS_PAGE})')
    args = parser.parse_args(argv)
    if args.table:
        sys.stdout.write(markdown_table())
        return 0
    if args.docs:
        path = pathlib.Path(args.docs)
        path.write_text(with_current_table(path.read_text()))
        print(f'wrote the parameter tables into {path}')
        return 0
    for preset in sorted(PRESETS):
        text = render(preset)
        if args.write:
            path = pathlib.Path(args.write) / f'{preset}.yaml'
            path.write_text(text)
            print(f'wrote {path}')
        else:
            sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
