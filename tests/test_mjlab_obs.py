"""mjlab's actor observation built from our tracking environment: sizes and term layout of both task
variants, the anchor terms on a reset to the reference, the frame conventions (checked by hand here; the
values were also compared against mjlab 1.6.0 itself, see docs/mjlab.md), and the policy adapter."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos
from robostriker.skills.tracker import mjlab_obs as mo
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.mjlab_command import ACTOR_OBSERVATIONS, TASK, TASK_NO_STATE_ESTIMATION
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion, RobotState
from robostriker.skills.tracker.sampling import AdaptiveSamplingConfig

N = 3
TORSO = c.BODY_NAMES.index("torso_link")


def turning_clip() -> ReferenceMotion:
    """A second of the G1 walking forward while it turns, tilts and swings its joints (50 Hz)."""
    T = 51
    t = np.linspace(0.0, 1.0, T)
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    qpos[:, 0] = 0.3 * t
    yaw = rot.from_euler("z", 0.8 * t[:, None])
    pitch = rot.from_euler("y", 0.1 * np.sin(4 * t)[:, None])
    qpos[:, 3:7] = rot.mul(yaw, pitch)
    qpos[:, 7:] += 0.2 * np.sin(2 * np.pi * t[:, None] + np.arange(29)[None, :])
    clip = clip_from_qpos(
        g1_model.load_model(scene=False), qpos, fps=50.0, contacts=np.ones((T, 2), dtype=bool)
    )
    return ReferenceMotion([clip], names=["turn"])


@pytest.fixture(scope="module")
def env() -> Iterator[TrackingEnv]:
    cfg = TrackingEnvConfig(
        num_envs=N,
        threads=1,
        randomization=DomainRandomizationConfig(enabled=False),
        sampling=AdaptiveSamplingConfig(enabled=False),
    )
    environment = TrackingEnv(turning_clip(), cfg)
    yield environment
    environment.close()


def split(obs: np.ndarray, task: str) -> dict[str, np.ndarray]:
    """The observation cut into its named terms."""
    out, start = {}, 0
    for name, size in ACTOR_OBSERVATIONS[task]:
        out[name] = obs[:, start : start + size]
        start += size
    assert start == obs.shape[1]
    return out


def test_sizes_and_term_layout_of_both_variants(env: TrackingEnv) -> None:
    env.restart(np.zeros(N, dtype=np.int64), np.array([0, 12, 30]))
    env.step(torch.full((N, 29), 0.3))
    env.action[:] = np.arange(29)[None, :] / 29.0 + np.arange(N)[:, None]
    full = mo.mjlab_observation(env, TASK)
    short = mo.mjlab_observation(env, TASK_NO_STATE_ESTIMATION)
    assert full.shape == (N, 160) and short.shape == (N, 154)
    assert full.dtype == np.float32
    assert [n for n, _ in ACTOR_OBSERVATIONS[TASK]] == [
        "command",
        "motion_anchor_pos_b",
        "motion_anchor_ori_b",
        "base_lin_vel",
        "base_ang_vel",
        "joint_pos",
        "joint_vel",
        "actions",
    ]

    terms = split(full, TASK)
    # mjlab's command runs one frame ahead of the frame the robot was just scored against.
    ref = env.reference.state(env.clip, env.frame + 1)
    s = env.sim.state
    np.testing.assert_allclose(terms["command"][:, :29], ref.joint_pos, atol=1e-6)
    np.testing.assert_allclose(terms["command"][:, 29:], ref.joint_vel, atol=1e-5)
    default = np.array([c.DEFAULT_JOINT_POS[j] for j in c.JOINT_NAMES])
    np.testing.assert_allclose(terms["joint_pos"], s.qpos[:, 7:] - default, atol=1e-6)
    np.testing.assert_allclose(terms["joint_vel"], s.qvel[:, 6:], atol=1e-5)
    np.testing.assert_allclose(terms["base_ang_vel"], s.qvel[:, 3:6], atol=1e-6)
    np.testing.assert_allclose(terms["actions"], env.action, atol=1e-6)
    # The no-state-estimation task is the same vector without the anchor position and base_lin_vel.
    short_terms = split(short, TASK_NO_STATE_ESTIMATION)
    assert set(terms) - set(short_terms) == {"motion_anchor_pos_b", "base_lin_vel"}
    for name, value in short_terms.items():
        np.testing.assert_array_equal(value, terms[name], err_msg=name)
    with pytest.raises(InputError, match=r"mjlab task: expected one of .*got 'Mjlab-Velocity'"):
        mo.mjlab_observation(env, "Mjlab-Velocity")


def test_on_a_reset_the_command_is_the_next_frame_as_mjlab_shows_it(env: TrackingEnv) -> None:
    """mjlab 1.6.0 places a reset robot on frame f, then advances its ``time_steps`` to f + 1 before it
    observes (``ManagerBasedRlEnv.reset`` calls ``command_manager.compute``, whose
    ``MotionCommand._update_command`` does ``time_steps += 1``): the command an actor sees is the frame
    after the one the robot stands on. Here the robot stands on frame f exactly, so the anchor terms are
    the reference's motion over one control step, which is not zero on this turning, walking clip."""
    frames = np.array([0, 20, 40])
    env.restart(np.zeros(N, dtype=np.int64), frames)
    terms = split(mo.mjlab_observation(env, TASK), TASK)
    np.testing.assert_array_equal(mo.command_frame(env), frames + 1)
    nxt = env.reference.state(env.clip, frames + 1)
    here = env.reference.state(env.clip, frames)
    np.testing.assert_allclose(terms["command"][:, :29], nxt.joint_pos, atol=1e-6)
    np.testing.assert_allclose(terms["command"][:, 29:], nxt.joint_vel, atol=1e-5)
    assert np.abs(nxt.joint_pos - here.joint_pos).max() > 1e-2  # the two frames differ
    # The robot stands on frame f: its torso is the reference torso of f, the command's is that of f + 1.
    q_inv = rot.conj(here.body_quat_w[:, TORSO])
    expected_pos = rot.rotate(q_inv, nxt.body_pos_w[:, TORSO] - here.body_pos_w[:, TORSO])
    np.testing.assert_allclose(terms["motion_anchor_pos_b"], expected_pos, atol=1e-6)
    assert np.linalg.norm(expected_pos, axis=-1).min() > 1e-3  # 0.3 m/s for 20 ms
    expected_ori = mo._rot6d(rot.mul(q_inv, nxt.body_quat_w[:, TORSO]))
    np.testing.assert_allclose(terms["motion_anchor_ori_b"], expected_ori, atol=1e-6)
    # The robot's own terms are its state on frame f.
    np.testing.assert_allclose(
        terms["joint_pos"] + env.env_cfg.action.default_joint_pos, here.joint_pos, atol=1e-6
    )
    np.testing.assert_allclose(terms["joint_vel"], here.joint_vel, atol=1e-5)
    np.testing.assert_array_equal(terms["actions"], 0.0)
    # The reference's turning rate, seen by the gyro in the pelvis frame.
    ang_b = rot.rotate(rot.conj(here.root_quat), here.body_ang_vel_w[:, 0])
    np.testing.assert_allclose(terms["base_ang_vel"], ang_b, atol=1e-5)
    assert np.abs(terms["base_ang_vel"][:, 2]).min() > 0.5  # the clip turns at 0.8 rad/s


