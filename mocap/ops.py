"""Clip operations: resample, trim, mirror, and the canonical view the retargeter reads.

Every operation returns a new :class:`~robostriker.mocap.motion.Motion` and works on the local transforms,
so bone lengths survive exactly wherever the source keeps them constant (BVH joints without position
channels). Time is ``t = k / fps`` from the first frame, always.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.families import CANONICAL_JOINTS, END_POINTS, SkeletonMap
from robostriker.mocap.motion import FloatArray, Motion, MotionMeta, Skeleton, forward_kinematics
from robostriker.mocap.normalize import up_vector

__all__ = [
    "CanonicalPose",
    "canonical_view",
    "drop_rest_pose",
    "mirror",
    "resample",
    "rest_pose_jump",
    "trim",
]

logger = logging.getLogger(__name__)

# Times closer than this to a source frame are that frame [in frames]; it absorbs the rounding of
# k / fps * fps_source, so that a new frame that falls on a source frame copies it exactly.
_SNAP = 1e-9


def _meta_with(motion: Motion, **changes: Any) -> MotionMeta:
    return dataclasses.replace(motion.meta, **changes)


def resample(motion: Motion, fps: float, *, method: Literal["linear", "cubic"] = "linear") -> Motion:
    """The clip at a new frame rate.

    ``method="linear"`` interpolates positions linearly and rotations by slerp: each new frame depends on
    its two neighbours only, but velocities jump at every source frame. Differentiated twice at the new
    rate, those kinks become acceleration spikes (a 30 Hz take at 50 Hz shows three times the joint
    accelerations it has at its own rate). ``method="cubic"`` passes C2 splines through the samples (cubic
    splines of the positions, SciPy's rotation spline of the rotations), so velocities and accelerations
    stay continuous; a frame then depends on all of the clip, but that dependence falls by about a factor
    of four per source frame, so a trim leaves frames a few source frames from the cut unchanged.

    The new frames are at ``t = k / fps`` for ``k = 0 .. floor(duration * fps + 1e-9)``, so the clip
    never runs past its last frame, and a clip whose duration is a whole number of new periods keeps its
    last frame exactly. A new frame that falls on a source frame copies it. Foot contacts take the nearest
    source frame.

    Args:
        motion: The clip.
        fps: New frame rate [Hz].
        method: ``"linear"`` (linear and slerp) or ``"cubic"`` (C2 splines); a clip of fewer than four
            frames is always resampled linearly.
    """
    if not (math.isfinite(fps) and fps > 0.0):
        raise ValueError(f"fps: expected a positive finite frame rate, got {fps}")
    if method not in ("linear", "cubic"):
        raise ValueError(f"method: expected 'linear' or 'cubic', got {method!r}")
    T = motion.num_frames
    if T == 0:
        return motion.replace(fps=float(fps))
    count = math.floor(motion.duration * fps + 1e-9) + 1
    # Source frame coordinate of each new frame, snapped onto whole frames where it is within rounding.
    u = np.arange(count, dtype=np.float64) * (motion.fps / fps)
    whole = np.rint(u)
    u = np.where(np.abs(u - whole) < _SNAP * np.maximum(1.0, whole), whole, u)
    u = np.clip(u, 0.0, T - 1)
    i0 = np.minimum(np.floor(u).astype(np.int64), T - 1)
    i1 = np.minimum(i0 + 1, T - 1)
    w = u - i0

    pos0, q0 = motion.local_pos[i0], motion.local_quat[i0]
    if method == "cubic" and T >= 4:
        knots = np.arange(T, dtype=np.float64)
        local_pos = CubicSpline(knots, motion.local_pos, axis=0)(u)
        # Offsets the source holds constant (joints without position channels) stay exactly so.
        constant = np.all(motion.local_pos == motion.local_pos[:1], axis=0)
        local_pos[:, constant] = motion.local_pos[0][constant]
        local_quat = rot.spline(knots, motion.local_quat, u)
    else:
        local_pos = pos0 + w[:, None, None] * (motion.local_pos[i1] - pos0)
        weights = np.broadcast_to(w[:, None], q0.shape[:2])
        local_quat = rot.slerp(q0, motion.local_quat[i1], weights)
    # Exact copies where a new frame falls on a source frame (interpolation leaves rounding there).
    exact = w == 0.0
    local_pos[exact] = pos0[exact]
    local_quat[exact] = q0[exact]

    contacts = motion.meta.foot_contacts
    if contacts is not None:
        nearest = np.minimum(np.floor(u + 0.5).astype(np.int64), T - 1)
        contacts = np.asarray(contacts)[nearest]
    meta = _meta_with(motion, foot_contacts=contacts)
    logger.debug("resampled %d frames at %g Hz to %d frames at %g Hz", T, motion.fps, count, fps)
    return motion.replace(fps=float(fps), local_pos=local_pos, local_quat=local_quat, meta=meta)


def trim(motion: Motion, *, start: float = 0.0, end: float | None = None) -> Motion:
    """The frames whose time lies in ``[start, end]`` [s]; the result starts at t = 0.

    Args:
        motion: The clip.
        start: First time to keep [s], in ``[0, duration]``.
        end: Last time to keep [s], at least ``start``; the clip's end by default.

    Raises:
        InputError: (a ValueError) naming ``start`` or ``end`` if the range is outside the clip or holds
            no frame.
    """
    duration = motion.duration
    tol = 1e-9 * max(1.0, duration)
    if not (math.isfinite(start) and -tol <= start <= duration + tol):
        raise InputError(f"start: expected a time in [0, {duration:.6g}] s (the clip's span), got {start}")
    if end is None:
        end = duration
    if not (math.isfinite(end) and end >= start - tol):
        raise InputError(f"end: expected a time of at least start = {start} s, got {end}")
    if end > duration + tol:
        raise InputError(f"end: expected a time in [{start}, {duration:.6g}] s (the clip's span), got {end}")
    times = np.arange(motion.num_frames) / motion.fps
    keep = np.flatnonzero((times >= start - 1e-9) & (times <= end + 1e-9))
    if keep.size == 0:
        raise InputError(
            f"start/end: no frame lies in [{start}, {end}] s (frames are {1.0 / motion.fps:.6g} s apart)"
        )
    contacts = motion.meta.foot_contacts
    meta = _meta_with(motion, foot_contacts=None if contacts is None else np.asarray(contacts)[keep])
    return motion.replace(local_pos=motion.local_pos[keep], local_quat=motion.local_quat[keep], meta=meta)


def _mirror_plane(motion: Motion, smap: SkeletonMap) -> tuple[FloatArray, FloatArray]:
    """Point on and unit normal of the performer's sagittal plane at frame 0 (see :func:`mirror`)."""
    up = up_vector(motion)
    first = Motion(motion.skeleton, motion.fps, motion.local_pos[:1], motion.local_quat[:1])
    pos_w, _ = first.global_transforms()
    lateral = pos_w[0, smap.index("left_thigh")] - pos_w[0, smap.index("right_thigh")]
    lateral = lateral - np.dot(lateral, up) * up
    norm = float(np.linalg.norm(lateral))
    if norm < 1e-12:
        raise ValueError(
            "motion: the hips coincide (seen from above) at frame 0; cannot find the mirror plane"
        )
    return pos_w[0, 0], lateral / norm


def _reflect_quat(S: FloatArray, q: FloatArray) -> FloatArray:
    """The rotation ``S R S`` for a reflection ``S``: the same angle about the reflected axis, reversed."""
    out = np.empty_like(q)
    out[..., 0] = q[..., 0]
    out[..., 1:] = -(q[..., 1:] @ S.T)
    return out


def mirror(motion: Motion, skeleton_map: SkeletonMap) -> Motion:
    """Mirror the performer left-right: a left jab becomes a right jab.

    The world is reflected across the performer's sagittal plane at frame 0: the vertical plane through
    the root that holds the up axis and the facing direction, i.e. whose normal is the horizontal part of
    the right-hip-to-left-hip axis. Left and right joints then swap their data (and foot contacts swap).
    With ``S`` that reflection, every joint ``j`` and its twin ``j'`` satisfy
    ``p_mirror[j] = c + S (p[j'] - c)`` in the world, and mirroring twice gives the clip back.

    Locally this reads: offsets and translations become ``S`` times the twin's, rotations ``S R S`` of the
    twin's (a proper rotation again). The skeleton's offsets are mirrored the same way, so an asymmetric
    rig stays consistent with its motion.

    Raises:
        InputError: The left/right pairs do not respect the tree (a joint's twin hangs from a joint that
            is not its parent's twin), so no mirror exists.
    """
    skeleton = motion.skeleton
    perm = skeleton_map.mirror_permutation(skeleton.num_joints)
    parents = skeleton.parents
    twin_parent = np.where(parents[perm] >= 0, parents[perm], -1)
    expected = np.where(parents >= 0, perm[np.maximum(parents, 0)], -1)
    bad = np.flatnonzero(twin_parent != expected)
    if bad.size:
        names = ", ".join(f"{skeleton.names[j]} <-> {skeleton.names[perm[j]]}" for j in bad[:8])
        raise InputError(
            f"cannot mirror: these left/right pairs hang from joints that are not twins: {names}",
            path=motion.meta.source or None,
        )

    c, n = _mirror_plane(motion, skeleton_map)
    S = np.eye(3) - 2.0 * np.outer(n, n)

    local_pos = motion.local_pos[:, perm] @ S.T
    local_quat = _reflect_quat(S, motion.local_quat[:, perm])
    # The root translation is a world position: reflect it about the plane through c, not the origin.
    # (The root is joint 0 and, having no parent, is its own twin.)
    local_pos[:, 0] = c + (motion.local_pos[:, 0] - c) @ S.T
    offsets = skeleton.offsets[perm] @ S.T
    offsets[0] = c + (skeleton.offsets[0] - c) @ S.T

    mirrored = Skeleton(
        names=skeleton.names,
        parents=skeleton.parents,
        offsets=offsets,
        is_end_site=skeleton.is_end_site,
    )
    contacts = motion.meta.foot_contacts
    if contacts is not None:
        contacts = np.asarray(contacts)[:, ::-1].copy()
    meta = _meta_with(motion, foot_contacts=contacts)
    return motion.replace(skeleton=mirrored, local_pos=local_pos, local_quat=local_quat, meta=meta)


@dataclass(frozen=True)
class CanonicalPose:
    """World poses of the canonical joints, the retargeter's view of a clip.

    Attributes:
        names: Canonical joints present, in :data:`CANONICAL_JOINTS` order, then the end points present in
            :data:`END_POINTS` order.
        pos_w: (T, K, 3) world positions [m once normalised].
        quat_w: (T, K, 4) world wxyz orientations of the source joints (an end point carries its parent's).
        fps: Frame rate [Hz].
    """

    names: tuple[str, ...]
    pos_w: FloatArray
    quat_w: FloatArray
    fps: float

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(
                f"name: {name!r} is not in this view; valid names: {', '.join(self.names)}"
            ) from None

    def position(self, name: str) -> FloatArray:
        """(T, 3) world positions of one canonical joint or end point."""
        return self.pos_w[:, self.index(name)]

    def positions(self) -> dict[str, FloatArray]:
        """Canonical name -> (T, 3) world positions, for every name in the view."""
        return {n: self.pos_w[:, k] for k, n in enumerate(self.names)}


def canonical_view(motion: Motion, skeleton_map: SkeletonMap) -> CanonicalPose:
    """World positions and orientations of the canonical joints (and end points present).

    Canonical joints that the skeleton does not have (only optional ones, such as collars, pass
    recognition) are left out; ``names`` says which are there.
    """
    names = tuple(n for n in (*CANONICAL_JOINTS, *END_POINTS) if skeleton_map.has(n))
    index: NDArray[np.int64] = np.array([skeleton_map.index(n) for n in names], dtype=np.int64)
    pos_w, quat_w = motion.global_transforms()
    return CanonicalPose(names=names, pos_w=pos_w[:, index], quat_w=quat_w[:, index], fps=motion.fps)


#: A first frame from which some joint moves faster than this to the second is a rest pose [m/s]. People
#: move their fists at up to about 15 m/s; the rest poses that exporters write before a take (a T-pose at
#: the origin, say) jump to the take's first pose at 30-90 m/s.
REST_POSE_SPEED = 25.0


def rest_pose_jump(motion: Motion, *, max_speed: float = REST_POSE_SPEED) -> float | None:
    """The speed of the fastest joint from the first frame to the second [m/s], if the first frame is a
    rest pose written before the take; None otherwise.

    Some exporters (Xsens MVN's BVH, the cgspeed conversions of CMU's takes) store the skeleton's rest pose
    as frame 0. Retargeted, it becomes a frame from which the robot leaps to the take's first pose, which a
    tracker cannot follow and the validator rightly calls a teleport. The first frame counts as a rest pose
    where some joint moves faster than ``max_speed`` to the second frame while none does from the second to
    the third, so that a take that is fast or broken throughout is left as it is.

    Args:
        motion: A normalised clip (metres).
        max_speed: Joint speed above which a step is a jump [m/s].
    """
    if not motion.meta.normalized:
        raise ValueError("motion: expected a normalised clip (metres, Z-up); see normalize_motion")
    if motion.num_frames < 3:
        return None
    pos_w, _ = forward_kinematics(motion.skeleton.parents, motion.local_pos[:3], motion.local_quat[:3])
    speed = np.linalg.norm(np.diff(pos_w, axis=0), axis=-1).max(axis=1) * motion.fps
    if speed[0] > max_speed and speed[1] <= max_speed:
        return float(speed[0])
    return None


def drop_rest_pose(motion: Motion) -> tuple[Motion, float | None]:
    """``motion`` without a first frame that is a rest pose (see :func:`rest_pose_jump`), and that
    frame's jump [m/s]; the motion unchanged and None where there is none. Times start again at 0."""
    jump = rest_pose_jump(motion)
    if jump is None:
        return motion, None
    return trim(motion, start=1.0 / motion.fps), jump
