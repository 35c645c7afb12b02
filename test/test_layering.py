"""The tree's layering, read from the imports of every project module (lazy ones included).

What it forbids:
- a ``core/`` module (controller or plant) importing ROS (rclpy, rcl_interfaces, message and
  rosidl packages), the bag libraries, or any project module outside the cores and the schema;
- the plant side (``pneumatic_servo_sim``) reaching the controller: its imports, followed
  transitively through the project, may use ``pneumatic_servo_control.ros`` and
  ``pneumatic_servo_control.schema`` only, never the control core or the controller's nodes;
- the shared toolkit (``pneumatic_servo_control.ros``) importing a core or a node, and the plant
  side's schemas importing anything of the project outside the schema;
- any package but the bringup importing ``pneumatic_servo_bringup``;
- a cycle among project modules.
"""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('pneumatic_servo_control', 'pneumatic_servo_sim', 'pneumatic_servo_bringup')
ROS_MODULES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'std_srvs',
               'rosgraph_msgs', 'diagnostic_msgs', 'lifecycle_msgs', 'sensor_msgs',
               'geometry_msgs', 'pneumatic_servo_msgs', 'rosidl_parser', 'rosidl_runtime_py',
               'ament_index_python', 'launch', 'launch_ros', 'rosbags', 'mcap')
PLANT_SIDE_SCHEMAS = ('spec', 'tree', 'plant', 'simulator', 'driver')


def _module_name(path):
    rel = path.relative_to(ROOT / path.relative_to(ROOT).parts[0])
    parts = list(rel.with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _project_modules():
    modules = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package / package).rglob('*.py')):
            modules[_module_name(path)] = path
    return modules


MODULES = _project_modules()


def _imports(name, path):
    """Every module `name` imports, anywhere in the file (absolute names)."""
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            found.add(module)
            for alias in node.names:  # `from pkg import module`
                candidate = f'{module}.{alias.name}'
                if candidate in MODULES:
                    found.add(candidate)
    return found


IMPORTS = {name: _imports(name, path) for name, path in MODULES.items()}


def _project(names):
    return {n for n in names if n.split('.')[0] in PACKAGES and n in MODULES}


def _top(name):
    return name.split('.')[0]


def _is_core(name):
    return name.split('.')[1:2] == ['core']


def _closure(start):
    seen, todo = set(), [start]
    while todo:
        module = todo.pop()
        for dep in _project(IMPORTS[module]):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def test_every_project_module_was_read():
    assert 'pneumatic_servo_control.core.absmc' in MODULES
    assert 'pneumatic_servo_sim.hardware_node' in MODULES
    assert 'pneumatic_servo_control.core.parameters' in IMPORTS['pneumatic_servo_control.controller_node']


@pytest.mark.parametrize('name', sorted(n for n in MODULES if _is_core(n)))
def test_cores_import_no_ros_and_nothing_outside_the_cores_and_schema(name):
    bad = sorted(m for m in IMPORTS[name] if _top(m) in ROS_MODULES)
    assert not bad, f'{name} imports ROS or bag libraries: {bad}'
    outside = sorted(m for m in _project(IMPORTS[name])
                     if not _is_core(m) and not m.startswith('pneumatic_servo_control.schema'))
    assert not outside, f'{name} imports project modules outside the cores: {outside}'


@pytest.mark.parametrize('name', sorted(n for n in MODULES if n.startswith('pneumatic_servo_sim')))
def test_the_plant_side_uses_only_the_shared_toolkit_and_schema_of_the_controller_package(name):
    reached = {m for m in _closure(name) | {name} if m.startswith('pneumatic_servo_control')}
    bad = sorted(m for m in reached if not m.startswith(('pneumatic_servo_control.ros',
                                                          'pneumatic_servo_control.schema'))
                 and m != 'pneumatic_servo_control')
    assert not bad, f'{name} reaches the controller: {bad}'


@pytest.mark.parametrize('name', sorted(n for n in MODULES
                                        if n.startswith('pneumatic_servo_control.ros')))
def test_the_toolkit_imports_no_core_and_no_node(name):
    bad = sorted(m for m in _project(IMPORTS[name])
                 if not m.startswith(('pneumatic_servo_control.ros',
                                      'pneumatic_servo_control.schema')))
    assert not bad, f'{name} imports {bad}'


@pytest.mark.parametrize('short', PLANT_SIDE_SCHEMAS)
def test_the_plant_side_schemas_import_only_the_schema(short):
    name = f'pneumatic_servo_control.schema.{short}'
    bad = sorted(m for m in _project(IMPORTS[name])
                 if not m.startswith('pneumatic_servo_control.schema'))
    assert not bad, f'{name} imports {bad}'


def test_only_the_bringup_imports_the_bringup():
    bad = sorted((n, m) for n in MODULES if not n.startswith('pneumatic_servo_bringup')
                 for m in _project(IMPORTS[n]) if m.startswith('pneumatic_servo_bringup'))
    assert not bad


def test_no_import_cycles():
    graph = {n: sorted(_project(IMPORTS[n]) - {n}) for n in MODULES}
    # A package's __init__ importing nothing is the norm; cycles through it still count.
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for dep in graph[node]:
            if state.get(dep) == 'open':
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 'done'

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, 'import cycles: ' + '; '.join(' -> '.join(c) for c in cycles)


def test_the_rules_catch_what_they_forbid():
    """The checks above see a violation when there is one (guards against a vacuous pass)."""
    assert _is_core('pneumatic_servo_sim.core.valve')
    assert not _is_core('pneumatic_servo_sim.hardware.backend')
    assert 'pneumatic_servo_control.core.metrics' in _closure('pneumatic_servo_control.evaluator_node')
    fake = ast.parse('def f():\n    from pneumatic_servo_control.core import absmc\n')
    lazy = {n.module for n in ast.walk(fake) if isinstance(n, ast.ImportFrom)}
    assert lazy == {'pneumatic_servo_control.core'}
