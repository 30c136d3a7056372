"""Tracking environment logic: reference lookup, rewards, terminations and the action mapping."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.retarget.clip import RobotClip, save_clip
from robostriker.retarget.library.store import init_library
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos, robot_body_names
from robostriker.skills.tracker.reference import ReferenceMotion, RobotState
from robostriker.skills.tracker.tracking import (
    ActionConfig,
    TerminationConfig,
    TrackingRewardConfig,
    error_metrics,
    joint_limit_violation,
    pd_targets,
    regularisation_penalty,
    soft_joint_limits,
    terminations,
    time_out,
    tracking_reward,
)


def make_clip(T: int, fps: float, *, sway: float = 0.3) -> RobotClip:
    """A walk forward with a waving joint, made by forward kinematics of the project's model."""
    model = g1_model.load_model(scene=False)
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    qpos[:, 0] = np.linspace(0.0, 0.2, T)
    qpos[:, 7 + 3] += sway * np.sin(np.linspace(0, np.pi, T))
    return clip_from_qpos(
        model,
        qpos,
        fps=fps,
        contacts=np.ones((T, 2), dtype=bool),
        provenance={"source": {"path": "synthetic"}},
    )


@pytest.fixture(scope="module")
def reference() -> ReferenceMotion:
    return ReferenceMotion([make_clip(12, 50.0), make_clip(7, 50.0, sway=0.5)], names=["a", "b"])


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("lib")
    src = tmp_path_factory.mktemp("src")
    save_clip(make_clip(12, 50.0), src / "walk.npz")
    # 100 Hz over 0.2 s: resampled to 11 frames at 50 Hz.
    save_clip(make_clip(21, 100.0), src / "fast.npz")
    lib = init_library(root)
    lib.add([src / "walk.npz", src / "fast.npz"], tags=["move"], validate=False)
    lib.release("v0.1.0", "m")
    return root


def batch(ref: ReferenceMotion, clip: list[int], frame: list[int]) -> RobotState:
    return ref.state(np.array(clip), np.array(frame))


# Reference lookup.


def test_window_clamps_at_the_clip_end(reference: ReferenceMotion) -> None:
    clip, frame = np.array([0, 1, 1, 0]), np.array([0, 4, 6, 10])
    win = reference.window(clip, frame, steps=3)
    assert win.body_pos_w.shape == (4, 4, len(reference.body_names), 3)
    rows = reference.rows(clip, frame, steps=3)
    # Clip b has 7 frames (rows 12..18): frame 4 sees 4, 5, 6, 6; frame 6 sees 6 four times.
    np.testing.assert_array_equal(rows[1], [16, 17, 18, 18])
    np.testing.assert_array_equal(rows[2], [18, 18, 18, 18])
    np.testing.assert_array_equal(rows[3], [10, 11, 11, 11])
    np.testing.assert_array_equal(rows[0], [0, 1, 2, 3])
    # The looked-up values are the clip's own frames.
    b = make_clip(7, 50.0, sway=0.5)
    np.testing.assert_array_equal(win.joint_pos[1], b.joint_pos[[4, 5, 6, 6]])
    np.testing.assert_array_equal(win.body_quat_w[2, 3], b.body_quat_w[6])
    assert reference.at_end(clip, frame).tolist() == [False, False, True, False]


def test_lookup_refuses_bad_indices(reference: ReferenceMotion) -> None:
    with pytest.raises(ValueError, match="clip"):
        reference.state(np.array([2]), np.array([0]))
    with pytest.raises(ValueError, match="frame"):
        reference.state(np.array([0]), np.array([-1]))


def test_sample_starts_cover_every_clip_and_avoid_last_frames(reference: ReferenceMotion) -> None:
    clip, frame = reference.sample_starts(np.random.default_rng(0), 4000)
    assert set(clip.tolist()) == {0, 1}
    assert np.all(frame >= 0) and np.all(frame < reference.lengths[clip] - 1)
    # Starts are uniform over usable frames: 11 of clip a, 6 of clip b.
    assert abs(np.mean(clip == 0) - 11 / 17) < 0.03
    assert len({(int(c), int(f)) for c, f in zip(clip, frame, strict=True)}) == 17


