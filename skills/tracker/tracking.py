"""Reward, termination and action mapping of the motion-tracking environment (Stage I).

Everything here is batched numpy over N environments and free of simulator state, so it can be tested
against hand-built states and reused by any backend that produces :class:`RobotState` batches.

Tracking terms follow the DeepMimic / BeyondMimic form ``weight * exp(-e / sigma^2)``, where ``e`` is a
squared error. Two forms of the terms exist (:attr:`TrackingRewardConfig.form`):

``"mjlab"`` (the default), mjlab's and BeyondMimic's G1 tracking reward:

- anchor position and orientation (the terms named ``root_pos`` and ``root_ori``): the anchor body is the
  torso (``torso_link``), ``e = ||p_a - p_a_ref||^2`` [m^2] and ``e = theta^2``, theta the angle of
  ``q_a_ref^-1 q_a`` [rad^2], both in the world;
- body position and orientation: the reference's bodies are first moved onto the robot's anchor, keeping
  only the yaw of ``q_a q_a_ref^-1`` and the anchor's horizontal position (the reference keeps its own
  height), ``p_b_ref' = (x_a, y_a, z_a_ref) + R_yaw (p_b_ref - p_a_ref)`` and
  ``q_b_ref' = q_yaw q_b_ref``; then ``e = mean_b ||p_b - p_b_ref'||^2`` [m^2] and
  ``e = mean_b theta_b^2``, theta_b the angle of ``q_b_ref'^-1 q_b`` [rad^2]. Whole-body tilt and
  height errors therefore count in the body terms too, heading and horizontal drift do not;
- body linear and angular velocity: ``e = mean_b ||v_b - v_b_ref||^2`` in the world [(m/s)^2],
  [(rad/s)^2];

each ``mean_b`` over mjlab's 14 tracked bodies (:data:`MJLAB_TRACKED_BODIES`: pelvis, hip roll, knees,
ankle roll, torso, shoulder roll, elbows, wrist yaw), in which the hands and feet weigh 4/14.

``"root"``, this toolkit's earlier form, kept so that runs can be compared at equal iterations:

- root position and orientation: the same errors for the pelvis (the free joint's frame);
- body position and orientation relative to the root: ``e = mean_b ||R_root^T (p_b - p_root) -
  R_ref^T (p_b_ref - p_ref)||^2`` and ``e = mean_b theta_b^2``, theta_b the angle between ``q_root^-1 q_b``
  and ``q_ref^-1 q_b_ref``: each pose in its *full* root frame, so whole-body tilt is judged by the root
  orientation term alone;
- body velocities as above;

each ``mean_b`` over all 30 MuJoCo bodies, among which the pelvis, both hip pitch links and the waist yaw
link never have a root-relative error.

"mean_b" is the mean over bodies of the squared norm (not the squared mean norm), so a single badly
tracked body costs as much regardless of how many bodies the model has.

Terminations have the same two forms (:attr:`TerminationConfig.form`): mjlab's checks the anchor's height
and the gravity direction in the anchor frame (tilt only: a heading drift is no failure), the earlier one
the pelvis height and the full angle between the pelvis and its reference (heading included).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills.tracker.reference import RobotState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

Form = Literal["mjlab", "root"]
"""Which form of the tracking terms or terminations (see the module docstring)."""
FORMS: tuple[str, ...] = ("mjlab", "root")

ANCHOR_BODY = "torso_link"
"""mjlab's motion anchor body of the G1 tracking task."""

MJLAB_TRACKED_BODIES: tuple[str, ...] = (
    "pelvis",
    "left_hip_roll_link",
    "left_knee_link",
    "left_ankle_roll_link",
    "right_hip_roll_link",
    "right_knee_link",
    "right_ankle_roll_link",
    "torso_link",
    "left_shoulder_roll_link",
    "left_elbow_link",
    "left_wrist_yaw_link",
    "right_shoulder_roll_link",
    "right_elbow_link",
    "right_wrist_yaw_link",
)
"""The bodies of mjlab 1.6.0's G1 tracking reward (``motion_cmd.body_names`` in its G1 config), its order."""

