"""Robot clips made from the robot's own poses, with no mocap behind them.

A latent skill space can only propose what its library holds. The mocap takes hold strikes, steps and
turns, but none of them stands still for long, and no tracker learns to stand where its reference
ends: a Stage II prior driven from a quiet stance has no skill to fall back on. A clip of the default
standing pose, held, gives the library that skill (PULSE's AMASS has its idle takes for the same
reason). :func:`standing_clip` writes it with every derived array a retargeted clip has, so it is
released, exported and tracked like any other clip.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robostriker.retarget.clip import RobotClip
from robostriker.retarget.provenance import command_line, toolkit_version
from robostriker.retarget.robot import g1_constants, g1_model, kinematics
from robostriker.retarget.robot.registry import model_hash


def standing_clip(*, seconds: float = 10.0, fps: float = 50.0) -> RobotClip:
    """The G1's default standing pose held still, both soles on the floor (both feet in stance).

    Args:
        seconds: Duration [s].
        fps: Frame rate [Hz].

    Raises:
        ValueError: A duration or rate that is not positive, or a clip under two frames.
    """
    if not seconds > 0:
        raise ValueError(f"seconds: expected a positive duration [s], got {seconds}")
    if not fps > 0:
        raise ValueError(f"fps: expected a positive rate [Hz], got {fps}")
    frames = round(seconds * fps) + 1
    if frames < 2:
        raise ValueError(
            f"seconds, fps: expected at least two frames, got {frames} at {fps} Hz for {seconds} s"
        )
    qpos = np.tile(g1_model.default_qpos(), (frames, 1))
    provenance: dict[str, Any] = {
        "source": {"format": "pose", "pose": "default standing pose", "frames": frames, "fps": fps},
        "robot": {"name": g1_constants.NAME, "model_hash": model_hash(g1_constants.NAME)},
        "toolkit": {"name": "robostriker", "version": toolkit_version()},
        "command": command_line(),
        "mirror_of": None,
    }
    return kinematics.clip_from_qpos(
        g1_model.load_model(scene=True),
        qpos,
        fps=fps,
        contacts=np.ones((frames, 2), dtype=bool),
        provenance=provenance,
    )
