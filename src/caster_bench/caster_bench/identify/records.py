"""Reading the records that identification and calibration work on, and writing results.

- a free swing of the swivel rig from a bag: the accelerometer of ``/swivel_rig/imu``
  and, if the rig node recorded it, its geometry (``/swivel_rig/geometry``);
- a lateral acceleration at the swivel axis, time_s,accel_y_mps2, from a bench bag
  (``/caster/imu``) or from a CSV of a real accelerometer;
- a ``/**:`` parameter file that the nodes take (never over an existing file).

Every defect of the input is a :class:`RecordError`: one line naming the file and what
is wrong with it (the command line turns it into exit code 2).
"""

from __future__ import annotations

import array
import csv
import json
import math
import os
import struct
from dataclasses import dataclass

import numpy as np

from caster_sim.physics.params import ParameterError
from caster_sim.ros.contract import IMU_TOPIC, RIG_GEOMETRY_TOPIC, RIG_IMU_TOPIC
from caster_sim.user_files import MIB, iter_lines

from caster_sim.ros.cdr import imu_stamp_accel, imu_stamp_vectors

from .. import outputs

CSV_COLUMNS = ('time_s', 'accel_y_mps2')
MIN_SAMPLES = 100
CSV_LIMIT = 256 * MIB      # about 9 million rows: two and a half hours at 1 kHz


class RecordError(ParameterError):
    """A record that cannot be used (the message names the file and the defect)."""


@dataclass
class Swing:
    """A recorded swing of the swivel pendulum rig.

    t [s] (stamps), accel and gyro (n, 3) in the accelerometer frame [m/s^2, rad/s];
    geometry: the rig parameters the node published, if recorded.
    """

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    geometry: dict | None
    source: str


def _open_bag(path: str, topic: str):
    from ..bag.reader import Bag
    try:
        bag = Bag(path)
        topics = bag.topics()
    except (FileNotFoundError, OSError, ValueError) as exc:
        raise RecordError(f'{path}: not a readable bag ({exc})') from None
    if topic not in topics or topics[topic].count == 0:
        have = ', '.join(sorted(t for t, s in topics.items() if s.count)) or 'none'
        raise RecordError(f'{path}: no messages on {topic} (topics in the bag: {have}); '
                          'choose one with --topic')
    if topics[topic].type != 'sensor_msgs/msg/Imu':
        raise RecordError(f'{path}: {topic} is {topics[topic].type}, not sensor_msgs/msg/Imu')
    return bag


def _sorted_unique(t: np.ndarray, *series):
    """Sort the samples by stamp, a stamp received twice kept once (as the analysis does)."""
    order = np.argsort(t, kind='stable')
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.empty(0, bool)
    return (t[keep],) + tuple(s[order][keep] for s in series)


def _messages(bag, path: str, topic: str, extra: tuple[str, ...] = ()):
    """Return the messages of ``topic`` (sensor_msgs/Imu) and ``extra``; RecordError if bad."""
    from rosbags.typesys import Stores, get_typestore

    from ..bag.payloads import IMU_TYPE, Undecodable, decodable
    bad = Undecodable()
    out = list(decodable(bag.messages([topic, *extra]), {topic: IMU_TYPE}, bad,
                         get_typestore(Stores.ROS2_JAZZY)))
    if bad:
        raise RecordError(f'{path}: {bad.problems()[0]}; the record cannot be used as it is')
    return out


def load_swing(path: str, topic: str = RIG_IMU_TOPIC) -> Swing:
    """Read the accelerometer (and gyro) of ``topic`` in the bag at ``path``."""
    bag = _open_bag(path, topic)
    rows, geometry = [], None
    for m in _messages(bag, path, topic, (RIG_GEOMETRY_TOPIC,)):
        if m.topic == topic:
            t, w, a = imu_stamp_vectors(m.data)
            rows.append((t, *w, *a))
        elif geometry is None:
            geometry = _geometry(m, path)
    data = np.asarray(rows, dtype=float)
    t, gyro, accel = _sorted_unique(data[:, 0], data[:, 1:4], data[:, 4:7])
    _check_samples(path, topic, t, accel)
    return Swing(t, accel, gyro, geometry, path)


def _geometry(msg, path: str) -> dict | None:
    # std_msgs/String in CDR: encapsulation header, uint32 length (with the NUL), bytes
    try:
        e = '<' if msg.data[1] == 1 else '>'
        (n,) = struct.unpack_from(e + 'I', msg.data, 4)
        values = json.loads(bytes(msg.data[8:8 + n]).rstrip(b'\0').decode())
        return {str(k): float(v) for k, v in dict(values).items()}
    except (ValueError, TypeError, IndexError, struct.error, UnicodeDecodeError) as exc:
        raise RecordError(f'{path}: {RIG_GEOMETRY_TOPIC} is not the rig geometry as JSON '
                          f'({exc})') from None