END_EFFECTORS: tuple[str, ...] = (
    "left_ankle_roll_link",
    "right_ankle_roll_link",
    "left_wrist_yaw_link",
    "right_wrist_yaw_link",
)
"""The end effectors of the evaluation's and the terminations' per-body checks: ankles and wrists."""


def _check_form(name: str, form: str) -> None:
    if form not in FORMS:
        raise ValueError(f"{name}: expected one of {', '.join(FORMS)}, got {form!r}")


@dataclass(frozen=True)
class TrackingTerm:
    """One tracking term, ``weight * exp(-e / sigma^2)``.

    Attributes:
        weight: Reward at zero error.
        sigma: Error scale, in the unit of the error's square root (m, rad, m/s or rad/s).
    """

    weight: float
    sigma: float

    def __post_init__(self) -> None:
        if self.sigma <= 0:
            raise ValueError(f"sigma: expected a positive error scale, got {self.sigma}")

    def __call__(self, sq_error: FloatArray) -> FloatArray:
        return self.weight * np.exp(-sq_error / self.sigma**2)


@dataclass(frozen=True)
class TrackingRewardConfig:
    """The paper's tracking terms and the regularisation weights.

    The tracking (weight, sigma) pairs are those of the paper. The regularisation weights are starting
    values (BeyondMimic's magnitudes), to be tuned: each penalty is subtracted from the reward.

    Attributes:
        form: ``"mjlab"`` (anchor terms on the torso, body terms in the anchor's heading-aligned frame over
            mjlab's 14 bodies) or ``"root"`` (the earlier pelvis and full-root-frame terms over all 30
            bodies); see the module docstring.
        root_pos: Anchor (mjlab form) or root (root form) position term, sigma [m].
        root_ori: Anchor or root orientation term, sigma [rad].
        body_pos: Anchor-aligned or root-relative body position term, sigma [m].
        body_ori: Anchor-aligned or root-relative body orientation term, sigma [rad].
        body_lin_vel: Body linear velocity term, sigma [m/s].
        body_ang_vel: Body angular velocity term, sigma [rad/s].
        action_rate_weight: Weight of ``||a_t - a_{t-1}||^2`` (starting value 0.1).
        joint_limit_weight: Weight of the summed joint excursions beyond the soft limits [1/rad]
            (starting value 10.0).
        soft_limit_factor: Fraction of each joint's range, centred on its midpoint, inside which no
            limit penalty applies (starting value 0.9).
        self_collision_weight: Weight per penetrating robot-robot contact (starting value 0.1).
        ground_contact_weight: Weight per floor contact of a geom other than the soles (starting value 0.1).
    """

    form: Form = "mjlab"
    root_pos: TrackingTerm = TrackingTerm(0.5, 0.3)
    root_ori: TrackingTerm = TrackingTerm(0.5, 0.4)
    body_pos: TrackingTerm = TrackingTerm(1.0, 0.3)
    body_ori: TrackingTerm = TrackingTerm(1.0, 0.4)
    body_lin_vel: TrackingTerm = TrackingTerm(1.0, 1.0)
    body_ang_vel: TrackingTerm = TrackingTerm(1.0, 3.14)
    action_rate_weight: float = 0.1
    joint_limit_weight: float = 10.0
    soft_limit_factor: float = 0.9
    self_collision_weight: float = 0.1
    ground_contact_weight: float = 0.1

    def __post_init__(self) -> None:
        _check_form("form", self.form)
        if not 0.0 < self.soft_limit_factor <= 1.0:
            raise ValueError(f"soft_limit_factor: expected a value in (0, 1], got {self.soft_limit_factor}")

    @property
    def terms(self) -> dict[str, TrackingTerm]:
        """The tracking terms by name, in reward order."""
        return {
            "root_pos": self.root_pos,
            "root_ori": self.root_ori,
            "body_pos": self.body_pos,
            "body_ori": self.body_ori,
            "body_lin_vel": self.body_lin_vel,
            "body_ang_vel": self.body_ang_vel,
        }

    @property
    def max_tracking_reward(self) -> float:
        """The tracking reward of a perfectly tracked step: the sum of the weights."""
        return sum(t.weight for t in self.terms.values())

    def with_sigmas(self, sigmas: dict[str, float]) -> TrackingRewardConfig:
        """A copy with some tracking terms' sigma replaced (their weights kept).

        Args:
            sigmas: Term name (see :attr:`terms`) to its new sigma.

        Raises:
            ValueError: An unknown term name, or a sigma that is not positive.
        """
        unknown = sorted(set(sigmas) - set(self.terms))
        if unknown:
            raise ValueError(
                f"sigmas: unknown tracking term {', '.join(unknown)}; expected one of {', '.join(self.terms)}"
            )
        changes: dict[str, Any] = {
            name: TrackingTerm(self.terms[name].weight, float(s)) for name, s in sigmas.items()
        }
        return replace(self, **changes)


