"""Evaluation of a trained tracker: success rates and tracking errors, per clip and overall.

Each clip is evaluated on its own batch of environments, in two ways, always with the policy's mean
action:

- **random starts**: every environment plays one episode from a uniformly random start time until the
  clip ends (or the 10 s limit), or an early termination ends it first. An episode is a success when no
  early termination happened. Starts near the clip's end make short, almost free successes, so this rate
  reads higher than the next one;
- **full clip**: episodes start at the clip's first frame and succeed when they reach its last frame
  without an early termination (the time limit is raised to the clip's length for them). Without domain
  randomisation every such episode is the same (the physics and the policy are deterministic), so one is
  played; with it, as many as the random-start episodes. The share of the clip reached before the episode
  ended is reported beside the rate.

Errors are averaged over every control step of every random-start episode, successful or not:

- root position error: distance of the root (pelvis) from the reference's, in the world [m];
- global body position error: mean over the 30 bodies of ``||p_b - p_b_ref||`` in the world [m];
- root-relative body position error: the same with both poses expressed in their own root frame [m];
- joint error: mean over the 29 joints of ``|q_j - q_j_ref|`` [rad];
- over mjlab's 14 tracked bodies (:data:`~.tracking.MJLAB_TRACKED_BODIES`) and over the
  end effectors (wrists and ankles): the global body position error, and mjlab's ``error_body_pos``, the
  distance from the reference carried onto the robot's torso by its heading and horizontal position
  (keeping the reference's height; :func:`~.tracking.anchor_aligned_reference`) [m].
  The 30-body figures count the pelvis, hip pitch and waist yaw links, whose root-relative error is always
  zero, and several links that sit almost on one another; these are the figures comparable with mjlab's
  and BeyondMimic's.

The terminations are the run's own unless ``termination_form`` asks for the other form, so that runs
trained with either can be scored alike. Domain randomisation (pushes included) is off unless asked for,
so that the figures measure tracking.

Runs of both training backends are evaluated here, in this toolkit's environment: an mjlab-trained actor
sees the observation of mjlab's task (:mod:`~.mjlab_obs`), so where a policy was trained
does not change how it is measured.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from robostriker.mocap.errors import InputError
from robostriker.skills.runlog import resolve_checkpoint
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.skills.tracker.sampling import AdaptiveSamplingConfig
from robostriker.skills.tracker.tracking import FORMS
from robostriker.skills.tracker.train import build_policy, read_config, run_backend

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClipEval:
    """Figures of one clip (or of all of them, ``name == "overall"``).

    Attributes:
        name: Clip name.
        episodes: Episodes run.
        success_rate: Share of episodes without early termination.
        body_pos_error_w: Mean global body position error [m].
        body_pos_error_rel: Mean root-relative body position error [m].
        joint_error: Mean absolute joint error [rad].
        mean_episode_s: Mean episode duration [s].
        root_pos_error_w: Mean root position error in the world [m]; with ``body_pos_error_rel`` it tells
            how much of the global error is the root's.
        tracked_pos_error_w: Mean global body position error over mjlab's 14 tracked bodies [m].
        tracked_pos_error_anchor: Mean body position error over the 14 bodies in mjlab's anchor-aligned
            frame (mjlab's ``error_body_pos``) [m].
        ee_pos_error_w: Mean global position error of the wrists and ankles [m].
        ee_pos_error_anchor: Mean position error of the wrists and ankles in the anchor-aligned frame [m].
        full_clip_episodes: Episodes played from the clip's first frame.
        full_clip_success_rate: Share of those that reached the clip's last frame without termination.
        full_clip_progress: Mean share of the clip those episodes played before they ended (1.0 when all
            of them reached the end).
    """

    name: str
    episodes: int
    success_rate: float
    body_pos_error_w: float
    body_pos_error_rel: float
    joint_error: float
    mean_episode_s: float
    root_pos_error_w: float
    tracked_pos_error_w: float
    tracked_pos_error_anchor: float
    ee_pos_error_w: float
    ee_pos_error_anchor: float
    full_clip_episodes: int
    full_clip_success_rate: float
    full_clip_progress: float


@dataclass(frozen=True)
class EvalResult:
    run: str
    checkpoint: str
    clips: tuple[ClipEval, ...]
    overall: ClipEval
    videos: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrackerPlan:
    """What a tracker run says about its release, its environment and its policy (for evaluation, and for
    Stage II, which distils it as a teacher).

    Attributes:
        library: Library folder.
        version: Library release.
        clips: The run's clips (empty: all of the release's, or those of ``tags``).
        tags: The run's clip tags.
        env: The run's environment settings (episode count, seed, randomisation and sampling are
            replaced by :func:`evaluate`).
        torch_threads: Threads of the network evaluation.
        checkpoint: The checkpoint evaluated.
        policy: Builds, for one environment, the module that maps its observation to actions.
    """

    library: str
    version: str
    clips: tuple[str, ...]
    tags: tuple[str, ...]
    env: TrackingEnvConfig
    torch_threads: int
    checkpoint: Path
    policy: Callable[[TrackingEnv], torch.nn.Module]


def _cpu_plan(run: Path, checkpoint: str | os.PathLike[str] | None) -> TrackerPlan:
    """A run of this toolkit's own trainer (:mod:`~.train`)."""
    cfg = read_config(run)
    checkpoint = resolve_checkpoint(run, checkpoint)
    actor, _ = build_policy(cfg, checkpoint)
    return TrackerPlan(
        library=cfg.library,
        version=cfg.version,
        clips=tuple(cfg.clips),
        tags=tuple(cfg.tags),
        env=cfg.env,
        torch_threads=cfg.torch_threads,
        checkpoint=Path(checkpoint),
        policy=lambda env: actor,
    )


