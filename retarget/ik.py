"""Frame-by-frame IK with mink: warm-started, iterated to convergence, with every limit in the QP.

The limits are passed to ``mink.solve_ik`` as ``limits=``: joint ranges (``ConfigurationLimit``), the
official joint velocity limits at the clip's frame rate (:class:`~.limits.FrameVelocityLimit`, which
bounds the whole step from the previous frame, not each iteration), and collision avoidance between
arm and torso, arm and arm, leg and leg, hand and head, and every collision geom and the floor.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray
from robostriker.mocap import rotations as rot
from robostriker.retarget.config import SolverConfig, TaskWeight
from robostriker.retarget.collision import FloorLimit, SeparationLimit
from robostriker.retarget.limits import FrameVelocityLimit, StepLimit
from robostriker.retarget.robot_geometry import parse_frame_ref
from robostriker.retarget.targets import TargetSet

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """The solved trajectory.

    Attributes:
        qpos: (T, nq) configurations (free-joint position, wxyz quaternion, then joint angles).
        iterations: (T,) IK iterations spent on each frame.
        solve_time: Wall time of the IK loop [s].
        relaxed_steps: QP steps that had to drop a limit because the limits contradicted each other.
    """

    qpos: FloatArray
    iterations: NDArray[np.int64]
    solve_time: float
    relaxed_steps: int = 0


def geoms_of_bodies(model: mujoco.MjModel, bodies: Sequence[str]) -> list[int]:
    """Ids of the collision geoms (contype or conaffinity set) attached to the named bodies."""
    ids: list[int] = []
    for name in bodies:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            valid = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
            raise ValueError(f"bodies: no body {name!r}; valid names: {', '.join(map(str, valid))}")
        for g in range(model.ngeom):
            if model.geom_bodyid[g] == bid and (model.geom_contype[g] or model.geom_conaffinity[g]):
                ids.append(g)
    return ids


def _geom_id(model: mujoco.MjModel, name: str) -> int:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if gid < 0:
        raise ValueError(f"collision_pairs: the model has no geom {name!r}")
    return gid


def _extrapolate(model: mujoco.MjModel, q0: FloatArray, q1: FloatArray, lo: FloatArray, hi: FloatArray, idx: NDArray[np.int64]) -> FloatArray:
    """q1 moved on by the step from q0 to q1 (on the configuration manifold), clipped to the joint ranges."""
    dq = np.zeros(model.nv)
    mujoco.mj_differentiatePos(model, dq, 1.0, q0, q1)
    out = q1.copy()
    mujoco.mj_integratePos(model, out, dq, 1.0)
    out[idx] = np.clip(out[idx], lo, hi)
    return out


class MinkRetargeter:
    """Solves a :class:`~.targets.TargetSet` frame by frame.

    Args:
        model: Robot model, with a floor plane geom if ``config.floor`` is on.
        weights: Target name -> IK weights (targets without weights are ignored).
        frame: Target name -> robot frame reference.
        config: Solver settings.
        velocity_limits: Joint name -> official velocity limit [rad/s].
        frame_period: Time between the frames that will be solved [s].
        collision_groups: Pairs of body-name lists whose geoms must not interpenetrate.
        collision_pairs: Explicit pairs of geom names that must not interpenetrate.
        floor_geom: Name of the floor geom.
        posture_target: (nq,) configuration of the weak posture task (default: the model's qpos0).
        floor_pairs_geoms: Geoms kept above the floor (default: every collision geom).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        weights: Mapping[str, TaskWeight],
        frame: Mapping[str, str],
        config: SolverConfig,
        velocity_limits: Mapping[str, float],
        frame_period: float,
        collision_groups: Sequence[tuple[Sequence[str], Sequence[str]]] = (),
        collision_pairs: Sequence[tuple[str, str]] = (),
        floor_geom: str = "floor",
        posture_target: FloatArray | None = None,
        floor_pairs_geoms: Sequence[str] | None = None,
    ):
        self.model = model
        self.config = config
        self.frame_period = frame_period
        self.configuration = mink.Configuration(model)
        limited = np.flatnonzero(model.jnt_limited.astype(bool))
        self._ranges = (model.jnt_range[limited, 0], model.jnt_range[limited, 1], model.jnt_qposadr[limited])
        self.tasks: dict[str, mink.FrameTask] = {}
        self.base_cost: dict[str, tuple[float, float]] = {}
        for name, w in weights.items():
            if name not in frame or (w.position <= 0 and w.orientation <= 0):
                continue
            kind, fname = parse_frame_ref(frame[name])
            self.tasks[name] = mink.FrameTask(
                fname, kind, position_cost=w.position, orientation_cost=w.orientation, lm_damping=config.lm_damping
            )
            self.base_cost[name] = (w.position, w.orientation)
        scale = config.velocity_limit_scale
        if not 0 < scale <= 1:
            raise ValueError(f"config.velocity_limit_scale: expected a value in (0, 1], got {scale}")
        self.velocity_limit = FrameVelocityLimit(
            model, {k: v * scale for k, v in velocity_limits.items()}, frame_period=frame_period
        )
        self.limits: list[mink.Limit] = [mink.ConfigurationLimit(model), self.velocity_limit]
        if config.max_step > 0:
            self.limits.append(StepLimit(model, max_step=config.max_step))
        # A weak pull towards the rest posture gives the joints that no target constrains (the wrists,
        # the null space of the arms) a defined value; without it they drift and the solve converges
        # only linearly.
        self.posture = mink.PostureTask(model, cost=config.posture_cost)
        self.posture.set_target(posture_target if posture_target is not None else model.qpos0)
        pairs: list[tuple[int, int]] = []
        if config.collision:
            for a, b in collision_groups:
                pairs.extend((ga, gb) for ga in geoms_of_bodies(model, a) for gb in geoms_of_bodies(model, b))
            pairs.extend((_geom_id(model, ga), _geom_id(model, gb)) for ga, gb in collision_pairs)
        if config.floor:
            fid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, floor_geom)
            if fid < 0:
                raise ValueError(f"floor_geom: the model has no geom {floor_geom!r}")
            if floor_pairs_geoms is None:
                robot = [g for g in range(model.ngeom) if g != fid and (model.geom_contype[g] or model.geom_conaffinity[g])]
            else:
                robot = [_geom_id(model, g) for g in floor_pairs_geoms]
            self.limits.append(FloorLimit(model, robot, margin=0.0, detection=config.collision_detection))
        self.collision: SeparationLimit | None = None
        if pairs:
            self.collision = SeparationLimit(
                model, pairs, margin=config.collision_margin, detection=config.collision_detection
            )
            self.limits.append(self.collision)

    @property
    def _task_list(self) -> list[mink.Task]:
        return [*self.tasks.values(), self.posture] if self.config.posture_cost > 0 else list(self.tasks.values())

    def _pack_targets(self, targets: TargetSet) -> dict[str, FloatArray]:
        """(T, 7) wxyz_xyz target poses per task, converted once for the whole clip."""
        T = next(iter(targets.pos_w.values())).shape[0]
        packed: dict[str, FloatArray] = {}
        for name in self.tasks:
            rot_w = targets.rot_w.get(name)
            quat = rot.from_matrix(rot_w) if rot_w is not None else rot.identity(T)
            packed[name] = np.concatenate((quat, targets.pos_w[name]), axis=1)
        return packed

    def _set_frame_targets(self, packed: Mapping[str, FloatArray], t: int, scales: Mapping[str, FloatArray]) -> None:
        for name, task in self.tasks.items():
            task.set_target(mink.SE3(wxyz_xyz=packed[name][t]))
            if name in scales:
                k = float(scales[name][t])
                if k != self._cost_scale.get(name):
                    p, o = self.base_cost[name]
                    task.set_position_cost(p * k)
                    task.set_orientation_cost(o * k)
                    self._cost_scale[name] = k

    def _error(self) -> float:
        """Weighted squared error of the targets (the part of the IK cost that the targets make)."""
        total = 0.0
        for task in self.tasks.values():
            e = task.compute_error(self.configuration) * task.cost
            total += float(e @ e)
        return total

    def _solve_step(self, dt: float) -> FloatArray:
        """One QP step; if the limits contradict each other, relax them in a fixed order and count it.

        The limits can conflict on bad data (a root that teleports, a pose the robot cannot reach
        without overlap): then pushing overlapping geoms apart is dropped first, then collision
        avoidance for this step, then the velocity band. Joint ranges are never relaxed.
        """
        limit_sets = [self.limits]
        if self.collision is not None:
            limit_sets.append([lim for lim in self.limits if lim is not self.collision])
        limit_sets.append([lim for lim in limit_sets[-1] if lim is not self.velocity_limit])
        for k, limits in enumerate(limit_sets):
            try:
                v = mink.solve_ik(
                    self.configuration,
                    self._task_list,
                    dt,
                    self.config.qp_solver,
                    damping=self.config.damping,
                    limits=limits,
                )
            except mink.NoSolutionFound:
                continue
            if k:
                self.relaxed_steps += 1
            return np.asarray(v)
        raise mink.NoSolutionFound(self.config.qp_solver)

    def _iterate(self, max_iters: int) -> int:
        # The QP variable is a displacement. mink's collision limit divides its bound by dt (a velocity
        # damper), which at dt = 1/120 s lets a geom close 120 times its gap in one step. With dt = 1 every
        # limit bounds the displacement itself and the returned "velocity" is the step.
        dt = 1.0
        error = self._error()
        for it in range(1, max_iters + 1):
            v = self._solve_step(dt)
            self.configuration.integrate_inplace(v, dt)
            # Stop once the targets' error stops improving: further steps only settle joints that no
            # target depends on (wrist roll, the arm's null space) and cost time for nothing.
            new_error = self._error()
            converged = error - new_error <= self.config.rel_tol * error or new_error < 1e-10
            small_step = np.max(np.abs(v[6:])) < self.config.step_tol
            error = new_error
            if converged or small_step:
                return it
        return max_iters

    def solve(
        self,
        targets: TargetSet,
        *,
        q_init: FloatArray,
        cost_scale: Mapping[str, FloatArray] | None = None,
    ) -> IKResult:
        """Solve every frame, warm-started from the previous one.

        Args:
            targets: The per-frame targets.
            q_init: (nq,) configuration to start the first frame from.
            cost_scale: Target name -> (T,) factor on that target's weights (used for stance feet).
        """
        T = next(iter(targets.pos_w.values())).shape[0]
        scales = dict(cost_scale or {})
        qpos = np.empty((T, self.model.nq))
        iters = np.empty(T, dtype=np.int64)
        self.configuration.update(np.asarray(q_init, dtype=np.float64))
        self._cost_scale: dict[str, float] = {}
        self.relaxed_steps = 0
        packed = self._pack_targets(targets)
        start = time.perf_counter()
        prev: FloatArray | None = None
        for t in range(T):
            self._set_frame_targets(packed, t, scales)
            if prev is None:
                self.velocity_limit.set_anchor(None)
                iters[t] = self._iterate(self.config.first_frame_iters)
            else:
                self.velocity_limit.set_anchor(prev)
                if t >= 2 and self.config.extrapolate:
                    # Warm start at the constant-velocity prediction: at mocap rates the motion between
                    # frames is smooth, so the first QP step starts much closer to the solution.
                    guess = _extrapolate(self.model, qpos[t - 2], qpos[t - 1], *self._ranges)
                    self.configuration.update(guess)
                iters[t] = self._iterate(self.config.max_iters)
            qpos[t] = self.configuration.q
            prev = qpos[t]
        elapsed = time.perf_counter() - start
        logger.debug("IK: %d frames in %.2f s (%.1f iterations/frame)", T, elapsed, iters.mean())
        return IKResult(qpos=qpos, iterations=iters, solve_time=elapsed, relaxed_steps=self.relaxed_steps)
