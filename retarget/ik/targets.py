"""IK targets for the robot from a human clip: scaled, rebuilt bone by bone.

Each human limb contributes only its *directions*; the robot's own limb lengths (measured on the model)
are laid along them, starting from the pelvis. Targets are therefore reachable by construction, the scale
is a property of the two skeletons (never of particular frames, so trimming cannot change it), and the
root travels by the leg ratio so that steps keep their length relative to the legs.

Orientation targets come from segment frames built from joint positions (see :mod:`frames`), mapped onto
the robot's link frames through the same construction applied to the robot at rest.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robostriker.retarget.config import RetargetConfig
from robostriker.retarget.robot import frames
from robostriker.retarget.robot.geometry import RestGeometry

FloatArray = NDArray[np.float64]

SIDES = ("left", "right")

#: Canonical human joints the retargeter reads (positions, metres, world Z-up).
REQUIRED_HUMAN = (
    "pelvis",
    "spine",
    "neck",
    *(f"{s}_{j}" for s in SIDES for j in ("thigh", "shin", "foot", "toe", "upper_arm", "forearm", "hand")),
)

#: Robot points the map must name.
REQUIRED_POINTS = (
    "pelvis",
    "waist",
    "torso",
    "head",
    *(
        f"{s}_{j}"
        for s in SIDES
        for j in ("thigh", "shin", "foot", "sole", "upper_arm", "forearm", "hand", "fist")
    ),
)


@dataclass(frozen=True)
class Scale:
    """Robot over human length ratios (dimensionless), per chain."""

    leg: float
    arm_left: float
    arm_right: float
    human_leg_length: float
    robot_leg_length: float


@dataclass(frozen=True)
class TargetSet:
    """Per-frame IK targets.

    Attributes:
        pos_w: Target name -> (T, 3) world positions [m].
        rot_w: Target name -> (T, 3, 3) world orientations (only targets that have one).
        frame: Target name -> robot frame reference (``"body:NAME"`` / ``"site:NAME"``).
        scale: The length ratios used.
    """

    pos_w: dict[str, FloatArray]
    rot_w: dict[str, FloatArray]
    frame: dict[str, str]
    scale: Scale


def _unit(v: FloatArray) -> FloatArray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _pelvis_frame(left_hip: FloatArray, right_hip: FloatArray, up_point: FloatArray) -> FloatArray:
    mid = 0.5 * (left_hip + right_hip)
    return frames.frame_from_yz(left_hip - right_hip, up_point - mid)


def _torso_frame(
    left_shoulder: FloatArray, right_shoulder: FloatArray, low: FloatArray, high: FloatArray
) -> FloatArray:
    return frames.frame_from_yz(left_shoulder - right_shoulder, high - low)


FOOT_FRAME_BLEND = 0.5
"""Angle below which a plane through two segments no longer gives the foot's lateral axis by itself
[rad]: below half of it, not at all."""


def _reliability(sine: FloatArray) -> FloatArray:
    """0 below half the sine of :data:`FOOT_FRAME_BLEND`, 1 above it, linear in between."""
    s0 = np.sin(FOOT_FRAME_BLEND)
    return np.clip(2.0 * sine / s0 - 1.0, 0.0, 1.0)


def _foot_frame(
    ankle: FloatArray, toe: FloatArray, knee: FloatArray, hip: FloatArray, pelvis_left: FloatArray
) -> FloatArray:
    """(T, 3, 3) human foot frames: x from the ankle to the toe, y lateral (left), z towards the shin.

    The lateral axis is the normal of the plane of the foot line and the shin. With the toes pointed
    along the shin (a kick) that plane is undefined: its normal spins about the foot line as the toe
    passes the shin's line, half a turn within a few frames, and the IK follows it by turning the whole
    leg at the hip (onto the hip's other solution, where it stays). So the normal is blended, by how
    well each is defined (:data:`FOOT_FRAME_BLEND`), with the knee's hinge axis (the normal of the thigh
    and the shin, defined while the knee is bent, as a pointed kick's chamber is), and where the knee is
    straight too (the kick's extension), with the pelvis's lateral axis ``pelvis_left``. Frames with the
    foot well away from the shin's line (any flat foot) are left as they were.
    """
    x = _unit(toe - ankle)
    y_foot = np.asarray(np.cross(_unit(knee - ankle), x), dtype=np.float64)
    hinge = np.asarray(np.cross(_unit(ankle - knee), _unit(hip - knee)), dtype=np.float64)
    w_foot = _reliability(np.linalg.norm(y_foot, axis=-1, keepdims=True))
    w_hinge = (1.0 - w_foot) * _reliability(np.linalg.norm(hinge, axis=-1, keepdims=True))
    y = w_foot * _unit(y_foot) + w_hinge * _unit(hinge) + (1.0 - w_foot - w_hinge) * _unit(pelvis_left)
    y = _unit(y - np.sum(y * x, axis=-1, keepdims=True) * x)
    return np.stack((x, y, np.cross(x, y)), axis=-1)


def _rot_y(angle: FloatArray) -> FloatArray:
    """(T, 3, 3) rotations about y by each of (T,) angles [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((len(angle), 3, 3))
    out[:, 0, 0], out[:, 0, 2], out[:, 1, 1], out[:, 2, 0], out[:, 2, 2] = c, s, 1.0, -s, c
    return out


def _ankle_excess(
    H: Mapping[str, FloatArray], side: str, flat_pitch: float, limits: tuple[float, float]
) -> FloatArray:
    """(T,) how far the human foot pitches against its shin beyond the robot ankle's range [rad].

    The ankle angle is the foot line's pitch below the plane normal to the shin, less its pitch with the
    foot flat under an upright shin (``flat_pitch``): positive with the toes pointed, as the G1's ankle
    pitch. Zero within ``limits``.
    """
    shin_down = _unit(H[f"{side}_foot"] - H[f"{side}_shin"])
    foot = _unit(H[f"{side}_toe"] - H[f"{side}_foot"])
    angle = np.arcsin(np.clip(np.einsum("ti,ti->t", foot, shin_down), -1.0, 1.0)) - flat_pitch
    return angle - np.clip(angle, *limits)


def rest_foot_pitch(hip: FloatArray, ankle: FloatArray, toe: FloatArray) -> float:
    """How far the ankle-to-toe line points below the plane normal to the leg, in a rest pose [rad].

    Rest skeletons stand with the foot flat, so this is the foot line's pitch when the sole is flat. It
    is measured relative to the leg, so it does not matter which way the rest pose faces.
    """
    leg_down = _unit(ankle - hip)
    foot = _unit(toe - ankle)
    return float(np.arcsin(np.clip(np.dot(foot, leg_down), -1.0, 1.0)))


def human_lengths(lengths: Mapping[str, float]) -> dict[str, float]:
    """Check that the human segment lengths the scale needs are present and positive [m]."""
    need = [f"{s}_{seg}" for s in SIDES for seg in ("thigh", "shin", "upper_arm", "forearm")]
    missing = [n for n in need if not lengths.get(n, 0.0) > 0.0]
    if missing:
        raise ValueError(
            f"lengths: expected positive segment lengths for {', '.join(missing)}; got {dict(lengths)}"
        )
    return {n: float(lengths[n]) for n in need}


def compute_scale(lengths: Mapping[str, float], rest: RestGeometry, points: Mapping[str, str]) -> Scale:
    """Chain ratios from the human's segment lengths and the robot's rest geometry."""
    h = human_lengths(lengths)
    p = points
    robot_leg = (
        sum(
            rest.length(p[f"{s}_thigh"], p[f"{s}_shin"]) + rest.length(p[f"{s}_shin"], p[f"{s}_foot"])
            for s in SIDES
        )
        / 2
    )
    human_leg = sum(h[f"{s}_thigh"] + h[f"{s}_shin"] for s in SIDES) / 2
    arm = {
        s: (
            rest.length(p[f"{s}_upper_arm"], p[f"{s}_forearm"])
            + rest.length(p[f"{s}_forearm"], p[f"{s}_hand"])
        )
        / (h[f"{s}_upper_arm"] + h[f"{s}_forearm"])
        for s in SIDES
    }
    return Scale(
        leg=robot_leg / human_leg,
        arm_left=arm["left"],
        arm_right=arm["right"],
        human_leg_length=human_leg,
        robot_leg_length=robot_leg,
    )


def build_targets(
    human: Mapping[str, FloatArray],
    *,
    lengths: Mapping[str, float],
    floor_z: FloatArray,
    foot_pitch: Mapping[str, float],
    rest: RestGeometry,
    config: RetargetConfig,
    ankle_pitch_range: Mapping[str, tuple[float, float]] | None = None,
) -> TargetSet:
    """Rebuild the human pose with robot proportions and return the IK targets.

    Args:
        human: Canonical joint name -> (T, 3) world positions [m], Z-up (see ``REQUIRED_HUMAN``).
        lengths: Human segment lengths from the rest skeleton [m] (``left_thigh``, ``left_shin``, ...).
        floor_z: (T,) height of the floor under the performer [m].
        foot_pitch: Side -> angle by which the human's ankle-to-toe line points below the sole plane in
            the rest skeleton [rad] (see :func:`rest_foot_pitch`); removed from the foot frames so that a
            flat human foot maps to a flat robot sole.
        rest: The robot's rest geometry at the points of ``config.points``.
        config: The resolved retargeting config.
        ankle_pitch_range: Side -> the robot ankle's pitch range (low, high) [rad], positive toes down.
            A human foot pitched against its shin beyond it (a kick's pointed toes) gets a sole target
            pitched only as far as the ankle goes: the IK could otherwise meet the sole's orientation
            only by turning the whole leg at the hip, which flips the hip onto its other solution.
    """
    missing = [n for n in REQUIRED_HUMAN if n not in human]
    if missing:
        raise ValueError(
            f"human: missing canonical joints {', '.join(missing)}; got {', '.join(sorted(human))}"
        )
    p = config.points
    missing_pts = [n for n in REQUIRED_POINTS if n not in p]
    if missing_pts:
        raise ValueError(f"config.points: missing {', '.join(missing_pts)}")
    scale = compute_scale(lengths, rest, p)
    H = {k: np.asarray(v, dtype=np.float64) for k, v in human.items()}
    T = H["pelvis"].shape[0]
    rp = {k: rest.pos_b[v] for k, v in p.items()}
    rr = {k: rest.rot_b[v] for k, v in p.items()}

    # Segment frames of the human and the constant frame offsets measured on the robot at rest.
    R_pelvis_h = _pelvis_frame(H["left_thigh"], H["right_thigh"], H["spine"])
    R_pelvis_r0 = _pelvis_frame(rp["left_thigh"], rp["right_thigh"], rp["torso"])
    R_pelvis = R_pelvis_h @ (R_pelvis_r0.T @ rr["pelvis"])

    R_torso_h = _torso_frame(H["left_upper_arm"], H["right_upper_arm"], H["spine"], H["neck"])
    R_torso_r0 = _torso_frame(rp["left_upper_arm"], rp["right_upper_arm"], rp["waist"], rp["head"])
    R_torso = R_torso_h @ (R_torso_r0.T @ rr["torso"])

    # Root: the hip midpoint, scaled by the leg ratio about the world origin horizontally and above the
    # local floor vertically, then the pelvis origin at its rest offset from that midpoint.
    hips_mid_h = 0.5 * (H["left_thigh"] + H["right_thigh"])
    hips_mid = scale.leg * hips_mid_h
    hips_mid[:, 2] = scale.leg * (hips_mid_h[:, 2] - floor_z)
    rest_mid = 0.5 * (rp["left_thigh"] + rp["right_thigh"])
    pelvis_pos = hips_mid + np.einsum("tij,j->ti", R_pelvis, rp["pelvis"] - rest_mid)

    pos: dict[str, FloatArray] = {"pelvis": pelvis_pos}
    rot: dict[str, FloatArray] = {"pelvis": R_pelvis, "torso": R_torso}
    frame_ref: dict[str, str] = {"pelvis": p["pelvis"], "torso": p["torso"]}

    def chain(start: FloatArray, human_a: str, human_b: str, length: float) -> FloatArray:
        return start + _unit(H[human_b] - H[human_a]) * length

    waist = pelvis_pos + np.einsum("tij,j->ti", R_pelvis, rp["waist"] - rp["pelvis"])
    pos["torso"] = waist + np.einsum("tij,j->ti", R_torso, rp["torso"] - rp["waist"])
    pos["head"] = waist + np.einsum("tij,j->ti", R_torso, rp["head"] - rp["waist"])
    frame_ref["head"] = p["head"]

    for s in SIDES:
        hip = pelvis_pos + np.einsum("tij,j->ti", R_pelvis, rp[f"{s}_thigh"] - rp["pelvis"])
        knee = chain(hip, f"{s}_thigh", f"{s}_shin", rest.length(p[f"{s}_thigh"], p[f"{s}_shin"]))
        ankle = chain(knee, f"{s}_shin", f"{s}_foot", rest.length(p[f"{s}_shin"], p[f"{s}_foot"]))
        R_foot_h = _foot_frame(
            H[f"{s}_foot"], H[f"{s}_toe"], H[f"{s}_shin"], H[f"{s}_thigh"], H["left_thigh"] - H["right_thigh"]
        )
        # The flat foot's pitch is taken out of the foot frame, and with it any pitch beyond the ankle.
        pitch = np.full(T, foot_pitch[s])
        if ankle_pitch_range is not None:
            pitch += _ankle_excess(H, s, foot_pitch[s], ankle_pitch_range[s])
        R_foot_h = R_foot_h @ _rot_y(-pitch)
        # The robot's foot at rest: forward along its own x axis, up along the shin.
        R_foot_r0 = frames.frame_from_xz(rr[f"{s}_foot"][:, 0], rp[f"{s}_shin"] - rp[f"{s}_foot"])
        R_foot = R_foot_h @ (R_foot_r0.T @ rr[f"{s}_sole"])
        sole_in_foot = rr[f"{s}_foot"].T @ (rp[f"{s}_sole"] - rp[f"{s}_foot"])
        R_foot_link = R_foot @ (rr[f"{s}_sole"].T @ rr[f"{s}_foot"])
        pos[f"{s}_knee"] = knee
        pos[f"{s}_sole"] = ankle + np.einsum("tij,j->ti", R_foot_link, sole_in_foot)
        rot[f"{s}_sole"] = R_foot
        frame_ref[f"{s}_knee"] = p[f"{s}_shin"]
        frame_ref[f"{s}_sole"] = p[f"{s}_sole"]

        shoulder = waist + np.einsum("tij,j->ti", R_torso, rp[f"{s}_upper_arm"] - rp["waist"])
        elbow = chain(
            shoulder, f"{s}_upper_arm", f"{s}_forearm", rest.length(p[f"{s}_upper_arm"], p[f"{s}_forearm"])
        )
        wrist = chain(elbow, f"{s}_forearm", f"{s}_hand", rest.length(p[f"{s}_forearm"], p[f"{s}_hand"]))
        # The fist lies along the forearm, or along the hand where the skeleton has a hand end point.
        hand_dir_from = f"{s}_hand" if f"{s}_hand_end" in H else f"{s}_forearm"
        hand_dir_to = f"{s}_hand_end" if f"{s}_hand_end" in H else f"{s}_hand"
        fist = wrist + _unit(H[hand_dir_to] - H[hand_dir_from]) * rest.length(p[f"{s}_hand"], p[f"{s}_fist"])
        pos[f"{s}_elbow"] = elbow
        pos[f"{s}_fist"] = fist
        frame_ref[f"{s}_elbow"] = p[f"{s}_forearm"]
        frame_ref[f"{s}_fist"] = p[f"{s}_fist"]

    # Optional per-target offsets from the config, in the segment frame that carries the target.
    carrier = {"pelvis": R_pelvis, "torso": R_torso, "head": R_torso}
    for name, weight in config.tasks.items():
        if any(weight.offset) and name in pos:
            R = rot.get(name, carrier.get(name, R_pelvis))
            pos[name] = pos[name] + np.einsum("tij,j->ti", R, np.asarray(weight.offset))
    assert all(v.shape == (T, 3) for v in pos.values())
    return TargetSet(pos_w=pos, rot_w=rot, frame=frame_ref, scale=scale)
