"""Clip operations: resampling, trimming, mirroring and the canonical view."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.families import CANONICAL_JOINTS, END_POINTS, SkeletonMap, recognize
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton
from robostriker.mocap.ops import (
    REST_POSE_SPEED,
    canonical_view,
    drop_rest_pose,
    mirror,
    resample,
    rest_pose_jump,
    trim,
)

# A LAFAN-named human, Z-up, facing +X, left = +Y [m]; slightly asymmetric so that mirroring must swap
# the offsets too: (name, parent, offset).
RIG: list[tuple[str, str | None, tuple[float, float, float]]] = [
    ("Hips", None, (0.0, 0.0, 0.95)),
    ("Spine", "Hips", (0.0, 0.0, 0.10)),
    ("Spine1", "Spine", (0.01, 0.0, 0.25)),
    ("Neck", "Spine1", (0.0, 0.0, 0.20)),
    ("Head", "Neck", (0.0, 0.0, 0.10)),
    ("Head_End", "Head", (0.0, 0.0, 0.18)),
]
for _side, _y, _k in (("Left", 1.0, 1.0), ("Right", -1.0, 1.03)):
    RIG += [
        (f"{_side}Shoulder", "Spine1", (0.0, 0.03 * _y, 0.18)),
        (f"{_side}Arm", f"{_side}Shoulder", (0.0, 0.14 * _y * _k, 0.0)),
        (f"{_side}ForeArm", f"{_side}Arm", (0.0, 0.28 * _y * _k, 0.0)),
        (f"{_side}Hand", f"{_side}ForeArm", (0.0, 0.25 * _y, 0.0)),
        (f"{_side}Hand_End", f"{_side}Hand", (0.0, 0.18 * _y, 0.0)),
        (f"{_side}UpLeg", "Hips", (0.0, 0.09 * _y, -0.05)),
        (f"{_side}Leg", f"{_side}UpLeg", (0.0, 0.0, -0.42 * _k)),
        (f"{_side}Foot", f"{_side}Leg", (0.0, 0.0, -0.42)),
        (f"{_side}Toe", f"{_side}Foot", (0.13, 0.0, -0.06)),
        (f"{_side}Toe_End", f"{_side}Toe", (0.06, 0.0, 0.0)),
    ]
NAMES = tuple(r[0] for r in RIG)


def make_motion(frames: int = 61, fps: float = 60.0, *, seed: int = 0, yaw: float = 0.5) -> Motion:
    """The rig turning and moving through random smooth rotations, normalised (metres, Z-up)."""
    offsets = np.array([r[2] for r in RIG], dtype=np.float64)
    skeleton = Skeleton(
        names=NAMES,
        parents=np.array([-1 if r[1] is None else NAMES.index(r[1]) for r in RIG], dtype=np.int64),
        offsets=offsets,
        is_end_site=np.array([n.endswith("_End") for n in NAMES]),
    )
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    phases = rng.uniform(0, 2 * np.pi, size=(1, len(NAMES), 3))
    angles = 0.4 * np.sin(2.0 * t[:, None, None] + phases)
    angles[:, skeleton.is_end_site] = 0.0
    angles[:, 0, 2] += yaw  # the performer does not face a coordinate axis
    local_quat = rot.from_euler("xyz", angles)
    local_pos = np.repeat(offsets[None], frames, axis=0)
    local_pos[:, 0] += np.stack((0.8 * t, 0.3 * t, 0.05 * np.sin(3 * t)), axis=1)
    contacts = np.stack((np.sin(5 * t) > 0, np.sin(5 * t + 1) > 0), axis=1)
    meta = MotionMeta(format="synthetic", normalized=True, foot_contacts=contacts)
    return Motion(skeleton, fps, local_pos, local_quat, meta)


def bone_lengths(motion: Motion) -> np.ndarray:
    pos, _ = motion.global_transforms()
    child = np.flatnonzero(motion.skeleton.parents >= 0)
    return np.linalg.norm(pos[:, child] - pos[:, motion.skeleton.parents[child]], axis=-1)


def same_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.sum(a * b, axis=-1))


def test_resample_keeps_exact_duration_and_the_last_frame() -> None:
    motion = make_motion(frames=61, fps=60.0)  # exactly 1 s
    out = resample(motion, 50.0)
    assert out.num_frames == 51 and out.fps == 50.0 and out.duration == motion.duration
    np.testing.assert_array_equal(out.local_pos[-1], motion.local_pos[-1])
    np.testing.assert_array_equal(out.local_quat[-1], motion.local_quat[-1])
    # Frames that fall on source frames (every 0.1 s here) are copies.
    np.testing.assert_array_equal(out.local_quat[::5], motion.local_quat[::6])
    # A clip that is not a whole number of new periods stops at the last new frame inside it.
    longer = make_motion(frames=62, fps=60.0)  # 61/60 s
    assert resample(longer, 50.0).num_frames == 51
    assert resample(longer, 50.0).duration <= longer.duration


def test_resample_60_50_60_keeps_bone_lengths() -> None:
    motion = make_motion(frames=61, fps=60.0)
    there = resample(motion, 50.0)
    back = resample(there, 60.0)
    assert back.num_frames == motion.num_frames
    rest = np.linalg.norm(motion.skeleton.offsets[1:], axis=-1)
    for clip in (motion, there, back):
        np.testing.assert_allclose(
            bone_lengths(clip), np.broadcast_to(rest, bone_lengths(clip).shape), atol=1e-12
        )
    # Smooth motion survives the round trip closely.
    assert np.min(same_rotation(back.local_quat, motion.local_quat)) > 1 - 1e-4


def test_resample_slerps_a_known_rotation_and_lerps_positions() -> None:
    motion = make_motion(frames=2, fps=1.0)
    quat = motion.local_quat.copy()
    quat[:, 3] = rot.from_euler("z", np.array([[0.0], [np.pi / 2]]))  # the neck turns 90 degrees in 1 s
    pos = motion.local_pos.copy()
    pos[:, 0] = [[0.0, 0.0, 1.0], [2.0, -1.0, 1.0]]
    out = resample(motion.replace(local_quat=quat, local_pos=pos), 4.0)
    assert out.num_frames == 5
    expected = rot.from_euler("z", np.linspace(0.0, np.pi / 2, 5)[:, None])
    np.testing.assert_allclose(same_rotation(out.local_quat[:, 3], expected), 1.0, atol=1e-12)
    angles = np.linspace(0.0, np.pi / 2, 5)
    np.testing.assert_allclose(rot.angle(out.local_quat[:, 3]), angles, atol=1e-12)
    np.testing.assert_allclose(
        out.local_pos[:, 0], np.linspace([0.0, 0.0, 1.0], [2.0, -1.0, 1.0], 5), atol=1e-12
    )


def test_cubic_resampling_leaves_no_kink_at_the_source_frames() -> None:
    """The neck turning as 0.4 sin(6 t) rad, sampled at 30 Hz and resampled to 50 Hz: slerp's velocity
    jumps at every source frame show up as acceleration spikes two thirds above the motion's own peak
    (0.4 * 6^2 = 14.4 rad/s^2); the spline's accelerations stay within 15% of it."""
    motion = make_motion(frames=91, fps=30.0)
    t = np.arange(91) / 30.0
    quat = motion.local_quat.copy()
    quat[:, 3] = rot.from_euler("z", (0.4 * np.sin(6.0 * t))[:, None])
    motion = motion.replace(local_quat=quat)
    peak = {}
    for method in ("linear", "cubic"):
        q = resample(motion, 50.0, method=method).local_quat[:, 3]  # type: ignore[arg-type]
        angle = np.unwrap(2.0 * np.arctan2(q[:, 3], q[:, 0]))
        peak[method] = float(np.abs(np.diff(angle, 2)).max() * 50.0**2)
    assert peak["cubic"] == pytest.approx(14.4, rel=0.15)
    assert peak["linear"] > 1.5 * 14.4


