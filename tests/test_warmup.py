"""Stage III's warm-up: the environment's endings, exact resumption after kill -9, and the errors of a
SKILLS folder that is not the G1's or not consistent."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from robostriker.cli.main import main
from robostriker.retarget.robot import g1_model
from robostriker.skills.runlog import read_metrics

sys.path.insert(0, str(Path(__file__).parent))
from killrun import kill_after_checkpoint


@pytest.fixture(scope="module")
def skills(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Stage II export distilled for one iteration from a two-iteration tracker of a 1 s clip."""
    from test_distill import config
    from test_tracker_env import punch_clip
    from test_tracker_train import small_config

    from robostriker.retarget.clip import save_clip
    from robostriker.retarget.library.store import init_library
    from robostriker.skills.latent.distill import distill
    from robostriker.skills.latent.export import export_skills
    from robostriker.skills.tracker.train import train

    root = tmp_path_factory.mktemp("warmup")
    save_clip(punch_clip(1.0), root / "raise.npz")
    lib = init_library(root / "lib")
    lib.add([root / "raise.npz"], tags=["strike"], validate=False)
    lib.release("v1.0.0", "one clip")
    train(small_config(root / "lib", iterations=2, envs=8), root / "teacher")
    distill(config((root / "lib", root / "teacher"), iterations=1, clips=()), root / "student")
    return export_skills(root / "student", root / "skills")


def small(skills: Path, **kw: object):  # type: ignore[no-untyped-def]
    from robostriker.skills.ppo_config import PPOConfig
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.warmup.env import WarmupEnvConfig
    from robostriker.strategy.warmup.train import WarmupConfig

    base = WarmupConfig(
        skills=str(skills),
        iterations=2,
        save_every=1,
        env=WarmupEnvConfig(arena=ArenaConfig(num_arenas=4, threads=1, start_distance=(1.0, 2.0))),
        ppo=PPOConfig(
            hidden_dims=(32, 32),
            num_steps_per_env=8,
            num_mini_batches=2,
            num_learning_epochs=2,
            init_noise_std=0.5,
        ),
        style_only_iterations=1,
        phase_in_iterations=2,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def test_the_task_is_phased_in_after_a_style_only_start(skills: Path) -> None:
    cfg = small(skills)
    assert [cfg.task_share(i) for i in (1, 2, 3, 4)] == [0.0, 0.5, 1.0, 1.0]


def test_the_start_curriculum_moves_from_near_to_the_evaluations_range(skills: Path) -> None:
    cfg = small(skills, near_start=(0.5, 0.9), near_start_iterations=10)
    assert cfg.env.arena.start_distance == (1.0, 2.0)
    assert cfg.start_distance(1) == (0.5, 0.9)
    assert cfg.start_distance(6) == pytest.approx((0.75, 1.45))
    assert cfg.start_distance(11) == cfg.start_distance(500) == pytest.approx((1.0, 2.0))
    assert small(skills).start_distance(1) == (1.0, 2.0)
    with pytest.raises(ValueError, match="near_start: expected 0 < low <= high"):
        small(skills, near_start=(0.9, 0.5))
    with pytest.raises(ValueError, match="near_start_iterations"):
        small(skills, near_start=(0.5, 0.9), near_start_iterations=-1)


def test_the_arena_starts_new_bouts_in_the_range_it_is_given() -> None:
    from robostriker.strategy.arena.arena import Arena, ArenaConfig

    arena = Arena(ArenaConfig(num_arenas=16, threads=1, start_distance=(1.0, 2.0)), hold_blue=True)
    try:
        arena.set_start_distance(0.5, 0.6)
        arena.reset(np.arange(16))
        s = arena.sim.state
        d = np.linalg.norm(s.qpos[:, 0, :2] - s.qpos[:, 1, :2], axis=-1)
        assert d.min() >= 0.5 - 1e-9 and d.max() <= 0.6 + 1e-9
        with pytest.raises(ValueError, match="start_distance"):
            arena.set_start_distance(0.5, 6.0)
    finally:
        arena.close()


def test_an_episode_ends_as_a_failure_when_the_learner_falls(skills: Path) -> None:
    from robostriker.strategy.warmup.train import build

    t = build(small(skills))
    env = t.env
    try:
        qpos = np.tile(g1_model.default_qpos(), (4, 2, 1))
        qpos[:, 0, :2] = [-1.5, 0.0]
        qpos[0, 0, 2] = 0.2  # the first arena's learner lies on the floor
        qpos[0, 0, 3:7] = [math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0]
        env.arena.sim.set_state(np.arange(4), qpos, np.zeros((4, 2, 35)))
        _, rewards, dones, extras = env.step(torch.zeros(4, env.num_actions))
        assert dones.tolist() == [1, 0, 0, 0] and not extras["time_outs"].any()
        assert env.last_ended.down[0, 0] and rewards.shape == (4,)
        assert env.arena.steps[0] == 0  # restarted
        assert env.get_observations()["actor"].shape == (4, 105)
    finally:
        env.close()


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_a_share_of_the_learners_starts_in_release_states(skills: Path, share: float) -> None:
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.warmup.env import WarmupEnvConfig
    from robostriker.strategy.warmup.train import build

    arena = ArenaConfig(num_arenas=8, threads=1, start_distance=(1.0, 2.0))
    t = build(small(skills, env=WarmupEnvConfig(arena=arena, reference_start_share=share)))
    try:
        ref = t.env.reference
        assert ref is not None
        frames = ref.state(np.zeros(int(ref.lengths[0]), np.int64), np.arange(int(ref.lengths[0]))).joint_pos
        red = t.env.arena.sim.state.qpos[:, 0, 7:]
        gap = np.abs(red[:, None, :] - frames[None]).max(axis=-1).min(axis=1)
        if share:
            # Every learner stands in some frame of the release, most of them mid-punch.
            assert gap.max() < 1e-9
            assert (np.abs(red - g1_model.default_qpos()[7:]).max(axis=1) > 0.05).sum() >= 4
        else:
            np.testing.assert_allclose(red, np.tile(g1_model.default_qpos()[7:], (8, 1)))
        # The observation the policy starts from is of that state.
        assert np.allclose(t.env.get_observations()["actor"].numpy(), t.env._observe()["actor"].numpy())
    finally:
        t.env.close()


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "robostriker.cli.main", *args]


