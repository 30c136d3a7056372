"""`robostriker import` as a library: robot clips from other tools, in the toolkit's own clip format.

===============  ==========  =========================================================================
format           extension   what is read, and what the file does not say
===============  ==========  =========================================================================
``gmr``          ``.pkl``    GMR's pickle (:mod:`gmr_pickle`, never executed); ``root_rot`` is xyzw in
                             most GMR scripts and wxyz in one, so the layout is detected from the data
``unitree-csv``  ``.csv``    Unitree's 36-column CSV (:mod:`unitree_csv`); 30 Hz unless told
``mjlab``        ``.npz``    mjlab's tracking motion (:mod:`mjlab_motion`), MuJoCo order
``beyondmimic``  ``.npz``    BeyondMimic's tracking motion (:mod:`beyondmimic`), Isaac Lab order
``robostriker``  ``.npz``    the toolkit's own clip (:mod:`clip`), taken as it is
===============  ==========  =========================================================================

A tracking npz holds bare arrays, so its joint and body order is found by forward kinematics
(:func:`~.order_detect.detect_body_order`), whichever format was asked for: the data
decides, and a file that matches neither order within 1 cm is refused. ``fmt="auto"`` picks the format
from the extension and the keys, and for a tracking npz from the order found (the ``fps`` dtype, float
in mjlab and int in BeyondMimic, is only a hint and is easily lost when a file is rewritten).

Every imported clip is rebuilt from its configurations alone: the root pose and joint angles go through
the project's G1 model (:func:`robostriker.retarget.robot.kinematics.body_states`), joint velocities are
central differences, and the foot contacts come from the retargeter's stance detection applied to the
robot's soles (:func:`robot_stance`). A clip is therefore internally consistent whatever the file's own
velocities were. Its provenance records the file, its format and sha256, and what was detected.

Batch semantics follow ``robostriker retarget`` (:mod:`robostriker.retarget.ik.run`): each input is read
and checked completely in memory before anything is written, so a bad input writes nothing at all; it is
reported in its :class:`ImportOutcome` and the other inputs go on. The CLI prints one
``error: <file>:<where>: <message>`` line per bad input and exits with status 2 if there was any.
"""

from __future__ import annotations

import functools
import logging
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap.errors import InputError
from robostriker.retarget.clip import RobotClip, load_clip, save_clip
from robostriker.retarget.config import StanceConfig, load_config
from robostriker.retarget.formats.gmr_pickle import read_gmr
from robostriker.retarget.formats.mjlab_motion import TRACKING_KEYS, read_tracking_npz
from robostriker.retarget.formats.order_detect import (
    ORDER_LABELS,
    detect_body_order,
    detect_root_quat_order,
)
from robostriker.retarget.formats.unitree_csv import COLUMNS as CSV_COLUMNS
from robostriker.retarget.formats.unitree_csv import UNITREE_FPS, read_unitree_csv
from robostriker.retarget.ik import contact
from robostriker.retarget.ik.run import output_stems, write_json
from robostriker.retarget.provenance import command_line, file_sha256, toolkit_version
from robostriker.retarget.robot import g1_constants, g1_model, kinematics

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

IMPORT_FORMATS: tuple[str, ...] = ("gmr", "unitree-csv", "mjlab", "beyondmimic", "robostriker")
"""Formats :func:`import_any` reads (``--from``, besides ``auto``)."""
FORMAT_CHOICES: tuple[str, ...] = ("auto", *IMPORT_FORMATS)

EXTENSIONS: dict[str, tuple[str, ...]] = {
    ".pkl": ("gmr",),
    ".csv": ("unitree-csv",),
    ".npz": ("mjlab", "beyondmimic", "robostriker"),
}
"""File extension -> the formats that use it (a folder is searched for these)."""

FORMAT_OF_ORDER = {"mujoco": "mjlab", "isaac": "beyondmimic"}
"""The tracking format that stores each body and joint order."""

GMR_TRUNCATED_RATES = (24, 25, 30, 50, 60, 90, 100, 120, 200, 240)
"""Common capture rates [Hz] that GMR's ``int(1 / frame_time)`` can store one lower (60 Hz as 59)."""

_OWN_KEYS = frozenset({"joint_names", "body_names", "root_pos", "root_quat", "joint_pos", "body_pos_w"})
SOLE_SITES = ("left_sole", "right_sole")