def test_library_release_loads_and_resamples(library: Path) -> None:
    ref = ReferenceMotion.from_library(library, version="v0.1.0")
    assert ref.names == ("fast", "walk") and ref.fps == 50.0
    np.testing.assert_array_equal(ref.lengths, [11, 12])
    # The 100 Hz clip at 50 Hz is every other frame of the original configurations.
    src = make_clip(21, 100.0)
    fast = ref.window(np.array([0]), np.array([0]), steps=10)
    np.testing.assert_allclose(fast.root_pos[0], src.root_pos[::2], atol=1e-12)
    np.testing.assert_allclose(fast.joint_pos[0], src.joint_pos[::2], atol=1e-12)
    np.testing.assert_allclose(fast.body_pos_w[0], src.body_pos_w[::2], atol=1e-9)
    # Velocities are recomputed at the new rate: the root moves 0.2 m in 0.2 s.
    np.testing.assert_allclose(fast.body_lin_vel_w[0, 3:8, 0, 0], 1.0, atol=1e-9)
    only = ReferenceMotion.from_library(library, version="v0.1.0", names=["walk"], dtype=np.float32)
    assert only.names == ("walk",) and only.frames.body_pos_w.dtype == np.float32


def test_unknown_release_clip_or_tag_is_a_clear_error(library: Path) -> None:
    with pytest.raises(InputError, match=r"no release v9\.9\.9 \(releases: v0\.1\.0\)"):
        ReferenceMotion.from_library(library, version="v9.9.9")
    with pytest.raises(InputError, match=r"no clip 'jump'.*clips: fast, walk"):
        ReferenceMotion.from_library(library, version="v0.1.0", names=["jump"])
    with pytest.raises(InputError, match=r"tags strike \(tags: move\)"):
        ReferenceMotion.from_library(library, version="v0.1.0", tags=["strike"])


# Rewards.


def test_body_names_match_the_model() -> None:
    assert robot_body_names(g1_model.load_model(scene=False)) == g1_constants.BODY_NAMES


def test_exact_tracking_earns_the_sum_of_the_weights(reference: ReferenceMotion) -> None:
    cfg = TrackingRewardConfig()
    ref = batch(reference, [0, 1, 0], [0, 3, 11])
    total, terms = tracking_reward(ref, ref, cfg)
    assert cfg.max_tracking_reward == pytest.approx(5.0)
    np.testing.assert_allclose(total, 5.0, atol=1e-12)
    assert set(terms) == {"root_pos", "root_ori", "body_pos", "body_ori", "body_lin_vel", "body_ang_vel"}


def _perturbed(ref: RobotState, name: str, size: float) -> RobotState:
    """The reference with one quantity off by ``size`` (a length, an angle or a speed)."""
    n, nb = ref.body_pos_w.shape[:2]
    if name == "root_pos":
        # Moving the root and every body with it leaves the root-relative poses exact.
        d = np.array([size, 0.0, 0.0])
        return replace(ref, root_pos=ref.root_pos + d, body_pos_w=ref.body_pos_w + d)
    if name == "root_ori":
        # Yaw the root alone about its own origin: body poses are unchanged in the world, so only the
        # root orientation and the root-relative terms could move; the test checks the root term only.
        q = rot.from_euler("z", np.full((n, 1), size))
        return replace(ref, root_quat=rot.mul(q, ref.root_quat))
    if name == "body_pos":
        return replace(
            ref, body_pos_w=ref.body_pos_w + np.array([0.0, 0.0, size]) * (np.arange(nb) == 5)[:, None]
        )
    if name == "body_ori":
        q = rot.from_euler("x", (np.full((n, nb), size) * (np.arange(nb) == 5))[..., None])
        return replace(ref, body_quat_w=rot.mul(q, ref.body_quat_w))
    if name == "body_lin_vel":
        return replace(ref, body_lin_vel_w=ref.body_lin_vel_w + np.array([0.0, size, 0.0]))
    if name == "body_ang_vel":
        return replace(ref, body_ang_vel_w=ref.body_ang_vel_w + np.array([size, 0.0, 0.0]))
    raise AssertionError(name)


@pytest.mark.parametrize(
    "name", ["root_pos", "root_ori", "body_pos", "body_ori", "body_lin_vel", "body_ang_vel"]
)
def test_each_term_falls_as_its_error_grows(reference: ReferenceMotion, name: str) -> None:
    """The earlier root form: pelvis terms, and body terms in the full root frame over all 30 bodies."""
    cfg = TrackingRewardConfig(form="root")
    ref = batch(reference, [0, 1], [2, 5])
    sizes = [0.0, 0.05, 0.1, 0.2, 0.4, 0.8]
    values = np.array([tracking_reward(_perturbed(ref, name, s), ref, cfg)[1][name] for s in sizes])
    assert np.all(np.diff(values, axis=0) < 0), values
    term = cfg.terms[name]
    np.testing.assert_allclose(values[0], term.weight)
    if name in ("root_pos", "body_lin_vel", "body_ang_vel", "root_ori"):
        # One error of size s on the root, or the same offset on every body: exp(-s^2 / sigma^2).
        np.testing.assert_allclose(values[3], term.weight * np.exp(-(0.2**2) / term.sigma**2), rtol=1e-9)
    else:
        # One body of B off by s: the mean squared error is s^2 / B.
        nb = ref.body_pos_w.shape[1]
        np.testing.assert_allclose(values[3], term.weight * np.exp(-(0.2**2) / nb / term.sigma**2), rtol=1e-9)
    if name == "root_pos":
        # The other terms stay at their maximum: only the perturbed quantity is judged.
        _, terms = tracking_reward(_perturbed(ref, name, 0.4), ref, cfg)
        for other in ("body_pos", "body_ori", "body_lin_vel", "body_ang_vel", "root_ori"):
            np.testing.assert_allclose(terms[other], cfg.terms[other].weight, atol=1e-12)


