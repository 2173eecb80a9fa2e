"""The CDR bytes of the bench's fixed-layout messages: encoding templates and decoders.

The one place where the serialized form of ``sensor_msgs/Imu`` (and of the simulator's
``/caster/state`` JointState and the ``/caster/swivel_torque`` WrenchStamped) is known:

* encoding: :class:`CdrTemplate` serializes a template message once through rclpy,
  locates the byte offsets of the fields that change (stamp, vectors) with sentinel values
  and checks them against rclpy's own serialization; a chunk of messages is then one numpy
  array, published row by row as serialized bytes (3,000 Imu/s at real_time_factor 3 on
  two cores), a single command one patched copy of the template;
* decoding: :func:`imu_stamp_accel`, :func:`imu_stamp_vectors`, :func:`header_stamp_ns`,
  :func:`torque_command`, :func:`state_roller_speed` read the fields straight from the
  bytes of any publisher (any
  frame_id length, either byte order). The detector (live) and the analysis (from a bag)
  decode with the same functions, so a recording judged again offline sees what the
  detector saw.

Decoding is plain ``struct`` on the bytes (no rclpy deserialization); the encoder imports
rclpy's serialization and the message types when a template is built.
"""

from __future__ import annotations

import struct
from typing import Any, Mapping

import numpy as np

from caster_sim.ros.contract import STATE_NAMES, SWIVEL_FRAME

# CDR layout after the 4-byte encapsulation header: header.stamp int32 sec + uint32
# nanosec, frame_id uint32 length (with the NUL) + bytes, then 8-aligned doubles.
# Imu doubles from there: orientation (4), its covariance (9), angular_velocity (3), its
# covariance (9), linear_acceleration (3), its covariance (9).
_IMU_GYRO = 4 + 9
_IMU_ACCEL = 4 + 9 + 3 + 9
_WRENCH_TORQUE = 3              # WrenchStamped: force (3), torque (3)


class CdrTemplate:
    """Serialized messages of one type whose layout is fixed, built a chunk at a time.

    ``msg`` is a template (strings, sequence lengths and constant fields as they will be
    published). ``fields`` maps a name to ``(dtype, count, setter)``: ``setter(msg,
    values)`` writes ``count`` numbers into the message (e.g. a stamp, a Vector3, a
    4-element position). The byte offset of every field in rclpy's serialization is found
    by writing unique sentinel values; a second set of values written at those offsets
    must deserialize to the message rclpy would send with them (compared field by field,
    not byte by byte: CDR alignment padding is not initialised), so a layout that cannot be
    patched this way is refused at startup instead of publishing garbage.
    """

    def __init__(self, msg, fields: Mapping[str, tuple[str, int, Any]]):
        from rclpy.serialization import deserialize_message, serialize_message
        self._fields = dict(fields)
        marks = {name: self._sentinels(k, dtype, count)
                 for k, (name, (dtype, count, _)) in enumerate(self._fields.items())}
        for name, (_, _, setter) in self._fields.items():
            setter(msg, marks[name].tolist())
        template = serialize_message(msg)
        offsets = []
        for name, values in marks.items():
            pattern = values.tobytes()
            at = template.find(pattern)
            if at < 0 or template.find(pattern, at + 1) >= 0:
                raise RuntimeError(f'cannot locate field {name} in a serialized '
                                   f'{type(msg).__name__}')
            offsets.append(at)
        self.dtype = np.dtype({'names': list(self._fields),
                               'formats': [(dt, (n,)) for dt, n, _ in self._fields.values()],
                               'offsets': offsets, 'itemsize': len(template)})
        self._template = np.frombuffer(template, dtype=np.uint8)
        self._packers = {name: (struct.Struct(f'<{n}{np.dtype(dt).char}'), at)
                         for (name, (dt, n, _)), at in zip(self._fields.items(), offsets)}
        # check: patched bytes == rclpy's own serialization, for other values
        check = {name: self._sentinels(k + 17, dt, n)
                 for k, (name, (dt, n, _)) in enumerate(self._fields.items())}
        for name, (_, _, setter) in self._fields.items():
            setter(msg, check[name].tolist())
        patched = self.encode(1, **{k: v[None, :] for k, v in check.items()})[0].tobytes()
        single = self.encode_one(**{k: v.tolist() for k, v in check.items()})
        for data in (patched, single):
            if not _same_message(deserialize_message(data, type(msg)), msg):
                raise RuntimeError(f'patching a serialized {type(msg).__name__} does not '
                                   'reproduce rclpy serialization')

    @staticmethod
    def _sentinels(k: int, dtype: str, count: int) -> np.ndarray:
        base = 0x1F3A5C00 + 0x100 * k
        if np.dtype(dtype).kind == 'f':
            return np.array([(base + i) * 1.0e-3 + 0.123456789 for i in range(count)], dtype)
        return np.array([base + i for i in range(count)], dtype)

    def encode(self, n: int, **values) -> np.ndarray:
        """Serialize n messages: return ``(n, size)`` uint8 rows, one serialized message per row.

        ``values[name]`` has shape ``(n, count)`` (or broadcasts to it), or is a list of
        ``count`` columns of length ``n`` (no stacked copy: a one-sample chunk costs little).
        """
        raw = np.empty((n, self.dtype.itemsize), dtype=np.uint8)
        raw[:] = self._template
        rec = raw.view(self.dtype).reshape(n)
        for name, v in values.items():
            if isinstance(v, list):
                field = rec[name]
                for j, column in enumerate(v):
                    field[:, j] = column
            else:
                rec[name] = v
        return raw

    def encode_one(self, **values) -> bytes:
        """Serialize one message (``values[name]`` a sequence of ``count`` numbers).

        Without numpy's per-call overhead: the hot path of a controller.
        """
        buf = bytearray(self._template)
        for name, v in values.items():
            packer, at = self._packers[name]
            packer.pack_into(buf, at, *v)
        return bytes(buf)


