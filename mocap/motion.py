"""The in-memory form of a human motion clip: a skeleton plus per-frame local transforms.

Every reader (BVH, MVNX) produces a :class:`Motion`; every later step (normalisation, resampling,
retargeting) consumes one. Local transforms, rather than global ones, are stored because they are what
BVH holds natively and because resampling them (lerp + slerp) keeps bone lengths exact.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Skeleton:
    """A kinematic tree of joints.

    Attributes:
        names: Joint names as found in the source (namespace prefixes kept). End sites are joints too,
            named ``<parent>_End`` unless the file names them.
        parents: (J,) parent index per joint, -1 for the root; every parent precedes its children.
        offsets: (J, 3) rest offset of each joint in its parent's frame [source length unit until the
            motion is normalised, then m].
        is_end_site: (J,) True for end sites (no channels, only an offset).
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: FloatArray
    is_end_site: NDArray[np.bool_]

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.parents.shape != (n,) or self.offsets.shape != (n, 3) or self.is_end_site.shape != (n,):
            raise ValueError(
                f"Skeleton arrays must have {n} rows: got parents {self.parents.shape}, "
                f"offsets {self.offsets.shape}, is_end_site {self.is_end_site.shape}"
            )
        if n and self.parents[0] != -1:
            raise ValueError(f"parents[0] must be -1 (the root), got {self.parents[0]}")
        if np.any(self.parents[1:] >= np.arange(1, n)) or np.any(self.parents[1:] < 0):
            raise ValueError("parents must list every parent before its children, with a single root")

    @property
    def num_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of joint ``name``; the error lists the valid names."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(
                f"name: no joint {name!r} in the skeleton; valid names: {', '.join(self.names)}"
            ) from None

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]


@dataclass(frozen=True)
class MotionMeta:
    """Where a clip came from and what the normaliser decided about it.

    Attributes:
        source: Path of the file the clip was read from, or a description.
        format: ``"bvh"`` or ``"mvnx"`` (or ``"synthetic"``).
        length_unit: Name of the source length unit (``"cm"``, ``"m"``, ``"inch"``, ``"cmu"``, ...).
        unit_scale: Metres per source unit that was applied (1.0 once normalised from metres).
        up_axis: The source up axis (``"y"`` or ``"z"``, ``"-y"`` ...).
        normalized: Whether the clip is already in world Z-up metres.
        family: Name of the recognised skeleton family, if any.
        foot_contacts: (T, 2) left/right stance flags from the source (MVNX footContacts), if present.
        extra: Free-form format-specific facts (e.g. MVNX calibration poses).
    """

    source: str = ""
    format: str = "synthetic"
    length_unit: str = "m"
    unit_scale: float = 1.0
    up_axis: str = "z"
    normalized: bool = False
    family: str | None = None
    foot_contacts: NDArray[np.bool_] | None = None
    extra: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Motion:
    """A clip: skeleton, frame rate and per-frame local joint transforms.

    Attributes:
        skeleton: The joint tree.
        fps: Frame rate [Hz], kept exactly as the file states it.
        local_pos: (T, J, 3) translation of each joint in its parent's frame (the root's is in the world
            frame) [source unit, or m once normalised].
        local_quat: (T, J, 4) wxyz rotation of each joint relative to its parent (the root's is global).
        meta: Provenance and normalisation facts.
    """

    skeleton: Skeleton
    fps: float
    local_pos: FloatArray
    local_quat: FloatArray
    meta: MotionMeta = field(default_factory=MotionMeta)

    def __post_init__(self) -> None:
        j = self.skeleton.num_joints
        if self.local_pos.ndim != 3 or self.local_pos.shape[1:] != (j, 3):
            raise ValueError(f"local_pos: expected shape (T, {j}, 3), got {self.local_pos.shape}")
        if self.local_quat.shape != (*self.local_pos.shape[:2], 4):
            raise ValueError(
                f"local_quat: expected shape {(*self.local_pos.shape[:2], 4)}, got {self.local_quat.shape}"
            )
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps: expected a positive finite frame rate, got {self.fps}")

    @property
    def num_frames(self) -> int:
        return int(self.local_pos.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return (self.num_frames - 1) / self.fps if self.num_frames else 0.0

    def replace(self, **changes: object) -> Motion:
        """A copy with some fields replaced (the dataclass is frozen)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def global_transforms(self) -> tuple[FloatArray, FloatArray]:
        """World positions (T, J, 3) and wxyz orientations (T, J, 4) of every joint."""
        return forward_kinematics(self.skeleton.parents, self.local_pos, self.local_quat)


def forward_kinematics(
    parents: NDArray[np.int64], local_pos: FloatArray, local_quat: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Global joint transforms for all frames at once.

    The loop runs over joints (tens), never over frames: each step is one vectorised quaternion product
    over the whole clip.

    Args:
        parents: (J,) parent indices, parents before children, -1 for the root.
        local_pos: (T, J, 3) local translations.
        local_quat: (T, J, 4) local wxyz rotations.

    Returns:
        (pos_w, quat_w): (T, J, 3) world positions and (T, J, 4) world orientations.
    """
    pos_w = np.empty_like(local_pos, dtype=np.float64)
    quat_w = np.empty_like(local_quat, dtype=np.float64)
    for j, p in enumerate(parents):
        if p < 0:
            pos_w[:, j] = local_pos[:, j]
            quat_w[:, j] = local_quat[:, j]
        else:
            pos_w[:, j] = pos_w[:, p] + rot.rotate(quat_w[:, p], local_pos[:, j])
            quat_w[:, j] = rot.mul(quat_w[:, p], local_quat[:, j])
    return pos_w, quat_w


def local_from_global(
    parents: NDArray[np.int64], pos_w: FloatArray, quat_w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`forward_kinematics`: local transforms from world ones (T, J, ·)."""
    local_pos = np.array(pos_w, dtype=np.float64, copy=True)
    local_quat = np.array(quat_w, dtype=np.float64, copy=True)
    child = np.flatnonzero(parents >= 0)
    par = parents[child]
    inv_parent = rot.conj(quat_w[:, par])
    local_pos[:, child] = rot.rotate(inv_parent, pos_w[:, child] - pos_w[:, par])
    local_quat[:, child] = rot.mul(inv_parent, quat_w[:, child])
    return local_pos, local_quat
