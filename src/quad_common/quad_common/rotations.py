"""Quaternion and Euler-angle helpers (numpy, ROS-free).

Quaternions are (x, y, z, w), Hamilton convention, as in ROS messages and scipy. ``q_WB``
rotates body (``base_link``, FLU) vectors into the world (``map``, ENU): ``v_W = R_WB @ v_B``.
Euler angles are ZYX (yaw about world z up, then pitch about the new y, then roll about body x):
``R_WB = Rz(yaw) @ Ry(pitch) @ Rx(roll)``, angles in radians.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) wrapped to (-pi, pi] [rad]."""
    if np.ndim(angle_rad) == 0:
        wrapped = math.remainder(float(angle_rad), TWO_PI)
        return math.pi if wrapped <= -math.pi else wrapped
    wrapped = np.remainder(np.asarray(angle_rad, dtype=float) + math.pi, TWO_PI) - math.pi
    return np.where(wrapped <= -math.pi, math.pi, wrapped)


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 (the same rotation); ValueError if q is zero."""
    q = np.asarray(q, dtype=float).reshape(4)
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f'quaternion {q.tolist()} cannot be normalized')
    q = q / norm
    return -q if q[3] < 0.0 else q


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (x, y, z, w) quaternions (apply b first, then a)."""
    return np.array(quat_multiply_scalars(*np.asarray(a, dtype=float).reshape(4),
                                          *np.asarray(b, dtype=float).reshape(4)))


def quat_multiply_scalars(ax: float, ay: float, az: float, aw: float, bx: float, by: float,
                          bz: float, bw: float) -> tuple[float, float, float, float]:
    """``quat_multiply`` on the eight components (floats, no numpy): (x, y, z, w) of a * b."""
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), (x, y, z, w)."""
    x, y, z, w = np.asarray(q, dtype=float).reshape(4)
    return np.array([-x, -y, -z, w])


def quat_from_rotation_vector(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation by |rotvec| [rad] about rotvec's direction."""
    rotvec = np.asarray(rotvec, dtype=float).reshape(3)
    angle = float(np.linalg.norm(rotvec))
    half = 0.5 * angle
    # sin(a/2)/a -> 1/2 - a^2/48 as a -> 0 (Taylor series, exact to rounding below 1e-4 rad)
    scale = 0.5 - angle * angle / 48.0 if angle < 1e-4 else math.sin(half) / angle
    return np.array([*(scale * rotvec), math.cos(half)])


def quat_exp_scalars(ox: float, oy: float, oz: float) -> tuple[float, float, float, float]:
    """``quat_from_rotation_vector`` on the three components (floats, no numpy): the unit
    quaternion (x, y, z, w) of a rotation by |o| [rad] about o. Below 1e-4 rad both
    sin(a/2)/a and cos(a/2) are their Taylor series (exact to rounding; the numpy form takes
    the cosine itself), as the EKF's integration has always computed them."""
    angle = math.sqrt(ox * ox + oy * oy + oz * oz)
    if angle < 1e-4:
        s, c = 0.5 - angle * angle / 48.0, 1.0 - angle * angle / 8.0
    else:
        s, c = math.sin(0.5 * angle) / angle, math.cos(0.5 * angle)
    return s * ox, s * oy, s * oz, c


def rotation_rows(q: Any, name: str = 'q_WB') -> tuple[tuple[float, float, float], ...]:
    """The rows of ``rotation_matrix(q)`` as Python floats (for 3-vector work on floats,
    several times faster than numpy calls). ValueError as ``rotation_matrix``."""
    values = np.asarray(q, dtype=float).reshape(-1).tolist()
    if len(values) == 4:
        x, y, z, w = values
        norm = math.sqrt(x * x + y * y + z * z + w * w)
    else:
        norm = 0.0
    if not (math.isfinite(norm) and norm > 1e-12):
        raise ValueError(f'{name} must be four finite numbers (x, y, z, w), not all zero, '
                         f'got {values}')
    return unit_rotation_rows(x / norm, y / norm, z / norm, w / norm)


def unit_rotation_rows(x: float, y: float, z: float,
                       w: float) -> tuple[tuple[float, float, float], ...]:
    """The rows of the rotation matrix of a quaternion (x, y, z, w) taken as unit, not
    normalized (floats; for a filter that keeps its quaternion normalized itself)."""
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def unit_rotation_matrix(q: Any) -> np.ndarray:
    """``unit_rotation_rows`` of the four components of ``q`` as a (3, 3) array."""
    x, y, z, w = q
    return np.array(unit_rotation_rows(x, y, z, w))


def rotation_matrix(q: np.ndarray, name: str = 'q_WB') -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalized here; for q_WB it is R_WB
    (body to world). ValueError naming ``name`` if it is not four finite numbers with a
    non-zero norm."""
    return np.array(rotation_rows(q, name))


def rotate(q: Any, v: Any) -> tuple[float, float, float]:
    """``R(q) v`` on floats (q x, y, z, w; normalized): a body vector in world axes for
    q_WB. ValueError as ``rotation_matrix``."""
    (a, b, c), (d, e, f), (g, h, i) = rotation_rows(q)
    x, y, z = (float(value) for value in v)
    return a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z


def rotate_inverse(q: Any, v: Any) -> tuple[float, float, float]:
    """``R(q)^T v`` on floats: a world vector in body axes for q_WB."""
    (a, b, c), (d, e, f), (g, h, i) = rotation_rows(q)
    x, y, z = (float(value) for value in v)
    return a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z


def quat_from_euler_zyx(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Unit quaternion q_WB (x, y, z, w) of ZYX Euler angles [rad]."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return quat_normalize(np.array([sr * cp * cy - cr * sp * sy,
                                    cr * sp * cy + sr * cp * sy,
                                    cr * cp * sy - sr * sp * cy,
                                    cr * cp * cy + sr * sp * sy]))


def euler_zyx_from_quat(q: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of a unit quaternion q_WB (x, y, z, w); yaw in (-pi, pi].

    Pitch comes from atan2, which stays accurate (and finite) at +-90 degrees, where roll and
    yaw are not separable: there the split between them is whatever atan2 returns.
    """
    x, y, z, w = (float(v) for v in np.asarray(q, dtype=float).reshape(4))
    return euler_zyx_from_quat_scalars(x, y, z, w)


def euler_zyx_from_quat_scalars(x: float, y: float, z: float,
                                w: float) -> tuple[float, float, float]:
    """Same as ``euler_zyx_from_quat`` on the four components (floats, no numpy)."""
    r11 = 1.0 - 2.0 * (y * y + z * z)
    r21 = 2.0 * (x * y + w * z)
    r31 = 2.0 * (x * z - w * y)
    r32 = 2.0 * (y * z + w * x)
    r33 = 1.0 - 2.0 * (x * x + y * y)
    roll = math.atan2(r32, r33)
    pitch = math.atan2(-r31, math.hypot(r32, r33))
    yaw = math.atan2(r21, r11)
    if yaw <= -math.pi:
        yaw = math.pi
    return roll, pitch, yaw
