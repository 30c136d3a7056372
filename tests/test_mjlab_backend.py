"""The mjlab backend of ``train tracker``: the command it builds, the run folder it prepares, the error
without an mjlab environment, a launch and a resume through a stand-in for mjlab's Python, and the ONNX
export of an rsl-rl 5.4.2 checkpoint, the evaluation of an mjlab run in our environment. No test needs
mjlab itself."""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from robostriker.cli.main import main as cli_main
from robostriker.cli.train_commands import TrainTracker
from robostriker.mocap.errors import InputError
from robostriker.retarget.clip import RobotClip, save_clip
from robostriker.retarget.formats.mjlab_motion import read_mjlab
from robostriker.retarget.library.store import init_library, open_library
from robostriker.retarget.robot import g1_constants as c
from robostriker.retarget.robot import g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos
from robostriker.skills.tracker import mjlab_command as mc
from robostriker.skills.tracker import mjlab_launch as ml
from robostriker.skills.tracker import mjlab_policy as mp
from robostriker.skills.tracker.export_policy import export_onnx, read_metadata

VERSION = "v0.1.0"


@pytest.fixture(scope="module")
def base_clip() -> RobotClip:
    """Half a second of the G1 stepping forward at 30 Hz (the export resamples it to 50 Hz)."""
    T = 16
    qpos = np.tile(g1_model.default_qpos(), (T, 1))
    qpos[:, 0] = np.linspace(0.0, 0.1, T)
    qpos[:, 7 + 3] += 0.2 * np.sin(np.linspace(0.0, np.pi, T))
    return clip_from_qpos(
        g1_model.load_model(scene=True),
        qpos,
        fps=30.0,
        contacts=np.ones((T, 2), dtype=bool),
        provenance={"source": {"path": "synthetic.bvh", "sha256": "ab" * 32}, "mirror_of": None},
    )


@pytest.fixture
def library(tmp_path: Path, base_clip: RobotClip) -> Path:
    """A library with two clips, ``jab`` (tag strike) and ``slip`` (tag defense), released as v0.1.0."""
    src = tmp_path / "src"
    src.mkdir()
    lib = init_library(tmp_path / "lib")
    for name, tag, shift in (("jab", "strike", 0.0), ("slip", "defense", 0.2)):
        clip = dataclasses.replace(
            base_clip,
            root_pos=base_clip.root_pos + np.array([shift, 0.0, 0.0]),
            body_pos_w=base_clip.body_pos_w + np.array([shift, 0.0, 0.0]),
        )
        save_clip(clip, src / f"{name}.npz")
        lib.add([src / f"{name}.npz"], tags=[tag], validate=False)
    lib.release(VERSION, "two clips")
    return lib.root


def launch(tmp_path: Path, **changes: object) -> mc.MjlabLaunch:
    fields: dict[str, Any] = {
        "python": "/opt/mj/bin/python",
        "task": mc.TASK,
        "motion_file": tmp_path / "run" / "motions" / "jab.npz",
        "log_root": tmp_path / "run" / "logs",
        "run_name": "jab",
        "envs": 4096,
        "iterations": 3000,
        "seed": 7,
        "save_every": 250,
    }
    return mc.MjlabLaunch(**{**fields, **changes})


def flags(command: list[str]) -> dict[str, str]:
    """``--flag value`` pairs of an mjlab command after its task id (later ones win, as in tyro)."""
    rest = command[4:]
    return {rest[i]: rest[i + 1] for i in range(0, len(rest) - 1, 2) if rest[i].startswith("--")}


