"""Post-processing of a solved trajectory: smoothing, quaternion continuity, resampling, velocities.

Smoothing and resampling are both convex combinations of solved frames with non-negative weights. A
convex combination of configurations inside the joint ranges stays inside them, and its frame-to-frame
differences are the same combination of the original differences, so they stay within the velocity
limits too. Neither step can therefore break a limit that the IK enforced.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from robostriker.mocap import rotations as rot

FloatArray = NDArray[np.float64]


def smooth_qpos(qpos: FloatArray, *, fps: float, sigma: float) -> FloatArray:
    """Gaussian smoothing of a (T, 7 + n) floating-base trajectory.

    Args:
        qpos: Root position, root wxyz quaternion, joint angles per frame.
        fps: Frame rate [Hz].
        sigma: Standard deviation of the kernel [s]; 0 returns a copy.
    """
    out = np.array(qpos, dtype=np.float64, copy=True)
    s = sigma * fps
    # A kernel narrower than a thousandth of a frame is the identity (and scipy divides by sigma^2).
    if s < 1e-3 or len(out) < 3:
        return out
    out[:, 3:7] = rot.make_continuous(out[:, 3:7])
    # mode="nearest" pads with the end frames, which keeps every output a convex combination of frames.
    out = gaussian_filter1d(out, s, axis=0, mode="nearest", truncate=3.0)
    out[:, 3:7] = rot.normalize(out[:, 3:7])
    return out


def resample_qpos(qpos: FloatArray, *, fps_in: float, fps_out: float) -> FloatArray:
    """Resample to ``fps_out``: linear for positions and joints, slerp for the root quaternion.

    The new frames lie at t = k / fps_out for k = 0 .. floor(duration * fps_out), so the duration is kept
    and no frame is extrapolated.
    """
    T = len(qpos)
    if T == 1 or fps_in == fps_out:
        return np.array(qpos, dtype=np.float64, copy=True)
    i0, w = resample_grid(T, fps_in=fps_in, fps_out=fps_out)
    out = (1 - w)[:, None] * qpos[i0] + w[:, None] * qpos[i0 + 1]
    quat = rot.make_continuous(qpos[:, 3:7])
    out[:, 3:7] = rot.slerp(quat[i0], quat[i0 + 1], w)
    return out


def finite_difference(x: FloatArray, *, fps: float) -> FloatArray:
    """Time derivative by central differences (one-sided at the ends) along axis 0 [unit/s]."""
    if len(x) < 2:
        return np.zeros_like(x)
    return np.gradient(x, 1.0 / fps, axis=0)


def angular_velocity_w(quat_w: FloatArray, *, fps: float) -> FloatArray:
    """World-frame angular velocity (T, ..., 3) [rad/s] of wxyz orientations (T, ..., 4).

    Central differences on the rotation group: omega(t) = log(R(t+1) R(t-1)^T) / (2 dt), one-sided at the
    ends, so a constant rotation rate is recovered exactly.
    """
    T = quat_w.shape[0]
    out = np.zeros((*quat_w.shape[:-1], 3))
    if T < 2:
        return out
    lead = quat_w.shape[1:-1]
    q = quat_w.reshape(T, -1, 4)
    dt = 1.0 / fps

    def rel(a: FloatArray, b: FloatArray) -> FloatArray:
        r = (
            Rotation.from_quat(b.reshape(-1, 4), scalar_first=True)
            * Rotation.from_quat(a.reshape(-1, 4), scalar_first=True).inv()
        )
        return r.as_rotvec().reshape(*a.shape[:-1], 3)

    w = np.empty((T, q.shape[1], 3))
    if T > 2:
        w[1:-1] = rel(q[:-2], q[2:]) / (2 * dt)
    w[0] = rel(q[0], q[1]) / dt
    w[-1] = rel(q[-2], q[-1]) / dt
    return w.reshape(T, *lead, 3)


def resample_positions(x: FloatArray, *, fps_in: float, fps_out: float) -> FloatArray:
    """Linear resampling of (T, ...) positions on the same time grid as :func:`resample_qpos`."""
    T = len(x)
    if T == 1 or fps_in == fps_out:
        return np.array(x, dtype=np.float64, copy=True)
    i0, w = resample_grid(T, fps_in=fps_in, fps_out=fps_out)
    w = w.reshape(-1, *([1] * (x.ndim - 1)))
    return (1 - w) * x[i0] + w * x[i0 + 1]


def resample_grid(T: int, *, fps_in: float, fps_out: float) -> tuple[NDArray[np.int64], FloatArray]:
    """Source index and weight of each output frame: frame k at t = k / fps_out lies between source
    frames i0 and i0 + 1 with weight w on the latter. Frames run to the last whole output period."""
    n = int(np.floor((T - 1) / fps_in * fps_out + 1e-9)) + 1
    t = np.arange(n) / fps_out * fps_in
    i0 = np.minimum(np.floor(t + 1e-9).astype(np.int64), T - 2)
    return i0, np.clip(t - i0, 0.0, 1.0)
