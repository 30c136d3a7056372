"""IK targets from human joint positions: the robot's own rest pose round trip, limb lengths, scale,
segment frames and locality in time."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robostriker.retarget.config import RetargetConfig, load_config
from robostriker.retarget.ik.targets import (
    REQUIRED_HUMAN,
    SIDES,
    build_targets,
    compute_scale,
    rest_foot_pitch,
)
from robostriker.retarget.robot import frames, g1_model
from robostriker.retarget.robot.geometry import RestGeometry, frame_pose, rest_geometry

HUMAN_FROM_POINT = {
    "pelvis": "pelvis",
    "spine": "torso",
    **{
        f"{s}_{j}": f"{s}_{j}"
        for s in SIDES
        for j in ("thigh", "shin", "foot", "upper_arm", "forearm", "hand")
    },
}


@pytest.fixture(scope="module")
def config() -> RetargetConfig:
    return load_config()


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return g1_model.load_model(scene=True)


@pytest.fixture(scope="module")
def rest(model: mujoco.MjModel, config: RetargetConfig) -> RestGeometry:
    return rest_geometry(model, list(config.points.values()))


def robot_human(rest: RestGeometry, config: RetargetConfig, T: int = 5) -> dict[str, np.ndarray]:
    """The robot's own frames at rest (pelvis at the origin) as canonical human joints."""
    pos = {h: np.tile(rest.pos_b[config.points[p]], (T, 1)) for h, p in HUMAN_FROM_POINT.items()}
    # The human pelvis frame points up to the spine, the robot's to the torso link; the human torso frame
    # runs from the spine to the neck, the robot's from the waist to the head. This neck makes both agree.
    b = rest.pos_b
    pos["neck"] = pos["spine"] + (b[config.points["head"]] - b[config.points["waist"]])
    for s in SIDES:
        pos[f"{s}_toe"] = pos[f"{s}_foot"] + [0.12, 0.0, 0.0]
    return pos


def robot_lengths(rest: RestGeometry, config: RetargetConfig, factor: float = 1.0) -> dict[str, float]:
    p = config.points
    out = {}
    for s in SIDES:
        for a, b in (("thigh", "shin"), ("shin", "foot"), ("upper_arm", "forearm"), ("forearm", "hand")):
            out[f"{s}_{a}"] = factor * rest.length(p[f"{s}_{a}"], p[f"{s}_{b}"])
    return out


def flat_pitch(pos: dict[str, np.ndarray]) -> dict[str, float]:
    return {s: rest_foot_pitch(pos[f"{s}_thigh"][0], pos[f"{s}_foot"][0], pos[f"{s}_toe"][0]) for s in SIDES}


def test_rest_pose_round_trip(model: mujoco.MjModel, rest: RestGeometry, config: RetargetConfig) -> None:
    pos = robot_human(rest, config)
    # The floor is where the soles are, so the root target is the pelvis' own height above them.
    floor_z = np.full(5, rest.pos_b[config.points["left_sole"]][2])
    targets = build_targets(
        pos,
        lengths=robot_lengths(rest, config),
        floor_z=floor_z,
        foot_pitch=flat_pitch(pos),
        rest=rest,
        config=config,
    )
    assert targets.scale.leg == pytest.approx(1.0)
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[7:] = 0.0
    data.qpos[2] = -floor_z[0]
    mujoco.mj_kinematics(model, data)
    for name, ref in targets.frame.items():
        p, r = frame_pose(model, data, ref)
        # Every target is where the robot's own frame is when it stands at rest with its soles on z = 0,
        # but the fists: they are laid along the forearm, and the G1's fist sits a few degrees off its
        # forearm's line at rest.
        tol = 0.025 if name.endswith("_fist") else 1e-5
        np.testing.assert_allclose(targets.pos_w[name][0], p, atol=tol, err_msg=name)
        if name in targets.rot_w:
            np.testing.assert_allclose(targets.rot_w[name][0], r, atol=1e-5, err_msg=name)


