"""The project's own sample boxing clip, built procedurally so that it can ship under the project's licence.

The clip (7 s at 60 Hz) is an orthodox boxer (left foot and hand lead) on an Xsens MVN-style skeleton of
a 1.78 m performer: guard, a jab with the lead hand, guard, a cross with the rear hand (hips and torso
turn, the rear heel comes up), guard, a step forward (lead foot, then rear foot), a step back (rear foot,
then lead foot) and guard to the end. The boxer faces +x, the world is Z-up, lengths are in metres.

How it is built, so that it is clean data to test the toolkit on:

* Every motion curve is a sum of keyframed ramps and bumps with quintic ("smootherstep") easing, so
  velocities and accelerations are continuous and the clip is the same on every run.
* The pelvis, spine, neck, head and clavicles follow keyframed rotations; arms and legs are solved with
  two-link inverse kinematics: the wrists go to guard and punch targets, the ankles to where the feet
  are planted. A stance foot therefore stays exactly where it was put (no sliding, no floating), with
  its sole on the floor (z = 0); during the cross the rear foot pivots on its ball joint.
* The skeleton is rigid: every frame has the rest offsets, so BVH needs rotation channels only.

Two files are written from it (``python -m robostriker.mocap.sample [--out DIR]``):

* ``boxing_sample.mvnx``: MVNX v4 with the MVN segment names and footContacts (heel and toe flags).
* ``boxing_sample.bvh``: the MVN BVH export convention: MVN BVH joint names, centimetres, Y-up, the
  character facing +Z, rotation channels ``Yrotation Xrotation Zrotation``. The axes map as
  (x, y, z)_BVH = (y, z, x)_Z-up, which is a proper rotation (a cyclic permutation), so orientations
  map by conjugation and no handedness flip is involved; see :func:`to_mvn_bvh`.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from robostriker.data import path as data_path
from robostriker.mocap import rotations as rot
from robostriker.mocap.bvh_write import write_bvh
from robostriker.mocap.motion import FloatArray, Motion, MotionMeta, Skeleton, forward_kinematics
from robostriker.mocap.mvnx import DEFAULT_CONTACT_LABELS
from robostriker.mocap.mvnx_write import write_mvnx

__all__ = [
    "DURATION",
    "FPS",
    "MVN_BVH_NAMES",
    "SAMPLE_FILES",
    "Z_UP_TO_MVN_BVH",
    "boxing_motion",
    "main",
    "sample_skeleton",
    "to_mvn_bvh",
    "write_samples",
]

logger = logging.getLogger(__name__)

FPS = 60.0
DURATION = 7.0  # [s]
SAMPLE_FILES = ("boxing_sample.mvnx", "boxing_sample.bvh")

# Segments of the MVN body model: (name, parent, MVNX joint label, child origin in the parent frame [m]).
# The segment frames of the rest pose all equal the world frame (x forward, y left, z up), as in the
# MVNX "identity" pose, with the arms stretched sideways. Lengths are our own choice for a 1.78 m
# performer: hip joints 0.962 m above the floor, top of the head 0.818 m above the hips, arm span
# 1.80 m.
_SEGMENTS: tuple[tuple[str, str | None, str, tuple[float, float, float]], ...] = (
    ("Pelvis", None, "pHipOrigin", (0.0, 0.0, 0.0)),
    ("L5", "Pelvis", "jL5S1", (0.0, 0.0, 0.115)),
    ("L3", "L5", "jL4L3", (0.0, 0.0, 0.102)),
    ("T12", "L3", "jL1T12", (0.0, 0.0, 0.092)),
    ("T8", "T12", "jT9T8", (0.0, 0.0, 0.092)),
    ("Neck", "T8", "jT1C7", (0.0, 0.0, 0.132)),
    ("Head", "Neck", "jC1Head", (0.0, 0.0, 0.095)),
    ("RightShoulder", "T8", "jRightT4Shoulder", (0.0, -0.031, 0.074)),
    ("RightUpperArm", "RightShoulder", "jRightShoulder", (0.0, -0.152, 0.0)),
    ("RightForeArm", "RightUpperArm", "jRightElbow", (0.0, -0.290, 0.0)),
    ("RightHand", "RightForeArm", "jRightWrist", (0.0, -0.245, 0.0)),
    ("LeftShoulder", "T8", "jLeftT4Shoulder", (0.0, 0.031, 0.074)),
    ("LeftUpperArm", "LeftShoulder", "jLeftShoulder", (0.0, 0.152, 0.0)),
    ("LeftForeArm", "LeftUpperArm", "jLeftElbow", (0.0, 0.290, 0.0)),
    ("LeftHand", "LeftForeArm", "jLeftWrist", (0.0, 0.245, 0.0)),
    ("RightUpperLeg", "Pelvis", "jRightHip", (0.0, -0.090, 0.0)),
    ("RightLowerLeg", "RightUpperLeg", "jRightKnee", (0.0, 0.0, -0.440)),
    ("RightFoot", "RightLowerLeg", "jRightAnkle", (0.0, 0.0, -0.440)),
    ("RightToe", "RightFoot", "jRightBallFoot", (0.155, 0.0, -0.070)),
    ("LeftUpperLeg", "Pelvis", "jLeftHip", (0.0, 0.090, 0.0)),
    ("LeftLowerLeg", "LeftUpperLeg", "jLeftKnee", (0.0, 0.0, -0.440)),
    ("LeftFoot", "LeftLowerLeg", "jLeftAnkle", (0.0, 0.0, -0.440)),
    ("LeftToe", "LeftFoot", "jLeftBallFoot", (0.155, 0.0, -0.070)),
)

# Anatomical points kept as end sites, with the MVNX point labels: (name, segment, offset [m]).
# The heel and the toe tip lie 0.082 m below the ankle, i.e. on the sole.
_END_SITES: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("pTopOfHead", "Head", (0.0, 0.0, 0.190)),
    ("pRightTopOfHand", "RightHand", (0.0, -0.180, 0.0)),
    ("pLeftTopOfHand", "LeftHand", (0.0, 0.180, 0.0)),
    ("pRightHeelFoot", "RightFoot", (-0.045, 0.0, -0.082)),
    ("pRightToe", "RightToe", (0.058, 0.0, -0.012)),
    ("pLeftHeelFoot", "LeftFoot", (-0.045, 0.0, -0.082)),
    ("pLeftToe", "LeftToe", (0.058, 0.0, -0.012)),
)

#: MVNX segment (or end site) name -> name in an MVN BVH export. Heels have no BVH counterpart.
MVN_BVH_NAMES: dict[str, str] = {
    "Pelvis": "Hips",
    "L5": "Chest",
    "L3": "Chest2",
    "T12": "Chest3",
    "T8": "Chest4",
    "Neck": "Neck",
    "Head": "Head",
    "pTopOfHead": "Head_End",
    **{
        f"{side}{mvnx}": f"{side}{bvh}"
        for side in ("Right", "Left")
        for mvnx, bvh in (
            ("Shoulder", "Collar"),
            ("UpperArm", "Shoulder"),
            ("ForeArm", "Elbow"),
            ("Hand", "Wrist"),
            ("UpperLeg", "Hip"),
            ("LowerLeg", "Knee"),
            ("Foot", "Ankle"),
            ("Toe", "Toe"),
        )
    },
    "pRightTopOfHand": "RightWrist_End",
    "pLeftTopOfHand": "LeftWrist_End",
    "pRightToe": "RightToe_End",
    "pLeftToe": "LeftToe_End",
}

#: Rotation taking world Z-up (x forward, y left) vectors to MVN BVH axes (X left, Y up, Z forward).
Z_UP_TO_MVN_BVH: FloatArray = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

_ANKLE_HEIGHT = 0.082  # [m] ankle joint above the sole in the rest pose
_BALL_HEIGHT = _ANKLE_HEIGHT - 0.070  # [m] ball-of-foot joint above the sole


def sample_skeleton() -> Skeleton:
    """The sample's MVN-style skeleton: 23 segments, then the 7 end sites (rest offsets in m)."""
    names = [s[0] for s in _SEGMENTS] + [e[0] for e in _END_SITES]
    index = {name: i for i, name in enumerate(names)}
    parents = [-1 if s[1] is None else index[s[1]] for s in _SEGMENTS] + [index[e[1]] for e in _END_SITES]
    offsets = [s[3] for s in _SEGMENTS] + [e[2] for e in _END_SITES]
    return Skeleton(
        names=tuple(names),
        parents=np.array(parents, dtype=np.int64),
        offsets=np.array(offsets, dtype=np.float64),
        is_end_site=np.arange(len(names)) >= len(_SEGMENTS),
    )


