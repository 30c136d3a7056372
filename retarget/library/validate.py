"""Validation of robot clips: is a clip sound, physically plausible, and safe to train a tracker on?

:func:`validate_clip` runs a fixed list of checks (:data:`CHECKS`), each against a threshold from a
frozen :class:`ValidationConfig`. The defaults live in ``data/validate.toml`` with their reasons; a user
file overrides them table by table (:func:`load_validation_config`). A check passes, fails, or is skipped
(switched off, or pointless because an earlier check found the data unusable: NaNs, wrong joint names).

The checks, in order:

- ``finite``: no NaN or infinity anywhere.
- ``consistency``: official joint and body names, a plausible frame rate, unit quaternions, and stored
  joint velocities that match the joint positions at the stated rate (a mislabelled fps fails here).
- ``kinematics``: stored body poses equal forward kinematics of the stored configurations.
- ``joint_range``, ``joint_velocity``, ``joint_acceleration``: against the G1's official ranges and
  velocity limits, and a sanity bound on acceleration.
- ``teleport``: jumps of the pelvis or any body between two frames; ``quaternion_flip``: sign flips
  between consecutive quaternions, which break interpolation and velocities.
- ``root_height``: pelvis height within a plausible band.
- ``ground_penetration``, ``foot_skating``, ``self_penetration``: from
  :func:`robostriker.retarget.metrics.clip_metrics` (one pass over the clip serves all three).
- ``torque``: floating-base inverse dynamics (:mod:`robostriker.retarget.library.torque`), joint torques
  against the effort limits; the value is the fraction of frames with any joint over its limit.

A :class:`ValidationReport` holds one :class:`CheckResult` per check and the time each took;
:meth:`ValidationReport.summary` is the JSON form that the motion library stores.
"""

from __future__ import annotations

import functools
import io
import logging
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.retarget import metrics
from robostriker.retarget.clip import RobotClip, load_clip
from robostriker.retarget.library import torque
from robostriker.retarget.library.validate_config import (
    ChatterConfig,
    ConsistencyConfig,
    FootSkatingConfig,
    GroundPenetrationConfig,
    JointAccelerationConfig,
    JointRangeConfig,
    JointVelocityConfig,
    KinematicsConfig,
    QuaternionFlipConfig,
    RootHeightConfig,
    SelfPenetrationConfig,
    TeleportConfig,
    TorqueConfig,
    ValidationConfig,
    load_validation_config,
)
from robostriker.retarget.post import finite_difference
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.kinematics import body_poses, robot_body_names
from robostriker.retarget.smoothness import joint_smoothness