def test_cubic_resampling_keeps_source_frames_and_constant_offsets() -> None:
    motion = make_motion(frames=61, fps=60.0)
    out = resample(motion, 50.0, method="cubic")
    assert out.num_frames == 51
    np.testing.assert_array_equal(out.local_quat[::5], motion.local_quat[::6])
    np.testing.assert_array_equal(out.local_pos[::5], motion.local_pos[::6])
    # Bones without position channels keep their offsets bit for bit; the root moves smoothly.
    np.testing.assert_array_equal(
        out.local_pos[:, 1:], np.broadcast_to(motion.local_pos[0, 1:], out.local_pos[:, 1:].shape)
    )
    np.testing.assert_allclose(np.linalg.norm(out.local_quat, axis=-1), 1.0, atol=1e-12)
    # Between the samples the spline stays near slerp for smooth motion (both interpolate it).
    near = resample(motion, 50.0, method="linear")
    assert np.min(same_rotation(out.local_quat, near.local_quat)) > 1 - 1e-4
    with pytest.raises(ValueError, match="method: expected 'linear' or 'cubic', got 'spline'"):
        resample(motion, 50.0, method="spline")  # type: ignore[arg-type]


def test_resample_takes_foot_contacts_from_the_nearest_frame() -> None:
    motion = make_motion(frames=31, fps=30.0)
    out = resample(motion, 45.0)
    contacts = np.asarray(motion.meta.foot_contacts)
    nearest = np.floor(np.arange(out.num_frames) * 30.0 / 45.0 + 0.5).astype(int)
    np.testing.assert_array_equal(out.meta.foot_contacts, contacts[nearest])
    with pytest.raises(ValueError, match="fps"):
        resample(motion, 0.0)