def test_resume_after_kill_9_repeats_the_next_iteration_exactly(skills: Path, tmp_path: Path) -> None:
    from robostriker.strategy.warmup.train import warmup

    # The CLI's defaults are the benchmark's; this small run goes through the library API in a subprocess.
    script = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from test_warmup import small; "
        "from robostriker.strategy.warmup.train import warmup; "
        f"warmup(small({str(skills)!r}, iterations=6, save_every=2), sys.argv[1])"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run([sys.executable, "-c", script, str(whole)], check=True, env=env, capture_output=True)
    saved = kill_after_checkpoint([sys.executable, "-c", script, str(killed)], killed, env=env)
    assert saved < 6, "the run finished before it could be killed"
    warmup(None, killed, resume=True)
    a = {r["iteration"]: r for r in read_metrics(whole)}
    b = {r["iteration"]: r for r in read_metrics(killed)}
    assert sorted(b, key=int) == [str(i) for i in range(1, 7)]
    nxt = str(saved + 1)
    for key in ("policy_hash", "mean_reward", "disc_loss"):
        assert b[nxt][key] == a[nxt][key], key
    assert b["6"]["policy_hash"] == a["6"]["policy_hash"]
    assert json.loads((whole / "config.json").read_text())["kind"] == "warmup"


def test_a_skills_folder_of_another_robot_or_latent_size_is_a_one_line_error(
    skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(name: str, change) -> Path:  # type: ignore[no-untyped-def]
        folder = tmp_path / name
        shutil.copytree(skills, folder)
        meta = json.loads((folder / "skills.json").read_text())
        change(meta)
        (folder / "skills.json").write_text(json.dumps(meta))
        return folder

    other_robot = broken("h1", lambda m: m.update(joint_names=m["joint_names"][:19]))
    other_size = broken("d16", lambda m: m.update(latent_dim=16))
    for folder, message in (
        (other_robot, "not the G1's"),
        (other_size, "latent_dim 16"),
        (tmp_path / "missing", "not a skills export"),
    ):
        assert (
            main(
                [
                    "train",
                    "warmup",
                    str(folder),
                    "-o",
                    str(tmp_path / "run"),
                    "--envs",
                    "2",
                    "--iterations",
                    "1",
                ]
            )
            == 2
        )
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
        assert not (tmp_path / "run" / "config.json").exists()


def test_the_residual_turns_the_unit_prior_code_whatever_the_priors_length(skills: Path) -> None:
    from robostriker.skills.latent.export import load_skills
    from robostriker.skills.latent.model import normalise
    from robostriker.strategy.warmup.env import residual_code
    from robostriker.strategy.warmup.train import build

    model, _ = load_skills(skills)
    proprio = torch.randn(6, model.proprio_dim)
    unit = normalise(model.prior_dist(proprio).mode())
    # No residual plays the prior's own direction.
    torch.testing.assert_close(residual_code(model, proprio, torch.zeros(6, model.cfg.latent_dim)), unit)
    # A residual of norm 1 orthogonal to it turns the code by 45 degrees.
    d = torch.randn(6, model.cfg.latent_dim)
    d = normalise(d - (d * unit).sum(-1, keepdim=True) * unit)
    z = residual_code(model, proprio, d)
    torch.testing.assert_close((z * unit).sum(-1), torch.full((6,), math.cos(math.pi / 4)))
    # The latent policy starts from the small residual noise, the 29-DoF baseline from PPO's own.
    cfg = small(skills)
    assert cfg.policy_ppo().init_noise_std == cfg.latent_noise_std == 0.05
    joint = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, joint_space=True))
    assert joint.policy_ppo().init_noise_std == cfg.ppo.init_noise_std
    t = build(cfg)
    try:
        params = dict(t.alg.get_policy().named_parameters())
        std = next(v for k, v in params.items() if k.endswith("std_param")).detach()
        if next(k for k in params if k.endswith("std_param")).endswith("log_std_param"):
            std = std.exp()
        torch.testing.assert_close(std, torch.full_like(std, 0.05))
    finally:
        t.env.close()


