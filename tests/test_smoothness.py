"""Smoothness metrics, the validator's chatter check, and the retargeter's output on fast motion.

The chatter of issue 18: near a singular pose (a stretched knee under a locked sole, a shoulder with the
elbow straight) the nearly undamped Gauss-Newton steps of the IK swung to the trust region's edge and back,
and each frame stopped somewhere on that swing. The fix is a second IK pass pulled towards the first
pass's solution smoothed in time (``pipeline.solve_smoothed``); a pull towards each frame's own history
would smooth as well, but would keep a trimmed copy of a clip on whatever arm branch it started on, so
trim invariance is tested beside smoothness.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robostriker.retarget.config import RetargetConfig, load_config
from robostriker.retarget.ik.pipeline import retarget_human
from robostriker.retarget.ik.targets import SIDES
from robostriker.retarget.library.validate import validate_clip
from robostriker.retarget.library.validate_config import ValidationConfig
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos
from robostriker.retarget.smoothness import joint_smoothness
from tests.test_ik import human_input, max_body_distance, rest_points, robot_human

JOINTS = g1_constants.JOINT_NAMES

#: The pelvis stands this much higher than the straight legs reach [m].
LIFT = 0.01


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return g1_model.load_model(scene=True)


def test_parabola_has_its_acceleration_and_no_chatter() -> None:
    fps = 50.0
    t = np.arange(100) / fps
    q = np.zeros((100, 3))
    q[:, 0] = 0.5 * 30.0 * t**2  # 30 rad/s^2
    s = joint_smoothness(q, fps=fps)
    assert s.peak_acceleration == pytest.approx(30.0, rel=1e-9)
    assert s.chatter_fraction == 0.0 and s.chatter_run_s == 0.0 and s.chatter_joint == -1


def test_alternating_chatter_is_counted_and_its_run_measured() -> None:
    fps, T = 50.0, 200
    q = np.zeros((T, 4))
    # +-0.05 rad from frame to frame for 1 s on joint 2: second differences of +-0.2 rad (500 rad/s^2).
    q[50:100, 2] = 0.05 * (-1.0) ** np.arange(50)
    s = joint_smoothness(q, fps=fps)
    assert s.chatter_joint == 2
    assert s.chatter_run_s == pytest.approx(1.0, abs=2 / fps)
    # Every second difference inside the burst pairs with the next; count them by hand.
    a = np.diff(q[:, 2], 2) * fps**2
    pairs = np.sum((a[1:] * a[:-1] < 0) & (np.abs(a[1:]) > 200) & (np.abs(a[:-1]) > 200))
    assert s.chatter_fraction == pytest.approx(pairs / ((T - 2) * 4))
    # Central differences (np.gradient twice) hide it almost entirely; the plain ones do not.
    central = np.abs(np.gradient(np.gradient(q[:, 2]))) * fps**2
    assert np.percentile(central[55:95], 50) < 0.5 * np.percentile(np.abs(a[55:95]), 50)


def test_velocity_limit_frames_are_counted() -> None:
    fps = 100.0
    q = np.zeros((10, 2))
    q[:, 1] = np.arange(10) * 0.2  # 20 rad/s
    s = joint_smoothness(q, fps=fps, velocity_limits=[10.0, 20.0])
    assert s.frames_at_velocity_limit == 9
    with pytest.raises(ValueError, match="velocity_limits"):
        joint_smoothness(q, fps=fps, velocity_limits=[1.0])
    with pytest.raises(ValueError, match="joint_pos"):
        joint_smoothness(q[:3], fps=fps)


def _clip_with_knee_chatter(model: mujoco.MjModel, *, chatter: bool):
    fps, T = 50.0, 250
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    t = np.arange(T) / fps
    # A slow, smooth arm swing, so that the clip is not trivially still.
    qpos[:, 7 + JOINTS.index("left_shoulder_pitch_joint")] += 0.3 * np.sin(2 * np.pi * 0.5 * t)
    if chatter:
        knee = 7 + JOINTS.index("right_knee_joint")
        qpos[100:150, knee] += 0.05 * (-1.0) ** np.arange(50)
    return clip_from_qpos(model, qpos, fps=fps, contacts=np.ones((T, 2), dtype=bool))


def test_validate_fails_one_second_of_knee_chatter_and_passes_without(model: mujoco.MjModel) -> None:
    config = ValidationConfig()
    bad = validate_clip(_clip_with_knee_chatter(model, chatter=True), config=config, name="bad")
    good = validate_clip(_clip_with_knee_chatter(model, chatter=False), config=config, name="good")
    assert bad.check("chatter").status == "fail"
    assert "right_knee_joint" in bad.check("chatter").detail
    assert good.check("chatter").status == "pass"


def _punching_boxer(model: mujoco.MjModel, config: RetargetConfig, fps: float, seconds: float):
    """A boxer on straight legs, the pelvis bobbing by 5 mm, throwing straight punches at full
    extension, alternating arms three times a second, with the fist turned over as it lands."""
    points = rest_points(model, config)
    T = int(seconds * fps)
    pos = robot_human(points, T, fps=fps)
    t = np.arange(T) / fps
    pos["pelvis"] = pos["pelvis"] + np.outer(LIFT + 0.005 * np.sin(2 * np.pi * 1.3 * t), [0.0, 0.0, 1.0])
    for name in ("spine", "neck", "left_upper_arm", "right_upper_arm"):
        pos[name] = pos[name] + (pos["pelvis"] - points["pelvis"])
    for k, s in enumerate(SIDES):
        shoulder = pos[f"{s}_upper_arm"]
        upper = np.linalg.norm(points[f"{s}_forearm"] - points[f"{s}_upper_arm"])
        fore = np.linalg.norm(points[f"{s}_hand"] - points[f"{s}_forearm"])
        # Extension 0 (guard: elbow down, fist at the chin) to 1 (arm straight forward), smooth in time.
        phase = 2 * np.pi * 1.5 * t + np.pi * k
        ext = 0.5 - 0.5 * np.cos(phase)
        side = 1.0 if s == "left" else -1.0
        guard_u = np.array([0.3, 0.0, -1.0]) / np.linalg.norm([0.3, 0.0, -1.0])
        guard_f = np.array([0.75, -0.15 * side, 0.65]) / np.linalg.norm([0.75, -0.15 * side, 0.65])
        reach = np.array([1.0, -0.1 * side, 0.0]) / np.linalg.norm([1.0, -0.1 * side, 0.0])
        u = (1 - ext)[:, None] * guard_u + ext[:, None] * reach
        f = (1 - ext)[:, None] * guard_f + ext[:, None] * reach
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        f /= np.linalg.norm(f, axis=1, keepdims=True)
        pos[f"{s}_forearm"] = shoulder + upper * u
        pos[f"{s}_hand"] = pos[f"{s}_forearm"] + fore * f
    return human_input(pos, points, fps=fps)


@pytest.mark.parametrize("fps", [50.0, 120.0])
def test_fast_punches_on_straight_legs_do_not_chatter(model: mujoco.MjModel, fps: float) -> None:
    config = load_config()
    config = replace(config, post=replace(config.post, fps=fps))
    human = _punching_boxer(model, config, fps, 4.0)
    result = retarget_human(human, config=config, model=model)
    s = joint_smoothness(result.clip.joint_pos[int(fps) :], fps=fps)
    assert s.chatter_fraction < 0.002, s
    assert s.chatter_run_s < 0.05, s
    assert result.metrics["fist_error_median_m"] < 0.03


def test_real_walk_does_not_chatter(model: mujoco.MjModel, shared_mocap: Path) -> None:
    """Bandai's walk at 50 Hz: the stance knee stretched to its reach and past straight, and the old
    solver (damping 1e-3, no smoothness cost, the knee free to bend backwards) left 0.62% of its entries
    chattering, with a 0.1 s run on the left knee; the fixed solver leaves none."""
    from robostriker.mocap.load import load_motion
    from robostriker.retarget.ik.human import human_input_from_clip

    path = shared_mocap / "bandai" / "walk_normal_001.bvh"
    if not path.is_file():
        pytest.skip(f"{path.name} is not in ../shared/mocap")
    clip = load_motion(path)
    config = load_config(family=clip.skeleton_map.family)
    result = retarget_human(
        human_input_from_clip(clip, fps=config.post.fps, resample_method=config.post.resample),
        config=config,
        model=model,
    )
    s = joint_smoothness(result.clip.joint_pos, fps=result.clip.fps)
    assert s.chatter_fraction < 0.002, s
    assert s.chatter_run_s <= 0.04, s


def test_real_kick_stays_trim_invariant(model: mujoco.MjModel, shared_mocap: Path) -> None:
    """Bandai's kick with its first 3 s cut: 3.5 s after the cut every body agrees with the full clip's
    within 1 mm. A smoothness pull towards each frame's own history broke this by 211 mm; a foot frame
    that spun about the kicking foot's pointed toes flipped the hip onto its other solution for 5 s
    (347 mm); a floor estimate whose running sum carried rounding from the clip's start let a one-frame
    tie of the QP come out 4 mm apart."""
    from robostriker.mocap.load import load_motion
    from robostriker.retarget.ik.human import human_input_from_clip

    path = shared_mocap / "bandai" / "kick_normal_001.bvh"
    if not path.is_file():
        pytest.skip(f"{path.name} is not in ../shared/mocap")
    clip = load_motion(path)
    config = load_config(family=clip.skeleton_map.family)
    human = human_input_from_clip(clip, fps=config.post.fps, resample_method=config.post.resample)
    cut, settle = round(3.0 * human.fps), round(3.5 * human.fps)
    short = replace(human, pos_w={k: v[cut:] for k, v in human.pos_w.items()})
    full_q = retarget_human(human, config=config, model=model).qpos_source_rate[cut + settle :]
    short_q = retarget_human(short, config=config, model=model).qpos_source_rate[settle:]
    assert max_body_distance(model, full_q, short_q) < 1e-3


def test_a_reference_of_the_wrong_length_is_refused(model: mujoco.MjModel) -> None:
    from robostriker.retarget.ik.mink_solver import MinkRetargeter
    from robostriker.retarget.ik.pipeline import FLOOR_GEOM, velocity_limits
    from robostriker.retarget.ik.targets import TargetSet

    config = load_config()
    human = _punching_boxer(model, config, 50.0, 0.2)
    result = retarget_human(human, config=config, model=model)
    solver = MinkRetargeter(
        model,
        weights=config.tasks,
        frame=result.targets.frame,
        config=config.solver,
        velocity_limits=velocity_limits(),
        frame_period=0.02,
        floor_geom=FLOOR_GEOM,
    )
    assert isinstance(result.targets, TargetSet)
    with pytest.raises(ValueError, match="reference: expected one configuration per frame"):
        solver.solve(
            result.targets, q_init=result.qpos_source_rate[0], reference=result.qpos_source_rate[:-1]
        )


def test_a_stronger_fist_weight_in_the_smoothing_pass_keeps_the_fists_on_target(
    model: mujoco.MjModel,
) -> None:
    """The smoothing pass pulls the arms towards a blurred copy of the punches, which pulls the fists
    short; doubling the fists' weight in that pass (the default) brings them closer to their targets
    without bringing the chatter back."""
    config = load_config()
    human = _punching_boxer(model, config, 50.0, 3.0)
    plain = replace(config, solver=replace(config.solver, smooth_target_scales=()))
    fist_plain = retarget_human(human, config=plain, model=model).metrics["fist_error_median_m"]
    result = retarget_human(human, config=config, model=model)
    assert result.metrics["fist_error_median_m"] < 0.85 * fist_plain
    s = joint_smoothness(result.clip.joint_pos[50:], fps=50.0)
    assert s.chatter_fraction < 0.002, s


def test_smoothing_target_scales_multiply_the_named_targets_only() -> None:
    from robostriker.retarget.ik.pipeline import smoothing_cost_scale
    from robostriker.retarget.ik.targets import TargetSet

    T = 4
    targets = TargetSet(
        pos_w={n: np.zeros((T, 3)) for n in ("pelvis", "left_fist", "right_fist", "left_sole")},
        rot_w={},
        frame={},
        scale=None,  # type: ignore[arg-type]
    )
    held = np.array([1.0, np.inf, 2.0, 1.0])
    out = smoothing_cost_scale(targets, {"left_sole": held}, ("*_fist=2.0", "right_fist=3"))
    np.testing.assert_array_equal(out["left_fist"], np.full(T, 2.0))
    np.testing.assert_array_equal(out["right_fist"], np.full(T, 3.0))
    np.testing.assert_array_equal(out["left_sole"], held)
    assert "pelvis" not in out
    with pytest.raises(ValueError, match=re.escape("'*_hand' names no target; targets: pelvis, left_fist")):
        smoothing_cost_scale(targets, {}, ("*_hand=2",))
    for bad in ("left_fist", "left_fist=0", "left_fist=inf", "left_fist=x"):
        with pytest.raises(ValueError, match="expected 'PATTERN=FACTOR' with a finite factor > 0"):
            smoothing_cost_scale(targets, {}, (bad,))
