"""The MVNX reader and writer: round trips, the two real files, every kind of bad input, and a fuzz test."""

from __future__ import annotations

import functools
import tempfile
import tracemalloc
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import Motion, MotionMeta, Skeleton
from robostriker.mocap.mvnx import END_SITE_POINTS, read_mvnx
from robostriker.mocap.mvnx_write import write_mvnx

V4 = ("mvnx", "xsens_mvnx_v4_60hz.mvnx")
V3 = ("mvnx", "xsens_mvnx_v3_240hz.mvnx")


def extra(motion: Motion, key: str) -> Any:
    """A format-specific fact from ``meta.extra``, whose values are typed ``object`` there."""
    return motion.meta.extra[key]


def small_motion(num_frames: int = 5, *, seed: int = 0) -> Motion:
    """A five-segment body with two end sites, random rotations and a moving root."""
    rng = np.random.default_rng(seed)
    names = ("Pelvis", "T8", "Head", "LeftUpperLeg", "LeftFoot", "pTopOfHead", "pLeftToe")
    parents = np.array([-1, 0, 1, 0, 3, 2, 4])
    offsets = np.array(
        [[0, 0, 0], [0, 0, 0.4], [0, 0, 0.2], [0, 0.1, 0], [0, 0, -0.8], [0, 0, 0.18], [0.15, 0, -0.08]],
        dtype=np.float64,
    )
    is_end = np.array([False] * 5 + [True] * 2)
    skel = Skeleton(names=names, parents=parents, offsets=offsets, is_end_site=is_end)
    local_pos = np.repeat(offsets[None], num_frames, axis=0)
    local_pos[:, 0] = rng.normal(size=(num_frames, 3)) + np.array([0.0, 0.0, 1.0])
    local_quat = rot.normalize(rng.normal(size=(num_frames, len(names), 4)))
    local_quat[:, is_end] = rot.identity(num_frames, 2)
    contacts = rng.random((num_frames, 2)) > 0.5
    meta = MotionMeta(format="synthetic", foot_contacts=contacts)
    return Motion(skeleton=skel, fps=50.0, local_pos=local_pos, local_quat=local_quat, meta=meta)


