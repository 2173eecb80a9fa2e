"""One status of a bench node on ``/diagnostics``, built the same way by every node."""

from __future__ import annotations

from typing import Iterable, Mapping, Union

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def status_array(node, level: int, message: str,
                 values: Union[Mapping[str, str], Iterable[tuple[str, str]]],
                 name: str, hardware_id: str) -> DiagnosticArray:
    """Build a DiagnosticArray of one status ``name``, stamped with ``node``'s clock.

    ``level`` is a ``DiagnosticStatus`` level, ``values`` the key/value texts (a mapping
    or pairs, in the order given).
    """
    pairs = values.items() if isinstance(values, Mapping) else values
    msg = DiagnosticArray(status=[DiagnosticStatus(
        level=level, name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in pairs])])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg
