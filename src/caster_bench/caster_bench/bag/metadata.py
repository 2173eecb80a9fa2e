"""rosbag2 ``metadata.yaml``, version 9 (ROS 2 Jazzy), and the QoS YAML of channels.

Layout (rosbag2_storage's ``yaml.hpp`` for Jazzy)::

    rosbag2_bagfile_information:
      version: 9
      storage_identifier: mcap
      duration: {nanoseconds: N}
      starting_time: {nanoseconds_since_epoch: N}
      message_count: N
      topics_with_message_count:
        - topic_metadata: {name, type, serialization_format: cdr,
                           offered_qos_profiles: [ {history: keep_last, depth, reliability,
                           durability, deadline: {sec, nsec}, lifespan, liveliness,
                           liveliness_lease_duration, avoid_ros_namespace_conventions} ],
                           type_description_hash: RIHS01_...}
          message_count: N
      compression_format: ""
      compression_mode: ""
      relative_file_paths: [<bag>_0.mcap, ...]
      files: [ {path, starting_time, duration, message_count} ]
      custom_data: {str: str}
      ros_distro: jazzy

Version 9 writes ``offered_qos_profiles`` as a YAML list with the policies as lower-case
names; the MCAP channel metadata ``offered_qos_profiles`` holds the same list as YAML text.
"""

from __future__ import annotations

import os
from typing import Any, Iterable, Mapping

import yaml

from caster_sim.user_files import MIB, InputFileError, load_yaml, read_text

VERSION = 9
METADATA_LIMIT = 4 * MIB    # a bag of thousands of files has some 100 kB
ROS_DISTRO = 'jazzy'
METADATA_FILE = 'metadata.yaml'
INFINITE_SEC, INFINITE_NSEC = 9223372036, 854775807   # RMW_DURATION_INFINITE

_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node',
               3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'}


class MetadataError(ValueError):
    """metadata.yaml missing or not a rosbag2 bag's."""


def _duration(d) -> dict[str, int]:
    """Convert an rclpy Duration (or ns) to {sec, nsec}; infinite as rmw writes it."""
    ns = getattr(d, 'nanoseconds', d)
    ns = int(ns) if ns is not None else 0
    if ns >= INFINITE_SEC * 10**9 + INFINITE_NSEC:
        return {'sec': INFINITE_SEC, 'nsec': INFINITE_NSEC}
    return {'sec': ns // 10**9, 'nsec': ns % 10**9}


def _policy(value, names: Mapping[int, str]) -> str:
    return names.get(int(getattr(value, 'value', value)), 'unknown')


def qos_to_dict(qos) -> dict[str, Any]:
    """Return an rclpy ``QoSProfile`` as rosbag2 v9 writes it."""
    return {
        'history': _policy(qos.history, _HISTORY),
        'depth': int(qos.depth),
        'reliability': _policy(qos.reliability, _RELIABILITY),
        'durability': _policy(qos.durability, _DURABILITY),
        'deadline': _duration(qos.deadline),
        'lifespan': _duration(qos.lifespan),
        'liveliness': _policy(qos.liveliness, _LIVELINESS),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: Iterable[Mapping[str, Any]]) -> str:
    """Return the channel metadata ``offered_qos_profiles`` (YAML list, '' when empty)."""
    profiles = list(profiles)
    if not profiles:
        return ''
    return yaml.safe_dump(profiles, default_flow_style=False, sort_keys=False).strip()


def parse_qos_yaml(text: str) -> list[dict[str, Any]]:
    """Parse the channel metadata ``offered_qos_profiles`` (YAML list; [] if it is not one).

    Bounded as every YAML a user's file holds (caster_sim.user_files: no alias bomb).
    """
    if not text:
        return []
    try:
        data = load_yaml(text, 'offered_qos_profiles')
    except InputFileError:
        return []
    return [q for q in data if isinstance(q, dict)] if isinstance(data, list) else []


def topic_entry(name: str, type_name: str, qos_profiles: Iterable[Mapping[str, Any]],
                type_hash: str, count: int) -> dict[str, Any]:
    """Return one entry of ``topics_with_message_count``."""
    return {
        'topic_metadata': {
            'name': name,
            'type': type_name,
            'serialization_format': 'cdr',
            'offered_qos_profiles': [dict(q) for q in qos_profiles],
            'type_description_hash': type_hash,
        },
        'message_count': int(count),
    }


def file_entry(path: str, start_ns: int, end_ns: int, count: int) -> dict[str, Any]:
    """Return one entry of ``files``."""
    return {
        'path': path,
        'starting_time': {'nanoseconds_since_epoch': int(start_ns)},
        'duration': {'nanoseconds': int(max(0, end_ns - start_ns))},
        'message_count': int(count),
    }


def bag_metadata(files: list[dict[str, Any]], topics: list[dict[str, Any]],
                 custom_data: Mapping[str, str] | None = None,
                 compression_format: str = '', compression_mode: str = '') -> dict[str, Any]:
    """Return the whole document; its time span covers all files with messages."""
    with_msgs = [f for f in files if f['message_count'] > 0]
    if with_msgs:
        start = min(f['starting_time']['nanoseconds_since_epoch'] for f in with_msgs)
        end = max(f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                  for f in with_msgs)
    else:
        start = end = 0
    return {'rosbag2_bagfile_information': {
        'version': VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(end - start)},
        'starting_time': {'nanoseconds_since_epoch': int(start)},
        'message_count': int(sum(t['message_count'] for t in topics)),
        'topics_with_message_count': topics,
        'compression_format': compression_format,
        'compression_mode': compression_mode,
        'relative_file_paths': [f['path'] for f in files],
        'files': files,
        'custom_data': {str(k): str(v) for k, v in (custom_data or {}).items()},
        'ros_distro': ROS_DISTRO,
    }}