def test_error_metrics_measure_a_shifted_root_and_a_moved_body_in_metres(reference: ReferenceMotion) -> None:
    ref = batch(reference, [0, 1], [2, 5])
    shifted = _perturbed(ref, "root_pos", 0.2)
    m = error_metrics(shifted, ref)
    np.testing.assert_allclose(m["root_pos_w"], 0.2, rtol=1e-12)
    np.testing.assert_allclose(m["body_pos_w"], 0.2, rtol=1e-12)
    np.testing.assert_allclose(m["body_pos_rel"], 0.0, atol=1e-12)
    np.testing.assert_allclose(m["joint"], 0.0, atol=1e-12)
    # One body of B lifted by 0.2 m: its distance averaged over the bodies, global and root-relative.
    moved = _perturbed(ref, "body_pos", 0.2)
    m = error_metrics(moved, ref)
    nb = ref.body_pos_w.shape[1]
    np.testing.assert_allclose(m["root_pos_w"], 0.0, atol=1e-12)
    np.testing.assert_allclose(m["body_pos_w"], 0.2 / nb, rtol=1e-12)
    np.testing.assert_allclose(m["body_pos_rel"], 0.2 / nb, rtol=1e-9)


def test_a_tighter_sigma_penalises_the_same_error_more(reference: ReferenceMotion) -> None:
    paper = TrackingRewardConfig()
    tight = paper.with_sigmas({"root_pos": 0.1})
    assert tight.root_pos.weight == paper.root_pos.weight and tight.root_pos.sigma == 0.1
    assert tight.body_pos == paper.body_pos
    ref = batch(reference, [0, 1], [2, 5])
    off = _perturbed(ref, "root_pos", 0.05)
    loose_term = tracking_reward(off, ref, paper)[1]["root_pos"]
    tight_term = tracking_reward(off, ref, tight)[1]["root_pos"]
    np.testing.assert_allclose(tight_term, 0.5 * np.exp(-(0.05**2) / 0.1**2), rtol=1e-9)
    assert np.all(tight_term < loose_term)
    with pytest.raises(ValueError, match=r"root_pz.*expected one of root_pos, root_ori"):
        paper.with_sigmas({"root_pz": 0.1})
    with pytest.raises(ValueError, match="sigma: expected a positive"):
        paper.with_sigmas({"root_pos": 0.0})


def test_regularisation_is_zero_at_rest_and_grows_with_excursion() -> None:
    cfg = TrackingRewardConfig()
    a = np.zeros((2, 29))
    default = np.tile(ActionConfig().default_joint_pos, (2, 1))
    total, terms = regularisation_penalty(a, a, default, cfg)
    assert set(terms) == {"action_rate", "joint_limit", "self_collision", "ground_contact"}
    np.testing.assert_array_equal(total, 0.0)
    contacts = regularisation_penalty(
        a, a, default, cfg, self_contacts=np.array([0.0, 2.0]), ground_contacts=np.array([3.0, 0.0])
    )[0]
    np.testing.assert_allclose(contacts, [3.0 * cfg.ground_contact_weight, 2.0 * cfg.self_collision_weight])
    b = a.copy()
    b[1, 3] = 0.5
    np.testing.assert_allclose(regularisation_penalty(b, a, default, cfg)[1]["action_rate"], [0.0, 0.025])
    lower, upper = soft_joint_limits(cfg.soft_limit_factor)
    q = np.tile(0.5 * (lower + upper), (3, 1))
    q[1, 3] = upper[3] + 0.1
    q[2, 0] = lower[0] - 0.2
    q[2, 5] = upper[5] + 0.05
    np.testing.assert_allclose(joint_limit_violation(q, factor=cfg.soft_limit_factor), [0.0, 0.1, 0.25])
    # Soft limits are inside the hard ones.
    hard_lo = np.array([j.lower for j in g1_constants.JOINTS])
    hard_hi = np.array([j.upper for j in g1_constants.JOINTS])
    assert np.all(lower > hard_lo) and np.all(upper < hard_hi)


# Terminations.


