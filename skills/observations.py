"""Observation groups of the tracking policy, batched over environments.

The actor sees what a real robot can measure plus the reference it must follow; the critic, which only
exists during training, also sees privileged simulator state. Every vector is expressed in frames that
make the task invariant to where on the floor and in which heading a clip is played:

- actor, per environment (269 values):
  base angular velocity in the base frame (3), gravity in the base frame (3), joint angles minus the
  default pose (29), joint velocities (29), then for the current reference step and the next 3 (4 x 44):
  reference joint angles (29), reference root position in the robot's base frame (3), reference root
  orientation relative to the robot's as the first two columns of its rotation matrix (6), reference base
  linear and angular velocity in the reference base frame (3 + 3); and the previous action (29).
- critic: the actor's values, then base linear velocity in the base frame (3), global base pose (position
  3, orientation 6), every body's pose in the base frame (B x (3 + 6)), and contacts (left and right sole
  touching, self-contact count, non-foot floor contact count: 4).

Gravity is not in the paper's list; it is one rotation of a constant, costs nothing on hardware (the IMU
measures it), and without it the actor would have to infer its tilt from the reference offset alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.skills.reference import RobotState

FloatArray = NDArray[np.float64]

GRAVITY_W = np.array([0.0, 0.0, -1.0])


def rot6d(quat: FloatArray) -> FloatArray:
    """(..., 6) first two columns of the rotation matrices of (..., 4) wxyz quaternions.

    The 6-D form is continuous over all orientations, unlike Euler angles or a sign-ambiguous quaternion.
    """
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    # Row-major (R00, R01, R10, R11, R20, R21) of the rotation matrix of a unit quaternion.
    return np.stack(
        (
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
        ),
        axis=-1,
    )


@dataclass(frozen=True)
class ObservationLayout:
    """Names and sizes of the observation terms in the order they are concatenated."""

    actor: tuple[tuple[str, int], ...]
    critic: tuple[tuple[str, int], ...]

    @property
    def actor_dim(self) -> int:
        return sum(n for _, n in self.actor)

    @property
    def critic_dim(self) -> int:
        return sum(n for _, n in self.critic)

    def as_dict(self) -> dict[str, list[list[object]]]:
        return {"actor": [list(t) for t in self.actor], "critic": [list(t) for t in self.critic]}


def layout(*, num_joints: int, num_bodies: int, horizon: int) -> ObservationLayout:
    """The observation layout for a robot with the given joint and body counts."""
    steps = horizon + 1
    actor = (
        ("base_ang_vel_b", 3),
        ("gravity_b", 3),
        ("joint_pos_rel", num_joints),
        ("joint_vel", num_joints),
        ("ref_joint_pos", steps * num_joints),
        ("ref_root_pos_b", steps * 3),
        ("ref_root_rot6d_b", steps * 6),
        ("ref_base_lin_vel", steps * 3),
        ("ref_base_ang_vel", steps * 3),
        ("prev_action", num_joints),
    )
    critic = (
        *actor,
        ("base_lin_vel_b", 3),
        ("base_pos_w", 3),
        ("base_rot6d_w", 6),
        ("body_pos_b", num_bodies * 3),
        ("body_rot6d_b", num_bodies * 6),
        ("contacts", 4),
    )
    return ObservationLayout(actor=actor, critic=critic)


def actor_terms(
    *,
    root_quat: FloatArray,
    base_ang_vel_b: FloatArray,
    joint_pos: FloatArray,
    joint_vel: FloatArray,
    root_pos: FloatArray,
    default_joint_pos: FloatArray,
    ref: RobotState,
    prev_action: FloatArray,
) -> list[FloatArray]:
    """The actor's terms in layout order, each (N, k).

    ``ref`` is a reference window with leading shape (N, K).
    """
    n = ref.root_pos.shape[0]
    q_inv = rot.conj(root_quat)[:, None, :]
    ref_pos_b = rot.rotate(q_inv, ref.root_pos - root_pos[:, None, :])
    ref_rot_b = rot6d(rot.mul(q_inv, ref.root_quat))
    ref_q_inv = rot.conj(ref.root_quat)
    ref_lin = rot.rotate(ref_q_inv, ref.body_lin_vel_w[:, :, 0])
    ref_ang = rot.rotate(ref_q_inv, ref.body_ang_vel_w[:, :, 0])
    gravity_b = rot.rotate(rot.conj(root_quat), np.broadcast_to(GRAVITY_W, (n, 3)))
    return [
        base_ang_vel_b,
        gravity_b,
        joint_pos - default_joint_pos,
        joint_vel,
        ref.joint_pos.reshape(n, -1),
        ref_pos_b.reshape(n, -1),
        ref_rot_b.reshape(n, -1),
        ref_lin.reshape(n, -1),
        ref_ang.reshape(n, -1),
        prev_action,
    ]


def privileged_terms(
    state: RobotState,
    *,
    foot_contact: NDArray[np.bool_],
    self_contacts: FloatArray,
    ground_contacts: FloatArray,
) -> list[FloatArray]:
    """The critic's extra terms in layout order, each (N, k)."""
    n = state.root_pos.shape[0]
    q_inv = rot.conj(state.root_quat)
    lin_b = rot.rotate(q_inv, state.body_lin_vel_w[:, 0])
    body_pos_b = rot.rotate(q_inv[:, None, :], state.body_pos_w - state.root_pos[:, None, :])
    body_rot_b = rot6d(rot.mul(q_inv[:, None, :], state.body_quat_w))
    contacts = np.concatenate(
        [foot_contact.astype(np.float64), self_contacts[:, None], ground_contacts[:, None]], axis=1
    )
    return [
        lin_b,
        state.root_pos,
        rot6d(state.root_quat),
        body_pos_b.reshape(n, -1),
        body_rot_b.reshape(n, -1),
        contacts,
    ]
