"""The command line end to end: output shapes, one-line errors, exit codes, nothing written on failure."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from robostriker import data
from robostriker.cli.main import EXIT_BAD_INPUT, main

SAMPLE_BVH = data.path("samples", "boxing_sample.bvh")
SAMPLE_MVNX = data.path("samples", "boxing_sample.mvnx")

INSPECT_KEYS = [
    "format",
    "family",
    "root",
    "joints",
    "frames",
    "fps",
    "duration_s",
    "length_unit",
    "up_axis",
    "height_m",
    "mapped",
    "unmapped",
    "optional_unmapped",
]


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "robostriker.cli.main", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


@pytest.mark.parametrize("path", [SAMPLE_BVH, SAMPLE_MVNX], ids=["bvh", "mvnx"])
def test_inspect_json_has_the_documented_keys(path: Path) -> None:
    res = run_cli("inspect", str(path), "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert list(info) == INSPECT_KEYS
    assert info["frames"] == 421 and info["fps"] == 60.0
    # Only core joints are "unmapped"; missing heels and end points are listed apart.
    assert info["unmapped"] == []
    assert all("heel" in u or "end" in u or "top" in u for u in info["optional_unmapped"])
    assert 1.5 <= info["height_m"] <= 2.0


def test_inspect_table_names_the_family() -> None:
    res = run_cli("inspect", str(SAMPLE_BVH))
    assert res.returncode == 0, res.stderr
    assert "xsens_bvh" in res.stdout and "421" in res.stdout


def test_bad_file_is_one_line_exit_2_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "truncated.bvh"
    bad.write_text(SAMPLE_BVH.read_text()[:700])
    res = run_cli("inspect", str(bad))
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and str(bad) in lines[0]
    assert "Traceback" not in res.stderr


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "not_bvh.bvh"
    bad.write_text("hello world\n")
    res = run_cli("inspect", str(bad), "--debug")
    assert res.returncode != 0
    assert "Traceback" in res.stderr


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    res = run_cli("inspect", str(tmp_path / "nope.bvh"))
    assert res.returncode == 2
    assert res.stderr.startswith("error:") and "nope.bvh" in res.stderr


def test_robot_info_json_lists_29_joints_in_official_order() -> None:
    res = run_cli("robot", "info", "g1", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    names = [j["name"] for j in info["joints"]]
    assert len(names) == 29
    assert names[:6] == [
        "left_hip_pitch_joint",
        "left_hip_roll_joint",
        "left_hip_yaw_joint",
        "left_knee_joint",
        "left_ankle_pitch_joint",
        "left_ankle_roll_joint",
    ]
    assert names[12:15] == ["waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint"]


def test_unknown_robot_lists_the_valid_names() -> None:
    res = run_cli("robot", "info", "h1")
    assert res.returncode == 2
    assert "g1" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("fmt", ["mjcf", "urdf"])
def test_robot_export_writes_a_loadable_file(tmp_path: Path, fmt: str) -> None:
    res = run_cli("robot", "export", "g1", "--format", fmt, "-o", str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr
    path = Path(res.stdout.strip())
    assert path.exists() and path.parent == tmp_path / "out"
    if fmt == "mjcf":
        import mujoco

        model = mujoco.MjModel.from_xml_path(str(path))
        assert model.nu == 29
    else:
        import pinocchio

        model = pinocchio.buildModelFromUrdf(str(path), pinocchio.JointModelFreeFlyer())
        assert model.nv == 35


def test_robot_stand_writes_a_still_standing_clip_that_validates_and_joins_a_library(tmp_path: Path) -> None:
    import numpy as np

    from robostriker.retarget.clip import load_clip
    from robostriker.retarget.robot import g1_model

    res = run_cli("robot", "stand", "g1", "--seconds", "2", "-o", str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr
    clip = load_clip(Path(res.stdout.strip()))
    assert clip.num_frames == 101 and clip.fps == 50.0
    np.testing.assert_allclose(clip.qpos, np.tile(g1_model.default_qpos(), (101, 1)))
    assert np.abs(clip.joint_vel).max() == 0.0 and clip.contacts.all()
    assert (
        json.loads((tmp_path / "out" / "stand.report.json").read_text())["metrics"]["ground_penetration_m"]
        < 1e-3
    )
    assert run_cli("validate", str(tmp_path / "out" / "stand.npz")).returncode == 0
    assert run_cli("library", "init", str(tmp_path / "lib")).returncode == 0
    added = run_cli(
        "library", "add", str(tmp_path / "lib"), str(tmp_path / "out" / "stand.npz"), "--tag", "stand"
    )
    assert added.returncode == 0, added.stderr


def test_robot_stand_refuses_a_duration_that_is_not_positive(tmp_path: Path) -> None:
    res = run_cli("robot", "stand", "g1", "--seconds", "0", "-o", str(tmp_path / "out"))
    assert res.returncode == EXIT_BAD_INPUT
    assert res.stderr.strip() == "error: seconds: expected a positive duration [s], got 0.0"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("argv", "got", "expected"),
    [
        (["train"], "nothing", "`train tracker` or `train distill` or `train warmup` or `train selfplay`"),
        (["eval", "trackers", "RUN"], "'trackers'", "`eval tracker` or `eval distill` or `eval warmup`"),
    ],
)
def test_a_group_word_without_its_command_is_a_one_line_error(
    argv: list[str], got: str, expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err == f"error: {argv[0]}: expected {expected}, got {got} after '{argv[0]}'"


@pytest.mark.parametrize("group", ["train", "eval"])
def test_a_group_word_with_help_lists_its_commands(group: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([group, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"{group}-tracker" in out and f"{group}-distill" in out