def root_relative_bodies(state: RobotState) -> tuple[FloatArray, FloatArray]:
    """Body poses in the (full) root frame.

    Returns:
        (N, B, 3) positions [m] and (N, B, 4) wxyz orientations relative to the root.
    """
    q_inv = rot.conj(state.root_quat)[:, None, :]
    pos_b = rot.rotate(q_inv, state.body_pos_w - state.root_pos[:, None, :])
    quat_b = rot.mul(q_inv, state.body_quat_w)
    return pos_b, quat_b


def yaw_quat(quat: FloatArray) -> FloatArray:
    """(..., 4) the heading part of wxyz quaternions: a rotation about the world z axis by their yaw.

    The yaw is the z angle of the z-y-x Euler decomposition, ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``,
    as mjlab's ``yaw_quat`` computes it.
    """
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    half = 0.5 * np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    zeros = np.zeros_like(half)
    return np.stack((np.cos(half), zeros, zeros, np.sin(half)), axis=-1)


def anchor_aligned_reference(
    state: RobotState, ref: RobotState, *, anchor: int
) -> tuple[FloatArray, FloatArray]:
    """The reference's bodies carried onto the robot's anchor body, as mjlab's motion command does.

    The reference is turned about the vertical by the yaw of ``q_a q_a_ref^-1`` and moved so that its
    anchor lies at the robot anchor's horizontal position and at the reference anchor's own height. A
    robot that tracks the pose perfectly but has drifted in heading or across the floor then has no
    body error; one that tilts or sinks has.

    Args:
        state: The robots, leading shape (N,).
        ref: The reference, leading shape (N,).
        anchor: Index of the anchor body in ``body_pos_w``.

    Returns:
        (N, B, 3) positions [m] and (N, B, 4) wxyz orientations of the moved reference, world frame.
    """
    q_a = state.body_quat_w[:, anchor]
    q_a_ref = ref.body_quat_w[:, anchor]
    heading = yaw_quat(rot.mul(q_a, rot.conj(q_a_ref)))[:, None, :]
    origin = state.body_pos_w[:, anchor].copy()
    origin[:, 2] = ref.body_pos_w[:, anchor, 2]
    pos = origin[:, None, :] + rot.rotate(heading, ref.body_pos_w - ref.body_pos_w[:, anchor : anchor + 1])
    return pos, rot.mul(heading, ref.body_quat_w)


_ANCHOR = c.BODY_NAMES.index(ANCHOR_BODY)
_TRACKED = np.array([c.BODY_NAMES.index(n) for n in MJLAB_TRACKED_BODIES], dtype=np.int64)
_END_EFFECTORS = np.array([c.BODY_NAMES.index(n) for n in END_EFFECTORS], dtype=np.int64)


