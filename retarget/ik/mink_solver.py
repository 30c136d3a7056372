"""Frame-by-frame IK with mink: warm-started, iterated to convergence, with every limit in the QP.

The limits are passed to ``mink.solve_ik`` as ``limits=``: the joint ranges, the official joint velocity
limits at the clip's frame rate (which bound the whole step from the previous frame, not each iteration)
and a trust region, intersected into one box per joint (:class:`~.limits.JointBoxLimit`); self-collision
avoidance between every pair of collision geoms that the model lets collide (arm and torso, arm and arm,
leg and leg, hand and head, ...), at the frame and halfway from the previous one
(:class:`~.collision.SeparationLimit`); and every collision geom above the floor
(:class:`~.collision.FloorLimit`). A locked stance sole is held where it was locked by equality
constraints (``constraints=``, :class:`HoldTask`).

All targets and the posture pull form one task (:class:`TargetTask`), whose error and Jacobian take a
handful of array operations: with one mink task per target, the Python around ten frame tasks cost more
than the QP solver's work.
"""

from __future__ import annotations

import fnmatch
import logging
from collections.abc import Mapping, Sequence

import mink
import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget.config import SolverConfig
from robostriker.retarget.ik.collision import FloorLimit, SeparationLimit
from robostriker.retarget.ik.frame_solver import (
    HOLD_TOL,
    PROGRESS,
    VIOLATION_TOL,
    FrameRetargeter,
    SolverProblem,
    geoms_of_bodies,
)
from robostriker.retarget.ik.limits import FrameVelocityLimit, JointBoxLimit, hinge_dofs
from robostriker.retarget.ik.targets import TargetSet
from robostriker.retarget.robot.geometry import PointJacobians, frame_id

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Fractions of the pushes out of contact tried, in turn, when a step's QP has no solution with all of
#: them; the last (none) is always feasible.
PUSH_FALLBACK = (0.3, 0.0)


def _rate_map() -> FloatArray:
    """(3, 3, 4) tensor C with (C q)_ij = w delta_ij - [v]x_ij for q = (w, v).

    For an error quaternion q_e = q R*^-1, a world angular velocity omega changes 2 vec(q_e) at the rate
    (w I - [v]x) omega; C builds that matrix from q_e with one contraction.
    """
    c = np.zeros((3, 3, 4))
    for i in range(3):
        c[i, i, 0] = 1.0
    # [v]x = [[0, -z, y], [z, 0, -x], [-y, x, 0]]; the map holds its negative.
    c[0, 1, 3], c[0, 2, 2] = 1.0, -1.0
    c[1, 0, 3], c[1, 2, 1] = -1.0, 1.0
    c[2, 0, 2], c[2, 1, 1] = 1.0, -1.0
    return c


_RATE_FLAT = _rate_map().reshape(9, 4).T


