"""mjlab 1.6.0 as this toolkit drives it: its task ids and observations, and the training command line.

Nothing here imports mjlab (or torch); mjlab lives in an environment of its own (``make mjlab-env`` makes
``.venv-mjlab``), found by :func:`find_mjlab_python`. :mod:`~.mjlab_launch` builds run
folders around these commands.

Facts read from mjlab 1.6.0 (its sources, not its docs):

- Entry point ``python -m mjlab.scripts.train TASK [flags]`` (console script ``train``), parsed by tyro
  with Python syntax for collections and ``--flag True``/``False`` booleans. The motion is
  ``--env.commands.motion.motion-file``, the environment count ``--env.scene.num-envs`` (the task's own
  default is 1), and the agent's ``--agent.max-iterations`` (30 000 by default), ``--agent.seed``,
  ``--agent.save-interval``, ``--agent.logger`` (``wandb`` by default, which needs a login, so this backend
  asks for ``tensorboard``), ``--agent.experiment-name`` and ``--agent.run-name``; ``--log-root`` is the
  folder above the experiment.
- ``--gpu-ids [0, 1]`` (indices into ``CUDA_VISIBLE_DEVICES``), ``all`` or ``None`` (CPU). With two or more
  GPUs mjlab starts one worker per GPU itself through torchrunx (no torchrun needed), rank r seeded with
  seed + r; rank 0 writes the checkpoints.
- Resuming is ``--agent.resume True`` with ``--agent.load-run`` and ``--agent.load-checkpoint``, regular
  expressions matched against the run folders below ``<log root>/<experiment>`` and the files in the
  newest match.
- Control runs at 0.005 s x 4 = 0.02 s.
"""

from __future__ import annotations

import logging
import os
import re
import shlex
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from robostriker.mocap.errors import InputError

logger = logging.getLogger(__name__)

MJLAB_VERSION = "1.6.0"
"""The mjlab release whose flags, folders and checkpoints this module knows."""

TASK = "Mjlab-Tracking-Flat-Unitree-G1"
"""mjlab's G1 tracking task (the actor observes the reference anchor position and the base velocity)."""
TASK_NO_STATE_ESTIMATION = "Mjlab-Tracking-Flat-Unitree-G1-No-State-Estimation"
"""The same task for a robot without state estimation: those two actor terms are left out."""

ACTOR_OBSERVATIONS: dict[str, tuple[tuple[str, int], ...]] = {
    TASK: (
        ("command", 58),
        ("motion_anchor_pos_b", 3),
        ("motion_anchor_ori_b", 6),
        ("base_lin_vel", 3),
        ("base_ang_vel", 3),
        ("joint_pos", 29),
        ("joint_vel", 29),
        ("actions", 29),
    ),
    TASK_NO_STATE_ESTIMATION: (
        ("command", 58),
        ("motion_anchor_ori_b", 6),
        ("base_ang_vel", 3),
        ("joint_pos", 29),
        ("joint_vel", 29),
        ("actions", 29),
    ),
}
"""The actor's input, term by term in concatenation order, per task: the reference joint positions and
velocities (``command``, 2 x 29), the reference anchor (torso) position [m] and orientation (the first two
columns of its rotation matrix) in the robot's anchor frame, the IMU's linear [m/s] and angular [rad/s]
velocity, the joint positions relative to the default pose [rad], the joint velocities [rad/s] and the
previous action."""

CONTROL_DT = 0.02
"""Policy period of mjlab's G1 tracking task [s]: 4 physics steps of 0.005 s."""

EXPERIMENT = "g1_tracking"
"""The experiment folder name passed to mjlab (its own default for the task, stated explicitly)."""
PYTHON_ENV = "ROBOSTRIKER_MJLAB_PYTHON"
"""The Python of the mjlab environment (default: ``.venv-mjlab/bin/python`` in the repository or cwd)."""
TASK_ENV = "ROBOSTRIKER_MJLAB_TASK"
"""Which task to train (default :data:`TASK`)."""
GPUS_ENV = "ROBOSTRIKER_MJLAB_GPUS"
"""``all``, a comma-separated list of indices into ``CUDA_VISIBLE_DEVICES``, or ``cpu`` (default: mjlab's
own, the first visible GPU)."""
ARGS_ENV = "ROBOSTRIKER_MJLAB_ARGS"
"""Further mjlab flags, shell-quoted, appended last so that they win (e.g. ``--agent.logger wandb``)."""