def torso_aligned_reference(state: RobotState, ref: RobotState) -> tuple[FloatArray, FloatArray]:
    """:func:`anchor_aligned_reference` on the G1's anchor, the torso: computed once per step, it serves
    both :func:`tracking_errors` and :func:`error_metrics` (``aligned=``)."""
    return anchor_aligned_reference(state, ref, anchor=_ANCHOR)


def tracking_errors(
    state: RobotState,
    ref: RobotState,
    *,
    form: str = "mjlab",
    ref_relative: tuple[FloatArray, FloatArray] | None = None,
    aligned: tuple[FloatArray, FloatArray] | None = None,
) -> dict[str, FloatArray]:
    """The squared error of each tracking term (see the module docstring), each (N,).

    Args:
        state: The simulated robots, leading shape (N,), the G1's 30 bodies in MuJoCo order.
        ref: The reference at the same step.
        form: ``"mjlab"`` or ``"root"`` (:attr:`TrackingRewardConfig.form`).
        ref_relative: The reference's root-relative body poses, if already known (they depend only on
            the clip frame, so a reference can precompute them); only the root form uses them.
        aligned: :func:`torso_aligned_reference` of this state and reference, if already known; only the
            mjlab form uses it.
    """
    _check_form("form", form)
    if form == "root":
        pos_b, quat_b = root_relative_bodies(state)
        ref_pos_b, ref_quat_b = root_relative_bodies(ref) if ref_relative is None else ref_relative
        root_angle = rot.angle(rot.mul(rot.conj(ref.root_quat), state.root_quat))
        body_angle = rot.angle(rot.mul(rot.conj(ref_quat_b), quat_b))
        return {
            "root_pos": np.sum((state.root_pos - ref.root_pos) ** 2, axis=-1),
            "root_ori": root_angle**2,
            "body_pos": np.mean(np.sum((pos_b - ref_pos_b) ** 2, axis=-1), axis=-1),
            "body_ori": np.mean(body_angle**2, axis=-1),
            "body_lin_vel": np.mean(
                np.sum((state.body_lin_vel_w - ref.body_lin_vel_w) ** 2, axis=-1), axis=-1
            ),
            "body_ang_vel": np.mean(
                np.sum((state.body_ang_vel_w - ref.body_ang_vel_w) ** 2, axis=-1), axis=-1
            ),
        }
    a, idx = _ANCHOR, _TRACKED
    ref_pos, ref_quat = torso_aligned_reference(state, ref) if aligned is None else aligned
    anchor_angle = rot.angle(rot.mul(rot.conj(ref.body_quat_w[:, a]), state.body_quat_w[:, a]))
    body_angle = rot.angle(rot.mul(rot.conj(ref_quat[:, idx]), state.body_quat_w[:, idx]))
    lin = state.body_lin_vel_w[:, idx] - ref.body_lin_vel_w[:, idx]
    ang = state.body_ang_vel_w[:, idx] - ref.body_ang_vel_w[:, idx]
    return {
        "root_pos": np.sum((state.body_pos_w[:, a] - ref.body_pos_w[:, a]) ** 2, axis=-1),
        "root_ori": anchor_angle**2,
        "body_pos": np.mean(np.sum((state.body_pos_w[:, idx] - ref_pos[:, idx]) ** 2, axis=-1), axis=-1),
        "body_ori": np.mean(body_angle**2, axis=-1),
        "body_lin_vel": np.mean(np.sum(lin**2, axis=-1), axis=-1),
        "body_ang_vel": np.mean(np.sum(ang**2, axis=-1), axis=-1),
    }


ERROR_METRICS: tuple[str, ...] = (
    "root_pos_w",
    "body_pos_w",
    "body_pos_rel",
    "joint",
    "tracked_pos_w",
    "tracked_pos_anchor",
    "ee_pos_w",
    "ee_pos_anchor",
)
"""The keys of :func:`error_metrics`."""