# The thresholds live in validate_config.py; they are part of this module's interface too.
__all__ = [
    "CHECKS",
    "DEFAULT_CONFIG",
    "CheckResult",
    "ValidationConfig",
    "ValidationReport",
    "load_validation_config",
    "validate_clip",
    "validate_path",
    "validation_table",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

FLOOR_GEOM = "floor"
#: The shipped defaults, shared as a default argument (the config is frozen).
DEFAULT_CONFIG = ValidationConfig()
SOLE_SITES = ("left_sole", "right_sole")


# -- Results -----------------------------------------------------------------------------------------

Status = Literal["pass", "fail", "skip"]
Threshold = float | tuple[float, float] | None


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check.

    Attributes:
        name: The check (one of :data:`CHECKS`).
        status: ``"pass"``, ``"fail"`` or ``"skip"``.
        value: The measured quantity the threshold applies to (``None`` when skipped).
        threshold: The limit: one number, or a (low, high) band.
        unit: Unit of value and threshold.
        detail: One line for a person: where the worst case is (joint, body, frame), or why skipped.
        extra: Further JSON-friendly facts (per-joint fractions, peak ratios) for reports.
    """

    name: str
    status: Status
    value: float | None
    threshold: Threshold
    unit: str
    detail: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True unless the check failed (a skipped check does not fail a clip)."""
        return self.status != "fail"


def _json_safe(x: Any) -> Any:
    """Plain Python types for JSON: numpy scalars unwrapped, NaN and infinity as None."""
    if isinstance(x, Mapping):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


@dataclass(frozen=True)
class ValidationReport:
    """All checks of one clip.

    Attributes:
        name: The clip's name (file name, or whatever the caller passed).
        frames: Number of frames.
        fps: Frame rate [Hz].
        checks: One result per check, in the order of :data:`CHECKS`.
        timings: Seconds spent per check, plus ``clip_metrics`` for the one pass that feeds the ground,
            skating and self-penetration checks [s].
        config_digest: :meth:`ValidationConfig.digest` of the thresholds used.
    """

    name: str
    frames: int
    fps: float
    checks: tuple[CheckResult, ...]
    timings: dict[str, float]
    config_digest: str = ""

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the failed checks."""
        return tuple(c.name for c in self.checks if c.status == "fail")

    def check(self, name: str) -> CheckResult:
        """The result of the check called ``name``; a ValueError lists the valid names otherwise."""
        for c in self.checks:
            if c.name == name:
                return c
        raise ValueError(f"name: expected one of the checks {', '.join(CHECKS)}; got {name!r}")

    def summary(self) -> dict[str, Any]:
        """JSON-serialisable summary (for the library manifest and ``validate --json``).

        The same clip and thresholds give the same summary on any machine: timings are left out (they
        are in :attr:`timings`), so a manifest that stores summaries is reproducible byte for byte.
        """
        return _json_safe(
            {
                "passed": self.passed,
                "failed": list(self.failed),
                "frames": self.frames,
                "fps": self.fps,
                "config_digest": self.config_digest,
                "checks": {
                    c.name: {
                        "status": c.status,
                        "value": c.value,
                        "threshold": c.threshold,
                        "unit": c.unit,
                        "detail": c.detail,
                        **c.extra,
                    }
                    for c in self.checks
                },
            }
        )


# -- Shared state of one validation ------------------------------------------------------------------


@functools.cache
def _model() -> mujoco.MjModel:
    """The G1 on its floor, compiled once per process (validating a library reuses it)."""
    return g1_model.load_model(scene=True)


def _velocity_limits() -> dict[str, float]:
    return {j.name: j.motor.velocity for j in g1_constants.JOINTS}


class _Context:
    """The clip and the quantities several checks share, computed on first use."""

    def __init__(self, clip: RobotClip, timings: dict[str, float]):
        self.clip = clip
        self.model = _model()
        self.timings = timings
        self.qpos = clip.qpos
        self._metrics: dict[str, Any] | None = None

    def metrics(self) -> dict[str, Any]:
        if self._metrics is None:
            start = time.perf_counter()
            self._metrics = metrics.clip_metrics(
                self.model,
                self.qpos,
                fps=self.clip.fps,
                contacts=self.clip.contacts,
                sole_sites=SOLE_SITES,
                velocity_limits=_velocity_limits(),
                floor_geom=FLOOR_GEOM,
            )
            self.timings["clip_metrics"] = time.perf_counter() - start
        return self._metrics

    def at(self, frame: int) -> str:
        """A frame as a person reads it: index and time."""
        return f"frame {frame} ({frame / self.clip.fps:.2f} s)"


CheckFn = Callable[[_Context, Any], CheckResult]


def _result(
    name: str, failed: bool, value: float, threshold: Threshold, unit: str, detail: str = "", **extra: Any
) -> CheckResult:
    return CheckResult(name, "fail" if failed else "pass", float(value), threshold, unit, detail, extra)


# -- The checks --------------------------------------------------------------------------------------


def _check_finite(ctx: _Context, _: Any) -> CheckResult:
    clip = ctx.clip
    if clip.num_frames == 0:
        return _result("finite", True, 0.0, 0.0, "values", "the clip has no frames")
    arrays: dict[str, FloatArray] = {
        "fps": np.array([clip.fps]),
        "root_pos": clip.root_pos,
        "root_quat": clip.root_quat,
        "joint_pos": clip.joint_pos,
        "joint_vel": clip.joint_vel,
        "body_pos_w": clip.body_pos_w,
        "body_quat_w": clip.body_quat_w,
        "body_lin_vel_w": clip.body_lin_vel_w,
        "body_ang_vel_w": clip.body_ang_vel_w,
    }
    bad = 0
    first = ""
    for key, arr in arrays.items():
        mask = ~np.isfinite(arr)
        if mask.any():
            bad += int(mask.sum())
            if not first:
                index = np.unravel_index(int(np.argmax(mask)), arr.shape)
                first = f"{key}{list(map(int, index))} = {arr[index]}" + (
                    f" at {ctx.at(int(index[0]))}" if key != "fps" else ""
                )
    detail = f"{bad} non-finite values; first: {first}" if bad else "all values finite"
    return _result("finite", bad > 0, bad, 0.0, "values", detail)


def _check_consistency(ctx: _Context, cfg: ConsistencyConfig) -> CheckResult:
    clip = ctx.clip
    problems: list[str] = []
    if clip.joint_names != g1_constants.JOINT_NAMES:
        problems.append(
            f"joint names differ from the official G1 order ({', '.join(g1_constants.JOINT_NAMES)})"
        )
    if clip.body_names != robot_body_names(ctx.model):
        problems.append("body names differ from the G1 model's depth-first order")
    if not cfg.min_fps <= clip.fps <= cfg.max_fps:
        problems.append(f"fps {clip.fps:g} outside [{cfg.min_fps:g}, {cfg.max_fps:g}] Hz")
    quats = np.concatenate([clip.root_quat[:, None], clip.body_quat_w], axis=1)
    norm_err = float(np.max(np.abs(np.linalg.norm(quats, axis=-1) - 1.0)))
    if norm_err > cfg.quat_norm_tolerance:
        problems.append(f"quaternion norm off by {norm_err:.3g} (tolerance {cfg.quat_norm_tolerance:g})")
    vel_err = np.abs(clip.joint_vel - finite_difference(clip.joint_pos, fps=clip.fps))
    worst = float(vel_err.max()) if vel_err.size else 0.0
    if worst > cfg.velocity_tolerance:
        t, j = np.unravel_index(int(np.argmax(vel_err)), vel_err.shape)
        problems.append(
            f"stored joint_vel differs from d(joint_pos)/dt at {clip.fps:g} Hz by {worst:.3g} rad/s "
            f"({g1_constants.JOINT_NAMES[j]}, {ctx.at(int(t))}): is the fps right?"
        )
    detail = "; ".join(problems) if problems else "names, rate, quaternion norms and velocities agree"
    return _result(
        "consistency",
        bool(problems),
        worst,
        cfg.velocity_tolerance,
        "rad/s",
        detail,
        quat_norm_error=norm_err,
    )


def _check_kinematics(ctx: _Context, cfg: KinematicsConfig) -> CheckResult:
    clip = ctx.clip
    pos, quat = body_poses(ctx.model, ctx.qpos)
    pos_err = np.linalg.norm(pos - clip.body_pos_w, axis=-1)
    # q and -q are the same rotation: the angle of the relative rotation does not care.
    dot = np.abs(np.sum(rot.normalize(clip.body_quat_w) * quat, axis=-1))
    ang_err = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
    t, b = np.unravel_index(int(np.argmax(pos_err)), pos_err.shape)
    ta, ba = np.unravel_index(int(np.argmax(ang_err)), ang_err.shape)
    worst_pos, worst_ang = float(pos_err[t, b]), float(ang_err[ta, ba])
    failed = worst_pos > cfg.position_tolerance or worst_ang > cfg.angle_tolerance
    detail = (
        f"body poses vs forward kinematics: position {worst_pos * 1e3:.3g} mm ({clip.body_names[b]}, "
        f"{ctx.at(int(t))}), angle {worst_ang:.3g} rad ({clip.body_names[ba]}, {ctx.at(int(ta))}; "
        f"tolerance {cfg.angle_tolerance:g} rad)"
    )
    return _result(
        "kinematics", failed, worst_pos, cfg.position_tolerance, "m", detail, angle_error=worst_ang
    )


def _joint_ranges(model: mujoco.MjModel) -> tuple[FloatArray, FloatArray]:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in g1_constants.JOINT_NAMES]
    return model.jnt_range[ids, 0], model.jnt_range[ids, 1]


def _check_joint_range(ctx: _Context, cfg: JointRangeConfig) -> CheckResult:
    value = float(ctx.metrics()["joint_limit_violation_rad"])
    detail = "within the official ranges"
    extra: dict[str, Any] = {"frames": int(ctx.metrics()["joint_limit_violation_frames"])}
    if value > cfg.tolerance:
        lo, hi = _joint_ranges(ctx.model)
        q = ctx.clip.joint_pos
        excess = np.maximum(q - hi, lo - q)
        t, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        detail = (
            f"{g1_constants.JOINT_NAMES[j]} at {q[t, j]:.3f} rad, range [{lo[j]:.3f}, {hi[j]:.3f}], "
            f"{ctx.at(int(t))}; {extra['frames']} frames outside a range"
        )
        extra["joint"] = g1_constants.JOINT_NAMES[j]
    return _result("joint_range", value > cfg.tolerance, value, cfg.tolerance, "rad", detail, **extra)


def _check_joint_velocity(ctx: _Context, cfg: JointVelocityConfig) -> CheckResult:
    m = ctx.metrics()
    value = float(m["peak_joint_velocity_ratio"])
    joint = str(m["peak_joint_velocity_joint"])
    detail = f"peak {value:.3g} x limit at {joint}"
    if value > cfg.max_ratio:
        limit = np.array([_velocity_limits()[n] for n in g1_constants.JOINT_NAMES])
        ratio = np.abs(finite_difference(ctx.clip.joint_pos, fps=ctx.clip.fps)) / limit
        t = int(np.unravel_index(int(np.argmax(ratio)), ratio.shape)[0])
        over = int(np.count_nonzero(ratio.max(axis=1) > cfg.max_ratio))
        detail += f", {ctx.at(t)}; {over} frames over"
    return _result(
        "joint_velocity", value > cfg.max_ratio, value, cfg.max_ratio, "ratio", detail, joint=joint
    )


def _check_joint_acceleration(ctx: _Context, cfg: JointAccelerationConfig) -> CheckResult:
    clip = ctx.clip
    if clip.num_frames < 3:
        return _result("joint_acceleration", False, 0.0, cfg.max_acceleration, "rad/s^2", "too few frames")
    # The plain second difference: sharp on one-frame glitches, which is what this check is for.
    qdd = np.abs(np.diff(clip.joint_pos, 2, axis=0)) * clip.fps**2
    t, j = np.unravel_index(int(np.argmax(qdd)), qdd.shape)
    value = float(qdd[t, j])
    detail = f"peak {value:.4g} rad/s^2 at {g1_constants.JOINT_NAMES[j]}, {ctx.at(int(t) + 1)}"
    return _result(
        "joint_acceleration",
        value > cfg.max_acceleration,
        value,
        cfg.max_acceleration,
        "rad/s^2",
        detail,
        joint=g1_constants.JOINT_NAMES[j],
    )


def _check_chatter(ctx: _Context, cfg: ChatterConfig) -> CheckResult:
    clip = ctx.clip
    if clip.num_frames < 4:
        return _result("chatter", False, 0.0, cfg.max_fraction, "", "too few frames")
    s = joint_smoothness(clip.joint_pos, fps=clip.fps, threshold=cfg.threshold)
    failed = s.chatter_fraction > cfg.max_fraction or s.chatter_run_s > cfg.max_run
    detail = (
        f"{100 * s.chatter_fraction:.2f}% of (frame, joint) entries chatter (max {100 * cfg.max_fraction:g}%)"
    )
    if s.chatter_joint >= 0:
        joint = g1_constants.JOINT_NAMES[s.chatter_joint]
        detail += (
            f"; longest run {s.chatter_run_s:.3g} s (max {cfg.max_run:g} s) at {joint}, "
            f"{ctx.at(s.chatter_frame)}"
        )
    return _result(
        "chatter",
        failed,
        s.chatter_fraction,
        cfg.max_fraction,
        "",
        detail,
        run_s=s.chatter_run_s,
        joint=None if s.chatter_joint < 0 else g1_constants.JOINT_NAMES[s.chatter_joint],
    )


def _calm_after_first(
    speed: FloatArray, root_speed: FloatArray, spin: FloatArray, cfg: TeleportConfig
) -> bool:
    """Whether every step after the first stays within the teleport limits."""
    return bool(
        speed[1:].max(initial=0.0) <= cfg.max_body_speed
        and root_speed[1:].max(initial=0.0) <= cfg.max_root_speed
        and spin[1:].max(initial=0.0) <= cfg.max_root_angular_speed
    )


def _check_teleport(ctx: _Context, cfg: TeleportConfig) -> CheckResult:
    clip = ctx.clip
    if clip.num_frames < 2:
        return _result("teleport", False, 0.0, cfg.max_body_speed, "m/s", "a single frame cannot jump")
    speed = np.linalg.norm(np.diff(clip.body_pos_w, axis=0), axis=-1) * clip.fps
    t, b = np.unravel_index(int(np.argmax(speed)), speed.shape)
    body_speed = float(speed[t, b])
    root_speed_t = np.linalg.norm(np.diff(clip.root_pos, axis=0), axis=-1) * clip.fps
    tr = int(np.argmax(root_speed_t))
    q = rot.normalize(clip.root_quat)
    spin_t = rot.angle(rot.mul(q[1:], rot.conj(q[:-1]))) * clip.fps
    ts = int(np.argmax(spin_t))
    problems, frames = [], []
    if body_speed > cfg.max_body_speed:
        frames.append(int(t))
        problems.append(
            f"{clip.body_names[b]} jumps {body_speed / clip.fps:.3g} m ({body_speed:.3g} m/s) "
            f"after {ctx.at(int(t))}"
        )
    if root_speed_t[tr] > cfg.max_root_speed:
        frames.append(tr)
        problems.append(
            f"pelvis jumps {root_speed_t[tr] / clip.fps:.3g} m ({root_speed_t[tr]:.3g} m/s, limit "
            f"{cfg.max_root_speed:g}) after {ctx.at(tr)}"
        )
    if spin_t[ts] > cfg.max_root_angular_speed:
        frames.append(ts)
        problems.append(
            f"pelvis turns {spin_t[ts] / clip.fps:.3g} rad ({spin_t[ts]:.3g} rad/s, limit "
            f"{cfg.max_root_angular_speed:g}) after {ctx.at(ts)}"
        )
    if problems and set(frames) == {0} and _calm_after_first(speed, root_speed_t, spin_t, cfg):
        # Exporters that store the rest pose as frame 0 leave exactly this: one leap into the take.
        problems.append(
            "only the first frame jumps: a rest pose written before the take? (`robostriker retarget` drops "
            "one unless --keep-rest-pose)"
        )
    detail = (
        "; ".join(problems)
        if problems
        else (
            f"fastest: {clip.body_names[b]} {body_speed:.3g} m/s, pelvis {root_speed_t[tr]:.3g} m/s "
            f"and {spin_t[ts]:.3g} rad/s"
        )
    )
    return _result(
        "teleport",
        bool(problems),
        body_speed,
        cfg.max_body_speed,
        "m/s",
        detail,
        root_speed=float(root_speed_t[tr]),
        root_angular_speed=float(spin_t[ts]),
    )


def _check_quaternion_flip(ctx: _Context, _: QuaternionFlipConfig) -> CheckResult:
    clip = ctx.clip
    quats = np.concatenate([clip.root_quat[:, None], clip.body_quat_w], axis=1)
    names = ("root_quat", *(f"body_quat_w[{n}]" for n in clip.body_names))
    dots = np.sum(quats[1:] * quats[:-1], axis=-1)
    flips = dots < 0.0
    count = int(flips.sum())
    detail = "consecutive quaternions stay in one hemisphere"
    if count:
        t, k = np.unravel_index(int(np.argmax(flips)), flips.shape)
        detail = f"{count} sign flips; first: {names[k]} between {ctx.at(int(t))} and the next frame"
    return _result("quaternion_flip", count > 0, count, 0.0, "flips", detail)


def _check_root_height(ctx: _Context, cfg: RootHeightConfig) -> CheckResult:
    z = ctx.clip.root_pos[:, 2]
    lo, hi = int(np.argmin(z)), int(np.argmax(z))
    below, above = cfg.min_height - z[lo], z[hi] - cfg.max_height
    # The reported height is the one nearest to leaving the band (or farthest out of it).
    value = float(z[lo] if below >= above else z[hi])
    failed = below > 0 or above > 0
    detail = f"pelvis height {z[lo]:.3f} m ({ctx.at(lo)}) to {z[hi]:.3f} m ({ctx.at(hi)})"
    return _result(
        "root_height",
        failed,
        value,
        (cfg.min_height, cfg.max_height),
        "m",
        detail,
        min=float(z[lo]),
        max=float(z[hi]),
    )


def _check_ground_penetration(ctx: _Context, cfg: GroundPenetrationConfig) -> CheckResult:
    value = float(ctx.metrics()["ground_penetration_m"])
    detail = f"lowest collision geom {value * 1e3:.3g} mm below the floor"
    if value > cfg.max_depth:
        detail += f"; {_deepest_contact(ctx, with_floor=True)}"
    return _result("ground_penetration", value > cfg.max_depth, value, cfg.max_depth, "m", detail)


def _deepest_contact(ctx: _Context, *, with_floor: bool) -> str:
    """Frame and geoms of the deepest floor contact or self-contact (a second pass, only on failure).

    MuJoCo's collision pass measures penetration directly: a contact's ``dist`` is minus its depth.
    """
    model = ctx.model
    data_ = mujoco.MjData(model)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    depth, frame, pair = 0.0, 0, (-1, -1)
    for t in range(ctx.clip.num_frames):
        data_.qpos[:] = ctx.qpos[t]
        mujoco.mj_kinematics(model, data_)
        mujoco.mj_collision(model, data_)
        for c in data_.contact[: data_.ncon]:
            if (floor in (c.geom1, c.geom2)) == with_floor and -c.dist > depth:
                depth, frame, pair = -float(c.dist), t, (int(c.geom1), int(c.geom2))
    if pair[0] < 0:
        return "no contact found"
    a, b = (str(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)) for g in pair)
    where = f"{b if a == FLOOR_GEOM else a} in the floor" if with_floor else f"{a} in {b}"
    return f"{where} by {depth * 1e3:.3g} mm at {ctx.at(frame)}"


def _check_foot_skating(ctx: _Context, cfg: FootSkatingConfig) -> CheckResult:
    m = ctx.metrics()
    value = float(m["stance_skating_p95_mps"])
    mean = float(m["stance_skating_mean_mps"])
    detail = (
        f"stance sole speed p95 {value * 1e3:.3g} mm/s, mean {mean * 1e3:.3g} mm/s; "
        f"stance {ctx.clip.contacts.mean() * 100:.0f} % of foot-frames"
    )
    return _result(
        "foot_skating",
        value > cfg.max_speed,
        value,
        cfg.max_speed,
        "m/s",
        detail,
        mean=mean,
    )


def _check_self_penetration(ctx: _Context, cfg: SelfPenetrationConfig) -> CheckResult:
    m = ctx.metrics()
    value = float(m["self_penetration_max_m"])
    fraction = float(m["self_penetration_frames_frac"])
    detail = f"deepest {value * 1e3:.3g} mm; {fraction * 100:.1f} % of frames deeper than 1 mm"
    if value > cfg.max_depth:
        detail += f"; {_deepest_contact(ctx, with_floor=False)}"
    return _result(
        "self_penetration", value > cfg.max_depth, value, cfg.max_depth, "m", detail, frames_fraction=fraction
    )


def _check_torque(ctx: _Context, cfg: TorqueConfig) -> CheckResult:
    clip = ctx.clip
    result = torque.joint_torques(
        ctx.qpos, fps=clip.fps, contacts=clip.contacts, friction=cfg.friction, moment_length=cfg.moment_length
    )
    ratio = np.abs(result.tau) / torque.effort_limits()
    over = ratio > cfg.effort_scale
    frames_over = over.any(axis=1)
    value = float(frames_over.mean())
    t, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    per_joint = {
        g1_constants.JOINT_NAMES[k]: float(over[:, k].mean())
        for k in np.argsort(-over.mean(axis=0))
        if over[:, k].any()
    }
    listed = ", ".join(f"{n} {f * 100:.1f} %" for n, f in list(per_joint.items())[:4])
    # The share of the body weight that the feet cannot carry tells an unbalanced clip from a weak motor.
    weight = float(sum(b.inertial.mass for b in g1_constants.BODIES) * 9.81)
    unsupported = result.unsupported_force() > 0.1 * weight
    detail = (
        f"{value * 100:.1f} % of frames over the limit; peak {ratio[t, j]:.3g} x at "
        f"{g1_constants.JOINT_NAMES[j]} ({result.tau[t, j]:.4g} N m, {ctx.at(int(t))})"
        + (f"; over: {listed}" if listed else "")
        + f"; the feet cannot carry the pelvis (over 10 % of the body weight missing) in "
        f"{unsupported.mean() * 100:.0f} % of frames"
    )
    return _result(
        "torque",
        value > cfg.max_frame_fraction,
        value,
        cfg.max_frame_fraction,
        "fraction",
        detail,
        peak_ratio=float(ratio[t, j]),
        peak_joint=g1_constants.JOINT_NAMES[j],
        joints_over=per_joint,
        unsupported_fraction=float(unsupported.mean()),
    )


#: Every check in the order it runs: name, function, and whether a failure makes later checks pointless.
_CHECKS: tuple[tuple[str, CheckFn, bool], ...] = (
    ("finite", _check_finite, True),
    ("consistency", _check_consistency, False),
    ("kinematics", _check_kinematics, False),
    ("joint_range", _check_joint_range, False),
    ("joint_velocity", _check_joint_velocity, False),
    ("joint_acceleration", _check_joint_acceleration, False),
    ("chatter", _check_chatter, False),
    ("teleport", _check_teleport, False),
    ("quaternion_flip", _check_quaternion_flip, False),
    ("root_height", _check_root_height, False),
    ("ground_penetration", _check_ground_penetration, False),
    ("foot_skating", _check_foot_skating, False),
    ("self_penetration", _check_self_penetration, False),
    ("torque", _check_torque, False),
)
CHECKS: tuple[str, ...] = tuple(name for name, _, _ in _CHECKS)
"""Names of the checks, in the order they run and report."""


def validate_clip(
    clip: RobotClip, *, config: ValidationConfig = DEFAULT_CONFIG, name: str = "clip"
) -> ValidationReport:
    """Run every check on ``clip``.

    Args:
        clip: The robot clip.
        config: Thresholds (see :func:`load_validation_config`).
        name: How the report names the clip.
    """
    timings: dict[str, float] = {}
    ctx = _Context(clip, timings)
    results: list[CheckResult] = []
    blocked = ""
    for check, fn, fatal in _CHECKS:
        section = getattr(config, check, None)
        if section is not None and not section.enabled:
            results.append(CheckResult(check, "skip", None, None, "", "disabled in the config"))
            continue
        if blocked:
            results.append(CheckResult(check, "skip", None, None, "", f"skipped: {blocked}"))
            continue
        start = time.perf_counter()
        shared_before = timings.get("clip_metrics", 0.0)
        result = fn(ctx, section)
        # The first check that needs the shared metrics pass triggers it; that time is booked apart.
        timings[check] = time.perf_counter() - start - (timings.get("clip_metrics", 0.0) - shared_before)
        results.append(result)
        if result.status == "fail" and fatal:
            blocked = f"{check} failed"
        if check == "consistency" and (
            clip.joint_names != g1_constants.JOINT_NAMES or clip.body_names != robot_body_names(ctx.model)
        ):
            blocked = "the clip's joints or bodies are not the G1's"
    report = ValidationReport(
        name=name,
        frames=clip.num_frames,
        fps=clip.fps,
        checks=tuple(results),
        timings=timings,
        config_digest=config.digest(),
    )
    logger.info("%s: %s", name, "pass" if report.passed else f"FAIL ({', '.join(report.failed)})")
    return report


def validate_path(
    path: str | os.PathLike[str], *, config: ValidationConfig = DEFAULT_CONFIG
) -> list[ValidationReport]:
    """Validate one clip file, or every ``.npz`` clip under a folder (recursively, sorted).

    Raises:
        InputError: The path does not exist, holds no clips, or a file is not a robot clip.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.rglob("*.npz") if not p.name.startswith("."))
        if not files:
            raise InputError("no .npz clips found in this folder", path=path)
    elif path.is_file():
        files = [path]
    else:
        raise InputError("no such file or folder", path=path)
    reports = []
    for file in files:
        name = str(file.relative_to(path)) if path.is_dir() else file.name
        reports.append(validate_clip(load_clip(file), config=config, name=name))
    return reports


