"""Stage I trackers as the teachers of Stage II: which run labels which clip, and their actions.

The paper's teacher tracks the whole boxing data set. On these CPUs one tracker per clip is what trains
in time, so a distillation takes one or more tracker runs of either backend, and each clip of the
student's release is labelled by a run that was trained on it. Clips are matched by their content id
(the sha256 the library stores), not by name or library folder: a teacher trained on the same clip in
another library or release still covers it, and a clip that was re-retargeted under the same name does
not pass for the old one. A single multi-clip tracker is the same case with one run.

A teacher acts in the student's environment on the student's own states (DAgger): a CPU run's actor reads
the environment's actor observation, which is why all CPU teachers must share one observation layout
(it is also the encoder's input); an mjlab run's actor gets mjlab's observation built from the same state
(:class:`~robostriker.skills.tracker.mjlab_obs.MjlabPolicyAdapter`).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from robostriker.mocap.errors import InputError
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.evaluate import TrackerPlan, tracker_plan
from robostriker.skills.tracker.observations import ObservationLayout
from robostriker.skills.tracker.observations import layout as obs_layout

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Teacher:
    """One tracker run, ready to label.

    Attributes:
        run: The run folder.
        backend: ``"cpu"`` or ``"mjlab"``.
        plan: Its release, environment and policy (:func:`~robostriker.skills.tracker.evaluate.tracker_plan`).
        clips: ``{clip id: clip name}`` of the release clips it was trained on.
        layout: The actor's observation layout (CPU runs; None for mjlab runs, whose actor observes
            mjlab's own terms).
    """

    run: Path
    backend: str
    plan: TrackerPlan
    clips: dict[str, str]
    layout: ObservationLayout | None

    def describe(self) -> dict[str, object]:
        """What the distillation run records about this teacher."""
        return {
            "run": str(self.run.resolve()),
            "backend": self.backend,
            "checkpoint": str(self.plan.checkpoint),
            "clips": [{"id": i, "name": n} for i, n in sorted(self.clips.items(), key=lambda x: x[1])],
        }


def load_teacher(run_dir: str | os.PathLike[str]) -> Teacher:
    """A tracker run of either backend, checked against this toolkit's robot and observation layout.

    Raises:
        InputError: No such folder, not a tracker run, no checkpoint, or a run whose saved observation
            layout differs from the one this toolkit builds for its settings (another robot, or a run of
            an incompatible version).
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise InputError("no such teacher run folder", path=run)
    config_path = run / "config.json"
    if not config_path.is_file():
        raise InputError("not a tracker run folder (no config.json)", path=run)
    try:
        config = json.loads(config_path.read_text())
        kind = str(config.get("kind", "tracker"))
        backend = str(config.get("backend", "cpu"))
        clips = {str(e["id"]): str(e["name"]) for e in config["release"]["clips"]}
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(
            f"unreadable tracker run config: {type(exc).__name__}: {exc}", path=config_path
        ) from None
    if kind != "tracker":
        raise InputError(f"not a tracker run (a {kind} run): a teacher is a Stage I tracker run", path=run)
    plan = tracker_plan(run)
    layout = None
    if backend == "cpu":
        layout = obs_layout(
            num_joints=c.NUM_JOINTS,
            num_bodies=len(c.BODY_NAMES),
            horizon=plan.env.horizon,
            state_estimation=plan.env.state_estimation,
        )
        saved = config.get("observations", {}).get("actor")
        expected = layout.as_dict()["actor"]
        if saved != expected:
            raise InputError(
                f"teacher's actor observation layout does not match the G1's in this toolkit "
                f"(saved {_sizes(saved)}, expected {_sizes(expected)})",
                path=config_path,
            )
    return Teacher(run=run, backend=backend, plan=plan, clips=clips, layout=layout)