def error_metrics(
    state: RobotState,
    ref: RobotState,
    *,
    ref_relative: tuple[FloatArray, FloatArray] | None = None,
    aligned: tuple[FloatArray, FloatArray] | None = None,
) -> dict[str, FloatArray]:
    """Tracking errors in metres and radians, for evaluation, each (N,), whatever the reward's form.

    Args:
        state: The simulated robots (the G1's 30 bodies in MuJoCo order).
        ref: The reference at the same step.
        ref_relative: The reference's root-relative body poses, if already known.
        aligned: :func:`torso_aligned_reference` of this state and reference, if already known.

    Returns:
        ``root_pos_w``: distance of the root (pelvis) from the reference root [m];
        ``body_pos_w``: mean over all 30 bodies of the distance from the reference body in the world [m];
        ``body_pos_rel``: the same with each pose in its own full root frame [m];
        ``joint``: mean absolute joint angle error [rad];
        ``tracked_pos_w``: the world distance averaged over mjlab's 14 tracked bodies [m];
        ``tracked_pos_anchor``: mjlab's ``error_body_pos``, the distance from the reference carried onto
        the robot's anchor (:func:`anchor_aligned_reference`) averaged over the 14 bodies [m];
        ``ee_pos_w`` and ``ee_pos_anchor``: the same two over the wrists and ankles [m].
    """
    pos_b = root_relative_bodies(state)[0]
    ref_pos_b = root_relative_bodies(ref)[0] if ref_relative is None else ref_relative[0]
    aligned_pos = (torso_aligned_reference(state, ref) if aligned is None else aligned)[0]
    dist_w = np.linalg.norm(state.body_pos_w - ref.body_pos_w, axis=-1)
    dist_anchor = np.linalg.norm(state.body_pos_w - aligned_pos, axis=-1)
    return {
        "root_pos_w": np.linalg.norm(state.root_pos - ref.root_pos, axis=-1),
        "body_pos_w": np.mean(dist_w, axis=-1),
        "body_pos_rel": np.mean(np.linalg.norm(pos_b - ref_pos_b, axis=-1), axis=-1),
        "joint": np.mean(np.abs(state.joint_pos - ref.joint_pos), axis=-1),
        "tracked_pos_w": np.mean(dist_w[:, _TRACKED], axis=-1),
        "tracked_pos_anchor": np.mean(dist_anchor[:, _TRACKED], axis=-1),
        "ee_pos_w": np.mean(dist_w[:, _END_EFFECTORS], axis=-1),
        "ee_pos_anchor": np.mean(dist_anchor[:, _END_EFFECTORS], axis=-1),
    }


