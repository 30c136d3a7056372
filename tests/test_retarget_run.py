"""`robostriker retarget` end to end on a short cut of the sample clip: outputs, mirroring, resume,
failure isolation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robostriker import data
from robostriker.mocap.bvh import read_bvh
from robostriker.mocap.bvh_write import write_bvh
from robostriker.mocap.ops import trim
from robostriker.retarget.clip import load_clip
from robostriker.retarget.ik.mirror import mirror_clip
from robostriker.retarget.ik.run import RetargetOptions, find_sources, run_batch
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.kinematics import body_poses

SAMPLE = data.path("samples", "boxing_sample.bvh")


@pytest.fixture(scope="module")
def short_clip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sample's first 1.5 s (guard and jab) as a BVH file."""
    path = tmp_path_factory.mktemp("src") / "jab.bvh"
    write_bvh(trim(read_bvh(SAMPLE), start=0.0, end=1.5), path, euler_order="YXZ")
    return path


@pytest.fixture(scope="module")
def retargeted(short_clip: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out")
    [outcome] = run_batch([short_clip], out, RetargetOptions(fps=50.0, mirror=True, command="test"))
    assert outcome.status == "ok", outcome.error
    return out


def test_outputs_have_the_documented_keys_and_shapes(retargeted: Path) -> None:
    clip = load_clip(retargeted / "jab.npz")
    T = clip.num_frames
    assert clip.fps == 50.0 and T == 76  # 1.5 s at 50 Hz, both ends included
    assert clip.joint_names == g1_constants.JOINT_NAMES
    assert clip.body_names == g1_constants.BODY_NAMES
    assert clip.body_pos_w.shape == (T, 30, 3) and clip.body_quat_w.shape == (T, 30, 4)
    assert clip.contacts.shape == (T, 2) and clip.contacts.dtype == bool
    np.testing.assert_allclose(np.linalg.norm(clip.root_quat, axis=1), 1.0, atol=1e-9)
    with np.load(retargeted / "jab.npz", allow_pickle=False) as z:
        assert {"fps", "joint_names", "body_names", "root_pos", "root_quat", "joint_pos", "joint_vel"} <= set(
            z.files
        )
        assert {
            "body_pos_w",
            "body_quat_w",
            "body_lin_vel_w",
            "body_ang_vel_w",
            "contacts",
            "provenance",
        } <= set(z.files)
    prov = clip.provenance
    assert prov["source"]["sha256"] and prov["source"]["fps"] == 60.0
    assert prov["robot"]["model_hash"] and prov["mapping_config"]["sha256"] and prov["command"] == "test"
    report = json.loads((retargeted / "jab.report.json").read_text())
    for key in (
        "ground_penetration_m",
        "stance_sole_height_median_m",
        "stance_skating_mean_mps",
        "joint_limit_violation_rad",
        "peak_joint_velocity_ratio",
        "self_penetration_max_m",
        "self_penetration_frames_frac",
        "fist_error_median_m",
        "fist_error_p95_m",
        "foot_error_median_m",
        "solve_time_s",
        "frames_per_s",
    ):
        assert key in report["metrics"], key
    config = json.loads((retargeted / "jab.config.json").read_text())
    assert config["post"]["fps"] == 50.0


def test_body_poses_are_the_forward_kinematics_of_the_joints(retargeted: Path) -> None:
    clip = load_clip(retargeted / "jab.npz")
    pos, _ = body_poses(g1_model.load_model(scene=True), clip.qpos)
    np.testing.assert_allclose(clip.body_pos_w, pos, atol=1e-9)
    # Linear velocities are central differences of the body origins.
    np.testing.assert_allclose(clip.body_lin_vel_w[1:-1], (pos[2:] - pos[:-2]) * clip.fps / 2, atol=1e-9)


def test_limits_hold_in_the_output(retargeted: Path) -> None:
    clip = load_clip(retargeted / "jab.npz")
    lo = np.array([j.lower for j in g1_constants.JOINTS])
    hi = np.array([j.upper for j in g1_constants.JOINTS])
    vmax = np.array([j.motor.velocity for j in g1_constants.JOINTS])
    assert np.all(clip.joint_pos >= lo - 1e-9) and np.all(clip.joint_pos <= hi + 1e-9)
    assert np.all(np.abs(clip.joint_vel) <= vmax * (1 + 1e-6))


def test_mirror_is_the_reflection_and_mirroring_twice_is_identity(retargeted: Path) -> None:
    clip = load_clip(retargeted / "jab.npz")
    mirrored = load_clip(retargeted / "jab_mirror.npz")
    assert mirrored.provenance["mirror_of"] == "jab"
    swap = g1_model.BODY_MIRROR_INDEX
    reflected = clip.body_pos_w[:, swap] * np.array([1.0, -1.0, 1.0])
    assert np.max(np.abs(mirrored.body_pos_w - reflected)) < 1e-3
    np.testing.assert_array_equal(mirrored.contacts, clip.contacts[:, ::-1])
    twice = mirror_clip(mirrored)
    np.testing.assert_allclose(twice.qpos, clip.qpos, atol=1e-12)
    np.testing.assert_allclose(twice.body_pos_w, clip.body_pos_w, atol=1e-9)


def test_a_rerun_skips_up_to_date_clips(short_clip: Path, retargeted: Path) -> None:
    before = (retargeted / "jab.npz").stat().st_mtime_ns
    [outcome] = run_batch([short_clip], retargeted, RetargetOptions(fps=50.0, mirror=True, command="test"))
    assert outcome.status == "skipped"
    assert (retargeted / "jab.npz").stat().st_mtime_ns == before


def test_one_bad_clip_does_not_stop_the_others(short_clip: Path, tmp_path: Path) -> None:
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "robostriker.cli.main", "retarget", str(bad), str(short_clip), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 1
    assert "broken.bvh" in res.stderr and "Traceback" not in res.stderr
    assert (out / "jab.npz").is_file()
    assert not any(p.name.startswith("broken") for p in out.iterdir())


def test_inputs_must_exist_and_be_mocap(tmp_path: Path) -> None:
    from robostriker.mocap.errors import InputError

    with pytest.raises(InputError, match="no such file"):
        find_sources([tmp_path / "missing.bvh"])
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(InputError, match=r"expected a \.bvh or \.mvnx"):
        find_sources([tmp_path / "notes.txt"])
    with pytest.raises(InputError, match=r"no \.bvh or \.mvnx files"):
        find_sources([tmp_path])


def test_plot_command_writes_a_png(retargeted: Path, tmp_path: Path) -> None:
    from robostriker.cli.main import main

    out = tmp_path / "clip.png"
    assert main(["plot", str(retargeted / "jab.npz"), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_placo_backend_runs_the_same_pipeline(short_clip: Path, tmp_path: Path) -> None:
    [outcome] = run_batch([short_clip], tmp_path, RetargetOptions(fps=50.0, solver="placo", command="test"))
    assert outcome.status == "ok", outcome.error
    assert outcome.metrics["ik_backend"] == "placo"
    assert outcome.metrics["joint_limit_violation_rad"] < 1e-9
    assert outcome.metrics["peak_joint_velocity_ratio"] <= 1.0 + 1e-6
    assert outcome.metrics["fist_error_median_m"] < 0.03


def test_start_and_end_retarget_a_stretch_of_the_source(short_clip: Path, tmp_path: Path) -> None:
    (o,) = run_batch([short_clip], tmp_path, RetargetOptions(fps=50.0, start=0.5, end=1.0))
    assert o.status == "ok", o.error
    clip = load_clip(tmp_path / f"{short_clip.stem}.npz")
    assert clip.num_frames == 26 and clip.provenance["source"]["trim_s"] == [0.5, 1.0]
    # The stretch is part of a new key: the whole clip in the same folder is not taken as up to date.
    (whole,) = run_batch([short_clip], tmp_path, RetargetOptions(fps=50.0))
    assert whole.status == "ok" and load_clip(tmp_path / f"{short_clip.stem}.npz").num_frames == 76
    with pytest.raises(ValueError, match="start, end"):
        RetargetOptions(start=1.0, end=0.5)


def test_a_rest_pose_before_the_take_is_dropped_unless_kept(short_clip: Path, tmp_path: Path) -> None:
    """Exporters that write the rest pose as frame 0 (Xsens MVN's BVH, CMU's cgspeed files) would give
    the robot a leap into the take; retarget drops that frame, says so, and records it."""
    motion = read_bvh(short_clip)
    rest = motion.local_quat[:1].copy()
    rest[..., :] = (1.0, 0.0, 0.0, 0.0)
    lifted = motion.local_pos[:1].copy()
    lifted[0, 0, 1] += 60.0  # 0.6 m up (the file is in centimetres, Y-up)
    src = tmp_path / "with_rest.bvh"
    write_bvh(
        motion.replace(
            local_pos=np.concatenate([lifted, motion.local_pos]),
            local_quat=np.concatenate([rest, motion.local_quat]),
        ),
        src,
        euler_order="YXZ",
    )
    (o,) = run_batch([src], tmp_path / "dropped", RetargetOptions(fps=50.0))
    assert o.status == "ok", o.error
    clip = load_clip(tmp_path / "dropped" / "with_rest.npz")
    assert clip.provenance["source"]["rest_pose_dropped"] is True
    assert clip.provenance["source"]["frames"] == motion.num_frames
    (kept,) = run_batch([src], tmp_path / "kept", RetargetOptions(fps=50.0, keep_rest_pose=True))
    assert kept.status == "ok", kept.error
    kept_clip = load_clip(tmp_path / "kept" / "with_rest.npz")
    assert kept_clip.provenance["source"]["rest_pose_dropped"] is False
    assert kept_clip.provenance["source"]["frames"] == motion.num_frames + 1
