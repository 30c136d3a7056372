"""Validation: a clean clip passes, each injected fault is caught by its check, and the config is strict."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from robostriker import data
from robostriker.mocap.errors import InputError
from robostriker.retarget.clip import RobotClip, save_clip
from robostriker.retarget.library import torque
from robostriker.retarget.library.validate import (
    CHECKS,
    ValidationConfig,
    load_validation_config,
    validate_clip,
    validate_path,
    validation_table,
)
from robostriker.retarget.post import finite_difference
from robostriker.retarget.robot import g1_constants, g1_model
from robostriker.retarget.robot.kinematics import body_states

FPS = 50.0
T = 60
J = {name: 7 + i for i, name in enumerate(g1_constants.JOINT_NAMES)}


def standing_qpos(T: int = T, fps: float = FPS) -> np.ndarray:
    """The default standing pose, soles on the floor, arms swinging gently (a clean clip)."""
    t = np.arange(T) / fps
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    for side in ("left", "right"):
        qpos[:, J[f"{side}_shoulder_pitch_joint"]] += 0.2 * np.sin(2 * np.pi * 0.5 * t)
        qpos[:, J[f"{side}_elbow_joint"]] += 0.2 * np.sin(2 * np.pi * 0.5 * t)
    return qpos


def make_clip(qpos: np.ndarray, *, fps: float = FPS, contacts: np.ndarray | None = None) -> RobotClip:
    """A clip whose bodies and velocities are consistent with ``qpos`` (as the retargeter writes them)."""
    model = g1_model.load_model(scene=True)
    states = body_states(model, qpos, fps=fps)
    return RobotClip(
        fps=fps,
        joint_names=g1_constants.JOINT_NAMES,
        body_names=states.names,
        root_pos=qpos[:, :3].copy(),
        root_quat=qpos[:, 3:7].copy(),
        joint_pos=qpos[:, 7:].copy(),
        joint_vel=finite_difference(qpos[:, 7:], fps=fps),
        body_pos_w=states.pos_w,
        body_quat_w=states.quat_w,
        body_lin_vel_w=states.lin_vel_w,
        body_ang_vel_w=states.ang_vel_w,
        contacts=np.ones((len(qpos), 2), dtype=bool) if contacts is None else contacts,
        provenance={"source": {"path": "synthetic"}},
    )


@pytest.fixture(scope="module")
def clean() -> RobotClip:
    return make_clip(standing_qpos())


def test_clean_clip_passes_every_check(clean: RobotClip) -> None:
    report = validate_clip(clean, name="clean")
    assert [c.name for c in report.checks] == list(CHECKS)
    assert report.passed, report.failed
    assert all(c.status == "pass" for c in report.checks), [(c.name, c.detail) for c in report.checks]
    # The summary goes into the library manifest: strict JSON, with every check and its timing.
    summary = json.loads(json.dumps(report.summary(), allow_nan=False))
    assert summary["passed"] and set(summary["checks"]) == set(CHECKS)
    assert set(report.timings) >= set(CHECKS) | {"clip_metrics"}
    # No timings in the summary: a manifest that stores it must not change from one run to the next.
    assert json.dumps(validate_clip(clean, name="clean").summary()) == json.dumps(report.summary())
    assert "clean" in validation_table([report]) and "1 of 1 clips pass" in validation_table([report])


def _with_qpos(change: Callable[[np.ndarray], None]) -> RobotClip:
    qpos = standing_qpos()
    change(qpos)
    return make_clip(qpos)


def _spike(q: np.ndarray) -> None:
    q[30, J["left_knee_joint"]] += 1.2


def _teleport(q: np.ndarray) -> None:
    q[30:, 0] += 1.0


def _high(q: np.ndarray) -> None:
    q[:, 2] += 2.2


def _sunk(q: np.ndarray) -> None:
    q[:, 2] -= 0.05


def _skate(q: np.ndarray) -> None:
    q[:, 0] += 0.5 * np.arange(T) / FPS


def _arm_in_torso(q: np.ndarray) -> None:
    q[:, J["left_shoulder_roll_joint"]] = -0.4


def _wrist_beyond_range(q: np.ndarray) -> None:
    q[:, J["left_wrist_yaw_joint"]] = 1.8  # range +-1.614 rad


def _violent_arm(q: np.ndarray) -> None:
    # 4 Hz, 0.3 rad: 7.5 rad/s and 190 rad/s^2, well inside the velocity and acceleration bounds, but
    # swinging the whole arm that hard takes about twice the shoulder's 25 N m.
    q[:, J["left_shoulder_pitch_joint"]] = 0.2 + 0.3 * np.sin(2 * np.pi * 4.0 * np.arange(T) / FPS)


@pytest.mark.parametrize(
    ("fault", "check"),
    [
        (_wrist_beyond_range, "joint_range"),
        (_spike, "joint_velocity"),
        (_spike, "joint_acceleration"),
        (_teleport, "teleport"),
        (_high, "root_height"),
        (_sunk, "ground_penetration"),
        (_skate, "foot_skating"),
        (_arm_in_torso, "self_penetration"),
        (_violent_arm, "torque"),
    ],
)
def test_each_fault_is_caught_by_its_check(fault: Callable[[np.ndarray], None], check: str) -> None:
    report = validate_clip(_with_qpos(fault))
    result = report.check(check)
    assert result.status == "fail", (check, result.detail)
    assert not report.passed and check in report.failed
    assert result.detail


def test_a_leap_out_of_the_first_frame_is_named_as_a_rest_pose() -> None:
    def rest_first(q: np.ndarray) -> None:
        q[0, 0] -= 1.0

    detail = validate_clip(_with_qpos(rest_first)).check("teleport").detail
    assert "after frame 0" in detail and "rest pose" in detail and "--keep-rest-pose" in detail
    # A jump in the middle of the clip is not a rest pose.
    assert "rest pose" not in validate_clip(_with_qpos(_teleport)).check("teleport").detail


def test_arm_in_torso_names_the_geoms(clean: RobotClip) -> None:
    result = validate_clip(_with_qpos(_arm_in_torso)).check("self_penetration")
    assert result.value is not None and result.value > 0.04
    assert "torso_collision" in result.detail and "left_" in result.detail


def test_violent_arm_fails_on_the_shoulder_only() -> None:
    report = validate_clip(_with_qpos(_violent_arm))
    assert report.failed == ("torque",), [(c.name, c.detail) for c in report.checks if c.status == "fail"]
    result = report.check("torque")
    assert result.extra["peak_joint"] == "left_shoulder_pitch_joint"
    assert set(result.extra["joints_over"]) <= {"left_shoulder_pitch_joint", "left_shoulder_roll_joint"}


def test_nan_fails_and_skips_the_rest(clean: RobotClip) -> None:
    joint_pos = clean.joint_pos.copy()
    joint_pos[10, 3] = np.nan
    report = validate_clip(dataclasses.replace(clean, joint_pos=joint_pos))
    assert report.check("finite").status == "fail"
    assert "joint_pos[10, 3]" in report.check("finite").detail
    assert all(c.status == "skip" for c in report.checks[1:])
    assert json.dumps(report.summary(), allow_nan=False)


def test_quaternion_sign_flip(clean: RobotClip) -> None:
    root_quat = clean.root_quat.copy()
    root_quat[40] *= -1.0
    report = validate_clip(dataclasses.replace(clean, root_quat=root_quat))
    assert report.failed == ("quaternion_flip",)
    # Two flips: into the other hemisphere and back.
    assert report.check("quaternion_flip").value == 2


def test_mislabelled_fps_and_stale_bodies(clean: RobotClip) -> None:
    # Velocities computed at 50 Hz but the file says 30 Hz.
    report = validate_clip(dataclasses.replace(clean, fps=30.0))
    assert report.check("consistency").status == "fail"
    assert "fps" in report.check("consistency").detail
    body_pos = clean.body_pos_w.copy()
    body_pos[:, 12] += [0.0, 0.0, 0.01]
    report = validate_clip(dataclasses.replace(clean, body_pos_w=body_pos))
    assert report.check("kinematics").status == "fail"
    assert clean.body_names[12] in report.check("kinematics").detail


def test_wrong_joint_order_skips_model_checks(clean: RobotClip) -> None:
    names = list(clean.joint_names)
    names[0], names[1] = names[1], names[0]
    report = validate_clip(dataclasses.replace(clean, joint_names=tuple(names)))
    assert report.check("consistency").status == "fail"
    assert all(c.status == "skip" for c in report.checks[2:])


def test_single_frame_clip_is_handled(clean: RobotClip) -> None:
    one = make_clip(standing_qpos(T=1))
    report = validate_clip(one)
    assert report.passed, [(c.name, c.detail) for c in report.checks if c.status == "fail"]


# -- Config ------------------------------------------------------------------------------------------


def test_shipped_toml_documents_exactly_the_defaults() -> None:
    assert load_validation_config() == ValidationConfig()
    text = data.path("validate.toml").read_text()
    for section in dataclasses.fields(ValidationConfig):
        assert f"[{section.name}]" in text
        for key in dataclasses.fields(getattr(ValidationConfig(), section.name)):
            assert f"\n{key.name} = " in text, (section.name, key.name)


def test_user_config_overrides_and_disables(tmp_path: Path, clean: RobotClip) -> None:
    user = tmp_path / "strict.toml"
    user.write_text("[foot_skating]\nmax_speed = 0.0\n\n[torque]\nenabled = false\n")
    config = load_validation_config(user)
    assert config.foot_skating.max_speed == 0.0 and config.root_height == ValidationConfig().root_height
    assert config.digest() != ValidationConfig().digest()
    report = validate_clip(_with_qpos(_skate), config=config)
    assert report.check("torque").status == "skip" and "disabled" in report.check("torque").detail
    assert report.check("foot_skating").status == "fail"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[foot_skating]\nmax_sped = 1.0\n", r"bad\.toml:foot_skating\.max_sped: unknown key.*max_speed"),
        ("[skating]\nmax_speed = 1.0\n", r"bad\.toml:skating: unknown table.*foot_skating"),
        ("[torque]\nenabled = 1\n", r"torque\.enabled: expected true or false"),
        ("[torque]\neffort_scale = 'big'\n", r"torque\.effort_scale: expected a finite number"),
        ("[torque\n", r"bad\.toml: not valid TOML"),
    ],
)
def test_config_errors_name_file_and_key(tmp_path: Path, text: str, match: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(InputError, match=match):
        load_validation_config(bad)


def test_validate_path_reads_a_folder(tmp_path: Path, clean: RobotClip) -> None:
    save_clip(clean, tmp_path / "lib" / "a.npz")
    save_clip(clean, tmp_path / "lib" / "sub" / "b.npz")
    reports = validate_path(tmp_path / "lib")
    assert [r.name for r in reports] == ["a.npz", "sub/b.npz"] and all(r.passed for r in reports)
    with pytest.raises(InputError, match="no such file"):
        validate_path(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"no \.npz clips"):
        validate_path(tmp_path / "empty")


def test_a_relative_path_names_clips_from_its_folder(
    tmp_path: Path, clean: RobotClip, monkeypatch: pytest.MonkeyPatch
) -> None:
    from robostriker.cli.clip_commands import clips_at

    save_clip(clean, tmp_path / "out" / "a.npz")
    save_clip(clean, tmp_path / "out" / "sub" / "b.npz")
    monkeypatch.chdir(tmp_path)
    assert [name for name, _ in clips_at(Path("out/a.npz"), version=None)] == ["a"]
    assert [name for name, _ in clips_at(Path("out"), version=None)] == ["a", "sub/b"]


# -- Inverse dynamics --------------------------------------------------------------------------------


def test_pinocchio_rnea_matches_mujoco_inverse_dynamics() -> None:
    """The clip -> pinocchio conversion (xyzw quaternion, body twist, its derivative) against MuJoCo."""
    fps, n = 1000.0, 41
    t = np.arange(n) / fps
    rng = np.random.default_rng(3)
    qpos = np.tile(g1_model.default_qpos(), (n, 1))
    qpos[:, :3] += np.outer(np.sin(3 * t), [0.3, -0.2, 0.1])
    axis_angle = np.outer(t, [0.8, -1.1, 2.0]) + 0.3
    qpos[:, 3:7] = Rotation.from_rotvec(axis_angle).as_quat(scalar_first=True)
    qpos[:, 7:] += 0.3 * np.sin(np.outer(t, rng.uniform(2, 6, 29)) + rng.uniform(0, 6, 29))
    q, v, a = torque.pinocchio_state(qpos, fps=fps)
    dyn = torque.dynamics_model()
    k = n // 2
    tau_pin = pin.rnea(dyn.model, dyn.model.createData(), q[k], v[k], a[k])

    model = g1_model.load_model(scene=False)
    d = mujoco.MjData(model)
    qvel = np.zeros((n, model.nv))
    for i in range(1, n - 1):
        mujoco.mj_differentiatePos(model, qvel[i], 2.0 / fps, qpos[i - 1], qpos[i + 1])
    d.qpos[:] = qpos[k]
    d.qvel[:] = qvel[k]
    mujoco.mj_forward(model, d)
    d.qacc[:] = (qvel[k + 1] - qvel[k - 1]) * fps / 2
    res = np.zeros(model.nv)
    mujoco.mj_rne(model, d, 1, res)
    res += model.dof_armature * d.qacc
    # Joint rows, mapped by name; the free joint's first three rows are world-frame in MuJoCo.
    np.testing.assert_allclose(tau_pin[dyn.v_index], res[6:], atol=1e-4 * np.abs(res[6:]).max())
    R = Rotation.from_quat(qpos[k, 3:7], scalar_first=True).as_matrix()
    np.testing.assert_allclose(R @ tau_pin[:3], res[:3], atol=1e-4 * np.abs(res[:3]).max())


def test_standing_still_the_feet_carry_the_weight() -> None:
    qpos = np.tile(g1_model.default_qpos(), (5, 1))
    result = torque.joint_torques(qpos, fps=FPS, contacts=np.ones((5, 2), dtype=bool))
    weight = g1_constants.TOTAL_MASS * 9.81
    np.testing.assert_allclose(result.contact_wrench_w[:, :, 2].sum(axis=1), weight, rtol=1e-6)
    assert np.all(result.contact_wrench_w[:, :, 2] > 0.3 * weight)  # both feet share it
    assert result.unsupported_force().max() < 1e-3 * weight
    # Without stance feet nothing pays: the whole weight is unsupported.
    floating = torque.joint_torques(qpos, fps=FPS, contacts=np.zeros((5, 2), dtype=bool))
    np.testing.assert_allclose(floating.unsupported_force(), weight, rtol=1e-6)
