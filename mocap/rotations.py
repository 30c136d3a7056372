"""Vectorised quaternion helpers in MuJoCo's (w, x, y, z) order.

Every array of quaternions in the toolkit is wxyz. SciPy's ``Rotation`` is used for Euler angles and
matrices through ``scalar_first=True``, so no xyzw array ever exists outside a file-format edge.
All functions broadcast over leading dimensions: ``q`` has shape (..., 4) and ``v`` has shape (..., 3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, RotationSpline

FloatArray = NDArray[np.float64]


def identity(*shape: int) -> FloatArray:
    """Identity quaternions of shape ``shape + (4,)``."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def conj(q: FloatArray) -> FloatArray:
    """Conjugate, which is the inverse for unit quaternions."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 1:] *= -1.0
    return out


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross products of broadcastable (..., 3) arrays.

    The same arithmetic as ``np.cross`` (so the same bits), without its axis handling, which costs more
    than the products on the small batches of the tracking environment.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """Rotate vectors ``v`` by unit quaternions ``q``."""
    w = q[..., :1]
    u = q[..., 1:]
    # v' = v + 2 w (u x v) + 2 u x (u x v): cheaper than two Hamilton products.
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def normalize(q: FloatArray) -> FloatArray:
    """Scale quaternions to unit length."""
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def canonical(q: FloatArray) -> FloatArray:
    """Flip signs so that w >= 0 (the same rotation, one fixed representative)."""
    return np.where(q[..., :1] < 0.0, -q, q)


def make_continuous(q: FloatArray, *, axis: int = 0) -> FloatArray:
    """Flip signs along ``axis`` so that consecutive quaternions have a positive dot product.

    A sequence that jumps between q and -q is the same motion but breaks interpolation and
    finite-difference velocities; this removes those jumps without changing any rotation.
    """
    q = np.moveaxis(np.array(q, dtype=np.float64, copy=True), axis, 0)
    if len(q) > 1:
        dots = np.sum(q[1:] * q[:-1], axis=-1)
        flips = np.cumsum(dots < 0.0, axis=0) % 2 == 1
        q[1:][flips] *= -1.0
    return np.moveaxis(q, 0, axis)


def from_euler(seq: str, angles: FloatArray, *, degrees: bool = False) -> FloatArray:
    """Quaternions from Euler angles.

    Args:
        seq: Axis sequence; upper case is intrinsic (``"ZXY"`` as BVH writes it), lower case extrinsic.
        angles: (..., len(seq)) angles, in the order of ``seq``.
        degrees: Whether ``angles`` are in degrees [deg] rather than radians [rad].
    """
    angles = np.asarray(angles, dtype=np.float64)
    lead = angles.shape[:-1]
    rot = Rotation.from_euler(seq, angles.reshape(-1, len(seq)), degrees=degrees)
    return rot.as_quat(scalar_first=True).reshape(*lead, 4)


def to_euler(seq: str, q: FloatArray, *, degrees: bool = False) -> FloatArray:
    """Euler angles of quaternions, inverse of :func:`from_euler`."""
    lead = q.shape[:-1]
    rot = Rotation.from_quat(np.asarray(q).reshape(-1, 4), scalar_first=True)
    return rot.as_euler(seq, degrees=degrees).reshape(*lead, len(seq))


def to_matrix(q: FloatArray) -> FloatArray:
    """(..., 3, 3) rotation matrices of quaternions."""
    lead = q.shape[:-1]
    return (
        Rotation.from_quat(np.asarray(q).reshape(-1, 4), scalar_first=True).as_matrix().reshape(*lead, 3, 3)
    )


def from_matrix(m: FloatArray) -> FloatArray:
    """Quaternions of (..., 3, 3) rotation matrices (orthonormalised by SciPy)."""
    lead = m.shape[:-2]
    return Rotation.from_matrix(np.asarray(m).reshape(-1, 3, 3)).as_quat(scalar_first=True).reshape(*lead, 4)


def slerp(q0: FloatArray, q1: FloatArray, t: FloatArray) -> FloatArray:
    """Spherical linear interpolation between unit quaternions, elementwise.

    Args:
        q0, q1: (..., 4) end points.
        t: (...) or scalar interpolation parameter in [0, 1].
    """
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    # Take the short way round: q and -q are the same rotation.
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-8
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)


def spline(times: FloatArray, q: FloatArray, new_times: FloatArray) -> FloatArray:
    """Cubic rotation spline through (T, n, 4) quaternions at ``times``, sampled at ``new_times``.

    SciPy's ``RotationSpline`` per column: the angular velocity and acceleration are continuous, where
    slerp between samples leaves a kink (a jump in angular velocity) at every sample. Passes through the
    samples themselves up to rounding.

    Args:
        times: (T,) increasing sample times [s], T >= 2.
        q: (T, n, 4) unit quaternions.
        new_times: (M,) times within [times[0], times[-1]] [s].
    """
    out = np.empty((len(new_times), q.shape[1], 4))
    for j in range(q.shape[1]):
        rotations = Rotation.from_quat(q[:, j], scalar_first=True)
        out[:, j] = RotationSpline(times, rotations)(new_times).as_quat(scalar_first=True)
    return out


def angle(q: FloatArray) -> FloatArray:
    """Rotation angle [rad] in [0, pi] of unit quaternions."""
    return 2.0 * np.arctan2(np.linalg.norm(q[..., 1:], axis=-1), np.abs(q[..., 0]))