def test_trim_keeps_the_frames_in_the_time_range() -> None:
    motion = make_motion(frames=31, fps=30.0)
    out = trim(motion, start=0.1, end=0.5)
    np.testing.assert_array_equal(out.local_pos, motion.local_pos[3:16])
    np.testing.assert_array_equal(out.local_quat, motion.local_quat[3:16])
    np.testing.assert_array_equal(out.meta.foot_contacts, np.asarray(motion.meta.foot_contacts)[3:16])
    assert trim(motion, start=0.5).num_frames == 16
    assert trim(motion).num_frames == 31
    assert trim(motion, start=1.0, end=1.0).num_frames == 1


@pytest.mark.parametrize(
    ("start", "end", "match"),
    [
        (-0.1, None, "start: expected a time in"),
        (1.5, None, "start"),
        (0.5, 0.2, "end: "),
        (0.0, 2.0, "end: "),
        (0.01, 0.02, "start/end: no frame"),
    ],
)
def test_trim_errors_name_the_argument(start: float, end: float | None, match: str) -> None:
    with pytest.raises(InputError, match=match):
        trim(make_motion(frames=31, fps=30.0), start=start, end=end)


def sagittal_reflection(motion: Motion, smap: SkeletonMap) -> tuple[np.ndarray, np.ndarray]:
    """The plane as the docstring defines it, computed independently: point c and reflection matrix S."""
    pos, _ = motion.global_transforms()
    lateral = pos[0, smap.index("left_thigh")] - pos[0, smap.index("right_thigh")]
    lateral[2] = 0.0
    n = lateral / np.linalg.norm(lateral)
    return pos[0, 0], np.eye(3) - 2.0 * np.outer(n, n)


def test_mirror_reflects_the_world_and_swaps_sides() -> None:
    motion = make_motion()
    smap = recognize(motion.skeleton)
    twin = smap.mirror_permutation()
    c, S = sagittal_reflection(motion, smap)
    out = mirror(motion, smap)
    pos, quat = motion.global_transforms()
    pos_m, quat_m = out.global_transforms()
    np.testing.assert_allclose(pos_m, c + (pos[:, twin] - c) @ S.T, atol=1e-12)
    # Orientations are the reflected frames S R S of the twins.
    R, R_m = rot.to_matrix(quat[:, twin]), rot.to_matrix(quat_m)
    np.testing.assert_allclose(R_m, S @ R @ S, atol=1e-12)
    np.testing.assert_array_equal(out.meta.foot_contacts, np.asarray(motion.meta.foot_contacts)[:, ::-1])
    # A left-hand punch becomes a right-hand one: the mirror's right hand is the reflected left hand.
    left, right = smap.index("left_hand"), smap.index("right_hand")
    np.testing.assert_allclose(pos_m[:, right], c + (pos[:, left] - c) @ S.T, atol=1e-12)
    # The vertical stays vertical: heights are unchanged joint for twin.
    np.testing.assert_allclose(pos_m[..., 2], pos[:, twin, 2], atol=1e-12)


def test_mirroring_twice_gives_the_original() -> None:
    motion = make_motion(seed=3)
    smap = recognize(motion.skeleton)
    twice = mirror(mirror(motion, smap), smap)
    np.testing.assert_allclose(twice.local_pos, motion.local_pos, atol=1e-9)
    np.testing.assert_allclose(twice.local_quat, motion.local_quat, atol=1e-9)
    np.testing.assert_allclose(twice.skeleton.offsets, motion.skeleton.offsets, atol=1e-9)
    np.testing.assert_array_equal(twice.meta.foot_contacts, motion.meta.foot_contacts)


def test_mirror_refuses_pairs_that_break_the_tree() -> None:
    motion = make_motion(frames=3)
    smap = recognize(motion.skeleton)
    bad = dataclasses.replace(smap, side_pairs=((smap.index("left_hand"), smap.index("right_foot")),))
    with pytest.raises(InputError, match="cannot mirror"):
        mirror(motion, bad)


