"""`robostriker retarget` as a library: many clips, a process pool, resumable, one failure never stops
the others.

Per input clip ``<stem>`` the output folder gets ``<stem>.npz`` (the robot clip), ``<stem>.config.json``
(the resolved config) and ``<stem>.report.json`` (quality metrics and provenance), plus the same three for
``<stem>_mirror`` with ``mirror=True``. The report is written last and carries a key of everything that
decides the result (source bytes, config files, model, toolkit version, options), so a rerun skips a
clip whose key is unchanged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Literal

from robostriker import data
from robostriker.mocap.atomic import atomic_write
from robostriker.mocap.errors import InputError
from robostriker.retarget.provenance import command_line, file_sha256, toolkit_version

logger = logging.getLogger(__name__)

SOURCE_EXTENSIONS = (".bvh", ".mvnx")


@dataclass(frozen=True)
class RetargetOptions:
    """Options of one batch (the CLI flags).

    Attributes:
        fps: Output frame rate [Hz].
        mirror: Also write the left/right mirror of each clip.
        solver: IK backend.
        config_file: A user TOML layered over the shipped mapping config.
        unit, up, name_map: Overrides for reading the source (see ``robostriker inspect``).
        force: Redo clips whose outputs are up to date.
        balance: Run the balance pass (see balance.py), whatever the config says.
        start, end: Retarget only the source's stretch from ``start`` to ``end`` [s] (default: all of it);
            the height and segment lengths still come from the rest skeleton, so they do not change.
        keep_rest_pose: Keep a first frame that is a rest pose written before the take (see
            :func:`~robostriker.mocap.ops.rest_pose_jump`); by default it is dropped, with a warning.
        command: The command line, recorded in the provenance.
    """

    fps: float = 50.0
    mirror: bool = False
    solver: Literal["mink", "placo"] = "mink"
    config_file: Path | None = None
    unit: str | None = None
    up: str | None = None
    name_map: Path | None = None
    force: bool = False
    balance: bool = False
    start: float = 0.0
    end: float | None = None
    keep_rest_pose: bool = False
    command: str = field(default_factory=command_line)

    def __post_init__(self) -> None:
        if not self.fps > 0:
            raise ValueError(f"fps: expected a positive output rate [Hz], got {self.fps}")
        if not self.start >= 0 or (self.end is not None and not self.end > self.start):
            raise ValueError(f"start, end: expected 0 <= start < end [s], got {self.start} and {self.end}")


@dataclass(frozen=True)
class ClipOutcome:
    """What happened to one input clip.

    Attributes:
        source: The input file.
        status: ``"ok"``, ``"skipped"`` (outputs up to date) or ``"failed"``.
        outputs: Files written (or found up to date).
        metrics: The report's metrics of the main clip (empty when failed).
        error: One-line reason when failed.
        seconds: Wall time spent on the clip [s].
    """

    source: Path
    status: Literal["ok", "skipped", "failed"]
    outputs: tuple[Path, ...] = ()
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    seconds: float = 0.0


def find_sources(inputs: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand files and folders (recursively) into the .bvh / .mvnx files to retarget, sorted, unique.

    Raises:
        InputError: An input does not exist, a file has another extension, or nothing was found.
    """
    found: list[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found += sorted(
                p for p in path.rglob("*") if p.is_file() and p.suffix.lower() in SOURCE_EXTENSIONS
            )
        elif path.is_file():
            if path.suffix.lower() not in SOURCE_EXTENSIONS:
                raise InputError(f"expected a {' or '.join(SOURCE_EXTENSIONS)} file", path=path)
            found.append(path)
        else:
            raise InputError("no such file or folder", path=path)
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise InputError(f"no {' or '.join(SOURCE_EXTENSIONS)} files found in {', '.join(map(str, inputs))}")
    return unique


def output_stems(sources: Sequence[Path]) -> dict[Path, str]:
    """Output name per source: its stem, or stem_ext where two sources share a stem (a.bvh, a.mvnx)."""
    counts: dict[str, int] = {}
    for src in sources:
        counts[src.stem] = counts.get(src.stem, 0) + 1
    stems = {
        src: src.stem if counts[src.stem] == 1 else f"{src.stem}_{src.suffix.lstrip('.').lower()}"
        for src in sources
    }
    if len(set(stems.values())) != len(stems):
        clash = sorted(s for s in stems.values() if list(stems.values()).count(s) > 1)
        raise InputError(f"two inputs would write the same output name {clash[0]!r}; rename one of them")
    return stems


def _config_files_digest(user_file: Path | None) -> str:
    h = hashlib.sha256()
    root = data.path("retarget")
    for p in sorted(root.rglob("*.toml")):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    if user_file is not None:
        h.update(Path(user_file).read_bytes())
    return h.hexdigest()


def input_key(source: Path, options: RetargetOptions) -> str:
    """A digest of everything that decides a clip's outputs."""
    from robostriker.retarget.config import load_config
    from robostriker.retarget.robot.registry import model_hash

    parts = {
        "source": file_sha256(source),
        "config": _config_files_digest(options.config_file),
        # The shipped defaults in code, so that outputs made before a default changed are not taken as
        # up to date.
        "defaults": load_config().digest(),
        "model": model_hash("g1"),
        "version": toolkit_version(),
        "options": [options.fps, options.mirror, options.solver, options.unit, options.up, options.balance],
        # Only a trimmed run adds its range, so the keys of untrimmed outputs stay what they were.
        **({"trim": [options.start, options.end]} if options.start or options.end is not None else {}),
        **({"keep_rest_pose": True} if options.keep_rest_pose else {}),
        "name_map": file_sha256(options.name_map) if options.name_map else None,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def write_json(path: Path, obj: Any) -> None:
    """Write JSON atomically (see :mod:`robostriker.mocap.atomic`)."""
    atomic_write(path, json.dumps(obj, indent=2, default=str) + "\n")


def output_paths(out_dir: Path, stem: str) -> dict[str, Path]:
    return {
        "clip": out_dir / f"{stem}.npz",
        "config": out_dir / f"{stem}.config.json",
        "report": out_dir / f"{stem}.report.json",
    }


def _up_to_date(out_dir: Path, stem: str, key: str, mirror: bool) -> tuple[Path, ...] | None:
    stems = [stem, *([f"{stem}_mirror"] if mirror else [])]
    files: list[Path] = []
    for stem in stems:
        paths = output_paths(out_dir, stem)
        if not all(p.is_file() for p in paths.values()):
            return None
        try:
            report = json.loads(paths["report"].read_text())
        except (OSError, json.JSONDecodeError):
            return None
        if report.get("input_key") != key:
            return None
        files += paths.values()
    return tuple(files)


def retarget_file(
    source: Path, out_dir: Path, options: RetargetOptions, *, stem: str | None = None
) -> ClipOutcome:
    """Retarget one clip and write its outputs; never raises for a bad clip (the outcome says why).

    Args:
        source: The mocap file.
        out_dir: Output folder.
        options: Batch options.
        stem: Output name (default: the source's stem).
    """
    start = time.perf_counter()
    try:
        return _retarget_file(source, out_dir, options, start, stem or source.stem)
    except (InputError, ValueError) as exc:
        logger.debug("%s failed", source, exc_info=True)
        return ClipOutcome(
            source=source, status="failed", error=str(exc), seconds=time.perf_counter() - start
        )
    except Exception as exc:
        logger.debug("%s failed:\n%s", source, traceback.format_exc())
        return ClipOutcome(
            source=source,
            status="failed",
            error=f"internal error: {type(exc).__name__}: {exc}",
            seconds=time.perf_counter() - start,
        )


def _retarget_file(
    source: Path, out_dir: Path, options: RetargetOptions, start: float, stem: str
) -> ClipOutcome:
    # Heavy imports live here so that a process-pool worker pays for them once, and `--help` never.
    from robostriker.mocap.load import load_motion
    from robostriker.retarget.config import load_config
    from robostriker.retarget.ik.human import human_input_from_clip
    from robostriker.retarget.ik.mirror import mirror_clip
    from robostriker.retarget.ik.pipeline import FLOOR_GEOM, retarget_human, velocity_limits
    from robostriker.retarget.metrics import clip_metrics
    from robostriker.retarget.robot import g1_model
    from robostriker.retarget.robot.registry import model_hash

    key = input_key(source, options)
    if not options.force:
        existing = _up_to_date(out_dir, stem, key, options.mirror)
        if existing is not None:
            report = json.loads(output_paths(out_dir, stem)["report"].read_text())
            return ClipOutcome(
                source=source,
                status="skipped",
                outputs=existing,
                metrics=report.get("metrics", {}),
                seconds=0.0,
            )

    from robostriker.mocap.ops import drop_rest_pose, trim

    clip_in = load_motion(source, unit=options.unit, up=options.up, name_map=options.name_map)
    if options.start or options.end is not None:
        clip_in = dataclasses.replace(
            clip_in, motion=trim(clip_in.motion, start=options.start, end=options.end)
        )
    # The user's range is in the source's own times, so the rest pose goes after it (and only a range
    # that starts at the source's first frame can hold it).
    rest_jump = None
    if not (options.keep_rest_pose or options.start > 0):
        motion, rest_jump = drop_rest_pose(clip_in.motion)
        clip_in = dataclasses.replace(clip_in, motion=motion)
    if rest_jump is not None:
        logger.warning(
            "%s: frame 0 jumps to frame 1 at %.0f m/s, faster than a body moves: a rest pose before the "
            "take, dropped (--keep-rest-pose keeps it)",
            source,
            rest_jump,
        )
    family = clip_in.skeleton_map.family
    config = load_config(family=family, user_file=options.config_file)
    config = config.replace(
        post=dataclasses.replace(config.post, fps=options.fps),
        solver=dataclasses.replace(config.solver, backend=options.solver),
        balance=dataclasses.replace(config.balance, enabled=config.balance.enabled or options.balance),
    )
    model = g1_model.load_model(scene=True)
    human = human_input_from_clip(clip_in, fps=options.fps, resample_method=config.post.resample)
    result = retarget_human(human, config=config, model=model)
    meta = clip_in.motion.meta
    provenance: dict[str, Any] = {
        "source": {
            "path": str(source),
            "sha256": file_sha256(source),
            "format": meta.format,
            "family": family,
            "fps": clip_in.motion.fps,
            "frames": clip_in.motion.num_frames,
            "length_unit": meta.length_unit,
            "up_axis": meta.up_axis,
            "height_m": clip_in.height_m,
            "trim_s": [options.start, options.end],
            "rest_pose_dropped": rest_jump is not None,
        },
        "mapping_config": {
            "sha256": config.digest(),
            "files_sha256": _config_files_digest(options.config_file),
        },
        "robot": {"name": config.robot, "model_hash": model_hash(config.robot)},
        "toolkit": {"name": "robostriker", "version": toolkit_version()},
        "command": options.command,
        "mirror_of": None,
    }
    source_rate = {"source_fps": clip_in.motion.fps, "source_frames": clip_in.motion.num_frames}
    metrics = {**result.metrics, **source_rate}
    main_clip = dataclasses.replace(result.clip, provenance=provenance, source_fps=clip_in.motion.fps)
    clips = [(stem, main_clip, metrics)]
    if options.mirror:
        mirrored = mirror_clip(clips[0][1], model=model)
        mirrored = dataclasses.replace(mirrored, provenance={**provenance, "mirror_of": stem})
        m = clip_metrics(
            model,
            mirrored.qpos,
            fps=mirrored.fps,
            contacts=mirrored.contacts,
            sole_sites=["left_sole", "right_sole"],
            velocity_limits=velocity_limits(),
            floor_geom=FLOOR_GEOM,
        )
        clips.append((f"{stem}_mirror", mirrored, {**metrics, **m}))

    from robostriker.retarget.clip import save_clip

    outputs: list[Path] = []
    for stem, clip, metrics in clips:
        paths = output_paths(out_dir, stem)
        save_clip(clip, paths["clip"])
        write_json(paths["config"], config.to_dict())
        # The report goes last: its presence, with the input key, marks the clip as complete.
        write_json(paths["report"], {"input_key": key, "metrics": metrics, "provenance": clip.provenance})
        outputs += paths.values()
    return ClipOutcome(
        source=source,
        status="ok",
        outputs=tuple(outputs),
        metrics=metrics,
        seconds=time.perf_counter() - start,
    )


def run_batch(
    sources: Sequence[Path],
    out_dir: str | os.PathLike[str],
    options: RetargetOptions,
    *,
    jobs: int = 1,
    executor: Literal["local", "ray"] = "local",
    progress: Callable[[ClipOutcome], None] | None = None,
) -> list[ClipOutcome]:
    """Retarget every source; outcomes come back in the order of ``sources``.

    Args:
        sources: Clips to retarget (see :func:`find_sources`).
        out_dir: Output folder (created).
        options: Batch options.
        jobs: Worker processes (1 runs in this process).
        executor: ``"local"`` (a process pool) or ``"ray"`` (tasks on a Ray cluster; needs the extra).
        progress: Called with each outcome as it completes.
    """
    if jobs < 1:
        raise ValueError(f"jobs: expected at least 1 worker, got {jobs}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[Path, ClipOutcome] = {}
    stems = output_stems(sources)

    def done(outcome: ClipOutcome) -> None:
        results[outcome.source] = outcome
        if progress is not None:
            progress(outcome)

    if executor == "ray":
        from robostriker.retarget.ik.ray_executor import run_on_ray

        for outcome in run_on_ray(sources, out, options, stems=stems):
            done(outcome)
    elif jobs == 1 or len(sources) == 1:
        for src in sources:
            done(retarget_file(src, out, options, stem=stems[src]))
    else:
        # "spawn" gives each worker a clean interpreter: no forked MuJoCo or BLAS thread state.
        with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(retarget_file, src, out, options, stem=stems[src]) for src in sources]
            for fut in as_completed(futures):
                done(fut.result())
    return [results[s] for s in sources]