def _cell(result: CheckResult, scale: float, fmt: str) -> str:
    if result.status == "skip" or result.value is None:
        return "-"
    text = format(result.value * scale, fmt)
    return f"{text} ✗" if result.status == "fail" else text


def validation_table(reports: Sequence[ValidationReport], *, width: int = 120) -> str:
    """A per-clip table of the key values and the failed checks, then one line per failure, as plain
    text without colour codes (the CLI prints it)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="validate", title_justify="left")
    table.add_column("clip", no_wrap=True)
    table.add_column("frames", justify="right")
    table.add_column("result")
    # Units are in the legend under the table, so that the columns stay narrow.
    for header in ("vel/lim", "acc", "ground", "skate", "self pen", "torque %"):
        table.add_column(header, justify="right")
    table.add_column("failed", overflow="fold")
    for r in reports:
        table.add_row(
            r.name,
            str(r.frames),
            "pass" if r.passed else "FAIL",
            _cell(r.check("joint_velocity"), 1.0, ".3g"),
            _cell(r.check("joint_acceleration"), 1.0, ".4g"),
            _cell(r.check("ground_penetration"), 1e3, ".3g"),
            _cell(r.check("foot_skating"), 1e3, ".3g"),
            _cell(r.check("self_penetration"), 1e3, ".3g"),
            _cell(r.check("torque"), 100.0, ".1f"),
            ", ".join(r.failed) or "-",
        )
    console = Console(file=io.StringIO(), width=width, color_system=None, force_terminal=False)
    console.print(table)
    for r in reports:
        for c in r.checks:
            if c.status == "fail":
                console.print(f"{r.name}: {c.name}: {c.detail}", soft_wrap=True)
    console.print(
        "units: vel/lim = peak joint speed / limit, acc rad/s², ground and self pen mm, skate mm/s (p95), "
        "torque % = frames with a joint over its limit",
        soft_wrap=True,
    )
    console.print(f"{sum(r.passed for r in reports)} of {len(reports)} clips pass")
    return console.file.getvalue()  # type: ignore[attr-defined]
