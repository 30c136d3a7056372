"""Frame-by-frame IK with PlaCo on the URDF export of the robot: the second backend beside mink.

:class:`PlacoRetargeter` solves the problem that :class:`~.mink_solver.MinkRetargeter` solves, with placo's
kinematics solver on pinocchio's reading of the URDF that
:func:`~robostriker.retarget.robot.registry.urdf_text` generates from the same MuJoCo model:

- the same targets (positions and orientations of the same frames) with the same weights. A mink cost
  ``c`` [1/m or 1/rad] becomes the placo weight ``c**2``: mink squares its costs in the QP objective and
  placo multiplies the squared error by the weight, so the objectives agree. A target whose cost factor
  is infinite at a frame (a locked stance sole) becomes a hard task there, an equality constraint;
- the weak posture pull (and the optional smoothness pull), and mink's damping as placo's QP
  regularisation;
- joint ranges, the joint velocity limits at the clip's rate and the per-iteration trust region, as one
  box per joint in a joint-space half-space constraint (mink's ``JointBoxLimit``). placo's own velocity
  limits bound each QP step by ``v_max * dt``, which a solve of several iterations per frame exceeds
  several times over; the box bounds the total change from the previous frame's solution instead;
- self-collision avoidance with the rows of :class:`~.collision.SeparationLimit` (a damper while a pair is
  apart, a capped push once it is closer than the margin). placo's own self-collision constraint asks for
  the whole overlap in one step, which the trust region often forbids, and has no damper. A distance
  between two links of one robot does not depend on its floating base (a motion of the base moves both
  nearest points alike), so the rows live in joint space, in the same half-space constraint; the
  distances come from coal through pinocchio, on the URDF's own collision geometry;
- the floor with placo's self-collision constraint, as a half space attached to the world and paired
  with the geoms that must stay above it (these rows do depend on the floating base);
- warm starts at the constant-velocity prediction (or the previous solution where the prediction runs
  into a contact) and mink's stopping rule, and the same order of relaxations where the QP has no
  solution: holds first, then the pushes out of contact.

Configurations cross the boundary in MuJoCo's layout (see :meth:`PlacoRetargeter.to_mujoco`).
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import Unpack

import coal
import mujoco
import numpy as np
from numpy.typing import NDArray

# pinocchio 3.8 still imports coal under its old name, hppfcl, which warns on import. The warning is
# about pinocchio's own code, so nothing a user of this module can act on.
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*'hppfcl' imports to 'coal'", category=DeprecationWarning)
    import pinocchio as pin
    import placo

from robostriker.mocap import rotations as rot
from robostriker.retarget.config import SolverConfig, TaskWeight

# The stopping rule's tolerances are the mink solver's, so that both backends stop alike.
from robostriker.retarget.ik.frame_solver import (
    HOLD_TOL,
    PROGRESS,
    VIOLATION_TOL,
    FrameRetargeter,
    SolverOptions,
    SolverProblem,
    geoms_of_bodies,
)
from robostriker.retarget.ik.placo_geometry import FloorPoints, Kinematics, SelfCollisionRows
from robostriker.retarget.ik.targets import TargetSet
from robostriker.retarget.robot import registry
from robostriker.retarget.robot.geometry import parse_frame_ref

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: The robot whose URDF export is loaded when no ``urdf_path`` is given.
ROBOT = "g1"

#: Largest disagreement between the URDF's and the MuJoCo model's forward kinematics that the
#: constructor accepts [m, or 1 for rotation matrix entries]; both are exact, so only rounding remains.
KINEMATICS_TOL = 1e-9

# A number that stands in for "unbounded" in the half-space constraint: eiquadprog wants finite bounds.
_UNBOUNDED = 1e6


def _is_qp_error(exc: RuntimeError) -> bool:
    """Whether placo's QP failed (it raises its QPError as a RuntimeError whose text names it)."""
    return "QPError" in str(exc)


