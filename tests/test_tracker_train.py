"""Training the tracker end to end: learning signal, exact resumption after kill -9, evaluation, ONNX."""

from __future__ import annotations

import csv
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from robostriker.cli.main import main
from robostriker.retarget.clip import save_clip
from robostriker.retarget.library.store import init_library
from robostriker.skills.ppo_config import PPOConfig
from robostriker.skills.runlog import checkpoints, read_metrics
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.train import TrainConfig, read_config, train

sys.path.insert(0, str(Path(__file__).parent))
from killrun import kill_after_checkpoint
from test_tracker_env import punch_clip

SMALL_PPO = PPOConfig(hidden_dims=(64, 64), num_steps_per_env=16, num_mini_batches=2, num_learning_epochs=3)


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A release with one 1 s clip: a standing G1 raising its arm."""
    src = tmp_path_factory.mktemp("src")
    save_clip(punch_clip(1.0), src / "raise.npz")
    root = tmp_path_factory.mktemp("lib") / "lib"
    lib = init_library(root)
    lib.add([src / "raise.npz"], tags=["strike"], validate=False)
    lib.release("v1.0.0", "one short clip")
    return root


def small_config(library: Path, *, iterations: int, envs: int = 16, **kw: object) -> TrainConfig:
    return TrainConfig(
        library=str(library),
        version="v1.0.0",
        iterations=iterations,
        torch_threads=1,
        env=TrackingEnvConfig(
            num_envs=envs, threads=1, randomization=DomainRandomizationConfig(enabled=False)
        ),
        ppo=SMALL_PPO,
        **kw,  # type: ignore[arg-type]
    )


def test_mean_tracking_reward_rises_beyond_the_early_spread(library: Path, tmp_path: Path) -> None:
    """Training improves the policy's tracking reward by more than its early checkpoints differ.

    Each checkpoint is judged by the deterministic policy from the same 32 start times, so the comparison
    carries no exploration noise: the mean over episodes of the summed tracking reward, which grows both
    with better tracking and with episodes that no longer end early.
    """
    from robostriker.skills.tracker.evaluate import run_episodes
    from robostriker.skills.tracker.sampling import AdaptiveSamplingConfig
    from robostriker.skills.tracker.train import build_policy, load_reference

    cfg = small_config(library, iterations=45, save_every=5, keep_every=5)
    cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, init_noise_std=0.5))
    train(cfg, tmp_path / "run")
    env = TrackingEnv(
        load_reference(cfg),
        dataclasses.replace(cfg.env, num_envs=32, sampling=AdaptiveSamplingConfig(enabled=False)),
    )
    starts = (np.zeros(32, np.int64), np.arange(32, dtype=np.int64))
    score = {}
    try:
        for it, path in checkpoints(tmp_path / "run"):
            if it in (5, 10, 15, 40, 45):
                actor, _ = build_policy(cfg, path)
                score[it] = run_episodes(env, actor, starts=starts)[0]["tracking_return"]
    finally:
        env.close()
    early = np.array([score[5], score[10], score[15]])
    late = np.array([score[40], score[45]])
    margin = 3.0 * early.std() + 5.0
    assert late.min() > early.mean() + margin, score


def test_new_run_refuses_to_overwrite_and_resume_needs_a_checkpoint(library: Path, tmp_path: Path) -> None:
    from robostriker.mocap.errors import InputError

    run = tmp_path / "run"
    train(small_config(library, iterations=1, envs=4), run)
    with pytest.raises(InputError, match="--resume"):
        train(small_config(library, iterations=1, envs=4), run)
    for path in (run / "checkpoints").iterdir():
        path.unlink()
    with pytest.raises(InputError, match="no checkpoint"):
        train(None, run, resume=True)
    with pytest.raises(InputError, match="not a tracker run"):
        train(None, tmp_path, resume=True)


def test_a_run_with_older_metric_columns_resumes_in_its_own_columns(library: Path, tmp_path: Path) -> None:
    """A run whose metrics.csv predates a column keeps its header on resume, and every row fits it."""

    run = tmp_path / "run"
    train(small_config(library, iterations=2, envs=4, save_every=2), run)
    rows = read_metrics(run)
    assert all(float(r["iteration_s"]) > 0.0 for r in rows)
    old_columns = [c for c in rows[0] if c != "iteration_s"]
    with open(run / "metrics.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, old_columns, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    train(None, run, resume=True, iterations=3)
    with open(run / "metrics.csv", newline="") as f:
        table = list(csv.reader(f))
    assert table[0] == old_columns
    assert [len(r) for r in table] == [len(old_columns)] * 4
    assert [r[0] for r in table[1:]] == ["1", "2", "3"]


def test_cli_refuses_unknown_release_or_clip_in_one_line(library: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["train", "tracker", str(library), "--version", "v9.9.9", "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "v9.9.9" in err and len(err.splitlines()) == 1
    assert (
        main(
            [
                "train",
                "tracker",
                str(library),
                "--version",
                "v1.0.0",
                "--clips",
                "nope",
                "-o",
                str(tmp_path / "r"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip()
    assert "nope" in err and "raise" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_cli_ppo_and_reward_options_reach_the_saved_config_and_its_resume(
    library: Path, tmp_path: Path, capsys
) -> None:  # type: ignore[no-untyped-def]
    run = tmp_path / "r"
    base = ["train", "tracker", str(library), "--version", "v1.0.0", "--envs", "4", "--threads", "1"]
    assert main([*base, "-o", str(run), "--reward-sigma", "root_pos:0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "TERM=SIGMA" in err and len(err.splitlines()) == 1
    assert main([*base, "-o", str(run), "--reward-sigma", "root_pz=0.1"]) == 2
    assert "root_pos, root_ori" in capsys.readouterr().err
    assert not run.exists()
    assert main([*base, "-o", str(run), "--mini-batches", "0"]) == 2
    assert "num_mini_batches" in capsys.readouterr().err
    assert main([*base, "-o", str(run), "--hidden-dims", "64", "0"]) == 2
    assert "hidden_dims" in capsys.readouterr().err
    assert not run.exists()
    tuned = ["--reward-sigma", "root_pos=0.1", "--mini-batches", "1", "--hidden-dims", "64", "32"]
    assert main([*base, "-o", str(run), "--iterations", "1", *tuned]) == 0
    cfg = read_config(run)
    assert cfg.env.reward.root_pos.sigma == 0.1 and cfg.env.reward.body_pos.sigma == 0.3
    assert cfg.ppo.num_mini_batches == 1 and cfg.ppo.hidden_dims == (64, 32)
    assert main(["train", "tracker", "--resume", str(run), "--iterations", "2"]) == 0
    assert read_config(run).env.reward.root_pos.sigma == 0.1
    assert read_config(run).ppo.num_mini_batches == 1
    assert [it for it, _ in checkpoints(run)] == [1, 2]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "robostriker.cli.main", *args]


def test_resume_after_kill_9_repeats_the_next_iteration_exactly(library: Path, tmp_path: Path) -> None:
    common = ["--envs", "8", "--iterations", "6", "--save-every", "2", "--seed", "5", "--threads", "1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run(
        _cli("train", "tracker", str(library), "--version", "v1.0.0", "-o", str(whole), *common),
        check=True,
        env=env,
        capture_output=True,
    )
    saved = kill_after_checkpoint(
        _cli("train", "tracker", str(library), "--version", "v1.0.0", "-o", str(killed), *common),
        killed,
        env=env,
    )
    assert saved < 6, "the run finished before it could be killed"
    subprocess.run(
        _cli("train", "tracker", "--resume", str(killed), "--threads", "1"),
        check=True,
        env=env,
        capture_output=True,
    )
    a = {r["iteration"]: r for r in read_metrics(whole)}
    b = {r["iteration"]: r for r in read_metrics(killed)}
    assert sorted(b, key=int) == [str(i) for i in range(1, 7)]
    nxt = str(saved + 1)
    assert b[nxt]["policy_hash"] == a[nxt]["policy_hash"]
    assert b[nxt]["mean_reward"] == a[nxt]["mean_reward"]
    assert b["6"]["policy_hash"] == a["6"]["policy_hash"]


def test_onnx_export_matches_the_torch_policy(library: Path, tmp_path: Path) -> None:
    import onnxruntime as ort

    from robostriker.skills.tracker.export_policy import load_cpu_policy, read_metadata

    run = tmp_path / "run"
    train(small_config(library, iterations=2, envs=4), run)
    assert main(["export", "policy", str(run), "-o", str(tmp_path / "policy.onnx")]) == 0
    module, _, obs_dim = load_cpu_policy(run)
    x = torch.from_numpy(np.random.default_rng(0).normal(size=(7, obs_dim)).astype(np.float32))
    with torch.inference_mode():
        expected = module(x).numpy()
    session = ort.InferenceSession(str(tmp_path / "policy.onnx"), providers=["CPUExecutionProvider"])
    got = session.run(["actions"], {"obs": x.numpy()})[0]
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    meta = read_metadata(tmp_path / "policy.onnx")
    assert meta["backend"] == "cpu" and len(meta["joint_names"]) == 29
    assert meta["library_release"]["version"] == "v1.0.0"
    assert sum(n for _, n in meta["observation_layout"]) == obs_dim


def test_eval_reports_success_and_errors_per_clip(library: Path, tmp_path: Path) -> None:
    from robostriker.skills.tracker.evaluate import evaluate

    run = tmp_path / "run"
    train(small_config(library, iterations=1, envs=4), run)
    result = evaluate(run, episodes=6)
    assert [c.name for c in result.clips] == ["raise"] and result.overall.episodes == 6
    assert (run / "learning_curve.png").stat().st_size > 10_000
    row = result.clips[0]
    assert 0.0 <= row.success_rate <= 1.0 and 0.0 < row.mean_episode_s <= 1.0
    assert 0.0 < row.body_pos_error_w < 1.0 and 0.0 < row.joint_error < 1.0
    assert 0.0 < row.root_pos_error_w < 1.0
    assert result.overall.root_pos_error_w == pytest.approx(row.root_pos_error_w)


def test_eval_renders_the_policy_next_to_its_reference(library: Path, tmp_path: Path) -> None:
    from robostriker.retarget.report.render import RenderUnavailable
    from robostriker.skills.tracker.evaluate import evaluate

    run = tmp_path / "run"
    train(small_config(library, iterations=1, envs=4), run)
    try:
        result = evaluate(run, episodes=2, render_dir=tmp_path / "videos")
    except RenderUnavailable as exc:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {exc}")
    assert result.videos == (str(tmp_path / "videos" / "raise.mp4"),)
    assert Path(result.videos[0]).stat().st_size > 1000


def test_a_no_state_estimation_run_trains_evaluates_and_exports_its_short_actor(
    library: Path, tmp_path: Path, capsys
) -> None:  # type: ignore[no-untyped-def]
    import json

    import onnxruntime as ort

    from robostriker.skills.tracker.export_policy import load_cpu_policy, read_metadata

    run = tmp_path / "run"
    base = ["train", "tracker", str(library), "--version", "v1.0.0", "--envs", "4", "--threads", "1"]
    assert main([*base, "-o", str(run), "--iterations", "1", "--no-state-estimation"]) == 0
    capsys.readouterr()
    saved = json.loads((run / "config.json").read_text())
    assert saved["train"]["env"]["state_estimation"] is False
    actor_terms = [name for name, _ in saved["observations"]["actor"]]
    assert "ref_root_pos_b" not in actor_terms and "ref_root_rot6d_b" not in actor_terms
    assert "ref_root_pos_b" in [name for name, _ in saved["observations"]["critic"]]

    assert main(["export", "policy", str(run), "-o", str(tmp_path / "p.onnx")]) == 0
    module, _, obs_dim = load_cpu_policy(run)
    assert obs_dim == 245
    x = torch.from_numpy(np.random.default_rng(1).normal(size=(3, obs_dim)).astype(np.float32))
    with torch.inference_mode():
        expected = module(x).numpy()
    session = ort.InferenceSession(str(tmp_path / "p.onnx"), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(
        session.run(["actions"], {"obs": x.numpy()})[0], expected, rtol=1e-5, atol=1e-5
    )
    assert [t[0] for t in read_metadata(tmp_path / "p.onnx")["observation_layout"]] == actor_terms

    capsys.readouterr()
    assert main(["eval", "tracker", str(run), "--episodes", "3", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)["overall"]
    for key in (
        "tracked_pos_error_w",
        "tracked_pos_error_anchor",
        "ee_pos_error_w",
        "ee_pos_error_anchor",
        "full_clip_success_rate",
        "full_clip_progress",
    ):
        assert 0.0 <= figures[key] < 1.5, key
    assert figures["full_clip_episodes"] == 1 and figures["ee_pos_error_w"] > 0.0
    assert main(["eval", "tracker", str(run), "--episodes", "2", "--termination-form", "root"]) == 0
    table = capsys.readouterr().out
    assert "progress" in table and "anchor err" in table


def test_a_run_saved_before_the_mjlab_defaults_resumes_with_its_own_reward(
    library: Path, tmp_path: Path
) -> None:
    """A config.json without the form settings is an earlier run: it resumes with the root-frame reward
    and terminations it was trained with, not with today's mjlab defaults."""
    import json

    run = tmp_path / "old"
    cfg = small_config(library, iterations=1, envs=4)
    cfg = dataclasses.replace(
        cfg,
        env=dataclasses.replace(
            cfg.env,
            reward=dataclasses.replace(cfg.env.reward, form="root"),
            termination=dataclasses.replace(cfg.env.termination, form="root"),
        ),
    )
    train(cfg, run)
    config = json.loads((run / "config.json").read_text())
    del config["train"]["env"]["reward"]["form"], config["train"]["env"]["termination"]["form"]
    (run / "config.json").write_text(json.dumps(config))
    train(None, run, resume=True, iterations=2)
    resumed = read_config(run)
    assert resumed.env.reward.form == "root" and resumed.env.termination.form == "root"
    assert [it for it, _ in checkpoints(run)] == [1, 2]


def test_sigterm_saves_the_iteration_it_interrupts_and_the_run_resumes_from_it(
    library: Path, tmp_path: Path
) -> None:
    """A run stopped by SIGTERM (a ``timeout`` budget) loses no iteration: it saves the one it finished,
    exits cleanly, and ``--resume`` goes on from there."""
    import signal
    import time

    run = tmp_path / "budget"
    cmd = _cli("train", "tracker", str(library), "--version", "v1.0.0", "-o", str(run))
    cmd += ["--envs", "8", "--iterations", "200", "--save-every", "100", "--seed", "5", "--threads", "1"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 180.0
    while len(read_metrics(run) if (run / "metrics.csv").exists() else []) < 2:
        assert proc.poll() is None and time.monotonic() < deadline, "the run ended before two iterations"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    done = len(read_metrics(run))
    assert 2 <= done < 100 and checkpoints(run)[-1][0] == done, (done, checkpoints(run))
    assert "stopped by SIGTERM" in err
    resumed = subprocess.run(
        _cli("train", "tracker", "--resume", str(run), "--iterations", str(done + 1), "--threads", "1"),
        env=env,
        capture_output=True,
        text=True,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert len(read_metrics(run)) == done + 1
