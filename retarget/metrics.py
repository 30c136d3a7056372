"""Quality metrics of a robot clip, computed with the robot model (see the README's table).

All distances are in metres, speeds in m/s, angles in rad. Penetration is measured on the collision
geometry: the floor as the lowest point of any collision geom below z = 0, self-penetration as MuJoCo
contacts between robot geoms that the model lets collide (parent-child and adjacent pairs are excluded by
the model itself).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# Plain ints: comparing a numpy array with a MuJoCo enum goes through Python for every element.
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_ELLIPSOID = int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)

#: A self-contact deeper than this counts as an affected frame [m].
SELF_PENETRATION_TOL = 0.001


def geom_lowest_z(
    model: mujoco.MjModel, xpos: FloatArray, xmat: FloatArray, geoms: NDArray[np.int64]
) -> FloatArray:
    """Lowest world z of collision geoms (spheres, capsules, cylinders, boxes, ellipsoids), per frame.

    Vectorised over frames and geoms: the extent of each primitive along world z follows from its
    frame's third row (the z components of its local axes).

    Args:
        model: The model the geoms belong to.
        xpos: (..., G, 3) world positions of the geoms listed in ``geoms``.
        xmat: (..., G, 9) their world orientations (row-major, as ``geom_xmat``).
        geoms: (G,) geom ids.

    Returns:
        (...) the lowest point of any of the geoms [m].
    """
    gtype = model.geom_type[geoms]
    size = model.geom_size[geoms]
    rz = xmat[..., 6:9]
    half = np.where(
        gtype == _SPHERE,
        size[:, 0],
        np.where(
            gtype == _CAPSULE,
            np.abs(rz[..., 2]) * size[:, 1] + size[:, 0],
            np.where(
                gtype == _CYLINDER,
                np.abs(rz[..., 2]) * size[:, 1] + size[:, 0] * np.hypot(rz[..., 0], rz[..., 1]),
                np.where(
                    (gtype == _BOX) | (gtype == _ELLIPSOID),
                    np.sum(np.abs(rz) * size, axis=-1),
                    model.geom_rbound[geoms],
                ),
            ),
        ),
    )
    return np.min(xpos[..., 2] - half, axis=-1)


def _geom_lowest_z(model: mujoco.MjModel, data: mujoco.MjData, geoms: NDArray[np.int64]) -> float:
    """:func:`geom_lowest_z` of one configuration in ``data`` (after kinematics)."""
    return float(geom_lowest_z(model, data.geom_xpos[geoms], data.geom_xmat[geoms], geoms))


def lowest_over_clip(model: mujoco.MjModel, qpos: FloatArray, geoms: NDArray[np.int64]) -> FloatArray:
    """(T,) lowest point of the given geoms for each configuration [m]."""
    data = mujoco.MjData(model)
    xpos = np.empty((len(qpos), len(geoms), 3))
    xmat = np.empty((len(qpos), len(geoms), 9))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        xpos[t] = data.geom_xpos[geoms]
        xmat[t] = data.geom_xmat[geoms]
    return geom_lowest_z(model, xpos, xmat, geoms)


def clip_metrics(
    model: mujoco.MjModel,
    qpos: FloatArray,
    *,
    fps: float,
    contacts: NDArray[np.bool_],
    sole_sites: Sequence[str],
    velocity_limits: Mapping[str, float],
    floor_geom: str = "floor",
) -> dict[str, float | int | str]:
    """Physical-quality metrics of a (T, nq) trajectory at ``fps``.

    Args:
        model: Robot-on-floor model.
        qpos: Configurations per frame.
        fps: Frame rate [Hz].
        contacts: (T, 2) stance flags (left, right).
        sole_sites: Names of the left and right sole sites.
        velocity_limits: Joint name -> limit [rad/s].
        floor_geom: Name of the floor geom.
    """
    data = mujoco.MjData(model)
    T = len(qpos)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, floor_geom)
    collide = np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    robot_geoms = collide[collide != floor]
    site_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in sole_sites]
    xpos = np.empty((T, len(robot_geoms), 3))
    xmat = np.empty((T, len(robot_geoms), 9))
    self_depth = np.zeros(T)
    sole = np.empty((T, 2, 3))
    for t in range(T):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        xpos[t] = data.geom_xpos[robot_geoms]
        xmat[t] = data.geom_xmat[robot_geoms]
        sole[t] = data.site_xpos[site_ids]
        mujoco.mj_collision(model, data)
        if data.ncon:
            # The contact arrays are read whole: one Python object per contact costs more than the rest.
            geom = data.contact.geom[: data.ncon]
            dist = data.contact.dist[: data.ncon]
            self_contact = (geom[:, 0] != floor) & (geom[:, 1] != floor) & (dist < 0)
            if self_contact.any():
                self_depth[t] = float(-dist[self_contact].min())
    lowest = geom_lowest_z(model, xpos, xmat, robot_geoms)

    out: dict[str, float | int | str] = {"frames": T, "fps": float(fps)}
    out["ground_penetration_m"] = float(max(0.0, -lowest.min()))
    stance_h = np.concatenate([sole[contacts[:, k], k, 2] for k in range(2)])
    out["stance_sole_height_median_m"] = float(np.median(stance_h)) if stance_h.size else 0.0
    out["stance_sole_height_max_m"] = float(np.max(np.abs(stance_h))) if stance_h.size else 0.0
    # Skating: horizontal sole speed at frames whose neighbours are in the same stance phase.
    speeds = []
    for k in range(2):
        c = contacts[:, k]
        inner = np.flatnonzero(c[1:-1] & c[:-2] & c[2:]) + 1
        if inner.size:
            v = (sole[inner + 1, k, :2] - sole[inner - 1, k, :2]) * (fps / 2)
            speeds.append(np.linalg.norm(v, axis=1))
    sp = np.concatenate(speeds) if speeds else np.zeros(0)
    out["stance_skating_mean_mps"] = float(sp.mean()) if sp.size else 0.0
    out["stance_skating_p95_mps"] = float(np.percentile(sp, 95)) if sp.size else 0.0

    # Joint ranges and speeds of the hinge joints.
    names, lo, hi, vmax, adr = [], [], [], [], []
    for j in range(model.njnt):
        if int(model.jnt_type[j]) != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        name = str(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
        names.append(name)
        lo.append(model.jnt_range[j, 0])
        hi.append(model.jnt_range[j, 1])
        vmax.append(velocity_limits.get(name, np.inf))
        adr.append(model.jnt_qposadr[j])
    q = qpos[:, adr]
    viol = np.maximum(np.maximum(q - np.asarray(hi), np.asarray(lo) - q), 0.0)
    out["joint_limit_violation_rad"] = float(viol.max()) if viol.size else 0.0
    out["joint_limit_violation_frames"] = int(np.count_nonzero(viol.max(axis=1) > 1e-6)) if viol.size else 0
    # A single frame has no velocity; report zeros rather than leave the keys out.
    qd = np.abs(np.gradient(q, 1.0 / fps, axis=0)) if T > 1 else np.zeros_like(q)
    ratio = qd / np.asarray(vmax)
    j = int(np.unravel_index(np.argmax(ratio), ratio.shape)[1])
    out["peak_joint_velocity_ratio"] = float(ratio.max())
    out["peak_joint_velocity_joint"] = names[j]
    out["peak_joint_velocity_radps"] = float(qd.max())
    out["self_penetration_max_m"] = float(self_depth.max())
    out["self_penetration_frames_frac"] = float(np.mean(self_depth > SELF_PENETRATION_TOL))
    return out


def target_errors(errors: Mapping[str, FloatArray]) -> dict[str, float]:
    """Median and p95 of per-frame target distances [m], e.g. ``{"fist": (T, 2) errors}``."""
    out: dict[str, float] = {}
    for name, e in errors.items():
        e = np.asarray(e).ravel()
        out[f"{name}_error_median_m"] = float(np.median(e))
        out[f"{name}_error_p95_m"] = float(np.percentile(e, 95))
    return out
