"""Training the Stage I tracker with rsl-rl-lib's PPO, with checkpoints that resume bit for bit.

A run folder holds:

- ``config.json``: the resolved :class:`TrainConfig` and the library release it read (clip names, ids,
  manifest hash);
- ``metrics.csv``: one row per iteration (reward, episode length, success, losses, throughput, and a hash of
  the policy weights, which is how resumption is checked);
- ``tb/``: TensorBoard event files with the same figures;
- ``learning_curve.png``: reward, episode length and success over environment steps, redrawn at every
  checkpoint;
- ``checkpoints/model_<iteration>.pt``: the policy, critic and optimiser, and everything that decides the
  rest of the run: the environments' physics state, episode counters, samplers, and the numpy and torch
  random states. A run killed at any moment and resumed from its newest checkpoint therefore repeats the
  iterations after it exactly as the uninterrupted run would have run them.

Checkpoints and metrics rows are kept by :mod:`robostriker.skills.runlog`. The loop is rsl-rl's
``OnPolicyRunner.learn`` unrolled (act, step, record, compute returns, update), so that a checkpoint
can be cut between iterations and the run's own progress and metrics can be written.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel

from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.errors import InputError
from robostriker.retarget.library.store import open_library
from robostriker.skills import configio
from robostriker.skills.curves import plot_learning_curve
from robostriker.skills.ppo_config import PPOConfig, restore_ppo, runner_dict
from robostriker.skills.runlog import (
    begin_run,
    checkpoint_path,
    open_run,
    prune_checkpoints,
    run_iterations,
)
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.observations import ObservationLayout
from robostriker.skills.tracker.observations import layout as obs_layout
from robostriker.skills.tracker.reference import ReferenceMotion

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.json"


@dataclass(frozen=True)
class TrainConfig:
    """A tracker training run.

    Attributes:
        library: Motion library folder.
        version: Release to train on.
        clips: Clip names (all clips of the release when empty).
        tags: Clip tags (any of them; all clips when empty).
        iterations: PPO iterations in all (a resumed run continues up to this count).
        save_every: Iterations between checkpoints (the last iteration is always saved).
        keep_every: Checkpoints at multiples of this are kept; other old ones are pruned to the newest 3.
        torch_threads: Threads for the network updates.
        env: The environment.
        ppo: The PPO hyperparameters.
    """

    library: str
    version: str
    clips: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()
    iterations: int = 1000
    save_every: int = 50
    keep_every: int = 500
    torch_threads: int = 1
    env: TrackingEnvConfig = field(default_factory=TrackingEnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations: expected at least 1, got {self.iterations}")
        if self.save_every < 1:
            raise ValueError(f"save_every: expected at least 1, got {self.save_every}")


METRIC_COLUMNS = (
    "iteration",
    "env_steps",
    "steps_per_s",
    "iteration_s",
    "mean_reward",
    "tracking_reward",
    "episode_tracking_reward",
    "episode_length",
    "success",
    "episodes",
    "value_loss",
    "surrogate_loss",
    "entropy",
    "learning_rate",
    "action_std",
    "policy_hash",
)


def load_reference(cfg: TrainConfig) -> ReferenceMotion:
    return ReferenceMotion.from_library(
        cfg.library, version=cfg.version, names=cfg.clips or None, tags=cfg.tags or None
    )


def build(cfg: TrainConfig) -> tuple[TrackingEnv, PPO]:
    """The environment and rsl-rl's PPO for a config (weights freshly initialised from the seed)."""
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.env.seed)
    env = TrackingEnv(load_reference(cfg), cfg.env)
    # rsl-rl prints the networks on construction; that goes to the debug log instead of the terminal.
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        alg = PPO.construct_algorithm(env.get_observations(), env, runner_dict(cfg.ppo), "cpu")
    logger.debug("%s", out.getvalue())
    return env, alg


