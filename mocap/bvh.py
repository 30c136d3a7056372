"""Read Biovision Hierarchy (BVH) files (:mod:`robostriker.mocap.bvh_write` writes them).

A BVH file is a joint tree (``HIERARCHY``) followed by one line of channel values per frame (``MOTION``).
The reader follows the format rather than any one exporter: any depth, any number of channels on any
joint, any Euler order per joint, position channels on any joint, End Sites, CRLF or CR line endings,
tabs, scientific notation and namespaced joint names. It returns the clip in the file's own length unit
and axes; converting to metres and Z-up is a separate step.

Conventions the reader applies:

* The rotation channels of a joint compose intrinsically in their listed order, angles in degrees:
  ``Zrotation Xrotation Yrotation`` is ``R = Rz · Rx · Ry`` (SciPy's upper-case ``"ZXY"``).
* Position channels *replace* the joint's OFFSET in that frame (axis by axis; an axis without a channel
  keeps the OFFSET's value), so a root OFFSET and root position channels never add up.
  :attr:`Skeleton.offsets` keeps the OFFSETs, i.e. the rest skeleton.
* End Sites become joints named ``<parent>_End`` (numbered if a name is taken) with identity rotation and
  their OFFSET as translation.
* The frame rate is ``1 / Frame Time``, snapped to the nearest integer rate, or to the nearest NTSC rate
  ``k · 1000/1001``, when that is within 1e-4 relative: files round the frame time to a few digits
  (``0.0166667``, ``0.033333``), and 59.9988 Hz is not what the recording ran at. The exact value read
  is kept in ``meta.extra["frame_time"]``.

Every problem with the input raises :class:`~robostriker.mocap.errors.InputError` naming the file, the
line and what was expected.
"""

from __future__ import annotations

import logging
import math
import os
import re
from dataclasses import dataclass
from os import PathLike
from typing import NoReturn

import numpy as np

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import FloatArray, Motion, MotionMeta, Skeleton

logger = logging.getLogger(__name__)

__all__ = ["CHANNEL_NAMES", "EULER_ORDERS", "fps_from_frame_time", "parse_bvh", "read_bvh"]

#: Channel names in their canonical spelling; the reader matches them case-insensitively.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_BY_LOWER = {name.lower(): name for name in CHANNEL_NAMES}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")

# A plain decimal number. Python's float() also takes "nan", "inf", "1_000" and non-ASCII digits, none
# of which belongs in a BVH file, so header numbers are checked against this first.
# Written so that no two parts can match the same digits, which keeps matching linear in the length
# of a (possibly hostile) token.
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_COUNT = re.compile(r"\d+", re.ASCII)
# Matched against stripped lines.
_FRAMES_LINE = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME_LINE = re.compile(r"frame\s+time\s*:\s*(.*)", re.IGNORECASE)

# Relative distance within which a frame rate is snapped to an integer (or NTSC) rate.
_FPS_SNAP_RTOL = 1e-4


# --------------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------------


def read_bvh(path: str | PathLike[str], *, max_bytes: int = 2 * 1024**3) -> Motion:
    """Read a BVH file.

    Args:
        path: The ``.bvh`` file.
        max_bytes: Largest file size accepted [bytes]; checked before reading, so that a wrong path to a
            multi-gigabyte file fails at once instead of exhausting memory.

    Returns:
        The clip in the file's own units and axes (``meta.length_unit`` and ``meta.up_axis`` are
        ``"unknown"`` until the clip is normalised).

    Raises:
        InputError: The file is missing, too big, not UTF-8 text, or not a valid BVH file.
    """
    source = str(path)
    try:
        size = os.stat(path).st_size
        if size > max_bytes:
            raise InputError(
                f"the file is {size} bytes, more than max_bytes={max_bytes}; "
                "pass a larger max_bytes if this really is one BVH clip",
                path=source,
            )
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror or exc}", path=source) from None
    return parse_bvh(_decode(raw, source), source=source)