def test_the_command_names_the_task_the_motion_and_the_run_folder(tmp_path: Path) -> None:
    command = mc.mjlab_command(launch(tmp_path))
    assert command[:4] == [
        "/opt/mj/bin/python",
        "-m",
        "mjlab.scripts.train",
        "Mjlab-Tracking-Flat-Unitree-G1",
    ]
    assert flags(command) == {
        "--env.commands.motion.motion-file": str(tmp_path / "run" / "motions" / "jab.npz"),
        "--env.scene.num-envs": "4096",
        "--agent.max-iterations": "3000",
        "--agent.seed": "7",
        "--agent.save-interval": "250",
        "--agent.logger": "tensorboard",
        "--agent.experiment-name": "g1_tracking",
        "--agent.run-name": "jab",
        "--log-root": str(tmp_path / "run" / "logs"),
    }
    assert len(command) == 4 + 2 * 9  # no GPU, resume or extra flag unless asked for

    ckpt = tmp_path / "run" / "logs" / "g1_tracking" / "2026-01-02_03-04-05_jab.v2" / "model_1499.pt"
    options = mc.MjlabOptions(
        task=mc.TASK_NO_STATE_ESTIMATION, gpus="0, 2", extra_args=("--agent.logger", "wandb")
    )
    command = mc.mjlab_command(launch(tmp_path, task=options.task, resume_from=ckpt, options=options))
    got = flags(command)
    assert command[3] == "Mjlab-Tracking-Flat-Unitree-G1-No-State-Estimation"
    assert got["--gpu-ids"] == "[0, 2]" and got["--agent.resume"] == "True"
    # Escaped and anchored, so that mjlab's regex search finds this folder and file and no other.
    assert got["--agent.load-run"] == r"^2026\-01\-02_03\-04\-05_jab\.v2$"
    assert got["--agent.load-checkpoint"] == r"^model_1499\.pt$"
    assert re.match(got["--agent.load-run"], ckpt.parent.name)
    assert not re.match(got["--agent.load-run"], ckpt.parent.name + "x")
    assert command[-2:] == ["--agent.logger", "wandb"] and got["--agent.logger"] == "wandb"

    assert mc.gpu_flag("all") == "all" and mc.gpu_flag("CPU") == "None" and mc.gpu_flag("3") == "[3]"
    with pytest.raises(InputError, match="ROBOSTRIKER_MJLAB_GPUS: expected 'all', 'cpu' or GPU indices"):
        mc.gpu_flag("0;1")


def test_options_come_from_the_environment_over_a_base() -> None:
    assert mc.options_from_env({}) == mc.MjlabOptions()
    env = {
        mc.TASK_ENV: mc.TASK_NO_STATE_ESTIMATION,
        mc.GPUS_ENV: "all",
        mc.ARGS_ENV: "--video True --x 'a b'",
    }
    assert mc.options_from_env(env) == mc.MjlabOptions(
        task=mc.TASK_NO_STATE_ESTIMATION, gpus="all", extra_args=("--video", "True", "--x", "a b")
    )
    base = mc.MjlabOptions(task=mc.TASK_NO_STATE_ESTIMATION, gpus="0,1", extra_args=("--video", "True"))
    assert mc.options_from_env({mc.GPUS_ENV: "all"}, base=base) == dataclasses.replace(base, gpus="all")
    with pytest.raises(InputError, match=r"ROBOSTRIKER_MJLAB_TASK: expected one of .*got 'Mjlab-Velocity'"):
        mc.options_from_env({mc.TASK_ENV: "Mjlab-Velocity"})
    with pytest.raises(InputError, match="ROBOSTRIKER_MJLAB_ARGS: expected shell-quoted"):
        mc.options_from_env({mc.ARGS_ENV: "--x 'open"})


