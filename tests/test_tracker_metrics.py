"""mjlab-comparable tracking figures on built trajectories whose errors are known: the anchor-aligned
reward and its body set, mjlab's terminations, the evaluation's 14-body and end-effector errors, full-clip
success, the observation split of the actor without state estimation, and old runs' settings."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills.tracker import observations as obs_mod
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.evaluate import full_clip_episodes
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion, RobotState
from robostriker.skills.tracker.sampling import AdaptiveSamplingConfig
from robostriker.skills.tracker.tracking import (
    END_EFFECTORS,
    MJLAB_TRACKED_BODIES,
    TerminationConfig,
    TrackingRewardConfig,
    error_metrics,
    terminations,
    tracking_errors,
    tracking_reward,
)
from robostriker.skills.tracker.train import read_config

sys.path.insert(0, str(Path(__file__).parent))
from test_tracker_env import punch_clip

TORSO = c.BODY_NAMES.index("torso_link")
NO_DR = DomainRandomizationConfig(enabled=False)


@pytest.fixture(scope="module")
def reference() -> ReferenceMotion:
    return ReferenceMotion([punch_clip(1.0)], names=["raise"])


@pytest.fixture(scope="module")
def ref(reference: ReferenceMotion) -> RobotState:
    """Three frames of the clip: standing, arm half raised, arm raised."""
    return reference.state(np.zeros(3, dtype=np.int64), np.array([0, 12, 25]))


def moved(
    state: RobotState, *, quat: np.ndarray | None = None, shift: np.ndarray | None = None
) -> RobotState:
    """The whole robot turned by ``quat`` about its torso origin, then moved by ``shift`` [m]."""
    n = state.root_pos.shape[0]
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if quat is None else np.broadcast_to(quat, (n, 4))
    d = np.zeros(3) if shift is None else shift
    pivot = state.body_pos_w[:, TORSO]
    body_pos = pivot[:, None] + rot.rotate(q[:, None], state.body_pos_w - pivot[:, None]) + d
    root_pos = pivot + rot.rotate(q, state.root_pos - pivot) + d
    return replace(
        state,
        root_pos=root_pos,
        root_quat=rot.mul(q, state.root_quat),
        body_pos_w=body_pos,
        body_quat_w=rot.mul(q[:, None], state.body_quat_w),
    )


def with_bodies_offset(state: RobotState, names: tuple[str, ...], offset: np.ndarray) -> RobotState:
    idx = [c.BODY_NAMES.index(n) for n in names]
    body_pos = state.body_pos_w.copy()
    body_pos[:, idx] += offset
    return replace(state, body_pos_w=body_pos)


# The mjlab form of the reward.


def test_heading_and_horizontal_drift_cost_the_anchor_terms_only(ref: RobotState) -> None:
    drift = moved(ref, quat=rot.from_euler("z", np.array([0.7])), shift=np.array([0.3, -0.2, 0.0]))
    e = tracking_errors(drift, ref, form="mjlab")
    np.testing.assert_allclose(e["body_pos"], 0.0, atol=1e-20)
    np.testing.assert_allclose(e["body_ori"], 0.0, atol=1e-20)
    np.testing.assert_allclose(e["root_pos"], 0.3**2 + 0.2**2, rtol=1e-12)
    np.testing.assert_allclose(e["root_ori"], 0.7**2, rtol=1e-9)


def test_sinking_and_tilting_cost_the_body_terms_in_mjlab_form_but_not_in_the_root_frame(
    ref: RobotState,
) -> None:
    low = moved(ref, shift=np.array([0.0, 0.0, -0.1]))
    e = tracking_errors(low, ref, form="mjlab")
    # Every tracked body 0.1 m below its reference, which keeps its own height.
    np.testing.assert_allclose(e["body_pos"], 0.01, rtol=1e-12)
    _, terms = tracking_reward(low, ref, TrackingRewardConfig())
    np.testing.assert_allclose(terms["body_pos"], np.exp(-0.01 / 0.3**2), rtol=1e-12)
    np.testing.assert_allclose(tracking_errors(low, ref, form="root")["body_pos"], 0.0, atol=1e-20)

    tilted = moved(ref, quat=rot.from_euler("y", np.array([0.3])))
    e = tracking_errors(tilted, ref, form="mjlab")
    np.testing.assert_allclose(e["body_ori"], 0.3**2, rtol=1e-9)
    assert np.all(e["body_pos"] > 1e-3)
    root = tracking_errors(tilted, ref, form="root")
    np.testing.assert_allclose(root["body_ori"], 0.0, atol=1e-20)
    np.testing.assert_allclose(root["body_pos"], 0.0, atol=1e-20)


def test_the_body_terms_average_over_mjlabs_14_bodies(ref: RobotState) -> None:
    assert len(MJLAB_TRACKED_BODIES) == 14 and set(END_EFFECTORS) <= set(MJLAB_TRACKED_BODIES)
    wrist = with_bodies_offset(ref, ("left_wrist_yaw_link",), np.array([0.2, 0.0, 0.0]))
    np.testing.assert_allclose(tracking_errors(wrist, ref, form="mjlab")["body_pos"], 0.04 / 14, rtol=1e-12)
    np.testing.assert_allclose(tracking_errors(wrist, ref, form="root")["body_pos"], 0.04 / 30, rtol=1e-12)
    # A body outside the set costs nothing in the mjlab form.
    pitch = with_bodies_offset(ref, ("left_wrist_pitch_link",), np.array([0.2, 0.0, 0.0]))
    np.testing.assert_allclose(tracking_errors(pitch, ref, form="mjlab")["body_pos"], 0.0, atol=1e-20)
    faster = replace(ref, body_lin_vel_w=ref.body_lin_vel_w + np.array([0.0, 0.5, 0.0]))
    np.testing.assert_allclose(tracking_errors(faster, ref, form="mjlab")["body_lin_vel"], 0.25, rtol=1e-12)


def test_the_default_reward_and_terminations_are_mjlabs() -> None:
    assert TrackingRewardConfig().form == "mjlab" and TerminationConfig().form == "mjlab"
    with pytest.raises(ValueError, match=r"form: expected one of mjlab, root, got 'pelvis'"):
        TrackingRewardConfig(form="pelvis")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="form: expected one of mjlab, root"):
        TerminationConfig(form="x")  # type: ignore[arg-type]


# mjlab's terminations.


def test_a_heading_drift_is_no_failure_in_mjlab_form(ref: RobotState) -> None:
    turned = moved(ref, quat=rot.from_euler("z", np.array([np.pi / 2])))
    assert not terminations(turned, ref)["any"].any()
    assert terminations(turned, ref, TerminationConfig(form="root"))["base_orientation"].all()


def test_mjlab_terminations_fire_on_torso_tilt_and_height(ref: RobotState) -> None:
    # |cos(tilt) - 1| against 0.8: 80 degrees is past it (0.83), 75 degrees not (0.74).
    for degrees, fails in ((80.0, True), (75.0, False)):
        tilted = replace(
            ref,
            body_quat_w=ref.body_quat_w.copy(),
        )
        tilted.body_quat_w[:, TORSO] = rot.mul(
            rot.from_euler("x", np.full((3, 1), np.radians(degrees))), ref.body_quat_w[:, TORSO]
        )
        out = terminations(tilted, ref)
        assert out["base_orientation"].tolist() == [fails] * 3, degrees
    low_torso = ref.body_pos_w.copy()
    low_torso[:, TORSO, 2] -= 0.26
    assert terminations(replace(ref, body_pos_w=low_torso), ref)["base_height"].all()
    # The pelvis alone is not the anchor: lowering only the root position ends nothing in mjlab form.
    low_root = replace(ref, root_pos=ref.root_pos - np.array([0.0, 0.0, 0.3]))
    assert not terminations(low_root, ref)["any"].any()
    assert terminations(low_root, ref, TerminationConfig(form="root"))["base_height"].all()


# Evaluation figures.


def test_error_metrics_over_the_14_bodies_and_the_end_effectors(ref: RobotState) -> None:
    hands = with_bodies_offset(
        ref, ("left_wrist_yaw_link", "right_wrist_yaw_link"), np.array([0.1, 0.0, 0.0])
    )
    m = error_metrics(hands, ref)
    np.testing.assert_allclose(m["ee_pos_w"], 0.2 / 4, rtol=1e-12)
    np.testing.assert_allclose(m["ee_pos_anchor"], 0.2 / 4, rtol=1e-12)
    np.testing.assert_allclose(m["tracked_pos_w"], 0.2 / 14, rtol=1e-12)
    np.testing.assert_allclose(m["tracked_pos_anchor"], 0.2 / 14, rtol=1e-12)
    np.testing.assert_allclose(m["body_pos_w"], 0.2 / 30, rtol=1e-12)

    slid = moved(ref, quat=rot.from_euler("z", np.array([0.4])), shift=np.array([0.3, 0.0, 0.0]))
    m = error_metrics(slid, ref)
    np.testing.assert_allclose(m["tracked_pos_anchor"], 0.0, atol=1e-12)
    np.testing.assert_allclose(m["ee_pos_anchor"], 0.0, atol=1e-12)
    np.testing.assert_allclose(m["body_pos_rel"], 0.0, atol=1e-12)
    assert np.all(m["tracked_pos_w"] > 0.2)
    m = error_metrics(moved(ref, shift=np.array([0.3, 0.0, 0.0])), ref)
    for key in ("tracked_pos_w", "ee_pos_w", "body_pos_w", "root_pos_w"):
        np.testing.assert_allclose(m[key], 0.3, rtol=1e-12, err_msg=key)
    np.testing.assert_allclose(m["tracked_pos_anchor"], 0.0, atol=1e-12)

    low = moved(ref, shift=np.array([0.0, 0.0, -0.05]))
    m = error_metrics(low, ref)
    for key in ("tracked_pos_w", "tracked_pos_anchor", "ee_pos_w", "ee_pos_anchor", "body_pos_w"):
        np.testing.assert_allclose(m[key], 0.05, rtol=1e-12, err_msg=key)


class _Hold(torch.nn.Module):
    """Joint targets on the reference's next frame: enough to keep the G1 up on a slow arm raise."""

    def __init__(self, env: TrackingEnv) -> None:
        super().__init__()
        self.env = env

    def forward(self, obs: object) -> torch.Tensor:
        del obs
        env = self.env
        nxt = env.reference.state(env.clip, env.frame + 1)
        a = (nxt.joint_pos - np.asarray(env.env_cfg.action.default_joint_pos)) / np.asarray(
            env.env_cfg.action.action_scale
        )
        return torch.from_numpy(a.astype(np.float32))


