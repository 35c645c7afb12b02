"""
The project's message types for rosbags, and rclpy message classes by their type names.

``project_typestore()`` is a rosbags typestore with ROS 2 Jazzy's types and the
``pneumatic_servo_msgs`` types parsed from their .msg files: it gives the recorder each
type's ``ros2msg`` definition (the text rosbag2 stores as the MCAP schema, dependencies
included) and its RIHS01 hash, and lets tests and tools build and decode messages without a
ROS graph. ``import_type('pkg/msg/Type')`` is the rclpy class of a type name, for a node that
subscribes or publishes a type it only knows by name (rosidl_runtime_py may be missing here).
"""

import functools
import importlib
import pathlib
import sys

HEADER_TYPE = 'std_msgs/msg/Header'
#: The rosbags release this project is tested with; what it uses of rosbags is public API
#: only (``rosbags.typesys``: get_typestore, Stores.ROS2_JAZZY/EMPTY, get_types_from_msg,
#: Typestore.register/fielddefs/generate_msgdef/hash_rihs01/serialize_cdr/deserialize_cdr),
#: checked by ``require_rosbags`` whatever the version. The bag writer uses no rosbags.
ROSBAGS_TESTED = '0.11.9'
_INSTALL = ("install rosbags (pip install 'rosbags>=0.11.9', or the rosdep key "
            'python3-rosbags-pip)')


class MissingDependency(ImportError):
    """A Python package the tools need is missing or lacks an API; the text says what to do."""


@functools.lru_cache(maxsize=None)
def require_rosbags():
    """
    Return rosbags' version after checking that the API used here is there.

    Raises MissingDependency (one line: what to install) when rosbags is missing or lacks
    a function this project calls; prints one warning line on stderr when its version is
    not the tested one (the API check passed, so it is expected to work).
    """
    try:
        import rosbags.typesys as typesys
    except ImportError:
        raise MissingDependency(f'rosbags is not installed: {_INSTALL}') from None
    from importlib.metadata import PackageNotFoundError, version
    try:
        found = version('rosbags')
    except PackageNotFoundError:
        found = 'unknown'
    needed = [('get_typestore', typesys), ('get_types_from_msg', typesys),
              ('Stores', typesys)]
    missing = [name for name, where in needed if not hasattr(where, name)]
    if not missing:
        missing = [f'Stores.{s}' for s in ('ROS2_JAZZY', 'EMPTY')
                   if not hasattr(typesys.Stores, s)]
    if not missing:
        store = typesys.get_typestore(typesys.Stores.EMPTY)
        missing = [f'Typestore.{m}' for m in ('register', 'generate_msgdef', 'hash_rihs01',
                                              'serialize_cdr', 'deserialize_cdr', 'fielddefs')
                   if not hasattr(store, m)]
    if missing:
        raise MissingDependency(f'rosbags {found} lacks {", ".join(missing)}: {_INSTALL}')
    if found != ROSBAGS_TESTED:
        print(f'note: rosbags {found} (tested with {ROSBAGS_TESTED}); its API checks out',
              file=sys.stderr)
    return found


def project_typestore():
    """Return a rosbags typestore with the Jazzy and the pneumatic_servo_msgs types."""
    require_rosbags()
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(_msg_dir().glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(),
                                        f'pneumatic_servo_msgs/msg/{path.stem}'))
    store.register(types)
    return store


def _msg_dir():
    """Installed .msg files of pneumatic_servo_msgs (the source tree as a fallback)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = pathlib.Path(get_package_share_directory('pneumatic_servo_msgs')) / 'msg'
        if path.is_dir():
            return path
    except Exception:  # noqa: B902 - not on the ament index: use the sources
        pass
    return pathlib.Path(__file__).resolve().parents[2] / 'pneumatic_servo_msgs' / 'msg'


def import_type(type_name):
    """Return the rclpy message class of 'pkg/msg/Type'."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def has_header(store, type_name):
    """Tell whether the type starts with a std_msgs/Header (its CDR then starts with the stamp)."""
    fields = store.fielddefs[type_name][1]
    if not fields:
        return False
    _, (kind, detail) = fields[0]
    return detail == HEADER_TYPE or (isinstance(detail, tuple) and detail[0] == HEADER_TYPE)
