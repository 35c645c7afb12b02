"""
rosbag2's bag metadata (version 9) and offered QoS profiles, as ``metadata.yaml`` holds them.

``bagfile_information`` is the ``rosbag2_bagfile_information`` mapping of one single-file
MCAP bag; ``qos_profile`` one offered QoS profile; ``yaml_text`` the YAML both are written
as (ruamel's safe dumper, block style, sorted keys: what rosbags and rosbag2 write).
"""

from io import StringIO

METADATA_VERSION = 9
_NS = 1_000_000_000
_NEVER = 2 ** 63 - 1

# rmw's QoS policy values by name, as rosbag2 writes them (the index is the rmw enum value).
HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')


def _duration(ns):
    if ns is None or ns >= _NEVER or ns < 0:  # "infinite" in rmw: rosbag2 writes 0 as well
        ns = 0
    sec, nsec = divmod(int(ns), _NS)
    return {'sec': sec, 'nsec': nsec}


def qos_profile(history=1, depth=0, reliability=1, durability=2, deadline_ns=0,
                lifespan_ns=0, liveliness=1, liveliness_lease_duration_ns=0,
                avoid_ros_namespace_conventions=False):
    """One offered QoS profile as rosbag2 v9 stores it; policies are rmw's enum values."""
    return {
        'history': HISTORY[int(history)],
        'depth': int(depth),
        'reliability': RELIABILITY[int(reliability)],
        'durability': DURABILITY[int(durability)],
        'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns),
        'liveliness': LIVELINESS[int(liveliness)],
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def _yaml(data):
    """Block-style YAML with sorted keys: ruamel's safe dumper, as rosbags and rosbag2 write."""
    from ruamel.yaml import YAML
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


def yaml_text(data):
    """Block-style YAML with sorted keys: ruamel's safe dumper, as rosbags and rosbag2 write."""
    from ruamel.yaml import YAML
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


def bagfile_information(file_name, channels, start_ns, end_ns, ros_distro):
    """
    Return the metadata of a bag of one MCAP file.

    ``channels``: objects with topic, type_name, serialization_format, offered_qos, rihs01
    and count (``bag_writer.Channel``); ``start_ns``/``end_ns``: the earliest and latest
    log time written.
    """
    duration = max(0, end_ns - start_ns)
    count = sum(c.count for c in channels)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'relative_file_paths': [file_name],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': c.topic, 'type': c.type_name,
                                'serialization_format': c.serialization_format,
                                'offered_qos_profiles': c.offered_qos,
                                'type_description_hash': c.rihs01},
             'message_count': c.count} for c in channels],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': file_name, 'starting_time': {'nanoseconds_since_epoch': start_ns},
                   'duration': {'nanoseconds': duration}, 'message_count': count}],
        'custom_data': None,
        'ros_distro': ros_distro,
    }