# -- curves -------------------------------------------------------------------------------------------


def _ease(t: FloatArray, start: float, end: float) -> FloatArray:
    """Quintic smootherstep from 0 at ``start`` to 1 at ``end`` [s], flat outside."""
    s = np.clip((t - start) / (end - start), 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


def _bump(t: FloatArray, start: float, peak: float, end: float) -> FloatArray:
    """0 before ``start``, eased up to 1 at ``peak``, eased back to 0 at ``end`` [s]."""
    return _ease(t, start, peak) - _ease(t, peak, end)


def _rz(angle_deg: FloatArray) -> FloatArray:
    """Quaternions of rotations about z (yaw) by ``angle_deg`` [deg]."""
    half = np.deg2rad(np.asarray(angle_deg, dtype=np.float64)) / 2.0
    return np.stack((np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)), axis=-1)


def _euler(z: FloatArray | float, y: FloatArray | float, x: FloatArray | float) -> FloatArray:
    """Quaternions (T, 4) of intrinsic z-y-x rotations (yaw, then pitch, then roll) [deg].

    Each angle is a (T,) array or a constant; at least one must be an array.
    """
    return rot.from_euler("ZYX", np.stack(np.broadcast_arrays(z, y, x), axis=-1), degrees=True)


def _unit(v: FloatArray) -> FloatArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(np.cross(a, b), dtype=np.float64)