def parse_bvh(text: str, *, source: str = "<string>") -> Motion:
    """Parse the text of a BVH file.

    Args:
        text: The whole file.
        source: Name used in error messages and stored as ``meta.source``.

    Returns:
        The clip, as :func:`read_bvh` describes.

    Raises:
        InputError: The text is not a valid BVH file.
    """
    if "\r" in text:
        # CRLF (Windows) and bare CR (classic Mac) both become LF, so that line numbers in errors match
        # what an editor shows and the numeric parser sees one kind of line end.
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    if text.startswith("\ufeff"):
        text = text[1:]
    nul = text.find("\x00")
    if nul >= 0:
        raise InputError(
            "the file contains a NUL character: expected BVH text", path=source, where=_line_at(text, nul)
        )

    tokens = _Tokens(text)
    joints, root_line = _parse_hierarchy(tokens, source)
    declared_frames, frame_time, body_line = _parse_motion_header(tokens, source)
    fps = fps_from_frame_time(frame_time)
    if not math.isfinite(fps):
        raise InputError(
            f"Frame Time {frame_time!r} is too small to give a frame rate",
            path=source,
            where=f"line {body_line - 1}",
        )

    num_channels = sum(len(j.channels) for j in joints)
    if num_channels == 0:
        raise InputError(
            "the hierarchy declares no channels, so the MOTION section cannot hold any frames",
            path=source,
            where=f"line {root_line}",
        )
    data = _parse_frames(text[tokens.pos :], num_channels, body_line, source)
    if data.shape[0] != declared_frames:
        logger.warning(
            "%s: the header says Frames: %d but the file holds %d frames of data; using the data",
            source,
            declared_frames,
            data.shape[0],
        )
    return _build_motion(
        joints, data, fps=fps, frame_time=frame_time, declared=declared_frames, source=source
    )


