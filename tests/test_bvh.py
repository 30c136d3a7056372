"""Tests of the BVH reader and writer: format features, bad input, fuzzing and the real clips."""

from __future__ import annotations

import itertools
import logging
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robostriker.mocap import rotations as rot
from robostriker.mocap.bvh import _euler_to_quat, parse_bvh, read_bvh
from robostriker.mocap.bvh_write import write_bvh
from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton

# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def _axis_matrix(axis: str, degrees: float) -> np.ndarray:
    """Rotation matrix about one coordinate axis, written out independently of the code under test."""
    c, s = np.cos(np.deg2rad(degrees)), np.sin(np.deg2rad(degrees))
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _positions_by_name(motion: Motion) -> dict[str, np.ndarray]:
    pos_w, _ = motion.global_transforms()
    return {name: pos_w[:, j] for j, name in enumerate(motion.skeleton.names)}


def _bvh(*lines: str) -> str:
    return "\n".join(lines) + "\n"


# A small but complete file: a 6-channel child, different Euler orders, End Sites, three frames.
VALID = _bvh(
    "HIERARCHY",
    "ROOT Hips",
    "{",
    "  OFFSET 0 0 0",
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    "  JOINT Spine",
    "  {",
    "    OFFSET 0 10 0",
    "    CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation",
    "    JOINT Head",
    "    {",
    "      OFFSET 0 5 0",
    "      CHANNELS 3 Xrotation Yrotation Zrotation",
    "      End Site",
    "      {",
    "        OFFSET 0 3 0",
    "      }",
    "    }",
    "  }",
    "  JOINT Leg",
    "  {",
    "    OFFSET 2 -1 0",
    "    CHANNELS 3 Zrotation Yrotation Xrotation",
    "    End Site",
    "    {",
    "      OFFSET 0 -8 0",
    "    }",
    "  }",
    "}",
    "MOTION",
    "Frames: 3",
    "Frame Time: 0.0333333",
    "1 90 2 0 0 0 0 10 0 0 0 0 0 0 0 0 0 0",
    "1.5 91 2 10 20 30 0.5 10 0 5 -5 45 10 0 0 -30 0 15",
    "2 92 2.5 -10 5 170 0 11 0.1 0 90 0 1e-3 2.5E+1 -3 0 0 0",
)
VALID_LINES = VALID.count("\n")


def _random_motion(
    rng: np.random.Generator, *, scale: float, num_frames: int = 12, fps: float = 60.0
) -> Motion:
    """A clip over a tree whose joint order is not depth-first, with end sites and a moving joint."""
    names = (
        "Hips",
        "LUpLeg",
        "Spine",
        "LLeg",
        "Neck",
        "RUpLeg",
        "Head",
        "LLeg_End",
        "Head_End",
        "RUpLeg_End",
    )
    parents = np.array([-1, 0, 0, 1, 2, 0, 4, 3, 6, 5])
    is_end_site = np.array([False] * 7 + [True] * 3)
    offsets = rng.normal(size=(10, 3)) * 0.3 * scale
    local_pos = np.repeat(offsets[None], num_frames, axis=0)
    local_pos[:, 0] = rng.normal(size=(num_frames, 3)) * scale
    local_pos[:, 2] += rng.normal(size=(num_frames, 3)) * 0.05 * scale  # The spine stretches: 6 channels.
    local_quat = rot.normalize(rng.normal(size=(num_frames, 10, 4)))
    local_quat[:, is_end_site] = rot.identity(num_frames, 3)
    skeleton = Skeleton(names=names, parents=parents, offsets=offsets, is_end_site=is_end_site)
    return Motion(skeleton=skeleton, fps=fps, local_pos=local_pos, local_quat=local_quat, meta=MotionMeta())


def _assert_same_motion(a: Motion, b: Motion, *, rtol: float = 1e-6) -> None:
    pa, pb = _positions_by_name(a), _positions_by_name(b)
    assert set(pa) == set(pb)
    scale = max(np.abs(p).max() for p in pa.values())
    worst = max(np.abs(pa[name] - pb[name]).max() for name in pa)
    assert worst <= rtol * scale, f"FK positions differ by {worst} (scale {scale})"