class TargetTask(mink.Task):
    """Every retargeting target, and a weak pull towards a posture, as one mink task.

    Residual rows, all in the world frame:

    - each position target: ``c_p * (p - p*)`` [m];
    - each orientation target: ``c_o * 2 vec(q q*^-1)``: for small errors the rotation vector from target
      to current [rad]; its squared norm is ``2 (1 - cos angle)`` whichever sign the quaternions have,
      so it is smooth everywhere and needs no sign convention;
    - the joints: ``c_post * (q_j - q0_j)`` pulls every hinge joint weakly towards a posture, and
      ``c_smooth * (q_j - qp_j)`` towards a reference configuration (in the smoothing pass, the first
      pass's solution, smoothed in time). Both are quadratic in the same coordinates, so
      they are one row per joint with cost ``sqrt(c_post^2 + c_smooth^2)`` and the weighted mean of the
      two references as its target [rad].

    The Jacobians are exact (orientation rows: ``(w I - [v]x) J_omega``), so the Gauss-Newton steps of
    the QP converge quadratically to the weighted least-squares pose wherever the residual is small.
    Errors and Jacobians are cached per configuration: the solver's convergence test, the objective and
    the equality constraints of :class:`HoldTask` all read one evaluation.

    Args:
        model: The MuJoCo model.
        frames: Frame reference of each target (``"body:NAME"`` or ``"site:NAME"``).
        position_cost: (K,) position cost of each target [1/m]; 0 leaves out its position.
        orientation_cost: (K,) orientation cost of each target [1/rad]; 0 leaves out its orientation.
        posture_cost: Cost of the pull towards the posture [1/rad] (0: none): one for every hinge joint,
            or one per hinge joint in joint order.
        posture_target: (nq,) configuration the posture rows pull towards.
        smooth_cost: Cost of the pull towards the reference [1/rad] (0: none); see :meth:`set_prediction`.
        lm_damping: Levenberg-Marquardt term, times the squared weighted target error.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frames: Sequence[str],
        *,
        position_cost: FloatArray,
        orientation_cost: FloatArray,
        posture_cost: float | FloatArray = 0.0,
        posture_target: FloatArray | None = None,
        smooth_cost: float = 0.0,
        lm_damping: float = 0.0,
    ):
        K = len(frames)
        position_cost = np.asarray(position_cost, dtype=np.float64)
        orientation_cost = np.asarray(orientation_cost, dtype=np.float64)
        if position_cost.shape != (K,) or orientation_cost.shape != (K,):
            raise ValueError(
                f"position_cost, orientation_cost: expected ({K},) costs, one per frame; got "
                f"{position_cost.shape} and {orientation_cost.shape}"
            )
        if np.any(position_cost < 0) or np.any(orientation_cost < 0):
            raise ValueError(
                f"costs: expected non-negative costs, got {position_cost} and {orientation_cost}"
            )
        self.posture_qpos, posture_dofs = hinge_dofs(model)
        n_joints = len(self.posture_qpos)
        post = np.broadcast_to(np.asarray(posture_cost, dtype=np.float64), (n_joints,)).copy()
        if np.any(post < 0) or smooth_cost < 0:
            raise ValueError(
                "posture_cost, smooth_cost: expected non-negative costs [1/rad], got "
                f"{posture_cost} and {smooth_cost}"
            )
        self.model = model
        self.frames = tuple(frames)
        kinds_ids = [frame_id(model, f) for f in frames]
        is_site = np.asarray([k == "site" for k, _ in kinds_ids], dtype=bool)
        ids = np.asarray([i for _, i in kinds_ids], dtype=np.int64)
        self.body = np.asarray(
            [model.site_bodyid[i] if site else i for site, i in zip(is_site, ids, strict=True)],
            dtype=np.int64,
        )
        # A site's orientation is its body's times a constant local rotation; orientation targets are
        # moved onto the bodies once so that each evaluation reads data.xquat only.
        self._local_quat = np.asarray(
            [
                model.site_quat[i] if site else [1.0, 0.0, 0.0, 0.0]
                for site, i in zip(is_site, ids, strict=True)
            ],
            dtype=np.float64,
        ).reshape(K, 4)
        self.position_cost = position_cost
        self.orientation_cost = orientation_cost
        # Position rows: targets on bodies first, then those on sites, so that the current positions are
        # two gathers and a concatenation.
        has_pos = position_cost > 0
        self._pos = np.concatenate((np.flatnonzero(has_pos & ~is_site), np.flatnonzero(has_pos & is_site)))
        self._pos_body_ids = ids[self._pos[~is_site[self._pos]]]
        self._pos_site_ids = ids[self._pos[is_site[self._pos]]]
        self._rot = np.flatnonzero(orientation_cost > 0)
        self._rot_bodies = self.body[self._rot]
        self.posture_cost = post
        self.smooth_cost = float(smooth_cost)
        q0 = np.asarray(posture_target if posture_target is not None else model.qpos0, dtype=np.float64)
        self.posture_target = q0[self.posture_qpos].copy()
        self._joint_target = self.posture_target.copy()
        self._joint_cost = self.posture_cost.copy()
        n_post = n_joints if np.any(post > 0) or smooth_cost > 0 else 0
        n_pos, n_rot = 3 * len(self._pos), 3 * len(self._rot)
        self._rows_pos = slice(0, n_pos)
        self._rows_rot = slice(n_pos, n_pos + n_rot)
        self._rows_post = slice(n_pos + n_rot, n_pos + n_rot + n_post)
        self.num_rows = n_pos + n_rot + n_post
        self.num_target_rows = n_pos + n_rot
        # Horizontal position rows of each target, for the equality constraints of held targets.
        self.horizontal_rows = [np.zeros(0, dtype=np.int64) for _ in range(K)]
        for i, k in enumerate(self._pos):
            self.horizontal_rows[k] = np.asarray([3 * i, 3 * i + 1], dtype=np.int64)
        self._jac = np.zeros((self.num_rows, model.nv))
        if n_post:
            self._jac[self._rows_post.start + np.arange(n_post), posture_dofs] = 1.0
        # mj_jac writes each position target's translation Jacobian straight into its rows, and each
        # orientation target's rotation Jacobian into a scratch array; one call per frame covers both.
        self._jac_rot = np.zeros((len(self._rot), 3, model.nv))
        self._scratch = np.zeros((3, model.nv))
        calls: dict[int, list] = {}
        for i, k in enumerate(self._pos):
            calls[int(k)] = [self._jac[3 * i : 3 * i + 3], None, i]
        for i, k in enumerate(self._rot):
            calls.setdefault(int(k), [None, None, -1])[1] = self._jac_rot[i]
        self._p = np.zeros((len(self._pos), 3))
        self._jac_calls = [
            (jp if jp is not None else self._scratch, jr, int(self.body[k]), pi)
            for k, (jp, jr, pi) in calls.items()
        ]
        self._target_rows_pos = np.zeros(n_pos)
        self._right = np.tile(np.eye(4), (len(self._rot), 1, 1))
        self._weights = np.ones(self.num_rows)
        self._target_weights = self._weights[: self.num_target_rows]
        self._cache_key: bytes | None = None
        self._cache_jac = False
        self._e = np.zeros(self.num_rows)
        super().__init__(cost=self._weights, gain=1.0, lm_damping=lm_damping)
        self.set_targets(np.zeros((K, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (K, 1)))

    # -- Targets -----------------------------------------------------------------------------------------

    def pack(self, pos_w: FloatArray, quat_w: FloatArray, scale: FloatArray) -> tuple[FloatArray, ...]:
        """Targets of many frames in the task's internal layout, for :meth:`set_frame`.

        Args:
            pos_w: (T, K, 3) target positions [m].
            quat_w: (T, K, 4) target frame orientations, wxyz.
            scale: (T, K) finite factors on the targets' costs.

        Returns:
            Target position rows (T, 3 Np), right-multiplication matrices of the conjugated body targets
            (T, Nr, 4, 4) and target row weights (T, 3 Np + 3 Nr).
        """
        T = len(pos_w)
        rows = pos_w[:, self._pos].reshape(T, -1)
        body = rot.mul(
            quat_w[:, self._rot],
            rot.conj(np.broadcast_to(self._local_quat[self._rot], (T, len(self._rot), 4))),
        )
        conj = rot.conj(body)
        w, x, y, z = (conj[..., i] for i in range(4))
        # q (x) c = R(c) q for quaternions in wxyz order.
        right = np.stack(
            (
                np.stack((w, -x, -y, -z), -1),
                np.stack((x, w, z, -y), -1),
                np.stack((y, -z, w, x), -1),
                np.stack((z, y, -x, w), -1),
            ),
            -2,
        )
        weights = np.concatenate(
            (
                np.repeat(self.position_cost[self._pos] * scale[:, self._pos], 3, axis=1),
                np.repeat(self.orientation_cost[self._rot] * scale[:, self._rot], 3, axis=1),
            ),
            axis=1,
        )
        return rows, right, weights

    def set_frame(self, pos_rows: FloatArray, right: FloatArray, weights: FloatArray) -> None:
        """Set one frame's targets from the arrays of :meth:`pack` (indexed at that frame)."""
        self._target_rows_pos = pos_rows
        self._right = right
        if not np.array_equal(weights, self._target_weights):
            self._weights = np.concatenate((weights, self._joint_cost[: self.num_rows - len(weights)]))
            self._target_weights = self._weights[: self.num_target_rows]
            self.cost = self._weights
        self._cache_key = None

    def set_targets(self, pos_w: FloatArray, quat_w: FloatArray, scale: FloatArray | None = None) -> None:
        """Targets of one frame.

        Args:
            pos_w: (K, 3) target positions [m] (rows of targets without a position cost are ignored).
            quat_w: (K, 4) target orientations of the frames, wxyz (likewise).
            scale: (K,) finite factor on each target's costs (default 1).
        """
        K = len(self.frames)
        s = np.ones(K) if scale is None else np.asarray(scale, dtype=np.float64)
        rows, right, weights = self.pack(
            np.asarray(pos_w, dtype=np.float64)[None], np.asarray(quat_w, dtype=np.float64)[None], s[None]
        )
        self.set_frame(rows[0], right[0], weights[0])

    def set_prediction(self, qpos: FloatArray | None) -> None:
        """Set the configuration (nq,) that the smoothness cost pulls towards (None: posture only)."""
        if self.smooth_cost <= 0:
            return
        if qpos is None:
            self._joint_target = self.posture_target.copy()
            self._joint_cost = self.posture_cost.copy()
        else:
            wp, ws = self.posture_cost**2, self.smooth_cost**2
            self._joint_target = (wp * self.posture_target + ws * qpos[self.posture_qpos]) / (wp + ws)
            self._joint_cost = np.sqrt(wp + ws)
        self._weights = self._weights.copy()
        self._weights[self._rows_post] = self._joint_cost
        self._target_weights = self._weights[: self.num_target_rows]
        self.cost = self._weights
        self._cache_key = None

    # -- Evaluation ----------------------------------------------------------------------------------------

    def _evaluate(self, data: mujoco.MjData, *, jacobian: bool) -> tuple[FloatArray, FloatArray]:
        """(unweighted error rows, Jacobian rows), cached for the configuration in ``data``; the Jacobian
        is filled in only when asked for (the convergence test needs the error alone)."""
        key = data.qpos.tobytes()
        if key != self._cache_key:
            e = self._e
            np.concatenate((data.xpos[self._pos_body_ids], data.site_xpos[self._pos_site_ids]), out=self._p)
            e[self._rows_pos] = self._p.ravel() - self._target_rows_pos
            qe = np.matmul(self._right, data.xquat[self._rot_bodies][:, :, None])[:, :, 0]
            e[self._rows_rot] = 2.0 * qe[:, 1:].ravel()
            if self._rows_post.stop > self._rows_post.start:
                e[self._rows_post] = data.qpos[self.posture_qpos] - self._joint_target
            self._qe = qe
            self._cache_key, self._cache_jac = key, False
        if jacobian and not self._cache_jac:
            model, p = self.model, self._p
            for jacp, jacr, body, pi in self._jac_calls:
                mujoco.mj_jac(model, data, jacp, jacr, p[pi] if pi >= 0 else data.xpos[body], body)
            rate = (self._qe @ _RATE_FLAT).reshape(-1, 3, 3)
            self._jac[self._rows_rot] = np.matmul(rate, self._jac_rot).reshape(-1, model.nv)
            self._cache_jac = True
        return self._e, self._jac

    def target_cost(self, configuration: mink.Configuration) -> float:
        """Weighted squared error of the targets, posture excluded."""
        r = self.weighted_target_residual(configuration)
        return float(r @ r)

    def weighted_target_residual(self, configuration: mink.Configuration) -> FloatArray:
        """Weighted error rows of the targets at ``configuration``, posture excluded."""
        e, _ = self._evaluate(configuration.data, jacobian=False)
        return self._target_weights * e[: self.num_target_rows]

    def predicted_target_residual(self, configuration: mink.Configuration, step: FloatArray) -> FloatArray:
        """The linear model's weighted target rows after ``step`` (nv,) from ``configuration``."""
        e, J = self._evaluate(configuration.data, jacobian=True)
        n = self.num_target_rows
        return self._target_weights * (e[:n] + J[:n] @ step)

    def target_errors(self, configuration: mink.Configuration) -> FloatArray:
        """(K,) position error of each target [m] (0 for targets without a position cost)."""
        e, _ = self._evaluate(configuration.data, jacobian=False)
        out = np.zeros(len(self.frames))
        out[self._pos] = np.linalg.norm(e[self._rows_pos].reshape(-1, 3), axis=1)
        return out

    def compute_error(self, configuration: mink.Configuration) -> FloatArray:
        return self._evaluate(configuration.data, jacobian=False)[0].copy()

    def compute_jacobian(self, configuration: mink.Configuration) -> FloatArray:
        return self._evaluate(configuration.data, jacobian=True)[1].copy()

    def compute_qp_residual(self, configuration: mink.Configuration) -> tuple[FloatArray, FloatArray, float]:
        e, J = self._evaluate(configuration.data, jacobian=True)
        we = self._weights * e
        mu = 0.0
        if self.lm_damping > 0:
            tw = we[: self.num_target_rows]
            mu = self.lm_damping * float(tw @ tw)
        return self._weights[:, None] * J, -we, mu