def test_limbs_take_the_robot_lengths_for_any_pose(rest: RestGeometry, config: RetargetConfig) -> None:
    rng = np.random.default_rng(0)
    T = 30
    pos = robot_human(rest, config, T)
    # Random bone directions, and a human with limbs 1.6 times the robot's.
    for k, v in pos.items():
        pos[k] = 1.6 * v + 0.2 * rng.standard_normal(v.shape)
    targets = build_targets(
        pos,
        lengths=robot_lengths(rest, config, 1.6),
        floor_z=np.zeros(T),
        foot_pitch={s: 0.0 for s in SIDES},
        rest=rest,
        config=config,
    )
    p = config.points
    assert targets.scale.leg == pytest.approx(1 / 1.6)
    for s in SIDES:
        upper = np.linalg.norm(targets.pos_w[f"{s}_elbow"] - targets.pos_w[f"{s}_fist"], axis=1)
        assert np.all(upper > 0)
        thigh = rest.length(p[f"{s}_thigh"], p[f"{s}_shin"])
        hip_to_knee = targets.pos_w[f"{s}_knee"] - (
            targets.pos_w["pelvis"]
            + np.einsum(
                "tij,j->ti", targets.rot_w["pelvis"], rest.pos_b[p[f"{s}_thigh"]] - rest.pos_b[p["pelvis"]]
            )
        )
        np.testing.assert_allclose(np.linalg.norm(hip_to_knee, axis=1), thigh, rtol=1e-9)
        # The direction is the human's own thigh direction.
        human_dir = pos[f"{s}_shin"] - pos[f"{s}_thigh"]
        cos = np.einsum("ti,ti->t", hip_to_knee, human_dir) / thigh / np.linalg.norm(human_dir, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_scale_uses_lengths_only(rest: RestGeometry, config: RetargetConfig) -> None:
    lengths = robot_lengths(rest, config, 2.0)
    lengths["left_upper_arm"] *= 1.5
    s = compute_scale(lengths, rest, config.points)
    assert s.leg == pytest.approx(0.5)
    assert s.arm_right == pytest.approx(0.5)
    assert s.arm_left < 0.5
    with pytest.raises(ValueError, match="left_thigh"):
        compute_scale({**lengths, "left_thigh": 0.0}, rest, config.points)


def test_root_travels_by_the_leg_ratio(rest: RestGeometry, config: RetargetConfig) -> None:
    T = 4
    pos = robot_human(rest, config, T)
    for k in pos:
        pos[k] = 2.0 * pos[k] + np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0], [3.0, 3.0, 0.0]])
    targets = build_targets(
        pos,
        lengths=robot_lengths(rest, config, 2.0),
        floor_z=np.zeros(T),
        foot_pitch=flat_pitch(pos),
        rest=rest,
        config=config,
    )
    travel = targets.pos_w["pelvis"][:, :2] - targets.pos_w["pelvis"][0, :2]
    np.testing.assert_allclose(travel, 0.5 * np.array([[0, 0], [1, 0], [2, 1], [3, 3]]), atol=1e-9)


def test_targets_of_a_frame_depend_on_that_frame_only(rest: RestGeometry, config: RetargetConfig) -> None:
    rng = np.random.default_rng(1)
    T = 20
    pos = {k: v + 0.05 * rng.standard_normal(v.shape) for k, v in robot_human(rest, config, T).items()}
    floor = 0.01 * rng.standard_normal(T)
    kwargs: dict[str, Any] = {
        "lengths": robot_lengths(rest, config),
        "foot_pitch": flat_pitch(pos),
        "rest": rest,
        "config": config,
    }
    full = build_targets(pos, floor_z=floor, **kwargs)
    cut = build_targets({k: v[7:] for k, v in pos.items()}, floor_z=floor[7:], **kwargs)
    for name in full.pos_w:
        np.testing.assert_array_equal(full.pos_w[name][7:], cut.pos_w[name])


def _kicking_foot(
    rest: RestGeometry, config: RetargetConfig, T: int, *, end: float, straight: bool = False
) -> dict[str, np.ndarray]:
    """The robot's rest pose as a human whose right thigh is raised in front, the knee bent by 60 degrees
    (a kick's chamber) or ``straight`` (its extension), and whose right toes point from flat (frame 0)
    to ``end`` from the shin's normal plane (last frame; pi / 2 is along the shin), 2 cm to the side of
    the shin's line."""
    pos = robot_human(rest, config, T)
    hip, knee0, ankle0 = (pos[f"right_{j}"][0].copy() for j in ("thigh", "shin", "foot"))
    thigh, shin = np.linalg.norm(knee0 - hip), np.linalg.norm(ankle0 - knee0)
    knee = hip + thigh * np.array([np.sin(0.6), 0.0, -np.cos(0.6)])
    shin_angle = 0.6 if straight else -0.45
    ankle = knee + shin * np.array([np.sin(shin_angle), 0.0, -np.cos(shin_angle)])
    shin_down = (ankle - knee) / shin
    forward = np.cross(shin_down, np.array([0.0, 1.0, 0.0]))  # normal to the shin, the toes' way
    # Angle of the foot line from the shin's normal towards the shin's line (pi / 2: along the shin).
    sweep = np.linspace(0.0, end, T)
    foot = np.cos(sweep)[:, None] * forward + np.sin(sweep)[:, None] * shin_down
    foot = foot + np.array([0.0, 0.02 / 0.12, 0.0])
    pos["right_shin"] = np.tile(knee, (T, 1))
    pos["right_foot"] = np.tile(ankle, (T, 1))
    pos["right_toe"] = ankle + 0.12 * foot / np.linalg.norm(foot, axis=1, keepdims=True)
    return pos


