"""Write Xsens MVNX (version 4) files that :mod:`robostriker.mocap.mvnx` reads back.

The writer streams one frame per line to a temporary file beside the destination and renames it into
place, so a long clip never sits in memory as an XML tree and a failed write leaves nothing behind.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from os import PathLike
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robostriker.mocap import rotations as rot
from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.motion import FloatArray, Motion
from robostriker.mocap.mvnx import DEFAULT_CONTACT_LABELS, NAMESPACE
from robostriker.mocap.normalize import rest_positions

__all__ = ["write_mvnx"]


def write_mvnx(
    motion: Motion,
    path: str | PathLike[str],
    *,
    foot_contacts: ArrayLike | None = None,
    calibration: Mapping[str, Mapping[str, ArrayLike]] | None = None,
    frame_rate: float | None = None,
    precision: int | None = None,
) -> None:
    """Write a Motion as an MVNX version 4 file that :func:`read_mvnx` reads back.

    Every non-end-site joint becomes a segment. Its points are those in ``meta.extra["mvnx_points"]``
    (if the motion was read from MVNX), the joint connectors (labelled as in ``meta.extra["mvnx_joints"]``,
    else ``j<Child>``) placed from the skeleton offsets, and one point per end site, labelled with the end
    site's name. Only end sites named in :data:`END_SITE_POINTS` come back as end sites when read.

    Args:
        motion: The clip, in m and world Z-up (MVNX has no unit or axis field).
        path: Output file; written to a temporary file beside it, then renamed into place.
        foot_contacts: (T, 2) left/right or (T, C) flags for ``foot_contact_labels``; defaults to
            ``meta.extra["foot_contacts_raw"]`` or else ``meta.foot_contacts`` (heel and toe both set).
        calibration: {type: {"pos": (S, 3), "quat": (S, 4)}} calibration poses; defaults to
            ``meta.extra["calibration"]`` or else identity and tpose frames of the rest pose.
        frame_rate: The ``frameRate`` to store [Hz]; defaults to ``motion.fps``.
        precision: Decimals per value; None writes the shortest text that reads back to the same double.
    """
    skel = motion.skeleton
    seg = [j for j in range(skel.num_joints) if not skel.is_end_site[j]]
    seg_of = {j: k for k, j in enumerate(seg)}
    if not seg or skel.is_end_site[0]:
        raise ValueError("motion: the skeleton needs a root joint that is not an end site")
    if motion.num_frames == 0:
        raise ValueError("motion: expected at least one frame, got none")
    for name in skel.names:
        if "/" in name or not name:
            raise ValueError(
                f"motion: joint name {name!r} cannot be an MVNX label: expected a non-empty name without '/'"
            )
    for j in range(1, skel.num_joints):
        if int(skel.parents[j]) not in seg_of:
            raise ValueError(
                f"motion: joint {skel.names[j]!r} hangs from an end site; MVNX points need a segment"
            )
    rate = motion.fps if frame_rate is None else float(frame_rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"frame_rate: expected a positive frame rate in Hz, got {frame_rate}")
    if precision is not None and not 0 <= precision <= 17:
        raise ValueError(f"precision: expected None or 0..17 decimals, got {precision}")

    pos_w, quat_w = motion.global_transforms()
    pos_w, quat_w = pos_w[:, seg], rot.normalize(quat_w[:, seg])
    if not (np.all(np.isfinite(pos_w)) and np.all(np.isfinite(quat_w))):
        raise ValueError("motion: the world transforms hold NaN or infinite values")
    n_frames, n_seg = pos_w.shape[:2]
    names = [skel.names[j] for j in seg]

    points, joints = _segment_points(motion, seg, seg_of)
    contacts, contact_labels = _contacts_to_write(motion, foot_contacts, n_frames)
    poses = _calibration_to_write(motion, calibration, seg, n_seg)
    time_ms = _times_to_write(motion, rate, n_frames)

    def fmt(values: FloatArray) -> str:
        flat = np.asarray(values, dtype=np.float64).reshape(-1)
        if precision is None:
            return " ".join(repr(v) for v in flat.tolist())
        # Rounding first and adding 0.0 turns a tiny negative into "0.000000" rather than "-0.000000".
        return " ".join(f"{v:.{precision}f}" for v in (np.round(flat, precision) + 0.0).tolist())

    subject = motion.meta.extra.get("subject")
    label = subject.get("label", "robostriker") if isinstance(subject, Mapping) else "robostriker"
    rate_text = str(int(rate)) if rate == int(rate) else repr(rate)

    def lines() -> Iterator[str]:
        yield '<?xml version="1.0" encoding="UTF-8"?>\n'
        yield f'<mvnx xmlns="{NAMESPACE}" version="4">\n'
        yield '\t<mvn version="robostriker" build="robostriker.mocap.mvnx"/>\n'
        yield f'\t<subject label={quoteattr(str(label))} frameRate="{rate_text}" segmentCount="{n_seg}">\n'
        yield "\t\t<segments>\n"
        for k, name in enumerate(names):
            yield f'\t\t\t<segment label={quoteattr(name)} id="{k + 1}">\n\t\t\t\t<points>\n'
            for point_label, pos in points[k].items():
                yield f"\t\t\t\t\t<point label={quoteattr(point_label)}>\n"
                yield f"\t\t\t\t\t\t<pos_b>{fmt(pos)}</pos_b>\n\t\t\t\t\t</point>\n"
            yield "\t\t\t\t</points>\n\t\t\t</segment>\n"
        yield "\t\t</segments>\n\t\t<joints>\n"
        for joint_label, parent, p_point, child, c_point in joints:
            yield f"\t\t\t<joint label={quoteattr(joint_label)}>\n"
            yield f"\t\t\t\t<connector1>{escape(parent + '/' + p_point)}</connector1>\n"
            yield f"\t\t\t\t<connector2>{escape(child + '/' + c_point)}</connector2>\n\t\t\t</joint>\n"
        yield "\t\t</joints>\n"
        if contacts is not None:
            yield "\t\t<footContactDefinition>\n"
            for i, contact_label in enumerate(contact_labels):
                yield f'\t\t\t<contactDefinition label={quoteattr(contact_label)} index="{i}"/>\n'
            yield "\t\t</footContactDefinition>\n"
        yield f'\t\t<frames segmentCount="{n_seg}" sensorCount="0" jointCount="{len(joints)}">\n'
        for kind, (pose_pos, pose_quat) in poses.items():
            # MVNX quaternions are q0 q1 q2 q3 = w x y z, the toolkit's own order: no reordering.
            yield f'\t\t\t<frame time="0" tc="00:00:00:00" ms="0" type={quoteattr(kind)}>\n'
            yield f"\t\t\t\t<orientation>{fmt(pose_quat)}</orientation>\n"
            yield f"\t\t\t\t<position>{fmt(pose_pos)}</position>\n\t\t\t</frame>\n"
        per_second = max(1, round(rate))
        for t in range(n_frames):
            stamp = time_ms[t]
            stamp_text = str(int(stamp)) if stamp == int(stamp) else repr(float(stamp))
            tc = _timecode(t, per_second)
            yield f'\t\t\t<frame time="{stamp_text}" index="{t}" tc="{tc}" ms="{stamp_text}" type="normal">\n'
            yield f"\t\t\t\t<orientation>{fmt(quat_w[t])}</orientation>\n"
            yield f"\t\t\t\t<position>{fmt(pos_w[t])}</position>\n"
            if contacts is not None:
                flags = " ".join("1" if c else "0" for c in contacts[t])
                yield f"\t\t\t\t<footContacts>{flags}</footContacts>\n"
            yield "\t\t\t</frame>\n"
        yield "\t\t</frames>\n\t</subject>\n</mvnx>\n"

    _atomic_write_lines(Path(path), lines())


def _segment_points(
    motion: Motion, seg: list[int], seg_of: Mapping[int, int]
) -> tuple[list[dict[str, FloatArray]], list[tuple[str, str, str, str, str]]]:
    """Point definitions per segment and the joint connectors, consistent with the skeleton offsets."""
    skel = motion.skeleton
    stored_points = motion.meta.extra.get("mvnx_points")
    stored_joints = motion.meta.extra.get("mvnx_joints")
    labels: dict[tuple[str, str], tuple[str, str, str]] = {}
    if isinstance(stored_joints, tuple | list):
        for entry in stored_joints:
            if isinstance(entry, tuple | list) and len(entry) == 5:
                label, parent, p_point, child, c_point = (str(x) for x in entry)
                labels[(parent, child)] = (label, p_point, c_point)
    points: list[dict[str, FloatArray]] = []
    for j in seg:
        stored = stored_points.get(skel.names[j]) if isinstance(stored_points, Mapping) else None
        points.append({str(k): np.asarray(v, dtype=np.float64) for k, v in stored.items()} if stored else {})
    joints = []
    for j in seg[1:]:
        parent, child = skel.names[int(skel.parents[j])], skel.names[j]
        label, p_point, c_point = labels.get((parent, child), (f"j{child}", f"j{child}", f"j{child}"))
        child_points = points[seg_of[j]]
        if c_point not in child_points:
            # A new segment hangs from its own origin; keep that point first, as MVN does.
            child_points_new = {c_point: np.zeros(3)}
            child_points_new.update(child_points)
            points[seg_of[j]] = child_points = child_points_new
        joints.append((label, parent, p_point, child, c_point))
    for (_, _, p_point, _, c_point), j in zip(joints, seg[1:], strict=True):
        p = seg_of[int(skel.parents[j])]
        # The connector is one physical point: in the parent frame at rest it lies at the child's
        # offset plus the point's position in the child frame.
        points[p][p_point] = skel.offsets[j] + points[seg_of[j]][c_point]
    for j in range(skel.num_joints):
        if skel.is_end_site[j]:
            points[seg_of[int(skel.parents[j])]][skel.names[j]] = np.array(skel.offsets[j], dtype=np.float64)
    return points, joints


def _contacts_to_write(
    motion: Motion, foot_contacts: ArrayLike | None, n_frames: int
) -> tuple[NDArray[np.bool_] | None, tuple[str, ...]]:
    extra = motion.meta.extra
    stored_labels = extra.get("foot_contact_labels")
    labels = (
        tuple(str(x) for x in stored_labels)
        if isinstance(stored_labels, tuple | list)
        else DEFAULT_CONTACT_LABELS
    )
    if foot_contacts is None:
        raw = extra.get("foot_contacts_raw")
        lr = motion.meta.foot_contacts
        # The raw columns win unless meta.foot_contacts was changed since they were read.
        if (
            isinstance(raw, np.ndarray)
            and raw.shape == (n_frames, len(labels))
            and (lr is None or np.array_equal(_left_right(raw, labels), np.asarray(lr, dtype=bool)))
        ):
            return raw.astype(bool), labels
        if lr is None:
            return None, labels
        foot_contacts = lr
    flags = np.asarray(foot_contacts, dtype=bool)
    if flags.ndim != 2 or flags.shape[0] != n_frames or flags.shape[1] not in (2, len(labels)):
        raise ValueError(
            f"foot_contacts: expected shape ({n_frames}, 2) or ({n_frames}, {len(labels)}), got {flags.shape}"
        )
    if flags.shape[1] == len(labels):
        return flags, labels
    # Left/right stance only: mark both the heel and the toe of the stance foot.
    return flags[:, [0, 0, 1, 1]], DEFAULT_CONTACT_LABELS


def _left_right(raw: NDArray[np.bool_], labels: tuple[str, ...]) -> NDArray[np.bool_]:
    left = [i for i, lab in enumerate(labels) if lab.startswith("Left")]
    right = [i for i, lab in enumerate(labels) if lab.startswith("Right")]
    return np.stack((raw[:, left].any(axis=1), raw[:, right].any(axis=1)), axis=1)


def _calibration_to_write(
    motion: Motion, calibration: Mapping[str, Mapping[str, ArrayLike]] | None, seg: list[int], n_seg: int
) -> dict[str, tuple[FloatArray, FloatArray]]:
    if calibration is None:
        stored = motion.meta.extra.get("calibration")
        # Poses read with the clip are kept only while they still fit its segments.
        if isinstance(stored, Mapping) and stored and all(_fits(pose, n_seg) for pose in stored.values()):
            calibration = stored
    if calibration is None:
        # The rest pose is the only pose a Motion knows; it stands in for both calibration frames,
        # with the lowest joint on the floor (z = 0).
        rest_pos = rest_positions(motion.skeleton)
        pos = rest_pos[seg] - np.array([0.0, 0.0, rest_pos[:, 2].min()])
        quat = rot.identity(n_seg)
        return {"identity": (pos, quat), "tpose": (pos.copy(), quat.copy())}
    poses = {}
    for kind, pose in calibration.items():
        pos = np.asarray(pose["pos"], dtype=np.float64)
        quat = np.asarray(pose["quat"], dtype=np.float64)
        if pos.shape != (n_seg, 3) or quat.shape != (n_seg, 4):
            raise ValueError(
                f"calibration[{kind!r}]: expected pos ({n_seg}, 3) and quat ({n_seg}, 4), "
                f"got {pos.shape} and {quat.shape}"
            )
        poses[str(kind)] = (pos, rot.normalize(quat))
    return poses


def _fits(pose: object, n_seg: int) -> bool:
    """Whether ``pose`` is a {"pos": (S, 3), "quat": (S, 4)} calibration pose for ``n_seg`` segments."""
    if not (isinstance(pose, Mapping) and "pos" in pose and "quat" in pose):
        return False
    return np.shape(pose["pos"]) == (n_seg, 3) and np.shape(pose["quat"]) == (n_seg, 4)


def _times_to_write(motion: Motion, rate: float, n_frames: int) -> FloatArray:
    stored = motion.meta.extra.get("time_ms")
    if isinstance(stored, np.ndarray) and stored.shape == (n_frames,) and np.all(np.isfinite(stored)):
        return stored.astype(np.float64)
    # MVN stores whole milliseconds; rounding the exact times keeps the same 16/17 ms pattern.
    return np.round(np.arange(n_frames) * 1000.0 / rate)


def _timecode(frame: int, per_second: int) -> str:
    seconds, frames = divmod(frame, per_second)
    minutes, seconds = divmod(seconds, 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours:02d}:{minutes:02d}:{seconds:02d}:{frames:02d}"


def _atomic_write_lines(path: Path, lines: Iterator[str]) -> None:
    """Stream text lines to a temporary file beside ``path`` and rename it over ``path``."""
    with atomic_path(path) as tmp, tmp.open("x", encoding="utf-8", newline="\n") as stream:
        stream.writelines(lines)
