"""Messages of a bag that do not decode as their type: counted, never a traceback.

A file can be intact (every CRC right) and still hold messages that are not what their
channel says: a foreign recorder's JSON on a CDR channel, a payload cut short, a wrong
byte-order flag, a schema lost in a damaged chunk (the type is then unknown). The readers
of the bag (info, analyze, recover, identify, calibrate) decode the bench's messages with
the same functions as the nodes (caster_sim.ros.cdr, caster_bench.sample_loss, rosbags for
the others) and report what fails here, one line per topic, as damage.
"""

from __future__ import annotations

import struct

from rosbags.serde import SerdeError

from caster_sim.ros.cdr import CdrError

IMU_TYPE = 'sensor_msgs/msg/Imu'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
FLOAT64 = 'std_msgs/msg/Float64'
BOOL = 'std_msgs/msg/Bool'
#: What a decoder raises for bytes that are not its type (rosbags: SerdeError and others).
DECODE_ERRORS = (CdrError, SerdeError, ValueError, TypeError, KeyError, IndexError,
                 AttributeError, AssertionError, struct.error, UnicodeDecodeError, OverflowError)


def check(type_name: str, data: bytes) -> None:
    """Raise CdrError if ``data`` is not the CDR of ``type_name`` (the bench's fixed layouts).

    Checked: sensor_msgs/msg/Imu (header and its 37 numbers) and rosgraph_msgs/msg/Clock;
    other types are not checked here.
    """
    from caster_sim.ros.cdr import imu_stamp_vectors

    from ..sample_loss import stamp_ns
    if type_name == IMU_TYPE:
        imu_stamp_vectors(data)
    elif type_name == CLOCK_TYPE:
        stamp_ns(data)


def decodable(messages, expected: dict[str, str], bad: 'Undecodable', typestore):
    """Yield the messages that decode as the type ``expected`` of their topic; count the rest.

    ``messages``: BagMessage items (caster_bench.bag.reader); a message of another type
    than expected, or whose bytes do not decode (the fixed layouts by :func:`check`, the
    others with ``typestore``), goes to ``bad``.
    """
    for m in messages:
        want = expected.get(m.topic)
        try:
            if want is not None and m.type != want:
                raise CdrError(f'the topic is {m.type or "of an unknown type"}, not {want}')
            if m.type in (IMU_TYPE, CLOCK_TYPE):
                check(m.type, m.data)
            else:
                typestore.deserialize_cdr(m.data, m.type)
        except DECODE_ERRORS as exc:
            bad.add(m.topic, m.type, exc)
            continue
        yield m


class Undecodable:
    """The messages that did not decode, per topic: how many and the first reason."""

    def __init__(self):
        self.topics: dict[str, list] = {}     # topic -> [count, type, first reason]

    def add(self, topic: str, type_name: str, exc: BaseException) -> None:
        """Count one message of ``topic`` that did not decode as ``type_name``."""
        entry = self.topics.setdefault(topic, [0, type_name, _reason(exc, type_name)])
        entry[0] += 1

    def __bool__(self) -> bool:
        return bool(self.topics)

    def problems(self) -> list[str]:
        """One line per topic, in the style of the other damage lines."""
        return [f'{topic}: {n} message(s) do not decode as {type_name or "their type"} '
                f'(first: {why})' for topic, (n, type_name, why) in sorted(self.topics.items())]


def _reason(exc: BaseException, type_name: str) -> str:
    if not type_name:
        return 'the type is unknown: its schema is in a damaged part of the file'
    text = ' '.join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 120 else text[:117] + '...'