@pytest.mark.parametrize("joint_space", [False, True])
def test_a_free_opponent_balances_with_the_prior_and_its_fall_is_a_time_out(
    skills: Path, joint_space: bool
) -> None:
    from robostriker.skills.latent.model import normalise
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.warmup.env import WarmupEnvConfig
    from robostriker.strategy.warmup.train import build

    arena = ArenaConfig(num_arenas=4, threads=1, start_distance=(1.0, 2.0))
    env_cfg = WarmupEnvConfig(arena=arena, opponent="prior", joint_space=joint_space)
    t = build(small(skills, env=env_cfg))
    env = t.env
    try:
        # No weld holds it: the scene has no equality constraint, and the opponent may stand anywhere.
        assert env.arena.sim.model.neq == 0 and not env.arena.hold_blue
        model = env.opponent_skills
        assert model is not None
        proprio = torch.from_numpy(env.arena.proprio()[:, 1])
        with torch.inference_mode():
            expected = model.decode(proprio, normalise(model.prior_dist(proprio).mode())).double().numpy()
        env.step(torch.zeros(4, env.num_actions))
        np.testing.assert_allclose(env.arena.action[:, 1], expected, atol=1e-6)
        # The opponent on the floor ends the bout, as a time-out: the learner neither lost nor won.
        qpos = env.arena.sim.state.qpos.copy()
        qpos[0, 1, 2] = 0.2
        qpos[0, 1, 3:7] = [math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4), 0.0]
        env.arena.sim.set_state(np.arange(4), qpos, env.arena.sim.state.qvel.copy())
        _, _, dones, extras = env.step(torch.zeros(4, env.num_actions))
        assert dones[0] == 1 and extras["time_outs"][0] and env.last_ended.down[0, 1]
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"opponent: expected one of held, prior, got 'loose'"):
        WarmupEnvConfig(opponent="loose")


def test_the_29_dof_baseline_acts_on_joints(skills: Path, tmp_path: Path) -> None:
    from robostriker.strategy.warmup.train import build

    cfg = small(skills)
    t = build(dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, joint_space=True)))
    try:
        assert t.env.num_actions == 29
        t.env.step(torch.full((4, 29), 0.1))
        np.testing.assert_allclose(t.env.arena.action[:, 0], 0.1)
    finally:
        t.env.close()


