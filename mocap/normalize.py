"""Bring a clip into the toolkit's frame: metres, world Z-up, wxyz; and measure the performer.

Readers return a clip in the file's own length unit and axes. BVH records neither, so both are detected:

* **Unit.** The performer's height is estimated from the rest skeleton in source units
  (:func:`rest_height`) and the unit is the one of :data:`UNITS` that makes it a plausible human height
  (:data:`PLAUSIBLE_HEIGHT_M`). The plausible ranges of the five units do not overlap, so the choice is
  unambiguous for any adult.
* **Up axis.** The rest skeleton votes with its pelvis-to-head direction and the motion with the mean
  feet-to-head direction over the clip. Where they disagree the motion wins if it is clearly upright on
  average: some rigs (Bandai's, for one) have a rest pose whose bones all lie along their parents' x
  axis, which says nothing about the world.

A reader that knows its unit and axes (MVNX: metres, Z-up) says so in ``meta.length_unit`` and
``meta.up_axis``, and those are used instead of detection. Both can be forced with ``unit=`` and ``up=``.

Axis convention. The source axes are rotated (never mirrored) so that the source up axis becomes +Z and the
source axis that is conventionally "forward" for that up axis becomes +X: +Z for a Y-up source, +X for a
Z-up source, +Y for an X-up source (the same for the negative up axes). A Y-up character facing +Z, as
BVH rigs conventionally stand, therefore faces +X, and its left (+X in the source) becomes +Y, which is the
robot's convention (x forward, y left, z up). For a Y-up source the map is (x, y, z) -> (z, x, y). The
clip's heading is otherwise left as recorded: nothing is turned to face a particular way.

Measurements (:func:`estimate_height`, :func:`segment_lengths`) read only the rest OFFSETS, never a frame,
so trimming or resampling a clip cannot change them.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.families import SIDES, SkeletonMap, recognize
from robostriker.mocap.motion import FloatArray, Motion, MotionMeta, Skeleton, forward_kinematics

__all__ = [
    "ANKLE_HEIGHT_FRACTION",
    "HEAD_TOP_FRACTION",
    "PLAUSIBLE_HEIGHT_M",
    "UNITS",
    "UP_AXES",
    "axes_rotation",
    "detect_unit",
    "detect_up_axis",
    "estimate_height",
    "normalize",
    "parse_unit",
    "parse_up_axis",
    "rest_height",
    "rest_positions",
    "segment_lengths",
]

logger = logging.getLogger(__name__)

#: Metres per source unit. "cmu" is the CMU database's native unit: its ASF files store inches times 0.45
#: (``:units length 0.45``), so one unit is 2.54 / 0.45 cm, about 5.644 cm.
UNITS: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    "cmu": 0.0254 / 0.45,
}

#: Valid up axes of a source.
UP_AXES: tuple[str, ...] = ("x", "y", "z", "-x", "-y", "-z")

#: Heights [m] that the unit detector accepts as human.
PLAUSIBLE_HEIGHT_M: tuple[float, float] = (1.2, 2.3)

#: Floor to ankle joint centre as a fraction of stature. Winter's tables give 0.039 for the lateral
#: malleolus; mocap ankle joints sit a little higher (0.042 to 0.047 on the Xsens and boxing clips).
ANKLE_HEIGHT_FRACTION = 0.045

#: Head joint (the top of the neck, where the skull pivots) to the crown, as a fraction of stature. The
#: Xsens MVN model, which measures its subjects, puts it at 0.106; 0.10 allows for rigs whose head joint
#: sits a little higher.
HEAD_TOP_FRACTION = 0.10

_TYPICAL_HEIGHT_M = 1.7

# Where the motion's mean feet-to-head direction has a component at least this large along one axis, the
# clip is upright on average and its vote beats the rest pose's.
_MOTION_UP_CONFIDENCE = 0.5

# The motion's up vote is taken over at most this many frames, evenly spread.
_UP_VOTE_FRAMES = 400

_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}

# For each up axis, the source axis that becomes +X (forward).
_FORWARD = {"z": "x", "y": "z", "x": "y"}


# ---------------------------------------------------------------------------------------------------------
# Options


def parse_unit(unit: str) -> str:
    """Check a unit name; the error (an :class:`InputError`, hence a ValueError) lists the valid ones."""
    name = unit.strip().lower()
    aliases = {"in": "inch", "inches": "inch", "meter": "m", "metre": "m", "meters": "m", "metres": "m"}
    name = aliases.get(name, name)
    if name not in UNITS:
        raise InputError(f"unit: expected one of {', '.join(UNITS)}, got {unit!r}")
    return name


def parse_up_axis(up: str) -> str:
    """Check an up axis (``"y"``, ``"+y"``, ``"-z"``, ...); the error lists the valid ones."""
    name = up.strip().lower().removeprefix("+")
    if name not in UP_AXES:
        raise InputError(f"up: expected one of {', '.join(UP_AXES)}, got {up!r}")
    return name


def _axis_vector(up: str) -> FloatArray:
    up = parse_up_axis(up)
    sign = -1.0 if up.startswith("-") else 1.0
    return sign * _AXES[up[-1]]


def axes_rotation(up: str) -> FloatArray:
    """(3, 3) rotation taking source coordinates to the toolkit's Z-up frame (see the module docstring).

    Rows are the source axes that become +X (forward), +Y (left) and +Z (up): ``v_new = R @ v_source``.
    """
    u = _axis_vector(up)
    f = _AXES[_FORWARD[up[-1]]]
    left = np.cross(u, f)
    return np.stack((f, left, u))


# ---------------------------------------------------------------------------------------------------------
# Measurements (rest offsets only)


def rest_positions(skeleton: Skeleton) -> FloatArray:
    """(J, 3) joint positions with every rotation at identity, the root at its offset [skeleton units]."""
    pos = np.zeros((skeleton.num_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] if p < 0 else pos[p] + skeleton.offsets[j]
    return pos


def _chain(skeleton: Skeleton, top: int, bottom: int) -> float:
    """Sum of offset lengths from joint ``top`` (exclusive) down to ``bottom`` (inclusive)."""
    total, j = 0.0, bottom
    while j != top:
        if j < 0:
            raise ValueError(
                f"bottom: joint {skeleton.names[bottom]!r} does not hang below {skeleton.names[top]!r}"
            )
        total += float(np.linalg.norm(skeleton.offsets[j]))
        j = int(skeleton.parents[j])
    return total


def _unit_vector(v: FloatArray) -> FloatArray | None:
    n = float(np.linalg.norm(v))
    return None if n < 1e-12 else v / n


def _height_terms(skeleton: Skeleton, smap: SkeletonMap) -> dict[str, float]:
    """The terms of :func:`rest_height` [skeleton units]; see there for their meaning."""
    j = smap.index
    legs = {
        side: (
            _chain(skeleton, j(f"{side}_thigh"), j(f"{side}_shin")),
            _chain(skeleton, j(f"{side}_shin"), j(f"{side}_foot")),
        )
        for side in SIDES
    }
    thigh = float(np.mean([legs[s][0] for s in SIDES]))
    shin = float(np.mean([legs[s][1] for s in SIDES]))
    torso = _chain(skeleton, j("pelvis"), j("head"))

    rest = rest_positions(skeleton)
    pelvis = rest[j("pelvis")]
    # "Up" in the rest pose, as the rig itself defines it: from the pelvis to the chest (or head).
    up = _unit_vector(rest[j("chest")] - pelvis)
    if up is None:
        up = _unit_vector(rest[j("head")] - pelvis)
    drops = [
        0.0 if up is None else max(0.0, -float(np.dot(rest[j(f"{s}_thigh")] - pelvis, up))) for s in SIDES
    ]
    hip_drop = float(np.mean(drops))

    terms = {"thigh": thigh, "shin": shin, "hip_drop": hip_drop, "torso": torso}
    if smap.has("head_top"):
        terms["head_top"] = _chain(skeleton, j("head"), j("head_top"))
    if up is not None and all(smap.has(f"{s}_heel") for s in SIDES):
        heel = [-float(np.dot(rest[j(f"{s}_heel")] - rest[j(f"{s}_foot")], up)) for s in SIDES]
        if min(heel) > 0.0:
            terms["ankle"] = float(np.mean(heel))
    return terms


def rest_height(skeleton: Skeleton, skeleton_map: SkeletonMap) -> float:
    """Standing height of the performer from the rest skeleton [skeleton units].

    ``H = ankle + shin + thigh + hip_drop + torso + head``, where

    * ``shin`` and ``thigh`` are the knee-to-ankle and hip-to-knee chains (sums of offset lengths, so
      zero-length and intermediate joints do not matter), averaged over both legs;
    * ``hip_drop`` is how far the hip joints sit below the pelvis joint, along the rest pose's
      pelvis-to-chest direction (zero where they sit level with it);
    * ``torso`` is the pelvis-to-head chain;
    * ``ankle`` is the heel points' drop below the ankle (MVNX) where present, else
      :data:`ANKLE_HEIGHT_FRACTION` of ``H``;
    * ``head`` is :data:`HEAD_TOP_FRACTION` of ``H``, or the head joint to ``head_top`` chain where that
      is longer: exporters end the head bone anywhere between the skull and the crown (10 cm on CMU and
      Bandai rigs, 17 cm on Xsens), never above the crown, so an end site is a lower bound.

    With the fractions the sum is solved for ``H``: ``H = (sum of the known terms) / (1 - fractions)``.
    """
    t = _height_terms(skeleton, skeleton_map)
    body = t["shin"] + t["thigh"] + t["hip_drop"] + t["torso"]
    known_ankle = "ankle" in t
    ankle_fraction = 0.0 if known_ankle else ANKLE_HEIGHT_FRACTION
    ankle = t.get("ankle", 0.0)
    by_fraction = (body + ankle) / (1.0 - ankle_fraction - HEAD_TOP_FRACTION)
    if "head_top" in t:
        by_end_site = (body + ankle + t["head_top"]) / (1.0 - ankle_fraction)
        return max(by_fraction, by_end_site)
    return by_fraction


def _metres_per_unit(motion: Motion, smap: SkeletonMap) -> float:
    if motion.meta.normalized:
        return 1.0
    if motion.meta.length_unit in UNITS:
        return UNITS[motion.meta.length_unit]
    return UNITS[detect_unit(motion, smap)]


def estimate_height(motion: Motion, skeleton_map: SkeletonMap) -> float:
    """The performer's standing height [m] (:func:`rest_height`, in metres).

    A clip that is not normalised yet is measured in its recorded unit, or the detected one.
    """
    return rest_height(motion.skeleton, skeleton_map) * _metres_per_unit(motion, skeleton_map)


#: Segment name (its proximal canonical joint) -> distal canonical joints to try, in order.
_SEGMENTS: dict[str, tuple[str, ...]] = {
    "pelvis": ("spine",),
    "spine": ("chest",),
    "chest": ("neck", "head"),
    "neck": ("head",),
    "head": ("head_top",),
}
for _s in SIDES:
    _SEGMENTS.update(
        {
            f"{_s}_collar": (f"{_s}_upper_arm",),
            f"{_s}_upper_arm": (f"{_s}_forearm",),
            f"{_s}_forearm": (f"{_s}_hand",),
            f"{_s}_hand": (f"{_s}_hand_end",),
            f"{_s}_thigh": (f"{_s}_shin",),
            f"{_s}_shin": (f"{_s}_foot",),
            f"{_s}_foot": (f"{_s}_toe", f"{_s}_toe_end"),
            f"{_s}_toe": (f"{_s}_toe_end",),
        }
    )


def segment_lengths(motion: Motion, skeleton_map: SkeletonMap) -> dict[str, float]:
    """Rest length of every canonical segment that the skeleton has [m].

    A segment is named after its proximal canonical joint (``left_thigh`` is hip to knee, ``left_shin``
    knee to ankle, ``chest`` chest to neck) and measured as the sum of offset lengths along the chain to
    the next canonical joint.
    """
    skeleton = motion.skeleton
    scale = _metres_per_unit(motion, skeleton_map)
    lengths: dict[str, float] = {}
    for name, distal in _SEGMENTS.items():
        if not skeleton_map.has(name):
            continue
        end = next((d for d in distal if skeleton_map.has(d)), None)
        if end is None:
            continue
        lengths[name] = _chain(skeleton, skeleton_map.index(name), skeleton_map.index(end)) * scale
    return lengths


# ---------------------------------------------------------------------------------------------------------
# Detection


def detect_unit(motion: Motion, skeleton_map: SkeletonMap) -> str:
    """The unit of :data:`UNITS` that makes the rest height a plausible human height.

    Where no unit does (a child, a giant, a rig in decimetres), the one closest to 1.7 m on a log scale is
    returned with a warning; pass ``unit=`` to :func:`normalize` to override it.
    """
    height = rest_height(motion.skeleton, skeleton_map)
    if not (math.isfinite(height) and height > 0.0):
        raise ValueError(f"motion: the rest skeleton has no height to measure the unit by (got {height})")
    lo, hi = PLAUSIBLE_HEIGHT_M
    fits = [u for u, s in UNITS.items() if lo <= height * s <= hi]
    closest = min(UNITS, key=lambda u: abs(math.log(height * UNITS[u] / _TYPICAL_HEIGHT_M)))
    if len(fits) == 1:
        return fits[0]
    choice = (
        closest if not fits else min(fits, key=lambda u: abs(math.log(height * UNITS[u] / _TYPICAL_HEIGHT_M)))
    )
    if not fits:
        logger.warning(
            "%s: rest height %.4g source units is not a plausible human height in any of %s; assuming %s "
            "(%.2f m); pass unit= to override",
            motion.meta.source or "motion",
            height,
            ", ".join(UNITS),
            choice,
            height * UNITS[choice],
        )
    return choice


def _dominant_axis(v: FloatArray) -> tuple[str, float]:
    """Signed axis name of the largest component of ``v`` and that component's magnitude."""
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "xyz"[k], float(abs(v[k]))


