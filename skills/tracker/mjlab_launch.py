"""``train tracker --backend mjlab``: train the Stage I tracker at GPU scale with mjlab 1.6.0.

mjlab pins its own MuJoCo, MuJoCo Warp and rsl-rl-lib (5.4.2), so it lives in an environment of its own
(``make mjlab-env`` makes ``.venv-mjlab``) and this module builds its run folders: it exports the chosen
release clip to mjlab's motion format, writes the run's ``config.json`` and runs mjlab's training script as
a subprocess. Nothing here imports mjlab (or torch); :mod:`~.mjlab_policy` reads the
checkpoints it leaves.

A run folder of this backend holds:

- ``config.json``: ``"backend": "mjlab"``, the library release (path, version, manifest hash, clip name and
  id), the mjlab task, the training settings, this command line and the exact mjlab command;
- ``motions/<clip>.npz``: the clip at 50 Hz in mjlab's format
  (:mod:`~robostriker.retarget.formats.mjlab_motion`);
- ``logs/g1_tracking/<YYYY-mm-dd_HH-MM-SS>_<clip>/``: mjlab's run (one per launch; a resumed run adds a
  folder): rsl-rl checkpoints ``model_<iteration>.pt``, ``params/env.yaml`` and ``params/agent.yaml``,
  TensorBoard events, and mjlab's own ONNX export ``<folder>.onnx`` (rewritten at every checkpoint; its
  inputs are ``obs`` and ``time_step`` and it bundles the reference motion, unlike this toolkit's export);
- ``mjlab.log``: everything mjlab printed, all launches appended.

Facts read from mjlab 1.6.0 and rsl-rl-lib 5.4.2 (their sources, not their docs; the command line's are in
:mod:`~.mjlab_command`):

- Resuming is ``--agent.resume True`` with ``--agent.load-run`` and ``--agent.load-checkpoint``, regular
  expressions matched against the run folders below ``<log root>/<experiment>`` and the files in the
  newest match. The loaded run continues in a new timestamped folder, with ``max-iterations`` more
  iterations on top of the checkpoint's, numbered from the checkpoint's own number on.
- rsl-rl numbers iterations from 0 and saves ``model_<it>.pt`` when ``it % save_interval == 0`` and after
  the last one, so a fresh run of N iterations ends with ``model_<N-1>.pt`` (see :func:`iterations_done`
  for resumed runs).
- mjlab's motion loader reads the arrays of :mod:`~robostriker.retarget.formats.mjlab_motion` but not
  ``fps``: it takes one row per control step, which is why the clip is written at 50 Hz.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import re
import shlex
import signal
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from robostriker.mocap.atomic import atomic_write
from robostriker.mocap.errors import InputError
from robostriker.skills.tracker.mjlab_command import (
    ACTOR_OBSERVATIONS,
    EXPERIMENT,
    MJLAB_VERSION,
    TASK_ENV,
    TASK_NO_STATE_ESTIMATION,
    MjlabLaunch,
    MjlabOptions,
    find_mjlab_python,
    mjlab_command,
    mjlab_version,
    options_from_env,
    saved_options,
)

if TYPE_CHECKING:
    from robostriker.retarget.library.store import Entry, Release

logger = logging.getLogger(__name__)

LOG_DIR = "logs"
MOTIONS_DIR = "motions"
LOG_FILE = "mjlab.log"
CONFIG_FILE = "config.json"
DEFAULT_ITERATIONS = 1000
"""Iterations of a new run when ``--iterations`` is not given (the CLI's documented default)."""

_CHECKPOINT = re.compile(r"^model_(\d+)\.pt$")


# -- Run folders ---------------------------------------------------------------------------------------


def checkpoints(run_dir: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """(iteration, path) of every mjlab checkpoint of a run folder, oldest first (over all its launches;
    at equal iterations the later launch's comes last)."""
    experiment = Path(run_dir) / LOG_DIR / EXPERIMENT
    found = []
    for path in experiment.glob("*/model_*.pt"):
        if m := _CHECKPOINT.match(path.name):
            found.append((int(m.group(1)), path.parent.name, path))
    return [(it, path) for it, _, path in sorted(found)]


def iterations_done(run_dir: str | os.PathLike[str]) -> int:
    """PPO iterations behind a run's newest checkpoint, over all its launches.

    rsl-rl numbers a fresh launch's iterations from 0, so its ``model_<k>.pt`` comes after k + 1 of them;
    a resumed launch numbers its first iteration with the loaded checkpoint's own number k, so each launch
    after the first adds one iteration to what the numbers say. Every resume starts from the newest
    checkpoint, so the launches that saved any checkpoint form one chain, and the count is the newest
    number plus the number of those launches.
    """
    found = checkpoints(run_dir)
    if not found:
        return 0
    return found[-1][0] + len({path.parent for _, path in found})


def read_run_config(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``config.json`` of an mjlab run folder.

    Raises:
        InputError: No config, an unreadable one, or a run of another backend.
    """
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise InputError("not a tracker run folder (no config.json)", path=Path(run_dir))
    try:
        config = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"unreadable run config: {exc}", path=path) from None
    if not isinstance(config, dict) or config.get("backend") != "mjlab":
        backend = config.get("backend", "cpu") if isinstance(config, dict) else "?"
        raise InputError(f"expected an mjlab run (backend 'mjlab'), got backend {backend!r}", path=path)
    return config


def select_clip(
    library: str | os.PathLike[str], version: str, *, clips: Sequence[str] = (), tags: Sequence[str] = ()
) -> tuple[Entry, Path, Release]:
    """The one release clip a run trains on: ``(entry, clip path, release)``.

    mjlab's tracking task loads a single motion file, so a selection of several clips is refused rather
    than silently cut down; one run folder per clip trains them all.

    Raises:
        InputError: No such library, release or clip, an empty selection, or more than one clip.
    """
    from robostriker.retarget.library.store import open_library

    lib = open_library(library)
    release = lib.release_info(version)
    chosen = lib.clips(version=version, names=list(clips) or None, tags=list(tags) or None)
    if not chosen:
        raise InputError(
            f"no clip of release {version} matches --clips {' '.join(clips) or '(all)'} "
            f"--tags {' '.join(tags) or '(any)'}",
            path=lib.root,
        )
    if len(chosen) > 1:
        names = ", ".join(e.name for e, _ in chosen)
        raise InputError(
            f"--backend mjlab trains on one motion (mjlab's tracking task loads a single file), but the "
            f"selection has {len(chosen)} clips ({names}); pick one with --clips NAME (one run folder "
            "per clip)",
            path=lib.root,
        )
    entry, path = chosen[0]
    return entry, path, release


def export_motion(clip_path: Path, run_dir: Path, name: str) -> tuple[Path, int]:
    """Write the clip at ``clip_path`` to ``RUN/motions/<name>.npz`` in mjlab's format at 50 Hz;
    returns the path and its frame count."""
    import numpy as np

    from robostriker.retarget.clip import load_clip
    from robostriker.retarget.formats.export import export_clip

    out = export_clip(load_clip(clip_path), "mjlab", run_dir / MOTIONS_DIR / f"{name}.npz", fps=None)
    with np.load(out) as z:
        frames = int(z["joint_pos"].shape[0])
    return out, frames


def _write_config(run_dir: Path, config: Mapping[str, Any]) -> None:
    atomic_write(run_dir / CONFIG_FILE, json.dumps(config, indent=2, sort_keys=True) + "\n")


def prepare_run(
    run_dir: str | os.PathLike[str],
    *,
    library: str | os.PathLike[str],
    version: str,
    clips: Sequence[str] = (),
    tags: Sequence[str] = (),
    envs: int,
    iterations: int,
    seed: int,
    save_every: int,
    python: str | os.PathLike[str],
    options: MjlabOptions = MjlabOptions(),
    command_line: str = "",
) -> tuple[dict[str, Any], MjlabLaunch]:
    """Export the release clip to ``RUN/motions`` and write ``RUN/config.json`` for a new mjlab run.

    Returns:
        The config written and the launch that trains it.

    Raises:
        InputError: A run already exists there, or the library, release or clip selection is wrong.
    """
    run = Path(run_dir).resolve()
    if (run / CONFIG_FILE).exists():
        raise InputError("a run already exists here; continue it with --resume or pick another -o", path=run)
    for flag, value in (("--envs", envs), ("--iterations", iterations), ("--save-every", save_every)):
        if value < 1:
            raise InputError(f"{flag}: expected a positive count, got {value}")
    entry, clip_path, release = select_clip(library, version, clips=clips, tags=tags)
    motion, frames = export_motion(clip_path, run, entry.name)
    launch = MjlabLaunch(
        python=str(python),
        task=options.task,
        motion_file=motion,
        log_root=run / LOG_DIR,
        run_name=entry.name,
        envs=envs,
        iterations=iterations,
        seed=seed,
        save_every=save_every,
        options=options,
    )
    config = {
        "backend": "mjlab",
        "release": {
            "library": str(Path(library).resolve()),
            "version": version,
            "manifest_sha256": release.manifest_sha256,
            "clips": [{"name": entry.name, "id": entry.id, "frames": frames}],
        },
        "mjlab": {
            "version": MJLAB_VERSION,
            "task": options.task,
            "experiment": EXPERIMENT,
            "motion_file": str(motion.relative_to(run)),
            "gpus": options.gpus,
            "extra_args": list(options.extra_args),
        },
        "train": {"envs": envs, "iterations": iterations, "seed": seed, "save_every": save_every},
        "observations": {"actor": [list(t) for t in ACTOR_OBSERVATIONS[options.task]]},
        "command_line": command_line,
        "mjlab_command": shlex.join(mjlab_command(launch)),
    }
    _write_config(run, config)
    return config, launch


def resume_launch(
    run_dir: str | os.PathLike[str],
    *,
    python: str | os.PathLike[str],
    iterations: int | None = None,
    options: MjlabOptions | None = None,
    command_line: str = "",
) -> MjlabLaunch:
    """The launch that continues an mjlab run from its newest checkpoint, recorded in its config.

    ``iterations`` is the run's new total (default: the saved one), ``options`` the GPUs and extra flags
    (default: the saved ones; the task cannot change). Without a checkpoint yet (the first launch failed
    before saving one) the run starts over with its saved settings.

    Raises:
        InputError: Not an mjlab run, its motion file is gone, or it has done its iterations already.
    """
    run = Path(run_dir).resolve()
    config = read_run_config(run)
    train, saved = config["train"], config["mjlab"]
    motion = run / saved["motion_file"]
    if not motion.is_file():
        raise InputError("the run's motion file is missing", path=motion)
    total = int(iterations if iterations is not None else train["iterations"])
    found = checkpoints(run)
    done = iterations_done(run)
    if total - done < 1:
        raise InputError(
            f"the run is already complete ({done} of {total} iterations); raise --iterations to continue it",
            path=run,
        )
    if options is None:
        options = saved_options(config)
    elif options.task != saved["task"]:
        raise InputError(f"{TASK_ENV}: the run trains {saved['task']}, not {options.task}", path=run)
    launch = MjlabLaunch(
        python=str(python),
        task=saved["task"],
        motion_file=motion,
        log_root=run / LOG_DIR,
        run_name=config["release"]["clips"][0]["name"],
        envs=int(train["envs"]),
        iterations=total - done,
        seed=int(train["seed"]),
        save_every=int(train["save_every"]),
        resume_from=found[-1][1] if found else None,
        options=options,
    )
    config["train"] = {**train, "iterations": total}
    config.setdefault("resumes", []).append(
        {
            "command_line": command_line,
            "checkpoint": str(launch.resume_from.relative_to(run)) if launch.resume_from else None,
            "mjlab_command": shlex.join(mjlab_command(launch)),
        }
    )
    _write_config(run, config)
    if launch.resume_from is None:
        logger.warning("%s has no checkpoint yet: training starts over with the saved settings", run)
    return launch


def run_logged(command: Sequence[str], *, cwd: Path, log_path: Path) -> int:
    """Run ``command`` in ``cwd``, copying its output to stderr and appending it to ``log_path``; returns
    its exit status.

    The log is a stream appended line by line (not an atomic write): a crash keeps what mjlab had said,
    which is what one wants to read afterwards.
    """
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a", encoding="utf-8") as log:
        log.write(f"$ {shlex.join(command)}\n")
        log.flush()
        proc = subprocess.Popen(
            list(command), cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                sys.stderr.write(line)
                log.write(line)
            return proc.wait()
        except KeyboardInterrupt:
            # A Ctrl-C in the terminal reaches mjlab too; a signal sent to this process alone is passed
            # on, and mjlab gets time to finish writing a checkpoint before it is killed.
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise


class TrackerCommand(Protocol):
    """What :func:`launch_from_cli` reads of the CLI's ``train tracker`` command (a dataclass there).

    A protocol rather than the CLI's class, so that this module does not import the CLI; read-only
    members, since the command is frozen.
    """

    __dataclass_fields__: ClassVar[dict[str, Any]]

    @property
    def library(self) -> Path | None: ...
    @property
    def version(self) -> str | None: ...
    @property
    def clips(self) -> tuple[str, ...]: ...
    @property
    def tags(self) -> tuple[str, ...]: ...
    @property
    def out(self) -> Path | None: ...
    @property
    def envs(self) -> int: ...
    @property
    def iterations(self) -> int | None: ...
    @property
    def seed(self) -> int: ...
    @property
    def threads(self) -> int | None: ...
    @property
    def save_every(self) -> int: ...
    @property
    def randomize(self) -> bool: ...
    @property
    def state_estimation(self) -> bool: ...
    @property
    def resume(self) -> Path | None: ...


def launch_from_cli(cmd: TrackerCommand) -> int:
    """``robostriker train tracker --backend mjlab``: prepare (or resume) the run folder and train it with
    mjlab; prints the newest checkpoint on success and returns mjlab's exit status.

    Raises:
        InputError: Missing or wrong arguments, library, release or clip selection, or an option that this
            backend cannot pass on.
        RuntimeError: No mjlab environment (the message says to run ``make mjlab-env``).
    """
    if not cmd.randomize:
        raise InputError(
            "--no-randomize: not supported by --backend mjlab (its task's randomisation is fixed)"
        )
    # Any value other than the command's own default was asked for explicitly, and cannot be honoured.
    defaults = type(cmd).__dataclass_fields__
    unsupported = {
        "init_noise_std": "its task starts from a std of 1.0",
        "mini_batches": "pass mjlab's --agent.algorithm.num-mini-batches through ROBOSTRIKER_MJLAB_ARGS",
        "reward_sigma": "its task's reward is mjlab's own",
        "hidden_dims": "its task's networks are mjlab's own",
        "reward_form": "its task's reward is mjlab's own",
        "termination_form": "its task's terminations are mjlab's own",
    }
    for field, why in unsupported.items():
        if getattr(cmd, field) != defaults[field].default:
            flag = "--" + field.replace("_", "-")
            raise InputError(f"{flag}: not supported by --backend mjlab ({why})")
    if cmd.threads is not None:
        logger.warning("--threads is ignored by --backend mjlab (it steps the physics on the GPU)")
    command_line = shlex.join(["robostriker", *sys.argv[1:]])
    if cmd.resume is not None:
        run = Path(cmd.resume).resolve()
        options = options_from_env(base=saved_options(read_run_config(run)))
        python = find_mjlab_python()
        mjlab_version(python)
        launch = resume_launch(
            run, python=python, iterations=cmd.iterations, options=options, command_line=command_line
        )
    else:
        options = options_from_env()
        if not cmd.state_estimation:
            # mjlab's own task without state estimation; a task chosen through the environment must agree.
            if os.environ.get(TASK_ENV) and options.task != TASK_NO_STATE_ESTIMATION:
                raise InputError(
                    f"--no-state-estimation: expected {TASK_ENV} unset or {TASK_NO_STATE_ESTIMATION}, "
                    f"got {options.task}"
                )
            options = dataclasses.replace(options, task=TASK_NO_STATE_ESTIMATION)
        if cmd.library is None or cmd.version is None or cmd.out is None:
            raise InputError("train tracker: LIBRARY, --version and -o RUN are required (or --resume RUN)")
        run = Path(cmd.out).resolve()
        if (run / CONFIG_FILE).exists():
            raise InputError(
                "a run already exists here; continue it with --resume or pick another -o", path=run
            )
        # The arguments are checked before the environment, so that a wrong name is reported as such.
        select_clip(cmd.library, cmd.version, clips=cmd.clips, tags=cmd.tags)
        python = find_mjlab_python()
        mjlab_version(python)
        _, launch = prepare_run(
            run,
            library=cmd.library,
            version=cmd.version,
            clips=cmd.clips,
            tags=cmd.tags,
            envs=cmd.envs,
            iterations=cmd.iterations or DEFAULT_ITERATIONS,
            seed=cmd.seed,
            save_every=cmd.save_every,
            python=python,
            options=options,
            command_line=command_line,
        )
    command = mjlab_command(launch)
    logger.info("running %s", shlex.join(command))
    status = run_logged(command, cwd=run, log_path=run / LOG_FILE)
    if status != 0:
        logger.error("mjlab exited with status %d; its output is in %s", status, run / LOG_FILE)
        return status
    found = checkpoints(run)
    if not found:
        logger.error("mjlab finished without writing a checkpoint below %s", run / LOG_DIR)
        return 1
    sys.stdout.write(f"{found[-1][1]}\n")
    return 0
