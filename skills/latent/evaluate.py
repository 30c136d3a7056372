"""Evaluation of a distilled latent skill model (``robostriker eval distill``).

Three parts:

- **student against teacher**, per clip and overall: both play one episode per environment from the
  same random start times, deterministically (the student at its encoder's mode), in the environment the
  student was trained in, without randomisation; the figures are the tracker evaluation's
  (:func:`~robostriker.skills.tracker.evaluate.run_episodes`): success, body position errors (30 bodies in the
  world, mjlab's 14 in its anchor frame) and joint error;
- **latent usage**: the encoder's codes (its modes) over every state the student visited, normalised
  onto the sphere (what the decoder reads). Per dimension, the variance of those codes across states, and
  the participation ratio ``(sum l)^2 / sum l^2`` of their covariance eigenvalues (the number of
  dimensions they really spread over). Since the prior also sees the state, codes can vary from state to
  state without telling the decoder anything the state does not: what the code adds is its difference
  from the prior's code at the same state. A dimension *carries information* where the variance of that
  difference exceeds :data:`ACTIVE_VARIANCE` (an "active unit" in the sense of Burda et al., measured on
  the sphere, where a uniform spread gives ``1/d`` per dimension). A posterior collapse (the encoder
  saying what the prior says) leaves no dimension active;
- **prior only**: no reference at all; every 20 ms the prior proposes a code from proprioception, and
  the decoder acts on it. Episodes start standing still in the default pose, or in random states of the
  release's clips, and last up to :attr:`DistillEvalConfig.prior_seconds`. A robot has *fallen* when a
  body other than the feet touches the floor or the pelvis drops below :data:`FALL_HEIGHT` (a foot's
  box on the floor, as in a heel strike or a toe-off, is no fall). Reported:
  the share of episodes that stayed up to the end, the mean time up, and the paper's base orientation
  stability ``BOS = E[exp(-||g_base - g_world||^2)]`` over the steps before a fall (1 upright, ``e^-2``
  lying flat).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from robostriker.mocap import rotations as rot
from robostriker.retarget.library.store import open_library
from robostriker.skills import configio
from robostriker.skills.latent.distill import load_student, read_config
from robostriker.skills.latent.model import LatentSkillModel, normalise
from robostriker.skills.latent.teachers import TeacherSet, load_teacher
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig, initial_state
from robostriker.skills.tracker.evaluate import render_trace, run_episodes
from robostriker.skills.tracker.observations import GRAVITY_W, TERM_KINDS, assemble, proprio_terms
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.skills.tracker.sampling import AdaptiveSamplingConfig
from robostriker.skills.tracker.sim import BatchedSim, tracking_model
from robostriker.skills.tracker.tracking import pd_targets

logger = logging.getLogger(__name__)

#: Variance across states of a normalised code's component above which that dimension carries information.
ACTIVE_VARIANCE = 1e-3

#: Pelvis height under which a robot counts as fallen in the prior-only runs [m].
FALL_HEIGHT = 0.35

#: The figures compared between student and teacher (keys of the tracker evaluation's figures).
COMPARED = ("success_rate", "body_pos_error_w", "tracked_pos_error_anchor", "joint_error", "mean_episode_s")


@dataclass(frozen=True)
class DistillEvalConfig:
    """Attributes:
    episodes: Episodes per clip for the comparison with the teacher.
    prior_episodes: Episodes per start kind in the prior-only runs.
    prior_seconds: Length of a prior-only episode [s].
    seed: Seed of the start times.
    checkpoint: A checkpoint file (default: the run's newest).
    render_dir: Write one MP4 per clip here: the student's first episode next to the reference.
    """

    episodes: int = 64
    prior_episodes: int = 64
    prior_seconds: float = 10.0
    seed: int = 1
    checkpoint: str | None = None
    render_dir: str | None = None

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.prior_episodes < 1:
            raise ValueError(
                f"episodes, prior_episodes: expected at least 1, got {self.episodes}, {self.prior_episodes}"
            )
        if not self.prior_seconds > 0:
            raise ValueError(f"prior_seconds: expected a positive duration [s], got {self.prior_seconds}")


@dataclass(frozen=True)
class ClipComparison:
    """One clip's figures (or the overall ones, ``name == "overall"``): student and teacher side by side,
    each a dict of :data:`COMPARED` (errors in m and rad, durations in s)."""

    name: str
    teacher_run: str
    student: dict[str, float]
    teacher: dict[str, float]
    steps: int


@dataclass(frozen=True)
class LatentUsage:
    """Attributes:
    variance: (d,) per-dimension variance of the normalised codes across the visited states.
    residual_variance: (d,) the same of the codes minus the prior's normalised codes at those states.
    active_dims: Dimensions whose residual variance exceeds :data:`ACTIVE_VARIANCE`.
    participation_ratio: Effective number of dimensions the codes spread over.
    states: States the figures were measured on.
    """

    variance: tuple[float, ...]
    residual_variance: tuple[float, ...]
    active_dims: int
    participation_ratio: float
    states: int


@dataclass(frozen=True)
class PriorOnlyRun:
    """Attributes:
    start: ``"standing"`` or ``"clip states"``.
    episodes: Episodes played.
    stayed_up: Share of episodes without a fall to the end.
    mean_up_s: Mean time before a fall (the episode length where none) [s].
    bos: Base orientation stability over the steps before a fall.
    """

    start: str
    episodes: int
    stayed_up: float
    mean_up_s: float
    bos: float


@dataclass(frozen=True)
class DistillEval:
    run: str
    checkpoint: str
    clips: tuple[ClipComparison, ...]
    overall: ClipComparison
    usage: LatentUsage
    prior: tuple[PriorOnlyRun, ...]
    videos: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class StudentPolicy(torch.nn.Module):
    """The student acting like a tracker policy: the decoder at the encoder's mode, from the env's actor
    observation; the normalised codes it used are recorded in :attr:`codes`."""

    def __init__(self, model: LatentSkillModel, proprio_columns: torch.Tensor) -> None:
        super().__init__()
        self.model = model
        self.columns = proprio_columns
        self.codes: list[torch.Tensor] = []
        self.prior_codes: list[torch.Tensor] = []

    def forward(self, obs: TensorDict) -> torch.Tensor:
        actor = obs["actor"]
        proprio = actor[:, self.columns]
        z = self.model.posterior(actor).mode()
        self.codes.append(normalise(z).detach())
        self.prior_codes.append(normalise(self.model.prior_dist(proprio).mode()).detach())
        return self.model.decode(proprio, z)


def latent_usage(codes: torch.Tensor, prior_codes: torch.Tensor) -> LatentUsage:
    """:class:`LatentUsage` of (M, d) normalised encoder codes and the prior's at the same states."""
    x = codes.double()
    variance = x.var(dim=0, unbiased=False)
    residual = (x - prior_codes.double()).var(dim=0, unbiased=False)
    eig = torch.linalg.eigvalsh(torch.cov(x.T)).clamp_min(0.0)
    ratio = float(eig.sum() ** 2 / (eig**2).sum()) if float(eig.sum()) > 0 else 0.0
    return LatentUsage(
        variance=tuple(float(v) for v in variance),
        residual_variance=tuple(float(v) for v in residual),
        active_dims=int((residual > ACTIVE_VARIANCE).sum()),
        participation_ratio=ratio,
        states=int(x.shape[0]),
    )


def proprio_layout(actor_layout: tuple[tuple[str, int], ...]) -> tuple[tuple[str, int], ...]:
    """The proprioception terms of an actor layout, in its order (the decoder's and prior's input)."""
    return tuple((n, k) for n, k in actor_layout if TERM_KINDS[n] == "proprioception")


@torch.inference_mode()
def prior_rollout(
    model: LatentSkillModel,
    env_cfg: TrackingEnvConfig,
    proprio_group: tuple[tuple[str, int], ...],
    qpos: np.ndarray,
    qvel: np.ndarray,
    *,
    seconds: float,
    sample: bool = True,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Play the decoder on codes from the prior alone, from the given (N, nq), (N, nv) states.

    Returns:
        (N,) whether each robot stayed up to the end, (N,) its time up [s], and BOS over the steps before
        the falls.
    """
    n = qpos.shape[0]
    sim = BatchedSim(n, model=tracking_model(env_cfg.scene), threads=env_cfg.threads)
    try:
        sim.set_state(np.arange(n), qpos, qvel)
        default = np.asarray(env_cfg.action.default_joint_pos)
        action = np.zeros((n, len(default)))
        up = np.ones(n, dtype=bool)
        steps_up = np.zeros(n)
        bos_sum, bos_count = 0.0, 0
        for _ in range(round(seconds / env_cfg.control_dt)):
            s = sim.state
            terms = proprio_terms(
                root_quat=s.qpos[:, 3:7],
                base_ang_vel_b=s.qvel[:, 3:6],
                joint_pos=s.qpos[:, 7:],
                joint_vel=s.qvel[:, 6:],
                default_joint_pos=default,
                prev_action=action,
            )
            proprio = torch.from_numpy(assemble(terms, proprio_group))
            action = model.act_from_prior(proprio, sample=sample).double().numpy()
            sim.step(pd_targets(action, env_cfg.action))
            sim.finish_gather()
            s = sim.state
            fallen = (s.fall_contacts > 0) | (s.qpos[:, 2] < FALL_HEIGHT)
            up &= ~fallen
            steps_up += up
            g_b = rot.rotate(rot.conj(s.qpos[:, 3:7]), np.broadcast_to(GRAVITY_W, (n, 3)))
            bos = np.exp(-np.sum((g_b - GRAVITY_W) ** 2, axis=1))
            bos_sum += float(bos[up].sum())
            bos_count += int(up.sum())
    finally:
        sim.close()
    return up, steps_up * env_cfg.control_dt, bos_sum / max(bos_count, 1)


def evaluate_distill(
    run_dir: str | os.PathLike[str], cfg: DistillEvalConfig = DistillEvalConfig()
) -> DistillEval:
    """Evaluate a distillation run (see the module docstring).

    Raises:
        InputError: Not a distillation run, no checkpoint, or a teacher run that is gone or changed.
    """
    run = Path(run_dir)
    dcfg = read_config(run)
    model, config, checkpoint = load_student(run, cfg.checkpoint)
    torch.set_num_threads(dcfg.torch_threads)
    reference = ReferenceMotion.from_library(
        dcfg.library, version=dcfg.version, names=dcfg.clips or None, tags=dcfg.tags or None
    )
    entries = {e.name: e for e in open_library(dcfg.library).release_info(dcfg.version).entries}
    teachers = TeacherSet(
        [load_teacher(t["run"]) for t in config["teachers"]],
        clip_ids=[entries[n].id for n in reference.names],
        clip_names=reference.names,
    )
    env_cfg = dataclasses.replace(
        configio.from_dict(TrackingEnvConfig, config["env"], where="config.env"),
        num_envs=cfg.episodes,
        seed=cfg.seed,
        randomization=DomainRandomizationConfig(enabled=False),
        sampling=AdaptiveSamplingConfig(enabled=False),
    )
    columns = torch.as_tensor(config["observations"]["proprio_columns"], dtype=torch.int64)
    rng = np.random.default_rng(cfg.seed)
    clips = []
    videos: list[str] = []
    codes: list[torch.Tensor] = []
    prior_codes: list[torch.Tensor] = []
    for c_idx, name in enumerate(reference.names):
        single = reference.single(c_idx)
        starts = (
            np.zeros(cfg.episodes, np.int64),
            rng.integers(0, max(int(single.lengths[0]) - 1, 1), size=cfg.episodes),
        )
        teacher = teachers.teachers[int(teachers.clip_teacher[c_idx])]
        env = TrackingEnv(single, env_cfg)
        try:
            student = StudentPolicy(model, columns)
            s_fig, trace = run_episodes(env, student, starts=starts)
            t_fig, _ = run_episodes(env, teacher.plan.policy(env), starts=starts)
        finally:
            env.close()
        codes.extend(student.codes)
        prior_codes.extend(student.prior_codes)
        if cfg.render_dir is not None:
            videos.append(str(render_trace(trace, single, Path(cfg.render_dir) / f"{name}.mp4")))
        clips.append(
            ClipComparison(
                name=name,
                teacher_run=str(teacher.run),
                student={k: s_fig[k] for k in COMPARED},
                teacher={k: t_fig[k] for k in COMPARED},
                steps=int(trace["steps"]),
            )
        )
        logger.info(
            "%s: success %.2f (teacher %.2f), body error %.3f m (teacher %.3f m)",
            name,
            s_fig["success_rate"],
            t_fig["success_rate"],
            s_fig["body_pos_error_w"],
            t_fig["body_pos_error_w"],
        )
    overall = _overall(clips)
    usage = latent_usage(torch.cat(codes), torch.cat(prior_codes))
    group = proprio_layout(tuple((str(n), int(k)) for n, k in config["observations"]["encoder"]))
    prior = _prior_runs(model, env_cfg, group, reference, cfg, rng)
    return DistillEval(str(run), str(checkpoint), tuple(clips), overall, usage, prior, tuple(videos))


def _overall(clips: list[ClipComparison]) -> ClipComparison:
    """Errors weighted by control steps, rates and durations by clip, as the tracker evaluation does."""
    w = np.asarray([c.steps for c in clips], dtype=float)
    w = w / w.sum()
    per_clip = ("success_rate", "mean_episode_s")

    def mix(side: str) -> dict[str, float]:
        vals = {k: np.asarray([getattr(c, side)[k] for c in clips]) for k in COMPARED}
        return {k: float(v.mean() if k in per_clip else np.dot(w, v)) for k, v in vals.items()}

    return ClipComparison("overall", "", mix("student"), mix("teacher"), int(sum(c.steps for c in clips)))


def _prior_runs(
    model: LatentSkillModel,
    env_cfg: TrackingEnvConfig,
    group: tuple[tuple[str, int], ...],
    reference: ReferenceMotion,
    cfg: DistillEvalConfig,
    rng: np.random.Generator,
) -> tuple[PriorOnlyRun, ...]:
    from robostriker.retarget.robot import g1_model

    n = cfg.prior_episodes
    standing = (np.tile(g1_model.default_qpos(), (n, 1)), np.zeros((n, g1_model.NQ - 1)))
    clip = rng.integers(0, len(reference.names), size=n)
    frame = rng.integers(0, np.maximum(reference.lengths[clip] - 1, 1))
    from_clips = initial_state(reference.state(clip, frame))
    out = []
    for start, (qpos, qvel) in (("standing", standing), ("clip states", from_clips)):
        up, time_up, bos = prior_rollout(model, env_cfg, group, qpos, qvel, seconds=cfg.prior_seconds)
        out.append(PriorOnlyRun(start, n, float(up.mean()), float(time_up.mean()), bos))
        logger.info(
            "prior only from %s: %.0f%% up for %.0f s, BOS %.3f",
            start,
            100 * up.mean(),
            cfg.prior_seconds,
            bos,
        )
    return tuple(out)
