"""Messages to YAML/CSV and YAML values into messages, as rosidl_runtime_py does it.

``ros2 topic echo`` prints :func:`message_to_yaml` (block style, fields in declaration
order, arrays as lists, bytes as characters, ``width`` unlimited, then ``---``);
``ros2 topic pub`` and ``ros2 service call`` fill a message from a YAML mapping with
:func:`set_message_fields` (nested mappings into nested messages, lists into arrays,
``auto`` headers and ``now`` times stamped at publication). rosidl_runtime_py is not on
PyPI; this is the same behaviour written against the rosidl_parser types the wheels ship.
"""

from __future__ import annotations

import array
from collections import OrderedDict
import functools
import importlib
import sys
from typing import Any, Callable

import numpy
from rosidl_parser import definition as idl
import yaml


class _OrderedDumper(yaml.SafeDumper):
    """A YAML dumper that writes an OrderedDict as a plain mapping, in its order."""


def _represent_ordered(dumper, data):
    return dumper.represent_mapping('tag:yaml.org,2002:map', list(data.items()))


_OrderedDumper.add_representer(OrderedDict, _represent_ordered)


def _type_name(value_type) -> str:
    if isinstance(value_type, idl.BasicType):
        return value_type.typename
    if isinstance(value_type, idl.AbstractString):
        return 'string'
    if isinstance(value_type, idl.AbstractWString):
        return 'wstring'
    if isinstance(value_type, idl.NamedType):
        return value_type.name
    if isinstance(value_type, idl.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    return 'unknown'


def _array_summary(value, field_type) -> str:
    """Return what ``--no-arr`` prints instead of an array field."""
    name = _type_name(field_type.value_type)
    if isinstance(field_type, idl.Array):
        return f'<array type: {name}[{field_type.size}]>'
    if isinstance(field_type, idl.BoundedSequence):
        return f'<sequence type: {name}[{field_type.maximum_size}], length: {len(value)}>'
    if isinstance(field_type, idl.UnboundedSequence):
        return f'<sequence type: {name}, length: {len(value)}>'
    return 'unknown'


def _fields(msg) -> list[tuple[str, Any]]:
    """Field names with their rosidl types, in declaration order."""
    return list(zip(msg.get_fields_and_field_types().keys(), msg.SLOT_TYPES))


def is_message(value) -> bool:
    """Tell whether ``value`` is a ROS message instance (not a field value)."""
    return hasattr(value, 'SLOT_TYPES') and hasattr(value, 'get_fields_and_field_types')


def message_to_ordereddict(msg, *, truncate_length: int | None = None, no_arr: bool = False,
                           no_str: bool = False) -> OrderedDict:
    """Return the message as an OrderedDict of its fields (nested messages as dicts)."""
    out = OrderedDict()
    for name, field_type in _fields(msg):
        out[name] = _convert(getattr(msg, name, None), field_type, truncate_length,
                             no_arr, no_str)
    return out


def _convert(value, field_type, truncate_length, no_arr, no_str):
    if isinstance(value, bytes):
        if truncate_length is not None and len(value) > truncate_length:
            return ''.join(chr(c) for c in value[:truncate_length]) + '...'
        return ''.join(chr(c) for c in value)
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + '...'
        return value
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        if no_arr and field_type is not None:
            return _array_summary(value, field_type)
        items = list(value)
        cut = truncate_length is not None and len(items) > truncate_length
        if cut:
            items = items[:truncate_length]
        items = [_convert(v, None, truncate_length, no_arr, no_str) for v in items]
        return items + ['...'] if cut else items   # lists: the safe dumper has no tuple
    if isinstance(value, dict):
        return {_convert(k, None, None, False, False):
                _convert(v, None, truncate_length, no_arr, no_str) for k, v in value.items()}
    if isinstance(value, numpy.number):
        return value.item()
    if isinstance(value, (bool, float, int)) or value is None:
        return value
    return message_to_ordereddict(value, truncate_length=truncate_length, no_arr=no_arr,
                                  no_str=no_str)


def message_to_yaml(msg, *, truncate_length: int | None = None, no_arr: bool = False,
                    no_str: bool = False, flow_style: bool = False) -> str:
    """Return the message as ros2 topic echo prints it (YAML, one key per field)."""
    return yaml.dump(message_to_ordereddict(msg, truncate_length=truncate_length,
                                            no_arr=no_arr, no_str=no_str),
                     Dumper=_OrderedDumper, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style)


def message_to_csv(msg, *, truncate_length: int | None = None, no_arr: bool = False,
                   no_str: bool = False) -> str:
    """Return every field of the message, recursively, separated by commas."""
    def text(value, field_type=None) -> str:
        if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
            if no_arr and field_type is not None:
                return _array_summary(value, field_type)
            parts = []
            for i, v in enumerate(value):
                if truncate_length is not None and i >= truncate_length:
                    parts.append('...')
                    break
                parts.append(text(v))
            return ','.join(parts)
        if isinstance(value, (bool, bytes, float, int, str, numpy.number)):
            if no_str and isinstance(value, str):
                value = f'<string length: <{len(value)}>>'
            elif isinstance(value, (bytes, str)) and truncate_length is not None \
                    and len(value) > truncate_length:
                value = value[:truncate_length] + (b'...' if isinstance(value, bytes) else '...')
            return str(value)
        return message_to_csv(value, truncate_length=truncate_length, no_arr=no_arr,
                              no_str=no_str)
    return ','.join(text(getattr(msg, name), field_type) for name, field_type in _fields(msg))


def _import_namespaced(value_type):
    module = importlib.import_module('.'.join(value_type.namespaces))
    return getattr(module, value_type.name)


def set_message_fields(msg, values, *, expand_header_auto: bool = False,
                       expand_time_now: bool = False) -> list[Callable]:
    """Fill ``msg`` from a mapping of field names to values (nested mappings for messages).

    With ``expand_header_auto`` a ``std_msgs/Header`` given as ``auto`` and with
    ``expand_time_now`` a ``builtin_interfaces/Time`` given as ``now`` are left to be
    stamped: the returned setters take the time to put there. Raises AttributeError for
    a field the message does not have, TypeError/ValueError for a value of the wrong kind.
    """
    setters: list[Callable] = []
    _fill(msg, values, setters, expand_header_auto, expand_time_now)
    return setters


def _fill(msg, values, setters, header_auto, time_now) -> None:
    # Jazzy's rosidl checks a field's type and range only under ROS_PYTHON_CHECK_FIELDS=1;
    # unchecked, 300 goes out as an int8 wrapped and 2**70 fails inside publish
    if hasattr(msg, '_check_fields'):
        msg._check_fields = True
    try:
        items = values.items()
    except AttributeError:
        raise TypeError(f"Value '{values}' is expected to be a dictionary but is a "
                        f'{type(values).__name__}') from None
    slot_types = dict(_fields(msg))
    for name, given in items:
        current = getattr(msg, name)
        kind = type(current)
        qualified = f'{kind.__module__}.{kind.__name__}'
        if kind is array.array:
            value = array.array(current.typecode, given)
        elif kind is numpy.ndarray:
            value = numpy.array(given, dtype=current.dtype)
        elif type(given) is kind:
            value = given
        elif qualified == 'std_msgs.msg._header.Header' and given == 'auto' and header_auto:
            setters.append(functools.partial(setattr, current, 'stamp'))
            continue
        elif qualified == 'builtin_interfaces.msg._time.Time' and given == 'now' and time_now:
            setters.append(functools.partial(setattr, msg, name))
            continue
        else:
            try:
                value = kind(given)
            except TypeError:
                value = kind()
                _fill(value, given, setters, header_auto, time_now)
        field_type = slot_types[name]
        if isinstance(field_type, idl.AbstractNestedType) and \
                isinstance(field_type.value_type, idl.NamespacedType):
            element = _import_namespaced(field_type.value_type)
            for i in range(len(value)):
                sub = element()
                _fill(sub, value[i], setters, header_auto, time_now)
                value[i] = sub
        setattr(msg, name, value)
