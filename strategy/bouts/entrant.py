"""An entrant of a bout or tournament: a trained Stage III policy with the low level it acts through.

A warm-up run (``train warmup``) or a self-play run (``train selfplay``, its first agent) is an entrant.
An entrant maps a robot's observation (``s_goal`` then proprioception, as the arena gives it) to joint
actions: its policy's mean action is a residual over its skills' prior mode, ``z = normalise(dz + z_p)``,
decoded by its own Stage II decoder; a joint-space entrant's action is the joint action itself. An
LS-NFSP run plays its **average policy** (NFSP's output strategy: a code drawn from the mixture it
fitted), once fitted. Two entrants may come from different skill exports.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from robostriker.mocap.errors import InputError
from robostriker.skills.latent.model import LatentSkillModel
from robostriker.skills.ppo_config import PPOConfig, runner_dict
from robostriker.skills.runlog import resolve_checkpoint
from robostriker.strategy.arena.arena import GOAL_DIM, PROPRIO_DIM
from robostriker.strategy.selfplay.nfsp import MeanAverage, MixtureAverage, make_average
from robostriker.strategy.warmup.env import residual_code
from robostriker.strategy.warmup.train import CHECKPOINT_FORMAT, WarmupConfig, check_skills, read_config


@dataclass
class Entrant:
    """Attributes:
    name: Its label in tables (the run folder's name).
    run: The run folder.
    checkpoint: The checkpoint it plays.
    policy: The actor (observation TensorDict -> mean action).
    skills: Its Stage II model, or None for a joint-space entrant.
    average: An average policy that plays instead of the actor (LS-NFSP runs).
    """

    name: str
    run: Path
    checkpoint: Path
    policy: torch.nn.Module
    skills: LatentSkillModel | None
    average: MeanAverage | MixtureAverage | None = None

    @torch.inference_mode()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """(N, 29) joint actions from (N, 12 + 93) observations."""
        x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
        if self.average is not None:
            code = self.average.sample(x)
            if self.skills is None:
                return code.double().numpy()
            return self.skills.decode(x[:, GOAL_DIM:], code.float()).double().numpy()
        out = self.policy(TensorDict({"actor": x, "critic": x}, batch_size=[x.shape[0]]))
        if self.skills is None:
            return out.double().numpy()
        proprio = x[:, GOAL_DIM:]
        z = residual_code(self.skills, proprio, out)
        return self.skills.decode(proprio, z).double().numpy()


def load_entrant(
    run_dir: str | os.PathLike[str], *, checkpoint: str | None = None, name: str | None = None
) -> Entrant:
    """The entrant of a warm-up or self-play run folder (its newest checkpoint by default).

    Only what plays is built: the actor from the run's PPO config and the checkpoint, the skills from their
    export, and an LS-NFSP run's average policy. No arena, discriminator, reservoir or AMP data is made, so
    an entrant loads in a fraction of a second and without the library release its skills came from.

    Raises:
        InputError: No such folder, not a Stage III run, or no checkpoint.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise InputError("no such run folder", path=run)
    if _kind(run) == "selfplay":
        return _selfplay_entrant(run, checkpoint=checkpoint, name=name)
    cfg = read_config(run)
    path, payload = _checkpoint(run, checkpoint, CHECKPOINT_FORMAT, "warm-up")
    skills, num_actions = _low_level(cfg)
    return Entrant(
        name=name or run.name,
        run=run,
        checkpoint=path,
        policy=_actor(cfg.ppo, num_actions, payload["alg"]["actor_state_dict"]),
        skills=skills,
    )


def _checkpoint(run: Path, checkpoint: str | None, fmt: str, kind: str) -> tuple[Path, dict[str, Any]]:
    """The checkpoint file of a run (its newest by default) and its contents, checked to be ``fmt``."""
    path = Path(resolve_checkpoint(run, checkpoint))
    payload = torch.load(path, weights_only=False, map_location="cpu")
    if payload.get("format") != fmt:
        raise InputError(f"not a {kind} checkpoint (format {payload.get('format')!r})", path=path)
    return path, payload


def _low_level(warm: WarmupConfig) -> tuple[LatentSkillModel | None, int]:
    """The skills a warm-up run acts through (None for a joint-space run) and its action size."""
    skills, _ = check_skills(warm.skills)
    if warm.env.joint_space:
        return None, 29
    return skills, skills.cfg.latent_dim


def _actor(ppo: PPOConfig, num_actions: int, state: dict[str, Any]) -> torch.nn.Module:
    """A run's PPO actor (rsl-rl-lib's model, as its trainer builds it), with the saved weights."""
    cfg = runner_dict(ppo)
    cls, kwargs = resolve_class(cfg["actor"])
    x = torch.zeros(1, GOAL_DIM + PROPRIO_DIM)
    obs = TensorDict({"actor": x, "critic": x}, batch_size=[1])
    actor = cls(obs, cfg["obs_groups"], "actor", num_actions, **kwargs)
    actor.load_state_dict(state, strict=True)
    return actor.eval()


def _kind(run: Path) -> str:
    try:
        return str(json.loads((run / "config.json").read_text()).get("kind", "tracker"))
    except (OSError, ValueError):
        return "unknown"


def _selfplay_entrant(run: Path, *, checkpoint: str | None, name: str | None) -> Entrant:
    from robostriker.strategy.selfplay.train import CHECKPOINT_FORMAT as SELFPLAY_FORMAT
    from robostriker.strategy.selfplay.train import read_config as read_selfplay_config
    from robostriker.strategy.selfplay.train import warmup_config_of

    cfg = read_selfplay_config(run)
    warm = warmup_config_of(run)
    path, payload = _checkpoint(run, checkpoint, SELFPLAY_FORMAT, "self-play")
    skills, num_actions = _low_level(warm)
    # The first agent plays: its best response, or the average policy it fitted.
    saved = payload["agents"][0]
    average = None
    if cfg.uses_average and saved["fitted"]:
        average = make_average(cfg.average, GOAL_DIM + PROPRIO_DIM, num_actions)
        average.load_state_dict(saved["average"])
        average.eval()
    return Entrant(
        name=name or run.name,
        run=run,
        checkpoint=path,
        policy=_actor(warm.ppo, num_actions, saved["alg"]["actor_state_dict"]),
        skills=skills,
        average=average,
    )