# -- the choreography ---------------------------------------------------------------------------------

# Key times [s]. The jab and the cross each go out, peak and come back; the steps are two single-foot
# swings each.
_JAB = (1.20, 1.38, 1.66)
_CROSS = (2.60, 2.84, 3.18)
_HEEL = (2.58, 2.82, 3.24)
_STEP_FORWARD = ((4.00, 4.30), (4.30, 4.60))  # (lead swing, rear swing)
_STEP_BACK = ((5.20, 5.50), (5.50, 5.80))  # (rear swing, lead swing)
_STEP_LENGTH = 0.25  # [m]
_STEP_LIFT = 0.06  # [m] toe clearance of a swinging foot
_HEEL_RAISE = 12.0  # [deg] rear foot rotation about its ball joint during the cross

# Where the feet stand in guard: ball-of-foot joint (x, y) [m] and foot yaw [deg].
_LEAD_BALL, _LEAD_YAW = (0.19, 0.13), -20.0
_REAR_BALL, _REAR_YAW = (-0.21, -0.17), -50.0

# Guard wrist positions and elbow directions in the T8 (chest) frame [m].
_GUARD_WRIST = {"Left": (0.27, 0.11, 0.19), "Right": (0.21, -0.09, 0.21)}
_ELBOW_HINT = {"Left": (0.1, 0.45, -1.0), "Right": (0.1, -0.45, -1.0)}
_PUNCH_TARGET = (1.05, -0.02, 1.42)  # opponent's chin, world [m], before any step
_PUNCH_REACH = 0.965  # fraction of the arm length reached at full extension (elbow never locks)


@dataclass(frozen=True)
class _FootTrack:
    """Where one foot is in every frame.

    Attributes:
        ball: (T, 3) world position of the ball-of-foot joint (the toe segment's origin) [m].
        yaw: (T,) heading of the foot [deg].
        heel_raise: (T,) rotation of the foot about its ball joint, heel up [deg].
        heel_contact, toe_contact: (T,) whether the heel and the toe tip bear on the floor.
    """

    ball: FloatArray
    yaw: FloatArray
    heel_raise: FloatArray
    heel_contact: NDArray[np.bool_]
    toe_contact: NDArray[np.bool_]