class HoldTask(mink.Task):
    """Equality constraints that hold the horizontal positions of some targets of a :class:`TargetTask`.

    Passed to ``mink.solve_ik`` as ``constraints=``: the step must satisfy ``J dq = -e`` on the held
    targets' x and y rows, so a held (locked) sole ends each step where it was locked, up to the
    second-order linearisation error, instead of trading millimetres against the other targets frame
    after frame (which is skating). Height and orientation stay weighted: the floor limit already bounds
    the sole's corners from below, and an equality on the height as well would make those rows
    degenerate; a flat sole is not always within the ankle's range either.

    Args:
        targets: The task whose rows are held.
    """

    def __init__(self, targets: TargetTask):
        self.targets = targets
        self.rows = np.zeros(0, dtype=np.int64)
        super().__init__(cost=np.zeros(0), gain=1.0)

    @property
    def active(self) -> bool:
        return self.rows.size > 0

    def hold(self, held: NDArray[np.bool_]) -> None:
        """Hold the targets flagged in ``held`` (K,) from now on."""
        rows = [self.targets.horizontal_rows[k] for k in np.flatnonzero(held)]
        self.rows = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        self.cost = np.ones(self.rows.size)

    def compute_error(self, configuration: mink.Configuration) -> FloatArray:
        e, _ = self.targets._evaluate(configuration.data, jacobian=False)
        return e[self.rows]

    def max_error(self, configuration: mink.Configuration) -> float:
        """Largest deviation of a held coordinate from its hold [m] (0 when nothing is held)."""
        return float(np.max(np.abs(self.compute_error(configuration)))) if self.active else 0.0

    def compute_jacobian(self, configuration: mink.Configuration) -> FloatArray:
        _, J = self.targets._evaluate(configuration.data, jacobian=True)
        return J[self.rows]