@pytest.mark.parametrize("straight", [False, True])
def test_a_pointed_foot_keeps_its_lateral_axis(
    rest: RestGeometry, config: RetargetConfig, straight: bool
) -> None:
    """As the toes pass the shin's line, the plane of foot and shin turns half a turn about the foot line
    within a few frames; the sole target may not follow it (the IK would turn the leg at the hip to),
    whether the knee is bent (its hinge steadies the foot) or straight (the pelvis does)."""
    T = 60
    pos = _kicking_foot(rest, config, T, end=np.pi / 2 + 0.2, straight=straight)
    targets = build_targets(
        pos,
        lengths=robot_lengths(rest, config),
        floor_z=np.zeros(T),
        foot_pitch=flat_pitch(robot_human(rest, config)),
        rest=rest,
        config=config,
    )
    lateral = targets.rot_w["right_sole"][:, :, 1]
    # The sweep turns the foot by 0.03 rad a frame; its lateral axis may turn little more than that.
    step = np.arccos(np.clip(np.sum(lateral[1:] * lateral[:-1], axis=1), -1.0, 1.0))
    assert step.max() < 0.1, step.max()
    # And it stays the knee's hinge axis, the robot's lateral (left) direction, to within 30 degrees.
    assert np.all(lateral[:, 1] > np.cos(np.radians(30))), lateral[:, 1].min()


def test_sole_targets_keep_within_the_ankle_range(rest: RestGeometry, config: RetargetConfig) -> None:
    T = 30
    pos = _kicking_foot(rest, config, T, end=1.3)
    kwargs: dict[str, Any] = {
        "lengths": robot_lengths(rest, config),
        "floor_z": np.zeros(T),
        "foot_pitch": flat_pitch(robot_human(rest, config)),
        "rest": rest,
        "config": config,
    }
    free = build_targets(pos, **kwargs)
    kept = build_targets(pos, ankle_pitch_range={"left": (-0.8, 0.5), "right": (-0.8, 0.5)}, **kwargs)
    # The sole's pitch about the hinge, relative to the shin, less its flat value: the ankle's angle.
    shin_up = pos["right_shin"] - pos["right_foot"]
    shin_up /= np.linalg.norm(shin_up, axis=1, keepdims=True)

    def ankle(t: Any) -> np.ndarray:
        x = t.rot_w["right_sole"][:, :, 0]
        return np.arcsin(np.clip(-np.sum(x * shin_up, axis=1), -1.0, 1.0))

    assert ankle(free).max() > 1.0  # the human foot is pointed far past the G1's 0.52 rad
    # Exact within the range; beyond it within 0.02 rad, as the lateral axis that the pitch turns about
    # leans from the hinge a little where the toes are 2 cm to the side of the shin.
    inside = ankle(free) < 0.5
    np.testing.assert_allclose(ankle(kept)[inside], ankle(free)[inside], atol=1e-9)
    np.testing.assert_allclose(ankle(kept)[~inside], 0.5, atol=0.02)
    np.testing.assert_array_equal(free.rot_w["left_sole"], kept.rot_w["left_sole"])


def test_segment_frames_follow_the_points() -> None:
    R = Rotation.random(10, random_state=3).as_matrix()
    # A frame built from rotated points is the rotated frame (the construction is equivariant).
    y, z = np.array([0.0, 1.0, 0.2]), np.array([0.1, 0.0, 1.0])
    base = frames.frame_from_yz(y, z)
    rotated = frames.frame_from_yz(R @ y, R @ z)
    np.testing.assert_allclose(rotated, R @ base, atol=1e-12)
    np.testing.assert_allclose(base @ base.T, np.eye(3), atol=1e-12)
    heading = frames.yaw_only(R)
    np.testing.assert_allclose(heading[:, :, 2], np.tile([0.0, 0.0, 1.0], (10, 1)), atol=1e-12)
    # The heading keeps the direction of the x axis on the floor.
    x = R[:, :, 0].copy()
    x[:, 2] = 0.0
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    np.testing.assert_allclose(heading[:, :, 0], x, atol=1e-12)


def test_missing_joints_are_named(rest: RestGeometry, config: RetargetConfig) -> None:
    pos = robot_human(rest, config)
    del pos["left_toe"]
    with pytest.raises(ValueError, match="left_toe"):
        build_targets(
            pos,
            lengths=robot_lengths(rest, config),
            floor_z=np.zeros(5),
            foot_pitch={},
            rest=rest,
            config=config,
        )
    assert "left_toe" in REQUIRED_HUMAN
