"""Write Biovision Hierarchy (BVH) files that :mod:`robostriker.mocap.bvh` reads back unchanged.

The writer follows the reader's conventions (intrinsic Euler channels in degrees, position channels that
replace the OFFSET, End Sites as leaves), so a clip written here and read back has the same joints,
rotations, translations and frame rate.
"""

from __future__ import annotations

import warnings
from os import PathLike
from pathlib import Path

import numpy as np

from robostriker.mocap import rotations as rot
from robostriker.mocap.atomic import atomic_write
from robostriker.mocap.bvh import EULER_ORDERS, fps_from_frame_time
from robostriker.mocap.motion import FloatArray, Motion

__all__ = ["write_bvh"]


def write_bvh(
    motion: Motion, path: str | PathLike[str], *, euler_order: str = "ZXY", precision: int = 6
) -> None:
    """Write a clip as a BVH file, atomically.

    The root gets 6 channels (positions, then rotations); every other joint gets 3 rotation channels,
    or 6 where its translation differs from the skeleton's offset (by more than ``precision`` shows)
    in some frame. End sites are written as
    ``End Site`` blocks (their names are not stored by BVH and read back as ``<parent>_End``).
    Joints are written depth-first, so a clip whose joints are not in depth-first order reads back
    with the same joints in that order.

    Args:
        motion: The clip; values are written as they are (no unit or axis conversion).
        path: Destination; it is replaced only once the whole file is written.
        euler_order: Rotation channel order, e.g. ``"ZXY"`` for ``Zrotation Xrotation Yrotation``
            (intrinsic, as the reader interprets it).
        precision: Digits after the decimal point for offsets, positions and angles [deg].

    Raises:
        ValueError: The clip cannot be written as BVH (no frames, non-finite values, names with
            whitespace or duplicates, an end site with children or a moving end site) or an option is
            invalid.
    """
    if euler_order not in EULER_ORDERS:
        raise ValueError(f"euler_order: expected one of {', '.join(EULER_ORDERS)}, got {euler_order!r}")
    if not isinstance(precision, int) or not 0 <= precision <= 17:
        raise ValueError(f"precision: expected an integer number of decimals in 0..17, got {precision!r}")
    skeleton = motion.skeleton
    _check_writable(motion)

    children: list[list[int]] = [[] for _ in range(skeleton.num_joints)]
    for j, p in enumerate(skeleton.parents[1:], start=1):
        children[int(p)].append(j)
    # A joint needs position channels when its translation differs from its offset in some frame by
    # more than the written decimals can show.
    drift = np.abs(motion.local_pos - skeleton.offsets[None]).max(axis=(0, 2), initial=0.0)
    moves = drift > 0.5 * 10.0**-precision
    moves[0] = True

    number = f"{{:.{precision}f}}"
    hierarchy = ["HIERARCHY"]
    written: list[int] = []  # Joints with channels, in the order their values appear in a frame.
    stack: list[tuple[int, int]] = [(0, 0)]  # (joint, depth); joint -1 closes a block at that depth.
    while stack:
        j, depth = stack.pop()
        indent = "\t" * depth
        if j < 0:
            hierarchy.append(indent + "}")
            continue
        offset = " ".join(number.format(v + 0.0) for v in skeleton.offsets[j])
        if skeleton.is_end_site[j]:
            hierarchy += [f"{indent}End Site", f"{indent}{{", f"{indent}\tOFFSET {offset}", f"{indent}}}"]
            continue
        keyword = "ROOT" if depth == 0 else "JOINT"
        rotations = " ".join(f"{axis}rotation" for axis in euler_order)
        channels = f"6 Xposition Yposition Zposition {rotations}" if moves[j] else f"3 {rotations}"
        hierarchy += [
            f"{indent}{keyword} {skeleton.names[j]}",
            f"{indent}{{",
            f"{indent}\tOFFSET {offset}",
            f"{indent}\tCHANNELS {channels}",
        ]
        written.append(j)
        stack.append((-1, depth))
        stack.extend((c, depth + 1) for c in reversed(children[j]))

    with warnings.catch_warnings():
        # SciPy warns at gimbal lock; the angles it returns still compose to the right rotation.
        warnings.simplefilter("ignore", UserWarning)
        angles = rot.to_euler(euler_order, motion.local_quat[:, written], degrees=True)
    # Unwrapping over time keeps each angle curve continuous (no 180 -> -180 jumps) without changing
    # any rotation, which keyframe tools and resamplers that read the file appreciate.
    angles = np.asarray(np.unwrap(angles, period=360.0, axis=0), dtype=np.float64)
    columns: list[FloatArray] = []
    for k, j in enumerate(written):
        if moves[j]:
            columns.append(motion.local_pos[:, j])
        columns.append(angles[:, k])
    frames = np.concatenate(columns, axis=1) + 0.0  # "+ 0.0" turns -0.0 into 0.0.
    row = " ".join([f"%.{precision}f"] * frames.shape[1])

    text = "\n".join(
        [
            *hierarchy,
            "MOTION",
            f"Frames: {motion.num_frames}",
            f"Frame Time: {_frame_time_text(motion)}",
            *(row % tuple(values) for values in frames.tolist()),
            "",
        ]
    )
    _write_atomic(Path(path), text)