def test_canonical_view_holds_the_mapped_joints_in_canonical_order() -> None:
    motion = make_motion(frames=10)
    smap = recognize(motion.skeleton)
    view = canonical_view(motion, smap)
    assert view.names == (*CANONICAL_JOINTS, *(e for e in END_POINTS if e in smap.joints))
    assert "head_top" in view.names and "left_heel" not in view.names
    pos, quat = motion.global_transforms()
    idx = [smap.index(n) for n in view.names]
    np.testing.assert_array_equal(view.pos_w, pos[:, idx])
    np.testing.assert_array_equal(view.quat_w, quat[:, idx])
    assert view.pos_w.shape == (10, len(view.names), 3) and view.quat_w.shape == (10, len(view.names), 4)
    np.testing.assert_array_equal(view.position("left_thigh"), pos[:, NAMES.index("LeftUpLeg")])
    assert set(view.positions()) == set(view.names)
    with pytest.raises(ValueError, match="valid names: pelvis"):
        view.index("left_heel")


@pytest.mark.shared_mocap
def test_real_clip_mirror_and_resample(shared_mocap: Path) -> None:
    from robostriker.mocap.load import load_motion

    clip = load_motion(shared_mocap / "boxing" / "boxing_toes_100hz.bvh")
    motion = trim(clip.motion, end=4.0)
    smap = clip.skeleton_map
    c, S = sagittal_reflection(motion, smap)
    out = mirror(motion, smap)
    pos, _ = motion.global_transforms()
    pos_m, _ = out.global_transforms()
    np.testing.assert_allclose(pos_m, c + (pos[:, smap.mirror_permutation()] - c) @ S.T, atol=1e-9)
    twice = mirror(out, smap)
    np.testing.assert_allclose(twice.global_transforms()[0], pos, atol=1e-9)
    back = resample(resample(motion, 60.0), 100.0)
    assert back.num_frames == motion.num_frames
    rest = np.linalg.norm(motion.skeleton.offsets[1:], axis=-1)
    np.testing.assert_allclose(bone_lengths(back), np.broadcast_to(rest, bone_lengths(back).shape), atol=1e-9)


def _with_rest_frame(motion: Motion, *, lift: float, rest: bool = True) -> Motion:
    """``motion`` with a new frame 0: the root ``lift`` above the take's first pose, in the rest pose (no
    joint rotated) or else in the take's first pose."""
    rest_pos = motion.local_pos[:1].copy()
    rest_pos[0, 0] += (0.0, 0.0, lift)
    rest_quat = motion.local_quat[:1].copy()
    if rest:
        rest_quat[...] = (1.0, 0.0, 0.0, 0.0)
    return motion.replace(
        local_pos=np.concatenate([rest_pos, motion.local_pos]),
        local_quat=np.concatenate([rest_quat, motion.local_quat]),
        meta=dataclasses.replace(motion.meta, foot_contacts=None),
    )


def test_a_rest_pose_before_the_take_is_found_and_a_fast_take_is_not() -> None:
    motion = make_motion()
    assert rest_pose_jump(motion) is None
    # A rest pose 0.5 m above the take's first pose, at 60 Hz: the root alone jumps at 30 m/s.
    jump = rest_pose_jump(_with_rest_frame(motion, lift=0.5))
    assert jump is not None and jump >= 0.5 * 60.0
    dropped, dropped_jump = drop_rest_pose(_with_rest_frame(motion, lift=0.5))
    assert dropped_jump == jump
    np.testing.assert_array_equal(dropped.local_pos, motion.local_pos)
    same, none = drop_rest_pose(motion)
    assert same is motion and none is None
    # A first step just under the threshold is motion, not a rest pose; just over, it is one.
    assert rest_pose_jump(_with_rest_frame(motion, lift=0.95 * REST_POSE_SPEED / 60.0, rest=False)) is None
    assert rest_pose_jump(_with_rest_frame(motion, lift=1.1 * REST_POSE_SPEED / 60.0, rest=False)) is not None
    # A take that jumps at every frame is broken throughout: nothing is dropped, the validator says why.
    jumpy = motion.replace(local_pos=motion.local_pos + np.where(np.arange(61) % 2, 0.0, 1.0)[:, None, None])
    assert rest_pose_jump(jumpy) is None
    with pytest.raises(ValueError, match="motion: expected a normalised clip"):
        rest_pose_jump(motion.replace(meta=dataclasses.replace(motion.meta, normalized=False)))
