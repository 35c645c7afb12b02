"""Every import of every package is declared in its package.xml with its rosdep key.

`rosdep install --from-paths . --ignore-src` installs what the manifests declare and nothing
else, so an import without a key leaves a broken install (``No module named 'numba'``).
This reads every import of each package (ast; lazy ones included) and its manifest: the
package's modules and launch files need an ``exec_depend`` (or ``depend``), its tests a
``test_depend`` or an ``exec_depend``; the workspace's own test/ folder and conftest.py may use
what any manifest declares. The standard library (``sys.stdlib_module_names``) and the
package's own name need nothing; ``setup.py`` (colcon's build) is not read. When the rosdep
database snapshot is there (``../shared/reference/rosdistro``, or ``$ROSDISTRO_SNAPSHOT``),
every declared key must also be one that stock Jazzy resolves.
"""

import ast
import os
import pathlib
import sys
import xml.etree.ElementTree as ElementTree

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ('pneumatic_servo_msgs', 'pneumatic_servo_control', 'pneumatic_servo_sim',
            'pneumatic_servo_bringup')

#: Import name -> rosdep key, for what is not a ROS package of the same name.
IMPORT_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'numba': 'python3-numba',
    'serial': 'python3-serial',
    'pytest': 'python3-pytest',
    'tqdm': 'python3-tqdm',
    'ruamel': 'python3-ruamel.yaml',
    'rosbags': 'python3-rosbags-pip',
    # The mcap library has no key of its own in stock Jazzy; this pip key installs it.
    'mcap': 'mcap-ros2-support',
}
#: ROS packages imported under their own name (the rosdep key is the package name).
ROS_PACKAGES = frozenset({
    'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'std_srvs', 'rosgraph_msgs',
    'diagnostic_msgs', 'geometry_msgs', 'sensor_msgs', 'lifecycle_msgs', 'action_msgs',
    'rosidl_parser', 'rosidl_runtime_py', 'ament_index_python', 'launch', 'launch_ros',
} | set(PACKAGES))
#: Optional imports without a rosdep key; the code that imports them says how to install
#: them in one line when they are missing.
OPTIONAL = {'nidaqmx': "NI's nidaqmx (pip install nidaqmx, and the NI-DAQmx driver)",
            # Compressed chunks in bags written by other tools; Parquet export.
            'zstandard': 'pip install zstandard', 'lz4': 'pip install lz4',
            'pyarrow': 'pip install pyarrow',
            # Studies on a cluster (sweep, compare --scheduler): no rosdep keys.
            'dask': 'pip install dask==2026.8.0', 'distributed': 'pip install distributed',
            # make tune (no rosdep key).
            'optuna': 'pip install optuna==5.0.0',
            # The runners' --foxglove server (live view and tuning): no rosdep key.
            'foxglove': 'pip install foxglove-sdk==0.30.3'}

SNAPSHOT = pathlib.Path(os.environ.get('ROSDISTRO_SNAPSHOT',
                                       ROOT.parent / 'shared' / 'reference' / 'rosdistro'))


