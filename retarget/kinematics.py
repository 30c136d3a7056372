"""Forward kinematics of a robot trajectory with MuJoCo: body poses and their velocities."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.retarget.post import angular_velocity_w, finite_difference

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BodyStates:
    """World-frame body states of a trajectory, bodies in MuJoCo order without the world body.

    Attributes:
        names: (B,) body names.
        pos_w: (T, B, 3) body origins [m].
        quat_w: (T, B, 4) wxyz orientations, continuous in time.
        lin_vel_w: (T, B, 3) velocity of the body origins [m/s].
        ang_vel_w: (T, B, 3) angular velocities [rad/s].
    """

    names: tuple[str, ...]
    pos_w: FloatArray
    quat_w: FloatArray
    lin_vel_w: FloatArray
    ang_vel_w: FloatArray


def robot_body_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Body names in MuJoCo's depth-first order, world excluded."""
    return tuple(str(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)) for b in range(1, model.nbody))


def body_poses(model: mujoco.MjModel, qpos: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(T, B, 3) positions and (T, B, 4) wxyz orientations of every body for each configuration."""
    data = mujoco.MjData(model)
    T = len(qpos)
    pos = np.empty((T, model.nbody - 1, 3))
    quat = np.empty((T, model.nbody - 1, 4))
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        pos[t] = data.xpos[1:]
        quat[t] = data.xquat[1:]
    return pos, quat


def body_states(model: mujoco.MjModel, qpos: FloatArray, *, fps: float) -> BodyStates:
    """Body poses by forward kinematics and velocities by central differences."""
    pos, quat = body_poses(model, qpos)
    quat = rot.make_continuous(quat, axis=0)
    return BodyStates(
        names=robot_body_names(model),
        pos_w=pos,
        quat_w=quat,
        lin_vel_w=finite_difference(pos, fps=fps),
        ang_vel_w=angular_velocity_w(quat, fps=fps),
    )