def _same_message(a, b) -> bool:
    """Field-by-field equality of two messages (arrays compared element-wise)."""
    for name in a.get_fields_and_field_types():
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, 'get_fields_and_field_types'):
            if not _same_message(x, y):
                return False
        elif isinstance(x, (str, bool, int, float)):
            if x != y:
                return False
        elif list(x) != list(y):
            return False
    return True


def _set_stamp(msg, v) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(v[0]), int(v[1])


def _set_vector(attr: str):
    def setter(msg, v) -> None:
        vec = msg
        for part in attr.split('.'):
            vec = getattr(vec, part)
        vec.x, vec.y, vec.z = v
    return setter


def _set_seq(attr: str):
    return lambda msg, v: setattr(msg, attr, [float(x) for x in v])


def _diag(var: float) -> np.ndarray:
    c = np.zeros(9)
    c[[0, 4, 8]] = var
    return c


_STAMP = ('<u4', 2, _set_stamp)


def imu_template(accel_var: float = 0.0, gyro_var: float = 0.0,
                 frame_id: str = SWIVEL_FRAME) -> CdrTemplate:
    """Imu rows: fields ``stamp`` (sec, nanosec), ``acc`` and ``gyro`` (x, y, z)."""
    from sensor_msgs.msg import Imu
    msg = Imu()
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0          # REP-145: orientation not measured
    msg.angular_velocity_covariance = _diag(gyro_var)
    msg.linear_acceleration_covariance = _diag(accel_var)
    return CdrTemplate(msg, {'stamp': _STAMP,
                             'acc': ('<f8', 3, _set_vector('linear_acceleration')),
                             'gyro': ('<f8', 3, _set_vector('angular_velocity'))})


def state_template() -> CdrTemplate:
    """Return the template of JointState rows: ``stamp``, ``position``, ``velocity``, ``effort``.

    Four values each.
    """
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.frame_id = SWIVEL_FRAME
    msg.name = list(STATE_NAMES)
    n = len(STATE_NAMES)
    return CdrTemplate(msg, {'stamp': _STAMP,
                             'position': ('<f8', n, _set_seq('position')),
                             'velocity': ('<f8', n, _set_seq('velocity')),
                             'effort': ('<f8', n, _set_seq('effort'))})


def torque_template(frame_id: str = SWIVEL_FRAME) -> CdrTemplate:
    """Return the template of WrenchStamped swivel torque commands: ``stamp``, ``torque`` [N m]."""
    from geometry_msgs.msg import WrenchStamped
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    return CdrTemplate(msg, {'stamp': _STAMP,
                             'torque': ('<f8', 3, _set_vector('wrench.torque'))})


# --- decoding --------------------------------------------------------------------------------

class CdrError(ValueError):
    """Bytes that are not the CDR of the message asked for (too short, another encoding)."""


# CDR representation identifiers of the 4-byte encapsulation header: plain XCDR1, big or
# little endian (what rmw_fastrtps sends); anything else has another layout.
_ENCAPSULATION = {b'\x00\x00': '>', b'\x00\x01': '<'}
_IMU_DOUBLES = 4 + 9 + 3 + 9 + 3 + 9