def _foot_tracks(t: FloatArray) -> dict[str, _FootTrack]:
    """The lead (left) and rear (right) foot: planted in guard, swinging in the steps."""
    tracks = {}
    (lead_fwd, rear_fwd), (rear_back, lead_back) = _STEP_FORWARD, _STEP_BACK
    for side, (bx, by), yaw, swings in (
        ("Left", _LEAD_BALL, _LEAD_YAW, (lead_fwd, lead_back)),
        ("Right", _REAR_BALL, _REAR_YAW, (rear_fwd, rear_back)),
    ):
        (f0, f1), (b0, b1) = swings
        x = bx + _STEP_LENGTH * (_ease(t, f0, f1) - _ease(t, b0, b1))
        swinging = np.zeros(t.shape, dtype=bool)
        z = np.full_like(t, _BALL_HEIGHT)
        for a, b in swings:
            inside = (t > a) & (t < b)
            swinging |= inside
            # sin^2 lift: the foot leaves and meets the floor with zero vertical speed.
            z += _STEP_LIFT * np.where(inside, np.sin(np.pi * (t - a) / (b - a)) ** 2, 0.0)
        heel = _HEEL_RAISE * _bump(t, *_HEEL) if side == "Right" else np.zeros_like(t)
        tracks[side] = _FootTrack(
            ball=np.stack((x, np.full_like(t, by), z), axis=-1),
            yaw=np.full_like(t, yaw),
            heel_raise=heel,
            heel_contact=~swinging & (heel == 0.0),
            toe_contact=~swinging,
        )
    return tracks


def _step_offset(t: FloatArray) -> FloatArray:
    """How far the steps have carried the body forward [m], (T,)."""
    (forward_start, _), (_, forward_end) = _STEP_FORWARD
    (back_start, _), (_, back_end) = _STEP_BACK
    return _STEP_LENGTH * (_ease(t, forward_start, forward_end) - _ease(t, back_start, back_end))


def _stepping(t: FloatArray) -> FloatArray:
    """1 in the middle of each two-foot step, easing to 0 a little before and after it, (T,)."""
    out = np.zeros_like(t)
    for (a, _), (_, b) in (_STEP_FORWARD, _STEP_BACK):
        out += _bump(t, a - 0.1, (a + b) / 2.0, b + 0.1)
    return out


