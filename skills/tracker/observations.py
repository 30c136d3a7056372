"""Observation groups of the tracking policy (the Stage I teacher), batched over environments.

The actor sees what a real robot can measure plus the reference it must follow; the critic, which only
exists during training, also sees privileged simulator state. Every vector is expressed in frames that
make the task invariant to where on the floor and in which heading a clip is played.

The teacher's observation split, term by term (:data:`TERM_KINDS`):

- **proprioception**, what the robot's own IMU and encoders measure: base angular velocity in the base
  frame (``base_ang_vel_b``, 3), gravity in the base frame (``gravity_b``, 3), joint angles minus the
  default pose (``joint_pos_rel``, 29), joint velocities (``joint_vel``, 29) and the previous action
  (``prev_action``, 29);
- **reference**, the clip's current step and the next 3 (4 x ...), each in a frame of the reference
  itself: joint angles (``ref_joint_pos``, 29), base linear and angular velocity in the reference base frame
  (``ref_base_lin_vel``, ``ref_base_ang_vel``, 3 + 3) and, for the actor without state estimation, gravity
  in the reference base frame (``ref_gravity_b``, 3: the reference's tilt, which the actor can compare
  with its own ``gravity_b``);
- **global**, which compare the reference with the robot's pose in the world and so need odometry and a
  drift-free heading (a real G1 has neither): the reference root position in the robot's base frame
  (``ref_root_pos_b``, 4 x 3) and the reference root orientation relative to the robot's, as the first two
  columns of its rotation matrix (``ref_root_rot6d_b``, 4 x 6);
- **privileged**, the critic's only: base linear velocity in the base frame (3), global base pose
  (position 3, orientation 6), every body's pose in the base frame (B x (3 + 6)), and contacts (left and
  right sole touching, self-contact count, count of floor contacts by geoms other than the soles: 4).

The actor with state estimation (the default, 269 values) gets proprioception, the reference and the
global terms, in the order of :func:`layout`. Without state estimation (``state_estimation=False``,
245 values) it gets no global term, and ``ref_gravity_b`` in their place: only what an IMU, the encoders
and the clip provide, which is also all that Stage II's decoder and prior see. The critic's layout is the
same either way (all actor terms of the state-estimation actor, global ones included, then the privileged
ones). mjlab's own no-state-estimation task drops the anchor position and the base linear velocity but
keeps the anchor orientation relative to the robot, which still needs the robot's heading; this actor
drops that too.

Gravity is not in the paper's list; it is one rotation of a constant, costs nothing on hardware (the IMU
measures it), and without it the actor would have to infer its tilt from the reference offset alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.skills.tracker.reference import RobotState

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


TERM_KINDS: dict[str, str] = {
    "base_ang_vel_b": "proprioception",
    "gravity_b": "proprioception",
    "joint_pos_rel": "proprioception",
    "joint_vel": "proprioception",
    "prev_action": "proprioception",
    "ref_joint_pos": "reference",
    "ref_base_lin_vel": "reference",
    "ref_base_ang_vel": "reference",
    "ref_gravity_b": "reference",
    "ref_root_pos_b": "global",
    "ref_root_rot6d_b": "global",
    "base_lin_vel_b": "privileged",
    "base_pos_w": "privileged",
    "base_rot6d_w": "privileged",
    "body_pos_b": "privileged",
    "body_rot6d_b": "privileged",
    "contacts": "privileged",
}
"""Each observation term's kind: ``proprioception``, ``reference``, ``global`` or ``privileged`` (see the
module docstring)."""


def layout(
    *, num_joints: int, num_bodies: int, horizon: int, state_estimation: bool = True
) -> ObservationLayout:
    """The observation layout for a robot with the given joint and body counts.

    Args:
        num_joints: Actuated joints.
        num_bodies: Bodies in the critic's body-pose terms.
        horizon: Future reference steps beyond the current one.
        state_estimation: Whether the actor gets the global terms (``ref_root_pos_b``,
            ``ref_root_rot6d_b``); without, it gets ``ref_gravity_b`` instead. The critic is the same.
    """
    steps = horizon + 1
    proprio_head = (
        ("base_ang_vel_b", 3),
        ("gravity_b", 3),
        ("joint_pos_rel", num_joints),
        ("joint_vel", num_joints),
    )
    ref_joints = (("ref_joint_pos", steps * num_joints),)
    global_terms = (("ref_root_pos_b", steps * 3), ("ref_root_rot6d_b", steps * 6))
    ref_vel = (("ref_base_lin_vel", steps * 3), ("ref_base_ang_vel", steps * 3))
    tail = (("prev_action", num_joints),)
    full_actor = (*proprio_head, *ref_joints, *global_terms, *ref_vel, *tail)
    actor = (
        full_actor
        if state_estimation
        else (*proprio_head, *ref_joints, ("ref_gravity_b", steps * 3), *ref_vel, *tail)
    )
    critic = (
        *full_actor,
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
) -> dict[str, FloatArray]:
    """Every actor term of either layout by name (see :data:`TERM_KINDS`), each (N, k).

    ``ref`` is a reference window with leading shape (N, K); its terms hold the K steps one after the
    other.
    """
    n = ref.root_pos.shape[0]
    own = proprio_terms(
        root_quat=root_quat,
        base_ang_vel_b=base_ang_vel_b,
        joint_pos=joint_pos,
        joint_vel=joint_vel,
        default_joint_pos=default_joint_pos,
        prev_action=prev_action,
    )
    q_inv = rot.conj(root_quat)[:, None, :]
    ref_pos_b = rot.rotate(q_inv, ref.root_pos - root_pos[:, None, :])
    ref_rot_b = rot6d(rot.mul(q_inv, ref.root_quat))
    ref_q_inv = rot.conj(ref.root_quat)
    ref_lin = rot.rotate(ref_q_inv, ref.body_lin_vel_w[:, :, 0])
    ref_ang = rot.rotate(ref_q_inv, ref.body_ang_vel_w[:, :, 0])
    ref_gravity = rot.rotate(ref_q_inv, np.broadcast_to(GRAVITY_W, ref.root_pos.shape))
    return {
        **own,
        "ref_joint_pos": ref.joint_pos.reshape(n, -1),
        "ref_root_pos_b": ref_pos_b.reshape(n, -1),
        "ref_root_rot6d_b": ref_rot_b.reshape(n, -1),
        "ref_gravity_b": ref_gravity.reshape(n, -1),
        "ref_base_lin_vel": ref_lin.reshape(n, -1),
        "ref_base_ang_vel": ref_ang.reshape(n, -1),
    }


def proprio_terms(
    *,
    root_quat: FloatArray,
    base_ang_vel_b: FloatArray,
    joint_pos: FloatArray,
    joint_vel: FloatArray,
    default_joint_pos: FloatArray,
    prev_action: FloatArray,
) -> dict[str, FloatArray]:
    """The proprioception terms by name (see :data:`TERM_KINDS`), each (N, k): what the robot's own IMU and
    encoders measure, and the action it sent last."""
    n = root_quat.shape[0]
    return {
        "base_ang_vel_b": base_ang_vel_b,
        "gravity_b": rot.rotate(rot.conj(root_quat), np.broadcast_to(GRAVITY_W, (n, 3))),
        "joint_pos_rel": joint_pos - default_joint_pos,
        "joint_vel": joint_vel,
        "prev_action": prev_action,
    }


def privileged_terms(
    state: RobotState,
    *,
    foot_contact: NDArray[np.bool_],
    self_contacts: FloatArray,
    ground_contacts: FloatArray,
) -> dict[str, FloatArray]:
    """The critic's privileged terms by name, each (N, k)."""
    n = state.root_pos.shape[0]
    q_inv = rot.conj(state.root_quat)
    lin_b = rot.rotate(q_inv, state.body_lin_vel_w[:, 0])
    body_pos_b = rot.rotate(q_inv[:, None, :], state.body_pos_w - state.root_pos[:, None, :])
    body_rot_b = rot6d(rot.mul(q_inv[:, None, :], state.body_quat_w))
    contacts = np.concatenate(
        [foot_contact.astype(np.float64), self_contacts[:, None], ground_contacts[:, None]], axis=1
    )
    return {
        "base_lin_vel_b": lin_b,
        "base_pos_w": state.root_pos,
        "base_rot6d_w": rot6d(state.root_quat),
        "body_pos_b": body_pos_b.reshape(n, -1),
        "body_rot6d_b": body_rot_b.reshape(n, -1),
        "contacts": contacts,
    }