def _layout(data: bytes, doubles: int = 0) -> tuple[str, int, int, int]:
    """Return the layout of a CDR-encoded message that starts with a std_msgs/Header.

    That is (byte order, header.stamp sec, nanosec, offset of the first 8-aligned double
    after the header); XCDR1, little or big endian after the 4-byte encapsulation header.
    ``doubles``: the number of doubles that must follow the header. Anything else is a
    CdrError saying why.
    """
    if len(data) < 16:
        raise CdrError(f'{len(data)} bytes, too short for a message with a header')
    e = _ENCAPSULATION.get(bytes(data[:2]))
    if e is None:
        raise CdrError(f'encapsulation 0x{bytes(data[:2]).hex()} is not plain CDR '
                       '(0x0000 or 0x0001)')
    sec, nsec, flen = struct.unpack_from(e + 'iII', data, 4)
    at = 4 + ((12 + flen + 7) & ~7)
    if flen > len(data) or at + 8 * doubles > len(data):
        raise CdrError(f'{len(data)} bytes, too short for its header (frame_id of {flen} '
                       f'bytes) and {doubles} numbers')
    return e, sec, nsec, at


def header_stamp_ns(data: bytes) -> int:
    """header.stamp [ns] of a CDR-encoded message that starts with a Header."""
    _, sec, nsec, _ = _layout(data)
    return sec * 1_000_000_000 + nsec


def imu_stamp_accel(data: bytes) -> tuple[float, float]:
    """(header.stamp [s], linear_acceleration.y [m/s^2]) of a CDR-encoded Imu."""
    e, sec, nsec, at = _layout(data, _IMU_DOUBLES)
    return sec + nsec * 1e-9, struct.unpack_from(e + 'd', data, at + 8 * _IMU_ACCEL + 8)[0]


def imu_stamp_vectors(data: bytes) -> tuple[float, tuple, tuple]:
    """Return the stamp and vectors of a CDR-encoded Imu.

    That is (header.stamp [s], angular_velocity (x, y, z) [rad/s], linear_acceleration
    (x, y, z) [m/s^2]).
    """
    e, sec, nsec, at = _layout(data, _IMU_DOUBLES)
    return (sec + nsec * 1e-9, struct.unpack_from(e + '3d', data, at + 8 * _IMU_GYRO),
            struct.unpack_from(e + '3d', data, at + 8 * _IMU_ACCEL))


def imu_yaw_rate(data: bytes) -> tuple[int, float]:
    """(header.stamp [ns], angular_velocity.z [rad/s]) of a CDR-encoded Imu."""
    e, sec, nsec, at = _layout(data, _IMU_DOUBLES)
    return (sec * 1_000_000_000 + nsec,
            struct.unpack_from(e + 'd', data, at + 8 * (_IMU_GYRO + 2))[0])


def torque_command(data: bytes) -> tuple[int, float]:
    """(header.stamp [ns], wrench.torque.z [N m]) of a CDR-encoded WrenchStamped."""
    e, sec, nsec, at = _layout(data, 6)
    return (sec * 1_000_000_000 + nsec,
            struct.unpack_from(e + 'd', data, at + 8 * (_WRENCH_TORQUE + 2))[0])


def _align(p: int, n: int) -> int:
    """Return offset ``p`` aligned to ``n`` bytes of the CDR stream (after the 4-byte header)."""
    return 4 + -(-(p - 4) // n) * n


def state_roller_speed(data: bytes) -> tuple[int, float]:
    """(header.stamp [ns], roller speed [m/s]) of a CDR-encoded /caster/state JointState.

    The roller speed is ``velocity[ROLLER_SPEED_INDEX]`` (contract.roller_speed); nan when
    the message has no such entry.
    """
    from caster_sim.ros.contract import ROLLER_SPEED_INDEX
    e = '<' if data[1] == 1 else '>'
    sec, nsec, flen = struct.unpack_from(e + 'iII', data, 4)

    def count(p: int) -> tuple[int, int]:       # a sequence's length, and where it begins
        p = _align(p, 4)
        return struct.unpack_from(e + 'I', data, p)[0], p + 4
    n, p = count(16 + flen)                     # name: strings
    for _ in range(n):
        p = _align(p, 4)
        p += 4 + struct.unpack_from(e + 'I', data, p)[0]
    n, p = count(p)                             # position: doubles
    if n:
        p = _align(p, 8) + 8 * n
    n, p = count(p)                             # velocity
    speed = struct.unpack_from(e + 'd', data, _align(p, 8) + 8 * ROLLER_SPEED_INDEX)[0] \
        if n > ROLLER_SPEED_INDEX else float('nan')
    return sec * 1_000_000_000 + nsec, speed