# --------------------------------------------------------------------------------------------------
# Writer round trips
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("euler_order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_round_trip_cm_scale(tmp_path: Path, euler_order: str) -> None:
    motion = _random_motion(np.random.default_rng(1), scale=100.0)
    path = tmp_path / "clip.bvh"
    write_bvh(motion, path, euler_order=euler_order)
    back = read_bvh(path)
    _assert_same_motion(motion, back)
    assert back.fps == 60.0
    channels = back.meta.extra["channels"]
    assert isinstance(channels, dict)
    rotations = tuple(f"{axis}rotation" for axis in euler_order)
    assert channels["Hips"] == ("Xposition", "Yposition", "Zposition", *rotations)
    assert channels["Spine"] == ("Xposition", "Yposition", "Zposition", *rotations)  # It moves.
    assert channels["Neck"] == rotations
    # Joint orientations agree too (up to the sign of the quaternion), end sites aside.
    _, qa = motion.global_transforms()
    _, qb = back.global_transforms()
    for j, name in enumerate(motion.skeleton.names[:7]):
        k = back.skeleton.index(name)
        assert np.allclose(rot.angle(rot.mul(rot.conj(qa[:, j]), qb[:, k])), 0.0, atol=1e-6)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.bvh"]  # No temporary file left behind.


def test_round_trip_metre_scale_and_overwrite(tmp_path: Path) -> None:
    motion = _random_motion(np.random.default_rng(2), scale=1.0, num_frames=30, fps=50.0)
    path = tmp_path / "clip.bvh"
    path.write_text("an older file that must be replaced\n")
    write_bvh(motion, path, precision=9)
    back = read_bvh(path)
    _assert_same_motion(motion, back)
    assert back.num_frames == 30 and back.fps == 50.0
    assert back.skeleton.is_end_site.sum() == 3
    # End sites keep their offsets and read back under their <parent>_End names.
    for name in ("LLeg_End", "Head_End", "RUpLeg_End"):
        j, k = motion.skeleton.index(name), back.skeleton.index(name)
        assert np.allclose(back.skeleton.offsets[k], motion.skeleton.offsets[j], atol=1e-9)


@pytest.mark.parametrize(
    "fps", [60.0, 100.0, 120.0, 30.0, 24.0, 30000 / 1001, 81.30081300813008, 7.3, 1000.0]
)
def test_written_frame_time_reads_back_as_the_same_fps(tmp_path: Path, fps: float) -> None:
    motion = _random_motion(np.random.default_rng(3), scale=1.0, num_frames=2, fps=fps)
    write_bvh(motion, tmp_path / "clip.bvh")
    back = read_bvh(tmp_path / "clip.bvh").fps
    if fps in (60.0, 100.0, 120.0, 30.0, 24.0, 1000.0, 30000 / 1001):
        assert back == fps  # Rates the reader snaps to come back exactly.
    else:
        # 1/x skips some floats, so an arbitrary rate may come back one ulp away.
        assert abs(back - fps) <= np.spacing(fps)


def test_writer_rejects_what_bvh_cannot_hold(tmp_path: Path) -> None:
    motion = _random_motion(np.random.default_rng(4), scale=1.0)
    with pytest.raises(ValueError, match="euler_order"):
        write_bvh(motion, tmp_path / "a.bvh", euler_order="ZXZ")
    with pytest.raises(ValueError, match="precision"):
        write_bvh(motion, tmp_path / "a.bvh", precision=-1)
    names = ("Hips", "L Up\tLeg", *motion.skeleton.names[2:])
    bad = motion.replace(
        skeleton=Skeleton(
            names, motion.skeleton.parents, motion.skeleton.offsets, motion.skeleton.is_end_site
        )
    )
    with pytest.raises(ValueError, match="joint name"):
        write_bvh(bad, tmp_path / "a.bvh")
    moving_end = motion.local_pos.copy()
    moving_end[1:, 8] += 1.0
    with pytest.raises(ValueError, match="end site 'Head_End' moves"):
        write_bvh(motion.replace(local_pos=moving_end), tmp_path / "a.bvh")
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------------------
# Format features on hand-written files
# --------------------------------------------------------------------------------------------------


def test_valid_file_structure_and_meta() -> None:
    motion = parse_bvh(VALID, source="valid.bvh")
    sk = motion.skeleton
    assert sk.names == ("Hips", "Spine", "Head", "Head_End", "Leg", "Leg_End")
    assert sk.parents.tolist() == [-1, 0, 1, 2, 0, 4]
    assert sk.is_end_site.tolist() == [False, False, False, True, False, True]
    assert np.allclose(sk.offsets[3], [0, 3, 0]) and np.allclose(sk.offsets[5], [0, -8, 0])
    assert motion.num_frames == 3 and motion.fps == 30.0
    meta = motion.meta
    assert (meta.format, meta.length_unit, meta.up_axis, meta.normalized) == (
        "bvh",
        "unknown",
        "unknown",
        False,
    )
    assert meta.source == "valid.bvh"
    assert meta.extra["frame_time"] == 0.0333333
    assert meta.extra["declared_frames"] == 3
    assert meta.extra["channels"] == {
        "Hips": ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
        "Spine": ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation"),
        "Head": ("Xrotation", "Yrotation", "Zrotation"),
        "Leg": ("Zrotation", "Yrotation", "Xrotation"),
    }
    # End sites: identity rotation, the OFFSET as translation in every frame.
    assert np.allclose(motion.local_quat[:, [3, 5]], rot.identity(3, 2))
    assert np.allclose(motion.local_pos[:, 3], [0, 3, 0])
    # Scientific notation in the last frame: 1e-3 and 2.5E+1 on the Head's X and Y rotation.
    assert np.allclose(rot.to_euler("XYZ", motion.local_quat[2, 2], degrees=True), [1e-3, 25.0, -3.0])


def test_position_channels_replace_the_offset_on_a_child() -> None:
    motion = parse_bvh(VALID)
    # Spine has OFFSET (0, 10, 0) and position channels; frame 2 says (0, 11, 0.1).
    assert np.allclose(motion.local_pos[:, 1], [[0.0, 10.0, 0.0], [0.5, 10.0, 0.0], [0.0, 11.0, 0.1]])
    assert np.allclose(motion.skeleton.offsets[1], [0, 10, 0])  # The rest skeleton keeps the OFFSET.
    pos_w = _positions_by_name(motion)
    assert np.allclose(pos_w["Spine"][0], [1, 100, 2])  # Root (1, 90, 2) + (0, 10, 0), not + (0, 20, 0).


def test_root_offset_with_position_channels_does_not_translate_twice() -> None:
    text = _bvh(
        "HIERARCHY",
        "ROOT Root",
        "{",
        "  OFFSET 10 20 30",
        "  CHANNELS 5 Xposition Zposition Zrotation Xrotation Yrotation",
        "  End Site",
        "  {",
        "    OFFSET 0 0 1",
        "  }",
        "}",
        "MOTION",
        "Frames: 1",
        "Frame Time: 0.01",
        "1 3 0 0 0",
    )
    motion = parse_bvh(text)
    # X and Z come from the channels; Y, which has no channel, from the OFFSET.
    assert np.allclose(motion.global_transforms()[0][0, 0], [1, 20, 3])
    assert np.allclose(motion.skeleton.offsets[0], [10, 20, 30])
    assert motion.fps == 100.0


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_rotation_channels_compose_intrinsically_in_listed_order(order: str) -> None:
    angles = {"X": 30.0, "Y": -50.0, "Z": 70.0}
    # Position and rotation channels interleaved, to check that they are told apart by name, not place.
    channels = [f"{order[0]}rotation", "Xposition", f"{order[1]}rotation", "Yposition", f"{order[2]}rotation"]
    values = [angles[order[0]], 1.0, angles[order[1]], 2.0, angles[order[2]]]
    text = _bvh(
        "HIERARCHY",
        "ROOT Root",
        "{",
        "  OFFSET 0 0 5",
        f"  CHANNELS 5 {' '.join(channels)}",
        "  End Site",
        "  {",
        "    OFFSET 1 2 3",
        "  }",
        "}",
        "MOTION",
        "Frames: 1",
        "Frame Time: 0.0083333",
        " ".join(str(v) for v in values),
    )
    motion = parse_bvh(text)
    expected = _axis_matrix(order[0], angles[order[0]]) @ _axis_matrix(order[1], angles[order[1]])
    expected = expected @ _axis_matrix(order[2], angles[order[2]])
    assert np.allclose(rot.to_matrix(motion.local_quat[0, 0]), expected, atol=1e-12)
    pos_w = motion.global_transforms()[0][0]
    assert np.allclose(pos_w[0], [1, 2, 5])
    assert np.allclose(pos_w[1], [1, 2, 5] + expected @ [1, 2, 3])
    assert motion.fps == 120.0


def test_one_and_two_rotation_channels_and_a_known_rotation() -> None:
    text = _bvh(
        "HIERARCHY",
        "ROOT Root",
        "{",
        "  OFFSET 0 0 0",
        "  CHANNELS 2 Xrotation Yrotation",
        "  JOINT Arm",
        "  {",
        "    OFFSET 1 0 0",
        "    CHANNELS 1 Zrotation",
        "    JOINT Fixed",
        "    {",
        "      OFFSET 1 0 0",
        "      CHANNELS 0",
        "      End Site",
        "      {",
        "        OFFSET 0 0 0",
        "      }",
        "    }",
        "  }",
        "}",
        "MOTION",
        "Frames: 1",
        "Frame Time: 0.016667",
        "90 90 90",
    )
    motion = parse_bvh(text)
    pos_w = motion.global_transforms()[0][0]
    # Rx(90) Ry(90) takes +X to +Y (intrinsic); the extrinsic reading would give -Z instead.
    assert np.allclose(pos_w[1], [0, 1, 0], atol=1e-12)
    # Arm then turns 90 deg about its own Z: its +X becomes Rx(90) Ry(90) (+Y) = (0, 0, 1).
    assert np.allclose(pos_w[2], [0, 1, 1], atol=1e-12)
    assert motion.meta.extra["channels"]["Fixed"] == ()
    assert motion.fps == 60.0


def test_euler_conversion_matches_scipy() -> None:
    rng = np.random.default_rng(5)
    for order in [*("".join(p) for p in itertools.permutations("XYZ")), "Z", "YX"]:
        angles = rng.uniform(-400.0, 400.0, size=(40, 3, len(order)))
        ours = rot.canonical(_euler_to_quat(order, angles))
        assert np.allclose(ours, rot.canonical(rot.from_euler(order, angles, degrees=True)), atol=1e-12)


def test_names_crlf_tabs_blank_lines_and_braces_on_the_name_line() -> None:
    text = _bvh(
        "",
        "HIERARCHY",
        "ROOT Beta:Hips {",
        "\tOFFSET\t0\t0\t0",
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "",
        "\tJOINT joint_Root",
        "\t{",
        "\t\tOFFSET 1.0e+01 -2.5E-01 3e0",
        "\t\tCHANNELS 3 zrotation XROTATION Yrotation",
        "\t\tEnd Site {",
        "\t\t\tOFFSET 0 1 0",
        "\t\t}",
        "\t}",
        "}",
        "MOTION",
        "Frames:\t2",
        "Frame Time:\t0.01",
        "",
        "1 2 3 4 5 6 7 8 9",
        "",
        "1.2e-05 -2 3 4 5 6 7 8 9",
        "",
    )
    lf = parse_bvh(text)
    crlf = parse_bvh(text.replace("\n", "\r\n"))
    assert lf.skeleton.names == crlf.skeleton.names == ("Beta:Hips", "joint_Root", "joint_Root_End")
    assert np.allclose(lf.skeleton.offsets[1], [10, -0.25, 3])
    assert np.array_equal(lf.local_pos, crlf.local_pos) and np.array_equal(lf.local_quat, crlf.local_quat)
    assert lf.num_frames == 2 and lf.local_pos[1, 0, 0] == 1.2e-05
    assert lf.meta.extra["channels"]["joint_Root"] == ("Zrotation", "Xrotation", "Yrotation")


def test_end_site_names_avoid_collisions() -> None:
    text = _bvh(
        "HIERARCHY",
        "ROOT A",
        "{",
        "  OFFSET 0 0 0",
        "  CHANNELS 3 Zrotation Xrotation Yrotation",
        "  End Site",
        "  {",
        "    OFFSET 1 0 0",
        "  }",
        "  End Site",
        "  {",
        "    OFFSET 0 1 0",
        "  }",
        "  JOINT A_End3",
        "  {",
        "    OFFSET 0 0 1",
        "    CHANNELS 0",
        "  }",
        "}",
        "MOTION",
        "Frames: 1",
        "Frame Time: 0.01",
        "0 0 0",
    )
    motion = parse_bvh(text)
    assert motion.skeleton.names == ("A", "A_End", "A_End2", "A_End3")
    assert motion.skeleton.is_end_site.tolist() == [False, True, True, False]


def test_deep_hierarchy() -> None:
    depth = 3000  # Far beyond Python's recursion limit: the parser must not recurse per level.
    lines = ["HIERARCHY", "ROOT J0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for k in range(1, depth):
        lines += [f"JOINT J{k}", "{", "OFFSET 0 0 1", "CHANNELS 1 Xrotation"]
    lines += ["}"] * depth + ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (depth + 2))]
    motion = parse_bvh(_bvh(*lines))
    assert motion.skeleton.num_joints == depth
    assert np.allclose(motion.global_transforms()[0][0, -1], [0, 0, depth - 1])