def _sizes(group: object) -> str:
    """A layout group as ``N values (term, term, ...)`` for error messages."""
    if not isinstance(group, list):
        return "none"
    try:
        return f"{sum(int(size) for _, size in group)} values in {len(group)} terms"
    except (TypeError, ValueError):
        return "an unreadable layout"


class TeacherSet:
    """The teachers of one distillation: which labels which clip, and their actions on a batch.

    Args:
        teachers: The loaded runs, in the order given.
        clip_ids: The student's release clips' ids, in the reference's clip order.
        clip_names: Their names, for messages.

    Raises:
        InputError: A clip no teacher was trained on (named), CPU teachers of different observation
            layouts, or an mjlab teacher beside CPU teachers whose environment is not mjlab's.
    """

    def __init__(
        self, teachers: Sequence[Teacher], *, clip_ids: Sequence[str], clip_names: Sequence[str]
    ) -> None:
        if not teachers:
            raise InputError("--teacher: expected at least one tracker run")
        self.teachers = tuple(teachers)
        owner = []
        for cid, name in zip(clip_ids, clip_names, strict=True):
            k = next((k for k, t in enumerate(self.teachers) if cid in t.clips), None)
            if k is None:
                covered = sorted({n for t in self.teachers for n in t.clips.values()})
                raise InputError(
                    f"clip {name!r} (id {cid[:12]}) is covered by no teacher; the teachers were trained on "
                    f"{', '.join(covered) or 'nothing'}"
                )
            owner.append(k)
        #: (C,) index of the teacher that labels each clip.
        self.clip_teacher = np.asarray(owner, dtype=np.int64)
        cpu = [t for t in self.teachers if t.backend == "cpu"]
        for t in cpu[1:]:
            if t.layout != cpu[0].layout:
                sizes = [u.layout.actor_dim if u.layout else 0 for u in (t, cpu[0])]
                raise InputError(
                    f"teacher {t.run} observes another actor layout than {cpu[0].run} ({sizes[0]} against "
                    f"{sizes[1]} values): distil from teachers of one layout"
                )
        self._modules: list[torch.nn.Module] = []

    def env_config(self) -> TrackingEnvConfig:
        """The environment the student learns in: the first CPU teacher's (its horizon, observation
        layout, reward and terminations), or the default (mjlab's task) where all teachers are mjlab runs."""
        cpu = [t for t in self.teachers if t.backend == "cpu"]
        return cpu[0].plan.env if cpu else TrackingEnvConfig()

    def bind(self, env: TrackingEnv) -> None:
        """Build every teacher's policy for ``env`` and check that each gives the G1's actions.

        Raises:
            InputError: A teacher that cannot act in ``env`` or gives another number of actions.
        """
        self._modules = []
        obs = env.get_observations()
        for t in self.teachers:
            try:
                module = t.plan.policy(env)
            except ValueError as exc:
                raise InputError(
                    f"teacher cannot act in the student's environment: {exc}", path=t.run
                ) from None
            with torch.inference_mode():
                out = module(obs)
            if tuple(out.shape) != (env.num_envs, c.NUM_JOINTS):
                raise InputError(
                    f"teacher's policy gives {tuple(out.shape)[1:]} actions, expected the G1's "
                    f"{c.NUM_JOINTS}",
                    path=t.run,
                )
            self._modules.append(module)

    @torch.inference_mode()
    def act(self, obs: TensorDict, clip: np.ndarray) -> torch.Tensor:
        """(N, 29) each environment's teacher's mean action on the current state.

        Args:
            obs: The environment's observation.
            clip: (N,) the clip each environment plays (indices into the release's clips).
        """
        if not self._modules:
            raise RuntimeError("bind() the teachers to the environment first")
        owner = torch.from_numpy(self.clip_teacher[clip])
        out: torch.Tensor | None = None
        for k, module in enumerate(self._modules):
            mask = owner == k
            if not bool(mask.any()):
                continue
            actions = module(obs).to(torch.float32)
            out = actions.clone() if out is None else torch.where(mask[:, None], actions, out)
        assert out is not None
        return out
