"""Training the warm-up (``robostriker train warmup``): PPO from rsl-rl-lib on the residual latent policy,
with the AMP discriminator trained beside it, and checkpoints that resume bit for bit.

Each iteration collects ``num_steps_per_env`` steps of every arena (:class:`~.env.WarmupEnv`),
updates the policy with PPO, then the discriminator on the rollout's transitions (fake) against as many
transitions drawn from the skills' library release (real). The reward schedule (:func:`task_share`):
style only for ``style_only_iterations``, then the task phased in linearly over ``phase_in_iterations``
until the reward is the paper's ``0.8 r_task + 0.2 r_style``.

A run folder is laid out as a tracker run's: ``config.json`` (``"kind": "warmup"``, the resolved config,
the skills' metadata), ``metrics.csv``, ``tb/``, ``learning_curve.png`` and ``checkpoints/``, each holding
the policy, the discriminator, both optimisers, every arena's physics and all random states.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO

from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.errors import InputError
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills import configio
from robostriker.skills.curves import Panel, plot_learning_curve
from robostriker.skills.latent.export import load_skills
from robostriker.skills.latent.model import LatentSkillModel
from robostriker.skills.ppo_config import PPOConfig, restore_ppo, runner_dict
from robostriker.skills.runlog import (
    begin_run,
    checkpoint_path,
    open_run,
    prune_checkpoints,
    read_run_config,
    run_iterations,
)
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.skills.tracker.train import policy_hash
from robostriker.strategy.arena.arena import PROPRIO_TERMS, check_start_distance
from robostriker.strategy.warmup.amp import AmpConfig, AmpDiscriminator, reference_transitions
from robostriker.strategy.warmup.env import WarmupEnv, WarmupEnvConfig

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.json"
RUN_KIND = "warmup"
CHECKPOINT_FORMAT = "robostriker-warmup-1"


@dataclass(frozen=True)
class WarmupConfig:
    """A warm-up run.

    Attributes:
        skills: The Stage II export folder (``robostriker export skills``).
        iterations: PPO iterations in all (a resumed run continues up to this count).
        save_every: Iterations between checkpoints (the last is always saved).
        keep_every: Checkpoints at multiples of this are kept; other old ones are pruned to the newest 3.
        seed: Seed of everything random in the run.
        torch_threads: Threads of the network evaluations and updates.
        env: The environment (``env.arena.num_arenas`` environments).
        ppo: PPO's settings (its ``init_noise_std`` is the 29-DoF baseline's; see ``latent_noise_std``).
        latent_noise_std: Initial standard deviation of the latent policy's residual ``dz`` per dimension:
            0.05 over 32 dimensions turns the unit prior code by about 16 degrees, about what the
            prior's own spread does (the decoder keeps the robot up under it).
        amp: The discriminator.
        style_only_iterations: Iterations of style reward only at the start.
        phase_in_iterations: Iterations over which the task is then phased in.
        disc_epochs: Passes of the discriminator over each rollout.
        disc_mini_batches: Its mini-batches per pass.
        near_start: A curriculum's first range of starting distances [m]: training bouts start
            this close at the first iteration, and the range moves linearly to
            ``env.arena.start_distance`` (the evaluation's) over ``near_start_iterations``. None: no
            curriculum. Within reach of the opponent, from release frames, random residuals land
            the hits that the task reward needs to be found at all; from the benchmark's 1.0-2.5 m
            they land none.
        near_start_iterations: Iterations of that move.
    """

    skills: str
    iterations: int = 1000
    save_every: int = 50
    keep_every: int = 500
    seed: int = 0
    torch_threads: int = 1
    env: WarmupEnvConfig = field(default_factory=WarmupEnvConfig)
    ppo: PPOConfig = field(default_factory=lambda: PPOConfig(hidden_dims=(256, 128, 64), init_noise_std=0.5))
    latent_noise_std: float = 0.05
    amp: AmpConfig = field(default_factory=AmpConfig)
    style_only_iterations: int = 50
    phase_in_iterations: int = 150
    disc_epochs: int = 2
    disc_mini_batches: int = 4
    near_start: tuple[float, float] | None = None
    near_start_iterations: int = 0

    def __post_init__(self) -> None:
        for name in ("iterations", "save_every", "keep_every", "disc_epochs", "disc_mini_batches"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected at least 1, got {getattr(self, name)}")
        if self.style_only_iterations < 0 or self.phase_in_iterations < 0:
            raise ValueError(
                "style_only_iterations, phase_in_iterations: expected non-negative counts, got "
                f"{self.style_only_iterations}, {self.phase_in_iterations}"
            )
        if not self.latent_noise_std > 0:
            raise ValueError(f"latent_noise_std: expected a positive deviation, got {self.latent_noise_std}")
        if self.near_start is not None:
            check_start_distance(self.near_start, ring_radius=self.env.arena.ring_radius, name="near_start")
        if self.near_start_iterations < 0:
            raise ValueError(
                f"near_start_iterations: expected a non-negative count, got {self.near_start_iterations}"
            )

    def start_distance(self, iteration: int) -> tuple[float, float]:
        """The range of starting distances [m] of the bouts started in an iteration (from 1)."""
        far = self.env.arena.start_distance
        if self.near_start is None:
            return (float(far[0]), float(far[1]))
        k = self.near_start_iterations
        f = 1.0 if k == 0 else min(1.0, (iteration - 1) / k)
        near = self.near_start
        return (near[0] + f * (far[0] - near[0]), near[1] + f * (far[1] - near[1]))

    def task_share(self, iteration: int) -> float:
        """``lambda`` at an iteration (from 1): 0 during the style-only start, then a linear ramp to 1."""
        k = iteration - self.style_only_iterations
        if k <= 0:
            return 0.0
        return 1.0 if self.phase_in_iterations == 0 else min(1.0, k / self.phase_in_iterations)

    def policy_ppo(self) -> PPOConfig:
        """PPO's settings for this run's policy: the latent policy starts from ``latent_noise_std``."""
        if self.env.joint_space:
            return self.ppo
        return dataclasses.replace(self.ppo, init_noise_std=self.latent_noise_std)


METRIC_COLUMNS = (
    "iteration",
    "env_steps",
    "steps_per_s",
    "iteration_s",
    "task_share",
    "mean_reward",
    "task_reward",
    "style_reward",
    "facing_reward",
    "approach_reward",
    "fist_reward",
    "hit_steps",
    "distance",
    "start_high",
    "episode_length",
    "falls",
    "episodes",
    "value_loss",
    "surrogate_loss",
    "disc_loss",
    "disc_real",
    "disc_fake",
    "action_std",
    "policy_hash",
)

PANELS = (
    Panel((("task_reward", "task"), ("style_reward", "style")), "per-step reward"),
    Panel(
        (("facing_reward", "facing"), ("approach_reward", "approach"), ("fist_reward", "fist")),
        "weighted task terms",
    ),
    Panel(
        (("distance", "pelvis to opponent torso [m]"), ("start_high", "farthest start [m]")),
        "distance [m]",
    ),
    Panel((("hit_steps", "steps with a landed hit"), ("falls", "episodes ending in a fall")), "share"),
    Panel((("disc_real", "C(real)"), ("disc_fake", "C(fake)")), "discriminator score"),
)


def check_skills(folder: str | os.PathLike[str]) -> tuple[LatentSkillModel, dict[str, Any]]:
    """The Stage II model of an export folder, checked against the G1 and the arena's observation.

    Raises:
        InputError: Not an export, another robot's joints, another proprioception layout, or a latent
            size that differs from the weights'.
    """
    model, meta = load_skills(folder)
    path = Path(folder)
    if list(meta.get("joint_names", [])) != list(c.JOINT_NAMES):
        raise InputError("the skills are not the G1's (their joint names differ from the G1's 29)", path=path)
    layout = [tuple(t) for t in meta.get("proprio_layout", [])]
    if layout != [tuple(t) for t in PROPRIO_TERMS]:
        raise InputError(f"the skills' proprioception layout {layout} is not the arena's", path=path)
    if int(meta.get("latent_dim", -1)) != model.cfg.latent_dim:
        raise InputError(
            f"the skills' metadata says latent_dim {meta.get('latent_dim')}, their weights "
            f"{model.cfg.latent_dim}",
            path=path,
        )
    return model, meta


def skills_release(meta: dict[str, Any], folder: str | os.PathLike[str]) -> ReferenceMotion:
    """The clips of the release the skills were distilled from, at the control rate."""
    release = meta.get("library_release", {})
    library, version = release.get("library"), release.get("version")
    if not library or not version or not Path(library).is_dir():
        raise InputError(f"the skills' library release is not found (library {library!r})", path=Path(folder))
    names = [str(e["name"]) for e in release.get("clips", [])] or None
    return ReferenceMotion.from_library(library, version=version, names=names)


def real_transitions(release: ReferenceMotion) -> torch.Tensor:
    """The AMP real data: transitions of the release the skills were distilled from."""
    return torch.from_numpy(reference_transitions(release))


@dataclass
class Trainer:
    cfg: WarmupConfig
    env: WarmupEnv
    alg: PPO
    disc: AmpDiscriminator
    disc_optimizer: torch.optim.Optimizer
    real: torch.Tensor
    disc_rng: torch.Generator


def build(cfg: WarmupConfig) -> Trainer:
    """The environment, PPO, the discriminator and the real data for a config (weights from the seed)."""
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    skills, meta = check_skills(cfg.skills)
    release = skills_release(meta, cfg.skills)
    real = real_transitions(release)
    disc = AmpDiscriminator(cfg.amp)
    env_cfg = dataclasses.replace(cfg.env, arena=dataclasses.replace(cfg.env.arena, seed=cfg.seed))
    env = WarmupEnv(
        None if env_cfg.joint_space else skills, disc, env_cfg, reference=release, opponent_skills=skills
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        alg = PPO.construct_algorithm(env.get_observations(), env, runner_dict(cfg.policy_ppo()), "cpu")
    logger.debug("%s", out.getvalue())
    disc_optimizer = torch.optim.Adam(disc.parameters(), lr=cfg.amp.learning_rate)
    return Trainer(cfg, env, alg, disc, disc_optimizer, real, torch.Generator().manual_seed(cfg.seed + 2))


def read_config(run_dir: str | os.PathLike[str]) -> WarmupConfig:
    """The :class:`WarmupConfig` saved in a warm-up run folder."""
    return read_run_config(run_dir, WarmupConfig, kind=RUN_KIND, label="warm-up")


def _save(run: Path, it: int, t: Trainer) -> Path:
    path = checkpoint_path(run, it)
    payload = {
        "iteration": it,
        "format": CHECKPOINT_FORMAT,
        "alg": t.alg.save(),
        "learning_rate": t.alg.learning_rate,
        "env": t.env.state_dict(),
        "disc": t.disc.state_dict(),
        "disc_optimizer": t.disc_optimizer.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "disc_rng": t.disc_rng.get_state(),
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    prune_checkpoints(run, keep_every=t.cfg.keep_every)
    return path


def _load(path: Path, t: Trainer) -> int:
    payload = torch.load(path, weights_only=False, map_location="cpu")
    if payload.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"not a warm-up checkpoint (format {payload.get('format')!r})", path=path)
    restore_ppo(t.alg, payload)
    t.env.load_state_dict(payload["env"])
    t.disc.load_state_dict(payload["disc"])
    t.disc_optimizer.load_state_dict(payload["disc_optimizer"])
    torch.set_rng_state(payload["torch_rng"])
    t.disc_rng.set_state(payload["disc_rng"])
    return int(payload["iteration"])


def warmup(
    cfg: WarmupConfig | None,
    run_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    iterations: int | None = None,
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Train (or continue training) a warm-up policy; returns the newest checkpoint.

    Raises:
        InputError: A new run would overwrite an existing one, a resumed run has no checkpoint, or the
            skills folder is not usable (see :func:`check_skills`).
    """
    run = Path(run_dir)
    resolved, newest = open_run(cfg, run, resume=resume, iterations=iterations, read_config=read_config)
    t = build(resolved)

    def config() -> dict[str, Any]:
        _, meta = load_skills(resolved.skills)
        return {
            "kind": RUN_KIND,
            "warmup": configio.to_dict(resolved),
            "skills": {
                k: meta.get(k) for k in ("latent_dim", "latent_kind", "library_release", "checkpoint")
            },
            "observations": {"actor": [["goal", 12], *[list(p) for p in PROPRIO_TERMS]]},
            "rsl_rl": runner_dict(resolved.policy_ppo()),
        }

    start, columns = begin_run(
        run, newest, load=lambda path: _load(path, t), config=config, columns=METRIC_COLUMNS
    )
    t.alg.train_mode()
    dt = resolved.env.arena.control_dt
    try:
        return run_iterations(
            run,
            start=start,
            iterations=resolved.iterations,
            save_every=resolved.save_every,
            iteration=lambda it: iteration(t, it),
            save=lambda it: _save(run, it, t),
            columns=columns,
            tag="warmup",
            plot=lambda: plot_learning_curve(run, control_dt=dt, panels=PANELS),
            on_iteration=on_iteration,
            last=newest,
        )
    finally:
        t.env.close()


def iteration(t: Trainer, it: int) -> dict[str, Any]:
    """One iteration: collect, PPO update, discriminator update; returns its metrics row."""
    cfg, env, alg = t.cfg, t.env, t.alg
    t0 = time.perf_counter()
    env.set_task_share(cfg.task_share(it))
    env.arena.set_start_distance(*cfg.start_distance(it))
    steps = cfg.ppo.num_steps_per_env
    fake, lengths, falls = [], [], []
    sums = dict.fromkeys(("reward", "task", "style", "facing", "approach", "fist", "hit", "distance"), 0.0)
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
            fake.append(env.last_transitions.copy())
            sums["reward"] += float(rewards.sum()) / env.env_cfg.arena.control_dt
            sums["task"] += float(env.last_terms["task"].sum())
            for term in ("style", "facing", "approach", "fist"):
                sums[term] += float(env.last_terms[term].sum())
            sums["hit"] += float((env.last_terms["hit"] > 0).sum())
            sums["distance"] += float(env.last_distance.sum())
            ended = env.last_ended
            lengths.append(ended.steps)
            falls.append(ended.down[:, 0])
        alg.compute_returns(obs)
    collect = time.perf_counter() - t0
    losses = alg.update()
    disc = fit_discriminator(t, torch.from_numpy(np.concatenate(fake)))
    n = steps * env.num_envs
    ended_len = np.concatenate(lengths)
    ended_fall = np.concatenate(falls)
    return {
        "iteration": it,
        "env_steps": it * n,
        "steps_per_s": n / collect,
        "task_share": env.task_share,
        "mean_reward": sums["reward"] / n,
        "task_reward": sums["task"] / n,
        "style_reward": sums["style"] / n,
        "facing_reward": sums["facing"] / n,
        "approach_reward": sums["approach"] / n,
        "fist_reward": sums["fist"] / n,
        "hit_steps": sums["hit"] / n,
        "distance": sums["distance"] / n,
        "start_high": env.arena.start_distance[1],
        "episode_length": float(ended_len.mean()) if ended_len.size else float("nan"),
        "falls": float(ended_fall.mean()) if ended_fall.size else float("nan"),
        "episodes": int(ended_len.size),
        "value_loss": float(losses.get("value", losses.get("value_function", float("nan")))),
        "surrogate_loss": float(losses.get("surrogate", float("nan"))),
        **disc,
        "action_std": float(alg.get_policy().output_std.detach().mean()),
        "policy_hash": policy_hash(alg),
        "iteration_s": time.perf_counter() - t0,
    }


def fit_discriminator(t: Trainer, fake: torch.Tensor) -> dict[str, float]:
    """Fit the discriminator to one rollout's transitions against as many real ones; mean figures."""
    cfg = t.cfg
    idx = torch.randint(0, t.real.shape[0], (fake.shape[0],), generator=t.disc_rng)
    real = t.real[idx]
    t.disc.train()
    t.disc.norm.update(torch.cat((real, fake)))
    size = fake.shape[0] // cfg.disc_mini_batches
    total, count = 0.0, 0
    for _ in range(cfg.disc_epochs):
        order = torch.randperm(fake.shape[0], generator=t.disc_rng)
        for b in range(cfg.disc_mini_batches):
            sel = order[b * size : (b + 1) * size]
            terms = t.disc.loss(real[sel], fake[sel])
            t.disc_optimizer.zero_grad()
            terms.total.backward()
            t.disc_optimizer.step()
            total += float(terms.total.detach())
            count += 1
    t.disc.eval()
    with torch.no_grad():
        return {
            "disc_loss": total / count,
            "disc_real": float(t.disc(real).mean()),
            "disc_fake": float(t.disc(fake).mean()),
        }