def build_policy(cfg: TrainConfig, checkpoint: Path) -> tuple[MLPModel, ObservationLayout]:
    """The actor of a checkpoint (rsl-rl's MLPModel, in eval mode) and the observation layout, without
    building any environment."""
    from tensordict import TensorDict

    from robostriker.retarget.robot import g1_constants as c

    layout = obs_layout(
        num_joints=c.NUM_JOINTS,
        num_bodies=len(c.BODY_NAMES),
        horizon=cfg.env.horizon,
        state_estimation=cfg.env.state_estimation,
    )
    dummy = TensorDict(
        {"actor": torch.zeros(1, layout.actor_dim), "critic": torch.zeros(1, layout.critic_dim)},
        batch_size=[1],
    )
    actor_cfg = dict(runner_dict(cfg.ppo)["actor"])
    actor_cfg.pop("class_name")
    actor = MLPModel(dummy, {"actor": ["actor"], "critic": ["critic"]}, "actor", c.NUM_JOINTS, **actor_cfg)
    payload = torch.load(checkpoint, weights_only=False, map_location="cpu")
    actor.load_state_dict(payload["alg"]["actor_state_dict"])
    return actor.eval(), layout


LEGACY_SETTINGS: dict[tuple[str, ...], Any] = {
    ("env", "reward", "form"): "root",
    ("env", "termination", "form"): "root",
}
"""Settings added after runs had been saved, by their path in ``config.json``'s ``"train"`` table, and the
value that reproduces what the toolkit did before they existed. A run saved without one of them is read
with that value, not with today's default, so ``--resume`` and ``eval tracker`` keep the run's own reward
and terminations."""


def _with_legacy_settings(train: Any) -> Any:
    """``train`` (a ``config.json`` ``"train"`` table) with the :data:`LEGACY_SETTINGS` it lacks filled in."""
    if not isinstance(train, dict):
        return train
    out = copy.deepcopy(train)
    for path, value in LEGACY_SETTINGS.items():
        table = out
        for key in path[:-1]:
            table = table.setdefault(key, {})
            if not isinstance(table, dict):
                break
        else:
            table.setdefault(path[-1], value)
    return out


def read_config(run_dir: str | os.PathLike[str]) -> TrainConfig:
    """The :class:`TrainConfig` saved in a run folder (older runs: see :data:`LEGACY_SETTINGS`)."""
    import json

    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise InputError("not a tracker run folder (no config.json)", path=Path(run_dir))
    try:
        data = json.loads(path.read_text())
        return configio.from_dict(TrainConfig, _with_legacy_settings(data["train"]))
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"unreadable run config: {exc}", path=path) from None


def run_backend(run_dir: str | os.PathLike[str]) -> str:
    """``"cpu"`` or ``"mjlab"``: which backend trained the run in a folder (from its config.json)."""
    import json

    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise InputError("not a tracker run folder (no config.json)", path=Path(run_dir))
    try:
        return str(json.loads(path.read_text()).get("backend", "cpu"))
    except ValueError as exc:
        raise InputError(f"unreadable run config: {exc}", path=path) from None