def test_frame_count_mismatch_warns_and_trusts_the_data(caplog: pytest.LogCaptureFixture) -> None:
    text = VALID.replace("Frames: 3", "Frames: 7")
    with caplog.at_level(logging.WARNING, logger="robostriker.mocap.bvh"):
        motion = parse_bvh(text, source="short.bvh")
    assert motion.num_frames == 3
    assert motion.meta.extra["declared_frames"] == 7
    assert any("Frames: 7" in r.getMessage() and "3 frames" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="robostriker.mocap.bvh"):
        parse_bvh(VALID)
    assert not caplog.records


@pytest.mark.parametrize(
    ("frame_time", "fps"),
    [
        ("0.0166667", 60.0),
        ("0.016667", 60.0),
        ("0.01666666666666667", 60.0),
        ("0.033333", 30.0),
        ("0.0333333", 30.0),
        ("0.0083333", 120.0),
        (".0083333", 120.0),
        ("0.01", 100.0),
        ("0.0041667", 240.0),
        ("0.04", 25.0),
        ("0.0333667", 30000 / 1001),
        ("0.0166833", 60000 / 1001),
        ("0.0123", 1 / 0.0123),  # 81.30 Hz: nothing to snap to, kept as the file says.
        ("2", 0.5),
    ],
)
def test_frame_rates(frame_time: str, fps: float) -> None:
    motion = parse_bvh(VALID.replace("Frame Time: 0.0333333", f"Frame Time: {frame_time}"))
    assert motion.fps == fps
    assert motion.meta.extra["frame_time"] == float(frame_time)


