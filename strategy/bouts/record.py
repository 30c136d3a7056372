"""Bouts step by step: the record that ``eval warmup``, the tournament and the bout video share, and the
boxing figures of one robot in it.

A :class:`BoutRecord` holds, for every control step after which the bout was still on, both robots'
configurations, fists, torsos, base gravity directions and torques, as the arena gathered them. The step
that ended a bout is not recorded: an arena that restarts at once (the warm-up environment) has already
replaced its state, and the figures should not depend on which kind of arena played the bout.
:func:`score` turns one robot's part of a record into the counts that the metrics of
:mod:`~robostriker.strategy.metrics` are made of, so that a figure summed over many bouts is the same
whichever caller sums it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from robostriker.strategy import metrics as m
from robostriker.strategy.arena.sim import ArenaState

FloatArray = NDArray[np.float64]


@dataclass
class BoutRecord:
    """One arena's bout (see the module docstring); every entry is per step, robot first.

    Attributes:
        qpos: (2, 36) both robots' configurations.
        fist_pos, fist_vel: (2, 2, 3) each robot's fists, left then right [m, m/s].
        fist_force: (2, 2) each robot's fists' contact force on the other robot [N].
        torso_pos, torso_vel: (2, 3) each robot's torso [m, m/s].
        gravity_b: (2, 3) the unit gravity direction in each robot's base frame.
        torque: (2, 29) each robot's joint torques [N m].
        red_fell: Whether the red robot went down or left the ring.
        both_box: Whether the blue robot boxes back (a match) rather than standing as a target; the video
            marks its landed strikes only then.
    """

    qpos: list[FloatArray] = field(default_factory=list)
    fist_pos: list[FloatArray] = field(default_factory=list)
    fist_vel: list[FloatArray] = field(default_factory=list)
    fist_force: list[FloatArray] = field(default_factory=list)
    torso_pos: list[FloatArray] = field(default_factory=list)
    torso_vel: list[FloatArray] = field(default_factory=list)
    gravity_b: list[FloatArray] = field(default_factory=list)
    torque: list[FloatArray] = field(default_factory=list)
    red_fell: bool = False
    both_box: bool = True

    def __len__(self) -> int:
        return len(self.qpos)

    def append(self, state: ArenaState, gravity_b: FloatArray, arena: int) -> None:
        """Add one step of arena ``arena`` from the gathered state and the (N, 2, 3) gravity directions."""
        self.qpos.append(state.qpos[arena].copy())
        self.fist_pos.append(state.fist_pos_w[arena].copy())
        self.fist_vel.append(state.fist_vel_w[arena].copy())
        self.fist_force.append(state.fist_force[arena].copy())
        self.torso_pos.append(state.torso_pos_w[arena].copy())
        self.torso_vel.append(state.torso_vel_w[arena].copy())
        self.gravity_b.append(gravity_b[arena].copy())
        self.torque.append(state.torque[arena].copy())

    def truncate(self, steps: int) -> None:
        """Keep the first ``steps`` steps only."""
        for name in (
            "qpos",
            "fist_pos",
            "fist_vel",
            "fist_force",
            "torso_pos",
            "torso_vel",
            "gravity_b",
            "torque",
        ):
            del getattr(self, name)[steps:]


@dataclass(frozen=True)
class BoutScore:
    """One robot's counts over one bout.

    Attributes:
        steps: Control steps recorded.
        hits, attempts: Landed strikes and offensive attempts (``metrics.hit_efficiency``).
        engaged_steps: Steps in range and facing the opponent (``metrics.engaged``).
        bos_sum: Sum over the steps of ``exp(-||g_base - g_world||^2)``.
        torque_smoothness: Mean change of the torque vector between steps [N m] (0 for one step).
    """

    steps: int
    hits: int
    attempts: int
    engaged_steps: int
    bos_sum: float
    torque_smoothness: float


def score(record: BoutRecord, robot: int) -> BoutScore:
    """The counts of robot ``robot`` (0 red, 1 blue) against the other one over ``record``."""
    if len(record) == 0:
        return BoutScore(0, 0, 0, 0, 0.0, 0.0)
    other = 1 - robot
    fist_pos = np.asarray(record.fist_pos)[:, robot]
    target_pos = np.asarray(record.torso_pos)[:, other]
    attempting = m.strike_attempts(
        fist_pos, np.asarray(record.fist_vel)[:, robot], target_pos, np.asarray(record.torso_vel)[:, other]
    )
    _, hits, attempts = m.hit_efficiency(attempting, np.asarray(record.fist_force)[:, robot])
    q = np.asarray(record.qpos)[:, robot]
    g = np.asarray(record.gravity_b)[:, robot]
    return BoutScore(
        steps=len(record),
        hits=hits,
        attempts=attempts,
        engaged_steps=int(m.engaged(q[:, :3], q[:, 3:7], target_pos).sum()),
        bos_sum=float(np.exp(-np.sum((g - m.GRAVITY_W) ** 2, axis=-1)).sum()),
        torque_smoothness=m.torque_smoothness(np.asarray(record.torque)[:, robot]),
    )