def _mjlab_plan(run: Path, checkpoint: str | os.PathLike[str] | None) -> TrackerPlan:
    """A run of ``train tracker --backend mjlab``: its release clip, our default environment (mjlab's
    task has the same robot, gains, action scale and control period) and its actor behind
    :class:`~.mjlab_obs.MjlabPolicyAdapter`, which feeds it mjlab's observation."""
    from robostriker.skills.tracker.mjlab_obs import MjlabPolicyAdapter
    from robostriker.skills.tracker.mjlab_policy import load_actor

    loaded = load_actor(run, checkpoint=checkpoint)
    try:
        release = loaded.config["release"]
        library, version = str(release["library"]), str(release["version"])
        clips = tuple(str(c["name"]) for c in release["clips"])
    except (KeyError, TypeError) as exc:
        raise InputError(f"unreadable run config: no release {exc}", path=run / "config.json") from None
    return TrackerPlan(
        library=library,
        version=version,
        clips=clips,
        tags=(),
        env=TrackingEnvConfig(),
        # The CPU trainer's default: one thread is the robust choice on a shared CPU.
        torch_threads=1,
        checkpoint=loaded.checkpoint,
        policy=lambda env: MjlabPolicyAdapter(loaded.module, env, loaded.task),
    )


def tracker_plan(
    run_dir: str | os.PathLike[str], checkpoint: str | os.PathLike[str] | None = None
) -> TrackerPlan:
    """What a tracker run of either backend says about its release, its environment and its policy.

    Raises:
        InputError: Not a run folder, no checkpoint, or an unreadable config or checkpoint.
    """
    run = Path(run_dir)
    return _mjlab_plan(run, checkpoint) if run_backend(run) == "mjlab" else _cpu_plan(run, checkpoint)


