"""A bout on video: both robots, the ring, and a marker where a strike lands (``robostriker bout``).

The red robot is tinted red, the blue one blue. The camera looks at the middle of the two robots from
the side of the line between them (from the first frame), so both stay in the picture. The ring is a
circle of thin capsules on the floor; a landed strike (a fist's contact force on the opponent above
:data:`~robostriker.strategy.metrics.HIT_FORCE`) shows as a red sphere at that fist for a third of a
second.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path

import mujoco
import numpy as np

from robostriker.retarget.report.render import add_capsule, add_sphere, render_frames
from robostriker.strategy.arena.scene import PREFIXES, arena_model, robot_slices
from robostriker.strategy.bouts.record import BoutRecord
from robostriker.strategy.metrics import HIT_FORCE

RING_SEGMENTS = 48
HIT_SHOW_S = 0.33


def render_bout(
    record: BoutRecord,
    out_path: str | os.PathLike[str],
    *,
    fps: float,
    ring_radius: float,
    width: int = 640,
    height: int = 480,
) -> Path:
    """Render one recorded bout (:func:`~robostriker.strategy.bouts.evaluate.play_bouts`,
    :func:`~robostriker.strategy.bouts.tournament.play_match`) to an MP4."""
    if not record.qpos:
        raise ValueError("record: expected a bout of at least one step, got none")
    model = arena_model()
    robots = [robot_slices(model, p) for p in PREFIXES]
    # Tint each robot's geoms with its corner's colour, so the two can be told apart.
    for r, tint in zip(robots, ((1.0, 0.45, 0.4), (0.45, 0.6, 1.0)), strict=True):
        mine = np.isin(model.geom_bodyid, r.bodies)
        model.geom_rgba[mine, :3] *= tint
        model.geom_matid[mine] = -1
    both = np.asarray(record.qpos)  # (T, 2, 36)
    qpos = np.tile(model.qpos0, (len(both), 1))
    for k, r in enumerate(robots):
        qpos[:, r.qpos] = both[:, k]
    mid = both[:, :, :3].mean(axis=1)
    lookat = np.column_stack((mid[:, 0], mid[:, 1], np.full(len(mid), 0.9)))
    line = both[0, 1, :2] - both[0, 0, :2]
    azimuth = math.degrees(math.atan2(line[1], line[0])) + 90.0
    # (T, 2) fist forces and (T, 2, 3) positions: the red robot's, and the blue one's where it boxes back
    # (a standing target's fists touch the attacker without striking).
    force, fists = np.asarray(record.fist_force), np.asarray(record.fist_pos)
    markers = [(force[:, k], fists[:, k]) for k in ((0, 1) if record.both_box else (0,))]
    show = max(1, round(HIT_SHOW_S * fps))
    angles = np.linspace(0.0, 2 * math.pi, RING_SEGMENTS + 1)
    ring = np.column_stack(
        (ring_radius * np.cos(angles), ring_radius * np.sin(angles), np.full(angles.size, 0.01))
    )

    def decorate(scene: mujoco.MjvScene, t: int) -> None:
        for a, b in itertools.pairwise(ring):
            add_capsule(scene, a, b, 0.015, (0.9, 0.9, 0.9, 1.0))
        for force, fists in markers:
            recent = force[max(0, t - show + 1) : t + 1] > HIT_FORCE
            for side in range(2):
                if recent[:, side].any():
                    add_sphere(scene, fists[t, side], 0.09, (1.0, 0.15, 0.1, 0.6))

    return render_frames(
        model,
        qpos,
        out_path,
        fps=fps,
        lookat=lookat,
        azimuth=azimuth,
        distance=4.0,
        elevation=-12.0,
        width=width,
        height=height,
        extra_geoms=RING_SEGMENTS + 4,
        decorate=decorate,
        legend=("red sphere", "a landed strike (fist force above 10 N)"),
    )
