"""Read Xsens MVNX files (the XML export of Xsens MVN) as a stream; `mvnx_write` writes them.

What this module relies on in the format, as the files of MVN 2018-2019 (MVNX version 4) and MVN 4.x
(version 3) write it:

* ``<subject frameRate="60">`` holds the nominal frame rate. The per-frame ``time`` attribute is in whole
  milliseconds (16 or 17 ms steps at 60 Hz, 4 ms at 240 Hz), so it is never used to derive the rate.
* ``<segments>`` lists the body segments in the order in which every per-frame field concatenates them.
  Each segment has named ``<point>`` elements with a position in the segment frame: ``<pos_b>`` in
  version 4, ``<pos_s>`` in version 3 [m]. The segment origin is the point the segment hangs from.
* ``<joints>`` connects segments: ``<connector1>Parent/point</connector1>`` and
  ``<connector2>Child/point</connector2>`` name the same physical point in both segments.
* ``<frame type="normal">`` carries ``<orientation>`` (a q0 q1 q2 q3 quaternion per segment, segment to
  world) and ``<position>`` (the segment origin in the world) [m], world Z-up; frames of other types
  (``identity``, ``tpose``, ``tpose-isb``, ``npose``) are calibration poses, not motion.
* ``<footContacts>`` (version 4) holds one 0/1 flag per ``<contactDefinition>`` (``LeftFoot_Heel``,
  ``LeftFoot_Toe``, ``RightFoot_Heel``, ``RightFoot_Toe``).

Segments become the joints of a :class:`~robostriker.mocap.motion.Skeleton`, named by their MVNX labels.
A few anatomical points are added as end sites, keeping their MVNX point labels as joint names (see
:data:`END_SITE_POINTS`): they give the performer's height (``pTopOfHead``), the sole (``pLeftHeelFoot``,
``pLeftToe``) and the hands' reach (``pLeftTopOfHand``).
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from os import PathLike
from pathlib import Path
from typing import BinaryIO
from xml.parsers.expat import ErrorString

import numpy as np

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import FloatArray, Motion, MotionMeta, Skeleton, local_from_global

__all__ = ["DEFAULT_CONTACT_LABELS", "END_SITE_POINTS", "NAMESPACE", "read_mvnx"]

logger = logging.getLogger(__name__)

#: Anatomical points that the reader turns into end sites (named by the point label) when a segment
#: defines them. Other points stay in ``meta.extra["mvnx_points"]``.
END_SITE_POINTS: tuple[str, ...] = (
    "pTopOfHead",
    "pRightTopOfHand",
    "pLeftTopOfHand",
    "pRightHeelFoot",
    "pRightToe",
    "pLeftHeelFoot",
    "pLeftToe",
)

#: The ``<footContacts>`` columns MVN writes, used when a file has footContacts but no definition.
DEFAULT_CONTACT_LABELS: tuple[str, ...] = ("LeftFoot_Heel", "LeftFoot_Toe", "RightFoot_Heel", "RightFoot_Toe")

_CALIBRATION_TYPES = ("identity", "tpose", "tpose-isb", "npose")
# A stored quaternion whose length is this far from 1 is corrupt rather than rounded: MVN writes six
# decimals, which leaves errors near 1e-6.
_QUAT_NORM_TOLERANCE = 1e-2
NAMESPACE = "http://www.xsens.com/mvn/mvnx"


def _local(tag: str) -> str:
    """Element name without its ``{namespace}`` prefix."""
    return tag.rpartition("}")[2]


class _Rows:
    """A growing (n, width) table of doubles, kept in blocks so that appending never copies old rows.

    Blocks double from 64 rows up to 4096, so a short file costs little and a long one adds 4096-row
    blocks that are later converted one at a time.
    """

    def __init__(self, width: int):
        self.width = width
        self.chunks: list[FloatArray] = []
        self.count = 0
        self.free = 0  # rows left in the last chunk

    def append(self, *parts: FloatArray) -> None:
        if self.free == 0:
            size = min(4096, 64 << len(self.chunks))
            self.chunks.append(np.empty((size, self.width)))
            self.free = size
        chunk = self.chunks[-1]
        row = chunk[len(chunk) - self.free]
        start = 0
        for part in parts:
            row[start : start + part.size] = part
            start += part.size
        self.count += 1
        self.free -= 1

    def __len__(self) -> int:
        return self.count

    def blocks(self) -> Iterator[tuple[int, FloatArray]]:
        """(index of the first row, rows) per block, as views."""
        first = 0
        for chunk in self.chunks:
            rows = chunk[: min(len(chunk), self.count - first)]
            yield first, rows
            first += len(rows)


class _Parser:
    """Consumes ``iterparse`` events and keeps only what the Motion needs, clearing elements as it goes."""

    def __init__(self, path: Path):
        self.path = path
        # Open elements, outermost first: the parent decides what an element means.
        self.stack: list[tuple[str, ET.Element]] = []
        self.version: str | None = None
        self.mvn_version: str | None = None
        self.subject: dict[str, str] = {}
        self.frame_rate: float | None = None
        self.segments: list[str] = []
        self.points: list[dict[str, FloatArray]] = []
        self.joints: list[tuple[str, str, str]] = []
        self.contact_labels: list[tuple[int, str]] = []
        # Normal frames, one row each: orientations (4 S), positions (3 S), footContacts (C), time.
        self.rows: _Rows | None = None
        self.n_contacts = 0
        self.calibration: dict[str, tuple[FloatArray, FloatArray]] = {}
        self.segment_count_at_frames: int | None = None

    def error(self, message: str, where: str | None = None) -> InputError:
        return InputError(message, path=self.path, where=where)

    # -- events ---------------------------------------------------------------------------------------

    def start(self, elem: ET.Element) -> None:
        name = _local(elem.tag)
        if not self.stack:
            if name != "mvnx":
                raise self.error(f"not an MVNX file: the root element is <{name}>, expected <mvnx>")
            self.version = elem.get("version")
        elif name == "mvn" and len(self.stack) == 1:
            self.mvn_version = elem.get("version")
        elif name == "subject" and len(self.stack) == 1:
            self.subject = dict(elem.attrib)
            self.frame_rate = self._frame_rate(elem.get("frameRate"))
        self.stack.append((name, elem))

    def end(self, elem: ET.Element) -> None:
        name = self.stack.pop()[0]
        if not self.stack:
            return
        parent_name, parent = self.stack[-1]
        if name == "segment" and parent_name == "segments":
            self._segment(elem)
            elem.clear()
        elif name == "joint" and parent_name == "joints":
            self._joint(elem)
            elem.clear()
        elif name == "contactDefinition" and parent_name == "footContactDefinition":
            self._contact_definition(elem)
        elif name == "frame" and parent_name == "frames":
            self._frame(elem)
            # Drop the finished frame from the tree as well as emptying it: a cleared element left in
            # its parent still costs memory, and an MVNX file can hold a million frames.
            elem.clear()
            parent.remove(elem)

    # -- header ---------------------------------------------------------------------------------------

    def _frame_rate(self, text: str | None) -> float:
        if text is None:
            raise self.error(
                "<subject> has no frameRate attribute; expected the frame rate in Hz", "<subject>"
            )
        try:
            rate = float(text)
        except ValueError:
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0.0):
            raise self.error(f"frameRate={text!r} is not a positive frame rate in Hz", "<subject>")
        return rate

    def _segment(self, elem: ET.Element) -> None:
        label = elem.get("label")
        where = f"<segment index={len(self.segments)}>"
        if not label:
            raise self.error("a <segment> has no label attribute", where)
        if label in self.segments:
            raise self.error(f"segment label {label!r} appears twice; segment labels must be unique", where)
        if self.segment_count_at_frames is not None:
            raise self.error(f"segment {label!r} is defined after the first frame", where)
        points: dict[str, FloatArray] = {}
        points_elem = next((c for c in elem if _local(c.tag) == "points"), None)
        for point in [] if points_elem is None else points_elem:
            if _local(point.tag) != "point":
                continue
            point_label = point.get("label")
            if not point_label:
                raise self.error(f"a <point> of segment {label!r} has no label attribute", where)
            pos_elem = next((c for c in point if _local(c.tag) in ("pos_b", "pos_s")), None)
            if pos_elem is None:
                raise self.error(
                    f"point {point_label!r} of segment {label!r} has no <pos_b> (or version 3 <pos_s>)",
                    where,
                )
            if point_label in points:
                logger.warning(
                    "%s: segment %s repeats point %s; keeping the first", self.path, label, point_label
                )
                continue
            what = f"point {point_label!r} of segment {label!r}"
            pos = self._numbers(pos_elem.text, 3, what, where)
            if not np.all(np.isfinite(pos)):
                raise self.error(f"{what} holds NaN or infinite values; expected finite numbers", where)
            points[point_label] = pos
        self.segments.append(label)
        self.points.append(points)

    def _joint(self, elem: ET.Element) -> None:
        label = elem.get("label") or f"joint {len(self.joints)}"
        texts = {_local(c.tag): (c.text or "").strip() for c in elem}
        if "connector1" not in texts or "connector2" not in texts:
            raise self.error(
                f'joint {label!r} needs <connector1> and <connector2> ("Segment/point")',
                f"<joint label={label}>",
            )
        self.joints.append((label, texts["connector1"], texts["connector2"]))

    def _contact_definition(self, elem: ET.Element) -> None:
        label = elem.get("label") or ""
        try:
            index = int(elem.get("index", str(len(self.contact_labels))))
        except ValueError:
            raise self.error(
                f"contactDefinition {label!r} has index={elem.get('index')!r}; expected an integer",
                "<footContactDefinition>",
            ) from None
        self.contact_labels.append((index, label))

    # -- frames ---------------------------------------------------------------------------------------

    def _frame(self, elem: ET.Element) -> None:
        n_seg = len(self.segments)
        kind = elem.get("type", "normal")
        ordinal = len(self.rows) if self.rows is not None else 0
        where = f"<frame index={ordinal}>" if kind == "normal" else f"<frame type={kind}>"
        if n_seg == 0:
            raise self.error("a <frame> comes before any <segment> definition", where)
        self.segment_count_at_frames = n_seg
        fields = {_local(c.tag): c.text for c in elem}
        for required in ("orientation", "position"):
            if required not in fields:
                raise self.error(
                    f"frame has no <{required}>; every frame needs orientation and position", where
                )
        # MVNX orientations are q0 q1 q2 q3 = w x y z, the toolkit's own order: no reordering here.
        quat = self._numbers(fields["orientation"], 4 * n_seg, "<orientation>", where, per=4)
        pos = self._numbers(fields["position"], 3 * n_seg, "<position>", where, per=3)
        if kind != "normal":
            if kind not in _CALIBRATION_TYPES:
                logger.warning("%s: keeping unknown frame type %r as a calibration pose", self.path, kind)
            if kind in self.calibration:
                logger.warning("%s: a second %r calibration frame is ignored", self.path, kind)
                return
            pos, quat = pos.reshape(n_seg, 3), quat.reshape(n_seg, 4)
            self._check(pos[None], quat[None], where)
            self.calibration[kind] = (pos, rot.normalize(quat))
            return
        has_contacts = "footContacts" in fields
        if self.rows is None:
            self.n_contacts = (len(self.contact_labels) or len(DEFAULT_CONTACT_LABELS)) if has_contacts else 0
            self.rows = _Rows(7 * n_seg + self.n_contacts + 1)
        elif has_contacts != (self.n_contacts > 0):
            raise self.error(
                "<footContacts> is present in some normal frames but not in others; "
                f"frame 0 {'has' if self.n_contacts else 'lacks'} it",
                where,
            )
        contacts = (
            self._numbers(fields["footContacts"], self.n_contacts, "<footContacts>", where)
            if has_contacts
            else np.empty(0)
        )
        time_text = elem.get("time")
        try:
            time_ms = float(time_text) if time_text is not None else math.nan
        except ValueError:
            time_ms = math.nan
        if not math.isfinite(time_ms):
            raise self.error(f"time={time_text!r}; expected the frame time in ms", where)
        self.rows.append(quat, pos, contacts, np.array([time_ms]))

    def _numbers(
        self, text: str | None, count: int, what: str, where: str, *, per: int | None = None
    ) -> FloatArray:
        """One field's numbers, parsed with one NumPy call rather than one ``float()`` per value.

        Finiteness is checked later, on all frames at once (see :meth:`_check`).
        """
        tokens = (text or "").split()
        if len(tokens) != count:
            detail = f" ({per} per segment for {count // per} segments)" if per else ""
            raise self.error(f"{what} has {len(tokens)} values, expected {count}{detail}", where)
        try:
            return np.array(tokens, dtype=np.float64)
        except ValueError:
            raise self.error(
                f"{what} holds a value that is not a number; expected {count} numbers", where
            ) from None

    def _check(
        self,
        pos: FloatArray,
        quat: FloatArray,
        first: int | str,
        contacts: FloatArray | None = None,
    ) -> None:
        """Reject non-finite values, non-unit quaternions and footContacts other than 0/1.

        Args:
            pos, quat: (m, S, 3) and (m, S, 4) values of ``m`` frames in file segment order.
            first: Index of the first of those normal frames, or the location of a calibration frame.
            contacts: (m, C) footContacts flags, if any.
        """

        def where(k: int) -> str:
            return first if isinstance(first, str) else f"<frame index={first + k}>"

        for what, values in (("<orientation>", quat), ("<position>", pos), ("<footContacts>", contacts)):
            if values is None:
                continue
            finite = np.isfinite(values).reshape(len(values), -1).all(axis=1)
            if not finite.all():
                k = int(np.argmin(finite))
                raise self.error(f"{what} holds NaN or infinite values; expected finite numbers", where(k))
        norm = np.linalg.norm(quat, axis=-1)
        bad = np.abs(norm - 1.0) > _QUAT_NORM_TOLERANCE
        if bad.any():
            k, s = (int(i[0]) for i in np.nonzero(bad))
            raise self.error(
                f"<orientation> of segment {self.segments[s]!r} has length {norm[k, s]:.6g}; "
                "expected a unit quaternion",
                where(k),
            )
        if contacts is not None and not np.all((contacts == 0.0) | (contacts == 1.0)):
            k = int(np.argmin(np.all((contacts == 0.0) | (contacts == 1.0), axis=1)))
            raise self.error(f"<footContacts> must hold 0 or 1 flags, got {contacts[k].tolist()}", where(k))

    # -- assembly -------------------------------------------------------------------------------------

    def motion(self) -> Motion:
        if not self.segments:
            raise self.error("not an MVNX file: no <segment> definitions under <subject><segments>")
        if self.frame_rate is None:
            raise self.error("no <subject frameRate=...>; expected the frame rate in Hz")
        if self.rows is None or len(self.rows) == 0:
            raise self.error('no <frame type="normal"> frames; the file holds no motion')

        order, seg_parents, seg_offsets, joint_meta = self._tree()
        n_seg = len(order)
        end_names, end_parents, end_offsets = [], [], []
        for new_index, s in enumerate(order):
            for label, pos in self.points[s].items():
                if label in END_SITE_POINTS and label not in end_names:
                    end_names.append(label)
                    end_parents.append(new_index)
                    end_offsets.append(pos)
        names = tuple(self.segments[s] for s in order) + tuple(end_names)
        n_joints = len(names)
        offsets = np.zeros((n_joints, 3))
        offsets[:n_seg] = seg_offsets
        if end_offsets:
            offsets[n_seg:] = np.stack(end_offsets)
        skeleton = Skeleton(
            names=names,
            parents=np.array([*seg_parents, *end_parents], dtype=np.int64),
            offsets=offsets,
            is_end_site=np.arange(n_joints) >= n_seg,
        )

        # Validate and convert block by block, so that temporaries stay small next to the result.
        rows, n_frames, c = self.rows, len(self.rows), self.n_contacts
        local_pos = np.empty((n_frames, n_joints, 3))
        local_quat = rot.identity(n_frames, n_joints)
        local_pos[:, n_seg:] = offsets[n_seg:]
        raw = np.empty((n_frames, c), dtype=bool)
        time_ms = np.empty(n_frames)
        for first, block in rows.blocks():
            m = len(block)
            quat_w = block[:, : 4 * n_seg].reshape(m, n_seg, 4)
            pos_w = block[:, 4 * n_seg : 7 * n_seg].reshape(m, n_seg, 3)
            contacts = block[:, 7 * n_seg : 7 * n_seg + c] if c else None
            self._check(pos_w, quat_w, first, contacts)
            frames = slice(first, first + m)
            local_pos[frames, :n_seg], local_quat[frames, :n_seg] = local_from_global(
                skeleton.parents[:n_seg], pos_w[:, order], rot.normalize(quat_w[:, order])
            )
            if contacts is not None:
                raw[frames] = contacts != 0.0
            time_ms[frames] = block[:, -1]

        extra: dict[str, object] = {
            "mvnx_version": self.version or "",
            "time_ms": time_ms.astype(np.int64) if np.all(time_ms == np.round(time_ms)) else time_ms,
            "calibration": {
                kind: {"pos": pos[order], "quat": quat[order]}
                for kind, (pos, quat) in self.calibration.items()
            },
            "mvnx_points": {self.segments[s]: dict(self.points[s]) for s in order},
            "mvnx_joints": joint_meta,
            "subject": dict(self.subject),
        }
        if self.mvn_version is not None:
            extra["mvn_version"] = self.mvn_version
        foot_contacts = None
        if c:
            labels = self._contact_columns()
            if len(labels) != c:
                raise self.error(
                    f"<footContactDefinition> lists {len(labels)} contacts but frames hold {c}",
                    "<footContactDefinition>",
                )
            extra["foot_contacts_raw"] = raw
            extra["foot_contact_labels"] = labels
            left = [i for i, lab in enumerate(labels) if lab.startswith("Left")]
            right = [i for i, lab in enumerate(labels) if lab.startswith("Right")]
            if left and right:
                foot_contacts = np.stack((raw[:, left].any(axis=1), raw[:, right].any(axis=1)), axis=1)
            else:
                logger.warning("%s: footContacts labels %s name no Left/Right foot", self.path, labels)
        meta = MotionMeta(
            source=str(self.path),
            format="mvnx",
            length_unit="m",
            unit_scale=1.0,
            up_axis="z",
            foot_contacts=foot_contacts,
            extra=extra,
        )
        return Motion(
            skeleton=skeleton, fps=self.frame_rate, local_pos=local_pos, local_quat=local_quat, meta=meta
        )

    def _contact_columns(self) -> tuple[str, ...]:
        if not self.contact_labels:
            return DEFAULT_CONTACT_LABELS
        indices = sorted(i for i, _ in self.contact_labels)
        if indices != list(range(len(indices))):
            raise self.error(
                f"contactDefinition indices are {indices}; expected 0..{len(indices) - 1}",
                "<footContactDefinition>",
            )
        return tuple(label for _, label in sorted(self.contact_labels))

    def _tree(self) -> tuple[list[int], list[int], FloatArray, tuple[tuple[str, str, str, str, str], ...]]:
        """Segment order (parents first), parent per segment, rest offsets and the joint connectors."""
        index = {label: i for i, label in enumerate(self.segments)}
        parent = [-1] * len(self.segments)
        offsets = np.zeros((len(self.segments), 3))
        joint_meta = []
        for label, c1, c2 in self.joints:
            where = f"<joint label={label}>"
            (p, p_point), (c, c_point) = self._connector(c1, index, where), self._connector(c2, index, where)
            if parent[c] >= 0:
                raise self.error(
                    f"segment {self.segments[c]!r} has two parents; MVNX joints must form a tree", where
                )
            if c == p:
                raise self.error(f"joint connects segment {self.segments[c]!r} to itself", where)
            parent[c] = p
            # Both connectors name the same physical point; with all segments at rest (identity
            # orientations) the child origin therefore sits at p_point - c_point in the parent frame.
            offsets[c] = self.points[p][p_point] - self.points[c][c_point]
            joint_meta.append((label, self.segments[p], p_point, self.segments[c], c_point))
        roots = [i for i, p in enumerate(parent) if p < 0]
        if len(roots) != 1:
            names = ", ".join(self.segments[i] for i in roots)
            raise self.error(
                f"<joints> leave {len(roots)} segments without a parent ({names}); "
                "expected one root, the Pelvis"
            )
        if all(p < i for i, p in enumerate(parent) if p >= 0):
            order = list(range(len(self.segments)))
        else:
            # Depth-first from the root keeps siblings in file order and puts every parent first.
            children: dict[int, list[int]] = {}
            for i, p in enumerate(parent):
                children.setdefault(p, []).append(i)
            order, todo = [], [roots[0]]
            while todo:
                i = todo.pop()
                order.append(i)
                todo.extend(reversed(children.get(i, [])))
            if len(order) != len(self.segments):
                lost = ", ".join(
                    self.segments[i] for i in sorted(set(range(len(self.segments))) - set(order))
                )
                raise self.error(f"<joints> form a cycle: segments {lost} are not connected to the root")
        new_index = {s: k for k, s in enumerate(order)}
        new_parents = [-1 if parent[s] < 0 else new_index[parent[s]] for s in order]
        return order, new_parents, offsets[order], tuple(joint_meta)

    def _connector(self, text: str, index: Mapping[str, int], where: str) -> tuple[int, str]:
        segment, slash, point = text.partition("/")
        if not slash:
            raise self.error(f'connector {text!r} is not of the form "Segment/point"', where)
        if segment not in index:
            raise self.error(
                f"connector {text!r} names no known segment; valid segments: {', '.join(index)}", where
            )
        points = self.points[index[segment]]
        if point not in points:
            raise self.error(
                f"connector {text!r}: segment {segment!r} has no point {point!r}; "
                f"valid points: {', '.join(points)}",
                where,
            )
        return index[segment], point


def read_mvnx(path: str | PathLike[str], *, max_bytes: int = 2 * 1024**3) -> Motion:
    """Read an Xsens MVNX file (version 3 or 4) into a :class:`Motion`.

    The file is streamed (``iterparse``) and every frame element is dropped once parsed, so memory grows
    with the numbers kept, not with the XML text.

    Args:
        path: The ``.mvnx`` file.
        max_bytes: Refuse files larger than this [bytes], checked before parsing.

    Returns:
        A Motion whose first joints are the MVNX segments (parents first, file order where it allows) and
        whose last joints are the end sites of :data:`END_SITE_POINTS` the file defines. Lengths are in
        m, the world is Z-up. ``meta.extra`` holds ``mvnx_version``, ``time_ms`` (T,) as stored,
        ``calibration`` ({type: {"pos": (S, 3), "quat": (S, 4)}} for identity/tpose/tpose-isb/npose
        frames, segment order), ``mvnx_points`` ({segment: {point: (3,) [m]}}), ``mvnx_joints``
        ((label, parent, parent point, child, child point), ...), ``subject`` (its attributes) and,
        where the file has footContacts, ``foot_contacts_raw`` (T, C) bool with ``foot_contact_labels``.

    Raises:
        InputError: For anything that is not a well-formed, consistent MVNX file.
    """
    file = Path(path)
    try:
        size = file.stat().st_size
    except OSError as err:
        raise InputError(f"cannot read the file: {err.strerror}", path=file) from None
    if size > max_bytes:
        raise InputError(
            f"the file is {size} bytes, above max_bytes={max_bytes}; pass a larger max_bytes to read it",
            path=file,
        )
    parser = _Parser(file)
    try:
        with file.open("rb") as stream:
            for event, elem in _xml_events(stream, file):
                if event == "start":
                    parser.start(elem)
                else:
                    parser.end(elem)
    except OSError as err:
        raise InputError(f"cannot read the file: {err.strerror or err}", path=file) from None
    return parser.motion()


def _xml_events(stream: BinaryIO, file: Path) -> Iterator[tuple[str, ET.Element]]:
    """``iterparse`` start/end events, with every parser failure turned into an :class:`InputError`.

    Only the parser's own exceptions are translated here, so a bug in the event handling still
    surfaces as itself.
    """
    events = ET.iterparse(stream, events=("start", "end"))
    while True:
        try:
            event, elem = next(events)
        except StopIteration:
            return
        except ET.ParseError as err:
            line, column = err.position
            raise InputError(
                f"malformed XML ({ErrorString(err.code)}); expected a well-formed MVNX document",
                path=file,
                where=f"line {line}, column {column + 1}",
            ) from None
        except (LookupError, ValueError) as err:
            # expat refuses encodings it does not know ("unknown encoding: ...") or cannot handle
            # (multi-byte ones) with these, before it reports any position.
            raise InputError(
                f"the XML declaration names an encoding that cannot be read ({err}); expected UTF-8",
                path=file,
                where="line 1",
            ) from None
        yield event, elem
