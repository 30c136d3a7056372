"""Kinematic limits for frame-by-frame retargeting that mink does not ship.

mink's own ``VelocityLimit`` bounds each QP step by ``v_max * dt``. A retargeting solve iterates several
steps per source frame, so that bound would let the joints move ``iterations * v_max * dt`` between two
frames. :class:`FrameVelocityLimit` instead bounds the *total* displacement from the previous frame's
solution, which is what a joint velocity limit at the clip's rate means.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class FrameVelocityLimit(mink.Limit):
    """|q_j - q_prev_j| <= v_max_j * frame_period for every hinge or slide joint with a limit.

    Args:
        model: The MuJoCo model.
        velocity_limits: Joint name -> maximum speed [rad/s or m/s].
        frame_period: Time between two source frames [s]; the limit is ``v_max * frame_period``.
    """

    def __init__(self, model: mujoco.MjModel, velocity_limits: dict[str, float], *, frame_period: float):
        if frame_period <= 0:
            raise ValueError(f"frame_period: expected a positive period [s], got {frame_period}")
        qpos_idx: list[int] = []
        qvel_idx: list[int] = []
        vmax: list[float] = []
        for name, limit in velocity_limits.items():
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                valid = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
                raise ValueError(f"velocity_limits: no joint {name!r}; valid names: {', '.join(map(str, valid))}")
            if int(model.jnt_type[jid]) not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ValueError(f"velocity_limits: joint {name!r} is not a hinge or slide joint")
            if not limit > 0:
                raise ValueError(f"velocity_limits[{name!r}]: expected a positive speed, got {limit}")
            qpos_idx.append(int(model.jnt_qposadr[jid]))
            qvel_idx.append(int(model.jnt_dofadr[jid]))
            vmax.append(float(limit))
        self.qpos_idx = np.asarray(qpos_idx, dtype=np.int64)
        self.max_step = np.asarray(vmax) * frame_period
        self.frame_period = frame_period
        n = len(qvel_idx)
        self._G = np.zeros((2 * n, model.nv))
        self._G[np.arange(n), qvel_idx] = 1.0
        self._G[n + np.arange(n), qvel_idx] = -1.0
        self.anchor: FloatArray | None = None

    def set_anchor(self, qpos: FloatArray | None) -> None:
        """Anchor the limit at the previous frame's solution (``None`` lifts it, e.g. for frame 0)."""
        self.anchor = None if qpos is None else np.array(qpos[self.qpos_idx], dtype=np.float64)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt  # The bound is per source frame, not per QP step.
        if self.anchor is None:
            return Constraint()
        q = configuration.q[self.qpos_idx]
        upper = self.anchor + self.max_step - q
        lower = self.anchor - self.max_step - q
        # A configuration already outside the band (it can only happen through rounding) must not make the
        # QP infeasible: clamp so that moving back towards the band is always allowed.
        upper = np.maximum(upper, 0.0)
        lower = np.minimum(lower, 0.0)
        return Constraint(G=self._G, h=np.concatenate((upper, -lower)))


class StepLimit(mink.Limit):
    """|dq_j| <= max_step for every joint in one QP step: a trust region for the linearised limits.

    Collision distances are linearised in the QP; a step of radians moves a fist by tens of centimetres
    along an arc, and the linear model then misses the contact. Bounding each step keeps the linear model
    honest; the solver takes more, smaller steps only where the motion is large (the first frame, jumps).
    """

    def __init__(self, model: mujoco.MjModel, *, max_step: float):
        if not max_step > 0:
            raise ValueError(f"max_step: expected a positive angle [rad], got {max_step}")
        dofs = [
            int(model.jnt_dofadr[j])
            for j in range(model.njnt)
            if int(model.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        ]
        n = len(dofs)
        self._G = np.zeros((2 * n, model.nv))
        self._G[np.arange(n), dofs] = 1.0
        self._G[n + np.arange(n), dofs] = -1.0
        self._h = np.full(2 * n, max_step)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del configuration, dt
        return Constraint(G=self._G, h=self._h)