def test_the_command_keeps_mjlabs_one_step_lead_while_stepping_and_holds_the_last_frame(
    env: TrackingEnv,
) -> None:
    """In mjlab's ``step()`` the reward compares the stepped robot with ``time_steps`` and the command is
    then advanced once more before the observation: after k steps from frame f the robot has been scored
    against frame f + k (our ``env.frame``) and is shown frame f + k + 1. At the clip's end our episode
    ends; the command holds the last frame rather than running past it."""
    last = int(env.reference.lengths[0]) - 1
    env.restart(np.zeros(N, dtype=np.int64), np.array([3, 10, last - 1]))
    for k in (1, 2):
        env.step(torch.zeros(N, 29))
        ongoing = np.array([True, True, False])
        np.testing.assert_array_equal(env.frame[ongoing], np.array([3, 10])[:2] + k)
        command = split(mo.mjlab_observation(env, TASK), TASK)["command"]
        expected = env.reference.state(env.clip, np.minimum(env.frame + 1, last))
        np.testing.assert_allclose(command[:, :29], expected.joint_pos, atol=1e-6)
    env.restart(np.zeros(N, dtype=np.int64), np.array([last, last - 1, 0]))
    np.testing.assert_array_equal(mo.command_frame(env), [last, last, 1])


def test_frames_and_rot6d_follow_mjlab() -> None:
    """Hand-made states: the anchor terms are in the robot torso's frame, the 6-D rotation is mjlab's
    ``R[:, :2]`` flattened row by row, and the velocimeter adds the IMU's lever arm."""
    bodies = len(c.BODY_NAMES)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (1, bodies, 1))
    robot_quat = quat.copy()
    robot_quat[0, TORSO] = rot.from_euler("z", np.array([np.pi / 2]))
    ref_quat = quat.copy()
    ref_quat[0, TORSO] = rot.from_euler("z", np.array([np.pi]))
    ref_pos = np.zeros((1, bodies, 3))
    ref_pos[0, TORSO] = [1.0, 0.0, 0.0]
    ref = RobotState(
        root_pos=np.zeros((1, 3)),
        root_quat=np.array([[1.0, 0, 0, 0]]),
        joint_pos=np.zeros((1, 29)),
        joint_vel=np.zeros((1, 29)),
        body_pos_w=ref_pos,
        body_quat_w=ref_quat,
        body_lin_vel_w=np.zeros((1, bodies, 3)),
        body_ang_vel_w=np.zeros((1, bodies, 3)),
    )
    qpos = g1_model.default_qpos()[None, :].copy()
    qpos[0, 3:7] = rot.from_euler("z", np.array([np.pi / 2]))
    qvel = np.zeros((1, 35))
    qvel[0, 0:3] = [1.0, 0.0, 0.0]  # world frame: along the pelvis's -y after the quarter turn
    qvel[0, 3:6] = [0.0, 0.0, 2.0]  # base frame
    terms = mo.mjlab_terms(
        qpos=qpos,
        qvel=qvel,
        body_pos_w=np.zeros((1, bodies, 3)),
        body_quat_w=robot_quat,
        ref=ref,
        prev_action=np.zeros((1, 29)),
        default_joint_pos=np.zeros(29),
    )
    # The reference torso lies 1 m along world x, which is the robot torso's -y.
    np.testing.assert_allclose(terms["motion_anchor_pos_b"], [[0.0, -1.0, 0.0]], atol=1e-12)
    # Relative rotation: a quarter turn about z, R = [[0, -1, 0], [1, 0, 0], [0, 0, 1]].
    np.testing.assert_allclose(terms["motion_anchor_ori_b"], [[0.0, -1.0, 1.0, 0.0, 0.0, 0.0]], atol=1e-12)
    imu = np.array([0.04525, 0.0, -0.08339])  # mjlab's imu_in_pelvis
    np.testing.assert_allclose(
        terms["base_lin_vel"], [np.array([0.0, -1.0, 0.0]) + np.cross([0, 0, 2.0], imu)], atol=1e-12
    )
    np.testing.assert_allclose(terms["base_ang_vel"], [[0.0, 0.0, 2.0]])