# --------------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------------


def _replace_line(text: str, lineno: int, new: str | None) -> str:
    lines = text.split("\n")
    if new is None:
        del lines[lineno - 1]
    else:
        lines[lineno - 1] = new
    return "\n".join(lines)


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.split("\n"), 1) if needle in line)


_LAST = VALID_LINES  # The last frame line.
_BAD_CASES: list[tuple[str, str, int, str]] = [
    ("empty file", "", 1, "empty"),
    ("not a BVH file", "<?xml version='1.0'?>\n<mvnx/>\n", 1, "HIERARCHY"),
    ("no ROOT", VALID.replace("ROOT Hips", "JOINT Hips"), 2, "ROOT"),
    ("ROOT without a name", VALID.replace("ROOT Hips", "ROOT"), 2, "joint name"),
    ("truncated hierarchy", VALID[: VALID.index("JOINT Leg")], 20, "ends inside joint 'Hips'"),
    ("missing closing brace", _replace_line(VALID, 29, None), 29, "before MOTION"),
    ("extra closing brace", _replace_line(VALID, 29, "}\n}"), 30, "unbalanced"),
    ("missing opening brace", _replace_line(VALID, 7, None), 7, "expected '{' to open joint 'Spine'"),
    (
        "CHANNELS 3 with 2 names",
        VALID.replace("3 Xrotation Yrotation Zrotation", "3 Xrotation Yrotation"),
        13,
        "followed by 2 channel name",
    ),
    (
        "unknown channel name",
        VALID.replace("3 Zrotation Yrotation Xrotation", "3 Zrotation Yrot Xrotation"),
        23,
        "unknown channel name 'Yrot'",
    ),
    (
        "too many channel names",
        VALID.replace("3 Zrotation Yrotation Xrotation", "2 Zrotation Yrotation Xrotation"),
        23,
        "more than 2",
    ),
    (
        "channel listed twice",
        VALID.replace("3 Zrotation Yrotation Xrotation", "3 Zrotation Yrotation Zrotation"),
        23,
        "listed twice",
    ),
    (
        "CHANNELS 7",
        VALID.replace("3 Zrotation Yrotation Xrotation", "7 Zrotation Yrotation Xrotation"),
        23,
        "at most 6",
    ),
    ("channel count not a number", VALID.replace("CHANNELS 3 Z", "CHANNELS three Z"), 23, "channel count"),
    ("OFFSET with two numbers", VALID.replace("OFFSET 2 -1 0", "OFFSET 2 -1"), 22, "OFFSET of joint 'Leg'"),
    ("OFFSET with NaN", VALID.replace("OFFSET 2 -1 0", "OFFSET 2 nan 0"), 22, "'nan'"),
    ("joint without OFFSET", _replace_line(VALID, 12, None), 17, "has no OFFSET"),
    ("duplicate joint names", VALID.replace("JOINT Leg", "JOINT Head"), 20, "duplicate joint name 'Head'"),
    ("second ROOT", VALID.replace("MOTION", "ROOT Other\n{\n}\nMOTION"), 30, "second ROOT"),
    ("unexpected keyword", VALID.replace("JOINT Leg", "JONT Leg"), 20, "unexpected 'JONT'"),
    ("no MOTION", VALID[: VALID.index("MOTION")], 29, "expected MOTION"),
    ("no Frames line", VALID.replace("Frames: 3\n", ""), 31, "Frames"),
    ("Frames not a number", VALID.replace("Frames: 3", "Frames: three"), 31, "whole number"),
    ("missing Frame Time", VALID.replace("Frame Time: 0.0333333\n", ""), 32, "Frame Time"),
    ("zero Frame Time", VALID.replace("Frame Time: 0.0333333", "Frame Time: 0"), 32, "positive"),
    ("negative Frame Time", VALID.replace("Frame Time: 0.0333333", "Frame Time: -0.01"), 32, "positive"),
    ("empty Frame Time", VALID.replace("Frame Time: 0.0333333", "Frame Time:"), 32, "positive"),
    ("tiny Frame Time", VALID.replace("Frame Time: 0.0333333", "Frame Time: 1e-320"), 32, "too small"),
    ("empty MOTION section", VALID[: VALID.index("1 90 2")], 33, "no frames of data"),
    ("only blank data lines", VALID[: VALID.index("1 90 2")] + "\n  \n\t\n", 33, "no frames of data"),
    ("last frame cut short", VALID[: VALID.rindex(" 0 0 0")], _LAST, "cut short"),
    ("frame with too many values", _replace_line(VALID, 34, "1 " * 19), 34, "19 values: expected 18"),
    ("frame with too few values", _replace_line(VALID, 33, "1 " * 17), 33, "17 values: expected 18"),
    (
        "every frame too long",
        VALID.replace("\n1 ", "\n1 1 ").replace("\n1.5 ", "\n1.5 1 ").replace("\n2 ", "\n2 2 "),
        33,
        "19 values",
    ),
    (
        "NaN value",
        _replace_line(VALID, 34, "1 2 3 4 5 6 7 8 NaN 1 2 3 4 5 6 7 8 9"),
        34,
        "value 9 of frame 1 is 'NaN'",
    ),
    ("inf value", _replace_line(VALID, 35, "1 2 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 -inf"), 35, "'-inf'"),
    ("overflowing value", _replace_line(VALID, 35, "1 2 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 1e999"), 35, "'1e999'"),
    ("non-numeric token", _replace_line(VALID, 33, "1 2 3 4 5 6 7 8 9 1 2 3 4 5 6 x7 8 9"), 33, "'x7'"),
    ("comma decimal", _replace_line(VALID, 34, "1,5 2 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 9"), 34, "'1,5'"),
    ("underscore digits", _replace_line(VALID, 34, "1_5 2 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 9"), 34, "'1_5'"),
    ("non-ASCII digit", _replace_line(VALID, 34, "\u0661 2 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 9"), 34, "U+0661"),
    ("no-break space", _replace_line(VALID, 34, "1\u00a02 3 4 5 6 7 8 9 1 2 3 4 5 6 7 8 9"), 34, "U+00A0"),
    ("huge digit token", VALID.replace("OFFSET 2 -1 0", "OFFSET 2 -1 " + "1" * 200_000 + "x"), 22, "value 3"),
    ("padded Frames line", VALID.replace("Frames: 3", "Frames: 3" + " " * 100_000 + "x"), 31, "whole number"),
    ("NUL character", VALID.replace("JOINT Leg", "JOINT L\x00eg"), 20, "NUL"),
]