def _decode(raw: bytes, source: str) -> str:
    """UTF-8 text of a file's bytes (a UTF-8 byte-order mark is dropped)."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        hint = " (it looks like UTF-16; save it as UTF-8)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise InputError(
            f"byte 0x{raw[exc.start]:02x} at offset {exc.start} is not UTF-8 text: expected a text BVH "
            f"file{hint}",
            path=source,
            where=f"line {line}",
        ) from None


def _line_at(text: str, index: int) -> str:
    return f"line {text.count(chr(10), 0, index) + 1}"


@dataclass
class _Joint:
    """A joint (or End Site) while the hierarchy is being read."""

    name: str
    parent: int
    line: int
    is_end_site: bool = False
    offset: tuple[float, float, float] | None = None
    offset_line: int = 0
    channels: tuple[str, ...] = ()
    channels_line: int = 0
    has_children: bool = False


class _Tokens:
    """Whitespace-separated tokens of the header, read one line at a time, with their line numbers.

    The header is short (a few hundred lines), so a Python loop over it costs nothing next to the frame
    data, which is never tokenised here: :attr:`pos` tells where the unread text starts.
    """

    def __init__(self, text: str) -> None:
        self._text = text
        self.pos = 0  # Offset of the first character not yet read.
        self.lineno = 0  # Number of the last line read (1-based).
        self._pending: list[str] = []  # Unread tokens of the current line, last one first.

    def _read_line(self) -> str | None:
        if self.pos >= len(self._text):
            return None
        end = self._text.find("\n", self.pos)
        if end < 0:
            end = len(self._text)
        line = self._text[self.pos : end]
        self.pos = end + 1
        self.lineno += 1
        return line

    def next(self) -> tuple[str, int] | None:
        """The next token and its line number, or None at the end of the text."""
        while not self._pending:
            line = self._read_line()
            if line is None:
                return None
            self._pending = line.split()[::-1]
        return self._pending.pop(), self.lineno

    def rest_of_line(self) -> list[str]:
        """The unread tokens of the current line (consumed)."""
        rest = self._pending[::-1]
        self._pending = []
        return rest

    def push_back(self, tokens: list[str]) -> None:
        """Make ``tokens`` (of the current line) the next ones read."""
        self._pending.extend(reversed(tokens))

    def on_current_line(self) -> str | None:
        """The next token if it is on the current line, without consuming it."""
        return self._pending[-1] if self._pending else None

    def next_nonblank_line(self) -> tuple[str, int] | None:
        """The next line with any non-whitespace in it; the current line must have been consumed."""
        while (line := self._read_line()) is not None:
            if line.strip():
                return line, self.lineno
        return None


def _parse_number(token: str) -> float | None:
    """The value of a finite decimal number token, or None."""
    if not _NUMBER.fullmatch(token):
        return None
    value = float(token)
    return value if math.isfinite(value) else None


def _parse_hierarchy(tokens: _Tokens, source: str) -> tuple[list[_Joint], int]:
    """Read from ``HIERARCHY`` to the ``MOTION`` keyword; return the joints and the ROOT's line."""

    def fail(message: str, line: int) -> InputError:
        return InputError(message, path=source, where=f"line {max(line, 1)}")

    first = tokens.next()
    if first is None:
        raise fail("the file is empty: expected a BVH file starting with HIERARCHY", 1)
    if first[0].upper() != "HIERARCHY":
        raise fail(f"not a BVH file: expected the keyword HIERARCHY, found {_show(first[0])}", first[1])
    tok = tokens.next()
    if tok is None:
        raise fail("the file ends after HIERARCHY: expected ROOT <name>", tokens.lineno)
    if tok[0].upper() != "ROOT":
        raise fail(f"expected ROOT <name> after HIERARCHY, found {_show(tok[0])}", tok[1])

    joints: list[_Joint] = []
    names: dict[str, int] = {}  # Joint name -> line it was declared on.
    stack: list[int] = []  # Open joint blocks, innermost last.

    def open_joint(keyword: str, line: int, parent: int) -> None:
        rest = tokens.rest_of_line()
        # The name is the rest of the line up to an opening brace, so "JOINT Hips {" and names that
        # contain spaces both work.
        brace = rest.index("{") if "{" in rest else len(rest)
        name = " ".join(rest[:brace])
        tokens.push_back(rest[brace:])
        if not name:
            raise fail(f"expected a joint name after {keyword}", line)
        if name in names:
            raise fail(f"duplicate joint name {name!r} (first declared at line {names[name]})", line)
        names[name] = line
        expect_brace(f"joint {name!r}", line)
        joints.append(_Joint(name=name, parent=parent, line=line))
        if parent >= 0:
            joints[parent].has_children = True
        stack.append(len(joints) - 1)

    def expect_brace(what: str, line: int) -> None:
        tok = tokens.next()
        if tok is None:
            raise fail(f"the file ends after {what} (line {line}): expected '{{'", tokens.lineno)
        if tok[0] != "{":
            raise fail(f"expected '{{' to open {what}, found {_show(tok[0])}", tok[1])

    def read_offset(owner: str, line: int) -> tuple[float, float, float]:
        values: list[float] = []
        for _ in range(3):
            tok = tokens.next()
            if tok is None:
                raise fail(f"the file ends inside the OFFSET of {owner}: expected 3 numbers", tokens.lineno)
            value = _parse_number(tok[0])
            if value is None:
                where = "" if tok[1] == line else f" (on line {tok[1]})"
                raise fail(
                    f"OFFSET of {owner} needs 3 finite numbers; value {len(values) + 1} is "
                    f"{_show(tok[0])}{where}",
                    line,
                )
            values.append(value)
        return values[0], values[1], values[2]

    def read_channels(joint: _Joint, line: int) -> tuple[str, ...]:
        tok = tokens.next()
        if tok is None:
            raise fail(f"the file ends after CHANNELS of joint {joint.name!r}: expected a count", line)
        if not _COUNT.fullmatch(tok[0]):
            raise fail(f"expected a channel count after CHANNELS, found {_show(tok[0])}", tok[1])
        count = int(tok[0])
        if count > len(CHANNEL_NAMES):
            raise fail(
                f"CHANNELS {count} on joint {joint.name!r}: a joint has at most {len(CHANNEL_NAMES)} "
                f"channels ({' '.join(CHANNEL_NAMES)})",
                line,
            )
        channels: list[str] = []
        for _ in range(count):
            tok = tokens.next()
            name = _CHANNEL_BY_LOWER.get(tok[0].lower()) if tok is not None else None
            if tok is None or name is None:
                if tok is not None and tok[1] == line:
                    raise fail(
                        f"unknown channel name {_show(tok[0])} on joint {joint.name!r}; valid names: "
                        f"{', '.join(CHANNEL_NAMES)}",
                        tok[1],
                    )
                raise fail(
                    f"CHANNELS {count} on joint {joint.name!r} is followed by {len(channels)} channel "
                    f"name(s): expected {count}",
                    line,
                )
            if name in channels:
                raise fail(f"channel {name} is listed twice on joint {joint.name!r}", line)
            channels.append(name)
        extra = tokens.on_current_line()
        if extra is not None and extra.lower() in _CHANNEL_BY_LOWER:
            raise fail(
                f"CHANNELS {count} on joint {joint.name!r} is followed by more than {count} channel names",
                line,
            )
        return tuple(channels)

    def read_end_site(parent: int, line: int) -> None:
        tok = tokens.next()
        if tok is None or tok[0].upper() != "SITE":
            found = "the end of the file" if tok is None else _show(tok[0])
            raise fail(f"expected 'End Site', found 'End' followed by {found}", line)
        owner = f"the End Site of joint {joints[parent].name!r}"
        # Some exporters name the End Site ("End Site Head_End"); the name is not kept.
        rest = tokens.rest_of_line()
        tokens.push_back(rest[rest.index("{") :] if "{" in rest else [])
        expect_brace(owner, line)
        end = _Joint(name="", parent=parent, line=line, is_end_site=True)
        while True:
            tok = tokens.next()
            if tok is None:
                raise fail(f"the file ends inside {owner} (line {line}): expected '}}'", tokens.lineno)
            if tok[0] == "}":
                break
            if tok[0].upper() == "OFFSET" and end.offset is None:
                end.offset = read_offset(owner, tok[1])
            else:
                raise fail(f"{owner} holds one OFFSET and '}}'; found {_show(tok[0])}", tok[1])
        if end.offset is None:
            raise fail(f"{owner} (line {line}) has no OFFSET", tokens.lineno)
        joints[parent].has_children = True
        joints.append(end)

    open_joint("ROOT", tok[1], -1)
    root_line = tok[1]
    while stack:
        current = joints[stack[-1]]
        tok = tokens.next()
        if tok is None:
            raise fail(
                f"the file ends inside joint {current.name!r} (opened at line {current.line}): expected '}}'",
                tokens.lineno,
            )
        word, line = tok
        keyword = word.upper()
        if word == "}":
            if current.offset is None:
                raise fail(f"joint {current.name!r} (line {current.line}) has no OFFSET", line)
            stack.pop()
        elif keyword == "OFFSET":
            if current.offset is not None:
                raise fail(
                    f"a second OFFSET for joint {current.name!r} (first at line {current.offset_line})", line
                )
            if current.has_children:
                raise fail(f"the OFFSET of joint {current.name!r} must come before its child joints", line)
            current.offset, current.offset_line = read_offset(f"joint {current.name!r}", line), line
        elif keyword == "CHANNELS":
            if current.channels_line:
                raise fail(
                    f"a second CHANNELS for joint {current.name!r} (first at line {current.channels_line})",
                    line,
                )
            if current.has_children:
                # Frame values are laid out in hierarchy order, so channels after a child are ambiguous.
                raise fail(f"the CHANNELS of joint {current.name!r} must come before its child joints", line)
            current.channels, current.channels_line = read_channels(current, line), line
        elif keyword == "JOINT":
            open_joint("JOINT", line, stack[-1])
        elif keyword == "END":
            read_end_site(stack[-1], line)
        elif keyword == "MOTION":
            raise fail(
                f"the hierarchy is not closed: joint {current.name!r} (opened at line {current.line}) "
                "needs its '}' before MOTION",
                line,
            )
        else:
            raise fail(
                f"unexpected {_show(word)} in joint {current.name!r}: expected OFFSET, CHANNELS, JOINT, "
                "End Site or '}'",
                line,
            )

    close_line = tokens.lineno
    tok = tokens.next()
    if tok is None:
        raise fail("the file ends after the hierarchy: expected MOTION", tokens.lineno)
    word, line = tok
    if word.upper() == "ROOT":
        raise fail("a second ROOT: only one skeleton per file is supported", line)
    if word == "}":
        raise fail(f"unbalanced '}}': the ROOT block was already closed at line {close_line}", line)
    if word.upper() != "MOTION":
        raise fail(f"expected MOTION after the hierarchy, found {_show(word)}", line)
    rest = tokens.rest_of_line()
    if rest:
        raise fail(f"unexpected {_show(' '.join(rest))} after MOTION: expected the end of the line", line)

    _name_end_sites(joints, names)
    return joints, root_line