def evaluate(
    run_dir: str | os.PathLike[str],
    *,
    clips: tuple[str, ...] | None = None,
    episodes: int = 64,
    checkpoint: str | os.PathLike[str] | None = None,
    randomize: bool = False,
    seed: int = 1,
    render_dir: str | os.PathLike[str] | None = None,
    termination_form: str | None = None,
) -> EvalResult:
    """Evaluate the newest (or the given) checkpoint of a run on its clips (or on ``clips``).

    The run may come from either backend (``config.json``'s ``"backend"``): a CPU run is evaluated in the
    environment it was trained in (its own settings), an mjlab run in this toolkit's default environment,
    its actor observing what mjlab's task would have shown it. Either way the figures are this module's.

    Args:
        run_dir: The run folder.
        clips: Clips to evaluate (default: the run's).
        episodes: Random-start episodes per clip (and full-clip episodes with ``randomize``).
        checkpoint: A checkpoint file (default: the run's newest).
        randomize: Keep the run's domain randomisation.
        seed: Seed of the start times and the randomisation.
        render_dir: Write one MP4 per clip here.
        termination_form: ``"mjlab"`` or ``"root"`` to score with that form of the early terminations
            (:class:`~.tracking.TerminationConfig`) instead of the run's own.

    Raises:
        InputError: Not a run folder, no checkpoint, or a library, release or clip that is not there.
        ValueError: Fewer than one episode, or an unknown termination form.
    """
    if episodes < 1:
        raise ValueError(f"episodes: expected at least 1, got {episodes}")
    if termination_form is not None and termination_form not in FORMS:
        raise ValueError(f"termination_form: expected one of {', '.join(FORMS)}, got {termination_form!r}")
    run = Path(run_dir)
    plan = tracker_plan(run, checkpoint)
    torch.set_num_threads(plan.torch_threads)
    reference = ReferenceMotion.from_library(
        plan.library,
        version=plan.version,
        names=clips or plan.clips or None,
        tags=None if clips else plan.tags or None,
    )
    termination = plan.env.termination
    if termination_form is not None:
        termination = dataclasses.replace(termination, form=termination_form)  # type: ignore[arg-type]
    env_cfg = dataclasses.replace(
        plan.env,
        num_envs=episodes,
        seed=seed,
        randomization=plan.env.randomization if randomize else DomainRandomizationConfig(enabled=False),
        sampling=AdaptiveSamplingConfig(enabled=False),
        termination=termination,
    )
    results = []
    videos = []
    steps: list[int] = []
    for c_idx, name in enumerate(reference.names):
        single = reference.single(c_idx)
        env = TrackingEnv(single, env_cfg)
        try:
            figures, trace = run_episodes(env, plan.policy(env))
        finally:
            env.close()
        figures.pop("tracking_return")
        full = full_clip_episodes(single, env_cfg, plan.policy, episodes=episodes if randomize else 1)
        fields: dict[str, Any] = {**figures, **full}
        results.append(ClipEval(name=name, episodes=episodes, **fields))
        steps.append(trace["steps"])
        if render_dir is not None:
            videos.append(str(render_trace(trace, single, Path(render_dir) / f"{name}.mp4")))
        logger.info(
            "%s: success %.2f (full clip %.2f), body error %.3f m",
            name,
            figures["success_rate"],
            full["full_clip_success_rate"],
            figures["body_pos_error_w"],
        )
    # Errors are averaged over control steps, so clips weigh by their steps; rates and durations by clip.
    weights = np.asarray(steps, dtype=float) / sum(steps)
    per_step = tuple(_FIGURES)
    per_clip = ("success_rate", "mean_episode_s", "full_clip_success_rate", "full_clip_progress")
    overall = ClipEval(
        name="overall",
        episodes=episodes * len(results),
        full_clip_episodes=sum(r.full_clip_episodes for r in results),
        **{f: float(np.dot(weights, [getattr(r, f) for r in results])) for f in per_step},
        **{f: float(np.mean([getattr(r, f) for r in results])) for f in per_clip},
    )
    return EvalResult(
        run=str(run),
        checkpoint=str(plan.checkpoint),
        clips=tuple(results),
        overall=overall,
        videos=tuple(videos),
    )


_FIGURES: dict[str, str] = {
    "body_pos_error_w": "body_pos_w",
    "body_pos_error_rel": "body_pos_rel",
    "joint_error": "joint",
    "root_pos_error_w": "root_pos_w",
    "tracked_pos_error_w": "tracked_pos_w",
    "tracked_pos_error_anchor": "tracked_pos_anchor",
    "ee_pos_error_w": "ee_pos_w",
    "ee_pos_error_anchor": "ee_pos_anchor",
}
"""The per-step error figures of :class:`ClipEval`, each the mean of one of the environment's
:func:`~.tracking.error_metrics`."""


