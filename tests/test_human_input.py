"""The retargeter's view of a human clip: the flat-foot pitch, from the rest skeleton or from the take.

Bandai-Namco's BVH rest skeleton lays every bone along its parent's x axis, so its rest foot points along
the leg; read as a standing pose, that is a foot pitched 90 degrees, and every foot target came out tilted
by 50 degrees. The same take built on two rest skeletons, one standing and one with the toe along the leg,
must give the same foot pitch and ankle height.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from robostriker.mocap import rotations as rot
from robostriker.mocap.families import recognize
from robostriker.mocap.load import LoadedClip
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton
from robostriker.mocap.normalize import estimate_height, segment_lengths
from robostriker.retarget.ik.human import flat_foot_pitch, human_input_from_clip
from tests.test_ops import NAMES, RIG

#: The rig's toe offset from the ankle with the foot flat: 13 cm forward, 6 cm down [m].
TOE = np.array([0.13, 0.0, -0.06])
PITCH = float(np.arctan2(0.06, 0.13))


def _standing_clip(*, toe_along_leg: bool, frames: int = 40, fps: float = 30.0) -> LoadedClip:
    """The rig standing still with flat feet; with ``toe_along_leg`` its rest toe points down the leg
    and the foot joints turn it forward in every frame, so that the take itself is the same."""
    offsets = np.array([r[2] for r in RIG], dtype=np.float64)
    quat = np.tile(rot.identity(1), (frames, len(NAMES), 1))
    if toe_along_leg:
        along = np.array([0.0, 0.0, -np.linalg.norm(TOE)])
        # The rotation about y that turns the leg-long toe offset into the flat foot's.
        turn = rot.from_euler("y", np.array([PITCH - np.pi / 2]))
        assert np.allclose(rot.rotate(turn, along), TOE)
        for side in ("Left", "Right"):
            offsets[NAMES.index(f"{side}Toe")] = along
            quat[:, NAMES.index(f"{side}Foot")] = turn
    skeleton = Skeleton(
        names=NAMES,
        parents=np.array([-1 if r[1] is None else NAMES.index(r[1]) for r in RIG], dtype=np.int64),
        offsets=offsets,
        is_end_site=np.array([n.endswith("_End") for n in NAMES]),
    )
    local_pos = np.repeat(offsets[None], frames, axis=0)
    # The root sways a little, so that the take is not one frame repeated.
    local_pos[:, 0, 0] += 0.01 * np.sin(np.arange(frames) / fps)
    motion = Motion(skeleton, fps, local_pos, quat, MotionMeta(format="synthetic", normalized=True))
    smap = recognize(skeleton)
    return LoadedClip(
        motion=motion,
        skeleton_map=smap,
        height_m=estimate_height(motion, smap),
        segment_lengths=segment_lengths(motion, smap),
        path=Path("take.bvh"),
    )


def test_a_standing_rest_skeleton_gives_the_foot_pitch() -> None:
    human = human_input_from_clip(_standing_clip(toe_along_leg=False))
    assert human.foot_pitch_source == {"left": "rest", "right": "rest"}
    for s in ("left", "right"):
        assert human.foot_pitch[s] == pytest.approx(PITCH, abs=1e-9)
        assert human.ankle_drop[s] == pytest.approx(0.06, abs=1e-9)


def test_a_rest_foot_along_the_leg_is_measured_on_the_take(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING):
        human = human_input_from_clip(_standing_clip(toe_along_leg=True))
    assert human.foot_pitch_source == {"left": "take", "right": "take"}
    for s in ("left", "right"):
        assert human.foot_pitch[s] == pytest.approx(PITCH, abs=1e-9)
        assert human.ankle_drop[s] == pytest.approx(0.06, abs=1e-9)
    assert "rest skeleton's left foot is not flat-footed (ankle-to-toe line 1.57 rad" in caplog.text
    # Resampled to the solve rate, the take still gives the same pitch.
    human50 = human_input_from_clip(_standing_clip(toe_along_leg=True), fps=50.0)
    assert human50.foot_pitch["left"] == pytest.approx(PITCH, abs=1e-9)


def test_flat_foot_pitch_ignores_toe_stands_and_swing() -> None:
    """Half the frames flat at 0.4 rad, a quarter up on the toes, a quarter in the air: the median
    over the flat frames is the flat pitch, whatever the others do."""
    T, length = 200, 0.15
    pitch = np.full(T, 0.4)
    pitch[100:150] = 1.0  # on the toes: the ankle rises
    toe = np.zeros((T, 3))
    toe[150:, 2] = 0.2  # in the air
    toe[150:, 0] = np.linspace(0.0, 1.0, 50)
    ankle = toe - length * np.stack((np.cos(pitch), np.zeros(T), -np.sin(pitch)), axis=1)
    assert flat_foot_pitch(ankle, toe, fps=50.0) == pytest.approx(0.4, abs=1e-12)
    # A take without flat frames gives no answer rather than a guess.
    assert flat_foot_pitch(ankle[150:], toe[150:], fps=50.0) is None