def test_without_an_mjlab_environment_the_error_is_one_line_that_says_make_mjlab_env(
    tmp_path: Path, library: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(RuntimeError) as info:
        mc.find_mjlab_python(env={}, roots=[tmp_path])
    message = str(info.value)
    assert "\n" not in message and "make mjlab-env" in message
    assert str(tmp_path / ".venv-mjlab" / "bin" / "python") in message
    with pytest.raises(
        RuntimeError, match=r"ROBOSTRIKER_MJLAB_PYTHON=/nowhere/python is not an .*make mjlab-env"
    ):
        mc.find_mjlab_python(env={mc.PYTHON_ENV: "/nowhere/python"})
    # This test's own interpreter is a Python without mjlab.
    with pytest.raises(RuntimeError, match="has no mjlab installed; run `make mjlab-env`"):
        mc.mjlab_version(sys.executable)

    fake = tmp_path / "venv" / ".venv-mjlab" / "bin" / "python"
    fake.parent.mkdir(parents=True)
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    assert mc.find_mjlab_python(env={}, roots=[tmp_path, tmp_path / "venv"]) == fake

    # Through the command line: exit status 2, one `error:` line, and nothing written.
    monkeypatch.setenv(mc.PYTHON_ENV, str(tmp_path / "missing" / "python"))
    run = tmp_path / "run"
    argv = ["train", "tracker", str(library), "--version", VERSION, "--clips", "jab", "-o", str(run)]
    assert cli_main([*argv, "--backend", "mjlab"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and err[0].startswith("error: ROBOSTRIKER_MJLAB_PYTHON=") and "make mjlab-env" in err[0]
    )
    assert not run.exists()


def test_prepare_exports_the_release_clip_at_50_hz_and_records_the_release(
    tmp_path: Path, library: Path
) -> None:
    run = tmp_path / "run"
    common: dict[str, Any] = {
        "envs": 1024,
        "iterations": 2000,
        "seed": 3,
        "save_every": 100,
        "python": "/opt/mj/bin/python",
    }
    config, plan = ml.prepare_run(run, library=library, version=VERSION, tags=("strike",), **common)

    motion = read_mjlab(run / "motions" / "jab.npz")
    assert motion.fps == 50.0 and motion.body_pos_w.shape[1:] == (30, 3) and motion.joint_pos.shape[1] == 29
    # 15 intervals of 1/30 s is 0.5 s: 25 intervals at 50 Hz.
    assert motion.num_frames == 26
    assert plan.motion_file == run / "motions" / "jab.npz" and plan.log_root == run / "logs"
    assert (plan.run_name, plan.envs, plan.iterations, plan.seed, plan.save_every) == (
        "jab",
        1024,
        2000,
        3,
        100,
    )

    saved = json.loads((run / "config.json").read_text())
    assert saved == config and saved["backend"] == "mjlab"
    release = open_library(library).release_info(VERSION)
    (jab,) = (e for e in release.entries if e.name == "jab")
    assert saved["release"] == {
        "library": str(library.resolve()),
        "version": VERSION,
        "manifest_sha256": release.manifest_sha256,
        "clips": [{"name": "jab", "id": jab.id, "frames": 26}],
    }
    assert saved["mjlab"]["task"] == "Mjlab-Tracking-Flat-Unitree-G1"
    assert saved["mjlab"]["motion_file"] == "motions/jab.npz"
    assert saved["mjlab_command"].split()[3] == "Mjlab-Tracking-Flat-Unitree-G1"
    assert sum(size for _, size in saved["observations"]["actor"]) == 160

    with pytest.raises(InputError, match="a run already exists here"):
        ml.prepare_run(run, library=library, version=VERSION, clips=("jab",), **common)
    other = tmp_path / "other"
    with pytest.raises(
        InputError, match=r"trains on one motion.*2 clips \(jab, slip\); pick one with --clips"
    ):
        ml.prepare_run(other, library=library, version=VERSION, **common)
    with pytest.raises(InputError, match=r"no release v9\.9\.9 \(releases: v0\.1\.0\)"):
        ml.prepare_run(other, library=library, version="v9.9.9", **common)
    with pytest.raises(InputError, match="no clip 'hook'"):
        ml.prepare_run(other, library=library, version=VERSION, clips=("hook",), **common)
    with pytest.raises(InputError, match=r"no clip of release v0\.1\.0 matches"):
        ml.prepare_run(other, library=library, version=VERSION, tags=("kick",), **common)
    with pytest.raises(InputError, match="library"):
        ml.prepare_run(other, library=tmp_path / "nolib", version=VERSION, **common)
    assert not other.exists()


FAKE_MJLAB = """\
#!{python}
# Stands in for mjlab's Python: answers the version probe, and for a training command records its
# arguments and writes the checkpoint names rsl-rl would (model_<first>.pt ... model_<last>.pt).
import json, os, sys
args = sys.argv[1:]
if args[0] == "-c":
    print("1.6.0")
    sys.exit(0)
opt = dict(zip(args[3::2], args[4::2]))
exp = os.path.join(opt["--log-root"], opt["--agent.experiment-name"])
os.makedirs(exp, exist_ok=True)
launch = len(os.listdir(exp)) + 1
folder = os.path.join(exp, f"2026-01-0{{launch}}_00-00-00_{{opt['--agent.run-name']}}")
os.makedirs(folder)
# The checkpoint to resume from comes as the anchored, escaped regex ^model_<k>\\.pt$.
resumed = opt.get("--agent.load-checkpoint", "^model_0\\\\.pt$")
first = int(resumed.removeprefix("^model_").split("\\\\")[0])
last = first + int(opt["--agent.max-iterations"]) - 1
open(os.path.join(folder, f"model_{{last}}.pt"), "w").close()
json.dump({{"cwd": os.getcwd(), "args": args}}, open(os.path.join(folder, "argv.json"), "w"))
print(f"fake mjlab: iterations {{first}}..{{last}}")
"""


def install_fake_mjlab(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Write the fake mjlab interpreter and point the launcher at it."""
    fake = tmp_path / "mjlab-python"
    fake.write_text(FAKE_MJLAB.format(python=sys.executable))
    fake.chmod(0o755)
    monkeypatch.setenv(mc.PYTHON_ENV, str(fake))
    return fake


def test_a_run_launches_mjlab_and_resumes_from_its_newest_checkpoint(
    tmp_path: Path, library: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    install_fake_mjlab(tmp_path, monkeypatch)
    monkeypatch.setenv(mc.GPUS_ENV, "0,1")
    run = tmp_path / "run"
    cmd = TrainTracker(
        library=library,
        version=VERSION,
        clips=("jab",),
        out=run,
        envs=64,
        iterations=10,
        save_every=5,
        backend="mjlab",
    )
    assert ml.launch_from_cli(cmd) == 0
    first = run / "logs" / "g1_tracking" / "2026-01-01_00-00-00_jab"
    assert capsys.readouterr().out == f"{first / 'model_9.pt'}\n"
    seen = json.loads((first / "argv.json").read_text())
    got = flags(["python", *seen["args"]])
    assert seen["cwd"] == str(run.resolve()) and seen["args"][:3] == ["-m", "mjlab.scripts.train", mc.TASK]
    assert got["--env.commands.motion.motion-file"] == str(run.resolve() / "motions" / "jab.npz")
    assert (got["--env.scene.num-envs"], got["--agent.max-iterations"], got["--gpu-ids"]) == (
        "64",
        "10",
        "[0, 1]",
    )
    assert "--agent.resume" not in got
    assert "fake mjlab: iterations 0..9" in (run / "mjlab.log").read_text()
    assert [p.name for _, p in ml.checkpoints(run)] == ["model_9.pt"]

    with pytest.raises(InputError, match="a run already exists here"):
        ml.launch_from_cli(cmd)
    with pytest.raises(InputError, match="pick one with --clips"):
        ml.launch_from_cli(dataclasses.replace(cmd, clips=(), out=tmp_path / "both"))
    with pytest.raises(InputError, match="--init-noise-std: not supported by --backend mjlab"):
        ml.launch_from_cli(dataclasses.replace(cmd, init_noise_std=0.3, out=tmp_path / "noise"))
    with pytest.raises(InputError, match="--mini-batches: not supported by --backend mjlab"):
        ml.launch_from_cli(dataclasses.replace(cmd, mini_batches=1, out=tmp_path / "batches"))
    with pytest.raises(InputError, match="--reward-sigma: not supported by --backend mjlab"):
        ml.launch_from_cli(dataclasses.replace(cmd, reward_sigma=("root_pos=0.1",), out=tmp_path / "sigma"))
    with pytest.raises(InputError, match="--hidden-dims: not supported by --backend mjlab"):
        ml.launch_from_cli(dataclasses.replace(cmd, hidden_dims=(64,), out=tmp_path / "dims"))

    # Resuming to 25 iterations in all runs the 15 missing ones from the newest checkpoint.
    resume = TrainTracker(resume=run, iterations=25, backend="mjlab")
    assert ml.launch_from_cli(resume) == 0
    second = run / "logs" / "g1_tracking" / "2026-01-02_00-00-00_jab"
    assert capsys.readouterr().out == f"{second / 'model_23.pt'}\n"
    got = flags(["python", *json.loads((second / "argv.json").read_text())["args"]])
    assert got["--agent.resume"] == "True" and got["--agent.max-iterations"] == "15"
    assert got["--agent.load-run"] == r"^2026\-01\-01_00\-00\-00_jab$"
    assert got["--agent.load-checkpoint"] == r"^model_9\.pt$"
    assert got["--env.scene.num-envs"] == "64" and got["--gpu-ids"] == "[0, 1]"
    config = json.loads((run / "config.json").read_text())
    assert config["train"]["iterations"] == 25 and len(config["resumes"]) == 1
    assert config["resumes"][0]["checkpoint"] == "logs/g1_tracking/2026-01-01_00-00-00_jab/model_9.pt"

    # model_23.pt of the second launch: 10 iterations, then 15 more numbered 9 to 23.
    assert ml.iterations_done(run) == 25
    with pytest.raises(InputError, match=r"already complete \(25 of 25 iterations\); raise --iterations"):
        ml.launch_from_cli(TrainTracker(resume=run, backend="mjlab"))
    with pytest.raises(InputError, match=r"already complete \(25 of 20 iterations\); raise --iterations"):
        ml.launch_from_cli(TrainTracker(resume=run, iterations=20, backend="mjlab"))
    cpu_run = tmp_path / "cpu"
    cpu_run.mkdir()
    (cpu_run / "config.json").write_text('{"train": {}}')
    with pytest.raises(InputError, match="expected an mjlab run"):
        ml.launch_from_cli(TrainTracker(resume=cpu_run, backend="mjlab"))


# -- ONNX export ---------------------------------------------------------------------------------------


def actor_state(obs_dim: int, *, seed: int) -> dict[str, torch.Tensor]:
    """An rsl-rl 5.4.2 actor state dict of mjlab's G1 tracking task (512-256-128 MLP), random weights."""
    g = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {
        "obs_normalizer._mean": torch.randn(1, obs_dim, generator=g),
        "obs_normalizer._var": torch.rand(1, obs_dim, generator=g) + 0.1,
        "obs_normalizer.count": torch.tensor(123456, dtype=torch.long),
        "distribution.std_param": torch.full((29,), 0.4),
    }
    state["obs_normalizer._std"] = state["obs_normalizer._var"].sqrt()
    sizes = [obs_dim, 512, 256, 128, 29]
    for n, (i, o) in enumerate(itertools.pairwise(sizes)):
        state[f"mlp.{2 * n}.weight"] = torch.randn(o, i, generator=g) / i**0.5
        state[f"mlp.{2 * n}.bias"] = 0.1 * torch.randn(o, generator=g)
    return state


def reference_actions(
    state: dict[str, torch.Tensor], obs: np.ndarray, activation: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """The mean action, computed from the state dict with numpy alone (rsl-rl's normaliser eps is 0.01)."""
    x = (obs - state["obs_normalizer._mean"].numpy()) / (state["obs_normalizer._std"].numpy() + 0.01)
    for n in range(4):
        x = x @ state[f"mlp.{2 * n}.weight"].numpy().T + state[f"mlp.{2 * n}.bias"].numpy()
        if n < 3:
            x = activation(x)
    return x


def elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0)))


def make_run(tmp_path: Path, task: str, checkpoints: dict[str, dict[str, torch.Tensor]]) -> Path:
    """An mjlab run folder with these checkpoints (file name: actor state) in one launch folder."""
    run = tmp_path / "run"
    folder = run / "logs" / "g1_tracking" / "2026-01-01_00-00-00_jab"
    folder.mkdir(parents=True)
    for name, state in checkpoints.items():
        critic = {"mlp.0.weight": torch.zeros(4, 286)}
        payload = {
            "actor_state_dict": state,
            "critic_state_dict": critic,
            "optimizer_state_dict": {"state": {}, "param_groups": [{"lr": 1e-3, "params": [0, 1]}]},
            "iter": int(name.split("_")[1].split(".")[0]),
            "infos": {"env_state": {"common_step_counter": 1000}},
        }
        torch.save(payload, folder / name)
    release = {
        "library": "/lib",
        "version": VERSION,
        "manifest_sha256": "cd" * 32,
        "clips": [{"name": "jab"}],
    }
    config = {"backend": "mjlab", "mjlab": {"task": task, "version": "1.6.0"}, "release": release}
    (run / "config.json").write_text(json.dumps(config))
    return run


def test_the_onnx_export_of_an_rsl_rl_checkpoint_matches_the_actor(tmp_path: Path) -> None:
    import onnxruntime as ort

    newest, older = actor_state(160, seed=1), actor_state(160, seed=2)
    run = make_run(tmp_path, mc.TASK, {"model_500.pt": older, "model_1499.pt": newest})
    out = export_onnx(run, tmp_path / "policy.onnx")  # the CPU exporter hands mjlab runs over

    obs = np.random.default_rng(0).normal(size=(5, 160)).astype(np.float32)
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs"]
    (actions,) = session.run(["actions"], {"obs": obs})
    assert actions.shape == (5, 29)
    np.testing.assert_allclose(actions, reference_actions(newest, obs, elu), rtol=1e-4, atol=1e-4)
    module, dim = mp.build_actor(newest)
    with torch.no_grad():
        np.testing.assert_allclose(actions, module(torch.from_numpy(obs)).numpy(), rtol=1e-5, atol=1e-5)
    assert dim == 160

    meta = read_metadata(out)
    assert meta["backend"] == "mjlab" and meta["robostriker_format"] == "tracker-policy-1"
    assert meta["checkpoint"] == "model_1499.pt" and meta["mjlab_task"] == mc.TASK
    assert meta["joint_names"] == list(c.JOINT_NAMES) and meta["control_dt"] == pytest.approx(0.02)
    assert meta["default_joint_pos"][c.JOINT_NAMES.index("left_knee_joint")] == pytest.approx(0.669)
    assert meta["stiffness"] == pytest.approx([c.STIFFNESS[j] for j in c.JOINT_NAMES])
    assert len(meta["action_scale"]) == len(meta["damping"]) == 29
    assert [t for t, _ in meta["observation_layout"]][:4] == [
        "command",
        "motion_anchor_pos_b",
        "motion_anchor_ori_b",
        "base_lin_vel",
    ]
    assert sum(n for _, n in meta["observation_layout"]) == 160
    assert meta["library_release"]["manifest_sha256"] == "cd" * 32

    # An older checkpoint on request, and the activation mjlab recorded in params/agent.yaml.
    params = run / "logs" / "g1_tracking" / "2026-01-01_00-00-00_jab" / "params"
    params.mkdir()
    (params / "agent.yaml").write_text(
        textwrap.dedent("""\
            actor:
              activation: tanh
              hidden_dims: !!python/tuple
              - 512
              - 256
              - 128
            """)
    )
    out = mp.export_mjlab_onnx(run, tmp_path / "old.onnx", checkpoint=params.parent / "model_500.pt")
    (actions,) = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"obs": obs})
    np.testing.assert_allclose(actions, reference_actions(older, obs, np.tanh), rtol=1e-4, atol=1e-4)
    assert read_metadata(out)["checkpoint"] == "model_500.pt"


