"""The self-play environment: the red G1 learns against a free blue one driven by an opponent strategy.

As the warm-up's environment (:mod:`~robostriker.strategy.warmup.env`), the learner acts by residual codes
over its prior (or on joints), and its reward is the warm-up reward, ``lambda (w_task r_task + w_style
r_style) + (1 - lambda) r_style``, plus the competitive terms of :mod:`~.competitive`.
The opponent is not held: it boxes back. At the start of every bout each arena draws the opponent's
policy from the mixture given to :meth:`SelfPlayEnv.set_opponents` (for LS-NFSP: the other agent's average
policy with probability eta, its best response otherwise), and keeps it for the whole bout, as NFSP draws
a policy per episode. A bout ends on a fall or a ring-out of either robot, or at the time limit; the
learner's loss or win is a termination, the time limit a time-out.

Each step also records the learner's observation and the code it played (:attr:`last_codes`), the
supervised data of its average policy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from robostriker.skills.latent.model import LatentSkillModel
from robostriker.strategy.arena.arena import GOAL_DIM, ArenaConfig
from robostriker.strategy.selfplay.competitive import CompetitiveRewardConfig, competitive_reward
from robostriker.strategy.warmup.amp import AmpDiscriminator
from robostriker.strategy.warmup.env import LearnerEnv, blended_reward
from robostriker.strategy.warmup.rewards import StrikeState, TaskRewardConfig, task_reward

#: An opponent policy: (M, 12 + 93) observations -> (M, 29) joint actions.
OpponentPolicy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class SelfPlayEnvConfig:
    """Attributes:
    arena: The arenas (``bout_s`` is the episode length).
    task: The task reward (against the opponent's torso).
    competitive: The competitive terms.
    task_weight, style_weight: ``w_task`` and ``w_style`` (0.8 and 0.2; style 0 without AMP).
    joint_space: The learner acts on joint actions instead of latent residuals.
    """

    arena: ArenaConfig = field(default_factory=lambda: ArenaConfig(bout_s=20.0))
    task: TaskRewardConfig = field(default_factory=TaskRewardConfig)
    competitive: CompetitiveRewardConfig = field(default_factory=CompetitiveRewardConfig)
    task_weight: float = 0.8
    style_weight: float = 0.2
    joint_space: bool = False


class SelfPlayEnv(LearnerEnv):
    """N arenas: the red robot learning, the blue one acting for the opponent (see the module docstring).

    Args:
        skills: The learner's Stage II model (needed unless ``cfg.joint_space``).
        discriminator: The AMP discriminator of the style reward.
        cfg: The environment.
    """

    def __init__(
        self,
        skills: LatentSkillModel | None,
        discriminator: AmpDiscriminator,
        cfg: SelfPlayEnvConfig = SelfPlayEnvConfig(),
    ) -> None:
        self.env_cfg = cfg
        self.cfg = asdict(cfg)
        self.rng = np.random.default_rng(cfg.arena.seed + 7)
        self._opponents: list[OpponentPolicy] = [lambda obs: np.zeros((len(obs), 29))]
        self._weights = np.ones(1)
        self.opponent_index = np.zeros(cfg.arena.num_arenas, dtype=np.int64)
        super().__init__(
            skills,
            discriminator,
            arena=cfg.arena,
            joint_space=cfg.joint_space,
            hold_blue=False,
            task_share=1.0,
        )
        self.last_codes = np.zeros((self.num_envs, self.num_actions), dtype=np.float32)
        self.last_obs = np.zeros((self.num_envs, GOAL_DIM + 93), dtype=np.float32)

    def set_opponents(self, policies: Sequence[OpponentPolicy], weights: Sequence[float]) -> None:
        """The opponent mixture for the bouts that start from now on. A bout under way keeps its draw (the
        policy at that index, which may have been updated); an index beyond the new list is drawn anew."""
        w = np.asarray(weights, dtype=np.float64)
        if len(policies) != len(w) or not len(w) or np.any(w < 0) or not w.sum() > 0:
            raise ValueError(f"weights: expected one non-negative weight per policy, got {list(weights)}")
        self._opponents = list(policies)
        self._weights = w / w.sum()
        stale = self.opponent_index >= len(w)
        if stale.any():
            self.opponent_index[stale] = self.rng.choice(len(w), size=int(stale.sum()), p=self._weights)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        n = self.num_envs
        both = self._both_obs()
        joint, codes = self._learner_joints(actions)
        for j in np.unique(self.opponent_index):
            sel = self.opponent_index == j
            joint[sel, 1] = self._opponents[int(j)](both[sel, 1])
        self.last_obs = both[:, 0].copy()
        self.last_codes = codes
        ended = self.arena.step(joint)
        self.last_ended = ended
        s = self.arena.sim.state
        me, them = StrikeState.of_robot(s, 0), StrikeState.of_robot(s, 1)
        r_task, terms = task_reward(me, self.env_cfg.task)
        done_now = np.zeros(n, dtype=bool)
        done_now[ended.arena] = True
        down = s.floor_contact
        r_comp, comp = competitive_reward(
            me,
            them,
            self.env_cfg.competitive,
            torso_force=s.torso_force[:, 0],
            ended=done_now,
            my_pelvis_z=s.qpos[:, 0, 2],
            their_pelvis_z=s.qpos[:, 1, 2],
            my_floor=down[:, 0],
            their_floor=down[:, 1],
        )
        r_style = self._style_reward()
        cfg = self.env_cfg
        reward = (
            blended_reward(
                r_task,
                r_style,
                share=self.task_share,
                task_weight=cfg.task_weight,
                style_weight=cfg.style_weight,
            )
            + r_comp
        )
        # A fall or a ring-out of either robot decides the bout (a termination); the time limit does not.
        decided = np.asarray(ended.down.any(axis=1) | ended.out.any(axis=1))
        return self._finish_step(ended, reward, decided, {**terms, **comp, "style": r_style, "task": r_task})

    def _on_reset(self, arenas: np.ndarray) -> None:
        # Each restarted bout draws its opponent from the current mixture, and keeps it to its end.
        if arenas.size:
            self.opponent_index[arenas] = self.rng.choice(
                len(self._weights), size=arenas.size, p=self._weights
            )

    def state_dict(self) -> dict[str, Any]:
        return {
            **super().state_dict(),
            "rng": self.rng.bit_generator.state,
            "opponent_index": self.opponent_index.copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.rng.bit_generator.state = state["rng"]
        self.opponent_index[:] = state["opponent_index"]