def policy_hash(alg: PPO) -> str:
    """Short sha256 of the actor's weights and normaliser statistics."""
    h = hashlib.sha256()
    for name, tensor in sorted(alg.get_policy().state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _release_info(cfg: TrainConfig, env: TrackingEnv) -> dict[str, Any]:
    library = open_library(cfg.library)
    release = library.release_info(cfg.version)
    entries = {e.name: e for e in release.entries}
    return {
        "library": str(Path(cfg.library).resolve()),
        "version": cfg.version,
        "manifest_sha256": release.manifest_sha256,
        "clips": [
            {"name": n, "id": entries[n].id, "frames": int(k)}
            for n, k in zip(env.reference.names, env.reference.lengths, strict=True)
        ],
    }


def _save_checkpoint(run_dir: Path, iteration: int, env: TrackingEnv, alg: PPO, cfg: TrainConfig) -> Path:
    path = checkpoint_path(run_dir, iteration)
    payload = {
        "iteration": iteration,
        "alg": alg.save(),
        "learning_rate": alg.learning_rate,
        "env": env.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "format": "robostriker-tracker-1",
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    prune_checkpoints(run_dir, keep_every=cfg.keep_every)
    return path


def load_checkpoint(path: Path, env: TrackingEnv | None, alg: PPO) -> int:
    """Restore a checkpoint into ``alg`` (and ``env`` when given); returns its iteration."""
    payload = torch.load(path, weights_only=False, map_location="cpu")
    restore_ppo(alg, payload)
    if env is not None:
        env.load_state_dict(payload["env"])
        torch.set_rng_state(payload["torch_rng"])
    return int(payload["iteration"])


def train(
    cfg: TrainConfig | None,
    run_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    iterations: int | None = None,
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Train (or continue training) a tracker; returns the newest checkpoint.

    Args:
        cfg: The run's config; ``None`` with ``resume`` reads it from the run folder.
        run_dir: The run folder.
        resume: Continue from the newest checkpoint in ``run_dir``.
        iterations: With ``resume``, a new total iteration count (default: the saved one).
        on_iteration: Called with each iteration's metrics row (progress display).

    Raises:
        InputError: A new run would overwrite an existing one, or a resumed run has no checkpoint.
    """
    run = Path(run_dir)
    resolved, newest = open_run(cfg, run, resume=resume, iterations=iterations, read_config=read_config)
    env, alg = build(resolved)

    def config() -> dict[str, Any]:
        return {
            "backend": "cpu",
            "train": configio.to_dict(resolved),
            "release": _release_info(resolved, env),
            "rsl_rl": runner_dict(resolved.ppo),
            "observations": env.layout.as_dict(),
        }

    start, columns = begin_run(
        run, newest, load=lambda path: load_checkpoint(path, env, alg), config=config, columns=METRIC_COLUMNS
    )
    steps = resolved.ppo.num_steps_per_env
    alg.train_mode()
    try:
        return run_iterations(
            run,
            start=start,
            iterations=resolved.iterations,
            save_every=resolved.save_every,
            iteration=lambda it: _iteration(env, alg, steps=steps, it=it),
            save=lambda it: _save_checkpoint(run, it, env, alg, resolved),
            columns=columns,
            tag="train",
            plot=lambda: plot_learning_curve(run, control_dt=resolved.env.control_dt),
            on_iteration=on_iteration,
            last=newest,
        )
    finally:
        env.close()


def _iteration(env: TrackingEnv, alg: PPO, *, steps: int, it: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    obs = env.get_observations()
    rewards_sum = 0.0
    tracking_sum = 0.0
    tracking_names = tuple(env.env_cfg.reward.terms)
    lengths: list[np.ndarray] = []
    success: list[np.ndarray] = []
    returns: list[np.ndarray] = []
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
            rewards_sum += float(rewards.sum())
            tracking_sum += float(sum(env.last_terms[k].sum() for k in tracking_names))
            lengths.append(env.ended.length)
            success.append(env.ended.success)
            returns.append(env.ended.tracking_return)
        alg.compute_returns(obs)
    collect = time.perf_counter() - t0
    losses = alg.update()
    ended_len = np.concatenate(lengths)
    ended_ok = np.concatenate(success)
    n = steps * env.num_envs
    return {
        "iteration": it,
        "env_steps": it * n,
        "steps_per_s": n / collect,
        "mean_reward": rewards_sum / n / env.env_cfg.control_dt,
        "tracking_reward": tracking_sum / n,
        "episode_tracking_reward": float(np.concatenate(returns).mean()) if ended_len.size else float("nan"),
        "episode_length": float(ended_len.mean()) if ended_len.size else float("nan"),
        "success": float(ended_ok.mean()) if ended_ok.size else float("nan"),
        "episodes": int(ended_len.size),
        "value_loss": float(losses.get("value", losses.get("value_function", float("nan")))),
        "surrogate_loss": float(losses.get("surrogate", float("nan"))),
        "entropy": float(losses.get("entropy", float("nan"))),
        "learning_rate": float(alg.learning_rate),
        "action_std": float(alg.get_policy().output_std.detach().mean()),
        "policy_hash": policy_hash(alg),
        # The whole iteration's wall time: on a CPU the update often costs more than the collection
        # that steps_per_s measures.
        "iteration_s": time.perf_counter() - t0,
    }


def summarize(rows: Sequence[dict[str, str]]) -> str:
    """One line about the newest iteration, for logs."""
    if not rows:
        return "no iterations yet"
    r = rows[-1]
    return f"iteration {r['iteration']}: reward {r['mean_reward']}, success {r['success']}"
