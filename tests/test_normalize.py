"""Normalisation: unit and up-axis detection with overrides, the height formula and its invariances."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from robostriker.mocap import rotations as rot
from robostriker.mocap.families import CANONICAL_JOINTS, recognize
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton
from robostriker.mocap.normalize import (
    ANKLE_HEIGHT_FRACTION,
    HEAD_TOP_FRACTION,
    UNITS,
    axes_rotation,
    detect_unit,
    detect_up_axis,
    estimate_height,
    normalize,
    segment_lengths,
)
from robostriker.mocap.ops import trim

# A LAFAN-named human in a T-pose, Y-up, facing +Z, left = +X [cm]: (name, parent, offset).
RIG: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("Hips", None, (0.0, 95.0, 0.0)),
    ("Spine", "Hips", (0.0, 10.0, 0.0)),
    ("Spine1", "Spine", (0.0, 12.0, 0.0)),
    ("Spine2", "Spine1", (0.0, 13.0, 0.0)),
    ("Neck", "Spine2", (0.0, 20.0, 0.0)),
    ("Head", "Neck", (0.0, 10.0, 0.0)),
    ("Head_End", "Head", (0.0, 18.0, 0.0)),
]
for _side, _x in (("Left", 1.0), ("Right", -1.0)):
    RIG += [
        (f"{_side}Shoulder", "Spine2", (3.0 * _x, 18.0, 0.0)),
        (f"{_side}Arm", f"{_side}Shoulder", (14.0 * _x, 0.0, 0.0)),
        (f"{_side}ForeArm", f"{_side}Arm", (28.0 * _x, 0.0, 0.0)),
        (f"{_side}Hand", f"{_side}ForeArm", (25.0 * _x, 0.0, 0.0)),
        (f"{_side}Hand_End", f"{_side}Hand", (18.0 * _x, 0.0, 0.0)),
        (f"{_side}UpLeg", "Hips", (9.0 * _x, -5.0, 0.0)),
        (f"{_side}Leg", f"{_side}UpLeg", (0.0, -42.0, 0.0)),
        (f"{_side}Foot", f"{_side}Leg", (0.0, -42.0, 0.0)),
        (f"{_side}Toe", f"{_side}Foot", (0.0, -6.0, 13.0)),
        (f"{_side}Toe_End", f"{_side}Toe", (0.0, 0.0, 6.0)),
    ]

# Chains of the rig [cm]: legs 42 + 42, hips 5 below the pelvis, pelvis to head 10 + 12 + 13 + 20 + 10.
BODY_CM = 42.0 + 42.0 + 5.0 + 65.0
HEAD_TOP_CM = 18.0


def make_motion(
    *,
    scale: float = 1.0,
    axes: np.ndarray | None = None,
    frames: int = 30,
    root_quat: np.ndarray | None = None,
    head_end: float = HEAD_TOP_CM,
    seed: int = 0,
) -> Motion:
    """The rig with a little motion on every joint, its lengths times ``scale``, turned by ``axes``.

    Offsets and rotations are both expressed in the turned axes, so the world pose is ``axes @ p`` of the
    untouched rig's: the same performance recorded in other axes.
    """
    names = tuple(r[0] for r in RIG)
    offsets = np.array([r[2] for r in RIG], dtype=np.float64)
    offsets[names.index("Head_End")] = (0.0, head_end, 0.0)
    offsets = offsets * scale
    if axes is not None:
        offsets = offsets @ np.asarray(axes).T
    skeleton = Skeleton(
        names=names,
        parents=np.array([-1 if r[1] is None else names.index(r[1]) for r in RIG], dtype=np.int64),
        offsets=offsets,
        is_end_site=np.array([n.endswith("_End") for n in names]),
    )
    rng = np.random.default_rng(seed)
    local_pos = np.repeat(offsets[None], frames, axis=0)
    # Walk along the rig's forward axis (+Z before ``axes``).
    forward = np.array([0.0, 0.0, 1.0]) if axes is None else np.asarray(axes) @ [0.0, 0.0, 1.0]
    local_pos[:, 0] += np.linspace(0.0, 50.0 * scale, frames)[:, None] * forward
    angles = rng.normal(scale=0.15, size=(frames, len(names), 3))
    angles[:, skeleton.is_end_site] = 0.0
    local_quat = rot.from_euler("xyz", angles)
    if axes is not None:
        q_axes = np.broadcast_to(rot.from_matrix(np.asarray(axes)), local_quat.shape)
        local_quat = rot.mul(rot.mul(q_axes, local_quat), rot.conj(q_axes))
    if root_quat is not None:
        local_quat[:, 0] = rot.mul(np.broadcast_to(root_quat, (frames, 4)), local_quat[:, 0])
    return Motion(
        skeleton,
        30.0,
        local_pos,
        local_quat,
        MotionMeta(format="bvh", length_unit="unknown", up_axis="unknown"),
    )


def expected_height_m(head_top_cm: float = HEAD_TOP_CM) -> float:
    """The documented formula worked by hand for the rig."""
    by_fraction = BODY_CM / (1.0 - ANKLE_HEIGHT_FRACTION - HEAD_TOP_FRACTION)
    by_end_site = (BODY_CM + head_top_cm) / (1.0 - ANKLE_HEIGHT_FRACTION)
    return 0.01 * (max(by_fraction, by_end_site) if head_top_cm > 0 else by_fraction)


@pytest.mark.parametrize("unit", ["m", "cm", "mm", "inch", "cmu"])
def test_unit_is_detected_from_the_height(unit: str) -> None:
    motion = make_motion(scale=0.01 / UNITS[unit])
    smap = recognize(motion.skeleton)
    assert detect_unit(motion, smap) == unit
    out = normalize(motion, skeleton_map=smap)
    assert out.meta.normalized and out.meta.length_unit == unit and out.meta.unit_scale == UNITS[unit]
    assert estimate_height(out, smap) == pytest.approx(expected_height_m(), rel=1e-12)
    # Unnormalised clips are measured in metres too, through the detected unit.
    assert estimate_height(motion, smap) == pytest.approx(expected_height_m(), rel=1e-12)


def test_forced_unit_wins_over_detection() -> None:
    motion = make_motion()  # cm
    out = normalize(motion, unit="inch")
    assert out.meta.length_unit == "inch"
    assert estimate_height(out, recognize(out.skeleton)) == pytest.approx(
        expected_height_m() * 2.54, rel=1e-12
    )
    assert UNITS["cmu"] == pytest.approx(0.056444, rel=1e-4)


def test_height_formula_and_segment_lengths_known_values() -> None:
    motion = normalize(make_motion())
    smap = recognize(motion.skeleton)
    assert estimate_height(motion, smap) == pytest.approx(expected_height_m(), rel=1e-12)
    lengths = segment_lengths(motion, smap)
    expected = {
        "pelvis": 0.10,
        "spine": 0.25,
        "chest": 0.20,
        "neck": 0.10,
        "head": 0.18,
        "left_collar": 0.14,
        "left_upper_arm": 0.28,
        "left_forearm": 0.25,
        "left_hand": 0.18,
        "left_thigh": 0.42,
        "left_shin": 0.42,
        "left_foot": math.hypot(0.06, 0.13),
        "left_toe": 0.06,
    }
    for name, value in expected.items():
        assert lengths[name] == pytest.approx(value, rel=1e-12), name
        assert lengths[name.replace("left_", "right_")] == pytest.approx(value, rel=1e-12), name


def test_a_short_or_missing_head_end_site_falls_back_to_the_fraction() -> None:
    for head_end in (0.0, 8.0):
        motion = make_motion(head_end=head_end)
        smap = recognize(motion.skeleton)
        assert ("head_top" in smap.joints) == (head_end > 0)
        assert estimate_height(motion, smap) == pytest.approx(expected_height_m(0.0), rel=1e-12)


def test_height_ignores_frames_trimming_and_the_first_frame() -> None:
    motion = make_motion(frames=40)
    smap = recognize(motion.skeleton)
    height = estimate_height(motion, smap)
    assert estimate_height(trim(motion, start=0.5, end=1.0), smap) == height
    assert estimate_height(trim(motion, start=1.2), smap) == height
    # A wildly different first frame (lying on the floor) changes nothing either.
    local_quat = motion.local_quat.copy()
    local_quat[0, 0] = rot.from_euler("x", np.array([1.5]))
    other = motion.replace(local_quat=local_quat)
    assert estimate_height(other, smap) == height
    assert segment_lengths(other, smap) == segment_lengths(motion, smap)


UP_CASES = {
    "y": np.eye(3),
    "z": axes_rotation("y"),  # the same human, standing in Z-up axes
    "-y": np.diag([-1.0, -1.0, 1.0]),  # upside down, still facing +Z (a half turn about z)
    "x": axes_rotation("x").T @ axes_rotation("y"),
}


@pytest.mark.parametrize("up", sorted(UP_CASES))
def test_up_axis_is_detected_and_becomes_plus_z(up: str) -> None:
    motion = make_motion(axes=UP_CASES[up])
    smap = recognize(motion.skeleton)
    assert detect_up_axis(motion, smap) == up
    out = normalize(motion, skeleton_map=smap)
    assert out.meta.up_axis == up
    pos, _ = out.global_transforms()
    reference, _ = normalize(make_motion(), skeleton_map=smap).global_transforms()
    head_above = pos[:, smap.index("head")] - pos[:, smap.index("pelvis")]
    assert np.all(head_above[:, 2] > 0.4)
    # Facing convention: the rig faced its source "forward" axis, and now faces +X with its left at +Y,
    # whatever the source axes were.
    lateral = pos[0, smap.index("left_thigh")] - pos[0, smap.index("right_thigh")]
    assert lateral[1] > 0.15 and abs(lateral[0]) < 0.1
    np.testing.assert_allclose(
        pos, reference, atol=1e-12, err_msg="the same performance in every source frame"
    )


def test_y_up_maps_to_z_up_by_the_documented_permutation() -> None:
    motion = make_motion()
    before, _ = motion.global_transforms()
    after, _ = normalize(motion).global_transforms()
    # (x, y, z) -> (z, x, y), times the unit.
    np.testing.assert_allclose(after, 0.01 * before[..., [2, 0, 1]], atol=1e-12)
    assert np.linalg.det(axes_rotation("y")) == pytest.approx(1.0)


def test_forced_up_axis_wins_over_detection() -> None:
    motion = make_motion()  # Y-up
    out = normalize(motion, up="z")
    assert out.meta.up_axis == "z"
    pos, _ = out.global_transforms()
    smap = recognize(out.skeleton)
    head_above = pos[:, smap.index("head")] - pos[:, smap.index("pelvis")]
    assert np.all(head_above[:, 1] > 0.4)  # still along +Y: the override was obeyed
    assert normalize(motion, up="+y").meta.up_axis == "y"


def test_the_motion_overrules_a_misleading_rest_pose() -> None:
    """Rest offsets stand up along +Z, but the root turns the body so that it stands along +Y in the world."""
    turn = rot.from_euler("x", np.array([-np.pi / 2]))  # takes +Z to +Y
    motion = make_motion(axes=UP_CASES["z"], root_quat=turn)
    smap = recognize(motion.skeleton)
    assert detect_up_axis(motion, smap) == "y"
    pos, _ = normalize(motion, skeleton_map=smap).global_transforms()
    assert np.all(pos[:, smap.index("head"), 2] - pos[:, smap.index("left_foot"), 2] > 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"unit": "furlong"}, "unit: expected one of m, cm, mm, inch, cmu"),
        ({"up": "w"}, "up: expected one of x, y, z, -x, -y, -z"),
    ],
)
def test_bad_overrides_list_the_valid_values(kwargs: dict[str, str], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        normalize(make_motion(), **kwargs)


def test_recorded_units_are_trusted_and_normalising_twice_is_a_no_op() -> None:
    motion = make_motion(scale=0.01, axes=axes_rotation("y"))  # metres, Z-up
    motion = motion.replace(
        meta=dataclasses.replace(motion.meta, format="mvnx", length_unit="m", up_axis="z")
    )
    out = normalize(motion)
    assert (out.meta.length_unit, out.meta.up_axis, out.meta.unit_scale) == ("m", "z", 1.0)
    np.testing.assert_array_equal(out.local_pos, motion.local_pos)
    assert normalize(out) is out
    with pytest.raises(ValueError, match="already normalised"):
        normalize(out, unit="cm")


# Per SOURCES.md: unit and up axis of each folder's clips.
SHARED_EXPECTED = {
    "xsens_bvh": ("cm", "y"),
    "bandai": ("cm", "y"),
    "boxing": ("cm", "y"),
    "cmu": ("cmu", "y"),
    "mvnx": ("m", "z"),
}


@pytest.mark.shared_mocap
def test_real_clips_unit_up_axis_and_height(shared_mocap: Path) -> None:
    from robostriker.mocap.load import load_motion

    files = sorted(p for p in shared_mocap.glob("*/*") if p.suffix.lower() in (".bvh", ".mvnx"))
    assert len(files) >= 5
    for path in files:
        clip = load_motion(path)
        unit, up = SHARED_EXPECTED[path.parent.name]
        assert (clip.motion.meta.length_unit, clip.motion.meta.up_axis) == (unit, up), path
        assert 1.5 <= clip.height_m <= 2.0, (path, clip.height_m)
        assert all(c in clip.skeleton_map.joints for c in CANONICAL_JOINTS), path
        # Detection, not the reader's word, decides for BVH; the MVNX reader records metres and Z-up.
        if path.suffix == ".bvh":
            smap = clip.skeleton_map
            from robostriker.mocap.load import read_motion

            raw = read_motion(path)
            assert (detect_unit(raw, smap), detect_up_axis(raw, smap)) == (unit, up), path
        pos, _ = clip.motion.global_transforms()
        assert (
            np.median(
                pos[:, clip.skeleton_map.index("head"), 2] - pos[:, clip.skeleton_map.index("pelvis"), 2]
            )
            > 0.3
        )