class PlacoRetargeter(FrameRetargeter):
    """Solves a :class:`~.targets.TargetSet` frame by frame with placo's kinematics solver.

    The constructor takes the arguments of :class:`~.mink_solver.MinkRetargeter` and a URDF;
    ``config.qp_solver`` and ``config.lm_damping`` are mink's and are not used (placo has one QP solver,
    eiquadprog).

    Args:
        model: The MuJoCo model the URDF was exported from (a floor geom is allowed and ignored): it
            names the joints, the geoms and the qpos layout, and the constructor checks that the URDF's
            kinematics agree with it.
        urdf_path: URDF to load instead of the export of the G1; it must describe ``model``.
        **options: The problem, as :class:`~.frame_solver.SolverOptions` (the same for both backends).
            ``floor_geom`` names the floor geom of ``model``, left out of the robot's geoms: placo's floor
            is the plane z = 0 itself, whether or not ``model`` has one.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        urdf_path: str | os.PathLike[str] | None = None,
        **options: Unpack[SolverOptions],
    ):
        self._urdf_path = urdf_path
        super().__init__(model, **options)

    def _build(self, problem: SolverProblem) -> None:
        model, config, urdf_path = self.model, self.config, self._urdf_path
        scale = config.velocity_limit_scale
        if config.lm_damping > 0:
            logger.warning("placo has no per-task Levenberg-Marquardt damping; config.lm_damping is ignored")
        # Collision pairs are chosen below from the same arguments mink gets, so placo is told not to read
        # collisions.json (which pairs whole bodies, sole contact spheres included).
        flags = placo.Flags.ignore_collisions
        if urdf_path is None:
            self.robot = placo.RobotWrapper("", flags, registry.urdf_text(ROBOT))
        else:
            if not os.path.isfile(urdf_path):
                raise ValueError(f"urdf_path: no such file {os.fspath(urdf_path)!r}")
            self.robot = placo.RobotWrapper(os.fspath(urdf_path), flags)
        self._pin = self.robot.model
        self._map_joints(model)
        self._check_kinematics()

        # The frame-to-frame band of the velocity limits, per joint in pinocchio's order [rad].
        self._band = np.full(self._nj, np.inf)
        valid = [model.joint(j).name for j in range(model.njnt)]
        for name, limit in problem.velocity_limits.items():
            k = self._joint_index.get(name)
            if k is None:
                raise ValueError(f"velocity_limits: no hinge joint {name!r}; valid names: {', '.join(valid)}")
            if not limit > 0:
                raise ValueError(f"velocity_limits[{name!r}]: expected a positive speed, got {limit}")
            self._band[k] = limit * scale * self.frame_period
        self._lower = np.asarray(self._pin.lowerPositionLimit)[7:].copy()
        self._upper = np.asarray(self._pin.upperPositionLimit)[7:].copy()

        self.solver = placo.KinematicsSolver(self.robot)
        # Joint ranges, the velocity band and the trust region are one box per joint (see _qp_step), as in
        # the mink solver: placo's own range rows would repeat the box's rows wherever both are active, and
        # eiquadprog then reports such degenerate QPs as infeasible.
        self.solver.enable_joint_limits(False)
        self.solver.enable_velocity_limits(False)
        # mink's damping adds damping * I to the QP's Hessian over every DoF, floating base included;
        # placo's problem regularisation is the same term. placo's default (1e-8) stays as a floor: without
        # any, the Hessian can be singular.
        self.solver.problem.regularization = max(config.damping, 1e-8)
        self._add_targets(problem.weights, problem.frame)
        self._add_joint_pull(model, config, problem.posture_target)

        # Rows +I and -I on the joints (A q <= b bounds each joint from above and below), then the
        # self-collision rows of the step; A and b are refreshed before every QP step.
        n = self._nj
        self._band_A = np.zeros((2 * n, 7 + n))
        self._band_A[np.arange(n), 7 + np.arange(n)] = 1.0
        self._band_A[n + np.arange(n), 7 + np.arange(n)] = -1.0
        self._halfspaces = self.solver.add_joint_space_half_spaces_constraint(
            self._band_A, np.full(2 * n, _UNBOUNDED)
        )
        self._halfspaces.configure("joint_box_and_collisions", "hard", 1.0)
        self._anchor: FloatArray | None = None

        objects = self._geom_objects(model)
        self._kinematics = Kinematics(self._pin)
        self.collision = self._self_collision(
            model, config, objects, problem.collision_groups, problem.collision_pairs
        )
        self._floor_pairs = self._floor(model, config, objects, problem.floor_geom, problem.floor_pairs_geoms)
        self._floor_skip: frozenset[int] | None = None
        self.floor: placo.AvoidSelfCollisionsKinematicsConstraint | None = None
        if self._floor_pairs:
            self.floor = self.solver.add_avoid_self_collisions_constraint()
            self.floor.configure("floor", "hard", 1.0)
            self.floor.self_collisions_margin = config.collision_margin
            self.floor.self_collisions_trigger = config.collision_detection
            self._set_floor_pairs(frozenset())

    # -- Targets -------------------------------------------------------------------------------------

    def _add_targets(self, weights: Mapping[str, TaskWeight], frame: Mapping[str, str]) -> None:
        """One placo position task and/or orientation task per weighted target (:attr:`names`)."""
        self._frames: list[str] = []
        self._position_tasks: list[placo.PositionTask | None] = []
        self._orientation_tasks: list[placo.OrientationTask | None] = []
        joints: list[int] = []
        for name in self.names:
            _, fname = parse_frame_ref(frame[name])
            if not self._pin.existFrame(fname):
                names = sorted({str(f.name) for f in self._pin.frames})
                raise ValueError(
                    f"frame[{name!r}]: the URDF has no frame {fname!r}; valid names: {', '.join(names)}"
                )
            w = weights[name]
            pos_task = self.solver.add_position_task(fname, np.zeros(3)) if w.position > 0 else None
            ori_task = self.solver.add_orientation_task(fname, np.eye(3)) if w.orientation > 0 else None
            self._frames.append(fname)
            self._position_tasks.append(pos_task)
            self._orientation_tasks.append(ori_task)
            joints.append(int(self._pin.frames[self._pin.getFrameId(fname)].parentJoint))
        self._target_joint = np.asarray(joints, dtype=np.int64)
        self._scale = np.ones(len(self.names))
        self._held = np.zeros(len(self.names), dtype=bool)

    def _configure_targets(self, *, hold: bool) -> None:
        """Weights from the costs and the frame's factors; the held targets hard if ``hold``."""
        for k, name in enumerate(self.names):
            hard = hold and bool(self._held[k])
            for task, cost, part in (
                (self._position_tasks[k], self.position_cost[k], "position"),
                (self._orientation_tasks[k], self.orientation_cost[k], "orientation"),
            ):
                if task is not None:
                    task.configure(
                        f"{name}_{part}", "hard" if hard else "soft", float(cost * self._scale[k]) ** 2
                    )

    def _add_joint_pull(
        self, model: mujoco.MjModel, config: SolverConfig, posture_target: FloatArray | None
    ) -> None:
        """The weak pull of every joint towards the posture, and towards the smoothing pass's reference.

        It gives the joints that no target constrains (the wrists, the arms' null space) a defined value,
        as in the mink solver. Both pulls are quadratic in the joint angles, so they are one task with the
        sum of the two weights and the weighted mean of the two references as its target.
        """
        if config.posture_cost < 0 or config.smooth_cost < 0:
            raise ValueError(
                "config.posture_cost, config.smooth_cost: expected non-negative costs [1/rad], got "
                f"{config.posture_cost} and {config.smooth_cost}"
            )
        target = np.asarray(model.qpos0 if posture_target is None else posture_target, dtype=np.float64)
        self._posture = target[self._mj_adr].copy()
        self._joints_task: placo.JointsTask | None = None
        if config.posture_cost > 0 or config.smooth_cost > 0:
            self._joints_task = self.solver.add_joints_task()
            self._set_prediction(None)

    def _set_prediction(self, qpos: FloatArray | None) -> None:
        """Aim the joint pull at the posture blended with the reference ``qpos`` (pinocchio layout)."""
        if self._joints_task is None:
            return
        wp, ws = self.config.posture_cost**2, self.config.smooth_cost**2
        if qpos is None or ws == 0:
            # Until there is a prediction, the posture alone pulls, with its own weight.
            goal, weight = self._posture, wp
        else:
            goal = (wp * self._posture + ws * qpos[self._pin_adr]) / (wp + ws)
            weight = wp + ws
        self._joints_task.set_joints({n: float(v) for n, v in zip(self._joint_names, goal, strict=True)})
        self._joints_task.configure("joint_pull", "soft", weight)

    def _pack_targets(
        self, targets: TargetSet, cost_scale: Mapping[str, FloatArray]
    ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """Positions (T, K, 3), orientations (T, K, 3, 3), finite cost factors (T, K) and holds (T, K)."""
        T = next(iter(targets.pos_w.values())).shape[0]
        K = len(self.names)
        pos = np.zeros((T, K, 3))
        rot_w = np.tile(np.eye(3), (T, K, 1, 1))
        scale = np.ones((T, K))
        for k, name in enumerate(self.names):
            if name not in targets.pos_w:
                raise ValueError(f"targets: no target {name!r}; targets: {', '.join(targets.pos_w)}")
            pos[:, k] = targets.pos_w[name]
            if name in targets.rot_w:
                rot_w[:, k] = targets.rot_w[name]
            elif self.orientation_cost[k] > 0:
                raise ValueError(f"targets: {name!r} has an orientation cost but no orientation target")
            if name in cost_scale:
                c = np.asarray(cost_scale[name], dtype=np.float64)
                if c.shape != (T,) or np.any(np.isnan(c)) or np.any(c <= 0):
                    raise ValueError(
                        f"cost_scale[{name!r}]: expected ({T},) positive factors (inf: hold), got {c}"
                    )
                scale[:, k] = c
        hold = np.isinf(scale)
        # A held target's weights, used where a step cannot hold it and in the convergence test, are the
        # largest finite factor of the clip (the mink solver's rule).
        peak = np.maximum(np.where(hold, 0.0, scale).max(axis=0), 1.0)
        scale = np.where(hold, peak[None, :], scale)
        return pos, rot_w, scale, hold

    def _set_frame_targets(
        self, pos: FloatArray, rot_w: FloatArray, scale: FloatArray, held: NDArray[np.bool_]
    ) -> None:
        for k in range(len(self.names)):
            pos_task, ori_task = self._position_tasks[k], self._orientation_tasks[k]
            if pos_task is not None:
                pos_task.target_world = pos[k]
            if ori_task is not None:
                ori_task.R_world_frame = rot_w[k]
        self._scale = scale
        self._held = held
        self._configure_targets(hold=True)
        if self.floor is not None:
            # A held sole sits on its target on the floor; its points would only repeat the equality rows
            # as inequalities, which makes the QP degenerate (as in the mink solver).
            self._set_floor_pairs(frozenset(int(j) for j in self._target_joint[held]))

    def _tasks(self) -> list[tuple[placo.PositionTask | placo.OrientationTask, float, bool]]:
        """(task, weight factor, held) of every target task: position tasks first, then orientations."""
        out: list[tuple[placo.PositionTask | placo.OrientationTask, float, bool]] = []
        for tasks, costs in (
            (self._position_tasks, self.position_cost),
            (self._orientation_tasks, self.orientation_cost),
        ):
            for k, task in enumerate(tasks):
                if task is not None:
                    out.append((task, float(costs[k] * self._scale[k]), bool(self._held[k])))
        return out

    def _residual(self) -> FloatArray:
        """Weighted error rows of the targets in the current state (mink's costs, so comparable).

        placo's tasks state their rows as ``A dq = b``; ``b`` is the error (target minus current, a
        rotation vector for orientations) once ``update()`` has seen the current state.
        """
        rows = []
        for task, w, _ in self._tasks():
            task.update()
            rows.append(w * np.asarray(task.b).ravel())
        return np.concatenate(rows)

    def _predicted_residual(self, dq: FloatArray) -> FloatArray:
        """The linear model's weighted target rows after the step ``dq``, from the tasks' last update."""
        return np.concatenate(
            [w * (np.asarray(t.b).ravel() - np.asarray(t.A) @ dq) for t, w, _ in self._tasks()]
        )

    def _hold_error(self) -> float:
        """Largest deviation of a held coordinate from its hold [m or rad] (0 when nothing is held)."""
        errors = [float(np.max(np.abs(t.b))) for t, _, held in self._tasks() if held]
        return max(errors, default=0.0)

    # -- Layout --------------------------------------------------------------------------------------

    def _map_joints(self, model: mujoco.MjModel) -> None:
        """Match the MuJoCo model's hinge joints to pinocchio's by name."""
        free = model.njnt > 0 and int(model.jnt_type[0]) == mujoco.mjtJoint.mjJNT_FREE
        if not free or model.jnt_qposadr[0] != 0:
            raise ValueError("model: expected a floating-base robot whose first joint is the free joint")
        names: list[str] = []
        mj_adr: list[int] = []
        pin_adr: list[int] = []
        for j in range(1, model.njnt):
            name = model.joint(j).name
            if int(model.jnt_type[j]) != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"model: joint {name!r} is not a hinge; only hinges cross to the URDF")
            jid = self._pin.getJointId(name)
            if jid >= self._pin.njoints or self._pin.joints[jid].nq != 1:
                valid = [str(n) for n in self._pin.names[2:]]
                raise ValueError(
                    f"model: the URDF has no revolute joint {name!r}; its joints: {', '.join(valid)}"
                )
            names.append(name)
            mj_adr.append(int(model.jnt_qposadr[j]))
            pin_adr.append(int(self._pin.joints[jid].idx_q))
        if len(names) != self._pin.nq - 7:
            raise ValueError(f"model: {len(names)} hinge joints, but the URDF has {self._pin.nq - 7}")
        self._nj = len(names)
        self._joint_names = names
        self._mj_adr = np.asarray(mj_adr, dtype=np.int64)
        self._pin_adr = np.asarray(pin_adr, dtype=np.int64)
        # Joint name -> index among pinocchio's joint coordinates (q[7:]).
        self._joint_index = {n: a - 7 for n, a in zip(names, pin_adr, strict=True)}

    def to_pinocchio(self, qpos: FloatArray) -> FloatArray:
        """(..., nq) MuJoCo configurations -> pinocchio's layout.

        MuJoCo: root position, root quaternion (w, x, y, z), joints in MuJoCo order. pinocchio: root
        position, root quaternion (x, y, z, w), joints in the URDF's tree order. This and
        :meth:`to_mujoco` are the only places where the quaternion's order changes.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        out = np.empty_like(qpos)
        out[..., :3] = qpos[..., :3]
        out[..., 3:7] = qpos[..., [4, 5, 6, 3]]  # wxyz -> xyzw
        out[..., self._pin_adr] = qpos[..., self._mj_adr]
        return out

    def to_mujoco(self, q: FloatArray) -> FloatArray:
        """(..., nq) pinocchio configurations -> MuJoCo's layout (the inverse of :meth:`to_pinocchio`)."""
        q = np.asarray(q, dtype=np.float64)
        out = np.empty_like(q)
        out[..., :3] = q[..., :3]
        out[..., 3:7] = q[..., [6, 3, 4, 5]]  # xyzw -> wxyz
        out[..., self._mj_adr] = q[..., self._pin_adr]
        return out

    def _set_state(self, q: FloatArray) -> None:
        """Put placo's robot in a configuration of pinocchio's layout and update its kinematics."""
        self.robot.state.q = q
        self.robot.update_kinematics()

    def set_qpos(self, qpos: FloatArray) -> None:
        """Put placo's robot in a (nq,) MuJoCo configuration (to read its frames with :meth:`frame_pose`)."""
        self._set_state(self.to_pinocchio(qpos))

    def frame_pose(self, name: str) -> tuple[FloatArray, FloatArray]:
        """World position (3,) [m] and rotation (3, 3) of a URDF frame in placo's current state."""
        T = np.asarray(self.robot.get_T_world_frame(name))
        return T[:3, 3].copy(), T[:3, :3].copy()

    def _check_kinematics(self) -> None:
        """Raise unless the URDF puts every body and site where the MuJoCo model does.

        One configuration away from every symmetry (a tilted, shifted root; every joint at a different
        angle within its range) checks the joint axes, the link offsets and the two layouts at once.
        """
        model = self.model
        data = mujoco.MjData(model)
        qpos = model.qpos0.copy()
        qpos[:3] = (0.3, -0.2, 0.9)
        qpos[3:7] = rot.normalize(np.array([0.9, 0.1, -0.2, 0.3]))
        for k, adr in enumerate(self._mj_adr):
            j = int(np.flatnonzero(model.jnt_qposadr == adr)[0])
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-1.0, 1.0)
            qpos[adr] = lo + (hi - lo) * (0.2 + 0.6 * ((0.37 * (k + 1)) % 1.0))
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        self.set_qpos(qpos)
        worst, where = 0.0, ""
        named = [(model.body(b).name, data.xpos[b], data.xmat[b]) for b in range(1, model.nbody)]
        named += [(model.site(s).name, data.site_xpos[s], data.site_xmat[s]) for s in range(model.nsite)]
        for name, pos, mat in named:
            if not name or not self._pin.existFrame(name):
                continue
            p, R = self.frame_pose(name)
            err = max(float(np.max(np.abs(p - pos))), float(np.max(np.abs(R - mat.reshape(3, 3)))))
            if err > worst:
                worst, where = err, name
        if worst > KINEMATICS_TOL:
            raise ValueError(
                f"urdf: its forward kinematics disagree with the MuJoCo model by {worst:.3g} at {where!r}; "
                "export the URDF from the same model"
            )

    # -- Collision geometry --------------------------------------------------------------------------

    def _geom_objects(self, model: mujoco.MjModel) -> dict[int, pin.GeometryObject]:
        """MuJoCo collision geom id -> the URDF's collision object for it, capsules made whole again.

        The URDF lists each link's collision geoms in the MuJoCo body's order, a capsule as a cylinder
        and two spheres (URDF has no capsule). The objects are matched in that order and checked against
        the MuJoCo geom; each capsule's three objects become one coal capsule of the same solid (one
        distance query per pair instead of nine).
        """
        cm = self.robot.collision_model
        per_link: dict[str, list[int]] = {}
        for k, o in enumerate(cm.geometryObjects):
            per_link.setdefault(str(self._pin.frames[o.parentFrame].name), []).append(k)
        out: dict[int, pin.GeometryObject] = {}
        for b in range(1, model.nbody):
            link = model.body(b).name
            queue = per_link.get(link, [])
            i = 0
            for g in range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b]):
                if not (model.geom_contype[g] or model.geom_conaffinity[g]):
                    continue
                gname = model.geom(g).name or f"#{g}"
                capsule = int(model.geom_type[g]) == mujoco.mjtGeom.mjGEOM_CAPSULE
                n = 3 if capsule else 1
                if i + n > len(queue):
                    raise ValueError(f"urdf: link {link!r} lacks the collision geometry of geom {gname!r}")
                first = cm.geometryObjects[queue[i]]
                if not np.allclose(first.placement.translation, model.geom_pos[g], atol=KINEMATICS_TOL):
                    raise ValueError(
                        f"urdf: the collision geometry of {gname!r} is not where the model has it"
                    )
                shape = first.geometry
                if capsule:
                    radius = model.geom_size[g][0]
                    if not isinstance(shape, coal.Cylinder) or not np.isclose(shape.radius, radius):
                        raise ValueError(f"urdf: geom {gname!r} should be a cylinder and two spheres")
                    shape = coal.Capsule(shape.radius, 2.0 * shape.halfLength)
                out[g] = pin.GeometryObject(
                    gname, first.parentJoint, first.parentFrame, first.placement, shape
                )
                i += n
            if i != len(queue):
                raise ValueError(f"urdf: link {link!r} has collision geometry that the model lacks")
        return out

    def _self_collision(
        self,
        model: mujoco.MjModel,
        config: SolverConfig,
        objects: Mapping[int, pin.GeometryObject],
        collision_groups: Sequence[tuple[Sequence[str], Sequence[str]]],
        collision_pairs: Sequence[tuple[str, str]],
    ) -> SelfCollisionRows | None:
        """The self-collision rows for the geom pairs named by the groups and pairs (None: no pairs)."""
        if not config.collision:
            return None
        by_name = {model.geom(g).name: g for g in objects}
        pairs: set[tuple[int, int]] = set()
        for a, b in collision_groups:
            ga, gb = geoms_of_bodies(model, a), geoms_of_bodies(model, b)
            pairs.update((x, y) for x in ga for y in gb if x in objects and y in objects and x != y)
        for a, b in collision_pairs:
            for name in (a, b):
                if name not in by_name:
                    valid = ", ".join(sorted(by_name))
                    raise ValueError(f"collision_pairs: no collision geom {name!r}; valid names: {valid}")
            pairs.add((by_name[a], by_name[b]))
        pairs = {(min(x, y), max(x, y)) for x, y in pairs}
        if not pairs:
            return None
        geometry = pin.GeometryModel()
        index = {
            g: int(geometry.addGeometryObject(objects[g])) for g in sorted({g for p in pairs for g in p})
        }
        for x, y in sorted(pairs):
            geometry.addCollisionPair(pin.CollisionPair(index[x], index[y]))
        return SelfCollisionRows(
            self._pin,
            self._kinematics,
            geometry,
            margin=config.collision_margin,
            detection=config.collision_detection,
            gain=config.collision_gain,
            max_push=config.collision_max_push,
        )

    def _floor(
        self,
        model: mujoco.MjModel,
        config: SolverConfig,
        objects: Mapping[int, pin.GeometryObject],
        floor_geom: str,
        floor_pairs_geoms: Sequence[str] | None,
    ) -> list[tuple[int, int, int]]:
        """Add the floor and the geoms it holds up to placo's collision model.

        Returns (robot object, floor object, the robot object's joint) for each floor pair.
        """
        if not config.floor:
            return []
        by_name = {model.geom(g).name: g for g in objects}
        if floor_pairs_geoms is None:
            geoms = [g for name, g in by_name.items() if name != floor_geom]
        else:
            for name in floor_pairs_geoms:
                if name not in by_name:
                    valid = ", ".join(sorted(by_name))
                    raise ValueError(f"floor_pairs_geoms: no collision geom {name!r}; valid names: {valid}")
            geoms = [by_name[name] for name in floor_pairs_geoms]
        self._floor_points = FloorPoints(self._kinematics, [objects[g] for g in sorted(set(geoms))])
        cm = self.robot.collision_model
        # coal's half space holds the points with n . p <= d. Its surface lies the collision margin below
        # z = 0, so that placo's constraint, which keeps pairs the margin apart, lets a sole rest on z = 0.
        floor = pin.GeometryObject(
            "floor",
            0,
            0,
            pin.SE3.Identity(),
            coal.Halfspace(np.array([0.0, 0.0, 1.0]), -config.collision_margin),
        )
        floor_id = int(cm.addGeometryObject(floor))
        return [
            (int(cm.addGeometryObject(objects[g])), floor_id, int(objects[g].parentJoint))
            for g in sorted(set(geoms))
        ]

    def _set_floor_pairs(self, skip: frozenset[int]) -> None:
        """Pair the floor with every watched geom except those moved by the joints in ``skip``."""
        if skip == self._floor_skip:
            return
        cm = self.robot.collision_model
        cm.removeAllCollisionPairs()
        for obj, floor, joint in self._floor_pairs:
            if joint not in skip:
                cm.addCollisionPair(pin.CollisionPair(obj, floor))
        self._floor_skip = skip

    def _lowest(self) -> float:
        """Height of the lowest watched surface point above the floor [m] (inf without a floor)."""
        if self.floor is None:
            return np.inf
        return self._floor_points.lowest(np.asarray(self.robot.state.q), skip=self._floor_skip or frozenset())

    # -- Solve ---------------------------------------------------------------------------------------

    def _qp_step(self, *, relaxed: bool, floor_margin: float) -> FloatArray:
        """Refresh the half-space rows, solve placo's QP and apply the step."""
        q = np.asarray(self.robot.state.q)
        x = q[7:]
        step = self.config.max_step if self.config.max_step > 0 else _UNBOUNDED
        hi = np.full(self._nj, step)
        lo = -hi
        if self._anchor is not None:
            # As in the mink solver, a configuration already outside the band (the warm start can put it
            # there) may always move back towards it, so the box always contains a zero step.
            hi = np.minimum(hi, np.maximum(self._anchor + self._band - x, 0.0))
            lo = np.maximum(lo, np.minimum(self._anchor - self._band - x, 0.0))
        # The joint ranges, exactly (a hinge angle is linear in its step).
        hi = np.minimum(hi, self._upper - x)
        lo = np.maximum(lo, self._lower - x)
        A = self._band_A
        b = np.concatenate((np.minimum(x + hi, _UNBOUNDED), -np.maximum(x + lo, -_UNBOUNDED)))
        if self.collision is not None:
            self.collision.relaxed = relaxed
            rows, rhs = self.collision.rows(q)
            if len(rows):
                A, b = np.vstack((A, rows)), np.concatenate((b, rhs))
        self._halfspaces.A = A
        self._halfspaces.b = b
        if self.floor is not None:
            self.floor.self_collisions_margin = floor_margin
        dq = np.asarray(self.solver.solve(True))
        self.robot.update_kinematics()
        return dq

    def _solve_step(self, lowest: float) -> tuple[FloatArray, bool, bool]:
        """One QP step: (step, whether the holds were kept, whether the pushes out of contact were kept).

        Where the QP has no solution the constraints are loosened in the mink solver's order: first the
        holds (the held targets are then only heavily weighted), then the pushes out of contact (an
        overlapping pair, or a point below the floor, may then not get any deeper but need not move out).
        Joint ranges and the velocity band are never loosened.

        Args:
            lowest: Height of the lowest watched point above the floor at the start of the step [m].
        """
        margin = self.config.collision_margin
        holding = bool(self._held.any())
        try:
            if holding:
                try:
                    return self._qp_step(relaxed=False, floor_margin=margin), True, True
                except RuntimeError as exc:
                    if not _is_qp_error(exc):
                        raise
                    self._counts["unheld"] += 1
                    self._configure_targets(hold=False)
            try:
                return self._qp_step(relaxed=False, floor_margin=margin), not holding, True
            except RuntimeError as exc:
                if not _is_qp_error(exc):
                    raise
            self._counts["relaxed"] += 1
            # placo's floor rows keep every point the margin above the half space; with the margin lowered
            # to the lowest point's, that point may not sink further and the others not below it.
            step = self._qp_step(relaxed=True, floor_margin=min(margin, lowest + margin))
            return step, not holding, False
        finally:
            self._configure_targets(hold=True)
            if self.collision is not None:
                self.collision.relaxed = False

    def _contact_depth(self) -> tuple[float, float]:
        """(deepest overlap, lowest height above the floor) of the watched geoms in the current state [m].

        The overlap, 0 where nothing overlaps, includes the depth of a point below the floor; the height
        is inf where no watched point is near the floor.
        """
        overlap = 0.0
        if self.collision is not None:
            self.collision.rows(np.asarray(self.robot.state.q))
            overlap = max(0.0, -self.collision.deepest)
        lowest = self._lowest()
        return max(overlap, -lowest), lowest

    def _restart(self, q: FloatArray) -> tuple[float, float, float]:
        """Start the frame over from ``q``: (cost, overlap, lowest height) there."""
        self._set_state(q)
        residual = self._residual()
        return float(residual @ residual), *self._contact_depth()

    def _iterate(self, max_iters: int, *, fallback: FloatArray | None = None) -> int:
        """Iterate on the current frame from the current state, with the mink solver's stopping rule.

        A Gauss-Newton step lands where the linearised targets are best met, so a frame is done once the
        weighted target rows after a step differ from the linear model's prediction by less than
        ``converge_tol`` (or the step made no headway, or moved no joint by ``step_tol``); unless the step
        started inside a contact or left a held target off its hold, and that overlap or hold error is
        still shrinking.

        Args:
            max_iters: Cap on iterations.
            fallback: Where to restart if the starting state overlaps more than one step can push out
                (the previous frame's solution, when the start is an extrapolated guess).
        """
        cfg = self.config
        residual = self._residual()
        cost = float(residual @ residual)
        prev_overlap = prev_hold = np.inf
        for it in range(1, max_iters + 1):
            overlap, lowest = self._contact_depth()
            if it == 1 and fallback is not None and overlap > cfg.collision_max_push:
                # The prediction ran deep into a contact, which the velocity band may not let it leave;
                # the previous solution is a start without that overlap.
                cost, overlap, lowest = self._restart(fallback)
            dq, held, pushes = self._solve_step(lowest)
            if it == 1 and fallback is not None and not pushes:
                # Likewise where the push out of the prediction's contact could not be kept.
                cost, overlap, lowest = self._restart(fallback)
                dq, held, pushes = self._solve_step(lowest)
            predicted = self._predicted_residual(dq)
            residual = self._residual()
            new_cost = float(residual @ residual)
            mismatch = residual - predicted
            step = float(np.max(np.abs(dq[6:])))
            # A step cut short by the trust region left gain that the next step can still take.
            cut_short = cfg.max_step > 0 and step >= 0.999 * cfg.max_step
            converged = float(mismatch @ mismatch) <= cfg.converge_tol and not cut_short
            converged |= cost - new_cost <= cfg.rel_tol * cost
            converged |= step < cfg.step_tol
            cost = new_cost
            if not converged:
                continue
            if pushes and overlap > VIOLATION_TOL and overlap < PROGRESS * prev_overlap:
                prev_overlap = overlap
                continue
            hold_error = self._hold_error() if held else 0.0
            if hold_error > HOLD_TOL and hold_error < PROGRESS * prev_hold:
                prev_hold = hold_error
                continue
            return it
        return max_iters

    def _extrapolate(self, q0: FloatArray, q1: FloatArray) -> FloatArray:
        """q1 moved on by the step from q0 to q1 (on the configuration manifold), within the joint ranges."""
        out = np.asarray(pin.integrate(self._pin, q1, pin.difference(self._pin, q0, q1)))
        out[7:] = np.clip(out[7:], self._lower, self._upper)
        return out

    # -- The frame loop's steps (see FrameRetargeter.solve; placo's QP has no solution even with the holds
    # and the pushes relaxed: RuntimeError) ----------------------------------------------------------------

    label = "placo IK"

    @property
    def _solver_nq(self) -> int:
        return int(self._pin.nq)

    def _prepare(self, targets: TargetSet, cost_scale: dict[str, FloatArray]) -> int:
        self._packed = self._pack_targets(targets, cost_scale)
        return len(self._packed[0])

    def _set_frame(self, t: int, *, held: bool) -> None:
        pos, rot_w, scale, hold = self._packed
        self._set_frame_targets(
            pos[t], rot_w[t], scale[t], hold[t] if held else np.zeros(len(self.names), dtype=bool)
        )

    def _set_anchor(self, prev: FloatArray | None) -> None:
        self._anchor = None if prev is None else prev[7:]

    def _start(self, q_init: FloatArray) -> None:
        q0 = self.to_pinocchio(q_init)
        q0[3:7] /= np.linalg.norm(q0[3:7])
        self._set_state(q0)

    def _frame_solution(self, prev: FloatArray | None) -> FloatArray:
        return np.array(self.robot.state.q, dtype=np.float64)

    def _to_solver(self, qpos: FloatArray) -> FloatArray:
        return self.to_pinocchio(qpos)

    def _to_mujoco(self, q: FloatArray) -> FloatArray:
        return self.to_mujoco(q)