def full_clip_episodes(
    reference: ReferenceMotion,
    env_cfg: TrackingEnvConfig,
    policy: Callable[[TrackingEnv], torch.nn.Module],
    *,
    episodes: int,
) -> dict[str, Any]:
    """Episodes from the first frame of a single-clip reference, each until the clip's last frame or an
    early termination.

    Args:
        reference: One clip.
        env_cfg: The evaluation's environment; its time limit is raised to the clip's length here, so
            that only the clip's end or a termination ends an episode.
        policy: Builds the actor for the environment.
        episodes: Episodes to play.

    Returns:
        ``full_clip_episodes``, ``full_clip_success_rate`` (share that reached the last frame without a
        termination) and ``full_clip_progress`` (mean share of the clip's steps played).
    """
    if reference.num_clips != 1:
        raise ValueError(f"reference: expected one clip, got {reference.num_clips}")
    steps = int(reference.lengths[0]) - 1
    dt = env_cfg.control_dt
    termination = dataclasses.replace(
        env_cfg.termination, episode_length_s=max(env_cfg.termination.episode_length_s, (steps + 1) * dt)
    )
    env = TrackingEnv(reference, dataclasses.replace(env_cfg, num_envs=episodes, termination=termination))
    try:
        zeros = np.zeros(episodes, dtype=np.int64)
        figures, _ = run_episodes(env, policy(env), starts=(zeros, zeros))
    finally:
        env.close()
    return {
        "full_clip_episodes": episodes,
        "full_clip_success_rate": figures["success_rate"],
        "full_clip_progress": figures["mean_episode_s"] / (steps * dt) if steps else 1.0,
    }


def run_episodes(
    env: TrackingEnv, actor: torch.nn.Module, *, starts: tuple[np.ndarray, np.ndarray] | None = None
) -> tuple[dict[str, float], dict[str, Any]]:
    """One episode per environment with the policy's mean action.

    Args:
        env: The environments; each plays one episode from its current state, or from ``starts``.
        actor: Maps the observation TensorDict to actions.
        starts: (clip indices, frame indices), one pair per environment.

    Returns:
        The figures of :class:`ClipEval` (plus ``tracking_return``, the mean over episodes of the summed
        tracking reward), and env 0's trajectory for rendering.
    """
    n = env.num_envs
    if starts is not None:
        env.restart(*starts)
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    length = np.zeros(n)
    returns = np.zeros(n)
    tracking_names = tuple(env.env_cfg.reward.terms)
    sums = dict.fromkeys(_FIGURES.values(), 0.0)
    count = 0
    qpos = [env.sim.state.qpos[0].copy()]
    frames = [int(env.frame[0])]
    recording = True
    obs = env.get_observations()
    for _ in range(int(env.max_episode_length) + 1):
        if not active.any():
            break
        with torch.inference_mode():
            actions = actor(obs)
        obs, _, _, _ = env.step(actions)
        for key in sums:
            sums[key] += float(env.last_errors[key][active].sum())
        returns[active] += sum((env.last_terms[k] for k in tracking_names), np.zeros(n))[active]
        count += int(active.sum())
        ended = env.ended
        first = active[ended.env_ids]
        ids = ended.env_ids[first]
        success[ids] = ended.success[first]
        length[ids] = ended.length[first]
        if recording:
            if 0 in ids:
                recording = False
            else:
                qpos.append(env.sim.state.qpos[0].copy())
                frames.append(int(env.frame[0]))
        active[ids] = False
    dt = env.env_cfg.control_dt
    figures = {
        "success_rate": float(success.mean()),
        "mean_episode_s": float(length.mean() * dt),
        **{name: sums[key] / max(count, 1) for name, key in _FIGURES.items()},
    }
    return figures | {"tracking_return": float(returns.mean())}, {
        "qpos": np.asarray(qpos),
        "frames": np.asarray(frames),
        "steps": count,
    }


def render_trace(trace: dict[str, Any], reference: ReferenceMotion, out: Path) -> Path:
    """An MP4 of env 0's episode: the policy's G1, with the reference's body origins as a ghost."""
    from robostriker.retarget.report.render import render_clip
    from robostriker.retarget.robot import g1_model
    from robostriker.retarget.robot.kinematics import clip_from_qpos

    qpos = trace["qpos"]
    ref_pos = reference.frames.body_pos_w[trace["frames"]]
    clip = clip_from_qpos(
        g1_model.load_model(scene=False),
        qpos,
        fps=reference.fps,
        contacts=np.zeros((len(qpos), 2), dtype=bool),
        human_names=tuple(reference.body_names),
        human_pos_w=ref_pos,
    )
    return render_clip(
        clip, out, human_offset=0.0, human_legend=("reference", "body origins: blue left, red right")
    )
