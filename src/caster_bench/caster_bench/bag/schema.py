"""ros2msg schema texts and type hashes from the interface files in the ament prefix.

An MCAP schema of encoding ``ros2msg`` holds the ``.msg`` text of the type followed by the
text of every type it depends on, each after a line of 80 ``=`` and ``MSG: pkg/Type``
(rosbag2_storage_mcap's ``MessageDefinitionCache``). Dependencies are found the way rosbag2
finds them: every field type at the start of a line that is not a primitive, a name
without a package meaning the package of the file it appears in; they are appended depth
first, each once, in sorted order per file. The texts come from ``share/<pkg>/msg/<Type>.msg``
of the package's ament prefix, the type hash (RIHS01) from ``share/<pkg>/msg/<Type>.json``
that rosidl installs next to it.
"""

from __future__ import annotations

import json
import os
import re
import threading

DELIMITER = '=' * 80 + '\n'

_TYPENAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# A field type at the start of a line: "pkg/Type[] name", "Type name", "float64[9] name".
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})


class SchemaError(LookupError):
    """No interface definition for a type name in the ament prefix."""


def split_type(type_name: str) -> tuple[str, str, str]:
    """Split ``'sensor_msgs/msg/Imu'`` (or ``'sensor_msgs/Imu'``) into its three parts."""
    m = _TYPENAME.match(type_name)
    if not m:
        raise SchemaError(f'type name {type_name!r} is not of the form pkg/msg/Type')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def short_name(type_name: str) -> str:
    """``'sensor_msgs/msg/Imu'`` -> ``'sensor_msgs/Imu'`` (the form used after ``MSG:``)."""
    pkg, _, name = split_type(type_name)
    return f'{pkg}/{name}'


def parse_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of one ``.msg`` text, sorted (``pkg/Type`` form)."""
    deps = set()
    for m in _FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{package}/{t}')
    return sorted(deps)


def _share_directory(package: str) -> str:
    from ament_index_python.packages import (PackageNotFoundError,
                                             get_package_share_directory)
    try:
        return get_package_share_directory(package)
    except PackageNotFoundError:
        raise SchemaError(
            f'package {package!r} is not in the ament index (AMENT_PREFIX_PATH='
            f"{os.environ.get('AMENT_PREFIX_PATH', '')!r})") from None


class MessageDefinitions:
    """Cache of ``.msg`` texts, full schema texts and type hashes (thread safe)."""

    def __init__(self, share_directory=_share_directory):
        self._share = share_directory
        self._texts: dict[str, str] = {}
        self._full: dict[str, str] = {}
        self._hashes: dict[str, str] = {}
        self._lock = threading.Lock()

    def _path(self, type_name: str, ext: str) -> str:
        pkg, ns, name = split_type(type_name)
        return os.path.join(self._share(pkg), ns, name + ext)

    def msg_text(self, type_name: str) -> str:
        """Return the ``.msg`` text of ``type_name`` from the ament prefix."""
        key = short_name(type_name)
        if key not in self._texts:
            path = self._path(type_name, '.msg')
            try:
                with open(path, encoding='utf-8') as f:
                    self._texts[key] = f.read()
            except FileNotFoundError:
                raise SchemaError(f'no .msg definition for {type_name!r} ({path})') from None
        return self._texts[key]

    def full_text(self, type_name: str) -> str:
        """Return the ros2msg schema text of ``type_name`` with all its dependencies."""
        with self._lock:
            key = short_name(type_name)
            if key not in self._full:
                seen: set[str] = set()
                self._full[key] = self._append(key, seen, 50)
            return self._full[key]

    def _append(self, name: str, seen: set[str], depth: int) -> str:
        if depth <= 0:
            raise SchemaError(f'definition of {name} nests too deep')
        text = self.msg_text(name)
        result = text
        for dep in parse_dependencies(text, split_type(name)[0]):
            if dep in seen:
                continue
            seen.add(dep)
            result += '\n' + DELIMITER + f'MSG: {dep}\n' + self._append(dep, seen, depth - 1)
        return result

    def type_hash(self, type_name: str) -> str:
        """RIHS01 type hash of ``type_name`` (from the installed ``.json``), '' if unknown."""
        pkg, ns, name = split_type(type_name)
        full = f'{pkg}/{ns}/{name}'
        with self._lock:
            if full not in self._hashes:
                value = ''
                try:
                    with open(self._path(type_name, '.json'), encoding='utf-8') as f:
                        for entry in json.load(f).get('type_hashes', []):
                            if entry.get('type_name') == full:
                                value = entry.get('hash_string', '')
                                break
                except (OSError, ValueError, SchemaError):
                    value = ''
                self._hashes[full] = value
            return self._hashes[full]


_default = MessageDefinitions()


def full_text(type_name: str) -> str:
    """Return the ros2msg schema text of ``type_name`` with all its dependencies."""
    return _default.full_text(type_name)


def type_hash(type_name: str) -> str:
    """Return the RIHS01 type hash of ``type_name``."""
    return _default.type_hash(type_name)