def reward_from_errors(
    errors: dict[str, FloatArray], cfg: TrackingRewardConfig = TrackingRewardConfig()
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """The tracking reward from :func:`tracking_errors`: (N,) total and each weighted term (N,)."""
    terms = {name: term(errors[name]) for name, term in cfg.terms.items()}
    total = np.sum(np.stack(list(terms.values())), axis=0)
    return total, terms


def tracking_reward(
    state: RobotState, ref: RobotState, cfg: TrackingRewardConfig = TrackingRewardConfig()
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """The tracking reward of N environments.

    Args:
        state: The simulated robots, leading shape (N,).
        ref: The reference at the same step, leading shape (N,).
        cfg: Terms and weights.

    Returns:
        (N,) total tracking reward in [0, ``cfg.max_tracking_reward``], and each weighted term (N,).
    """
    return reward_from_errors(tracking_errors(state, ref, form=cfg.form), cfg)


def action_rate(action: FloatArray, prev_action: FloatArray) -> FloatArray:
    """(N,) ``||a_t - a_{t-1}||^2`` of (N, A) actions."""
    return np.sum((action - prev_action) ** 2, axis=-1)


def soft_joint_limits(factor: float = 0.9) -> tuple[FloatArray, FloatArray]:
    """(29,) lower and upper soft limits [rad]: the joint ranges shrunk about their midpoints."""
    lower = np.array([j.lower for j in c.JOINTS])
    upper = np.array([j.upper for j in c.JOINTS])
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower) * factor
    return mid - half, mid + half


def joint_limit_violation(joint_pos: FloatArray, *, factor: float = 0.9) -> FloatArray:
    """(N,) summed excursions of (N, 29) joint angles beyond the soft limits [rad]; 0 inside them."""
    lower, upper = soft_joint_limits(factor)
    below = np.clip(lower - joint_pos, 0.0, None)
    above = np.clip(joint_pos - upper, 0.0, None)
    return np.sum(below + above, axis=-1)


def regularisation_penalty(
    action: FloatArray,
    prev_action: FloatArray,
    joint_pos: FloatArray,
    cfg: TrackingRewardConfig = TrackingRewardConfig(),
    *,
    self_contacts: FloatArray | None = None,
    ground_contacts: FloatArray | None = None,
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """The weighted regularisation terms, to be subtracted from the tracking reward.

    Args:
        action: (N, A) actions.
        prev_action: (N, A) previous actions.
        joint_pos: (N, 29) joint angles [rad].
        cfg: Weights.
        self_contacts: (N,) penetrating robot-robot contacts (none if omitted).
        ground_contacts: (N,) floor contacts of geoms other than the soles (none if omitted).

    Returns:
        (N,) total penalty (non-negative) and each weighted term (N,).
    """
    terms = {
        "action_rate": cfg.action_rate_weight * action_rate(action, prev_action),
        "joint_limit": cfg.joint_limit_weight
        * joint_limit_violation(joint_pos, factor=cfg.soft_limit_factor),
    }
    zeros = np.zeros(joint_pos.shape[0])
    terms["self_collision"] = cfg.self_collision_weight * (zeros if self_contacts is None else self_contacts)
    terms["ground_contact"] = cfg.ground_contact_weight * (
        zeros if ground_contacts is None else ground_contacts
    )
    return np.sum(np.stack(list(terms.values())), axis=0), terms


@dataclass(frozen=True)
class TerminationConfig:
    """Early-termination thresholds (the paper's values) and the episode length.

    Attributes:
        form: ``"mjlab"``: the anchor (torso) height, and the gravity direction in the anchor frame, as
            mjlab's ``bad_anchor_pos_z_only`` and ``bad_anchor_ori``; ``"root"``: the pelvis height and
            the full angle between the pelvis and its reference, heading included (the earlier form).
        base_height: Largest allowed |z - z_ref| of the anchor (mjlab form) or the root (root form) [m].
        base_orientation: mjlab form: largest allowed |g_z - g_z_ref| of the z components of the unit
            gravity vector in the robot's and in the reference's anchor frame [1] (0.8 is a tilt of about
            78 degrees from an upright reference); root form: largest allowed angle between the root and
            its reference [rad].
        extremity_height: Largest allowed |z_b - z_b_ref| of each extremity body [m].
        extremity_bodies: The bodies whose height is checked: ankles and wrists.
        episode_length_s: Time-out [s]; reaching it is not a failure.
    """

    form: Form = "mjlab"
    base_height: float = 0.25
    base_orientation: float = 0.8
    extremity_height: float = 0.25
    extremity_bodies: tuple[str, ...] = field(default=END_EFFECTORS)
    episode_length_s: float = 10.0

    def __post_init__(self) -> None:
        _check_form("form", self.form)


def body_indices(body_names: Sequence[str], wanted: Sequence[str]) -> NDArray[np.int64]:
    """Indices of ``wanted`` in ``body_names``."""
    missing = [n for n in wanted if n not in body_names]
    if missing:
        raise ValueError(f"body names: {', '.join(missing)} not among the bodies ({', '.join(body_names)})")
    return np.array([list(body_names).index(n) for n in wanted], dtype=np.int64)


def gravity_z_in_frame(quat: FloatArray) -> FloatArray:
    """(...,) z component of the unit gravity vector (0, 0, -1) in the frames of wxyz ``quat``:
    ``-R[2, 2]``, -1 when the frame is upright, +1 upside down."""
    x, y = quat[..., 1], quat[..., 2]
    return -(1.0 - 2.0 * (x * x + y * y))


def terminations(
    state: RobotState,
    ref: RobotState,
    cfg: TerminationConfig = TerminationConfig(),
    *,
    body_names: Sequence[str] = c.BODY_NAMES,
) -> dict[str, BoolArray]:
    """Failure conditions of N environments, each (N,) bool, and their union under ``"any"``.

    The time-out is not among them: see :func:`time_out`, which a value target must treat differently.

    Args:
        state: The simulated robots, leading shape (N,).
        ref: The reference at the same step.
        cfg: Thresholds.
        body_names: (B,) names of the bodies in ``body_pos_w``, MuJoCo order.
    """
    idx = body_indices(body_names, cfg.extremity_bodies)
    if cfg.form == "mjlab":
        a = int(body_indices(body_names, (ANCHOR_BODY,))[0])
        height_err = np.abs(state.body_pos_w[:, a, 2] - ref.body_pos_w[:, a, 2])
        # mjlab compares only the z component of gravity in each anchor frame: tilt, never heading.
        tilt_err = np.abs(
            gravity_z_in_frame(state.body_quat_w[:, a]) - gravity_z_in_frame(ref.body_quat_w[:, a])
        )
    else:
        height_err = np.abs(state.root_pos[:, 2] - ref.root_pos[:, 2])
        tilt_err = rot.angle(rot.mul(rot.conj(ref.root_quat), state.root_quat))
    extremity_err = np.abs(state.body_pos_w[:, idx, 2] - ref.body_pos_w[:, idx, 2])
    out = {
        "base_height": height_err > cfg.base_height,
        "base_orientation": tilt_err > cfg.base_orientation,
        "extremity_height": np.any(extremity_err > cfg.extremity_height, axis=-1),
    }
    out["any"] = out["base_height"] | out["base_orientation"] | out["extremity_height"]
    return out


def time_out(
    step: NDArray[np.int64], cfg: TerminationConfig = TerminationConfig(), *, control_dt: float = 0.02
) -> BoolArray:
    """(N,) whether each episode has reached its time limit after ``step`` control steps.

    ``control_dt`` is the control period [s] (0.02 s at 50 Hz).
    """
    max_steps = math.floor(cfg.episode_length_s / control_dt + 1e-9)
    return np.asarray(step) >= max_steps


@dataclass(frozen=True)
class ActionConfig:
    """The PD actuation of the policy's joint targets, from the robot constants in one place.

    Attributes:
        default_joint_pos: (29,) standing pose [rad], official joint order.
        action_scale: (29,) joint-target offset per unit action, 0.25 * effort / stiffness [rad].
        stiffness: (29,) kp [N m / rad].
        damping: (29,) kd [N m s / rad].
    """

    default_joint_pos: tuple[float, ...] = tuple(c.DEFAULT_JOINT_POS[n] for n in c.JOINT_NAMES)
    action_scale: tuple[float, ...] = tuple(c.ACTION_SCALE[n] for n in c.JOINT_NAMES)
    stiffness: tuple[float, ...] = tuple(c.STIFFNESS[n] for n in c.JOINT_NAMES)
    damping: tuple[float, ...] = tuple(c.DAMPING[n] for n in c.JOINT_NAMES)


def pd_targets(action: FloatArray, cfg: ActionConfig = ActionConfig()) -> FloatArray:
    """(N, 29) joint position targets [rad] for (N, 29) actions: default pose + scale * action."""
    if action.shape[-1] != len(cfg.default_joint_pos):
        raise ValueError(
            f"action: expected {len(cfg.default_joint_pos)} entries per row, got shape {action.shape}"
        )
    return np.asarray(cfg.default_joint_pos) + np.asarray(cfg.action_scale) * action