def detect_up_axis(motion: Motion, skeleton_map: SkeletonMap) -> str:
    """The source up axis: the rest pose's pelvis-to-head direction, cross-checked with the motion's."""
    j = skeleton_map.index
    rest = rest_positions(motion.skeleton)
    rest_vec = _unit_vector(rest[j("head")] - rest[j("pelvis")])
    rest_axis = _dominant_axis(rest_vec)[0] if rest_vec is not None else None

    motion_axis, confidence = None, 0.0
    if motion.num_frames:
        frames = np.unique(
            np.linspace(0, motion.num_frames - 1, min(motion.num_frames, _UP_VOTE_FRAMES)).astype(int)
        )
        pos_w, _ = forward_kinematics(
            motion.skeleton.parents, motion.local_pos[frames], motion.local_quat[frames]
        )
        feet = 0.5 * (pos_w[:, j("left_foot")] + pos_w[:, j("right_foot")])
        v = pos_w[:, j("head")] - feet
        norms = np.linalg.norm(v, axis=1, keepdims=True)
        ok = norms[:, 0] > 1e-12
        if np.any(ok):
            mean = np.mean(v[ok] / norms[ok], axis=0)
            motion_axis, confidence = _dominant_axis(mean)

    source = motion.meta.source or "motion"
    if motion_axis is not None and (confidence >= _MOTION_UP_CONFIDENCE or rest_axis is None):
        if rest_axis is not None and rest_axis != motion_axis:
            logger.debug(
                "%s: the rest pose points up along %s but the motion along %s; using the motion's %s",
                source,
                rest_axis,
                motion_axis,
                motion_axis,
            )
        return motion_axis
    if rest_axis is None:
        raise ValueError("motion: the pelvis and the head coincide; cannot tell the up axis, pass up=")
    if motion_axis is not None and motion_axis != rest_axis:
        logger.warning(
            "%s: the motion is not upright on average (%.2f along %s); using the rest pose's up axis %s",
            source,
            confidence,
            motion_axis,
            rest_axis,
        )
    return rest_axis


