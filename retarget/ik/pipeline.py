"""One clip, start to finish: human input -> targets -> foot lock -> IK -> height -> post -> (balance) ->
robot clip.

The steps live in their own modules; this one only wires them together and measures what they did.
"""

from __future__ import annotations

import fnmatch
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget import metrics, post
from robostriker.retarget.clip import RobotClip
from robostriker.retarget.config import RetargetConfig, SolverConfig
from robostriker.retarget.ik import contact
from robostriker.retarget.ik.frame_solver import FrameRetargeter, IKResult
from robostriker.retarget.ik.human import HumanInput
from robostriker.retarget.ik.mink_solver import MinkRetargeter
from robostriker.retarget.ik.targets import SIDES, TargetSet, build_targets
from robostriker.retarget.metrics import lowest_over_clip
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.geometry import frame_id, rest_geometry
from robostriker.retarget.robot.kinematics import clip_from_qpos

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

FLOOR_GEOM = "floor"


@dataclass(frozen=True)
class RetargetResult:
    """A retargeted clip and how it was made.

    Attributes:
        clip: The robot clip at the output rate.
        metrics: Quality metrics (see :mod:`metrics`) and timings.
        qpos_source_rate: (T, nq) the solved trajectory at the source rate, after the height correction.
        targets: The IK targets at the source rate.
    """

    clip: RobotClip
    metrics: dict[str, Any]
    qpos_source_rate: FloatArray
    targets: TargetSet


def velocity_limits() -> dict[str, float]:
    """Official joint velocity limits of the G1 [rad/s]."""
    return {j.name: j.motor.velocity for j in g1_constants.JOINTS}


def ik_self_collision_pairs() -> list[tuple[str, str]]:
    """The model's self-collision pairs without the sole contact points (the foot geoms cover the feet)."""
    soles = {g for names in g1_model.SOLE_CONTACT_GEOMS.values() for g in names}
    return [(a, b) for a, b in g1_model.self_collision_pairs() if a not in soles and b not in soles]


def ik_floor_geoms() -> list[str]:
    """Geoms the IK keeps above the floor: every collision geom, with each sole's four corner points
    standing in for its row of contact points (the points between them cannot go lower than the corners
    of a rigid flat sole)."""
    out: list[str] = []
    soles = g1_model.SOLE_CONTACT_GEOMS
    sole_names = {g for names in soles.values() for g in names}
    out += [g.name for g in g1_model.COLLISION_GEOMS if g.name not in sole_names]
    for names in soles.values():
        geoms = [g for g in g1_model.COLLISION_GEOMS if g.name in names]
        xs = sorted({g.pos[0] for g in geoms})
        out += [g.name for g in geoms if g.pos[0] in (xs[0], xs[-1])]
    return out


def stance_flags(
    human: HumanInput, targets: TargetSet, floor_z: FloatArray, config: RetargetConfig
) -> NDArray[np.bool_]:
    """(T, 2) stance of the left and right foot: the file's own contacts where allowed, else detected."""
    if config.stance.use_source_contacts and human.foot_contacts is not None:
        return contact.remove_short_phases_2d(
            human.foot_contacts, round(config.stance.min_duration * human.fps)
        )
    low = human.low_points_z()
    flags = [
        contact.detect_stance(
            low[:, k],
            0.5 * (human.pos_w[f"{s}_foot"][:, :2] + human.pos_w[f"{s}_toe"][:, :2]),
            floor_z,
            fps=human.fps,
            config=config.stance,
        )
        for k, s in enumerate(SIDES)
    ]
    return np.stack(flags, axis=1)


def _site_positions(model: mujoco.MjModel, qpos: FloatArray, sites: list[str]) -> FloatArray:
    data = mujoco.MjData(model)
    ids = [frame_id(model, f"site:{s}")[1] for s in sites]
    out = np.empty((len(qpos), len(sites), 3))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[ids]
    return out


def height_correction(model: mujoco.MjModel, qpos: FloatArray) -> float:
    """The smallest lift of the whole clip that puts every collision geom on or above the floor [m]."""
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    geoms = np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    geoms = geoms[geoms != floor]
    return float(max(0.0, -lowest_over_clip(model, qpos, geoms).min()))


def smoothing_cost_scale(
    targets: TargetSet, cost_scale: Mapping[str, FloatArray], entries: tuple[str, ...]
) -> dict[str, FloatArray]:
    """The smoothing pass's factors on the target weights: ``cost_scale`` times the factor of the last
    ``"PATTERN=FACTOR"`` entry that names each target (``config.smooth_target_scales``)."""
    names = list(targets.pos_w)
    factor = dict.fromkeys(names, 1.0)
    for entry in entries:
        pattern, sep, value = entry.partition("=")
        try:
            f = float(value)
        except ValueError:
            f = -1.0
        if not sep or not (f > 0 and np.isfinite(f)):
            raise ValueError(
                "config.smooth_target_scales: expected 'PATTERN=FACTOR' with a finite factor > 0, "
                f"got {entry!r}"
            )
        hits = [n for n in names if fnmatch.fnmatchcase(n, pattern.strip())]
        if not hits:
            raise ValueError(
                f"config.smooth_target_scales: {pattern!r} names no target; targets: {', '.join(names)}"
            )
        factor.update(dict.fromkeys(hits, f))
    out = {k: np.asarray(v, dtype=np.float64) for k, v in cost_scale.items()}
    for name, f in factor.items():
        if f != 1.0:
            out[name] = f * out.get(name, np.ones(len(targets.pos_w[name])))
    return out


