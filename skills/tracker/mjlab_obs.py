"""mjlab's actor observation, built from this toolkit's tracking environment.

An mjlab-trained policy expects the observation of mjlab 1.6.0's G1 tracking task, not this toolkit's
(:mod:`~.observations`). :func:`mjlab_observation` computes it from the state of a
:class:`~.env.TrackingEnv`, and :class:`MjlabPolicyAdapter` wraps the policy so that
:func:`~.evaluate.run_episodes` can drive it like one of our own: the figures then do not
depend on where a policy was trained.

The terms, in mjlab's concatenation order (``tasks/tracking/tracking_env_cfg.py``; the no-state-estimation
task drops the two marked ``*``), as mjlab computes them with its noise off (its play configuration):

- ``command`` (58): the reference joint positions, then the reference joint velocities, at mjlab's
  ``time_steps`` (``MotionCommand.command``) [rad, rad/s]. That is the *next* frame, ``env.frame + 1``
  clamped at the clip's last frame, not the frame the robot is at: mjlab places a reset robot on frame f
  and then, in the same ``reset()`` (or auto-reset in ``step()``), runs ``command_manager.compute``, whose
  ``MotionCommand._update_command`` advances ``time_steps`` to f + 1 before the observation is taken; in
  ``step()`` the reward and terminations compare the stepped robot with ``time_steps`` and only then is it
  advanced again for the next observation. Our ``env.frame`` is the frame the robot was placed on or has
  just been scored against, so mjlab's index is one ahead of it (see :func:`command_frame`);
- ``motion_anchor_pos_b`` (3) ``*``: the reference anchor body's origin (at the same next frame, as every
  reference term below) in the frame of the robot's anchor body, ``R_robot^T (p_ref - p_robot)`` [m];
- ``motion_anchor_ori_b`` (6): the reference anchor orientation relative to the robot's,
  ``R = R_robot^T R_ref``, as mjlab flattens ``R[..., :2]``: the first two columns, row by row
  ``(R00, R01, R10, R11, R20, R21)``;
- ``base_lin_vel`` (3) ``*``: the ``imu_lin_vel`` velocimeter at the pelvis IMU site, i.e. the site's
  linear velocity in the pelvis frame, ``R_pelvis^T v_pelvis + w_b x r_imu`` [m/s];
- ``base_ang_vel`` (3): the ``imu_ang_vel`` gyro at the same site, the pelvis angular velocity in the pelvis
  frame [rad/s] (the site is not rotated against the pelvis);
- ``joint_pos`` (29): joint positions minus the default pose [rad] (mjlab's encoder bias is a training
  randomisation, zero here);
- ``joint_vel`` (29): joint velocities [rad/s] (the default velocity is zero);
- ``actions`` (29): the previous raw action (zero after a reset).

The anchor body is the torso (``motion_cmd.anchor_body_name = "torso_link"`` in mjlab's G1 tracking
config); mjlab's body poses are ``body_link_*``, the body frames, i.e. MuJoCo's ``xpos``/``xquat``, as in
our simulation state. Both robots share the official joint and body order, so no reordering is needed.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import torch
from numpy.typing import NDArray
from tensordict import TensorDict

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.skills.tracker.env import TrackingEnv
from robostriker.skills.tracker.mjlab_command import ACTOR_OBSERVATIONS, CONTROL_DT
from robostriker.skills.tracker.reference import RobotState
from robostriker.skills.tracker.tracking import ActionConfig

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

ANCHOR_BODY = "torso_link"
"""mjlab's motion anchor body of the G1 tracking task."""
IMU_SITE = "pelvis_imu"
"""Our name of the site that mjlab calls ``imu_in_pelvis`` (its IMU sensors' site)."""

_ANCHOR = c.BODY_NAMES.index(ANCHOR_BODY)
_IMU_POS = np.array(next(s.pos for s in g1_model.SITES if s.name == IMU_SITE))


def _rot6d(quat: FloatArray) -> FloatArray:
    """(N, 6) mjlab's ``matrix_from_quat(q)[..., :2].reshape(N, -1)``: the first two columns of the
    rotation matrix, row by row."""
    return rot.to_matrix(quat)[..., :, :2].reshape(quat.shape[0], 6)