# ---------------------------------------------------------------------------------------------------------
# Normalisation


def normalize(
    motion: Motion,
    *,
    unit: str | None = None,
    up: str | None = None,
    skeleton_map: SkeletonMap | None = None,
) -> Motion:
    """The clip in metres, world Z-up (see the module docstring for the axis convention).

    Lengths (offsets, translations) are scaled; the root's position and orientation are rotated from the
    source axes. Joint rotations relative to their parents do not change. ``meta`` records the source
    unit (``length_unit``), the metres per source unit applied (``unit_scale``), the source up axis
    (``up_axis``), ``normalized=True`` and the family; ``meta.extra`` is kept as the reader wrote it.

    Args:
        motion: A clip as a reader returned it.
        unit: Force the source unit (one of :data:`UNITS`) instead of detecting it.
        up: Force the source up axis (one of :data:`UP_AXES`) instead of detecting it.
        skeleton_map: The skeleton's map, if already recognised.

    Raises:
        ValueError: ``unit`` or ``up`` is not a valid name, or is given for a clip already normalised.
        InputError: The skeleton lacks canonical joints needed to measure it (from :func:`recognize`).
    """
    unit = None if unit is None else parse_unit(unit)
    up = None if up is None else parse_up_axis(up)
    if motion.meta.normalized:
        if unit is not None or up is not None:
            raise ValueError(
                f"unit/up: the motion is already normalised to metres, Z-up; got unit={unit!r}, up={up!r}"
            )
        return motion
    smap = (
        skeleton_map
        if skeleton_map is not None
        else recognize(motion.skeleton, path=motion.meta.source or None)
    )

    if unit is None:
        unit = motion.meta.length_unit if motion.meta.length_unit in UNITS else detect_unit(motion, smap)
    if up is None:
        recorded = motion.meta.up_axis.strip().lower().removeprefix("+")
        up = recorded if recorded in UP_AXES else detect_up_axis(motion, smap)
    scale = UNITS[unit]
    R = axes_rotation(up)
    q_R = rot.from_matrix(R)

    local_pos = motion.local_pos * scale
    local_quat = np.array(motion.local_quat, dtype=np.float64, copy=True)
    local_pos[:, 0] = local_pos[:, 0] @ R.T
    local_quat[:, 0] = rot.normalize(rot.mul(q_R, local_quat[:, 0]))
    offsets = motion.skeleton.offsets * scale
    offsets[0] = R @ offsets[0]

    skeleton = Skeleton(
        names=motion.skeleton.names,
        parents=motion.skeleton.parents,
        offsets=offsets,
        is_end_site=motion.skeleton.is_end_site,
    )
    meta = _replace_meta(motion, unit=unit, scale=scale, up=up, family=smap.family)
    logger.info(
        "%s: unit %s (%.5g m per unit), up axis %s, family %s",
        motion.meta.source or "motion",
        unit,
        scale,
        up,
        smap.family,
    )
    return motion.replace(skeleton=skeleton, local_pos=local_pos, local_quat=local_quat, meta=meta)


def _replace_meta(motion: Motion, *, unit: str, scale: float, up: str, family: str) -> MotionMeta:
    return dataclasses.replace(
        motion.meta, length_unit=unit, unit_scale=scale, up_axis=up, normalized=True, family=family
    )


def up_vector(motion: Motion) -> NDArray[np.float64]:
    """The world up direction of a clip's data: +Z once normalised, else its recorded up axis."""
    if motion.meta.normalized:
        return _AXES["z"].copy()
    recorded = motion.meta.up_axis.strip().lower().removeprefix("+")
    if recorded not in UP_AXES:
        raise ValueError(
            f"motion: its up axis is {motion.meta.up_axis!r}; normalise it first "
            f"or record one of {', '.join(UP_AXES)}"
        )
    return _axis_vector(recorded)
