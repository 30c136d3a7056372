"""Collision avoidance as a displacement limit that also pushes apart geoms that already overlap.

mink's ``CollisionAvoidanceLimit`` is a velocity damper: it only forbids a pair from approaching
further, so a pair that ends up overlapping (the QP is linear, the motion is not) stays overlapped for the
rest of the clip. Retargeting needs the opposite guarantee, so this limit asks every pair closer than the
margin to move *apart* by a fraction of the overlap, capped per step so the QP stays feasible.

For a pair at distance d with contact normal Jacobian J_n (d(d)/dq), the row is
``-J_n dq <= gain * (d - margin)``, with the right-hand side never below ``-max_push``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np
from mink.limits.collision_avoidance_limit import compute_contact_normal_jacobian
from mink.limits.limit import Constraint
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class SeparationLimit(mink.Limit):
    """Keep geom pairs at least ``margin`` apart, pushing overlapping pairs out.

    Args:
        model: The MuJoCo model.
        pairs: (geom id, geom id) pairs to watch.
        margin: Distance to keep [m].
        detection: Pairs farther apart than this are left out of the QP [m].
        gain: Fraction of the gap (or overlap) that one step may close (or must open), in (0, 1].
        max_push: Largest separation one step is asked for [m].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pairs: Sequence[tuple[int, int]],
        *,
        margin: float = 0.002,
        detection: float = 0.1,
        gain: float = 0.5,
        max_push: float = 0.01,
    ):
        if not 0 < gain <= 1:
            raise ValueError(f"gain: expected a value in (0, 1], got {gain}")
        if detection <= margin:
            raise ValueError(f"detection: expected more than margin={margin} m, got {detection}")
        self.model = model
        arr = np.asarray(sorted({(min(a, b), max(a, b)) for a, b in pairs}), dtype=np.int64).reshape(-1, 2)
        is_plane = model.geom_type[arr[:, 0]] == mujoco.mjtGeom.mjGEOM_PLANE
        self._pairs = arr
        self._plane = is_plane | (model.geom_type[arr[:, 1]] == mujoco.mjtGeom.mjGEOM_PLANE)
        self._rsum = model.geom_rbound[arr[:, 0]] + model.geom_rbound[arr[:, 1]]
        self.margin = margin
        self.detection = detection
        self.gain = gain
        self.max_push = max_push
        self._fromto = np.zeros(6)
        self._normal = np.zeros(3)
        self._jac1 = np.zeros((3, model.nv))
        self._jac2 = np.zeros((3, model.nv))

    @property
    def num_pairs(self) -> int:
        return len(self._pairs)

    def _candidates(self, data: mujoco.MjData) -> NDArray[np.int64]:
        """Pairs whose bounding spheres come within the detection distance (planes always pass)."""
        p = self._pairs
        diff = data.geom_xpos[p[:, 0]] - data.geom_xpos[p[:, 1]]
        near = np.einsum("ij,ij->i", diff, diff) <= (self._rsum + self.detection) ** 2
        return np.flatnonzero(near | self._plane)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt  # A displacement bound: independent of the step's notional duration.
        model, data = self.model, configuration.data
        rows: list[FloatArray] = []
        bounds: list[float] = []
        for k in self._candidates(data):
            g1, g2 = int(self._pairs[k, 0]), int(self._pairs[k, 1])
            dist = mujoco.mj_geomDistance(model, data, g1, g2, self.detection, self._fromto)
            if dist >= self.detection:
                continue
            jn = compute_contact_normal_jacobian(model, data, g1, g2, self._fromto, self._normal, self._jac1, self._jac2)
            # mink's normal points from geom 1 to geom 2 when they are apart and flips when they overlap;
            # the sign turns the row into d(distance)/dq in both cases.
            sign = 1.0 if dist >= 0 else -1.0
            rows.append(-sign * jn)
            bounds.append(max(self.gain * (dist - self.margin), -self.max_push))
        if not rows:
            return Constraint()
        return Constraint(G=np.vstack(rows), h=np.asarray(bounds))


class FloorLimit(mink.Limit):
    """Keep the lowest points of collision geoms on or above the floor plane z = 0.

    Each geom is reduced to the points where it can first touch a horizontal floor: a sphere's centre, a
    capsule's two end centres (both with the radius), a box's eight corners. Height is linear in a
    point's position, so the row ``-J_z dq <= z - r - margin`` lets a sole reach the floor in one step
    (unlike a damper, which only closes a fraction of the gap per step), and no point may go below it.

    Args:
        model: The MuJoCo model.
        geoms: Collision geom ids to keep above the floor.
        margin: Height kept above the floor [m] (0: touching is allowed).
        detection: Points higher than this above the floor are left out of the QP [m].
    """

    def __init__(self, model: mujoco.MjModel, geoms: Sequence[int], *, margin: float = 0.0, detection: float = 0.1):
        self.model = model
        self.margin = margin
        self.detection = detection
        geom_ids: list[int] = []
        local: list[FloatArray] = []
        radius: list[float] = []
        for g in geoms:
            gtype = int(model.geom_type[g])
            size = model.geom_size[g]
            if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
                pts, r = [np.zeros(3)], size[0]
            elif gtype in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
                pts, r = [np.array([0.0, 0.0, size[1]]), np.array([0.0, 0.0, -size[1]])], size[0]
            elif gtype == mujoco.mjtGeom.mjGEOM_BOX:
                pts = [np.array([sx, sy, sz]) * size for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
                r = 0.0
            else:
                raise ValueError(f"geoms: geom {g} has a type the floor limit does not handle ({gtype})")
            for p in pts:
                geom_ids.append(int(g))
                local.append(np.asarray(p, dtype=np.float64))
                radius.append(float(r))
        self._geom = np.asarray(geom_ids, dtype=np.int64)
        self._body = model.geom_bodyid[self._geom]
        self._local = np.asarray(local).reshape(-1, 3)
        self._radius = np.asarray(radius)
        self._jacp = np.zeros((3, model.nv))

    def points_w(self, data: mujoco.MjData) -> FloatArray:
        """(P, 3) world positions of the watched points."""
        mats = data.geom_xmat[self._geom].reshape(-1, 3, 3)
        return data.geom_xpos[self._geom] + np.einsum("pij,pj->pi", mats, self._local)

    def lowest(self, data: mujoco.MjData) -> float:
        """Height of the lowest watched surface point [m]."""
        return float(np.min(self.points_w(data)[:, 2] - self._radius))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        model, data = self.model, configuration.data
        pts = self.points_w(data)
        height = pts[:, 2] - self._radius - self.margin
        near = np.flatnonzero(height < self.detection)
        if near.size == 0:
            return Constraint()
        G = np.empty((near.size, model.nv))
        for row, k in enumerate(near):
            mujoco.mj_jac(model, data, self._jacp, None, pts[k], int(self._body[k]))
            G[row] = -self._jacp[2]
        return Constraint(G=G, h=height[near].copy())
