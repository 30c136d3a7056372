"""Stage II training: distil tracker teachers into the latent skill model by DAgger.

Each iteration collects ``steps_per_env`` control steps in every environment of the tracking environment
(:class:`~robostriker.skills.tracker.env.TrackingEnv`, its batched physics and adaptive start times),
then fits the model to what the teachers did:

- **acting**: in each environment and step the teacher's action is executed with probability ``beta``
  and the student's (the decoder at a code sampled from the encoder) otherwise. ``beta`` falls linearly
  from 1 at the first iteration to 0 after ``handover_iterations``: the student first learns on the
  teachers' own states, then on the states its own actions lead to (Ross et al., DAgger). With
  ``prior_share``, a fixed share of the environments lets the student act on codes sampled from its
  prior instead (the reference-free policy Stage III starts from), so the teachers label the states
  that policy drifts into as well; the loss is the same everywhere;
- **labelling**: the frozen teacher of each environment's clip labels every visited state with its mean
  action (:class:`~.teachers.TeacherSet`), whoever acted;
- **fitting**: ``epochs`` passes of ``mini_batches`` shuffled mini-batches over that rollout, on the loss
  of :meth:`~.model.LatentSkillModel.loss`, with Adam. As in rsl-rl-lib's ``Distillation``, each update
  fits the newest rollout only (no aggregated data set); its ``RolloutStorage`` holds the rollout, and its
  running normalisers the model's inputs. The learning rate falls on a half cosine over the run
  (``learning_rate`` to ``final_learning_rate``): with a constant rate the model kept moving with each
  new rollout, and checkpoints 50 iterations apart tracked a clip with 97% and 52% success.

A run folder is laid out as a tracker run's (``config.json`` with ``"kind": "distill"``, ``metrics.csv``,
``tb/``, ``learning_curve.png``, ``checkpoints/``), and its checkpoints hold everything that decides the
rest of the run (the model, the optimiser, the environments, the random states), so a run killed at any
moment and resumed repeats the next iteration bit for bit.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.errors import InputError
from robostriker.retarget.library.store import open_library
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills import configio
from robostriker.skills.curves import Panel, plot_learning_curve
from robostriker.skills.latent.model import LatentConfig, LatentSkillModel
from robostriker.skills.latent.teachers import TeacherSet, load_teacher
from robostriker.skills.runlog import (
    begin_run,
    checkpoint_path,
    checkpoints,
    open_run,
    prune_checkpoints,
    read_run_config,
    run_iterations,
)
from robostriker.skills.tracker.env import TrackingEnv
from robostriker.skills.tracker.observations import columns_of_kind
from robostriker.skills.tracker.reference import ReferenceMotion

logger = logging.getLogger(__name__)

CONFIG_FILE = "config.json"
RUN_KIND = "distill"
CHECKPOINT_FORMAT = "robostriker-distill-1"


@dataclass(frozen=True)
class DistillConfig:
    """A distillation run.

    Attributes:
        library: Motion library folder.
        version: Release whose clips the student learns (each must be covered by a teacher).
        teachers: Tracker run folders.
        clips: Clip names (all clips of the release when empty).
        tags: Clip tags (any of them; all clips when empty).
        iterations: Iterations in all (a resumed run continues up to this count).
        save_every: Iterations between checkpoints (the last iteration is always saved).
        keep_every: Checkpoints at multiples of this are kept; other old ones are pruned to the newest 3.
        num_envs: Environments stepped together.
        seed: Seed of everything random in the run.
        threads: Physics threads (default: the CPUs this process may use).
        torch_threads: Threads of the network evaluations and updates.
        randomize: Domain randomisation (None: the first CPU teacher's setting).
        steps_per_env: Control steps per environment per iteration.
        handover_iterations: Iterations over which ``beta`` (the share of teacher actions) falls from 1 to 0.
        prior_share: Share of the environments in which the student acts on codes sampled from the prior
            instead of the encoder (the policy that Stage III and the prior-only runs start from), so
            that the states that policy drifts into are labelled by the teachers too.
        epochs: Passes over each rollout.
        mini_batches: Mini-batches per pass.
        learning_rate: Adam's learning rate at the first iteration.
        final_learning_rate: Adam's learning rate at the last iteration; it falls from ``learning_rate``
            on a half cosine (equal values keep it constant).
        max_grad_norm: Gradient clipping norm.
        latent: The model.
    """

    library: str
    version: str
    teachers: tuple[str, ...]
    clips: tuple[str, ...] = ()
    tags: tuple[str, ...] = ()
    iterations: int = 1000
    save_every: int = 50
    keep_every: int = 500
    num_envs: int = 128
    seed: int = 0
    threads: int | None = None
    torch_threads: int = 1
    randomize: bool | None = None
    steps_per_env: int = 24
    handover_iterations: int = 100
    prior_share: float = 0.0
    epochs: int = 5
    mini_batches: int = 4
    learning_rate: float = 5e-4
    final_learning_rate: float = 5e-5
    max_grad_norm: float = 1.0
    latent: LatentConfig = field(default_factory=LatentConfig)

    def __post_init__(self) -> None:
        for name in (
            "iterations",
            "save_every",
            "keep_every",
            "num_envs",
            "steps_per_env",
            "epochs",
            "mini_batches",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected at least 1, got {getattr(self, name)}")
        if self.handover_iterations < 0:
            raise ValueError(
                f"handover_iterations: expected a non-negative count, got {self.handover_iterations}"
            )
        if not 0.0 <= self.prior_share <= 1.0:
            raise ValueError(f"prior_share: expected a share in [0, 1], got {self.prior_share}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected a positive rate, got {self.learning_rate}")
        if not 0 < self.final_learning_rate <= self.learning_rate:
            raise ValueError(
                f"final_learning_rate: expected a rate in (0, learning_rate = {self.learning_rate}], "
                f"got {self.final_learning_rate}"
            )

    def lr(self, iteration: int) -> float:
        """Adam's learning rate at an iteration (counted from 1): a half cosine from ``learning_rate`` at
        the first to ``final_learning_rate`` at the last of ``iterations``."""
        progress = min(max((iteration - 1) / max(self.iterations - 1, 1), 0.0), 1.0)
        weight = 0.5 * (1.0 + math.cos(math.pi * progress))
        return self.final_learning_rate + (self.learning_rate - self.final_learning_rate) * weight

    def beta(self, iteration: int) -> float:
        """The share of teacher actions at an iteration (counted from 1)."""
        if self.handover_iterations == 0:
            return 0.0
        return max(0.0, 1.0 - (iteration - 1) / self.handover_iterations)


METRIC_COLUMNS = (
    "iteration",
    "env_steps",
    "steps_per_s",
    "iteration_s",
    "beta",
    "learning_rate",
    "loss",
    "reconstruction",
    "kl",
    "student_action_error",
    "episode_length",
    "success",
    "episodes",
    "policy_hash",
)

PANELS = (
    Panel(
        (("reconstruction", "||a_teacher - a||^2"), ("student_action_error", "on the rollout")),
        "action error",
    ),
    Panel((("kl", "KL(encoder || prior)"),), "KL [nats]"),
    Panel((("success", "no early termination"), ("beta", "share of teacher actions")), "share", (0.0, 1.0)),
)


@dataclass
class Student:
    """Everything a distillation run trains and acts with."""

    cfg: DistillConfig
    env: TrackingEnv
    model: LatentSkillModel
    optimizer: torch.optim.Optimizer
    teachers: TeacherSet
    proprio_columns: torch.Tensor
    mix_rng: torch.Generator


def read_config(run_dir: str | os.PathLike[str]) -> DistillConfig:
    """The :class:`DistillConfig` saved in a distillation run folder."""
    return read_run_config(run_dir, DistillConfig, kind=RUN_KIND, label="distillation")


def build(cfg: DistillConfig) -> Student:
    """The environment, teachers and a freshly initialised model for a config.

    Raises:
        InputError: A missing or unreadable teacher run, a clip that no teacher covers, a teacher whose
            robot or observation layout does not match, or a library, release or clip that is not there.
    """
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    teachers = [load_teacher(t) for t in cfg.teachers]
    reference = ReferenceMotion.from_library(
        cfg.library, version=cfg.version, names=cfg.clips or None, tags=cfg.tags or None
    )
    entries = {e.name: e for e in open_library(cfg.library).release_info(cfg.version).entries}
    ids = [entries[n].id for n in reference.names]
    teacher_set = TeacherSet(teachers, clip_ids=ids, clip_names=reference.names)
    base = teacher_set.env_config()
    randomization = base.randomization
    if cfg.randomize is not None:
        randomization = dataclasses.replace(randomization, enabled=cfg.randomize)
    env_cfg = dataclasses.replace(
        base, num_envs=cfg.num_envs, seed=cfg.seed, threads=cfg.threads, randomization=randomization
    )
    env = TrackingEnv(reference, env_cfg)
    teacher_set.bind(env)
    columns = torch.from_numpy(columns_of_kind(env.layout.actor, "proprioception"))
    model = LatentSkillModel(
        encoder_obs_dim=env.layout.actor_dim,
        proprio_dim=int(columns.numel()),
        num_actions=c.NUM_JOINTS,
        cfg=cfg.latent,
    )
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate)
    mix_rng = torch.Generator().manual_seed(cfg.seed + 1)
    return Student(cfg, env, model, optimizer, teacher_set, columns, mix_rng)


def model_hash(model: torch.nn.Module) -> str:
    """Short sha256 of a model's weights and normaliser statistics."""
    h = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _run_config(s: Student, teachers: list[dict[str, object]]) -> dict[str, Any]:
    cfg = s.cfg
    release = open_library(cfg.library).release_info(cfg.version)
    entries = {e.name: e for e in release.entries}
    ref = s.env.reference
    return {
        "kind": RUN_KIND,
        "distill": configio.to_dict(cfg),
        "release": {
            "library": str(Path(cfg.library).resolve()),
            "version": cfg.version,
            "manifest_sha256": release.manifest_sha256,
            "clips": [
                {"name": n, "id": entries[n].id, "frames": int(k), "tags": list(entries[n].tags)}
                for n, k in zip(ref.names, ref.lengths, strict=True)
            ],
        },
        "teachers": teachers,
        "clip_teacher": {n: int(k) for n, k in zip(ref.names, s.teachers.clip_teacher, strict=True)},
        "env": configio.to_dict(s.env.env_cfg),
        "observations": {
            "encoder": s.env.layout.as_dict()["actor"],
            "proprio_columns": [int(i) for i in s.proprio_columns],
        },
    }


def _save_checkpoint(run: Path, it: int, s: Student) -> Path:
    path = checkpoint_path(run, it)
    payload = {
        "iteration": it,
        "format": CHECKPOINT_FORMAT,
        "model": s.model.state_dict(),
        "optimizer": s.optimizer.state_dict(),
        "env": s.env.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "mix_rng": s.mix_rng.get_state(),
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    prune_checkpoints(run, keep_every=s.cfg.keep_every)
    return path


def load_checkpoint(path: Path, s: Student | None, model: LatentSkillModel) -> int:
    """Restore a checkpoint into ``model`` (and, with ``s``, the whole run); returns its iteration."""
    try:
        payload = torch.load(path, weights_only=False, map_location="cpu")
        if payload.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"format {payload.get('format')!r}, expected {CHECKPOINT_FORMAT!r}")
        model.load_state_dict(payload["model"])
    except Exception as exc:  # torch raises many kinds of error for a file that is not a checkpoint
        raise InputError(f"not a distillation checkpoint: {type(exc).__name__}: {exc}", path=path) from None
    if s is not None:
        s.optimizer.load_state_dict(payload["optimizer"])
        s.env.load_state_dict(payload["env"])
        torch.set_rng_state(payload["torch_rng"])
        s.mix_rng.set_state(payload["mix_rng"])
    return int(payload["iteration"])


def distill(
    cfg: DistillConfig | None,
    run_dir: str | os.PathLike[str],
    *,
    resume: bool = False,
    iterations: int | None = None,
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Train (or continue training) a latent skill model; returns the newest checkpoint.

    Args:
        cfg: The run's config; ``None`` with ``resume`` reads it from the run folder.
        run_dir: The run folder.
        resume: Continue from the newest checkpoint in ``run_dir``.
        iterations: With ``resume``, a new total iteration count (default: the saved one).
        on_iteration: Called with each iteration's metrics row (progress display).

    Raises:
        InputError: A new run would overwrite an existing one, a resumed run has no checkpoint, or the
            teachers, library or clips are not usable (see :func:`build`).
    """
    run = Path(run_dir)
    resolved, newest = open_run(cfg, run, resume=resume, iterations=iterations, read_config=read_config)
    s = build(resolved)
    start, columns = begin_run(
        run,
        newest,
        load=lambda path: load_checkpoint(path, s, s.model),
        config=lambda: _run_config(s, [t.describe() for t in s.teachers.teachers]),
        columns=METRIC_COLUMNS,
    )
    storage = make_storage(s)
    try:
        return run_iterations(
            run,
            start=start,
            iterations=resolved.iterations,
            save_every=resolved.save_every,
            iteration=lambda it: iteration(s, storage, it),
            save=lambda it: _save_checkpoint(run, it, s),
            columns=columns,
            tag="distill",
            plot=lambda: plot_learning_curve(run, control_dt=s.env.env_cfg.control_dt, panels=PANELS),
            on_iteration=on_iteration,
            last=newest,
        )
    finally:
        s.env.close()


def make_storage(s: Student) -> RolloutStorage:
    """rsl-rl-lib's distillation storage for one rollout of the student's environment."""
    example = TensorDict({"actor": s.env.get_observations()["actor"]}, batch_size=[s.env.num_envs])
    return RolloutStorage("distillation", s.env.num_envs, s.cfg.steps_per_env, example, [c.NUM_JOINTS], "cpu")


def iteration(s: Student, storage: RolloutStorage, it: int) -> dict[str, Any]:
    """One DAgger iteration (collect, label, fit); returns its metrics row."""
    cfg, env = s.cfg, s.env
    t0 = time.perf_counter()
    beta = cfg.beta(it)
    lr = cfg.lr(it)
    for group in s.optimizer.param_groups:
        group["lr"] = lr
    rollout = collect(s, storage, beta=beta)
    seconds = time.perf_counter() - t0
    losses = fit(s, storage)
    storage.clear()
    n = cfg.steps_per_env * env.num_envs
    return {
        "iteration": it,
        "env_steps": it * n,
        "steps_per_s": n / seconds,
        "beta": beta,
        "learning_rate": lr,
        **losses,
        **rollout,
        "policy_hash": model_hash(s.model),
        "iteration_s": time.perf_counter() - t0,
    }


def collect(s: Student, storage: RolloutStorage, *, beta: float) -> dict[str, Any]:
    """Fill ``storage`` with one rollout: in each environment and step the teacher's action is executed
    with probability ``beta`` and the student's otherwise; every state is labelled by its teacher.

    Returns:
        The rollout's figures: the student's squared action error against the labels, and the length
        and success of the episodes that ended.
    """
    cfg, env, model = s.cfg, s.env, s.model
    lengths: list[np.ndarray] = []
    success: list[np.ndarray] = []
    student_error = 0.0
    obs = env.get_observations()
    # The first environments act on the prior's codes: a fixed set, so that their episodes are whole
    # prior-driven trajectories.
    from_prior = torch.arange(env.num_envs) < round(cfg.prior_share * env.num_envs)
    model.eval()
    with torch.inference_mode():
        for _ in range(cfg.steps_per_env):
            actor = obs["actor"]
            proprio = actor[:, s.proprio_columns]
            labels = s.teachers.act(obs, env.clip)
            student = model.act(actor, proprio, sample=True)
            if from_prior.any():
                prior_acts = model.act_from_prior(proprio[from_prior], sample=True)
                student[from_prior] = prior_acts
            teacher_acts = torch.rand(env.num_envs, generator=s.mix_rng) < beta
            actions = torch.where(teacher_acts[:, None], labels, student)
            student_error += float(((student - labels) ** 2).sum(-1).mean())
            transition = RolloutStorage.Transition()
            transition.observations = TensorDict({"actor": actor}, batch_size=[env.num_envs])
            transition.actions = actions
            transition.privileged_actions = labels
            obs, rewards, dones, _ = env.step(actions)
            transition.rewards = rewards
            transition.dones = dones
            storage.add_transition(transition)
            lengths.append(env.ended.length)
            success.append(env.ended.success)
    ended_len = np.concatenate(lengths)
    ended_ok = np.concatenate(success)
    return {
        "student_action_error": student_error / cfg.steps_per_env,
        "episode_length": float(ended_len.mean()) if ended_len.size else float("nan"),
        "success": float(ended_ok.mean()) if ended_ok.size else float("nan"),
        "episodes": int(ended_len.size),
    }


def fit(s: Student, storage: RolloutStorage) -> dict[str, float]:
    """The model fitted to one rollout: ``epochs`` passes of shuffled mini-batches; mean losses."""
    cfg, model = s.cfg, s.model
    assert storage.observations is not None and storage.privileged_actions is not None
    actor = storage.observations["actor"].flatten(0, 1)
    proprio = actor[:, s.proprio_columns]
    labels = storage.privileged_actions.flatten(0, 1)
    model.train()
    # The normalisers learn the rollout's statistics first, so the very first update already sees
    # normalised inputs.
    model.update_normalization(actor, proprio)
    total = {"loss": 0.0, "reconstruction": 0.0, "kl": 0.0}
    size = actor.shape[0] // cfg.mini_batches
    steps = 0
    for _ in range(cfg.epochs):
        order = torch.randperm(actor.shape[0])
        for b in range(cfg.mini_batches):
            idx = order[b * size : (b + 1) * size]
            terms = model.loss(actor[idx], proprio[idx], labels[idx])
            s.optimizer.zero_grad()
            terms.total.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
            s.optimizer.step()
            total["loss"] += float(terms.total.detach())
            total["reconstruction"] += float(terms.reconstruction.detach())
            total["kl"] += float(terms.kl.detach())
            steps += 1
    model.eval()
    return {k: v / steps for k, v in total.items()}


def load_student(
    run_dir: str | os.PathLike[str], checkpoint: str | os.PathLike[str] | None = None
) -> tuple[LatentSkillModel, dict[str, Any], Path]:
    """A distillation run's model (eval mode), its saved ``config.json`` and the checkpoint read.

    Raises:
        InputError: Not a distillation run, no checkpoint, or an unreadable one.
    """
    run = Path(run_dir)
    cfg = read_config(run)
    config = json.loads((run / CONFIG_FILE).read_text())
    if checkpoint is None:
        found = checkpoints(run)
        if not found:
            raise InputError("the run has no checkpoint yet", path=run)
        path = found[-1][1]
    else:
        path = Path(checkpoint)
    obs = config["observations"]
    model = LatentSkillModel(
        encoder_obs_dim=sum(int(size) for _, size in obs["encoder"]),
        proprio_dim=len(obs["proprio_columns"]),
        num_actions=c.NUM_JOINTS,
        cfg=cfg.latent,
    )
    load_checkpoint(path, None, model)
    return model.eval(), config, path