def _check_samples(path: str, what: str, t: np.ndarray, values: np.ndarray) -> None:
    if t.size < MIN_SAMPLES:
        raise RecordError(f'{path}: {what} has {t.size} samples, too short (at least '
                          f'{MIN_SAMPLES})')
    bad = ~np.isfinite(values).reshape(t.size, -1).all(axis=1) | ~np.isfinite(t)
    if bad.any():
        i = int(np.argmax(bad))
        raise RecordError(f'{path}: {what} sample {i} (t={t[i]!r}) is not finite')


def load_lateral(path: str, topic: str = IMU_TOPIC, notes: list | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], lateral acceleration [m/s^2]) from a bench bag or a CSV time_s,accel_y_mps2.

    ``notes`` collects what the user should know about the record (a CSV's cut-off last
    line).
    """
    if os.path.isfile(path) and not path.endswith('.mcap'):
        return read_csv(path, notes)
    bag = _open_bag(path, topic)
    data = np.asarray([imu_stamp_accel(m.data) for m in _messages(bag, path, topic)],
                      dtype=float)
    t, a = _sorted_unique(data[:, 0], data[:, 1])
    _check_samples(path, topic, t, a)
    return t, a


def read_csv(path: str, notes: list | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV with the columns time_s and accel_y_mps2 (others ignored).

    Checked row by row: every value a finite number, time strictly increasing, no column
    named twice, the header not again further down (two files joined). A last line
    without its line break may be cut off (a file left by an interrupted write): it is not
    used, and ``notes`` says so. At most CSV_LIMIT bytes are read, streaming (memory: 16
    bytes a row).
    """
    last = {'line': None}

    def lines():
        for line in iter_lines(path, '', CSV_LIMIT):
            last['line'] = line
            yield line
    t, a = array.array('d'), array.array('d')
    reader = csv.reader(lines())
    try:
        header = [h.strip() for h in next(reader, [])]
        missing = [c for c in CSV_COLUMNS if c not in header]
        if missing:
            raise RecordError(f'{path}: missing column(s) {", ".join(missing)} (header '
                              f'{_clip(",".join(header)) or "empty"}; expected '
                              f'{",".join(CSV_COLUMNS)})')
        twice = sorted({h for h in header if header.count(h) > 1 and h in CSV_COLUMNS})
        if twice:
            raise RecordError(f'{path}: the header names {", ".join(twice)} twice; give each '
                              'column once')
        cols = [header.index(c) for c in CSV_COLUMNS]
        pending = None
        for row in reader:
            if pending is not None:
                _take(path, pending, cols, t, a, header)
            pending = (reader.line_num, row) if row else None
        if pending is not None:
            if last['line'] is not None and not last['line'].endswith(('\n', '\r')):
                if notes is not None:
                    notes.append(f'the last line of {path} (line {pending[0]}) has no line '
                                 'break: it may be cut off (a file left by an interrupted '
                                 'write); it was not used')
            else:
                _take(path, pending, cols, t, a, header)
    except csv.Error as exc:
        raise RecordError(f'{path}: line {reader.line_num}: not CSV ({exc})') from None
    t, a = np.frombuffer(t, dtype=float), np.frombuffer(a, dtype=float)
    if t.size < MIN_SAMPLES:
        raise RecordError(f'{path}: {t.size} samples, too short (at least {MIN_SAMPLES})')
    return t, a


def _clip(text: str, n: int = 60) -> str:
    return text if len(text) <= n else text[:n] + '...'


def _take(path: str, item, cols, t, a, header) -> None:
    line, row = item
    if [c.strip() for c in row] == header:
        raise RecordError(f'{path}: line {line} repeats the header: two records joined? '
                          'give one record')
    try:
        x = [float(row[c]) for c in cols]
    except (IndexError, ValueError):
        raise RecordError(f'{path}: line {line} {_clip(",".join(row))!r} does not hold two '
                          'numbers time_s, accel_y_mps2') from None
    if not all(math.isfinite(v) for v in x):
        raise RecordError(f'{path}: line {line}: {x[0]!r}, {x[1]!r} is not finite')
    if t and x[0] <= t[-1]:
        raise RecordError(f'{path}: line {line}: time_s={x[0]!r} does not increase '
                          f'(previous {t[-1]!r})')
    t.append(x[0])
    a.append(x[1])


def write_csv(path: str, t, a) -> None:
    """time_s,accel_y_mps2 rows, whole or not at all; an existing file is never replaced."""
    with outputs.new_file(path, 'w', newline='') as f:
        f.write(','.join(CSV_COLUMNS) + '\n')
        for ti, ai in zip(np.asarray(t, float).tolist(), np.asarray(a, float).tolist()):
            f.write(f'{ti!r},{ai!r}\n')


def write_params(path: str, values: dict[str, float], comment: str) -> None:
    """Write a ``/**:`` parameter file of ``values`` (doubles) that every node takes.

    Whole or not at all; an existing file is refused, never overwritten.
    """
    from ..bench.definition import format_value
    lines = [f'# {c}' for c in comment.splitlines()]
    lines += ['/**:', '  ros__parameters:']
    lines += [f'    {k}: {format_value(float(v))}' for k, v in values.items()]
    outputs.write_text(path, '\n'.join(lines) + '\n')
