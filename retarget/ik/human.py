"""What the retargeter needs to know about the human clip, gathered in one place.

Built from a loaded, normalised mocap clip (metres, world Z-up). The rest-skeleton facts (segment
lengths, foot pitch, ankle height over the toe joint) come from the skeleton's offsets, never from a
frame, so that trimming a clip cannot change them.

One exception: a rest skeleton that does not stand flat-footed. Bandai-Namco's BVH files, for one, lay
every bone along its parent's x axis, so the rest foot points along the leg and its "rest pitch" is 90
degrees. Taken at face value, that tilts every foot target by 50 degrees: the soles flap up in swing and
snap flat at each touchdown. Where the rest pitch is outside :data:`PLAUSIBLE_REST_PITCH`, the pitch is
measured on the take's own flat-foot frames instead (:func:`flat_foot_pitch`), with a warning; such a
clip's foot pitch then depends on which frames it holds.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap.load import LoadedClip
from robostriker.mocap.normalize import rest_positions
from robostriker.mocap.ops import resample
from robostriker.retarget.ik.targets import SIDES, rest_foot_pitch

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)

PLAUSIBLE_REST_PITCH: tuple[float, float] = (-0.35, 1.0)
"""Rest pitches of the ankle-to-toe line that a flat-footed standing rest pose gives [rad]. Human feet
measure 0.2-0.55 in the development clips' skeletons; 90 degrees means the rest foot points along the leg."""
FLAT_FOOT_HEIGHT = 0.02
"""A frame is flat-footed where the ankle and the toe are both within this of their lowest heights [m]..."""
FLAT_FOOT_SPEED = 0.3
"""...and the toe moves slower than this horizontally [m/s]."""
MIN_FLAT_FRAMES = 3


@dataclass(frozen=True)
class HumanInput:
    """A normalised human clip seen through the canonical skeleton.

    Attributes:
        fps: Frame rate [Hz].
        pos_w: Canonical joint -> (T, 3) world positions [m] (end points such as ``left_hand_end`` too,
            where the skeleton has them).
        lengths: Segment lengths of the rest skeleton [m] (``left_thigh`` is hip to knee, ...).
        foot_pitch: Side -> pitch of the ankle-to-toe line below the sole plane with the foot flat [rad]:
            from the rest skeleton, or from the take where the rest pose is not flat-footed.
        foot_pitch_source: Side -> ``"rest"`` or ``"take"``, where ``foot_pitch`` came from.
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
    foot_pitch_source: dict[str, str] | None = None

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


def flat_foot_pitch(ankle: FloatArray, toe: FloatArray, *, fps: float) -> float | None:
    """Median pitch of the ankle-to-toe line below the horizontal over a take's flat-foot frames [rad].

    Flat-footed frames are those where the ankle and the toe are both near their lowest heights of the
    take (:data:`FLAT_FOOT_HEIGHT`) and the toe barely moves (:data:`FLAT_FOOT_SPEED`): the foot stands
    with heel and toe down, neither rolling onto its toes nor striking with the heel. ``None`` where fewer
    than :data:`MIN_FLAT_FRAMES` frames qualify.

    Args:
        ankle: (T, 3) ankle positions [m], Z-up.
        toe: (T, 3) toe joint positions [m].
        fps: Frame rate [Hz].
    """
    if len(ankle) < 2:
        return None
    d = toe - ankle
    pitch = np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=1))
    speed = np.linalg.norm(np.gradient(toe[:, :2], 1.0 / fps, axis=0), axis=1)
    flat = (
        (toe[:, 2] - np.percentile(toe[:, 2], 2) < FLAT_FOOT_HEIGHT)
        & (ankle[:, 2] - np.percentile(ankle[:, 2], 2) < FLAT_FOOT_HEIGHT)
        & (speed < FLAT_FOOT_SPEED)
    )
    if np.count_nonzero(flat) < MIN_FLAT_FRAMES:
        return None
    return float(np.median(pitch[flat]))


def human_input_from_clip(
    clip: LoadedClip, *, fps: float | None = None, resample_method: Literal["cubic", "linear"] = "cubic"
) -> HumanInput:
    """The retargeter's view of a clip loaded with :func:`robostriker.mocap.load.load_motion`.

    Args:
        clip: The loaded, normalised clip.
        fps: Rate to solve at [Hz] (default: the clip's). The human motion is resampled here, its joint
            rotations and offsets interpolated, so that the IK solves every output frame itself:
            interpolating solved robot frames instead would let a sole or a hand cut through what the IK
            kept apart.
        resample_method: Interpolation of that resampling (:func:`robostriker.mocap.ops.resample`).

    Raises:
        ValueError: The clip is not normalised (metres, Z-up).
    """
    motion = clip.motion
    if not motion.meta.normalized:
        raise ValueError(f"clip: {clip.path} must be loaded with normalize=True (metres, world Z-up)")
    if fps is not None and fps != motion.fps:
        motion = resample(motion, fps, method=resample_method)
    joints = dict(clip.skeleton_map.joints)
    pos_w, _ = motion.global_transforms()
    # Rest offsets are in metres once normalised; only lengths and angles are read from the rest pose,
    # so the direction the rest pose faces does not matter.
    rest = rest_positions(motion.skeleton)
    pitch: dict[str, float] = {}
    drop: dict[str, float] = {}
    source: dict[str, str] = {}
    for s in SIDES:
        hip, ankle, toe = (rest[joints[f"{s}_{k}"]] for k in ("thigh", "foot", "toe"))
        pitch[s] = rest_foot_pitch(hip, ankle, toe)
        source[s] = "rest"
        lo, hi = PLAUSIBLE_REST_PITCH
        if not lo <= pitch[s] <= hi:
            measured = flat_foot_pitch(
                pos_w[:, joints[f"{s}_foot"]], pos_w[:, joints[f"{s}_toe"]], fps=float(motion.fps)
            )
            if measured is not None:
                log.warning(
                    "%s: the rest skeleton's %s foot is not flat-footed (ankle-to-toe line %.2f rad below "
                    "the leg's normal plane, expected %.2f to %.2f); using its pitch over the take's "
                    "flat-foot frames, %.2f rad",
                    clip.path,
                    s,
                    pitch[s],
                    lo,
                    hi,
                    measured,
                )
                pitch[s] = measured
                source[s] = "take"
            else:
                log.warning(
                    "%s: the rest skeleton's %s foot is not flat-footed (%.2f rad) and the take has no "
                    "flat-foot frames to measure it on; the foot targets may be tilted",
                    clip.path,
                    s,
                    pitch[s],
                )
        # The ankle's height over the toe joint with the foot flat: the foot's length along the leg at
        # its flat pitch (for a standing rest pose, the toe offset's component along the leg).
        drop[s] = float(max(0.0, np.linalg.norm(toe - ankle) * np.sin(pitch[s])))
    return HumanInput(
        fps=float(motion.fps),
        pos_w={name: pos_w[:, idx] for name, idx in joints.items()},
        lengths=dict(clip.segment_lengths),
        foot_pitch=pitch,
        ankle_drop=drop,
        foot_contacts=motion.meta.foot_contacts,
        height=float(clip.height_m),
        foot_pitch_source=source,
    )