def _hinge_names(model: mujoco.MjModel, qpos_idx: IntArray) -> list[str]:
    """Joint names of the hinge joints at the given qpos addresses, in that order."""
    return [
        str(
            mujoco.mj_id2name(
                model, mujoco.mjtObj.mjOBJ_JOINT, int(np.flatnonzero(model.jnt_qposadr == a)[0])
            )
        )
        for a in qpos_idx
    ]


def _pattern_hits(names: Sequence[str], pattern: str, *, field: str) -> NDArray[np.bool_]:
    """Which of ``names`` the shell-style ``pattern`` of a ``config.<field>`` entry names; a pattern that
    names none is an error listing the joints."""
    hit = np.asarray([fnmatch.fnmatchcase(n, pattern.strip()) for n in names])
    if not hit.any():
        raise ValueError(f"config.{field}: {pattern!r} names no hinge joint; joints: {', '.join(names)}")
    return hit


def _posture_costs(model: mujoco.MjModel, config: SolverConfig) -> FloatArray:
    """Posture cost of every hinge joint, in joint order: ``posture_cost``, or the cost of the last entry
    of ``posture_costs`` (``"PATTERN=COST"``, shell-style joint-name patterns) that names the joint."""
    qpos_idx, _ = hinge_dofs(model)
    names = _hinge_names(model, qpos_idx)
    costs = np.full(len(names), float(config.posture_cost))
    for entry in config.posture_costs:
        pattern, sep, value = entry.partition("=")
        try:
            cost = float(value)
        except ValueError:
            cost = -1.0
        if not sep or cost < 0:
            raise ValueError(f"config.posture_costs: expected 'PATTERN=COST' with a cost >= 0, got {entry!r}")
        costs[_pattern_hits(names, pattern, field="posture_costs")] = cost
    return costs