def solve_smoothed(
    solver: FrameRetargeter,
    targets: TargetSet,
    *,
    q_init: FloatArray,
    cost_scale: dict[str, FloatArray],
    config: SolverConfig,
    fps: float,
) -> IKResult:
    """The IK in two passes: solve every frame, then solve again towards the first pass smoothed.

    Near a singular pose (a stretched knee under a locked sole, a shoulder's yaw with the elbow straight)
    the per-frame objective is nearly flat, and a frame-by-frame solve stops each frame at a different
    point of the Gauss-Newton steps' swing: chatter. The first pass is that solve; its trajectory,
    smoothed by a Gaussian of ``smooth_sigma`` seconds, becomes the reference of the second, which starts
    each frame there and pulls every joint towards it with ``smooth_cost``, with every target, limit, hold
    and contact of the first (the fists weighted up by ``smooth_target_scales``). The pull makes each
    frame's objective well-conditioned, and it depends on the clip only through a window of a few sigma
    around the frame, not on the history of the solve: a trimmed copy of a clip still agrees with the
    original a few seconds after the cut. (A pull towards
    the previous frames' extrapolation smooths as well, but keeps a trimmed copy on whatever arm branch it
    started on.)
    """
    # Checked before the first pass, so that a bad entry fails at once, not after minutes of solving.
    second_scale = smoothing_cost_scale(targets, cost_scale, config.smooth_target_scales)
    first = solver.solve(targets, q_init=q_init, cost_scale=cost_scale)
    if not (config.smooth_cost > 0 and config.smooth_sigma > 0):
        return first
    reference = post.smooth_qpos(first.qpos, fps=fps, sigma=config.smooth_sigma)
    second = solver.solve(targets, q_init=q_init, cost_scale=second_scale, reference=reference)
    return IKResult(
        qpos=second.qpos,
        iterations=first.iterations + second.iterations,
        solve_time=first.solve_time + second.solve_time,
        relaxed_steps=first.relaxed_steps + second.relaxed_steps,
        unheld_steps=first.unheld_steps + second.unheld_steps,
    )


ANKLE_MARGIN = 0.05
"""Room left between a sole target's implied ankle pitch and the joint's limit [rad]."""


def _ankle_pitch_range(model: mujoco.MjModel, side: str) -> tuple[float, float]:
    """The ankle pitch range the sole targets keep within [rad]: the joint's, less a margin that leaves
    the IK room to meet the sole's position too."""
    low, high = model.jnt_range[model.joint(f"{side}_ankle_pitch_joint").id]
    return float(low) + ANKLE_MARGIN, float(high) - ANKLE_MARGIN