@functools.cache
def _model() -> mujoco.MjModel:
    """The G1 on its floor, compiled once per process (the model the retargeter builds clips with)."""
    return g1_model.load_model(scene=True)


# -- Clips from configurations -----------------------------------------------------------------------


def robot_stance(
    model: mujoco.MjModel, qpos: FloatArray, *, fps: float, config: StanceConfig | None = None
) -> BoolArray:
    """(T, 2) stance flags of the left and right foot of a robot trajectory.

    The retargeter's detection (:func:`robostriker.retarget.ik.contact.detect_stance`: low and slow, short
    phases merged away) applied to the sole sites, with the floor at z = 0 where the robot's floor is.

    Args:
        model: The G1.
        qpos: (T, 36) configurations.
        fps: Frame rate [Hz].
        config: Thresholds; by default the shipped retargeting config's.
    """
    if not fps > 0:
        raise ValueError(f"fps: expected a positive rate [Hz], got {fps}")
    config = config if config is not None else load_config().stance
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in SOLE_SITES]
    soles = np.empty((len(qpos), 2, 3))
    for t in range(len(qpos)):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        soles[t] = data.site_xpos[ids]
    floor = np.zeros(len(qpos))
    flags = [
        contact.detect_stance(soles[:, k, 2], soles[:, k, :2], floor, fps=fps, config=config)
        for k in range(2)
    ]
    return np.stack(flags, axis=1)


def clip_from_qpos(
    qpos: FloatArray,
    *,
    fps: float,
    provenance: dict[str, Any],
    source_fps: float | None = None,
    model: mujoco.MjModel | None = None,
) -> RobotClip:
    """A consistent robot clip from configurations alone: body states, velocities and contacts derived.

    Args:
        qpos: (T, 36) configurations: root position [m], root quaternion (w, x, y, z), 29 joints [rad].
        fps: Frame rate [Hz].
        provenance: Stored with the clip.
        source_fps: The source's rate [Hz] (default ``fps``).
        model: The G1 on its floor (default: built once per process).
    """
    if qpos.ndim != 2 or qpos.shape[1] != g1_model.NQ:
        raise ValueError(f"qpos: expected shape (T, {g1_model.NQ}), got {qpos.shape}")
    model = model if model is not None else _model()
    return kinematics.clip_from_qpos(
        model,
        qpos,
        fps=fps,
        contacts=robot_stance(model, qpos, fps=fps),
        provenance=provenance,
        source_fps=source_fps,
    )


# -- Readers -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Decoded:
    """What a reader found in a file: the trajectory and what it had to detect to read it.

    Attributes:
        format: The format the file was read as.
        qpos: (T, 36) configurations.
        fps: The rate the clip gets [Hz].
        file_fps: The rate the file states [Hz], or None where the format has none.
        detected: Facts for the provenance (orders, quaternion layout, evidence).
        detail: One phrase for the summary and the log.
    """

    format: str
    qpos: FloatArray
    fps: float
    file_fps: float | None
    detected: dict[str, Any]
    detail: str


def _rate(file_fps: float, fps_in: float | None, *, path: Path) -> float:
    """The clip's rate: ``fps_in`` where given (said aloud where it differs from the file), else the
    file's."""
    if fps_in is None:
        return file_fps
    if abs(file_fps - fps_in) > 1e-9:
        logger.warning("%s: the file says %g Hz; using %g Hz as asked (--fps-in)", path, file_fps, fps_in)
    return fps_in


def _read_gmr(path: Path, fps_in: float | None) -> _Decoded:
    motion = read_gmr(path)
    model = _model()
    fps = _rate(motion.fps, fps_in, path=path)
    if fps_in is None and motion.fps.is_integer() and int(motion.fps) + 1 in GMR_TRUNCATED_RATES:
        logger.warning(
            "%s: fps is %d; GMR stores int(1 / frame_time), which gives %d for a %d Hz source: "
            "pass --fps-in %d if that is what it was",
            path,
            int(motion.fps),
            int(motion.fps),
            int(motion.fps) + 1,
            int(motion.fps) + 1,
        )
    # read_gmr converted the rows from xyzw; put them back as they are in the file to read them both ways.
    rows = motion.root_quat[:, [1, 2, 3, 0]]
    found = detect_root_quat_order(model, motion.root_pos, rows, motion.joint_pos, fps=fps)
    if found.ambiguous:
        logger.warning("%s: %s; the file does not say which layout it uses", path, found.describe())
    qpos = np.concatenate((motion.root_pos, found.root_quat, motion.joint_pos), axis=1)
    detected = {
        "root_rot_order": found.order,
        "root_rot_ambiguous": found.ambiguous,
        "root_rot_decided_by": found.decided_by,
        "root_rot_evidence": {
            f.order: {
                "upright_fraction": f.upright_fraction,
                "planted_foot_speed_mps": f.planted_speed_mps,
                "median_tilt_deg": f.median_tilt_deg,
            }
            for f in found.fits
        },
    }
    return _Decoded("gmr", qpos, fps, motion.fps, detected, found.describe())


