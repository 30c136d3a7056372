"""What the retargeter needs to know about the human clip, gathered in one place.

Built from a loaded, normalised mocap clip (metres, world Z-up). The rest-skeleton facts (segment
lengths, foot pitch, ankle height over the toe joint) come from the skeleton's offsets, never from a
frame, so that trimming a clip cannot change them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.mocap.motion import Motion, forward_kinematics
from robostriker.retarget.targets import SIDES, rest_foot_pitch

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HumanInput:
    """A normalised human clip seen through the canonical skeleton.

    Attributes:
        fps: Frame rate [Hz].
        pos_w: Canonical joint -> (T, 3) world positions [m].
        lengths: Segment lengths of the rest skeleton [m] (``left_thigh`` is hip to knee, ...).
        foot_pitch: Side -> rest pitch of the ankle-to-toe line below the sole plane [rad].
        ankle_drop: Side -> height of the ankle above the toe joint with the foot flat [m].
        foot_contacts: (T, 2) stance flags from the source file, if it has them.
        height: Estimated standing height of the performer [m].
    """

    fps: float
    pos_w: dict[str, FloatArray]
    lengths: dict[str, float]
    foot_pitch: dict[str, float]
    ankle_drop: dict[str, float]
    foot_contacts: NDArray[np.bool_] | None
    height: float

    @property
    def num_frames(self) -> int:
        return int(self.pos_w["pelvis"].shape[0])

    def low_points_z(self) -> FloatArray:
        """(T, 2) height of each foot's lowest point: the toe joint, or the heel under the ankle."""
        cols = []
        for s in SIDES:
            toe = self.pos_w[f"{s}_toe"][:, 2]
            heel = self.pos_w[f"{s}_foot"][:, 2] - self.ankle_drop[s]
            cols.append(np.minimum(toe, heel))
        return np.stack(cols, axis=1)


def rest_positions(motion: Motion) -> FloatArray:
    """(J, 3) joint positions of the rest skeleton (identity rotations, offsets only) [m]."""
    sk = motion.skeleton
    local_pos = sk.offsets[None].astype(np.float64)
    local_quat = rot.identity(1, sk.num_joints)
    pos, _ = forward_kinematics(sk.parents, local_pos, local_quat)
    return pos[0]


def chain_length(motion: Motion, a: int, b: int) -> float:
    """Length of the rest-skeleton path from joint ``a`` down to its descendant ``b`` [m]."""
    sk = motion.skeleton
    total = 0.0
    j = b
    while j != a:
        if j < 0:
            raise ValueError(f"joint {sk.names[b]!r} does not descend from {sk.names[a]!r}")
        total += float(np.linalg.norm(sk.offsets[j]))
        j = int(sk.parents[j])
    return total


def build_human_input(
    motion: Motion,
    canonical: dict[str, int],
    *,
    height: float,
) -> HumanInput:
    """Gather the retargeter's view of a normalised clip.

    Args:
        motion: A normalised motion (metres, Z-up).
        canonical: Canonical joint name -> joint index in ``motion.skeleton`` (end points included where
            the skeleton has them, e.g. ``left_hand_end``).
        height: Estimated standing height [m].
    """
    pos_w, _ = motion.global_transforms()
    out = {name: pos_w[:, idx] for name, idx in canonical.items()}
    rest = rest_positions(motion)
    lengths: dict[str, float] = {}
    pitch: dict[str, float] = {}
    drop: dict[str, float] = {}
    for s in SIDES:
        c = {
            k: canonical[f"{s}_{k}"] for k in ("thigh", "shin", "foot", "toe", "upper_arm", "forearm", "hand")
        }
        lengths[f"{s}_thigh"] = chain_length(motion, c["thigh"], c["shin"])
        lengths[f"{s}_shin"] = chain_length(motion, c["shin"], c["foot"])
        lengths[f"{s}_upper_arm"] = chain_length(motion, c["upper_arm"], c["forearm"])
        lengths[f"{s}_forearm"] = chain_length(motion, c["forearm"], c["hand"])
        hip, ankle, toe = rest[c["thigh"]], rest[c["foot"]], rest[c["toe"]]
        pitch[s] = rest_foot_pitch(hip, ankle, toe)
        leg_down = (ankle - hip) / max(np.linalg.norm(ankle - hip), 1e-9)
        drop[s] = float(max(0.0, np.dot(toe - ankle, leg_down)))
    return HumanInput(
        fps=float(motion.fps),
        pos_w=out,
        lengths=lengths,
        foot_pitch=pitch,
        ankle_drop=drop,
        foot_contacts=motion.meta.foot_contacts,
        height=float(height),
    )
