"""Stance detection on the human feet, the human floor, and the foot lock for the robot soles.

A foot is in stance when its lowest point is near the floor and it barely moves horizontally; short
phases are removed so that noise never toggles a contact. While a foot is in stance its robot sole target
is replaced by a pose on the floor (the foot lock): height zero, heading only, at the mean position and
heading of the phase. The target, and the raised IK weight of a locked sole, ease into and out of the
lock during the neighbouring swing frames, so the locked phase itself is exact and nothing jumps.

A long phase is not held at one pose: its mean would depend on how much of the phase the clip holds, and
trimming a clip must not move frames far from the cut. The lock at a frame is the mean over the part of
its phase that lies within ``lock_window / 2`` of it; a phase no longer than that half window (nearly
every step) is therefore held at exactly one pose, and a longer one follows the foot's slow drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import minimum_filter1d
from scipy.spatial.transform import Rotation

from robostriker.retarget.config import StanceConfig
from robostriker.retarget.robot import frames

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def runs(mask: BoolArray) -> list[tuple[int, int]]:
    """Half-open [start, stop) index ranges where ``mask`` is True."""
    padded = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def remove_short_phases(mask: BoolArray, min_frames: int) -> BoolArray:
    """Fill True-gaps and drop True-runs shorter than ``min_frames`` (gaps first, so flicker merges)."""
    out = np.asarray(mask, dtype=bool).copy()
    if min_frames <= 1:
        return out
    for a, b in runs(~out):
        if b - a < min_frames and a > 0 and b < len(out):
            out[a:b] = True
    for a, b in runs(out):
        if b - a < min_frames:
            out[a:b] = False
    return out


def human_floor(low_points_z: FloatArray, *, fps: float, window: float) -> FloatArray:
    """Height of the floor under the performer at every frame [m].

    The lowest foot point over a moving window (one foot is on the ground in nearly every window), then
    a moving average of the same width. A local estimate, rather than one number per clip, keeps the result
    of a frame independent of frames more than a window away, so trimming a clip does not move it.

    Args:
        low_points_z: (T, n) heights of the feet's lowest points [m].
        fps: Frame rate [Hz].
        window: Window width [s].
    """
    lowest = np.min(low_points_z, axis=1)
    size = max(1, round(window * fps)) | 1
    floor = minimum_filter1d(lowest, size=size, mode="nearest")
    # Each window is summed on its own: a running sum (scipy's uniform_filter1d) carries rounding from
    # the clip's start, so a trimmed clip's floor differs in the last bit everywhere, and the IK, which
    # is sensitive to that near singular poses, then no longer settles bit for bit onto the original.
    padded = np.pad(floor, size // 2, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, size).mean(axis=1)


def detect_stance(
    low_z: FloatArray, foot_xy: FloatArray, floor_z: FloatArray, *, fps: float, config: StanceConfig
) -> BoolArray:
    """Stance flags of one foot.

    Args:
        low_z: (T,) height of the foot's lowest point [m].
        foot_xy: (T, 2) horizontal position of the foot [m].
        floor_z: (T,) floor height [m].
        fps: Frame rate [Hz].
        config: Thresholds.
    """
    speed = (
        np.linalg.norm(np.gradient(foot_xy, 1.0 / fps, axis=0), axis=1) if len(foot_xy) > 1 else np.zeros(1)
    )
    stance = (low_z - floor_z < config.height) & (speed < config.speed)
    return remove_short_phases(stance, max(1, round(config.min_duration * fps)))


@dataclass(frozen=True)
class LockedFoot:
    """A sole target with the foot lock applied.

    Attributes:
        pos_w: (T, 3) sole target positions [m].
        rot_w: (T, 3, 3) sole target orientations.
        weight: (T,) factor for the sole's IK weights: raised towards the phases, ``inf`` inside them where
            the lock is held exactly (see :attr:`StanceConfig.hold`).
    """

    pos_w: FloatArray
    rot_w: FloatArray
    weight: FloatArray


def _window_means(x: FloatArray, half: int) -> FloatArray:
    """Mean of the rows of ``x`` (n, d) over [t - half, t + half] clipped to [0, n), for every t."""
    n = len(x)
    csum = np.concatenate((np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)))
    t = np.arange(n)
    lo = np.maximum(t - half, 0)
    hi = np.minimum(t + half + 1, n)
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def lock_foot(
    pos_w: FloatArray, rot_w: FloatArray, stance: BoolArray, *, fps: float, config: StanceConfig
) -> LockedFoot:
    """Replace a sole target by its locked pose on the floor during each stance phase.

    Args:
        pos_w: (T, 3) sole target positions [m].
        rot_w: (T, 3, 3) sole target orientations.
        stance: (T,) stance flags.
        fps: Frame rate [Hz].
        config: Lock window, blend time and weight factor.
    """
    T = len(stance)
    pos = pos_w.copy()
    rot = rot_w.copy()
    weight = np.ones(T)
    blend = max(1, round(config.blend * fps))
    half = max(0, round(0.5 * config.lock_window * fps))
    for a, b in runs(stance):
        heading = frames.yaw_only(rot_w[a:b])
        # Means of the position and of the heading's (cos, sin): a circular mean keeps a phase that
        # straddles +-pi correct.
        mean = _window_means(np.column_stack((pos_w[a:b, :2], heading[:, 0, 0], heading[:, 1, 0])), half)
        yaw = np.arctan2(mean[:, 3], mean[:, 2])
        c, s = np.cos(yaw), np.sin(yaw)
        locked_rot = np.zeros((b - a, 3, 3))
        locked_rot[:, 0, 0], locked_rot[:, 0, 1] = c, -s
        locked_rot[:, 1, 0], locked_rot[:, 1, 1] = s, c
        locked_rot[:, 2, 2] = 1.0
        pos[a:b, :2] = mean[:, :2]
        pos[a:b, 2] = 0.0
        rot[a:b] = locked_rot
        weight[a:b] = np.inf if config.hold else config.weight_scale
        # Ease in before the phase and out after it, without entering another stance phase.
        for k in range(1, blend + 1):
            w = 1.0 - k / (blend + 1)
            for t, end in ((a - k, 0), (b - 1 + k, -1)):
                if 0 <= t < T and not stance[t]:
                    target = np.array([*mean[end, :2], 0.0])
                    pos[t] = (1 - w) * pos_w[t] + w * target
                    rot[t] = _blend_rot(rot_w[t], locked_rot[end], w)
                    weight[t] = max(weight[t], 1.0 + w * (config.weight_scale - 1.0))
    return LockedFoot(pos_w=pos, rot_w=rot, weight=weight)


def _blend_rot(r0: FloatArray, r1: FloatArray, w: float) -> FloatArray:
    """Geodesic interpolation between two rotation matrices (w=0 gives r0)."""
    rel = Rotation.from_matrix(r0.T @ r1).as_rotvec()
    return r0 @ Rotation.from_rotvec(w * rel).as_matrix()


def remove_short_phases_2d(flags: BoolArray, min_frames: int) -> BoolArray:
    """:func:`remove_short_phases` on each column of (T, n) flags."""
    return np.stack([remove_short_phases(flags[:, k], min_frames) for k in range(flags.shape[1])], axis=1)