def assemble(terms: dict[str, FloatArray], group: tuple[tuple[str, int], ...]) -> NDArray[np.float32]:
    """(N, D) float32 concatenation of ``terms`` in the order and sizes of a layout group.

    Raises:
        ValueError: A term of the group is missing or has another size than the layout's.
    """
    parts = []
    for name, size in group:
        if name not in terms:
            raise ValueError(f"terms: expected a term {name!r} for the layout, got {', '.join(terms)}")
        if terms[name].shape[1] != size:
            raise ValueError(f"{name}: expected {size} values per row, got {terms[name].shape[1]}")
        parts.append(terms[name])
    return np.concatenate(parts, axis=1).astype(np.float32)


def columns_of_kind(group: tuple[tuple[str, int], ...], kind: str) -> NDArray[np.int64]:
    """Column indices, within one layout group, of the terms of one kind (:data:`TERM_KINDS`), in the
    group's order: ``columns_of_kind(layout.actor, "proprioception")`` picks what Stage II's decoder and
    prior see out of the tracker's actor observation."""
    if kind not in set(TERM_KINDS.values()):
        raise ValueError(f"kind: expected one of {', '.join(sorted(set(TERM_KINDS.values())))}, got {kind!r}")
    columns: list[int] = []
    start = 0
    for name, size in group:
        if TERM_KINDS[name] == kind:
            columns.extend(range(start, start + size))
        start += size
    return np.asarray(columns, dtype=np.int64)