def imports_of(path):
    """Top-level names of every non-stdlib module a file imports (absolute imports)."""
    tree = ast.parse(path.read_text(), str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names.add(node.module.split('.')[0])
    return {name for name in names if name not in sys.stdlib_module_names}


def manifest(package):
    """Return {'exec': keys, 'test': keys} of a package.xml (``depend`` counts as both)."""
    root = ElementTree.parse(ROOT / package / 'package.xml').getroot()
    keys = {tag: {e.text.strip() for e in root.iter(tag)}
            for tag in ('depend', 'exec_depend', 'test_depend', 'build_depend',
                        'buildtool_depend')}
    return {'exec': keys['depend'] | keys['exec_depend'],
            'test': keys['depend'] | keys['test_depend'],
            'all': set().union(*keys.values())}


def key_of(name):
    """Return the rosdep key of an import name (None: optional, no key)."""
    if name in OPTIONAL:
        return None
    if name in IMPORT_KEYS:
        return IMPORT_KEYS[name]
    if name in ROS_PACKAGES:
        return name
    raise KeyError(name)


def _files(package):
    base = ROOT / package
    for path in sorted(base.rglob('*.py')):
        rel = path.relative_to(base)
        if rel.parts[0] in ('build', 'install') or path.name == 'setup.py':
            continue
        yield path, 'test' if rel.parts[0] == 'test' else 'exec'


def gaps():
    """Return every (file, import, key, missing from) of the workspace."""
    found = []
    declared = {package: manifest(package) for package in PACKAGES}
    everything = set().union(*(d['all'] for d in declared.values())) | set(PACKAGES)
    for package in PACKAGES:
        for path, kind in _files(package):
            for name in sorted(imports_of(path) - {package}):
                try:
                    key = key_of(name)
                except KeyError:
                    found.append((path, name, None, 'IMPORT_KEYS (no rosdep key known)'))
                    continue
                have = declared[package]['exec'] | (
                    declared[package]['test'] if kind == 'test' else set())
                if key is not None and key not in have:
                    found.append((path, name, key, f'{package}/package.xml ({kind})'))
    for path in sorted((ROOT / 'test').glob('*.py')) + [ROOT / 'conftest.py']:
        for name in sorted(imports_of(path)):
            try:
                key = key_of(name)
            except KeyError:
                found.append((path, name, None, 'IMPORT_KEYS (no rosdep key known)'))
                continue
            if key is not None and key not in everything:
                found.append((path, name, key, 'any package.xml'))
    return found


def test_every_import_is_declared_with_its_rosdep_key():
    problems = [f'{path.relative_to(ROOT)}: import {name} needs '
                + (f'the key {key} in {where}' if key else f'an entry in {where}')
                for path, name, key, where in gaps()]
    assert not problems, '\n'.join(problems)


def test_the_check_finds_a_gap(tmp_path, monkeypatch):
    """An import the manifest lacks (serial in the control package) is reported."""
    fake = tmp_path / 'fake.py'
    fake.write_text('import serial\nfrom rosbags.typesys import Stores\nimport os\n')
    assert imports_of(fake) == {'serial', 'rosbags'}
    real_files = _files

    def with_fake(package):
        yield from real_files(package)
        if package == 'pneumatic_servo_control':
            yield fake, 'exec'

    monkeypatch.setattr(sys.modules[__name__], '_files', with_fake)
    found = {(name, key) for path, name, key, _ in gaps() if path == fake}
    assert found == {('serial', 'python3-serial'), ('rosbags', 'python3-rosbags-pip')}


def _rosdep_keys():
    """Keys of the snapshot: rosdep's base and python lists, and Jazzy's released packages."""
    keys = set()
    for name in ('base.yaml', 'python.yaml'):
        keys |= set(yaml.safe_load((SNAPSHOT / 'rosdep' / name).read_text()))
    distribution = yaml.safe_load((SNAPSHOT / 'jazzy' / 'distribution.yaml').read_text())
    for repo_name, repo in distribution['repositories'].items():
        release = repo.get('release')
        if release:  # a release without a package list is the repository's one package
            keys |= set(release.get('packages', [repo_name]))
    return keys


@pytest.mark.skipif(not (SNAPSHOT / 'rosdep' / 'python.yaml').is_file(),
                    reason=f'no rosdep database snapshot at {SNAPSHOT}')
def test_every_declared_key_resolves_on_stock_jazzy():
    known = _rosdep_keys() | set(PACKAGES)
    unknown = {f'{package}: {key}' for package in PACKAGES
               for key in manifest(package)['all'] if key not in known}
    assert not unknown, f'keys stock Jazzy does not know: {sorted(unknown)}'


def test_the_install_messages_name_the_declared_keys():
    """The tools' one-line "install X" messages give the key the manifests declare."""
    from pneumatic_servo_bringup import dependencies
    for name, (pip, key, _) in dependencies.INSTALL.items():
        assert IMPORT_KEYS[name] == key, name
    line = dependencies.describe(ModuleNotFoundError("No module named 'rosbags'",
                                                     name='rosbags'))
    assert '\n' not in line and 'pip install rosbags' in line and 'python3-rosbags-pip' in line


def test_a_missing_numba_is_one_line_naming_it(monkeypatch):
    from pneumatic_servo_sim.plant_factory import make_plant
    for name in list(sys.modules):
        if name == 'numba' or name.startswith(('numba.', 'pneumatic_servo_sim.core.')):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, 'numba', None)
    with pytest.raises(RuntimeError, match='needs numba: install it') as info:
        make_plant({'model': 'nonlinear'})
    assert '\n' not in str(info.value)