def _name_end_sites(joints: list[_Joint], taken: dict[str, int]) -> None:
    """Name End Sites ``<parent>_End``, numbering them where that name is already used."""
    used = set(taken)
    for joint in joints:
        if joint.is_end_site:
            base = f"{joints[joint.parent].name}_End"
            name, k = base, 2
            while name in used:
                name, k = f"{base}{k}", k + 1
            joint.name = name
            used.add(name)


def _parse_motion_header(tokens: _Tokens, source: str) -> tuple[int, float, int]:
    """Read the ``Frames:`` and ``Frame Time:`` lines; return them and the first data line's number."""
    found = tokens.next_nonblank_line()
    if found is None:
        raise InputError(
            "the file ends after MOTION: expected 'Frames: <count>'",
            path=source,
            where=f"line {tokens.lineno}",
        )
    line, lineno = found
    match = _FRAMES_LINE.fullmatch(line.strip())
    if match is None:
        raise InputError(
            f"expected 'Frames: <count>' after MOTION, found {_show(line.strip())}",
            path=source,
            where=f"line {lineno}",
        )
    if not _COUNT.fullmatch(match[1]):
        raise InputError(
            f"Frames must be a whole number of frames, found {_show(match[1])}",
            path=source,
            where=f"line {lineno}",
        )
    declared = int(match[1])

    found = tokens.next_nonblank_line()
    if found is None:
        raise InputError(
            "the file ends after Frames: expected 'Frame Time: <seconds>'",
            path=source,
            where=f"line {tokens.lineno}",
        )
    line, lineno = found
    match = _FRAME_TIME_LINE.fullmatch(line.strip())
    if match is None:
        raise InputError(
            f"expected 'Frame Time: <seconds>' after Frames, found {_show(line.strip())}",
            path=source,
            where=f"line {lineno}",
        )
    frame_time = _parse_number(match[1])
    if frame_time is None or frame_time <= 0.0:
        raise InputError(
            f"Frame Time must be a positive number of seconds, found {_show(match[1])}",
            path=source,
            where=f"line {lineno}",
        )
    return declared, frame_time, lineno + 1


