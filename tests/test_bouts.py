"""The bout record and its per-robot counts, on a bout built to give known figures."""

from __future__ import annotations

import math

import numpy as np

from robostriker.strategy.bouts.record import BoutRecord, score

T = 6


def _bout() -> BoutRecord:
    """Red stands 1 m from blue's torso, facing it, and throws one right straight that lands (20 N at
    step 3); blue faces sideways, leans over (gravity along its base x) and jitters one joint by 3 N m."""
    r = BoutRecord()
    turned = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # blue faces +y
    for t in range(T):
        qpos = np.zeros((2, 36))
        qpos[0, :7] = (0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0)
        qpos[1, :7] = (1.0, 0.0, 0.8, *turned)
        r.qpos.append(qpos)
        fists = np.zeros((2, 2, 3))
        fists[0] = ((0.1, 0.2, 1.0), (0.1, -0.2, 1.0))
        fists[1] = ((1.0, 0.2, 1.0), (1.0, -0.2, 1.0))
        vel = np.zeros((2, 2, 3))
        if 1 <= t <= 3:  # the right fist drives at blue's torso at 2 m/s
            fists[0, 1] = (0.3 + 0.04 * t, -0.05, 1.0)
            vel[0, 1] = (2.0, 0.0, 0.0)
        r.fist_pos.append(fists)
        r.fist_vel.append(vel)
        force = np.zeros((2, 2))
        force[0, 1] = 20.0 if t == 3 else 0.0
        r.fist_force.append(force)
        r.torso_pos.append(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]))
        r.torso_vel.append(np.zeros((2, 3)))
        r.gravity_b.append(np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]))
        torque = np.zeros((2, 29))
        torque[1, 4] = 3.0 * (t % 2)
        r.torque.append(torque)
    return r


def test_the_striker_lands_one_of_one_faces_its_opponent_and_stands_upright() -> None:
    red = score(_bout(), 0)
    assert (red.steps, red.hits, red.attempts, red.engaged_steps) == (T, 1, 1, T)
    assert red.bos_sum == T and red.torque_smoothness == 0.0


def test_the_other_robot_is_scored_against_the_striker() -> None:
    blue = score(_bout(), 1)
    assert (blue.hits, blue.attempts, blue.engaged_steps) == (0, 0, 0)
    assert math.isclose(blue.bos_sum, T * math.exp(-2.0))
    assert math.isclose(blue.torque_smoothness, 3.0)


def test_truncation_and_an_empty_bout() -> None:
    r = _bout()
    r.truncate(3)
    assert len(r) == 3 and all(len(getattr(r, n)) == 3 for n in ("fist_force", "gravity_b", "torque"))
    assert score(r, 0).hits == 0  # the strike landed at step 3
    empty = score(BoutRecord(), 0)
    assert (empty.steps, empty.attempts, empty.bos_sum) == (0, 0, 0.0)