@pytest.mark.parametrize(
    ("text", "line", "fragment"), [c[1:] for c in _BAD_CASES], ids=[c[0] for c in _BAD_CASES]
)
def test_bad_input_names_file_line_and_expectation(text: str, line: int, fragment: str) -> None:
    with pytest.raises(InputError) as info:
        parse_bvh(text, source="bad.bvh")
    error = info.value
    assert error.path == "bad.bvh"
    assert error.where == f"line {line}", str(error)
    assert fragment in error.message
    assert str(error).startswith(f"bad.bvh:line {line}: ")


def test_crlf_errors_count_lines_like_an_editor() -> None:
    text = _replace_line(VALID, 34, "1 2 3").replace("\n", "\r\n")
    with pytest.raises(InputError, match=r"line 34: frame 1 has 3 values"):
        parse_bvh(text)


def test_read_bvh_file_level_errors(tmp_path: Path) -> None:
    path = tmp_path / "clip.bvh"
    path.write_text(VALID)
    assert read_bvh(path).num_frames == 3
    with pytest.raises(InputError, match=r"more than max_bytes=100") as info:
        read_bvh(path, max_bytes=100)
    assert info.value.path == str(path)

    path.write_bytes(VALID.encode().replace(b"JOINT Leg", b"JOINT L\xe9g"))  # Latin-1, not UTF-8.
    with pytest.raises(InputError, match="not UTF-8") as info:
        read_bvh(path)
    assert info.value.where == "line 20"

    path.write_bytes(VALID.encode("utf-16"))
    with pytest.raises(InputError, match="UTF-16"):
        read_bvh(path)

    path.write_bytes(b"\xef\xbb\xbf" + VALID.replace("Head", "Kopf\u00e9").encode())  # BOM + UTF-8 names.
    assert "Kopf\u00e9" in read_bvh(path).skeleton.names

    with pytest.raises(InputError, match="cannot read"):
        read_bvh(tmp_path / "missing.bvh")
    with pytest.raises(InputError, match="cannot read"):
        read_bvh(tmp_path)