def _narrow_ranges(model: mujoco.MjModel, box: JointBoxLimit, config: SolverConfig) -> None:
    """Intersect ``box``'s joint ranges with ``config.joint_ranges`` (``"PATTERN=LOW,HIGH"`` [rad])."""
    names = _hinge_names(model, box.qpos_idx)
    for entry in config.joint_ranges:
        pattern, sep, value = entry.partition("=")
        try:
            low, high = (float(x) for x in value.split(","))
        except ValueError:
            low, high, sep = 0.0, -1.0, ""
        if not sep or not low < high:
            raise ValueError(
                f"config.joint_ranges: expected 'PATTERN=LOW,HIGH' with LOW < HIGH [rad], got {entry!r}"
            )
        hit = _pattern_hits(names, pattern, field="joint_ranges")
        box.q_min[hit] = np.maximum(box.q_min[hit], low)
        box.q_max[hit] = np.minimum(box.q_max[hit], high)
        if np.any(box.q_min[hit] >= box.q_max[hit]):
            raise ValueError(f"config.joint_ranges: {entry!r} leaves no range for some joint it names")


def _geom_id(model: mujoco.MjModel, name: str, *, what: str) -> int:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    if gid < 0:
        valid = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)]
        raise ValueError(f"{what}: the model has no geom {name!r}; geoms: {', '.join(map(str, valid))}")
    return gid