_VENV = Path(".venv-mjlab") / "bin" / "python"
_MAKE_HINT = "run `make mjlab-env` in the robostriker repository (or set " + PYTHON_ENV + ")"


# -- Options and the command ---------------------------------------------------------------------------


@dataclass(frozen=True)
class MjlabOptions:
    """What the environment variables choose (see :func:`options_from_env`).

    Attributes:
        task: One of :data:`ACTOR_OBSERVATIONS`.
        gpus: ``None`` (mjlab's default), ``"all"``, ``"cpu"`` or indices such as ``"0,1"``.
        extra_args: Flags appended to mjlab's command line.
    """

    task: str = TASK
    gpus: str | None = None
    extra_args: tuple[str, ...] = ()


def options_from_env(
    env: Mapping[str, str] | None = None, *, base: MjlabOptions = MjlabOptions()
) -> MjlabOptions:
    """``base`` with what ``ROBOSTRIKER_MJLAB_TASK``, ``_GPUS`` and ``_ARGS`` set (those unset or empty
    keep ``base``'s value).

    Raises:
        InputError: An unknown task, a malformed GPU list or unbalanced quotes.
    """
    env = os.environ if env is None else env
    task = env.get(TASK_ENV) or base.task
    if task not in ACTOR_OBSERVATIONS:
        raise InputError(f"{TASK_ENV}: expected one of {', '.join(ACTOR_OBSERVATIONS)}; got {task!r}")
    gpus = env.get(GPUS_ENV) or base.gpus
    if gpus is not None:
        gpu_flag(gpus)
    extra = base.extra_args
    if env.get(ARGS_ENV):
        try:
            extra = tuple(shlex.split(env[ARGS_ENV]))
        except ValueError as exc:
            raise InputError(f"{ARGS_ENV}: expected shell-quoted mjlab flags ({exc})") from None
    return MjlabOptions(task=task, gpus=gpus, extra_args=extra)


def saved_options(config: Mapping[str, Any]) -> MjlabOptions:
    """The :class:`MjlabOptions` recorded in an mjlab run's config."""
    saved = config["mjlab"]
    return MjlabOptions(
        task=saved["task"], gpus=saved.get("gpus"), extra_args=tuple(saved.get("extra_args", ()))
    )


def gpu_flag(gpus: str) -> str:
    """mjlab's ``--gpu-ids`` value for ``all``, ``cpu`` or comma-separated indices (``"0,1"``: ``[0, 1]``).

    Raises:
        InputError: Anything else.
    """
    value = gpus.strip().lower()
    if value == "all":
        return "all"
    if value == "cpu":
        return "None"
    parts = [p.strip() for p in value.split(",")]
    if not parts or not all(p.isdigit() for p in parts):
        raise InputError(f"{GPUS_ENV}: expected 'all', 'cpu' or GPU indices such as '0,1'; got {gpus!r}")
    return "[" + ", ".join(str(int(p)) for p in parts) + "]"


@dataclass(frozen=True)
class MjlabLaunch:
    """One invocation of mjlab's training script.

    Attributes:
        python: The mjlab environment's interpreter.
        task: mjlab task id.
        motion_file: The motion ``.npz`` (absolute).
        log_root: ``RUN/logs`` (absolute); mjlab writes below ``<log_root>/g1_tracking/``.
        run_name: Suffix of mjlab's timestamped run folder (the clip name).
        envs: Environments per GPU.
        iterations: Iterations this launch runs (on top of the checkpoint's when resuming).
        seed: Seed (rank r of a multi-GPU run uses seed + r).
        save_every: Iterations between checkpoints.
        resume_from: A checkpoint ``RUN/logs/g1_tracking/<run>/model_<it>.pt`` to continue from.
        options: Task, GPUs and extra flags.
    """

    python: str
    task: str
    motion_file: Path
    log_root: Path
    run_name: str
    envs: int
    iterations: int
    seed: int
    save_every: int
    resume_from: Path | None = None
    options: MjlabOptions = MjlabOptions()


