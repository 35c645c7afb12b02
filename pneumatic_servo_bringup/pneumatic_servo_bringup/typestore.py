"""
The project's message types for rosbags, and rclpy message classes by their type names.

``project_typestore()`` is a rosbags typestore with ROS 2 Jazzy's types and the
``pneumatic_servo_msgs`` types parsed from their .msg files: it gives the recorder each
type's ``ros2msg`` definition (the text rosbag2 stores as the MCAP schema, dependencies
included) and its RIHS01 hash, and lets tests and tools build and decode messages without a
ROS graph. ``import_type('pkg/msg/Type')`` is the rclpy class of a type name, for a node that
subscribes or publishes a type it only knows by name (rosidl_runtime_py may be missing here).
"""

import importlib
import pathlib

HEADER_TYPE = 'std_msgs/msg/Header'


def project_typestore():
    """Return a rosbags typestore with the Jazzy and the pneumatic_servo_msgs types."""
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