def test_reference_itself_never_terminates(reference: ReferenceMotion) -> None:
    ref = batch(reference, [0, 0, 1], [0, 11, 6])
    out = terminations(ref, ref)
    assert set(out) == {"base_height", "base_orientation", "extremity_height", "any"}
    for flags in out.values():
        assert not flags.any()


def test_each_termination_fires_on_its_own_condition(reference: ReferenceMotion) -> None:
    """The earlier root form: pelvis height and the full pelvis angle."""
    cfg = TerminationConfig(form="root")
    ref = batch(reference, [0, 0, 0, 0, 0], [3, 3, 3, 3, 3])
    names = g1_constants.BODY_NAMES
    wrist = names.index("right_wrist_yaw_link")
    ankle = names.index("left_ankle_roll_link")
    root_pos = ref.root_pos.copy()
    root_pos[0, 2] -= 0.26  # base too low
    root_pos[1, 2] -= 0.24  # just inside the threshold
    tilt = rot.from_euler("x", np.array([[0.0], [0.0], [0.81], [0.79], [0.0]]))
    body_pos = ref.body_pos_w.copy()
    body_pos[4, wrist, 2] += 0.3
    body_pos[3, ankle, 2] += 0.2
    state = replace(ref, root_pos=root_pos, root_quat=rot.mul(tilt, ref.root_quat), body_pos_w=body_pos)
    out = terminations(state, ref, cfg)
    assert out["base_height"].tolist() == [True, False, False, False, False]
    assert out["base_orientation"].tolist() == [False, False, True, False, False]
    assert out["extremity_height"].tolist() == [False, False, False, False, True]
    assert out["any"].tolist() == [True, False, True, False, True]
    # A height check on another body (the ankle, 0.2 m off) only fires past its threshold.
    body_pos[3, ankle, 2] += 0.1
    state = replace(state, body_pos_w=body_pos)
    assert terminations(state, ref, cfg)["extremity_height"][3]


def test_time_out_is_separate_from_failures(reference: ReferenceMotion) -> None:
    steps = np.array([0, 499, 500, 650])
    np.testing.assert_array_equal(time_out(steps), [False, False, True, True])
    np.testing.assert_array_equal(
        time_out(np.array([249, 250]), TerminationConfig(episode_length_s=5.0)), [0, 1]
    )
    # A perfectly tracking robot at the time limit has timed out without failing.
    ref = batch(reference, [0, 1, 0, 1], [0, 1, 2, 3])
    assert not terminations(ref, ref)["any"].any() and time_out(steps).any()
    assert "time_out" not in terminations(ref, ref)


def test_unknown_extremity_body_lists_the_bodies(reference: ReferenceMotion) -> None:
    ref = batch(reference, [0], [0])
    with pytest.raises(ValueError, match=r"left_hand.*not among the bodies \(pelvis"):
        terminations(ref, ref, TerminationConfig(extremity_bodies=("left_hand",)))


# Actions.


def test_pd_targets_map_zero_to_the_default_pose_and_scale_linearly() -> None:
    cfg = ActionConfig()
    zero = pd_targets(np.zeros((2, 29)), cfg)
    np.testing.assert_array_equal(zero, np.tile(cfg.default_joint_pos, (2, 1)))
    one = pd_targets(np.ones((1, 29)), cfg)
    for i, joint in enumerate(g1_constants.JOINTS):
        expected = g1_constants.DEFAULT_JOINT_POS[joint.name] + 0.25 * joint.motor.effort / cfg.stiffness[i]
        assert one[0, i] == pytest.approx(expected, rel=1e-12)
    with pytest.raises(ValueError, match="action"):
        pd_targets(np.zeros((1, 28)), cfg)


def test_batched_reward_equals_one_environment_at_a_time(reference: ReferenceMotion) -> None:
    rng = np.random.default_rng(1)
    clip, frame = reference.sample_starts(rng, 6)
    ref = reference.state(clip, frame)
    noisy = replace(
        ref,
        root_pos=ref.root_pos + 0.05 * rng.standard_normal(ref.root_pos.shape),
        body_pos_w=ref.body_pos_w + 0.05 * rng.standard_normal(ref.body_pos_w.shape),
        body_ang_vel_w=ref.body_ang_vel_w + rng.standard_normal(ref.body_ang_vel_w.shape),
    )
    total, _ = tracking_reward(noisy, ref)
    for i in range(6):
        one = RobotState(**{k: v[i : i + 1] for k, v in vars(noisy).items()})
        one_ref = RobotState(**{k: v[i : i + 1] for k, v in vars(ref).items()})
        assert tracking_reward(one, one_ref)[0][0] == pytest.approx(total[i], rel=1e-12)
    assert np.all((total > 0) & (total < TrackingRewardConfig().max_tracking_reward))