def _check_writable(motion: Motion) -> None:
    skeleton = motion.skeleton
    if motion.num_frames == 0 or skeleton.num_joints == 0:
        raise ValueError(
            f"motion: expected at least one frame and one joint, got {motion.num_frames} frames and "
            f"{skeleton.num_joints} joints"
        )
    if not (np.isfinite(motion.local_pos).all() and np.isfinite(motion.local_quat).all()):
        raise ValueError("motion: expected finite local_pos and local_quat, found NaN or inf")
    if not np.isfinite(skeleton.offsets).all():
        raise ValueError("motion: expected finite skeleton offsets, found NaN or inf")
    seen: set[str] = set()
    for name in skeleton.names:
        if not name or name != " ".join(name.split()) or "{" in name or "}" in name:
            raise ValueError(
                f"motion: joint name {name!r} cannot be written to BVH: expected no braces and no "
                "whitespace other than single inner spaces"
            )
        if name in seen:
            raise ValueError(f"motion: joint name {name!r} appears twice; BVH needs unique names")
        seen.add(name)
    if skeleton.is_end_site[0]:
        raise ValueError(f"motion: the root {skeleton.names[0]!r} is an end site; a BVH root needs channels")
    ends = np.flatnonzero(skeleton.is_end_site)
    parents_of_ends = np.isin(skeleton.parents, ends)
    if parents_of_ends.any():
        child = int(np.flatnonzero(parents_of_ends)[0])
        raise ValueError(
            f"motion: end site {skeleton.names[skeleton.parents[child]]!r} has a child "
            f"{skeleton.names[child]!r}; a BVH End Site is a leaf"
        )
    for j in ends:
        if not np.allclose(motion.local_pos[:, j], skeleton.offsets[j], rtol=1e-9, atol=1e-12):
            raise ValueError(
                f"motion: end site {skeleton.names[j]!r} moves relative to its parent; a BVH End Site "
                "holds only a fixed OFFSET"
            )


def _frame_time_text(motion: Motion) -> str:
    """The shortest ``Frame Time`` text that reads back as ``motion.fps``.

    Integer and NTSC rates always read back exactly (the reader snaps them). Other rates do too where
    some float frame time has ``motion.fps`` as its reciprocal; where none has (the reciprocal skips some
    floats), the closest one is written, 1 ulp away.
    """
    stored = motion.meta.extra.get("frame_time")
    if isinstance(stored, float) and fps_from_frame_time(stored) == motion.fps:
        return repr(stored)  # Keep a BVH source's own frame time.
    frame_time = 1.0 / motion.fps
    nearby = [frame_time]
    for direction in (0.0, np.inf):
        value = frame_time
        for _ in range(3):
            value = float(np.nextafter(value, direction))
            nearby.append(value)
    for digits in range(6, 18):
        for value in nearby:
            text = f"{value:.{digits}g}"
            if fps_from_frame_time(float(text)) == motion.fps:
                return text
    best = min(nearby, key=lambda value: abs(fps_from_frame_time(value) - motion.fps))
    return repr(best)


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :mod:`robostriker.mocap.atomic`)."""
    atomic_write(path, text)
