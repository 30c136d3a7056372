"""The boxing arena as a PettingZoo ``ParallelEnv``: two agents acting through latent codes, one bout.

For users who bring their own multi-agent learners; the project's own trainers use the batched
:class:`~robostriker.strategy.arena.arena.Arena` directly. Agents ``"red"`` and ``"blue"``:

- **action**: a code ``z`` (``latent_dim`` values; the decoder normalises it onto the sphere);
- **observation**: the agent's proprioception (93 values) then its goal observation ``s_goal`` (12);
- **reward**: the bout's outcome only, +1 to the winner and -1 to the loser when it ends (0 otherwise and
  on a draw): a shaped reward is a learner's choice, built from the observations and ``infos``;
- **infos**: each step, the contact force on the agent's torso and fists from the opponent [N];
- a bout that ends by a fall or a ring-out *terminates*; one that reaches the time limit is *truncated*.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv

from robostriker.skills.latent.model import LatentSkillModel
from robostriker.strategy.arena.arena import GOAL_DIM, PROPRIO_DIM, Arena, ArenaConfig

AGENTS = ("red", "blue")


class BoxingParallelEnv(ParallelEnv):
    """One arena (the config's ``num_arenas`` is set to 1) behind PettingZoo's parallel API.

    Args:
        skills: The Stage II model (:func:`~robostriker.skills.latent.export.load_skills`).
        cfg: The arena.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "robostriker_boxing_v0", "render_modes": []}

    def __init__(self, skills: LatentSkillModel, cfg: ArenaConfig | None = None) -> None:
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._cfg = dataclasses.replace(cfg or ArenaConfig(), num_arenas=1)
        self._skills = skills
        self._arena: Arena | None = None
        d = skills.cfg.latent_dim
        self._obs_space = spaces.Box(-np.inf, np.inf, (PROPRIO_DIM + GOAL_DIM,), np.float32)
        self._act_space = spaces.Box(-np.inf, np.inf, (d,), np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._act_space

    def _observations(self) -> dict[str, np.ndarray]:
        assert self._arena is not None
        obs = np.concatenate((self._arena.proprio()[0], self._arena.goal()[0]), axis=-1)
        return {a: obs[k] for k, a in enumerate(AGENTS)}

    def _infos(self) -> dict[str, dict[str, Any]]:
        assert self._arena is not None
        s = self._arena.sim.state
        return {
            a: {"torso_force": float(s.torso_force[0, k]), "fist_force": s.fist_force[0, k].copy()}
            for k, a in enumerate(AGENTS)
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        del options
        if self._arena is None or seed is not None:
            if self._arena is not None:
                self._arena.close()
            cfg = self._cfg if seed is None else dataclasses.replace(self._cfg, seed=seed)
            self._arena = Arena(cfg, skills=self._skills, auto_reset=False)
        else:
            self._arena.reset(np.arange(1))
        self.agents = list(AGENTS)
        return self._observations(), self._infos()

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict[str, Any], ...]:
        if self._arena is None or not self.agents:
            raise RuntimeError("step() before reset(), or after the bout ended: call reset()")
        missing = [a for a in AGENTS if a not in actions]
        if missing:
            raise ValueError(
                f"actions: expected a code for every agent ({', '.join(AGENTS)}), missing {missing}"
            )
        z = torch.as_tensor(np.stack([np.asarray(actions[a], dtype=np.float32) for a in AGENTS])[None])
        ended = self._arena.step_latent(z)
        done = ended.arena.size > 0
        outcome = int(ended.outcome[0]) if done else 0
        timeout = done and not (ended.down[0].any() or ended.out[0].any())
        rewards = {"red": float(outcome), "blue": float(-outcome)}
        terminations = dict.fromkeys(AGENTS, done and not timeout)
        truncations = dict.fromkeys(AGENTS, timeout)
        # The arena does not restart itself here: the final observation is the state the bout ended in.
        obs, infos = self._observations(), self._infos()
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def close(self) -> None:
        if self._arena is not None:
            self._arena.close()
            self._arena = None
