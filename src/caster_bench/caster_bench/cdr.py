"""Reading the two fields the bench judges by straight from a CDR-encoded sensor_msgs/Imu.

The detector (live) and the analysis (from a bag) both decode with this one function, so a
recording judged again offline sees the same times and values as the detector did.
"""

from __future__ import annotations

import struct


def _imu_layout(data: bytes) -> tuple[str, float, int]:
    """(byte order, header.stamp [s], offset of orientation) of a CDR-encoded Imu.

    Layout (XCDR1, little or big endian after the 4-byte encapsulation header): stamp
    int32 sec + uint32 nanosec, frame_id uint32 length (with the NUL) + bytes, then
    8-aligned doubles: orientation (4), its covariance (9), angular_velocity (3), its
    covariance (9), linear_acceleration (x, y, z).
    """
    e = '<' if data[1] == 1 else '>'
    sec, nsec, flen = struct.unpack_from(e + 'iII', data, 4)
    return e, sec + nsec * 1e-9, 4 + ((12 + flen + 7) & ~7)


def imu_stamp_accel(data: bytes) -> tuple[float, float]:
    """(header.stamp [s], linear_acceleration.y [m/s^2]) of a CDR-encoded Imu."""
    e, t, at = _imu_layout(data)
    return t, struct.unpack_from(e + 'd', data, at + 8 * (4 + 9 + 3 + 9) + 8)[0]


def imu_stamp_vectors(data: bytes) -> tuple[float, tuple, tuple]:
    """(header.stamp [s], angular_velocity (x, y, z) [rad/s], linear_acceleration (x, y,
    z) [m/s^2]) of a CDR-encoded Imu."""
    e, t, at = _imu_layout(data)
    return (t, struct.unpack_from(e + '3d', data, at + 8 * (4 + 9)),
            struct.unpack_from(e + '3d', data, at + 8 * (4 + 9 + 3 + 9)))
