"""The robot's rest geometry: where its retargeting points sit at the zero configuration.

Everything here is measured from the MuJoCo model itself (no numbers typed in), so a different robot
model only needs a different point map in its mapping config.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_KINDS = {"body": mujoco.mjtObj.mjOBJ_BODY, "site": mujoco.mjtObj.mjOBJ_SITE}


def parse_frame_ref(ref: str) -> tuple[str, str]:
    """Split ``"body:pelvis"`` or ``"site:left_sole"`` into (kind, name)."""
    kind, sep, name = ref.partition(":")
    if not sep or kind not in _KINDS or not name:
        raise ValueError(f"frame reference: expected 'body:NAME' or 'site:NAME', got {ref!r}")
    return kind, name


def frame_id(model: mujoco.MjModel, ref: str) -> tuple[str, int]:
    """(kind, id) of a frame reference; the error lists the model's names of that kind."""
    kind, name = parse_frame_ref(ref)
    obj = _KINDS[kind]
    idx = mujoco.mj_name2id(model, obj, name)
    if idx < 0:
        count = model.nbody if kind == "body" else model.nsite
        valid = [mujoco.mj_id2name(model, obj, i) for i in range(count)]
        raise ValueError(f"frame reference {ref!r}: no {kind} {name!r}; valid names: {', '.join(map(str, valid))}")
    return kind, idx


def frame_pose(model: mujoco.MjModel, data: mujoco.MjData, ref: str) -> tuple[FloatArray, FloatArray]:
    """World position (3,) and rotation matrix (3, 3) of a frame in ``data`` (after kinematics)."""
    kind, idx = frame_id(model, ref)
    if kind == "body":
        return data.xpos[idx].copy(), data.xmat[idx].reshape(3, 3).copy()
    return data.site_xpos[idx].copy(), data.site_xmat[idx].reshape(3, 3).copy()


@dataclass(frozen=True)
class RestGeometry:
    """Robot frames at the zero configuration, expressed in the root body's frame.

    Attributes:
        pos_b: Frame reference -> (3,) position in the root frame [m].
        rot_b: Frame reference -> (3, 3) orientation in the root frame.
    """

    pos_b: dict[str, FloatArray]
    rot_b: dict[str, FloatArray]

    def length(self, a: str, b: str) -> float:
        """Distance between two frames at rest [m]."""
        return float(np.linalg.norm(self.pos_b[a] - self.pos_b[b]))


def rest_geometry(model: mujoco.MjModel, refs: list[str], *, root: str = "body:pelvis") -> RestGeometry:
    """Measure ``refs`` at the zero joint configuration (all hinge angles 0)."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            data.qpos[model.jnt_qposadr[j]] = 0.0
    mujoco.mj_kinematics(model, data)
    root_pos, root_rot = frame_pose(model, data, root)
    pos_b: dict[str, FloatArray] = {}
    rot_b: dict[str, FloatArray] = {}
    for ref in dict.fromkeys([root, *refs]):
        p, r = frame_pose(model, data, ref)
        pos_b[ref] = root_rot.T @ (p - root_pos)
        rot_b[ref] = root_rot.T @ r
    return RestGeometry(pos_b=pos_b, rot_b=rot_b)