def test_the_adapter_feeds_the_actor_mjlabs_observation(env: TrackingEnv) -> None:
    seen: list[torch.Tensor] = []

    def actor(x: torch.Tensor) -> torch.Tensor:
        seen.append(x)
        return x[:, :29] * 0.0 + 0.5

    class Recorder(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return actor(x)

    env.restart(np.zeros(N, dtype=np.int64), np.array([1, 2, 3]))
    adapter = mo.MjlabPolicyAdapter(Recorder(), env, TASK_NO_STATE_ESTIMATION)
    ours = env.get_observations()
    assert isinstance(ours, TensorDict) and ours["actor"].shape[1] != 154
    actions = adapter(ours)
    assert actions.shape == (N, 29) and torch.all(actions == 0.5)
    np.testing.assert_array_equal(seen[-1].numpy(), mo.mjlab_observation(env, TASK_NO_STATE_ESTIMATION))

    with pytest.raises(InputError, match="mjlab task"):
        mo.MjlabPolicyAdapter(Recorder(), env, "nope")
    slow = object.__new__(TrackingEnv)
    slow.env_cfg = TrackingEnvConfig(scene=type(env.env_cfg.scene)(timestep=0.004))
    with pytest.raises(ValueError, match=r"control period 0\.02 s, got 0\.016"):
        mo.MjlabPolicyAdapter(Recorder(), slow, TASK)