def _csv_problem(path: Path) -> InputError | None:
    """The first line of a CSV that is not 36 numbers, as an error naming the line, or None."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    expected = (
        f"{CSV_COLUMNS} comma-separated numbers (root xyz, root quaternion xyzw, "
        f"{g1_constants.NUM_JOINTS} joint angles; no header row)"
    )
    for number, line in enumerate(text.splitlines(), start=1):
        # numpy.loadtxt, which the reader uses, skips comments and blank lines.
        content = line.split("#", 1)[0].strip()
        if not content:
            continue
        fields = content.split(",")
        if len(fields) != CSV_COLUMNS:
            return InputError(
                f"expected {expected}, got {len(fields)} columns", path=path, where=f"line {number}"
            )
        for column, value in enumerate(fields, start=1):
            try:
                float(value)
            except ValueError:
                return InputError(
                    f"column {column} is {value.strip()!r}; expected {expected}",
                    path=path,
                    where=f"line {number}",
                )
    return None


def _read_unitree_csv(path: Path, fps_in: float | None) -> _Decoded:
    fps = UNITREE_FPS if fps_in is None else fps_in
    try:
        motion = read_unitree_csv(path, fps=fps)
    except InputError as exc:
        # numpy's own parse errors give rows counted from 0 or 1 depending on the error; find the line.
        problem = _csv_problem(path) if exc.where is None else None
        if problem is not None:
            raise problem from None
        raise
    detail = f"{fps:g} Hz" + (" (the format's rate; --fps-in to change)" if fps_in is None else " (--fps-in)")
    return _Decoded("unitree-csv", motion.qpos, fps, None, {}, detail)


def _open_npz(path: Path) -> tuple[frozenset[str], np.dtype[Any] | None]:
    """The keys of an npz and the dtype of its ``fps``, without reading the arrays."""
    try:
        loaded = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"cannot read as npz: {exc}", path=path) from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise InputError("expected an .npz archive of arrays, got a single .npy array", path=path)
    with loaded:
        keys = frozenset(loaded.files)
        fps_dtype = loaded["fps"].dtype if "fps" in keys else None
    return keys, fps_dtype


def _npz_kind(path: Path) -> Literal["robostriker", "tracking"]:
    keys, _ = _open_npz(path)
    if keys >= _OWN_KEYS:
        return "robostriker"
    if set(TRACKING_KEYS) <= keys:
        return "tracking"
    raise InputError(
        "unknown npz: expected the keys of an mjlab or BeyondMimic tracking motion "
        f"({', '.join(TRACKING_KEYS)}) or of a robostriker clip; it has {', '.join(sorted(keys)) or 'none'}",
        path=path,
    )


def _read_tracking(path: Path, fmt: str | None, fps_in: float | None) -> _Decoded:
    """An mjlab or BeyondMimic npz, in the order its data shows; ``fmt`` is what was asked for (None:
    auto)."""
    _, fps_dtype = _open_npz(path)
    arrays = read_tracking_npz(path)
    found = detect_body_order(
        _model(), arrays["joint_pos"], arrays["body_pos_w"], arrays["body_quat_w"], path=path
    )
    actual = FORMAT_OF_ORDER[found.order]
    if fmt is not None and fmt != actual:
        logger.warning(
            "%s: asked to read it as %s, but its bodies are in %s: reading it as %s",
            path,
            fmt,
            ORDER_LABELS[found.order],
            actual,
        )
    hinted = "beyondmimic" if fps_dtype is not None and fps_dtype.kind in "iu" else "mjlab"
    if fmt is None and hinted != actual:
        logger.info(
            "%s: fps is stored as %s like %s files, but the bodies are in %s: reading it as %s",
            path,
            fps_dtype,
            hinted,
            ORDER_LABELS[found.order],
            actual,
        )
    file_fps = float(arrays["fps"][0])
    quat = arrays["body_quat_w"][:, 0]
    norm = np.linalg.norm(quat, axis=1)
    if np.abs(norm - 1.0).max() > 1e-3:
        frame = int(np.argmax(np.abs(norm - 1.0)))
        raise InputError(
            f"pelvis quaternion is not unit length (|q| = {norm[frame]:.6g} at frame {frame})",
            path=path,
            where="body_quat_w",
        )
    detected = {
        "order": found.order,
        "fps_dtype": str(fps_dtype),
        "order_worst_error_m": {f.order: f.worst_error_m for f in found.fits},
        "order_worst_body": {f.order: f.worst_body for f in found.fits},
    }
    fps = _rate(file_fps, fps_in, path=path)
    return _Decoded(actual, found.qpos, fps, file_fps, detected, found.describe())


def _unknown_format(path: Path) -> InputError:
    known = "; ".join(f"{ext} ({', '.join(fmts)})" for ext, fmts in EXTENSIONS.items())
    return InputError(
        f"unknown format: expected one of {known}, or --from {'|'.join(IMPORT_FORMATS)}; "
        f"got {path.suffix or 'no extension'}",
        path=path,
    )


def _pick_format(path: Path) -> str | None:
    """The format that ``fmt="auto"`` reads ``path`` as (None: a tracking npz, decided by its order).

    Raises:
        InputError: An extension that no format uses, or an npz with neither set of keys.
    """
    suffix = path.suffix.lower()
    if suffix not in EXTENSIONS:
        raise _unknown_format(path)
    if suffix == ".npz":
        return "robostriker" if _npz_kind(path) == "robostriker" else None
    return EXTENSIONS[suffix][0]


def _check_options(fmt: str, fps_in: float | None) -> None:
    if fmt not in FORMAT_CHOICES:
        raise ValueError(f"fmt: expected one of {', '.join(FORMAT_CHOICES)}; got {fmt!r}")
    if fps_in is not None and not fps_in > 0:
        raise ValueError(f"fps_in: expected a positive rate [Hz] or None, got {fps_in}")


def import_any(path: str | os.PathLike[str], *, fmt: str = "auto", fps_in: float | None = None) -> RobotClip:
    """Read one clip in any format of :data:`IMPORT_FORMATS` as a robot clip, in memory.

    A robostriker clip comes back exactly as stored (so that validating it checks what is on disk);
    every other format is rebuilt from its configurations (see the module docstring).

    Args:
        path: The file.
        fmt: One of :data:`FORMAT_CHOICES`; ``"auto"`` decides from the extension and the keys.
        fps_in: The source's rate [Hz], overriding the file's (a Unitree CSV has none: 30 Hz).

    Raises:
        InputError: An unknown format, or a file that its format's reader refuses (wrong columns or
            shapes, NaN, a non-unit quaternion, another robot, a pickle with anything but plain data, a
            tracking npz that matches no body order).
        ValueError: ``fmt`` or ``fps_in`` is not valid.
    """
    clip, _, _ = _import(Path(path), fmt, fps_in)
    return clip


def _import(path: Path, fmt: str, fps_in: float | None) -> tuple[RobotClip, str, str]:
    """:func:`import_any`, also returning the format read and what was detected (one phrase)."""
    _check_options(fmt, fps_in)
    if not path.is_file():
        raise InputError("no such file", path=path)
    asked = None if fmt == "auto" else fmt
    chosen = _pick_format(path) if asked is None else asked
    if chosen == "robostriker":
        if fps_in is not None:
            logger.warning("%s: a robostriker clip states its own rate; --fps-in %g ignored", path, fps_in)
        logger.info(
            "%s: %s robostriker (the toolkit's own clip)", path, "picked" if asked is None else "read as"
        )
        return load_clip(path), "robostriker", "the toolkit's own clip, taken as it is"
    if chosen == "gmr":
        decoded = _read_gmr(path, fps_in)
    elif chosen == "unitree-csv":
        decoded = _read_unitree_csv(path, fps_in)
    else:
        decoded = _read_tracking(path, asked, fps_in)
    logger.info(
        "%s: %s %s (%s)", path, "picked" if asked is None else "read as", decoded.format, decoded.detail
    )
    from robostriker.retarget.robot.registry import model_hash

    provenance: dict[str, Any] = {
        "source": {
            "path": str(path),
            "sha256": file_sha256(path),
            "format": decoded.format,
            "fps": decoded.file_fps,
            "frames": len(decoded.qpos),
        },
        "import": {
            "format": decoded.format,
            "requested": fmt,
            "fps": decoded.fps,
            "fps_in": fps_in,
            "detail": decoded.detail,
            **decoded.detected,
        },
        "robot": {"name": g1_constants.NAME, "model_hash": model_hash(g1_constants.NAME)},
        "toolkit": {"name": "robostriker", "version": toolkit_version()},
        "command": command_line(),
        "mirror_of": None,
    }
    clip = clip_from_qpos(decoded.qpos, fps=decoded.fps, provenance=provenance)
    return clip, decoded.format, decoded.detail


# -- Batches -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImportOutcome:
    """What happened to one input file.

    Attributes:
        source: The input file.
        status: ``"ok"`` or ``"failed"``.
        format: The format it was read as (empty when failed).
        detail: What was detected, one phrase (order, quaternion layout, rate).
        outputs: Files written: ``<stem>.npz`` and ``<stem>.report.json``.
        frames: Number of frames.
        fps: Frame rate [Hz].
        error: One-line reason when failed (``<file>:<where>: <message>``).
        seconds: Wall time spent on the file [s].
    """

    source: Path
    status: Literal["ok", "failed"]
    format: str = ""
    detail: str = ""
    outputs: tuple[Path, ...] = ()
    frames: int = 0
    fps: float = 0.0
    error: str = ""
    seconds: float = field(default=0.0, compare=False)


def find_import_sources(
    inputs: Iterable[str | os.PathLike[str]],
    *,
    fmt: str = "auto",
    exclude: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Expand files and folders (recursively) into the files to import, sorted, unique.

    A folder contributes the files with an extension of ``fmt`` (every format's for ``"auto"``), hidden
    files left out, and none under ``exclude`` (the output folder, so that a rerun does not import its
    own outputs). A file named directly is taken whatever its extension when ``fmt`` is given.

    Raises:
        InputError: An input does not exist, a file has an extension no format uses (with ``"auto"``),
            or nothing was found.
        ValueError: ``fmt`` is not one of :data:`FORMAT_CHOICES`.
    """
    _check_options(fmt, None)
    suffixes = tuple(ext for ext, fmts in EXTENSIONS.items() if fmt == "auto" or fmt in fmts)
    skip = Path(exclude).resolve() if exclude is not None else None
    items = [Path(i) for i in inputs]
    found: list[Path] = []
    for path in items:
        if path.is_dir():
            found += sorted(
                p
                for p in path.rglob("*")
                if p.is_file()
                and p.suffix.lower() in suffixes
                and not p.name.startswith(".")
                and not (skip is not None and p.resolve().is_relative_to(skip))
            )
        elif path.is_file():
            if fmt == "auto" and path.suffix.lower() not in EXTENSIONS:
                raise _unknown_format(path)
            found.append(path)
        else:
            raise InputError("no such file or folder", path=path)
    unique = list(dict.fromkeys(p.resolve() for p in found))
    if not unique:
        raise InputError(
            f"no {', '.join(suffixes)} files found in {', '.join(map(str, items)) or 'no inputs'}"
        )
    return unique