def test_the_actor_keys_are_rsl_rls_own(tmp_path: Path) -> None:
    """rsl-rl's MLPModel (installed here, 5.5) loads the synthetic state dict strictly and computes the
    same mean action, so the key names and the normaliser are rsl-rl's; then the refusals."""
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    state = actor_state(154, seed=3)
    obs = TensorDict({"actor": torch.zeros(1, 154), "critic": torch.zeros(1, 286)}, batch_size=[1])
    dist = {"class_name": "GaussianDistribution", "init_std": 1.0, "std_type": "scalar"}
    model = MLPModel(
        obs,
        {"actor": ["actor"], "critic": ["critic"]},
        "actor",
        29,
        hidden_dims=(512, 256, 128),
        activation="elu",
        obs_normalization=True,
        distribution_cfg=dist,
    )
    model.load_state_dict(state, strict=True)
    x = torch.randn(3, 154)
    module, _ = mp.build_actor(state)
    with torch.no_grad():
        expected = model(TensorDict({"actor": x}, batch_size=[3]))
        torch.testing.assert_close(module(x), expected, rtol=1e-5, atol=1e-5)

    run = make_run(tmp_path, mc.TASK_NO_STATE_ESTIMATION, {"model_10.pt": state})
    assert read_metadata(mp.export_mjlab_onnx(run, tmp_path / "p.onnx"))["observation_layout"][1] == [
        "motion_anchor_ori_b",
        6,
    ]
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "mjlab": {"task": mc.TASK}}))
    with pytest.raises(
        InputError, match="the actor takes 154 inputs, but task Mjlab-Tracking-Flat-Unitree-G1 observes 160"
    ):
        mp.export_mjlab_onnx(run, tmp_path / "q.onnx")
    with pytest.raises(InputError, match=r"expected an rsl-rl MLP actor.*rnn\.weight_ih_l0"):
        mp.build_actor({**state, "rnn.weight_ih_l0": torch.zeros(1)})
    with pytest.raises(InputError, match="expected 29 actions from the last layer, got 58"):
        mp.build_actor({**state, "mlp.6.weight": torch.zeros(58, 128), "mlp.6.bias": torch.zeros(58)})
    empty = tmp_path / "empty"
    (empty / "logs").mkdir(parents=True)
    (empty / "config.json").write_text(json.dumps(config))
    with pytest.raises(InputError, match="the run has no checkpoint yet"):
        mp.export_mjlab_onnx(empty, tmp_path / "r.onnx")


