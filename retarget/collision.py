"""Self-collision and floor limits for the IK, as displacement bounds that also push overlaps out.

mink's ``CollisionAvoidanceLimit`` is a velocity damper: it only forbids a pair from approaching
further, so a pair that ends up overlapping (the QP is linear, the motion is not; a warm start can land
inside) stays overlapped for the rest of the clip. Retargeting needs the opposite guarantee, so these
limits ask every pair closer than the margin to move *apart* by the whole overlap in one step.

For a pair at signed distance d with normal Jacobian J_n = d(d)/dq the row is ``-J_n dq <= h`` with
``h = gain * (d - margin)`` while the pair is apart by more than the margin (a damper: each step may
close only a fraction of the gap) and ``h = d - margin`` once it is closer (a push out). The floor is the
same with d the height of a geom's lowest point.

A push can conflict with the joint velocity band (a geom that the band does not let move far enough).
Such a QP has no solution; :attr:`SeparationLimit.relaxed` and :attr:`FloorLimit.relaxed` then turn
every push into "no closer than now" (``h >= 0``), which zero displacement always satisfies.
"""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint
from numpy.typing import NDArray
from robostriker.retarget.robot_geometry import PointJacobians

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class SeparationLimit(mink.Limit):
    """Keep geom pairs at least ``margin`` apart, pushing overlapping pairs out.

    Each evaluation first discards the pairs whose bounding spheres are farther apart than the detection
    distance (one vectorised test), then asks MuJoCo for the exact distance of the rest.

    Args:
        model: The MuJoCo model.
        pairs: (geom id, geom id) pairs to watch (no planes: the floor is :class:`FloorLimit`'s).
        margin: Distance to keep [m].
        detection: Pairs farther apart than this are left out of the QP [m].
        gain: Fraction of the gap beyond the margin that one step may close, in (0, 1].
        jacobians: Point Jacobians of the model (shared with the other limits; built if not given).

    Attributes:
        relaxed: Ask overlapping pairs only not to get closer (see the module docstring).
        deepest: Smallest ``distance - margin`` over the pairs seen at the last evaluation [m] (inf if
            none was within the detection distance).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        pairs: Sequence[tuple[int, int]],
        *,
        margin: float = 0.002,
        detection: float = 0.05,
        gain: float = 0.5,
        jacobians: PointJacobians | None = None,
    ):
        if not 0 < gain <= 1:
            raise ValueError(f"gain: expected a value in (0, 1], got {gain}")
        if not detection > margin:
            raise ValueError(f"detection: expected more than margin={margin} m, got {detection}")
        arr = np.asarray(sorted({(min(a, b), max(a, b)) for a, b in pairs}), dtype=np.int64).reshape(-1, 2)
        planes = [int(g) for g in arr.ravel() if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
        if planes:
            raise ValueError(f"pairs: geoms {sorted(set(planes))} are planes; keep geoms above a plane with FloorLimit")
        self.model = model
        self.margin = float(margin)
        self.detection = float(detection)
        self.gain = float(gain)
        self.jacobians = jacobians if jacobians is not None else PointJacobians(model)
        self._pairs = arr
        self._bodies = model.geom_bodyid[arr]  # (N, 2)
        self._reach2 = (model.geom_rbound[arr[:, 0]] + model.geom_rbound[arr[:, 1]] + detection) ** 2
        self._fromto = np.zeros(6)
        self.relaxed = False
        self.deepest = np.inf

    @property
    def num_pairs(self) -> int:
        return len(self._pairs)

    @property
    def pairs(self) -> IntArray:
        """(N, 2) geom id pairs, each sorted."""
        return self._pairs

    def candidates(self, data: mujoco.MjData) -> IntArray:
        """Indices of the pairs whose bounding spheres come within the detection distance."""
        xpos = data.geom_xpos
        diff = xpos[self._pairs[:, 0]] - xpos[self._pairs[:, 1]]
        return np.flatnonzero(np.einsum("ij,ij->i", diff, diff) <= self._reach2)

    def distances(self, data: mujoco.MjData) -> tuple[IntArray, FloatArray, FloatArray]:
        """Pairs within the detection distance: (pair indices (K,), signed distances (K,) [m], (K, 6) from-to
        points on geom 1 and geom 2 [m])."""
        model, fromto = self.model, self._fromto
        idx: list[int] = []
        dist: list[float] = []
        pts: list[FloatArray] = []
        for k in self.candidates(data):
            g1, g2 = self._pairs[k]
            d = mujoco.mj_geomDistance(model, data, int(g1), int(g2), self.detection, fromto)
            if d < self.detection:
                idx.append(int(k))
                dist.append(d)
                pts.append(fromto.copy())
        if not idx:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 6))
        return np.asarray(idx, dtype=np.int64), np.asarray(dist), np.asarray(pts)

    def distance_jacobians(self, data: mujoco.MjData, idx: IntArray, dist: FloatArray, fromto: FloatArray) -> FloatArray:
        """(K, nv) derivatives of the signed distances of pairs ``idx`` (from :meth:`distances`) [m per unit of qvel]."""
        p1, p2 = fromto[:, :3], fromto[:, 3:]
        normal = p2 - p1
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        # Touching geoms give no direction from their witness points; their centres give one.
        flat = length[:, 0] < 1e-9
        if np.any(flat):
            g = self._pairs[idx[flat]]
            normal[flat] = data.geom_xpos[g[:, 1]] - data.geom_xpos[g[:, 0]]
            length[flat] = np.maximum(np.linalg.norm(normal[flat], axis=1, keepdims=True), 1e-12)
        # MuJoCo's witness points run from geom 1 to geom 2 while the geoms are apart and the other way
        # round when they overlap; the sign makes ``normal`` the direction that separates them.
        normal *= np.where(dist < 0, -1.0, 1.0)[:, None] / length
        bodies = self._bodies[idx]
        jac = self.jacobians.translation(data, bodies.T.ravel(), np.concatenate((p1, p2)))
        k = len(idx)
        return np.einsum("ki,kiv->kv", normal, jac[k:] - jac[:k])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt  # A displacement bound: independent of the step's notional duration.
        data = configuration.data
        idx, dist, fromto = self.distances(data)
        if idx.size == 0:
            self.deepest = np.inf
            return Constraint()
        gap = dist - self.margin
        self.deepest = float(gap.min())
        h = np.where(gap > 0, self.gain * gap, gap)
        if self.relaxed:
            h = np.maximum(h, 0.0)
        return Constraint(G=-self.distance_jacobians(data, idx, dist, fromto), h=h)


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
        jacobians: Point Jacobians of the model (shared with the other limits; built if not given).

    Attributes:
        relaxed: Ask points below the floor only not to sink further (see the module docstring).
        deepest: Lowest ``height - margin`` of the watched points at the last evaluation [m].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        geoms: Sequence[int],
        *,
        margin: float = 0.0,
        detection: float = 0.1,
        jacobians: PointJacobians | None = None,
    ):
        self.model = model
        self.margin = float(margin)
        self.detection = float(detection)
        self.jacobians = jacobians if jacobians is not None else PointJacobians(model)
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
                raise ValueError(
                    f"geoms: geom {g} has type {gtype}; the floor limit handles spheres, capsules, cylinders"
                    " and boxes"
                )
            for p in pts:
                geom_ids.append(int(g))
                local.append(np.asarray(p, dtype=np.float64))
                radius.append(float(r))
        self._geom = np.asarray(geom_ids, dtype=np.int64)
        self._body = np.asarray(model.geom_bodyid[self._geom], dtype=np.int64)
        self._local = np.asarray(local).reshape(-1, 3)
        self._radius = np.asarray(radius)
        self.relaxed = False
        self.deepest = np.inf

    def points_w(self, data: mujoco.MjData) -> FloatArray:
        """(P, 3) world positions of the watched points."""
        mats = data.geom_xmat[self._geom].reshape(-1, 3, 3)
        return data.geom_xpos[self._geom] + np.einsum("pij,pj->pi", mats, self._local)

    def lowest(self, data: mujoco.MjData) -> float:
        """Height of the lowest watched surface point [m]."""
        return float(np.min(self.points_w(data)[:, 2] - self._radius))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        data = configuration.data
        pts = self.points_w(data)
        height = pts[:, 2] - self._radius - self.margin
        self.deepest = float(height.min())
        near = np.flatnonzero(height < self.detection)
        if near.size == 0:
            return Constraint()
        h = height[near]
        if self.relaxed:
            h = np.maximum(h, 0.0)
        return Constraint(G=-self.jacobians.height(data, self._body[near], pts[near]), h=h)