class _Collapse(torch.nn.Module):
    """Every joint to one end of its range: the robot falls at once."""

    def forward(self, obs: object) -> torch.Tensor:
        del obs
        return torch.full((1, 29), -4.0)


def test_full_clip_success_plays_the_whole_clip_even_past_the_time_limit(reference: ReferenceMotion) -> None:
    # A 0.4 s time limit against a 1 s clip: the full-clip episode must still run to the last frame.
    cfg = TrackingEnvConfig(
        num_envs=1,
        threads=1,
        randomization=NO_DR,
        sampling=AdaptiveSamplingConfig(enabled=False),
        termination=TerminationConfig(episode_length_s=0.4),
    )
    held = full_clip_episodes(reference, cfg, _Hold, episodes=1)
    assert held == {"full_clip_episodes": 1, "full_clip_success_rate": 1.0, "full_clip_progress": 1.0}
    fallen = full_clip_episodes(reference, cfg, lambda env: _Collapse(), episodes=1)
    assert fallen["full_clip_success_rate"] == 0.0 and 0.0 < fallen["full_clip_progress"] < 1.0


# The actor without state estimation.


def test_the_actor_without_state_estimation_has_no_global_term_and_the_critic_keeps_them(
    reference: ReferenceMotion,
) -> None:
    kw = {"num_joints": 29, "num_bodies": 30, "horizon": 3}
    full, short = obs_mod.layout(**kw), obs_mod.layout(**kw, state_estimation=False)
    assert full.actor_dim == 269 and short.actor_dim == 245
    assert short.critic == full.critic
    for group in (full.actor, full.critic, short.actor):
        assert all(name in obs_mod.TERM_KINDS for name, _ in group)
    kinds = {obs_mod.TERM_KINDS[name] for name, _ in short.actor}
    assert kinds == {"proprioception", "reference"}
    assert {obs_mod.TERM_KINDS[name] for name, _ in full.actor} == {"proprioception", "reference", "global"}

    envs = []
    try:
        for se in (True, False):
            cfg = TrackingEnvConfig(num_envs=2, threads=1, randomization=NO_DR, state_estimation=se)
            env = TrackingEnv(reference, cfg)
            envs.append(env)
            env.restart(np.zeros(2, dtype=np.int64), np.array([3, 9]))
        a, b = (e.get_observations() for e in envs)
        assert a["actor"].shape == (2, 269) and b["actor"].shape == (2, 245)
        torch.testing.assert_close(a["critic"], b["critic"])
        # The short actor is the full one without its global terms, with the reference's gravity.
        start, pieces = 0, {}
        for name, size in short.actor:
            pieces[name] = b["actor"][:, start : start + size]
            start += size
        start, full_pieces = 0, {}
        for name, size in full.actor:
            full_pieces[name] = a["actor"][:, start : start + size]
            start += size
        for name in pieces.keys() & full_pieces.keys():
            torch.testing.assert_close(pieces[name], full_pieces[name])
        # Standing on the reference: the reference's gravity is the robot's own, at the current step.
        torch.testing.assert_close(pieces["ref_gravity_b"][:, :3], pieces["gravity_b"], atol=1e-6, rtol=0)
    finally:
        for e in envs:
            e.close()


# Old runs.


def test_a_run_saved_before_the_form_settings_reads_them_as_the_root_form(tmp_path: Path) -> None:
    from robostriker.skills import configio
    from robostriker.skills.tracker.train import TrainConfig

    data = configio.to_dict(TrainConfig(library="lib", version="v1"))
    assert data["env"]["reward"]["form"] == "mjlab"
    del data["env"]["reward"]["form"], data["env"]["termination"]["form"], data["env"]["state_estimation"]
    (tmp_path / "config.json").write_text(json.dumps({"backend": "cpu", "train": data}))
    old = read_config(tmp_path)
    assert old.env.reward.form == "root" and old.env.termination.form == "root"
    assert old.env.state_estimation
    new = configio.to_dict(TrainConfig(library="lib", version="v1"))
    (tmp_path / "config.json").write_text(json.dumps({"backend": "cpu", "train": new}))
    assert read_config(tmp_path).env.reward.form == "mjlab"