def mjlab_terms(
    *,
    qpos: FloatArray,
    qvel: FloatArray,
    body_pos_w: FloatArray,
    body_quat_w: FloatArray,
    ref: RobotState,
    prev_action: FloatArray,
    default_joint_pos: FloatArray,
) -> dict[str, FloatArray]:
    """Every actor term of mjlab's G1 tracking task (the state-estimation task's eight), each (N, k).

    Args:
        qpos: (N, 36) MuJoCo configurations (free joint: world position [m], wxyz orientation).
        qvel: (N, 35) MuJoCo velocities (free joint: world linear [m/s], base-frame angular [rad/s]).
        body_pos_w: (N, 30, 3) body origins in the world, MuJoCo body order [m].
        body_quat_w: (N, 30, 4) body orientations, wxyz.
        ref: The reference at mjlab's command step (:func:`command_frame`), leading shape (N,).
        prev_action: (N, 29) the previous raw action.
        default_joint_pos: (29,) the default pose [rad].
    """
    robot_q_inv = rot.conj(body_quat_w[:, _ANCHOR])
    anchor_pos_b = rot.rotate(robot_q_inv, ref.body_pos_w[:, _ANCHOR] - body_pos_w[:, _ANCHOR])
    anchor_ori_b = _rot6d(rot.mul(robot_q_inv, ref.body_quat_w[:, _ANCHOR]))
    ang_b = qvel[:, 3:6]
    # A velocimeter measures its site's velocity in the site frame: the pelvis origin's velocity rotated
    # into the pelvis frame plus the lever arm of the IMU's offset from that origin.
    lin_b = rot.rotate(rot.conj(qpos[:, 3:7]), qvel[:, 0:3]) + np.cross(ang_b, _IMU_POS)
    return {
        "command": np.concatenate([ref.joint_pos, ref.joint_vel], axis=1),
        "motion_anchor_pos_b": anchor_pos_b,
        "motion_anchor_ori_b": anchor_ori_b,
        "base_lin_vel": lin_b,
        "base_ang_vel": ang_b,
        "joint_pos": qpos[:, 7:] - default_joint_pos,
        "joint_vel": qvel[:, 6:],
        "actions": prev_action,
    }


def command_frame(env: TrackingEnv) -> NDArray[np.int64]:
    """(N,) the clip frame that mjlab's motion command shows an actor in ``env``'s current state: one
    ahead of ``env.frame`` (mjlab advances its ``time_steps`` after the reward and after a reset, before
    observing), clamped at each clip's last frame, where an episode of ours ends."""
    last = env.reference.lengths[env.clip] - 1
    return np.minimum(env.frame + 1, last)


def check_variant(variant: str) -> tuple[tuple[str, int], ...]:
    """The term layout of an mjlab task id (a key of :data:`ACTOR_OBSERVATIONS`).

    Raises:
        InputError: An unknown task.
    """
    try:
        return ACTOR_OBSERVATIONS[variant]
    except KeyError:
        raise InputError(
            f"mjlab task: expected one of {', '.join(ACTOR_OBSERVATIONS)}; got {variant!r}"
        ) from None


def mjlab_observation(env: TrackingEnv, variant: str) -> NDArray[np.float32]:
    """(N, D) mjlab's actor observation of ``env``'s current state for the task ``variant`` (D = 160, or
    154 without state estimation), float32 as mjlab computes it."""
    layout = check_variant(variant)
    s = env.sim.state
    terms = mjlab_terms(
        qpos=s.qpos,
        qvel=s.qvel,
        body_pos_w=s.xpos,
        body_quat_w=s.xquat,
        ref=env.reference.state(env.clip, command_frame(env)),
        prev_action=env.action,
        default_joint_pos=np.asarray(env.env_cfg.action.default_joint_pos),
    )
    parts = []
    for name, size in layout:
        if terms[name].shape != (env.num_envs, size):
            raise AssertionError(f"{name}: expected ({env.num_envs}, {size}), got {terms[name].shape}")
        parts.append(terms[name])
    return np.concatenate(parts, axis=1).astype(np.float32)


class MjlabPolicyAdapter(torch.nn.Module):
    """An mjlab actor that acts in a :class:`TrackingEnv` like one of this toolkit's policies.

    Calling it with the env's observation TensorDict ignores that observation, builds mjlab's from ``env``
    and returns the actor's mean action, (N, 29) in the official joint order; mjlab's action semantics
    (default pose + 0.25 effort / stiffness x action) are our :class:`ActionConfig`'s.

    Args:
        actor: (N, D) mjlab observations -> (N, 29) mean actions (:func:`mjlab_policy.build_actor`).
        env: The environment whose state is observed.
        variant: The mjlab task the actor was trained on (a key of :data:`ACTOR_OBSERVATIONS`).

    Raises:
        InputError: An unknown task.
        ValueError: ``env`` runs at another control period or with other PD targets than mjlab's task.
    """

    def __init__(self, actor: torch.nn.Module, env: TrackingEnv, variant: str) -> None:
        super().__init__()
        check_variant(variant)
        if not math.isclose(env.env_cfg.control_dt, CONTROL_DT):
            raise ValueError(
                f"env: expected mjlab's control period {CONTROL_DT} s, got {env.env_cfg.control_dt} s"
            )
        if env.env_cfg.action != ActionConfig():
            raise ValueError("env: expected the default ActionConfig (mjlab's gains, scale and default pose)")
        self.actor = actor
        self.env = env
        self.variant = variant

    def forward(self, obs: TensorDict | None = None) -> torch.Tensor:
        del obs  # the policy sees mjlab's observation, not ours
        x = torch.from_numpy(mjlab_observation(self.env, self.variant))
        return self.actor(x)
