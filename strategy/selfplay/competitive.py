"""The competitive reward terms of self-play (the paper's Table 4), added to the warm-up reward.

Per robot and control step, against its opponent:

- **strike force difference** (w 0.3): ``clip((F_dealt - F_taken) / FORCE_SCALE, -1, 1)``, with
  ``F_dealt`` the contact force of the robot's fists on the opponent and ``F_taken`` the opponent's fists'
  force on it (the paper names the term and its weight; the scale is this toolkit's, so that a strong
  punch saturates the term rather than dwarfing the others);
- **defensive penalty** (w 8, tau_f 1 N, tau_v 1 m/s): -1 when the robot is hit: the opponent's fist
  touches it with more than ``tau_f`` while moving towards its torso faster than ``tau_v``;
- **terminal outcome** (w 0.3, h_min 0.4 m): at the end of a bout, +1 to the robot still up (pelvis above
  ``h_min`` and no body but the soles on the floor) whose opponent is down, -1 to the one that is down
  while the other is up, 0 otherwise.

The tests fix each term on a state built for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robostriker.strategy.warmup.rewards import StrikeState, fist_approach

FloatArray = NDArray[np.float64]

#: Force difference at which the strike-force term saturates [N].
FORCE_SCALE = 100.0


@dataclass(frozen=True)
class CompetitiveRewardConfig:
    """Weights and thresholds of the competitive terms (the paper's values)."""

    force_weight: float = 0.3
    defence_weight: float = 8.0
    defence_force: float = 1.0
    defence_speed: float = 1.0
    outcome_weight: float = 0.3
    outcome_height: float = 0.4


def competitive_terms(
    me: StrikeState,
    opponent: StrikeState,
    *,
    torso_force: FloatArray,
    ended: NDArray[np.bool_],
    my_pelvis_z: FloatArray,
    their_pelvis_z: FloatArray,
    my_floor: NDArray[np.bool_],
    their_floor: NDArray[np.bool_],
    cfg: CompetitiveRewardConfig = CompetitiveRewardConfig(),
) -> dict[str, FloatArray]:
    """Each competitive term, unweighted, (N,).

    Args:
        me, opponent: The two robots' strike states, each with the other's torso as its target.
        torso_force: (N,) contact force on my torso from the opponent [N].
        ended: (N,) whether the bout ended at this step.
        my_pelvis_z, their_pelvis_z: (N,) pelvis heights [m].
        my_floor, their_floor: (N,) whether a body other than the feet touches the floor.
    """
    dealt = me.fist_force.sum(axis=1)
    taken = opponent.fist_force.sum(axis=1)
    force = np.clip((dealt - taken) / FORCE_SCALE, -1.0, 1.0)
    _, their_speed = fist_approach(opponent)
    fast = their_speed > cfg.defence_speed
    touching = opponent.fist_force > cfg.defence_force
    hit = (torso_force > cfg.defence_force) & np.any(fast & touching, axis=1)
    defence = -hit.astype(np.float64)
    me_down = my_floor | (my_pelvis_z < cfg.outcome_height)
    them_down = their_floor | (their_pelvis_z < cfg.outcome_height)
    outcome = np.where(ended, them_down.astype(np.float64) - me_down.astype(np.float64), 0.0)
    return {"force": force, "defence": defence, "outcome": outcome}


def competitive_reward(
    me: StrikeState,
    opponent: StrikeState,
    cfg: CompetitiveRewardConfig = CompetitiveRewardConfig(),
    **kw: object,
) -> tuple[FloatArray, dict[str, FloatArray]]:
    """(N,) the weighted sum of :func:`competitive_terms`, and the weighted terms by name."""
    terms = competitive_terms(me, opponent, cfg=cfg, **kw)  # type: ignore[arg-type]
    weights = {"force": cfg.force_weight, "defence": cfg.defence_weight, "outcome": cfg.outcome_weight}
    weighted = {k: weights[k] * v for k, v in terms.items()}
    return sum(weighted.values(), np.zeros_like(terms["force"])), weighted
