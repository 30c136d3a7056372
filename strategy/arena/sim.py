"""Many boxing arenas stepped as one batch: the physics on a thread pool, the state in batch arrays.

As the tracker's :class:`~robostriker.skills.tracker.sim.BatchedSim`, each arena is one ``MjData`` stepped by
``mj_step(model, data, 4)`` (200 Hz physics, 50 Hz control; ``mj_step`` releases the GIL, so a plain
thread pool runs arenas in parallel). The arenas share one read-only ``MjModel``. After a step each
worker refreshes its arenas' kinematics and copies, per robot, what the observations, rewards and
metrics read: configuration and velocity in the single-robot layout, the torso and fist poses and
velocities, the contact forces between the two robots on each torso and fist, and whether a body other
than the feet touches the floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills.tracker.pool import ChunkPool
from robostriker.skills.tracker.sim import DECIMATION, step_checked
from robostriker.strategy.arena.scene import PREFIXES, RobotSlices, robot_slices

FloatArray = NDArray[np.float64]


@dataclass
class ArenaState:
    """Batch arrays filled after every step; leading shape (N arenas, 2 robots), world frame, wxyz.

    Attributes:
        qpos: (N, 2, 36) each robot's configuration (free joint, then the 29 joints in official order).
        qvel: (N, 2, 35) each robot's velocity (free joint angular part in its base frame, MuJoCo's).
        torso_pos_w, torso_vel_w: (N, 2, 3) torso origin [m] and its velocity [m/s].
        fist_pos_w, fist_vel_w: (N, 2, 2, 3) left and right hand origins and velocities.
        torso_force: (N, 2) contact force on each torso from the other robot [N].
        fist_force: (N, 2, 2) contact force on each fist from the other robot [N].
        floor_contact: (N, 2) whether a body other than the feet touches the floor.
        torque: (N, 2, 29) each robot's actuator torques [N m], official joint order.
        diverged: (N,) whether the arena's physics blew up in the last step (MuJoCo then resets its
            data to the model's rest configuration, so the state no longer continues the bout).
    """

    qpos: FloatArray
    qvel: FloatArray
    torso_pos_w: FloatArray
    torso_vel_w: FloatArray
    fist_pos_w: FloatArray
    fist_vel_w: FloatArray
    torso_force: FloatArray
    fist_force: FloatArray
    floor_contact: NDArray[np.bool_]
    torque: FloatArray
    diverged: NDArray[np.bool_]


class ArenaSim:
    """N arenas of the model's two robots.

    Args:
        num_arenas: Arenas stepped together.
        model: The arena model (:func:`~robostriker.strategy.arena.scene.arena_model`).
        threads: Worker threads; by default the CPUs this process may run on.
    """

    def __init__(self, num_arenas: int, *, model: mujoco.MjModel, threads: int | None = None) -> None:
        if num_arenas < 1:
            raise ValueError(f"num_arenas: expected at least 1 arena, got {num_arenas}")
        self.model = model
        self.num_arenas = num_arenas
        self.robots: tuple[RobotSlices, RobotSlices] = (
            robot_slices(model, PREFIXES[0]),
            robot_slices(model, PREFIXES[1]),
        )
        self.datas = [mujoco.MjData(model) for _ in range(num_arenas)]
        self._workers = ChunkPool(num_arenas, threads)
        self.threads = self._workers.threads
        self._map = self._workers.map
        n = num_arenas
        self.state = ArenaState(
            qpos=np.zeros((n, 2, 36)),
            qvel=np.zeros((n, 2, 35)),
            torso_pos_w=np.zeros((n, 2, 3)),
            torso_vel_w=np.zeros((n, 2, 3)),
            fist_pos_w=np.zeros((n, 2, 2, 3)),
            fist_vel_w=np.zeros((n, 2, 2, 3)),
            torso_force=np.zeros((n, 2)),
            fist_force=np.zeros((n, 2, 2)),
            floor_contact=np.zeros((n, 2), dtype=bool),
            diverged=np.zeros(n, dtype=bool),
            torque=np.zeros((n, 2, 29)),
        )
        self._ctrl = np.zeros((n, model.nu))
        self._classify(model)

    def _classify(self, model: mujoco.MjModel) -> None:
        """Lookup tables that turn a contact's geoms into what it means, for a vectorised pass."""
        # Per body: which robot it belongs to (-1: the world) and its role: 0 other, 1 torso, 2 left fist,
        # 3 right fist.
        body_robot = np.full(model.nbody, -1, dtype=np.int64)
        body_role = np.zeros(model.nbody, dtype=np.int64)
        for k, r in enumerate(self.robots):
            body_robot[r.bodies] = k
            body_role[r.torso] = 1
            body_role[r.fists] = (2, 3)
        self._body_robot = body_robot
        self._body_role = body_role
        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._geom_floor = np.arange(model.ngeom) == floor
        # Any geom of a foot (its sole spheres and its box) may touch the floor in a stance: a heel
        # strike or a toe-off puts the box's edge down, and that is no fall.
        foot = np.array([model.body(b).name.endswith(c.FOOT_BODIES) for b in range(model.nbody)])
        self._geom_foot = foot[model.geom_bodyid]
        self._roots = [int(model.body_rootid[r.bodies[0]]) for r in self.robots]
        # Torso, left and right fist of each robot: (2, 3) body ids, and flat for one fancy index.
        self._tracked = np.stack([np.concatenate(([r.torso], r.fists)) for r in self.robots])
        self._tracked_flat = self._tracked.ravel()
        n = self.num_arenas
        self._qpos_all = np.zeros((n, model.nq))
        self._qvel_all = np.zeros((n, model.nv))
        self._force_all = np.zeros((n, model.nu))
        self._xpos = np.zeros((n, self._tracked_flat.size, 3))
        self._cvel = np.zeros((n, self._tracked_flat.size, 6))
        self._com = np.zeros((n, 2, 3))

    def close(self) -> None:
        self._workers.close()

    def step(self, ctrl: FloatArray, *, nstep: int = DECIMATION) -> None:
        """Apply (N, 2, 29) joint targets [rad], each robot's in the official joint order, for ``nstep``
        physics steps."""
        if ctrl.shape != (self.num_arenas, 2, 29):
            raise ValueError(f"ctrl: expected shape {(self.num_arenas, 2, 29)}, got {ctrl.shape}")
        for k, r in enumerate(self.robots):
            self._ctrl[:, r.ctrl] = ctrl[:, k]
        self._map(self._step_chunk, nstep)

    def _step_chunk(self, chunk: range, nstep: int) -> None:
        for i in chunk:
            d = self.datas[i]
            d.ctrl[:] = self._ctrl[i]
            self.state.diverged[i] = step_checked(self.model, d, nstep)
            self._refresh(i)
        self._gather(chunk)

    def _refresh(self, i: int) -> None:
        """Kinematics of arena ``i`` (``mj_step`` leaves them a physics step behind), copied raw into the
        batch buffers; :meth:`_gather` turns them into the per-robot state for a whole chunk at once."""
        m, d = self.model, self.datas[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        self._qpos_all[i] = d.qpos
        self._qvel_all[i] = d.qvel
        self._force_all[i] = d.actuator_force
        self._xpos[i] = d.xpos[self._tracked_flat]
        self._cvel[i] = d.cvel[self._tracked_flat]
        self._com[i] = d.subtree_com[self._roots]
        self._contacts(i)

    def _gather(self, ids: range | NDArray[np.int64]) -> None:
        """The per-robot state of arenas ``ids`` from the raw buffers, in batched numpy."""
        s = self.state
        idx = np.asarray(ids if isinstance(ids, np.ndarray) else np.arange(ids.start, ids.stop))
        if not idx.size:
            return
        for k, r in enumerate(self.robots):
            s.qpos[idx, k] = self._qpos_all[idx][:, r.qpos]
            s.qvel[idx, k] = self._qvel_all[idx][:, r.qvel]
            s.torque[idx, k] = self._force_all[idx][:, r.ctrl]
        pos = self._xpos[idx].reshape(idx.size, 2, 3, 3)
        cvel = self._cvel[idx].reshape(idx.size, 2, 3, 6)
        # cvel is (angular, linear) about the subtree centre of mass of each robot's tree.
        vel = cvel[..., 3:] + rot.cross(cvel[..., :3], pos - self._com[idx][:, :, None, :])
        s.torso_pos_w[idx], s.fist_pos_w[idx] = pos[:, :, 0], pos[:, :, 1:]
        s.torso_vel_w[idx], s.fist_vel_w[idx] = vel[:, :, 0], vel[:, :, 1:]

    def _contacts(self, i: int) -> None:
        """Strike forces and floor contacts of arena ``i`` from its contact list."""
        m, d, s = self.model, self.datas[i], self.state
        s.torso_force[i] = 0.0
        s.fist_force[i] = 0.0
        s.floor_contact[i] = False
        if d.ncon == 0:
            return
        geoms = d.contact.geom
        bodies = m.geom_bodyid[geoms]
        robot = self._body_robot[bodies]
        floor = self._geom_floor[geoms]
        # A robot geom off the feet on the floor: that robot is down.
        down = floor[:, ::-1] & ~self._geom_foot[geoms] & (robot >= 0)
        for k in range(2):
            s.floor_contact[i, k] = bool(np.any(down & (robot == k)))
        between = (robot[:, 0] >= 0) & (robot[:, 1] >= 0) & (robot[:, 0] != robot[:, 1])
        if not between.any():
            return
        wrench = np.zeros(6)
        forces = np.zeros((2, 4, 3))  # per robot and role: the summed world force it receives
        for j in np.flatnonzero(between):
            mujoco.mj_contactForce(m, d, int(j), wrench)
            f_w = d.contact.frame[j].reshape(3, 3).T @ wrench[:3]
            # The contact force acts on geom2's body; geom1's body receives the reaction.
            for side, sign in ((1, 1.0), (0, -1.0)):
                b = bodies[j, side]
                forces[self._body_robot[b], self._body_role[b]] += sign * f_w
        norms = np.linalg.norm(forces, axis=-1)
        s.torso_force[i] = norms[:, 1]
        s.fist_force[i] = norms[:, 2:]

    def set_state(self, ids: NDArray[np.int64], qpos: FloatArray, qvel: FloatArray) -> None:
        """Place arenas' robots at (M, 2, 36) configurations and (M, 2, 35) velocities, targets at the
        configurations' joint angles."""
        for k_arena, i in enumerate(np.asarray(ids)):
            d = self.datas[i]
            d.time = 0.0
            for k, r in enumerate(self.robots):
                d.qpos[r.qpos] = qpos[k_arena, k]
                d.qvel[r.qvel] = qvel[k_arena, k]
                d.ctrl[r.ctrl] = qpos[k_arena, k, 7:]
            d.qacc_warmstart[:] = 0.0
            mujoco.mj_forward(self.model, d)
            self._refresh(i)
        self._gather(np.asarray(ids, dtype=np.int64))

    def snapshot(self) -> dict[str, FloatArray]:
        """Everything needed to continue the simulation bit for bit (for checkpoints)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        size = mujoco.mj_stateSize(self.model, spec)
        physics = np.zeros((self.num_arenas, size))
        for i, d in enumerate(self.datas):
            mujoco.mj_getState(self.model, d, physics[i], spec)
        fields = {f: np.array(getattr(self.state, f), copy=True) for f in ArenaState.__dataclass_fields__}
        return {"physics": physics, **fields}

    def restore(self, snap: dict[str, FloatArray]) -> None:
        """Inverse of :meth:`snapshot`."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        for i, d in enumerate(self.datas):
            mujoco.mj_setState(self.model, d, snap["physics"][i], spec)
            mujoco.mj_forward(self.model, d)
        # The gathered state is what the last step left, whatever the forward pass above recomputed.
        for f in ArenaState.__dataclass_fields__:
            getattr(self.state, f)[...] = snap[f]
