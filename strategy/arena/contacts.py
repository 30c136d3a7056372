"""Contact forces between bodies, from MuJoCo's contact solution (``mj_contactForce``).

MuJoCo reports each contact's force in its contact frame, whose first axis is the contact normal,
pointing from ``geom1`` to ``geom2``; the force acts on ``geom2``'s body along the frame and, by
reaction, on ``geom1``'s body the other way. :func:`force_on` sums, in the world frame, what a set of
bodies receives from another set; :func:`strike_forces` applies it to the arena's robots: the force on
each robot's torso from the other robot, and on each of its fists.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.strategy.arena.scene import RobotSlices

FloatArray = NDArray[np.float64]


def force_on(
    model: mujoco.MjModel, data: mujoco.MjData, bodies: Iterable[int], others: Iterable[int]
) -> FloatArray:
    """(3,) the world-frame force [N] that the bodies ``bodies`` receive through contacts with ``others``.

    Contacts inside either set do not count. The data's contacts must be those of its last step (as after
    ``mj_step`` or ``mj_forward``).
    """
    mine, theirs = set(bodies), set(others)
    total = np.zeros(3)
    if data.ncon == 0:
        return total
    geoms = data.contact.geom[: data.ncon]
    b1 = model.geom_bodyid[geoms[:, 0]]
    b2 = model.geom_bodyid[geoms[:, 1]]
    wrench = np.zeros(6)
    for i in np.flatnonzero(
        [(a in mine and b in theirs) or (a in theirs and b in mine) for a, b in zip(b1, b2, strict=True)]
    ):
        mujoco.mj_contactForce(model, data, int(i), wrench)
        frame = data.contact.frame[i].reshape(3, 3)
        f_w = frame.T @ wrench[:3]
        # The contact force acts on geom2's body; geom1's body receives the reaction.
        total += f_w if b2[i] in mine else -f_w
    return total


def strike_forces(
    model: mujoco.MjModel, data: mujoco.MjData, robots: tuple[RobotSlices, RobotSlices]
) -> tuple[FloatArray, FloatArray]:
    """The contact forces between the two robots that the boxing metrics and rewards read.

    Returns:
        (2,) the magnitude of the force on each robot's torso from the other robot [N], and (2, 2) the
        magnitude of the force on each robot's left and right fist from the other robot [N].
    """
    torso = np.zeros(2)
    fists = np.zeros((2, 2))
    for k, (me, other) in enumerate((robots, robots[::-1])):
        opponent = other.bodies.tolist()
        torso[k] = np.linalg.norm(force_on(model, data, [me.torso], opponent))
        for s in range(2):
            fists[k, s] = np.linalg.norm(force_on(model, data, [int(me.fists[s])], opponent))
    return torso, fists
