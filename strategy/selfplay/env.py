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
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from robostriker.skills.latent.model import LatentSkillModel
from robostriker.strategy.arena.arena import GOAL_DIM, Arena, ArenaConfig
from robostriker.strategy.selfplay.competitive import CompetitiveRewardConfig, competitive_reward
from robostriker.strategy.warmup.amp import AmpDiscriminator, amp_observation
from robostriker.strategy.warmup.env import blended_reward, decode_actions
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


class SelfPlayEnv(VecEnv):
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
        if skills is None and not cfg.joint_space:
            raise ValueError("skills: expected a Stage II model for latent actions, got None")
        self.skills = skills
        self.discriminator = discriminator
        self.env_cfg = cfg
        self.cfg = asdict(cfg)
        self.arena = Arena(cfg.arena, skills=skills, auto_reset=False)
        self.num_envs = cfg.arena.num_arenas
        self.num_actions = 29 if cfg.joint_space or skills is None else skills.cfg.latent_dim
        self.max_episode_length = self.arena.max_steps
        self.device = "cpu"
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.task_share = 1.0
        self.rng = np.random.default_rng(cfg.arena.seed + 7)
        self._opponents: list[OpponentPolicy] = [lambda obs: np.zeros((len(obs), 29))]
        self._weights = np.ones(1)
        self.opponent_index = np.zeros(self.num_envs, dtype=np.int64)
        self._amp_prev = self._amp_now()
        self.last_transitions = np.zeros((self.num_envs, 2 * self._amp_prev.shape[1]), dtype=np.float32)
        self.last_codes = np.zeros((self.num_envs, self.num_actions), dtype=np.float32)
        self.last_obs = np.zeros((self.num_envs, GOAL_DIM + 93), dtype=np.float32)
        self.last_terms: dict[str, np.ndarray] = {}
        self.last_ended = self.arena.ended
        self._obs = self._observe()

    def set_task_share(self, share: float) -> None:
        self.task_share = float(min(max(share, 0.0), 1.0))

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

    def _amp_now(self) -> np.ndarray:
        s = self.arena.sim.state
        return amp_observation(s.qpos[:, 0, 7:], s.qvel[:, 0, 6:], s.qvel[:, 0, 3:6])

    def _both_obs(self) -> np.ndarray:
        return np.concatenate((self.arena.goal(), self.arena.proprio()), axis=-1)

    def _observe(self) -> TensorDict:
        t = torch.from_numpy(self._both_obs()[:, 0])
        return TensorDict({"actor": t, "critic": t.clone()}, batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict[str, Any]]:
        n = self.num_envs
        both = self._both_obs()
        joint = np.zeros((n, 2, 29))
        joint[:, 0], codes = decode_actions(
            self.skills, self._obs["actor"][:, GOAL_DIM:], actions, joint_space=self.env_cfg.joint_space
        )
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
        self.last_transitions = np.concatenate((self._amp_prev, self._amp_now()), axis=-1)
        r_style = self.discriminator.reward(torch.from_numpy(self.last_transitions)).double().numpy()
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
        decided = ended.down.any(axis=1) | ended.out.any(axis=1)
        failed = np.zeros(n, dtype=bool)
        timed_out = np.zeros(n, dtype=bool)
        failed[ended.arena[decided]] = True
        timed_out[ended.arena[~decided]] = True
        self.arena.reset(ended.arena)
        if ended.arena.size:
            self.opponent_index[ended.arena] = self.rng.choice(
                len(self._weights), size=ended.arena.size, p=self._weights
            )
        self._amp_prev = self._amp_now()
        self.last_terms = {**terms, **comp, "style": r_style, "task": r_task}
        self._obs = self._observe()
        self.episode_length_buf[:] = torch.from_numpy(self.arena.steps)
        extras = {"time_outs": torch.from_numpy(timed_out), "log": {}}
        rewards = torch.from_numpy((reward * cfg.arena.control_dt).astype(np.float32))
        return self._obs, rewards, torch.from_numpy((failed | timed_out).astype(np.int64)), extras

    def state_dict(self) -> dict[str, Any]:
        return {
            "arena": self.arena.state_dict(),
            "rng": self.rng.bit_generator.state,
            "opponent_index": self.opponent_index.copy(),
            "amp_prev": self._amp_prev.copy(),
            "task_share": self.task_share,
            "obs": {k: v.clone() for k, v in self._obs.items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.arena.load_state_dict(state["arena"])
        self.rng.bit_generator.state = state["rng"]
        self.opponent_index[:] = state["opponent_index"]
        self._amp_prev = state["amp_prev"].copy()
        self.task_share = float(state["task_share"])
        self._obs = TensorDict(dict(state["obs"]), batch_size=[self.num_envs])
        self.episode_length_buf[:] = torch.from_numpy(self.arena.steps)

    def close(self) -> None:
        self.arena.close()