def import_file(
    source: Path, out_dir: Path, *, fmt: str = "auto", fps_in: float | None = None, stem: str | None = None
) -> ImportOutcome:
    """Import one file into ``<out_dir>/<stem>.npz`` and ``<stem>.report.json``; never raises for a bad
    file (the outcome says why, and nothing is written for it).

    Args:
        source: The file.
        out_dir: Output folder (created).
        fmt: One of :data:`FORMAT_CHOICES`.
        fps_in: The source's rate [Hz], overriding the file's.
        stem: Output name (default: the source's stem).
    """
    start = time.perf_counter()
    try:
        return _import_file(source, Path(out_dir), fmt, fps_in, stem or source.stem, start)
    except (InputError, ValueError) as exc:
        logger.debug("%s failed", source, exc_info=True)
        return ImportOutcome(
            source=source, status="failed", error=str(exc), seconds=time.perf_counter() - start
        )
    except Exception as exc:
        logger.debug("%s failed:\n%s", source, traceback.format_exc())
        return ImportOutcome(
            source=source,
            status="failed",
            error=f"{source}: internal error: {type(exc).__name__}: {exc}",
            seconds=time.perf_counter() - start,
        )


def _import_file(
    source: Path, out_dir: Path, fmt: str, fps_in: float | None, stem: str, start: float
) -> ImportOutcome:
    clip_path = out_dir / f"{stem}.npz"
    report_path = out_dir / f"{stem}.report.json"
    if clip_path.resolve() == source.resolve():
        raise InputError(
            "the output would replace this input; choose another output folder (-o)", path=source
        )
    clip, fmt_found, detail = _import(source, fmt, fps_in)
    write_clip(clip, out_dir, stem)
    return ImportOutcome(
        source=source,
        status="ok",
        format=fmt_found,
        detail=detail,
        outputs=(clip_path, report_path),
        frames=clip.num_frames,
        fps=clip.fps,
        seconds=time.perf_counter() - start,
    )