#: Grid of the stored solution of each frame [rad, m]: far below any tolerance of the IK.
SNAP = 1e-6


def _snap(q: FloatArray) -> FloatArray:
    """``q`` rounded to the :data:`SNAP` grid, with its quaternion renormalised."""
    out = np.round(q / SNAP) * SNAP
    out[3:7] /= np.linalg.norm(out[3:7])
    return out


class MinkRetargeter(FrameRetargeter):
    """Solves a :class:`~.targets.TargetSet` frame by frame.

    Each frame starts from the constant-velocity prediction of the two frames before it (or, in the
    smoothing pass, from its reference configuration; see :func:`~.pipeline.solve_smoothed`) and iterates
    QP steps until the targets' error stops improving (see :meth:`_iterate`). A target whose cost factor
    is infinite at a frame (a locked stance sole) is held there exactly by equality constraints. Where a
    step's QP has no solution the constraints are loosened in turn, holds first, then the pushes out of
    contact; the counts are in :class:`IKResult`.

    Args:
        model: Robot model, with a floor plane geom if ``config.floor`` is on.
        **options: The problem, as :class:`~.frame_solver.SolverOptions` (the same for both backends).
    """

    def _build(self, problem: SolverProblem) -> None:
        model, config = self.model, self.config
        scale = config.velocity_limit_scale
        self.configuration = mink.Configuration(model)
        limited = np.flatnonzero(model.jnt_limited.astype(bool))
        self._hinge_qpos = model.jnt_qposadr[limited]
        self.task = TargetTask(
            model,
            [problem.frame[n] for n in self.names],
            position_cost=self.position_cost,
            orientation_cost=self.orientation_cost,
            posture_cost=_posture_costs(model, config),
            posture_target=problem.posture_target,
            smooth_cost=config.smooth_cost,
            lm_damping=config.lm_damping,
        )
        self.hold = HoldTask(self.task)
        self.velocity_limit = FrameVelocityLimit(
            model, {k: v * scale for k, v in problem.velocity_limits.items()}, frame_period=self.frame_period
        )
        self.box = JointBoxLimit(model, velocity=self.velocity_limit, max_step=config.max_step)
        _narrow_ranges(model, self.box, config)
        # The snapping clips into the same (narrowed) ranges as the QP: the box's, for the limited joints.
        slots = np.searchsorted(self.box.qpos_idx, self._hinge_qpos)
        self._hinge_range = (self.box.q_min[slots], self.box.q_max[slots])
        jacobians = PointJacobians(model)
        self.limits: list[mink.Limit] = [self.box]
        self.floor: FloorLimit | None = None
        if config.floor:
            fid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, problem.floor_geom)
            if fid < 0:
                raise ValueError(f"floor_geom: the model has no geom {problem.floor_geom!r}")
            if problem.floor_pairs_geoms is None:
                robot = [
                    g
                    for g in range(model.ngeom)
                    if g != fid and (model.geom_contype[g] or model.geom_conaffinity[g])
                ]
            else:
                robot = [_geom_id(model, g, what="floor_pairs_geoms") for g in problem.floor_pairs_geoms]
            self.floor = FloorLimit(
                model, robot, margin=0.0, detection=config.collision_detection, jacobians=jacobians
            )
            self.limits.append(self.floor)
        self.collision: SeparationLimit | None = None
        pairs: list[tuple[int, int]] = []
        if config.collision:
            for a, b in problem.collision_groups:
                pairs.extend((ga, gb) for ga in geoms_of_bodies(model, a) for gb in geoms_of_bodies(model, b))
            pairs.extend(
                (_geom_id(model, ga, what="collision_pairs"), _geom_id(model, gb, what="collision_pairs"))
                for ga, gb in problem.collision_pairs
            )
        if pairs:
            self.collision = SeparationLimit(
                model,
                pairs,
                margin=config.collision_margin,
                detection=config.collision_detection,
                gain=config.collision_gain,
                max_push=config.collision_max_push,
                jacobians=jacobians,
            )
            self.limits.append(self.collision)
        self._contact_limits = [lim for lim in (self.floor, self.collision) if lim is not None]
        self._held_frames = np.zeros(len(self.names), dtype=bool)

    def _pack_targets(
        self, targets: TargetSet, cost_scale: Mapping[str, FloatArray]
    ) -> tuple[FloatArray, ...]:
        """Per-frame target arrays for the whole clip, converted once: the task's packed targets
        (:meth:`TargetTask.pack`) and the hold flags (T, K)."""
        T = next(iter(targets.pos_w.values())).shape[0]
        K = len(self.names)
        pos = np.zeros((T, K, 3))
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (T, K, 1))
        scale = np.ones((T, K))
        for k, name in enumerate(self.names):
            if name not in targets.pos_w:
                raise ValueError(f"targets: no target {name!r}; targets: {', '.join(targets.pos_w)}")
            pos[:, k] = targets.pos_w[name]
            rot_w = targets.rot_w.get(name)
            if rot_w is not None:
                quat[:, k] = rot.from_matrix(rot_w)
            elif self.task.orientation_cost[k] > 0:
                raise ValueError(f"targets: {name!r} has an orientation cost but no orientation target")
            if name in cost_scale:
                c = np.asarray(cost_scale[name], dtype=np.float64)
                if c.shape != (T,) or np.any(np.isnan(c)) or np.any(c <= 0):
                    raise ValueError(
                        f"cost_scale[{name!r}]: expected ({T},) positive factors (inf: hold), got {c}"
                    )
                scale[:, k] = c
        hold = np.isinf(scale)
        # A held target's own rows still enter the objective: they hold its height and orientation, and
        # all of it in a step that cannot keep the hold.
        scale = np.where(hold, self.config.hold_scale, scale)
        return (*self.task.pack(pos, quat, scale), hold)

    def _set_hold(self, held: NDArray[np.bool_]) -> None:
        self.hold.hold(held)

    def _solve_step(self) -> tuple[FloatArray, bool, bool]:
        """One QP step: (step, whether the holds were kept, whether pushes out of contact were asked for).

        Where the QP has no solution the constraints are loosened in turn: first the holds (the held
        targets are then only heavily weighted), then the pushes out of contact, to a part of each (several
        overlaps that one trust-region step cannot all open) and at last to none (a pair or a point may
        then not get any closer, but need not move away).
        """
        args = (self.configuration, [self.task], 1.0, self.config.qp_solver)
        damping = self.config.damping
        if self.hold.active:
            try:
                v = mink.solve_ik(*args, damping=damping, limits=self.limits, constraints=[self.hold])
                return v, True, True
            except mink.NoSolutionFound:
                self._counts["unheld"] += 1
        held = not self.hold.active
        try:
            return mink.solve_ik(*args, damping=damping, limits=self.limits), held, True
        except mink.NoSolutionFound:
            pass
        self._counts["relaxed"] += 1
        try:
            for scale in PUSH_FALLBACK:
                for lim in self._contact_limits:
                    lim.push_scale = scale
                try:
                    return mink.solve_ik(*args, damping=damping, limits=self.limits), held, scale > 0
                except mink.NoSolutionFound:
                    if scale == 0:
                        raise
        finally:
            for lim in self._contact_limits:
                lim.push_scale = 1.0
        raise AssertionError("unreachable: the last fallback raises")

    def _overlap(self) -> float:
        """Deepest overlap (or depth below the floor) seen by the last limit evaluation [m]; 0 if none."""
        return max([0.0, *(-lim.deepest for lim in self._contact_limits)])

    def _iterate(self, max_iters: int, *, fallback: FloatArray | None = None) -> int:
        """Iterate on the current frame from the configuration's current value.

        A Gauss-Newton step lands where the linearised targets are best met; after it, the targets differ
        from that prediction only by the linearisation error, and the next step could gain no more than
        that. A frame is therefore done once the squared prediction error of the weighted target rows is
        below ``converge_tol`` (or the step made no headway, or moved no joint by ``step_tol``), unless
        the step started inside a contact (its linearised push out is then checked by one more step) or
        left a held target off its hold, and that overlap or hold error is still shrinking: a step whose
        QP had to drop the constraint, or one that made no headway on it, would not do better repeated.

        Args:
            max_iters: Cap on iterations.
            fallback: Where to restart if the starting configuration overlaps more than one step can
                push out (the previous frame's solution, when the start is an extrapolated guess).
        """
        # The QP variable is a displacement: with dt = 1 every limit bounds the displacement itself and the
        # returned "velocity" is the step.
        conf, task = self.configuration, self.task
        cost = task.target_cost(conf)
        prev_overlap = prev_hold = np.inf
        for it in range(1, max_iters + 1):
            v, held, pushes = self._solve_step()
            overlap = self._overlap()
            if it == 1 and fallback is not None and (not pushes or overlap > self.config.collision_max_push):
                # The prediction ran deep into a contact, which the velocity band may not let it leave;
                # the previous solution is a start without that overlap.
                conf.update(fallback)
                cost = task.target_cost(conf)
                v, held, pushes = self._solve_step()
                overlap = self._overlap()
            predicted = task.predicted_target_residual(conf, v)
            conf.integrate_inplace(v, 1.0)
            residual = task.weighted_target_residual(conf)
            new_cost = float(residual @ residual)
            mismatch = residual - predicted
            tol = self.config.converge_tol
            step = float(np.max(np.abs(v[6:])))
            # The prediction argument holds for a step the trust region did not cut short; one that it did
            # left gain that the next step can still take (the first frame, a fast move).
            cut_short = self.config.max_step > 0 and step >= 0.999 * self.config.max_step
            no_headway = cost - new_cost <= max(tol, self.config.rel_tol * cost)
            converged = (float(mismatch @ mismatch) <= tol and not cut_short) or no_headway
            converged |= step < self.config.step_tol
            cost = new_cost
            if not converged:
                continue
            if pushes and overlap > VIOLATION_TOL and overlap < PROGRESS * prev_overlap:
                prev_overlap = overlap
                continue
            hold_error = self.hold.max_error(conf) if held else 0.0
            if hold_error > HOLD_TOL and hold_error < PROGRESS * prev_hold:
                prev_hold = hold_error
                continue
            return it
        return max_iters

    def _extrapolate(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """q1 moved on by the step from q0 to q1 (on the configuration manifold), within the joint ranges."""
        dq = np.zeros(self.model.nv)
        mujoco.mj_differentiatePos(self.model, dq, 1.0, q0, q1)
        out = q1.copy()
        mujoco.mj_integratePos(self.model, out, dq, 1.0)
        idx = self.box.qpos_idx
        out[idx] = np.clip(out[idx], self.box.q_min, self.box.q_max)
        return out

    def _snapped(self, q: FloatArray, prev: FloatArray | None) -> FloatArray:
        """``q`` on the :data:`SNAP` grid, then clipped back into the velocity band around ``prev`` and
        into the joint ranges, so that snapping (at most half a grid step) never breaks a limit."""
        out = _snap(q)
        idx = self.velocity_limit.qpos_idx
        if prev is not None:
            step = self.velocity_limit.max_step
            out[idx] = np.clip(out[idx], prev[idx] - step, prev[idx] + step)
        out[self._hinge_qpos] = np.clip(out[self._hinge_qpos], *self._hinge_range)
        return out

    # -- The frame loop's steps (see FrameRetargeter.solve) ------------------------------------------------

    label = "mink IK"

    @property
    def _solver_nq(self) -> int:
        return int(self.model.nq)

    def _prepare(self, targets: TargetSet, cost_scale: dict[str, FloatArray]) -> int:
        self._packed = self._pack_targets(targets, cost_scale)
        return len(self._packed[0])

    def _set_frame(self, t: int, *, held: bool) -> None:
        pos_rows, right, weights, hold = self._packed
        self.task.set_frame(pos_rows[t], right[t], weights[t])
        self._set_hold(hold[t] if held else np.zeros(len(self.names), dtype=bool))

    def _set_anchor(self, prev: FloatArray | None) -> None:
        self.velocity_limit.set_anchor(prev)
        if self.collision is not None:
            if prev is None:
                self.collision.set_sweep(None)
            else:
                self.collision.set_sweep(prev, threshold=self.config.sweep_threshold)

    def _set_prediction(self, qpos: FloatArray | None) -> None:
        self.task.set_prediction(qpos)

    def _set_state(self, q: FloatArray) -> None:
        self.configuration.update(q)

    def _start(self, q_init: FloatArray) -> None:
        self.configuration.update(q_init)

    def _frame_solution(self, prev: FloatArray | None) -> FloatArray:
        # Each frame's result is snapped to a 1e-6 grid before the next frame starts from it. Two runs over
        # the same targets (a clip and a trimmed copy) that have come within far less than that of each
        # other then continue bit for bit alike, instead of letting contacts amplify a rounding difference
        # until the IK settles on another, equivalent arm or hip solution.
        q = self._snapped(self.configuration.q, prev)
        self.configuration.update(q)
        return q