def dump(document: Mapping[str, Any]) -> str:
    """Return ``document`` as YAML, keys in the order given."""
    return yaml.safe_dump(dict(document), default_flow_style=False, sort_keys=False)


def serialized_for_mcap(document: Mapping[str, Any]) -> str:
    """Return the ``serialized_metadata`` of the MCAP metadata record ``rosbag2``."""
    return dump(document['rosbag2_bagfile_information'])


def write(bag_dir: str, document: Mapping[str, Any], fsync: bool = True) -> str:
    """Write ``<bag_dir>/metadata.yaml`` atomically (temporary file, [fsync,] rename).

    The rename alone is atomic for a process that dies; ``fsync`` also covers a machine
    that does (the recorder's periodic checkpoints skip it, to never stall).
    """
    path = os.path.join(bag_dir, METADATA_FILE)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(dump(document))
        f.flush()
        if fsync:
            os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def read(bag_dir: str) -> dict[str, Any]:
    """Read the ``rosbag2_bagfile_information`` mapping of a bag directory.

    Read bounded (caster_sim.user_files): a FIFO or a device in its place, a file beyond
    METADATA_LIMIT, an alias bomb or deep nesting is a MetadataError, never a hang.
    """
    path = os.path.join(bag_dir, METADATA_FILE)
    if not os.path.lexists(path):
        raise MetadataError(f'{bag_dir}: no {METADATA_FILE} (not a rosbag2 bag directory, or '
                            'a recording that was killed: try `caster-bench recover`)')
    try:
        doc = load_yaml(read_text(path, '', METADATA_LIMIT), repr(path))
    except InputFileError as exc:
        text = str(exc)
        if 'not valid YAML' in text or 'not a UTF-8' in text or 'not a text' in text:
            raise MetadataError(f'{path}: not valid YAML ({text.split(": ", 1)[-1]})') \
                from None
        raise MetadataError(text) from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise MetadataError(f'{path}: no rosbag2_bagfile_information')
    return info