def write_clip(clip: RobotClip, out_dir: Path, stem: str) -> tuple[Path, Path]:
    """Write ``<out_dir>/<stem>.npz`` and its ``<stem>.report.json`` (the quality metrics that
    ``retarget`` reports, and the clip's provenance); returns both paths."""
    clip_path = out_dir / f"{stem}.npz"
    report_path = out_dir / f"{stem}.report.json"
    metrics = _report_metrics(clip)
    out_dir.mkdir(parents=True, exist_ok=True)
    save_clip(clip, clip_path)
    # The report goes last, as retarget writes it: with the clip's provenance, so `library add` takes
    # its metrics.
    write_json(report_path, {"metrics": metrics, "provenance": clip.provenance})
    return clip_path, report_path


def _report_metrics(clip: RobotClip) -> dict[str, Any]:
    """The quality metrics that ``retarget`` reports, for the clip as imported."""
    from robostriker.retarget.ik.pipeline import FLOOR_GEOM, velocity_limits
    from robostriker.retarget.metrics import clip_metrics

    m: dict[str, Any] = dict(
        clip_metrics(
            _model(),
            clip.qpos,
            fps=clip.fps,
            contacts=clip.contacts,
            sole_sites=list(SOLE_SITES),
            velocity_limits=velocity_limits(),
            floor_geom=FLOOR_GEOM,
        )
    )
    m["stance_fraction_left"] = float(clip.contacts[:, 0].mean())
    m["stance_fraction_right"] = float(clip.contacts[:, 1].mean())
    return m


