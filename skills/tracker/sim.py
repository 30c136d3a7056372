"""Many G1 simulations stepped as one batch, the physics in MuJoCo's C code on a pool of threads.

Each environment owns an ``MjModel`` copy (so that domain randomisation can change its friction, masses and
gains without touching the others) and an ``MjData``. One control step is ``mj_step(model, data, nstep)``
per environment: the PD law is MuJoCo's position actuator, so no Python runs between physics steps, and
``mj_step`` releases the GIL, so a plain thread pool over chunks of environments runs them in parallel.

After stepping, each worker refreshes the kinematics of its environments (``mj_step`` leaves ``xpos`` and
``cvel`` one physics step behind ``qpos``) and copies the state into preallocated batch arrays, so that the
observations and rewards that follow are computed once for the whole batch in numpy.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.skills.tracker.pool import ChunkPool

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

PHYSICS_DT = 0.005
"""Physics time step [s]: 200 Hz."""

DECIMATION = 4
"""Physics steps per control step: 50 Hz control."""


@dataclass(frozen=True)
class SceneConfig:
    """Solver settings of the tracking scene (mjlab's G1 tracking values).

    Attributes:
        timestep: Physics step [s].
        iterations: Constraint solver iterations.
        ls_iterations: Line-search iterations.
        limb_condim: Contact dimension of every robot geom other than the soles, on the floor and
            against other robot geoms. 1 (frictionless) is cheaper to solve, and such contacts are
            penalised anyway; the soles keep condim 3. (mjlab gives its G1's non-foot geoms condim 1 too,
            but leaves them the floor's priority, so there its limb-floor contacts take the floor's condim
            3 and only its self-contacts are frictionless.)
    """

    timestep: float = PHYSICS_DT
    iterations: int = 10
    ls_iterations: int = 20
    limb_condim: int = 1


def tracking_model(cfg: SceneConfig = SceneConfig()) -> mujoco.MjModel:
    """The project's G1 on its floor, with the tracking solver settings."""
    return apply_scene_settings(g1_model.load_model(scene=True), cfg)


def apply_scene_settings(model: mujoco.MjModel, cfg: SceneConfig = SceneConfig()) -> mujoco.MjModel:
    """Give a model of G1s on a floor the tracking solver settings and contact dimensions; returns it.

    Every geom with the robot's contact type is treated as a robot geom, so a scene of several G1s (the
    Stage III arena) gets the same contacts as the tracking scene.
    """
    model.opt.timestep = cfg.timestep
    model.opt.iterations = cfg.iterations
    model.opt.ls_iterations = cfg.ls_iterations
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    model.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    for g in range(model.ngeom):
        if model.geom_contype[g] != g1_model.ROBOT_BIT:
            continue
        # A contact takes the condim (and friction) of its geom of higher priority, and the larger of the
        # two only when their priorities are equal: at the floor's priority the floor's condim 3 would
        # win over the limbs' 1. Every robot geom therefore outranks the floor, so that a robot-floor
        # contact has the robot geom's condim; between two robot geoms the larger one still applies.
        model.geom_priority[g] = 1
        if "sole" not in model.geom(g).name:
            model.geom_condim[g] = cfg.limb_condim
    return model


@dataclass
class SimState:
    """Batch arrays the simulation fills after every step (world frame, wxyz quaternions).

    Attributes:
        qpos: (N, nq) configurations.
        qvel: (N, nv) velocities; the free joint's angular part is in the base frame (MuJoCo's convention).
        xpos: (N, B, 3) body origins, world body excluded [m].
        xquat: (N, B, 4) body orientations.
        lin_vel_w: (N, B, 3) body-origin linear velocities [m/s].
        ang_vel_w: (N, B, 3) body angular velocities [rad/s].
        foot_contact: (N, 2) whether the left and right sole touch the floor.
        self_contacts: (N,) number of penetrating robot-robot contacts.
        ground_contacts: (N,) number of floor contacts by geoms other than the soles.
        fall_contacts: (N,) number of floor contacts by geoms off the feet (a fall; a foot's box on
            the floor, a heel strike or a toe-off, is not one).
        diverged: (N,) whether the environment's physics blew up in the last step (MuJoCo then resets
            its data to the model's rest configuration, so the state no longer continues the episode).
    """

    qpos: FloatArray
    qvel: FloatArray
    xpos: FloatArray
    xquat: FloatArray
    lin_vel_w: FloatArray
    ang_vel_w: FloatArray
    foot_contact: NDArray[np.bool_]
    self_contacts: FloatArray
    ground_contacts: FloatArray
    fall_contacts: FloatArray
    diverged: NDArray[np.bool_]


#: MuJoCo's warnings for a simulation that blew up (it resets the data after each).
UNSTABLE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def step_checked(model: mujoco.MjModel, data: mujoco.MjData, nstep: int) -> bool:
    """``mj_step`` ``nstep`` times; returns whether the physics blew up on the way (MuJoCo warns and
    resets ``data`` to the model's rest configuration)."""
    for w in UNSTABLE_WARNINGS:
        data.warning[w].number = 0
    mujoco.mj_step(model, data, nstep)
    return any(data.warning[w].number > 0 for w in UNSTABLE_WARNINGS)


class BatchedSim:
    """N independent G1 simulations stepped together.

    Args:
        num_envs: Number of environments.
        model: The model every environment starts from (copied per environment).
        threads: Worker threads; by default the CPUs this process may run on.
    """

    def __init__(self, num_envs: int, *, model: mujoco.MjModel | None = None, threads: int | None = None):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected at least 1 environment, got {num_envs}")
        base = tracking_model() if model is None else model
        self.base_model = base
        self.num_envs = num_envs
        self.models = [_copy_model(base) for _ in range(num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._workers = ChunkPool(num_envs, threads)
        self.threads = self._workers.threads
        self._map = self._workers.map

        nb = base.nbody - 1
        self.state = SimState(
            qpos=np.zeros((num_envs, base.nq)),
            qvel=np.zeros((num_envs, base.nv)),
            xpos=np.zeros((num_envs, nb, 3)),
            xquat=np.zeros((num_envs, nb, 4)),
            lin_vel_w=np.zeros((num_envs, nb, 3)),
            ang_vel_w=np.zeros((num_envs, nb, 3)),
            foot_contact=np.zeros((num_envs, 2), dtype=bool),
            self_contacts=np.zeros(num_envs),
            ground_contacts=np.zeros(num_envs),
            fall_contacts=np.zeros(num_envs),
            diverged=np.zeros(num_envs, dtype=bool),
        )
        self._ctrl = np.zeros((num_envs, base.nu))
        self._cvel = np.zeros((num_envs, nb, 6))
        # Every body of the G1 hangs from one kinematic tree; its centre of mass is the reference point of
        # all the spatial velocities, so one point per environment suffices.
        roots = np.unique(base.body_rootid[1:])
        if roots.size != 1:
            raise ValueError(f"model: expected one kinematic tree under the world body, got {roots.size}")
        self._root = int(roots[0])
        self._com = np.zeros((num_envs, 3))
        self._contact_geom: list[NDArray[np.int32]] = [np.zeros((0, 2), np.int32)] * num_envs
        self._contact_dist: list[FloatArray] = [np.zeros(0)] * num_envs
        self._classify_geoms(base)

    def _classify_geoms(self, model: mujoco.MjModel) -> None:
        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        feet = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in c.FOOT_BODIES}
        # kind: 0 floor, 1 left sole, 2 right sole, 3 another geom of a foot, 4 any other robot geom. One
        # lookup per contact pair then classifies every contact of a step without a Python branch per
        # contact.
        kind = np.full(model.ngeom, 4, dtype=np.int64)
        kind[floor] = 0
        for g in range(model.ngeom):
            name = model.geom(g).name
            if name.startswith("left_sole"):
                kind[g] = 1
            elif name.startswith("right_sole"):
                kind[g] = 2
            elif int(model.geom_bodyid[g]) in feet:
                kind[g] = 3
        self._geom_kind = kind

    def close(self) -> None:
        self._workers.close()

    # Stepping ----------------------------------------------------------------------------------------

    def step(self, ctrl: FloatArray, *, nstep: int = DECIMATION) -> None:
        """Apply (N, nu) actuator controls (joint targets [rad]) for ``nstep`` physics steps."""
        if ctrl.shape != self._ctrl.shape:
            raise ValueError(f"ctrl: expected shape {self._ctrl.shape}, got {ctrl.shape}")
        self._ctrl[:] = ctrl
        self._map(self._step_chunk, nstep)

    def _step_chunk(self, chunk: range, nstep: int) -> None:
        for i in chunk:
            m, d = self.models[i], self.datas[i]
            d.ctrl[:] = self._ctrl[i]
            self.state.diverged[i] = step_checked(m, d, nstep)
            self._refresh(i)

    def _refresh(self, i: int) -> None:
        m, d, s = self.models[i], self.datas[i], self.state
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        s.qpos[i] = d.qpos
        s.qvel[i] = d.qvel
        s.xpos[i] = d.xpos[1:]
        s.xquat[i] = d.xquat[1:]
        self._cvel[i] = d.cvel[1:]
        self._com[i] = d.subtree_com[self._root]
        # The contacts are only collected here; they are classified for the whole batch at once in
        # finish_gather, because a dozen small numpy calls per environment cost more than the physics.
        self._contact_geom[i] = d.contact.geom.copy()
        self._contact_dist[i] = d.contact.dist.copy()

    def finish_gather(self) -> None:
        """Body velocities from the spatial velocities (one batched numpy pass for all environments).

        ``cvel`` is (angular, linear) about the subtree centre of mass of each body's kinematic tree, in
        world orientation; the velocity of the body origin adds ``omega x (p - c)``.
        """
        s = self.state
        s.ang_vel_w[:] = self._cvel[..., :3]
        s.lin_vel_w[:] = self._cvel[..., 3:] + rot.cross(self._cvel[..., :3], s.xpos - self._com[:, None, :])
        self._classify_contacts()

    def _classify_contacts(self) -> None:
        """Foot, self and non-foot floor contacts of every environment from the collected contact lists."""
        s = self.state
        counts = np.fromiter((len(g) for g in self._contact_geom), dtype=np.int64, count=self.num_envs)
        if not counts.sum():
            s.foot_contact[:] = False
            s.self_contacts[:] = 0.0
            s.ground_contacts[:] = 0.0
            s.fall_contacts[:] = 0.0
            return
        env = np.repeat(np.arange(self.num_envs), counts)
        kinds = self._geom_kind[np.concatenate(self._contact_geom)]
        penetrating = np.concatenate(self._contact_dist) < 0.0
        lo, hi = kinds.min(axis=1), kinds.max(axis=1)
        with_floor = lo == 0
        n = self.num_envs
        s.foot_contact[:, 0] = np.bincount(env, weights=with_floor & (hi == 1), minlength=n) > 0
        s.foot_contact[:, 1] = np.bincount(env, weights=with_floor & (hi == 2), minlength=n) > 0
        s.ground_contacts[:] = np.bincount(env, weights=with_floor & (hi >= 3), minlength=n)
        s.fall_contacts[:] = np.bincount(env, weights=with_floor & (hi == 4), minlength=n)
        s.self_contacts[:] = np.bincount(env, weights=~with_floor & penetrating, minlength=n)

    # State -------------------------------------------------------------------------------------------

    def set_state(self, env_ids: NDArray[np.int64], qpos: FloatArray, qvel: FloatArray) -> None:
        """Place environments at configurations and velocities and refresh their derived state.

        ``qvel`` follows MuJoCo's convention: the free joint's angular velocity in the base frame.
        """
        for k, i in enumerate(np.asarray(env_ids)):
            m, d = self.models[i], self.datas[i]
            # Only what the model uses is reset (no activations, mocap bodies or applied forces here):
            # mj_resetData and mj_forward would cost as much as the episode's first physics steps.
            d.time = 0.0
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            d.ctrl[:] = qpos[k, 7:]
            d.qacc_warmstart[:] = 0.0
            # Positions and contacts of the new state, for its first observation.
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            self._refresh(i)
        self.finish_gather()

    def snapshot(self) -> dict[str, FloatArray]:
        """Everything needed to continue the simulation bit for bit (for checkpoints)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        size = mujoco.mj_stateSize(self.models[0], spec)
        out = np.zeros((self.num_envs, size))
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_getState(m, d, out[i], spec)
        return {
            "physics": out,
            "qpos": self.state.qpos.copy(),
            "foot_contact": self.state.foot_contact.copy(),
            "self_contacts": self.state.self_contacts.copy(),
            "ground_contacts": self.state.ground_contacts.copy(),
            "fall_contacts": self.state.fall_contacts.copy(),
        }

    def restore(self, snap: dict[str, FloatArray]) -> None:
        """Inverse of :meth:`snapshot` (models must already carry the same randomisation)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_setState(m, d, snap["physics"][i], spec)
            # The contact list is not part of the integration state; running the position stage again
            # rebuilds it from the same configuration, exactly as the last physics step left it only if
            # the configuration matches, so the contact-derived fields are restored from the snapshot.
            mujoco.mj_forward(m, d)
            self._refresh(i)
        self.finish_gather()
        self.state.foot_contact[:] = snap["foot_contact"]
        self.state.self_contacts[:] = snap["self_contacts"]
        self.state.ground_contacts[:] = snap["ground_contacts"]
        # Snapshots from before the field existed (older checkpoints) keep the refreshed count.
        if "fall_contacts" in snap:
            self.state.fall_contacts[:] = snap["fall_contacts"]


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.copy(model)


def base_frame_velocity(quat: FloatArray, vel_w: FloatArray) -> FloatArray:
    """World-frame vectors expressed in the frames of ``quat`` (wxyz): ``R^T v``."""
    return rot.rotate(rot.conj(quat), vel_w)