# -- Evaluation ----------------------------------------------------------------------------------------


def test_eval_tracker_runs_an_mjlab_policy_in_our_environment(
    tmp_path: Path, library: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """An mjlab run folder (random weights) evaluated like a CPU run: the release clip from its config,
    the newest checkpoint, and the actor fed mjlab's 160 observation values."""
    from robostriker.skills.tracker import mjlab_obs
    from robostriker.skills.tracker.evaluate import evaluate

    run = make_run(
        tmp_path, mc.TASK, {"model_4.pt": actor_state(160, seed=4), "model_9.pt": actor_state(160, seed=5)}
    )
    config = json.loads((run / "config.json").read_text())
    config["release"] = {"library": str(library), "version": VERSION, "clips": [{"name": "jab"}]}
    (run / "config.json").write_text(json.dumps(config))
    shapes: list[tuple[int, ...]] = []
    real = mjlab_obs.mjlab_observation

    def spy(env: Any, variant: str) -> np.ndarray:
        obs = real(env, variant)
        shapes.append(obs.shape)
        return obs

    monkeypatch.setattr(mjlab_obs, "mjlab_observation", spy)
    result = evaluate(run, episodes=3)
    assert Path(result.checkpoint).name == "model_9.pt"
    assert [c.name for c in result.clips] == ["jab"] and result.overall.episodes == 3
    figures = result.overall
    assert 0.0 <= figures.success_rate <= 1.0
    assert 0.0 < figures.body_pos_error_w < 5.0 and 0.0 < figures.joint_error < 5.0
    # The clip is 0.5 s long: no episode lasts longer than its 25 control steps.
    assert 0.0 < figures.mean_episode_s <= 0.5 + 1e-9
    # Three random-start episodes, then the one full-clip episode (deterministic without randomisation).
    assert shapes and set(shapes) == {(3, 160), (1, 160)}
    assert figures.full_clip_episodes == 1 and 0.0 < figures.full_clip_progress <= 1.0

    # Through the command line, with an older checkpoint.
    older = run / "logs" / "g1_tracking" / "2026-01-01_00-00-00_jab" / "model_4.pt"
    argv = ["eval", "tracker", str(run), "--episodes", "2", "--checkpoint", str(older), "--json"]
    assert cli_main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["checkpoint"] == str(older) and printed["clips"][0]["name"] == "jab"
    assert printed["overall"]["episodes"] == 2


def test_no_state_estimation_trains_mjlabs_task_without_it_and_the_reward_forms_are_refused(
    tmp_path: Path, library: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    install_fake_mjlab(tmp_path, monkeypatch)
    monkeypatch.delenv(mc.TASK_ENV, raising=False)
    run = tmp_path / "run"
    common = {"library": library, "version": VERSION, "clips": ("jab",), "iterations": 10, "backend": "mjlab"}
    cmd = TrainTracker(out=run, state_estimation=False, **common)  # type: ignore[arg-type]
    assert ml.launch_from_cli(cmd) == 0
    capsys.readouterr()
    assert json.loads((run / "config.json").read_text())["mjlab"]["task"] == mc.TASK_NO_STATE_ESTIMATION
    # A task named through the environment must agree with the flag.
    monkeypatch.setenv(mc.TASK_ENV, mc.TASK)
    with pytest.raises(InputError, match=r"--no-state-estimation: expected ROBOSTRIKER_MJLAB_TASK unset"):
        ml.launch_from_cli(TrainTracker(out=tmp_path / "r2", state_estimation=False, **common))  # type: ignore[arg-type]
    for flag, value in (("reward_form", "root"), ("termination_form", "root")):
        with pytest.raises(InputError, match=f"--{flag.replace('_', '-')}: not supported by --backend mjlab"):
            ml.launch_from_cli(TrainTracker(out=tmp_path / "r3", **common, **{flag: value}))  # type: ignore[arg-type]
    assert not (tmp_path / "r2").exists() and not (tmp_path / "r3").exists()