def import_files(
    inputs: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    fmt: str = "auto",
    fps_in: float | None = None,
    progress: Callable[[ImportOutcome], None] | None = None,
) -> list[ImportOutcome]:
    """Import every file in ``inputs`` (files and folders) into ``out_dir``; one outcome per file, in
    order.

    Args:
        inputs: Files and folders (see :func:`find_import_sources`).
        out_dir: Output folder (created when something is written).
        fmt: One of :data:`FORMAT_CHOICES`.
        fps_in: The sources' rate [Hz], overriding the files'.
        progress: Called with each outcome as it completes.

    Raises:
        InputError: An input does not exist, nothing was found, or two inputs would write one name.
        ValueError: ``fmt`` or ``fps_in`` is not valid.
    """
    _check_options(fmt, fps_in)
    out = Path(out_dir)
    sources = find_import_sources(inputs, fmt=fmt, exclude=out)
    stems = output_stems(sources)
    outcomes = []
    for src in sources:
        outcome = import_file(src, out, fmt=fmt, fps_in=fps_in, stem=stems[src])
        if outcome.status == "ok":
            logger.info("%s -> %s (%s, %s)", src, outcome.outputs[0], outcome.format, outcome.detail)
        if progress is not None:
            progress(outcome)
        outcomes.append(outcome)
    return outcomes


def as_clip_files(paths: Sequence[str | os.PathLike[str]], scratch_dir: str | os.PathLike[str]) -> list[Path]:
    """The given clips as toolkit clip files: our own ``.npz`` clips as they are, every other supported
    format imported into ``scratch_dir`` first (so ``library add`` takes GMR pickles, Unitree CSVs and
    mjlab/BeyondMimic files directly).

    Raises:
        InputError: A file cannot be imported (the first failure, as its one-line message).
    """
    out: list[Path] = []
    foreign: list[Path] = []
    for p in map(Path, paths):
        if p.suffix == ".npz" and p.is_file() and _npz_kind(p) == "robostriker":
            out.append(p)
        else:
            foreign.append(p)
    if foreign:
        for outcome in import_files(foreign, scratch_dir):
            if outcome.status != "ok":
                raise InputError(outcome.error)
            out.append(outcome.outputs[0])
    return out
