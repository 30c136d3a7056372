"""One call from a file on disk to a clip ready for retargeting: read, recognise, normalise, measure."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from robostriker.mocap.errors import InputError
from robostriker.mocap.families import REQUIRED_JOINTS, Family, SkeletonMap, load_name_map, recognize
from robostriker.mocap.motion import Motion
from robostriker.mocap.normalize import estimate_height, segment_lengths
from robostriker.mocap.normalize import normalize as normalize_motion

__all__ = ["SUPPORTED_EXTENSIONS", "LoadedClip", "load_motion", "read_motion", "resolve_name_map"]

logger = logging.getLogger(__name__)

#: File extension (lower case) -> format name.
SUPPORTED_EXTENSIONS: dict[str, str] = {".bvh": "bvh", ".mvnx": "mvnx"}


@dataclass(frozen=True)
class LoadedClip:
    """A clip with everything the later stages need to know about its performer.

    Attributes:
        motion: The clip (normalised to metres, Z-up unless ``normalize=False`` was asked for).
        skeleton_map: Which joints play the canonical joints, and the left/right pairs.
        height_m: Estimated standing height from the rest skeleton [m].
        segment_lengths: Canonical segment lengths from the rest skeleton [m] (``left_thigh``, ...).
        path: The file it was read from.
    """

    motion: Motion
    skeleton_map: SkeletonMap
    height_m: float
    segment_lengths: dict[str, float]
    path: Path


def read_motion(path: str | PathLike[str]) -> Motion:
    """Read a clip with the reader its extension names (case-insensitive), in the file's own units.

    Raises:
        InputError: The extension is not supported (the message lists those that are), the file does not
            exist, or the reader rejects it.
    """
    path = Path(path)
    fmt = SUPPORTED_EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(
            f"unsupported file type {path.suffix or '(no extension)'!r}; supported: "
            f"{', '.join(SUPPORTED_EXTENSIONS)}",
            path=path,
        )
    if not path.is_file():
        raise InputError("no such file", path=path)
    # Readers are imported here so that each format's module loads only when a file of it is read.
    if fmt == "bvh":
        from robostriker.mocap.bvh import read_bvh

        return read_bvh(path)
    from robostriker.mocap.mvnx import read_mvnx

    return read_mvnx(path)


def resolve_name_map(name_map: str | PathLike[str] | Family | None) -> Sequence[Family] | None:
    """Families to recognise with: the user's map alone where one is given, else None (the shipped ones)."""
    if name_map is None:
        return None
    return [name_map if isinstance(name_map, Family) else load_name_map(name_map)]


def load_motion(
    path: str | PathLike[str],
    *,
    unit: str | None = None,
    up: str | None = None,
    name_map: str | PathLike[str] | Family | None = None,
    normalize: bool = True,
    required: Sequence[str] = REQUIRED_JOINTS,
) -> LoadedClip:
    """Read a .bvh or .mvnx file, recognise its skeleton, normalise it and measure the performer.

    Args:
        path: The file.
        unit: Force the source length unit (see :data:`~robostriker.mocap.normalize.UNITS`).
        up: Force the source up axis (``"y"``, ``"-z"``, ...).
        name_map: A family TOML (or a :class:`Family`) to map the skeleton with instead of the shipped
            families.
        normalize: Convert to metres, Z-up; with False the motion stays as the reader returned it (the
            height and lengths are still in metres).
        required: Canonical joints that must be mapped.

    Raises:
        InputError: Unsupported or unreadable file, a bad ``unit``/``up``, or a skeleton that lacks
            required canonical joints (the message lists them and the file's joints).
    """
    path = Path(path)
    motion = read_motion(path)
    smap = recognize(motion.skeleton, families=resolve_name_map(name_map), required=required, path=path)
    if normalize:
        motion = normalize_motion(motion, unit=unit, up=up, skeleton_map=smap)
    elif unit is not None or up is not None:
        raise InputError(
            f"unit/up: only apply when normalising; got unit={unit!r}, up={up!r} with normalize=False"
        )
    height = estimate_height(motion, smap)
    lengths = segment_lengths(motion, smap)
    logger.info(
        "%s: %s, %d frames at %g Hz, height %.2f m", path, smap.family, motion.num_frames, motion.fps, height
    )
    return LoadedClip(motion=motion, skeleton_map=smap, height_m=height, segment_lengths=lengths, path=path)