def retarget_human(
    human: HumanInput, *, config: RetargetConfig, model: mujoco.MjModel | None = None
) -> RetargetResult:
    """Retarget one normalised human clip to the G1."""
    t_start = time.perf_counter()
    model = model if model is not None else g1_model.load_model(scene=True)
    rest = rest_geometry(model, list(config.points.values()))
    floor_z = contact.human_floor(human.low_points_z(), fps=human.fps, window=config.stance.floor_window)
    targets = build_targets(
        human.pos_w,
        lengths=human.lengths,
        floor_z=floor_z,
        foot_pitch=human.foot_pitch,
        rest=rest,
        config=config,
        ankle_pitch_range={s: _ankle_pitch_range(model, s) for s in SIDES},
    )
    stance = stance_flags(human, targets, floor_z, config)
    cost_scale: dict[str, FloatArray] = {}
    for k, s in enumerate(SIDES):
        locked = contact.lock_foot(
            targets.pos_w[f"{s}_sole"],
            targets.rot_w[f"{s}_sole"],
            stance[:, k],
            fps=human.fps,
            config=config.stance,
        )
        targets.pos_w[f"{s}_sole"] = locked.pos_w
        targets.rot_w[f"{s}_sole"] = locked.rot_w
        cost_scale[f"{s}_sole"] = locked.weight

    q_init = g1_model.default_qpos()
    q_init[:3] = targets.pos_w["pelvis"][0]
    q_init[3:7] = rot.from_matrix(targets.rot_w["pelvis"][0])
    # Both backends take the same targets, limits and weights; placo solves them on the URDF export and
    # is imported only when asked for (it loads pinocchio and coal).
    solver_cls: type[FrameRetargeter] = MinkRetargeter
    if config.solver.backend == "placo":
        from robostriker.retarget.ik.placo_solver import PlacoRetargeter

        solver_cls = PlacoRetargeter
    solver = solver_cls(
        model,
        weights=config.tasks,
        frame=targets.frame,
        config=config.solver,
        velocity_limits=velocity_limits(),
        frame_period=1.0 / human.fps,
        collision_groups=config.collision.body_pairs(),
        collision_pairs=() if config.collision.pairs else ik_self_collision_pairs(),
        floor_geom=FLOOR_GEOM,
        posture_target=g1_model.default_qpos(),
        floor_pairs_geoms=ik_floor_geoms(),
    )
    t_prep = time.perf_counter()
    ik = solve_smoothed(
        solver, targets, q_init=q_init, cost_scale=cost_scale, config=config.solver, fps=human.fps
    )
    qpos = ik.qpos.copy()
    lift = height_correction(model, qpos) if config.solver.floor else 0.0
    qpos[:, 2] += lift

    # Target errors at the source rate, on the solved (not yet smoothed) trajectory.
    sites = [targets.frame[f"{s}_{p}"].split(":", 1)[1] for p in ("fist", "sole") for s in SIDES]
    site_pos = _site_positions(model, ik.qpos, sites)
    fist_err = np.stack(
        [np.linalg.norm(site_pos[:, k] - targets.pos_w[f"{s}_fist"], axis=1) for k, s in enumerate(SIDES)], 1
    )
    foot_err = np.stack(
        [
            np.linalg.norm(site_pos[:, 2 + k] - targets.pos_w[f"{s}_sole"], axis=1)
            for k, s in enumerate(SIDES)
        ],
        1,
    )

    fps_out = config.post.fps
    smooth = post.smooth_qpos(qpos, fps=human.fps, sigma=config.post.smoothing_sigma)
    out_q = post.resample_qpos(smooth, fps_in=human.fps, fps_out=fps_out)
    T_out = len(out_q)
    src_index = np.minimum(
        np.round(np.arange(T_out) / fps_out * human.fps).astype(np.int64), human.num_frames - 1
    )
    contacts_out = stance[src_index]
    balance_metrics: dict[str, float] = {}
    if config.balance.enabled:
        from robostriker.retarget.ik.balance import balance_qpos

        out_q, contacts_out, balance_report = balance_qpos(
            model, out_q, contacts=contacts_out, fps=fps_out, config=config.balance
        )
        balance_metrics = balance_report.to_metrics()
    human_names = tuple(sorted(human.pos_w))
    human_pos = np.stack([human.pos_w[n] for n in human_names], axis=1)
    clip = clip_from_qpos(
        model,
        out_q,
        fps=fps_out,
        contacts=contacts_out,
        source_fps=human.fps,
        human_names=human_names,
        human_pos_w=post.resample_positions(human_pos, fps_in=human.fps, fps_out=fps_out),
    )
    t_end = time.perf_counter()
    m: dict[str, Any] = metrics.clip_metrics(
        model,
        out_q,
        fps=fps_out,
        contacts=contacts_out,
        sole_sites=[targets.frame[f"{s}_sole"].split(":", 1)[1] for s in SIDES],
        velocity_limits=velocity_limits(),
        floor_geom=FLOOR_GEOM,
    )
    m.update(metrics.target_errors({"fist": fist_err, "foot": foot_err}))
    m.update(balance_metrics)
    m.update(
        {
            "solved_frames": human.num_frames,
            "solved_fps": human.fps,
            "height_m": human.height,
            "scale_leg": targets.scale.leg,
            "scale_arm_left": targets.scale.arm_left,
            "scale_arm_right": targets.scale.arm_right,
            "height_lift_m": lift,
            "ik_iterations_mean": float(ik.iterations.mean()),
            "ik_relaxed_steps": ik.relaxed_steps,
            "ik_unheld_steps": ik.unheld_steps,
            "ik_backend": config.solver.backend,
            "ik_time_s": ik.solve_time,
            "ik_frames_per_s": human.num_frames / max(ik.solve_time, 1e-9),
            "prepare_time_s": t_prep - t_start,
            "solve_time_s": t_end - t_start,
            "frames_per_s": human.num_frames / max(t_end - t_start, 1e-9),
            "stance_fraction_left": float(stance[:, 0].mean()),
            "stance_fraction_right": float(stance[:, 1].mean()),
            "foot_pitch_left_rad": human.foot_pitch["left"],
            "foot_pitch_right_rad": human.foot_pitch["right"],
            "foot_pitch_from": ",".join(sorted(set((human.foot_pitch_source or {}).values()))) or "rest",
        }
    )
    return RetargetResult(clip=clip, metrics=m, qpos_source_rate=qpos, targets=targets)