# --------------------------------------------------------------------------------------------------
# Fuzzing: whatever the bytes, the only exception is InputError
# --------------------------------------------------------------------------------------------------

_TOKENS = [
    "{",
    "}",
    "JOINT",
    "ROOT",
    "End",
    "Site",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "Frames:",
    "Frame Time:",
    "nan",
    "inf",
    "-",
    "1e999",
    "1e-320",
    "0",
    "-1",
    "7",
    "Xrotation",
    "Yposition",
    "\r",
    "\n",
    "\t",
    "",
]


_BYTES = st.one_of(
    st.binary(min_size=1, max_size=6),  # Anything at all, mostly not UTF-8.
    st.text(" \t\r\n{}.-+eE0123456789:#ABCXYZabcxyz", min_size=1, max_size=6).map(str.encode),
)


@st.composite
def _mutated(draw: st.DrawFn) -> bytes:
    data = bytearray(VALID.encode())
    # Positions come from a seeded Random, uniform over the file: Hypothesis' own integers favour small
    # values, which would keep most mutations in the first few bytes.
    rnd = draw(st.randoms(use_true_random=True))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["truncate", "replace", "insert", "delete", "token", "duplicate_line"]))
        at = rnd.randrange(len(data) + 1)
        if kind == "truncate":
            del data[at:]
        elif kind == "replace":
            data[at : at + 1] = draw(_BYTES)
        elif kind == "insert":
            data[at:at] = draw(_BYTES)
        elif kind == "delete":
            del data[at : at + rnd.randint(1, 40)]
        elif kind == "token":
            end = data.find(b" ", at)
            data[at : end if end >= 0 else len(data)] = draw(st.sampled_from(_TOKENS)).encode()
        elif data:
            lines = bytes(data).split(b"\n")
            k = rnd.randrange(len(lines))
            lines.insert(k, lines[k])
            data = bytearray(b"\n".join(lines))
    return bytes(data)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw=_mutated())