def _parse_frames(body: str, num_channels: int, first_line: int, source: str) -> FloatArray:
    """(T, C) channel values of the frame lines, one frame per non-blank line.

    The whole block goes through numpy's C text parser in one call, which is about twice as fast as
    ``np.array(body.split(), float)`` or ``np.fromstring(body, sep=" ")`` (``benchmarks/bench_mocap.py
    --tokenizers`` compares them). Only when that fails does a Python loop walk the lines to say which
    one is wrong and why.
    """
    if not body or body.isspace():
        raise InputError(
            "the MOTION section has no frames of data: expected one line of channel values per frame",
            path=source,
            where=f"line {first_line}",
        )
    if not body.isascii():
        # Python's float() reads non-ASCII digits; they do not belong in a BVH file.
        _locate_bad_frame(body, num_channels, first_line, source)
    try:
        data = np.loadtxt(body.split("\n"), dtype=np.float64, comments=None, ndmin=2)
    except (ValueError, TypeError, OverflowError) as exc:
        _locate_bad_frame(body, num_channels, first_line, source, fallback=str(exc))
    if data.shape[1] != num_channels or not np.isfinite(data).all():
        _locate_bad_frame(body, num_channels, first_line, source)
    return data


def _locate_bad_frame(
    body: str, num_channels: int, first_line: int, source: str, *, fallback: str | None = None
) -> NoReturn:
    """Raise an InputError for the first bad frame line (the slow path, taken only on bad input)."""
    lines = body.split("\n")
    last = max((i for i, text in enumerate(lines) if text.strip()), default=-1)
    frame = 0
    for i, text in enumerate(lines):
        values = text.split()
        if not values:
            continue
        where = f"line {first_line + i}"
        if not text.isascii():
            odd = next(ch for ch in text if not ch.isascii())
            raise InputError(
                f"unexpected character {odd!r} (U+{ord(odd):04X}) in frame {frame}: expected numbers "
                "separated by spaces",
                path=source,
                where=where,
            )
        if i == last and len(values) < num_channels:
            raise InputError(
                f"the last frame (frame {frame}) has {len(values)} values: expected {num_channels}, so "
                "the file seems cut short",
                path=source,
                where=where,
            )
        for k, value in enumerate(values):
            if not _NUMBER.fullmatch(value) or not math.isfinite(float(value)):
                raise InputError(
                    f"value {k + 1} of frame {frame} is {_show(value)}: expected a finite number",
                    path=source,
                    where=where,
                )
        if len(values) != num_channels:
            raise InputError(
                f"frame {frame} has {len(values)} values: expected {num_channels}, one per channel of the "
                "hierarchy",
                path=source,
                where=where,
            )
        frame += 1
    raise InputError(f"cannot read the frame data: {fallback or 'unknown problem'}", path=source)


def fps_from_frame_time(frame_time: float) -> float:
    """Frame rate [Hz] of a frame time [s], snapped to an integer or NTSC rate when within 1e-4."""
    with np.errstate(over="ignore", divide="ignore"):
        fps = float(np.float64(1.0) / np.float64(frame_time))
    if not math.isfinite(fps):
        return fps
    for candidate in (float(round(fps)), round(fps * 1001.0 / 1000.0) * 1000.0 / 1001.0):
        if candidate > 0.0 and abs(fps - candidate) <= _FPS_SNAP_RTOL * candidate:
            return candidate
    return fps