def file_frames(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """An independent, non-streaming parse: segment labels, normal-frame positions and quaternions."""
    root = ET.parse(path).getroot()
    ns = {"m": "http://www.xsens.com/mvn/mvnx"}
    segments = [str(s.get("label")) for s in root.iterfind("m:subject/m:segments/m:segment", ns)]
    pos, quat = [], []
    for frame in root.iterfind("m:subject/m:frames/m:frame", ns):
        if frame.get("type") == "normal":
            pos.append(np.array(frame.findtext("m:position", "", ns).split(), float).reshape(-1, 3))
            quat.append(np.array(frame.findtext("m:orientation", "", ns).split(), float).reshape(-1, 4))
    return segments, np.array(pos), np.array(quat)


def assert_same_rotations(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    """q and -q are the same rotation."""
    dots = np.abs(np.sum(rot.normalize(a) * rot.normalize(b), axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


# -- round trips -----------------------------------------------------------------------------------


def test_round_trip_synthetic(tmp_path: Path) -> None:
    motion = small_motion()
    path = tmp_path / "small.mvnx"
    write_mvnx(motion, path)
    back = read_mvnx(path)
    assert back.skeleton.names == motion.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_array_equal(back.skeleton.is_end_site, motion.skeleton.is_end_site)
    np.testing.assert_array_equal(back.skeleton.offsets, motion.skeleton.offsets)
    assert back.fps == motion.fps
    pos, quat = motion.global_transforms()
    pos_back, quat_back = back.global_transforms()
    np.testing.assert_allclose(pos_back, pos, atol=1e-12)
    assert_same_rotations(quat_back, quat, atol=1e-12)
    np.testing.assert_allclose(back.local_pos, motion.local_pos, atol=1e-12)
    np.testing.assert_array_equal(back.meta.foot_contacts, motion.meta.foot_contacts)
    # (T, 2) left/right flags are written as heel and toe of each foot.
    assert motion.meta.foot_contacts is not None
    raw = extra(back, "foot_contacts_raw")
    np.testing.assert_array_equal(raw, motion.meta.foot_contacts[:, [0, 0, 1, 1]])
    assert extra(back, "foot_contact_labels") == (
        "LeftFoot_Heel",
        "LeftFoot_Toe",
        "RightFoot_Heel",
        "RightFoot_Toe",
    )
    # The exact times of a 50 Hz clip in whole ms.
    np.testing.assert_array_equal(extra(back, "time_ms"), np.arange(5) * 20)
    # Without calibration poses in the motion, the rest pose is written as identity and tpose frames,
    # standing on the floor.
    calibration = extra(back, "calibration")
    assert set(calibration) == {"identity", "tpose"}
    np.testing.assert_allclose(calibration["identity"]["quat"], rot.identity(5))
    assert calibration["identity"]["pos"][0, 2] == pytest.approx(0.8 + 0.08)


def test_round_trip_with_precision_and_frame_rate(tmp_path: Path) -> None:
    motion = small_motion(7, seed=3)
    path = tmp_path / "six.mvnx"
    write_mvnx(motion, path, precision=6, frame_rate=240)
    back = read_mvnx(path)
    assert back.fps == 240.0
    np.testing.assert_allclose(back.global_transforms()[0], motion.global_transforms()[0], atol=2e-6)
    assert 'frameRate="240"' in path.read_text()


@pytest.mark.shared_mocap
@pytest.mark.parametrize("parts", [V4, V3])
def test_round_trip_real_files(shared_mocap: Path, tmp_path: Path, parts: tuple[str, str]) -> None:
    motion = read_mvnx(shared_mocap.joinpath(*parts))
    path = tmp_path / "copy.mvnx"
    write_mvnx(motion, path)
    back = read_mvnx(path)
    assert back.skeleton.names == motion.skeleton.names
    np.testing.assert_array_equal(back.skeleton.parents, motion.skeleton.parents)
    np.testing.assert_allclose(back.skeleton.offsets, motion.skeleton.offsets, atol=1e-15)
    np.testing.assert_allclose(back.local_pos, motion.local_pos, atol=1e-12)
    assert_same_rotations(back.local_quat, motion.local_quat, atol=1e-12)
    assert back.fps == motion.fps
    np.testing.assert_array_equal(extra(back, "time_ms"), extra(motion, "time_ms"))
    assert extra(back, "calibration").keys() == extra(motion, "calibration").keys()
    for kind, pose in extra(motion, "calibration").items():
        np.testing.assert_allclose(extra(back, "calibration")[kind]["pos"], pose["pos"], atol=1e-15)
    # Every point of the source survives, not only the connectors and end sites.
    points, points_back = extra(motion, "mvnx_points"), extra(back, "mvnx_points")
    assert {s: list(p) for s, p in points_back.items()} == {s: list(p) for s, p in points.items()}
    if motion.meta.foot_contacts is None:
        assert back.meta.foot_contacts is None
    else:
        np.testing.assert_array_equal(extra(back, "foot_contacts_raw"), extra(motion, "foot_contacts_raw"))


# -- the two real files ------------------------------------------------------------------------------


@pytest.mark.shared_mocap
def test_v4_file_facts(shared_mocap: Path) -> None:
    motion = read_mvnx(shared_mocap.joinpath(*V4))
    skel = motion.skeleton
    assert motion.fps == 60.0
    assert motion.num_frames == 112
    assert int(np.sum(~skel.is_end_site)) == 23
    assert skel.names[0] == "Pelvis"
    assert skel.names[skel.parents[skel.index("LeftToe")]] == "LeftFoot"
    assert skel.names[skel.parents[skel.index("RightShoulder")]] == "T8"
    assert set(extra(motion, "calibration")) == {"identity", "tpose", "tpose-isb"}
    assert extra(motion, "calibration")["tpose"]["pos"].shape == (23, 3)
    assert extra(motion, "calibration")["tpose"]["quat"].shape == (23, 4)
    assert extra(motion, "mvnx_version") == "4"
    assert (motion.meta.format, motion.meta.length_unit, motion.meta.up_axis) == ("mvnx", "m", "z")
    assert motion.meta.foot_contacts is not None and motion.meta.foot_contacts.shape == (112, 2)
    assert extra(motion, "foot_contacts_raw").shape == (112, 4)
    assert extra(motion, "foot_contact_labels")[0] == "LeftFoot_Heel"
    # Timestamps are whole ms (16/17 ms steps), kept apart from the nominal rate.
    time_ms = extra(motion, "time_ms")
    np.testing.assert_array_equal(time_ms[:4], [0, 17, 33, 50])
    assert set(np.diff(time_ms)) == {16, 17}
    # The end sites are the file's own points: the top of the head sits 0.1715 m above the head joint.
    assert set(END_SITE_POINTS) <= set(skel.names)
    np.testing.assert_allclose(skel.offsets[skel.index("pTopOfHead")], [-0.000176, 0.0, 0.171505])
    assert skel.is_end_site[skel.index("pLeftHeelFoot")]
    # Segment offsets come from the connector points (pos_b) and match the identity calibration pose.
    np.testing.assert_allclose(skel.offsets[skel.index("L5")], [-0.00022, 0.0, 0.11496])
    identity = extra(motion, "calibration")["identity"]["pos"]
    rest = Motion(
        skeleton=skel,
        fps=60.0,
        local_pos=np.concatenate((identity[None, :1], skel.offsets[None, 1:]), axis=1),
        local_quat=rot.identity(1, skel.num_joints),
    ).global_transforms()[0][0, :23]
    np.testing.assert_allclose(rest, identity, atol=2e-6)


@pytest.mark.shared_mocap
def test_v3_file_facts(shared_mocap: Path) -> None:
    motion = read_mvnx(shared_mocap.joinpath(*V3))
    assert motion.fps == 240.0  # not the 250 Hz that the 4 ms timestamps suggest
    assert motion.num_frames == 4
    assert set(extra(motion, "calibration")) == {"npose", "tpose"}
    assert extra(motion, "mvnx_version") == "3"
    assert motion.meta.foot_contacts is None
    assert "foot_contacts_raw" not in motion.meta.extra
    np.testing.assert_array_equal(extra(motion, "time_ms"), [0, 4, 8, 12])
    assert int(np.sum(~motion.skeleton.is_end_site)) == 23
    # Version 3 keeps its points in <pos_s>.
    np.testing.assert_allclose(
        motion.skeleton.offsets[motion.skeleton.index("L5")], [-0.000075, 0.0, 0.09681]
    )


@pytest.mark.shared_mocap
@pytest.mark.parametrize("parts", [V4, V3])
def test_forward_kinematics_reproduces_file_positions(shared_mocap: Path, parts: tuple[str, str]) -> None:
    path = shared_mocap.joinpath(*parts)
    motion = read_mvnx(path)
    segments, pos_file, quat_file = file_frames(path)
    n_seg = len(segments)
    assert tuple(segments) == motion.skeleton.names[:n_seg]
    pos, quat = motion.global_transforms()
    assert np.abs(pos[:, :n_seg] - pos_file).max() < 1e-6
    assert_same_rotations(quat[:, :n_seg], quat_file, atol=1e-6)
    # End sites ride on their segments at the point offsets.
    head, top = motion.skeleton.index("Head"), motion.skeleton.index("pTopOfHead")
    expected = pos_file[:, head] + rot.rotate(rot.normalize(quat_file[:, head]), motion.skeleton.offsets[top])
    np.testing.assert_allclose(pos[:, top], expected, atol=1e-6)


# -- bad input -------------------------------------------------------------------------------------


@functools.cache
def valid_text(num_frames: int = 2) -> str:
    """A small valid MVNX file (five segments, four decimals) as text."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "valid.mvnx"
        write_mvnx(small_motion(num_frames), path, precision=4)
        return path.read_text()


def read_text(tmp_path: Path, text: str | bytes, **kwargs: int) -> Motion:
    path = tmp_path / "bad.mvnx"
    if isinstance(text, str):
        path.write_text(text, encoding="utf-8")
    else:
        path.write_bytes(text)
    return read_mvnx(path, **kwargs)


def replace_in_first_normal_frame(text: str, field: str, new: str) -> str:
    head, sep, tail = text.partition('type="normal"')
    start = tail.index(f"<{field}>") + len(field) + 2
    end = tail.index(f"</{field}>")
    return head + sep + tail[:start] + new + tail[end:]


def test_malformed_xml_names_line_and_column(tmp_path: Path) -> None:
    text = valid_text()
    lines = text.splitlines(keepends=True)
    k = next(i for i, line in enumerate(lines) if '<segment label="T8"' in line)
    lines[k] = lines[k].replace('label="T8"', 'label="T8" <', 1)
    with pytest.raises(InputError) as err:
        read_text(tmp_path, "".join(lines))
    assert "malformed XML" in err.value.message
    assert err.value.where is not None and err.value.where.startswith(f"line {k + 1}, column ")


def test_truncated_file(tmp_path: Path) -> None:
    text = valid_text()
    with pytest.raises(InputError, match="malformed XML"):
        read_text(tmp_path, text[: len(text) // 2])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('<?xml version="1.0"?><bvh/>', "root element is <bvh>, expected <mvnx>"),
        ('<mvnx version="4"><subject frameRate="60"/></mvnx>', "no <segment> definitions"),
        ("", "malformed XML"),
        ("HIERARCHY\nROOT Hips\n", "malformed XML"),
        ('<?xml version="1.0" encoding="nan-8"?><mvnx/>', "names an encoding that cannot be read"),
    ],
)
def test_not_mvnx(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(InputError, match=match):
        read_text(tmp_path, text)


def test_wrong_value_count_names_frame_and_field(tmp_path: Path) -> None:
    text = valid_text()
    head, sep, tail = text.partition('<frame time="20" index="1"')
    start = tail.index("<position>") + len("<position>")
    bad = head + sep + tail[:start] + "0.5 " + tail[start:]
    with pytest.raises(InputError) as err:
        read_text(tmp_path, bad)
    assert err.value.where == "<frame index=1>"
    assert "<position> has 16 values, expected 15 (3 per segment for 5 segments)" in err.value.message


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_values(tmp_path: Path, value: str) -> None:
    text = valid_text()
    position = text[text.index('type="normal"') :]
    numbers = position[position.index("<position>") + 10 : position.index("</position>")].split()
    numbers[4] = value
    with pytest.raises(InputError, match="NaN or infinite") as err:
        read_text(tmp_path, replace_in_first_normal_frame(text, "position", " ".join(numbers)))
    assert err.value.where == "<frame index=0>"


def test_non_numeric_value(tmp_path: Path) -> None:
    text = valid_text()
    position = text[text.index('type="normal"') :]
    numbers = position[position.index("<orientation>") + 13 : position.index("</orientation>")].split()
    numbers[0] = "1.0.0"
    with pytest.raises(InputError, match="<orientation> holds a value that is not a number"):
        read_text(tmp_path, replace_in_first_normal_frame(text, "orientation", " ".join(numbers)))


def test_non_unit_quaternion(tmp_path: Path) -> None:
    text = valid_text()
    numbers = ["0"] * 20
    with pytest.raises(InputError, match="expected a unit quaternion"):
        read_text(tmp_path, replace_in_first_normal_frame(text, "orientation", " ".join(numbers)))


def test_no_normal_frames(tmp_path: Path) -> None:
    text = valid_text()
    start = text.index('<frame time="0" index="0"')
    end = text.index("</frames>")
    with pytest.raises(InputError, match=r'no <frame type="normal"> frames'):
        read_text(tmp_path, text[:start] + text[end:])


def test_file_above_max_bytes(tmp_path: Path) -> None:
    text = valid_text()
    with pytest.raises(InputError, match="above max_bytes=100"):
        read_text(tmp_path, text, max_bytes=100)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read the file"):
        read_mvnx(tmp_path / "nope.mvnx")


def test_bad_frame_rate(tmp_path: Path) -> None:
    text = valid_text().replace('frameRate="50"', 'frameRate="fast"')
    with pytest.raises(InputError, match="not a positive frame rate") as err:
        read_text(tmp_path, text)
    assert err.value.where == "<subject>"


def test_unknown_connector_lists_valid_names(tmp_path: Path) -> None:
    text = valid_text().replace("<connector1>Pelvis/jT8</connector1>", "<connector1>Hips/jT8</connector1>")
    with pytest.raises(InputError, match="names no known segment; valid segments: Pelvis, T8, Head"):
        read_text(tmp_path, text)


def test_two_roots(tmp_path: Path) -> None:
    text = valid_text()
    start = text.index('<joint label="jHead">')
    end = text.index("</joint>", start) + len("</joint>")
    with pytest.raises(InputError, match=r"2 segments without a parent \(Pelvis, Head\)"):
        read_text(tmp_path, text[:start] + text[end:])


def test_foot_contacts_in_some_frames_only(tmp_path: Path) -> None:
    text = valid_text()
    last = text.rindex("<footContacts>")
    end = text.index("</footContacts>", last) + len("</footContacts>")
    with pytest.raises(InputError, match="present in some normal frames but not in others"):
        read_text(tmp_path, text[:last] + text[end:])


def test_frames_are_streamed_not_kept(tmp_path: Path) -> None:
    """A long file reads in bounded memory: the XML tree never holds more than one frame."""
    num_frames = 6000
    motion = small_motion(num_frames, seed=1)
    path = tmp_path / "long.mvnx"
    write_mvnx(motion, path, precision=6)
    tracemalloc.start()
    try:
        back = read_mvnx(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert back.num_frames == num_frames
    # What has to be kept: one row of 5 x 7 values, 4 contact flags and the time per frame, and the
    # result, 7 joints x 7 values [bytes]. An element tree of the frames alone would add about 2 kB
    # per frame (12 MB here).
    needed = num_frames * (40 + 7 * 7) * 8
    assert peak < 2.5 * needed + 1_000_000, (peak, needed)


# -- writer ----------------------------------------------------------------------------------------


def test_write_is_atomic(tmp_path: Path) -> None:
    path = tmp_path / "clip.mvnx"
    write_mvnx(small_motion(), path)
    before = path.read_bytes()
    broken = small_motion()
    broken.local_pos[2, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        write_mvnx(broken, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mvnx"]


def test_writer_rejects_bad_options(tmp_path: Path) -> None:
    motion = small_motion()
    with pytest.raises(ValueError, match="foot_contacts: expected shape"):
        write_mvnx(motion, tmp_path / "a.mvnx", foot_contacts=np.ones((3, 2), dtype=bool))
    with pytest.raises(ValueError, match="frame_rate"):
        write_mvnx(motion, tmp_path / "a.mvnx", frame_rate=0.0)
    with pytest.raises(ValueError, match=r"calibration\['tpose'\]"):
        write_mvnx(
            motion,
            tmp_path / "a.mvnx",
            calibration={"tpose": {"pos": np.zeros((2, 3)), "quat": np.zeros((2, 4))}},
        )


def test_writer_takes_explicit_calibration(tmp_path: Path) -> None:
    motion = small_motion()
    pose = {"pos": np.arange(15.0).reshape(5, 3), "quat": rot.identity(5)}
    write_mvnx(motion, tmp_path / "c.mvnx", calibration={"npose": pose})
    back = read_mvnx(tmp_path / "c.mvnx")
    assert set(extra(back, "calibration")) == {"npose"}
    np.testing.assert_array_equal(extra(back, "calibration")["npose"]["pos"], pose["pos"])


# -- fuzzing ---------------------------------------------------------------------------------------

_FUZZ_SOURCE = valid_text(2).encode()

_mutation = st.one_of(
    st.tuples(st.just("truncate"), st.integers(0, len(_FUZZ_SOURCE)), st.just(b"")),
    st.tuples(st.just("replace"), st.integers(0, len(_FUZZ_SOURCE) - 1), st.binary(min_size=1, max_size=4)),
    st.tuples(st.just("insert"), st.integers(0, len(_FUZZ_SOURCE)), st.binary(min_size=1, max_size=8)),
    st.tuples(
        st.just("token"),
        st.integers(0, len(_FUZZ_SOURCE) - 1),
        st.sampled_from(
            [b"<", b">", b"&", b'"', b"nan", b"-", b" ", b"1e999", b"</frame>", b"/", b"\x00", b"\xff"]
        ),
    ),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_mutation, min_size=1, max_size=3))
def test_fuzzed_files_raise_only_input_error(
    tmp_path_factory: pytest.TempPathFactory, mutations: list[tuple[str, int, bytes]]
) -> None:
    data = bytearray(_FUZZ_SOURCE)
    for kind, at, payload in mutations:
        at = min(at, len(data))
        if kind == "truncate":
            del data[at:]
        elif kind in ("replace", "token"):
            data[at : at + len(payload)] = payload
        else:
            data[at:at] = payload
    path = tmp_path_factory.getbasetemp() / "fuzz.mvnx"
    path.write_bytes(bytes(data))
    try:
        motion = read_mvnx(path)
    except InputError as err:
        assert str(err).startswith(str(path))
    else:
        # Whatever is read must be a consistent clip.
        assert motion.num_frames >= 1
        assert np.all(np.isfinite(motion.local_pos)) and np.all(np.isfinite(motion.local_quat))