def _pelvis_track(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Pelvis world position (T, 3) [m] and orientation (T, 4)."""
    jab, cross, stepping = _bump(t, *_JAB), _bump(t, *_CROSS), _stepping(t)
    # A boxer's light bounce in guard, faded out while punching and stepping.
    busy = np.clip(jab + cross + stepping, 0.0, 1.0)
    bounce = 0.006 * np.sin(2.0 * np.pi * 1.5 * t) * (1.0 - busy)
    # Weight goes onto the lead leg (forward and down) for the punches, most for the cross.
    x = -0.13 + _step_offset(t) + 0.035 * jab + 0.07 * cross
    y = np.full_like(t, -0.015)
    z = 0.87 + bounce - 0.012 * jab - 0.025 * cross - 0.015 * stepping
    yaw = -35.0 - 4.0 * jab + 28.0 * cross  # the cross drives the rear hip round
    pitch = 4.0 + 2.0 * cross  # slight forward tilt
    return np.stack((x, y, z), axis=-1), _euler(yaw, pitch, np.zeros_like(t))


def _torso_locals(t: FloatArray, pelvis_yaw: FloatArray) -> dict[str, FloatArray]:
    """Local rotations (T, 4) of the spine, neck, head and clavicles."""
    jab, cross = _bump(t, *_JAB), _bump(t, *_CROSS)
    twist = 5.0 - 10.0 * jab + 18.0 * cross  # spine yaw on top of the pelvis [deg]
    flexion = 12.0 + 5.0 * jab + 6.0 * cross  # forward bend of the whole spine [deg]
    lean = -3.0 * cross  # side bend towards the lead side during the cross [deg]
    locals_ = {name: _euler(twist / 4.0, flexion / 4.0, lean / 4.0) for name in ("L5", "L3", "T12", "T8")}
    # The head keeps looking at the opponent (+x): neck and head undo the body's yaw between them.
    head_yaw = -(pelvis_yaw + twist) / 2.0
    locals_["Neck"] = _euler(head_yaw, 4.0 - flexion / 2.0, 0.0)
    locals_["Head"] = _euler(head_yaw, 6.0 - flexion / 2.0, 0.0)
    # Clavicles: shoulders up a little in guard (chin tucked), the punching one reaches forward.
    locals_["LeftShoulder"] = _euler(-14.0 * jab, 0.0, 8.0 - 4.0 * jab)
    locals_["RightShoulder"] = _euler(16.0 * cross, 0.0, -8.0 + 4.0 * cross)
    return locals_


def _two_link(
    root: FloatArray, target: FloatArray, hint: FloatArray, l1: float, l2: float, *, what: str
) -> tuple[FloatArray, FloatArray]:
    """Middle joint (T, 3) of a two-link chain from ``root`` to ``target``, bending towards ``hint``.

    Returns the middle joint position and the unit bending direction ``v`` (T, 3): the component of the
    hint perpendicular to the root-target line.
    """
    d_vec = target - root
    d = np.linalg.norm(d_vec, axis=-1)
    if np.any(d >= 0.995 * (l1 + l2)) or np.any(d <= abs(l1 - l2)):
        raise RuntimeError(f"{what}: target out of reach (distance {d.min():.3f}..{d.max():.3f} m)")
    u = d_vec / d[:, None]
    v = _unit(hint - np.sum(hint * u, axis=-1, keepdims=True) * u)
    cos_a = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    middle = root + l1 * (cos_a[:, None] * u + sin_a[:, None] * v)
    return middle, v


def _frame_from_axes(x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """Quaternions (T, 4) of the rotations whose columns are the orthonormal axes ``x, y, z`` (T, 3)."""
    return rot.from_matrix(np.stack((x, y, z), axis=-1))


def boxing_motion() -> Motion:
    """The sample clip on :func:`sample_skeleton` (m, Z-up, 60 Hz), with MVNX-style foot contacts."""
    skel = sample_skeleton()
    index = {name: i for i, name in enumerate(skel.names)}
    n_frames = round(DURATION * FPS) + 1
    t = np.arange(n_frames) / FPS
    n_joints = skel.num_joints
    local_pos = np.repeat(skel.offsets[None], n_frames, axis=0)
    local_quat = rot.identity(n_frames, n_joints)

    pelvis_pos, pelvis_quat = _pelvis_track(t)
    local_pos[:, 0] = pelvis_pos
    local_quat[:, 0] = pelvis_quat
    pelvis_yaw = np.rad2deg(rot.to_euler("ZYX", pelvis_quat)[:, 0])
    for name, q in _torso_locals(t, pelvis_yaw).items():
        local_quat[:, index[name]] = q
    # World transforms of the torso so far; limbs are solved against them and filled in below.
    pos_w, quat_w = forward_kinematics(skel.parents, local_pos, local_quat)

    world: dict[str, FloatArray] = {}
    chest_pos, chest_quat = pos_w[:, index["T8"]], quat_w[:, index["T8"]]
    jab, cross = _bump(t, *_JAB), _bump(t, *_CROSS)
    # The opponent stays a fixed distance ahead of the guard position: the target moves with the steps.
    aim = np.array(_PUNCH_TARGET) + _step_offset(t)[:, None] * np.array([1.0, 0.0, 0.0])
    for side, punch, sign in (("Left", jab, 1.0), ("Right", cross, -1.0)):
        upper, fore, hand = (index[f"{side}{s}"] for s in ("UpperArm", "ForeArm", "Hand"))
        l1 = float(np.linalg.norm(skel.offsets[fore]))
        l2 = float(np.linalg.norm(skel.offsets[hand]))
        shoulder = pos_w[:, upper]
        guard = chest_pos + rot.rotate(chest_quat, np.array(_GUARD_WRIST[side]))
        extended = shoulder + _PUNCH_REACH * (l1 + l2) * _unit(aim - shoulder)
        wrist = guard + punch[:, None] * (extended - guard)
        hint = rot.rotate(chest_quat, _unit(np.array(_ELBOW_HINT[side])))
        elbow, v = _two_link(shoulder, wrist, hint, l1, l2, what=f"{side} arm")
        d1, d2 = _unit(elbow - shoulder), _unit(wrist - elbow)
        # Segment y runs along the arm (outwards for the left arm, inwards for the right, as in the
        # T-pose); x is where the forearm folds to (the elbow's flexion side); z is the flexion axis.
        x1 = _unit(-(v - np.sum(v * d1, axis=-1, keepdims=True) * d1))
        y1, y2 = sign * d1, sign * d2
        z1 = _cross(x1, y1)
        world[f"{side}UpperArm"] = _frame_from_axes(x1, y1, z1)
        world[f"{side}ForeArm"] = _frame_from_axes(_cross(y2, z1), y2, z1)
        # In guard the wrists are cocked back a little, so the fists face forward; the wrist straightens
        # and the fist turns palm-down (pronates) as the punch lands.
        extension = sign * 25.0 * (1.0 - punch)
        roll = -sign * 70.0 * punch
        world[f"{side}Hand"] = rot.mul(world[f"{side}ForeArm"], _euler(extension, roll, 0.0))

    feet = _foot_tracks(t)
    for side, foot in feet.items():
        thigh, shank, ankle_i, toe_i = (index[f"{side}{s}"] for s in ("UpperLeg", "LowerLeg", "Foot", "Toe"))
        toe_quat = _rz(foot.yaw)
        foot_quat = rot.mul(toe_quat, _euler(0.0, foot.heel_raise, 0.0))
        ankle = foot.ball - rot.rotate(foot_quat, skel.offsets[toe_i])
        hip = pos_w[:, thigh]
        l1 = float(np.linalg.norm(skel.offsets[shank]))
        l2 = float(np.linalg.norm(skel.offsets[ankle_i]))
        # Knees point the way the foot does, a little outwards.
        forward = rot.rotate(toe_quat, np.array([1.0, 0.0, 0.0]))
        outward = rot.rotate(toe_quat, np.array([0.0, 1.0 if side == "Left" else -1.0, 0.0]))
        knee, v = _two_link(hip, ankle, forward + 0.15 * outward, l1, l2, what=f"{side} leg")
        d1, d2 = _unit(knee - hip), _unit(ankle - knee)
        x1 = _unit(v - np.sum(v * d1, axis=-1, keepdims=True) * d1)
        z1, z2 = -d1, -d2
        y1 = _cross(z1, x1)
        world[f"{side}UpperLeg"] = _frame_from_axes(x1, y1, z1)
        world[f"{side}LowerLeg"] = _frame_from_axes(_cross(y1, z2), y1, z2)
        world[f"{side}Foot"] = foot_quat
        world[f"{side}Toe"] = toe_quat

    # World orientations -> local rotations, parents first (every parent's world rotation is known by
    # the time its children are reached). Translations stay the rest offsets: the skeleton is rigid.
    for j in range(1, n_joints):
        parent, name = int(skel.parents[j]), skel.names[j]
        if name in world:
            local_quat[:, j] = rot.mul(rot.conj(quat_w[:, parent]), world[name])
            quat_w[:, j] = world[name]
        else:
            quat_w[:, j] = rot.mul(quat_w[:, parent], local_quat[:, j])
    local_quat = rot.make_continuous(rot.normalize(local_quat), axis=0)

    contacts = np.stack(
        (
            feet["Left"].heel_contact,
            feet["Left"].toe_contact,
            feet["Right"].heel_contact,
            feet["Right"].toe_contact,
        ),
        axis=1,
    )
    meta = MotionMeta(
        source="robostriker.mocap.sample",
        format="synthetic",
        length_unit="m",
        unit_scale=1.0,
        up_axis="z",
        foot_contacts=np.stack((contacts[:, 0] | contacts[:, 1], contacts[:, 2] | contacts[:, 3]), axis=1),
        extra={
            "foot_contacts_raw": contacts,
            "foot_contact_labels": DEFAULT_CONTACT_LABELS,
            "mvnx_joints": tuple(
                (label, parent, label, name, label)
                for name, parent, label, _ in _SEGMENTS
                if parent is not None
            ),
            "mvnx_points": {"Pelvis": {"pHipOrigin": np.zeros(3)}},
            "subject": {"label": "robostriker sample boxer"},
        },
    )
    return Motion(skeleton=skel, fps=FPS, local_pos=local_pos, local_quat=local_quat, meta=meta)


def to_mvn_bvh(motion: Motion) -> Motion:
    """The sample re-expressed the way MVN exports BVH: MVN BVH names, centimetres, Y-up, facing +Z.

    Positions map as ``p_bvh = 100 · C p`` and rotations as ``R_bvh = C R Cᵀ`` with ``C`` =
    :data:`Z_UP_TO_MVN_BVH`. Because the rest pose of the MVN model has every segment frame equal to
    the world frame, the BVH rest pose (all angles zero) is the same stretched-arms pose. Joints are in
    depth-first order with each end site right after its parent's chain, as BVH stores them; the heels
    are dropped (a BVH End Site has to end a chain).
    """
    skel = motion.skeleton
    order = _depth_first(skel, keep=[n in MVN_BVH_NAMES for n in skel.names])
    new_index = {old: new for new, old in enumerate(order)}
    parents = np.array([-1 if skel.parents[j] < 0 else new_index[int(skel.parents[j])] for j in order])
    c = Z_UP_TO_MVN_BVH
    offsets = 100.0 * skel.offsets[order] @ c.T
    bvh_skel = Skeleton(
        names=tuple(MVN_BVH_NAMES[skel.names[j]] for j in order),
        parents=parents.astype(np.int64),
        offsets=offsets,
        is_end_site=skel.is_end_site[order],
    )
    local_pos = np.repeat(offsets[None], motion.num_frames, axis=0)
    local_pos[:, 0] = 100.0 * motion.local_pos[:, 0] @ c.T
    # For a proper rotation C, C R Cᵀ is the rotation about C·axis by the same angle: the quaternion's
    # vector part is mapped by C and w is kept.
    q = motion.local_quat[:, order]
    local_quat = np.concatenate((q[..., :1], q[..., 1:] @ c.T), axis=-1)
    meta = MotionMeta(
        source=motion.meta.source, format="synthetic", length_unit="cm", unit_scale=1.0, up_axis="y"
    )
    return Motion(skeleton=bvh_skel, fps=motion.fps, local_pos=local_pos, local_quat=local_quat, meta=meta)


def _depth_first(skel: Skeleton, *, keep: Sequence[bool]) -> list[int]:
    """Joint indices in depth-first order (children in index order), leaving out those not kept."""
    order, todo = [], [0]
    while todo:
        j = todo.pop()
        order.append(j)
        todo.extend(reversed([c for c in skel.children(j) if keep[c]]))
    return order


def write_samples(out_dir: str | Path) -> list[Path]:
    """Generate the clip and write ``boxing_sample.mvnx`` and ``boxing_sample.bvh`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    motion = boxing_motion()
    mvnx_path, bvh_path = out / SAMPLE_FILES[0], out / SAMPLE_FILES[1]
    # Six decimals, as MVN writes: 1 µm and 1e-6 of a quaternion, and it keeps the file well under 1 MB.
    write_mvnx(motion, mvnx_path, precision=6)
    write_bvh(to_mvn_bvh(motion), bvh_path, euler_order="YXZ", precision=6)
    logger.info("wrote %s and %s (%d frames at %g Hz)", mvnx_path, bvh_path, motion.num_frames, motion.fps)
    return [mvnx_path, bvh_path]


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry: ``python -m robostriker.mocap.sample [--out DIR]``."""
    parser = argparse.ArgumentParser(
        prog="python -m robostriker.mocap.sample", description="Regenerate the sample boxing clip."
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: the package's data/samples)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    write_samples(args.out if args.out is not None else data_path("samples"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