def _build_motion(
    joints: list[_Joint], data: FloatArray, *, fps: float, frame_time: float, declared: int, source: str
) -> Motion:
    num_frames, num_joints = data.shape[0], len(joints)
    offsets = np.array([j.offset for j in joints], dtype=np.float64).reshape(num_joints, 3)
    local_pos = np.repeat(offsets[None], num_frames, axis=0)
    local_quat = rot.identity(num_frames, num_joints)

    # Joints that share an Euler order are converted in one call; the loop is over joints, not frames.
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    column = 0
    for j, joint in enumerate(joints):
        order, rot_columns = "", []
        for channel in joint.channels:
            axis = "XYZ".index(channel[0])
            if channel.endswith("position"):
                # Position channels replace the OFFSET, axis by axis.
                local_pos[:, j, axis] = data[:, column]
            else:
                order += channel[0]
                rot_columns.append(column)
            column += 1
        if order:
            members, columns = by_order.setdefault(order, ([], []))
            members.append(j)
            columns.append(rot_columns)
    for order, (members, columns) in by_order.items():
        angles = data[:, np.array(columns)]  # (T, k, len(order)) [deg]
        local_quat[:, members] = _euler_to_quat(order, angles)

    skeleton = Skeleton(
        names=tuple(j.name for j in joints),
        parents=np.array([j.parent for j in joints], dtype=np.int64),
        offsets=offsets,
        is_end_site=np.array([j.is_end_site for j in joints], dtype=np.bool_),
    )
    meta = MotionMeta(
        source=source,
        format="bvh",
        length_unit="unknown",
        unit_scale=1.0,
        up_axis="unknown",
        normalized=False,
        extra={
            "frame_time": frame_time,
            "declared_frames": declared,
            "channels": {j.name: j.channels for j in joints if not j.is_end_site},
        },
    )
    return Motion(skeleton=skeleton, fps=fps, local_pos=local_pos, local_quat=local_quat, meta=meta)


def _euler_to_quat(order: str, angles_deg: FloatArray) -> FloatArray:
    """wxyz quaternions of intrinsic rotations about the axes in ``order``.

    Equal to ``rot.from_euler(order, angles, degrees=True)`` (upper case, intrinsic), written out in
    numpy because SciPy spends several times longer than the text parser on a whole clip.

    Args:
        order: Rotation axes in the order the channels list them, e.g. ``"ZXY"`` (1 to 3 axes).
        angles_deg: (..., len(order)) angles [deg].

    Returns:
        (..., 4) unit quaternions.
    """
    # Axis-major layout (len(order), T, ...) keeps every array below contiguous.
    half = np.ascontiguousarray(np.moveaxis(angles_deg, -1, 0)) * (np.pi / 360.0)
    cos, sin = np.cos(half), np.sin(half)
    quat = np.empty((*half.shape[1:], 4))
    if len(order) == 3:
        # R = R_a(t1) R_b(t2) R_c(t3) over three distinct axes, multiplied out once by hand. sigma is +1
        # when (a, b, c) is a cyclic permutation of (X, Y, Z), so that e_a x e_b = sigma e_c.
        a, b, c = ("XYZ".index(axis) for axis in order)
        sigma = 1.0 if (b - a) % 3 == 1 else -1.0
        (c1, c2, c3), (s1, s2, s3) = cos, sin
        cc, ss = c1 * c2, sigma * s1 * s2
        sc, cs = s1 * c2, c1 * s2
        quat[..., 0] = cc * c3 - ss * s3
        quat[..., 1 + a] = sc * c3 + sigma * cs * s3
        quat[..., 1 + b] = cs * c3 - sigma * sc * s3
        quat[..., 1 + c] = cc * s3 + ss * c3
        return quat
    # One or two rotation channels: a product of elementary rotations, each later one on the right
    # (intrinsic order: it turns about the already rotated axes).
    quat[...] = (1.0, 0.0, 0.0, 0.0)
    for k, axis in enumerate(order):
        elementary = np.zeros_like(quat)
        elementary[..., 0] = cos[k]
        elementary[..., 1 + "XYZ".index(axis)] = sin[k]
        quat = rot.mul(quat, elementary)
    return quat


def _show(text: str, limit: int = 40) -> str:
    """A token quoted for an error message, shortened if long."""
    return repr(text if len(text) <= limit else text[:limit] + "...")
