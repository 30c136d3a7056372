"""Reward, termination and action mapping of the motion-tracking environment (Stage I).

Everything here is batched numpy over N environments and free of simulator state, so it can be tested
against hand-built states and reused by any backend that produces :class:`RobotState` batches.

Tracking terms follow the DeepMimic / BeyondMimic form ``weight * exp(-e / sigma^2)``, where ``e`` is a
squared error:

- root position: ``e = ||p_root - p_root_ref||^2`` [m^2];
- root orientation: ``e = theta^2``, theta the angle of ``q_root_ref^-1 q_root`` [rad^2];
- body position relative to the root: ``e = mean_b ||R_root^T (p_b - p_root) - R_ref^T (p_b_ref - p_ref)||^2``
  over all B bodies, i.e. in the *full* root frame of each (robot and reference) [m^2];
- body orientation relative to the root: ``e = mean_b theta_b^2``, theta_b the angle between
  ``q_root^-1 q_b`` and ``q_ref^-1 q_b_ref`` [rad^2];
- body linear and angular velocity: ``e = mean_b ||v_b - v_b_ref||^2`` in the world frame [(m/s)^2],
  [(rad/s)^2].

"mean_b" is the mean over bodies of the squared norm (not the squared mean norm), so a single badly
tracked body costs as much regardless of how many bodies the model has. The full root frame is chosen
over a heading-aligned one because the root orientation term already penalises tilt on its own, and the
relative terms should then judge only the pose of the limbs against the pelvis, which is what the
pelvis-anchored BeyondMimic reward does with its anchor body.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget import g1_constants as c
from robostriker.skills.reference import RobotState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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
        root_pos: Root position term, sigma [m].
        root_ori: Root orientation term, sigma [rad].
        body_pos: Root-relative body position term, sigma [m].
        body_ori: Root-relative body orientation term, sigma [rad].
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


def tracking_errors(
    state: RobotState,
    ref: RobotState,
    *,
    ref_relative: tuple[FloatArray, FloatArray] | None = None,
    with_relative: bool = False,
) -> dict[str, FloatArray]:
    """The squared error of each tracking term (see the module docstring), each (N,).

    Args:
        state: The simulated robots, leading shape (N,).
        ref: The reference at the same step.
        ref_relative: The reference's root-relative body poses, if already known (they depend only on
            the clip frame, so a reference can precompute them).
        with_relative: Also return the robots' and the reference's root-relative body positions
            (``"pos_b"``, ``"ref_pos_b"``, each (N, B, 3) [m]), for error metrics in metres.
    """
    pos_b, quat_b = root_relative_bodies(state)
    ref_pos_b, ref_quat_b = root_relative_bodies(ref) if ref_relative is None else ref_relative
    root_angle = rot.angle(rot.mul(rot.conj(ref.root_quat), state.root_quat))
    body_angle = rot.angle(rot.mul(rot.conj(ref_quat_b), quat_b))
    out = {
        "root_pos": np.sum((state.root_pos - ref.root_pos) ** 2, axis=-1),
        "root_ori": root_angle**2,
        "body_pos": np.mean(np.sum((pos_b - ref_pos_b) ** 2, axis=-1), axis=-1),
        "body_ori": np.mean(body_angle**2, axis=-1),
        "body_lin_vel": np.mean(np.sum((state.body_lin_vel_w - ref.body_lin_vel_w) ** 2, axis=-1), axis=-1),
        "body_ang_vel": np.mean(np.sum((state.body_ang_vel_w - ref.body_ang_vel_w) ** 2, axis=-1), axis=-1),
    }
    if with_relative:
        out["pos_b"] = pos_b
        out["ref_pos_b"] = ref_pos_b
    return out


def error_metrics(state: RobotState, ref: RobotState, errors: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """Tracking errors in metres and radians, for evaluation, each (N,).

    Args:
        state: The simulated robots.
        ref: The reference at the same step.
        errors: :func:`tracking_errors` of the same pair, computed ``with_relative``.

    Returns:
        ``root_pos_w``: distance of the root from the reference root [m]; ``body_pos_w``: mean over the
        bodies of the distance from the reference body in the world [m]; ``body_pos_rel``: the same with
        each pose in its own root frame [m]; ``joint``: mean absolute joint angle error [rad].
    """
    return {
        "root_pos_w": np.linalg.norm(state.root_pos - ref.root_pos, axis=-1),
        "body_pos_w": np.mean(np.linalg.norm(state.body_pos_w - ref.body_pos_w, axis=-1), axis=-1),
        "body_pos_rel": np.mean(np.linalg.norm(errors["pos_b"] - errors["ref_pos_b"], axis=-1), axis=-1),
        "joint": np.mean(np.abs(state.joint_pos - ref.joint_pos), axis=-1),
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
    return reward_from_errors(tracking_errors(state, ref), cfg)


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
        base_height: Largest allowed |z_root - z_root_ref| [m].
        base_orientation: Largest allowed angle between the root and its reference [rad].
        extremity_height: Largest allowed |z_b - z_b_ref| of each extremity body [m].
        extremity_bodies: The bodies whose height is checked: ankles and wrists.
        episode_length_s: Time-out [s]; reaching it is not a failure.
    """

    base_height: float = 0.25
    base_orientation: float = 0.8
    extremity_height: float = 0.25
    extremity_bodies: tuple[str, ...] = field(
        default=(
            "left_ankle_roll_link",
            "right_ankle_roll_link",
            "left_wrist_yaw_link",
            "right_wrist_yaw_link",
        )
    )
    episode_length_s: float = 10.0


def body_indices(body_names: Sequence[str], wanted: Sequence[str]) -> NDArray[np.int64]:
    """Indices of ``wanted`` in ``body_names``."""
    missing = [n for n in wanted if n not in body_names]
    if missing:
        raise ValueError(f"body names: {', '.join(missing)} not among the bodies ({', '.join(body_names)})")
    return np.array([list(body_names).index(n) for n in wanted], dtype=np.int64)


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
    height_err = np.abs(state.root_pos[:, 2] - ref.root_pos[:, 2])
    angle = rot.angle(rot.mul(rot.conj(ref.root_quat), state.root_quat))
    extremity_err = np.abs(state.body_pos_w[:, idx, 2] - ref.body_pos_w[:, idx, 2])
    out = {
        "base_height": height_err > cfg.base_height,
        "base_orientation": angle > cfg.base_orientation,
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
