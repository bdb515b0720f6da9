"""Small rigid-body helpers. Quaternions are unit ``(w, x, y, z)`` as in MuJoCo."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_from_yaw_top_down", "quat_mul", "quat_conj", "quat_angle", "quat_to_mat", "yaw_of_quat", "fold_yaw"]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of two (4,) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle in [rad] between two unit quaternions (sign-invariant)."""
    d = abs(float(np.dot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return 2.0 * math.acos(min(1.0, d))


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a unit quaternion."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_yaw_top_down(yaw: float) -> np.ndarray:
    """Gripper pointing straight down, its x axis at ``-yaw`` direction.

    The frame is ``Rz(yaw) * Ry(pi)``: the approach axis (site z) points to world -z,
    the fingers close along site y. With the arm's wrist roll at zero and the arm
    reaching along azimuth ``a``, the natural top-down yaw is ``a``.
    """
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qy = np.array([0.0, 0.0, 1.0, 0.0])  # Ry(pi)
    return quat_mul(qz, qy)


def yaw_of_quat(q: np.ndarray) -> float:
    """Heading in [rad] of a quaternion's x axis projected on the world xy plane."""
    r = quat_to_mat(q)
    return math.atan2(r[1, 0], r[0, 0])


def fold_yaw(yaw: float, reference: float, period: float = math.pi / 2) -> float:
    """The angle equivalent to ``yaw`` modulo ``period`` closest to ``reference``."""
    d = (yaw - reference + period / 2) % period - period / 2
    return reference + d