def mjlab_command(launch: MjlabLaunch) -> list[str]:
    """The argument vector that runs ``launch`` (a pure function: nothing is read or checked on disk)."""
    command = [
        launch.python,
        "-m",
        "mjlab.scripts.train",
        launch.task,
        "--env.commands.motion.motion-file",
        str(launch.motion_file),
        "--env.scene.num-envs",
        str(launch.envs),
        "--agent.max-iterations",
        str(launch.iterations),
        "--agent.seed",
        str(launch.seed),
        "--agent.save-interval",
        str(launch.save_every),
        "--agent.logger",
        "tensorboard",
        "--agent.experiment-name",
        EXPERIMENT,
        "--agent.run-name",
        launch.run_name,
        "--log-root",
        str(launch.log_root),
    ]
    if launch.options.gpus is not None:
        command += ["--gpu-ids", gpu_flag(launch.options.gpus)]
    if launch.resume_from is not None:
        # mjlab matches both names as regular expressions and takes the alphabetically last match, so
        # they are escaped and anchored: the new run's own (empty) folder must never be the one found.
        command += [
            "--agent.resume",
            "True",
            "--agent.load-run",
            f"^{re.escape(launch.resume_from.parent.name)}$",
            "--agent.load-checkpoint",
            f"^{re.escape(launch.resume_from.name)}$",
        ]
    return command + list(launch.options.extra_args)


# -- The mjlab environment -----------------------------------------------------------------------------


def repo_root() -> Path:
    """The folder above this package's stage folders (the repository root of an editable install)."""
    return Path(__file__).resolve().parents[1]


def find_mjlab_python(*, env: Mapping[str, str] | None = None, roots: Sequence[Path] | None = None) -> Path:
    """The mjlab environment's Python: ``$ROBOSTRIKER_MJLAB_PYTHON``, else ``.venv-mjlab/bin/python`` below
    one of ``roots`` (default: the repository root, then the working folder).

    Raises:
        RuntimeError: None is there (one line that says to run ``make mjlab-env``).
    """
    env = os.environ if env is None else env
    explicit = env.get(PYTHON_ENV)
    if explicit:
        # absolute() rather than resolve(): a venv's python is a symlink that must stay one, and mjlab runs
        # in the run folder, where a relative path would no longer point at it.
        path = Path(explicit).expanduser().absolute()
        if not (path.is_file() and os.access(path, os.X_OK)):
            raise RuntimeError(f"{PYTHON_ENV}={explicit} is not an executable Python; {_MAKE_HINT}")
        return path
    candidates = [r / _VENV for r in (roots if roots is not None else (repo_root(), Path.cwd()))]
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    where = " or ".join(str(p) for p in dict.fromkeys(candidates))
    raise RuntimeError(f"no mjlab environment ({where} does not exist); {_MAKE_HINT}")


def mjlab_version(python: str | os.PathLike[str]) -> str:
    """The mjlab version installed for ``python``, read from its metadata (mjlab itself is not imported).

    Raises:
        RuntimeError: ``python`` has no mjlab.
    """
    probe = "import importlib.metadata as m; print(m.version('mjlab'))"
    try:
        out = subprocess.run(
            [str(python), "-c", probe], capture_output=True, text=True, timeout=60, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise RuntimeError(f"cannot run {python}: {exc}; {_MAKE_HINT}") from None
    if out.returncode != 0:
        raise RuntimeError(f"{python} has no mjlab installed; {_MAKE_HINT}")
    version = out.stdout.strip()
    if version != MJLAB_VERSION:
        logger.warning("%s has mjlab %s; this toolkit was written against %s", python, version, MJLAB_VERSION)
    return version