def test_train_warmup_takes_the_start_and_noise_settings_and_rejects_bad_ones(
    skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from robostriker.strategy.warmup.train import read_config

    common = [str(skills), "--iterations", "1", "--envs", "2", "--threads", "1"]
    args = ["--start-distance", "0.8", "1.2", "--reference-start-share", "1", "--latent-noise-std", "0.1"]
    near = ["--near-start", "0.5", "0.6", "--near-start-iterations", "10", "--opponent", "prior"]
    assert main(["train", "warmup", *common, "-o", str(tmp_path / "run"), *args, *near]) == 0
    cfg = read_config(tmp_path / "run")
    assert cfg.env.opponent == "prior"
    assert cfg.env.arena.start_distance == (0.8, 1.2) and cfg.env.reference_start_share == 1.0
    assert cfg.latent_noise_std == 0.1 and cfg.policy_ppo().init_noise_std == 0.1
    assert cfg.near_start == (0.5, 0.6) and cfg.near_start_iterations == 10
    assert float(read_metrics(tmp_path / "run")[0]["start_high"]) == pytest.approx(0.6)
    capsys.readouterr()
    bad = ["--reference-start-share", "1.5"]
    assert main(["train", "warmup", *common, "-o", str(tmp_path / "bad"), *bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference_start_share" in err[0] and "[0, 1]" in err[0]
    assert not (tmp_path / "bad").exists()


def test_eval_warmup_scores_bouts_with_the_boxing_metrics(
    skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from robostriker.strategy.warmup.train import warmup

    run = tmp_path / "run"
    warmup(small(skills), run)
    assert main(["eval", "warmup", str(run), "--bouts", "3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["bouts"] == 3 and 0.0 <= result["no_fall"] <= 1.0
    assert 0.0 < result["bos"] <= 1.0 and result["torque_smoothness"] >= 0.0
    assert 0.0 < result["mean_bout_s"] <= 20.0 and result["attempts"] >= result["hits"] >= 0
    assert main(["eval", "warmup", str(run), "--bouts", "2"]) == 0
    assert "hit efficiency" in capsys.readouterr().out


def test_a_bout_renders_both_robots_the_ring_and_hits(skills: Path, tmp_path: Path) -> None:
    from robostriker.retarget.report.render import RenderUnavailable
    from robostriker.strategy.bouts.evaluate import play_bouts
    from robostriker.strategy.bouts.render import render_bout
    from robostriker.strategy.warmup.train import warmup

    run = tmp_path / "run"
    warmup(small(skills, iterations=1), run)
    records, _ = play_bouts(run, bouts=1)
    # Only the first 10 steps, with a landed strike at step 3: a short video.
    record = records[0]
    record.truncate(10)
    record.fist_force[3] = np.array([[0.0, 25.0], [0.0, 0.0]])
    try:
        out = render_bout(record, tmp_path / "bout.mp4", fps=50.0, ring_radius=2.5, width=320, height=240)
    except RenderUnavailable as exc:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {exc}")
    assert out.stat().st_size > 1000 and out.read_bytes()[4:8] == b"ftyp"


def test_a_tournament_of_two_copies_of_one_policy_is_even(
    skills: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from robostriker.strategy.warmup.train import warmup

    warmup(small(skills, iterations=1), tmp_path / "a" / "run")
    shutil.copytree(tmp_path / "a" / "run", tmp_path / "b" / "run")
    out = tmp_path / "cup"
    args = [
        "tournament",
        str(tmp_path / "a" / "run"),
        str(tmp_path / "b" / "run"),
        "-o",
        str(out),
        "--bouts",
        "4",
    ]
    assert main(args) == 0
    capsys.readouterr()
    result = json.loads((out / "tournament.json").read_text())
    assert result["names"] == ["a/run", "b/run"]
    # The same starts on both sides: identical entrants score exactly one half against each other.
    assert result["win_rate"] == [[None, 0.5], [0.5, None]]
    for name in ("a/run", "b/run"):
        assert result["metrics"][name]["bouts"] == 4 and 0.0 < result["metrics"][name]["bos"] <= 1.0
    assert (out / "winrate.png").read_bytes()[:4] == b"\x89PNG"
    assert "50% (" in (out / "winrate.md").read_text()
    assert (out / "metrics.csv").read_text().startswith("entrant,win_rate")
    assert main(["tournament", str(tmp_path / "a" / "run"), "-o", str(out)]) == 2


def test_an_entrant_plays_the_trained_policy_and_needs_no_library(skills: Path, tmp_path: Path) -> None:
    """The entrant's actor is built from the run's config and checkpoint alone: the same actions as the
    trainer's own policy, and it loads where the skills' library release is not."""
    import json

    import torch

    from robostriker.skills.runlog import resolve_checkpoint
    from robostriker.strategy.bouts.entrant import load_entrant
    from robostriker.strategy.warmup.train import build, read_config, warmup

    run = tmp_path / "run"
    warmup(small(skills, iterations=1), run)
    t = build(read_config(run))
    try:
        payload = torch.load(resolve_checkpoint(run), weights_only=False, map_location="cpu")
        t.alg.load(payload["alg"], None, strict=True)
        obs = t.env.get_observations()
        with torch.inference_mode():
            expected = t.alg.get_policy().eval()(obs).numpy()
    finally:
        t.env.close()
    # The run and its skills, moved where the library release does not exist.
    moved = tmp_path / "elsewhere"
    shutil.copytree(skills, moved / "skills")
    meta = json.loads((moved / "skills" / "skills.json").read_text())
    meta["library_release"]["library"] = str(tmp_path / "no_library")
    (moved / "skills" / "skills.json").write_text(json.dumps(meta))
    shutil.copytree(run, moved / "run")
    cfg = json.loads((moved / "run" / "config.json").read_text())
    cfg["warmup"]["skills"] = str(moved / "skills")
    (moved / "run" / "config.json").write_text(json.dumps(cfg))
    entrant = load_entrant(moved / "run")
    with torch.inference_mode():
        got = entrant.policy(obs).numpy()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-6)
    assert entrant.act(obs["actor"].numpy()).shape == (obs.batch_size[0], 29)