def test_fuzzed_files_raise_only_input_error(fuzz_dir: Path, raw: bytes) -> None:
    path = fuzz_dir / "fuzz.bvh"
    path.write_bytes(raw)
    try:
        motion = read_bvh(path)
    except InputError as error:
        assert str(error).startswith(str(path))
        assert error.where is None or re.fullmatch(r"line [1-9]\d*", error.where)
    else:
        pos_w, _ = motion.global_transforms()
        assert np.isfinite(pos_w).all()


# --------------------------------------------------------------------------------------------------
# Real clips
# --------------------------------------------------------------------------------------------------

_SHARED_EXPECTED = {
    "xsens_bvh/xsens_mvn_60hz.bvh": (112, 60.0),
    "xsens_bvh/xsens_mvn_hierarchy_only.bvh": (1, 60.0),
    "bandai/punch_normal_001.bvh": (224, 30.0),
    "bandai/kick_normal_001.bvh": (358, 30.0),
    "bandai/walk_normal_001.bvh": (195, 30.0),
    "bandai/run_normal_001.bvh": (24, 30.0),
    "boxing/boxing_toes_100hz.bvh": (3070, 100.0),
    "cmu/cmu_01_01_120hz.bvh": (2752, 120.0),
}


@pytest.mark.shared_mocap
def test_every_shared_clip_reads(shared_mocap: Path, caplog: pytest.LogCaptureFixture) -> None:
    files = sorted(shared_mocap.rglob("*.bvh"))
    assert files
    for path in files:
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="robostriker.mocap.bvh"):
            motion = read_bvh(path)
        pos_w, quat_w = motion.global_transforms()
        assert np.isfinite(pos_w).all() and np.isfinite(quat_w).all(), path
        assert np.allclose(np.linalg.norm(quat_w, axis=-1), 1.0), path
        relative = path.relative_to(shared_mocap).as_posix()
        if relative in _SHARED_EXPECTED:
            assert (motion.num_frames, motion.fps) == _SHARED_EXPECTED[relative], relative
            # Only the boxing clip's header disagrees with its data (3069 declared, 3070 present).
            warned = any("Frames: 3069" in r.getMessage() for r in caplog.records)
            assert warned == relative.startswith("boxing/"), relative


@pytest.mark.shared_mocap
def test_bandai_six_channel_joints_are_not_offset_twice(shared_mocap: Path) -> None:
    motion = read_bvh(shared_mocap / "bandai" / "punch_normal_001.bvh")
    sk = motion.skeleton
    assert sk.names[:2] == ("joint_Root", "Hips")
    # Below the hips the position channels repeat the OFFSETs.
    assert np.allclose(motion.local_pos[:, 2:], sk.offsets[None, 2:], atol=1e-4)
    # The hips stand about one OFFSET (94 cm) above the floor, not two.
    hips_height = motion.global_transforms()[0][:, 1, 1]
    assert hips_height.min() > 70.0 and hips_height.max() < 110.0


@pytest.mark.shared_mocap
@pytest.mark.parametrize("clip", ["cmu/cmu_01_01_120hz.bvh", "bandai/run_normal_001.bvh"])
def test_shared_clip_round_trip(shared_mocap: Path, tmp_path: Path, clip: str) -> None:
    motion = read_bvh(shared_mocap / clip)
    write_bvh(motion, tmp_path / "clip.bvh")
    back = read_bvh(tmp_path / "clip.bvh")
    assert back.skeleton.names == motion.skeleton.names
    assert (back.num_frames, back.fps) == (motion.num_frames, motion.fps)
    assert back.meta.extra["frame_time"] == motion.meta.extra["frame_time"]  # The file's own text.
    _assert_same_motion(motion, back)
