"""Stage II distillation: DAgger's labels, the hand-over, exact resumption after kill -9, and the errors
a user meets (a clip no teacher covers, a teacher of another layout, a missing run)."""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from robostriker.cli.main import main
from robostriker.retarget.clip import save_clip
from robostriker.retarget.library.store import init_library
from robostriker.skills.latent.distill import (
    DistillConfig,
    build,
    collect,
    distill,
    load_student,
    make_storage,
    read_config,
)
from robostriker.skills.latent.model import LatentConfig
from robostriker.skills.runlog import checkpoints, read_metrics
from robostriker.skills.tracker.train import build_policy, train
from robostriker.skills.tracker.train import read_config as read_tracker_config

sys.path.insert(0, str(Path(__file__).parent))
from killrun import kill_after_checkpoint
from test_tracker_env import punch_clip
from test_tracker_train import small_config

SMALL_LATENT = LatentConfig(encoder_dims=(32,), decoder_dims=(32, 32), prior_dims=(32,))


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A release of two clips (a raise and a bigger raise) and a tracker trained on the first only, in a
    release of its own: the teacher covers the first clip by its content id."""
    root = tmp_path_factory.mktemp("distill")
    save_clip(punch_clip(1.0), root / "raise.npz")
    save_clip(punch_clip(1.0, amplitude=1.5), root / "big_raise.npz")
    both = init_library(root / "lib")
    both.add([root / "raise.npz", root / "big_raise.npz"], tags=["strike"], validate=False)
    both.release("v1.0.0", "two clips")
    alone = init_library(root / "teacher_lib")
    alone.add([root / "raise.npz"], tags=["strike"], validate=False)
    alone.release("v1.0.0", "one clip")
    train(small_config(root / "teacher_lib", iterations=2, envs=8), root / "teacher")
    return root / "lib", root / "teacher"


def config(setup: tuple[Path, Path], **kw: object) -> DistillConfig:
    library, teacher = setup
    base = DistillConfig(
        library=str(library),
        version="v1.0.0",
        teachers=(str(teacher),),
        clips=("raise",),
        iterations=2,
        save_every=1,
        num_envs=8,
        threads=1,
        steps_per_env=8,
        handover_iterations=2,
        latent=SMALL_LATENT,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def test_dagger_labels_come_from_the_teacher_on_the_students_own_states(setup: tuple[Path, Path]) -> None:
    s = build(config(setup))
    actor, _ = build_policy(read_tracker_config(setup[1]), checkpoints(setup[1])[-1][1])
    try:
        for beta in (0.0, 1.0):
            storage = make_storage(s)
            collect(s, storage, beta=beta)
            assert storage.observations is not None and storage.privileged_actions is not None
            obs = storage.observations["actor"].flatten(0, 1)
            labels = storage.privileged_actions.flatten(0, 1)
            executed = storage.actions.flatten(0, 1)
            with torch.inference_mode():
                teacher = actor(TensorDict({"actor": obs}, batch_size=[obs.shape[0]]))
            # Every stored state is labelled with the teacher's own mean action on that very state.
            torch.testing.assert_close(labels, teacher, rtol=1e-5, atol=1e-6)
            if beta == 1.0:
                torch.testing.assert_close(executed, labels)
            else:
                # The student acted: the states are its own, not the teacher's.
                assert float((executed - labels).abs().max()) > 1e-3
            storage.clear()
    finally:
        s.env.close()


def test_prior_share_lets_a_fixed_share_of_environments_act_on_the_priors_codes(
    setup: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = build(config(setup, prior_share=0.25))
    marker = 0.123
    seen: list[int] = []

    def from_prior(proprio: torch.Tensor, *, sample: bool = True) -> torch.Tensor:
        assert sample
        seen.append(proprio.shape[0])
        return torch.full((proprio.shape[0], 29), marker)

    monkeypatch.setattr(s.model, "act_from_prior", from_prior)
    try:
        storage = make_storage(s)
        collect(s, storage, beta=0.0)
        executed = storage.actions  # (steps, envs, 29)
        assert seen == [2] * 8  # a quarter of the 8 environments, at each of the 8 steps
        assert bool((executed[:, :2] == marker).all())
        assert not bool((executed[:, 2:] == marker).any())
        # The labels are the teacher's everywhere, whoever drove.
        assert not bool((storage.privileged_actions == marker).any())
    finally:
        s.env.close()
    with pytest.raises(ValueError, match=r"prior_share: expected a share in \[0, 1\], got 1.5"):
        config(setup, prior_share=1.5)


def test_the_learning_rate_falls_on_a_half_cosine_to_its_final_value() -> None:
    cfg = DistillConfig(library="x", version="v", teachers=("t",), iterations=5, learning_rate=1e-3)
    rates = [cfg.lr(i) for i in range(1, 6)]
    assert rates[0] == pytest.approx(1e-3) and rates[-1] == pytest.approx(cfg.final_learning_rate)
    assert rates[2] == pytest.approx((1e-3 + cfg.final_learning_rate) / 2)
    assert all(a > b for a, b in itertools.pairwise(rates))
    constant = dataclasses.replace(cfg, final_learning_rate=1e-3)
    assert [constant.lr(i) for i in range(1, 6)] == pytest.approx([1e-3] * 5)
    with pytest.raises(ValueError, match="final_learning_rate: expected a rate in"):
        dataclasses.replace(cfg, final_learning_rate=2e-3)


def test_beta_hands_control_over_linearly() -> None:
    cfg = DistillConfig(library="x", version="v", teachers=("t",), handover_iterations=4)
    assert [cfg.beta(i) for i in (1, 2, 3, 4, 5, 9)] == [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    assert dataclasses.replace(cfg, handover_iterations=0).beta(1) == 0.0


def test_a_run_folder_records_its_teachers_and_loads_back(setup: tuple[Path, Path], tmp_path: Path) -> None:
    last = distill(config(setup, iterations=1), tmp_path / "run")
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["kind"] == "distill" and saved["clip_teacher"] == {"raise": 0}
    assert saved["teachers"][0]["clips"][0]["name"] == "raise"
    assert len(saved["observations"]["proprio_columns"]) == 3 + 3 + 29 + 29 + 29
    assert read_config(tmp_path / "run") == config(setup, iterations=1)
    model, _, path = load_student(tmp_path / "run")
    assert path == last and model.cfg == SMALL_LATENT
    assert (tmp_path / "run" / "learning_curve.png").is_file()


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "robostriker.cli.main", *args]


def test_resume_after_kill_9_repeats_the_next_iteration_exactly(
    setup: tuple[Path, Path], tmp_path: Path
) -> None:
    library, teacher = setup
    common = [
        str(library),
        "--version",
        "v1.0.0",
        "--teacher",
        str(teacher),
        "--clips",
        "raise",
        "--envs",
        "8",
        "--iterations",
        "6",
        "--save-every",
        "2",
        "--threads",
        "1",
        "--handover-iterations",
        "3",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run(
        _cli("train", "distill", *common, "-o", str(whole)), check=True, env=env, capture_output=True
    )
    saved = kill_after_checkpoint(_cli("train", "distill", *common, "-o", str(killed)), killed, env=env)
    assert saved < 6, "the run finished before it could be killed"
    subprocess.run(
        _cli("train", "distill", "--resume", str(killed)), check=True, env=env, capture_output=True
    )
    a = {r["iteration"]: r for r in read_metrics(whole)}
    b = {r["iteration"]: r for r in read_metrics(killed)}
    assert sorted(b, key=int) == [str(i) for i in range(1, 7)]
    nxt = str(saved + 1)
    assert b[nxt]["policy_hash"] == a[nxt]["policy_hash"]
    assert b[nxt]["reconstruction"] == a[nxt]["reconstruction"]
    assert b["6"]["policy_hash"] == a["6"]["policy_hash"]


def test_bad_teachers_are_one_line_errors_with_status_2(
    setup: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    library, teacher = setup
    base = ["train", "distill", str(library), "--version", "v1.0.0", "--envs", "4", "--iterations", "1"]
    # A clip of the release that no teacher was trained on.
    assert main([*base, "--teacher", str(teacher), "-o", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: clip 'big_raise'") and "covered by no teacher" in err and "raise" in err
    assert len(err.splitlines()) == 1
    # A missing run.
    assert (
        main([*base, "--clips", "raise", "--teacher", str(tmp_path / "nope"), "-o", str(tmp_path / "b")]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert "no such teacher run folder" in err and len(err.splitlines()) == 1
    # A teacher whose saved observation layout is not the one this toolkit builds for the G1.
    odd = tmp_path / "odd"
    subprocess.run(["cp", "-r", str(teacher), str(odd)], check=True)
    cfg = json.loads((odd / "config.json").read_text())
    cfg["observations"]["actor"][2][1] = 23  # joint_pos_rel of a 23-joint robot
    (odd / "config.json").write_text(json.dumps(cfg))
    assert main([*base, "--clips", "raise", "--teacher", str(odd), "-o", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err.strip()
    assert "observation layout does not match" in err and len(err.splitlines()) == 1
    # A distillation run is no teacher.
    student = tmp_path / "student"
    distill(config(setup, iterations=1), student)
    assert main([*base, "--clips", "raise", "--teacher", str(student), "-o", str(tmp_path / "d")]) == 2
    assert "not a tracker run" in capsys.readouterr().err
    for name in "abcd":
        assert not (tmp_path / name / "config.json").exists()


def test_latent_usage_counts_the_dimensions_that_differ_from_the_prior() -> None:
    from robostriker.skills.latent.evaluate import latent_usage
    from robostriker.skills.latent.model import normalise

    g = torch.Generator().manual_seed(0)
    prior = normalise(torch.randn(4000, 32, generator=g))
    # A collapsed encoder says what the prior says: its codes vary, but carry nothing beyond the state.
    collapsed = latent_usage(prior, prior)
    assert collapsed.active_dims == 0 and max(collapsed.variance) > 1e-2
    # Codes spread isotropically over 8 dimensions, whatever the prior proposes.
    spread = torch.zeros(4000, 32)
    spread[:, :8] = torch.randn(4000, 8, generator=g)
    usage = latent_usage(normalise(spread), prior * 0.0 + normalise(torch.ones(1, 32)))
    assert usage.active_dims == 8
    assert usage.participation_ratio == pytest.approx(8.0, rel=0.1)


def test_prior_only_runs_measure_a_standing_and_a_lying_robot() -> None:
    import numpy as np

    from robostriker.retarget.robot import g1_model
    from robostriker.skills.latent.evaluate import prior_rollout, proprio_layout
    from robostriker.skills.latent.model import LatentSkillModel
    from robostriker.skills.tracker.env import TrackingEnvConfig
    from robostriker.skills.tracker.observations import layout

    env_cfg = TrackingEnvConfig(threads=1)
    group = proprio_layout(layout(num_joints=29, num_bodies=30, horizon=3).actor)
    model = LatentSkillModel(
        encoder_obs_dim=10, proprio_dim=sum(k for _, k in group), num_actions=29, cfg=SMALL_LATENT
    )
    # A decoder that always asks for the default pose. With no balance in it, the PD loop holds the G1
    # upright for about a second, then it topples: up and upright for the first 0.4 s, down within 3 s.
    last = model.decoder[-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)
    qpos = np.tile(g1_model.default_qpos(), (3, 1))
    up, time_up, bos = prior_rollout(model.eval(), env_cfg, group, qpos, np.zeros((3, 35)), seconds=0.4)
    assert up.all() and np.allclose(time_up, 0.4) and bos > 0.99
    up, time_up, bos = prior_rollout(model.eval(), env_cfg, group, qpos, np.zeros((3, 35)), seconds=3.0)
    assert not up.any() and np.all((time_up > 0.8) & (time_up < 2.0)) and bos < 0.99
    # Lying on its back at pelvis height 0.15 m: fallen from the first step.
    lying = qpos.copy()
    lying[:, 2] = 0.15
    lying[:, 3:7] = [np.cos(np.pi / 4), 0.0, -np.sin(np.pi / 4), 0.0]
    up, time_up, _ = prior_rollout(model.eval(), env_cfg, group, lying, np.zeros((3, 35)), seconds=1.0)
    assert not up.any() and np.allclose(time_up, 0.0)


def test_eval_distill_compares_student_and_teacher_on_the_same_starts(
    setup: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    distill(config(setup, iterations=2), run)
    args = ["eval", "distill", str(run), "--episodes", "4", "--prior-episodes", "3", "--prior-seconds", "0.5"]
    assert main([*args, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    (clip,) = result["clips"]
    assert clip["name"] == "raise" and clip["teacher_run"] == str(setup[1])
    assert set(clip["student"]) == set(clip["teacher"]) and 0.0 <= clip["student"]["success_rate"] <= 1.0
    assert len(result["usage"]["variance"]) == 32
    assert [p["start"] for p in result["prior"]] == ["standing", "clip states"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "student / teacher" in out and "latent usage" in out and "prior only" in out
    assert main(["eval", "distill", str(setup[1])]) == 2
    assert "not a distillation run" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["gaussian", "power-spherical"])
def test_exported_onnx_graphs_match_the_torch_modules(
    kind: str, setup: tuple[Path, Path], tmp_path: Path
) -> None:
    import numpy as np
    import onnxruntime as ort

    from robostriker.skills.latent.export import load_skills, parameter_names
    from robostriker.skills.tracker.export_policy import read_metadata

    run = tmp_path / "run"
    distill(config(setup, iterations=1, latent=dataclasses.replace(SMALL_LATENT, kind=kind)), run)
    out = tmp_path / "skills"
    assert main(["export", "skills", str(run), "-o", str(out)]) == 0
    model, meta = load_skills(out)
    assert meta["latent_kind"] == kind and meta["latent_dim"] == 32 and len(meta["joint_names"]) == 29
    assert sum(k for _, k in meta["proprio_layout"]) == model.proprio_dim
    rng = np.random.default_rng(0)
    proprio = rng.normal(size=(7, model.proprio_dim)).astype(np.float32)
    obs = rng.normal(size=(7, model.encoder_obs_dim)).astype(np.float32)
    z = rng.normal(size=(7, 32)).astype(np.float32)
    with torch.inference_mode():
        actions = model.decode(torch.from_numpy(proprio), torch.from_numpy(z)).numpy()
        prior = model.prior_dist(torch.from_numpy(proprio))
        post = model.posterior(torch.from_numpy(obs))
    run_graph = lambda name, feeds: ort.InferenceSession(  # noqa: E731
        str(out / name), providers=["CPUExecutionProvider"]
    ).run(None, feeds)
    np.testing.assert_allclose(
        run_graph("decoder.onnx", {"proprio": proprio, "z": z})[0], actions, rtol=1e-5, atol=1e-5
    )
    for name, feeds, dist in (
        ("prior.onnx", {"proprio": proprio}, prior),
        ("encoder.onnx", {"obs": obs}, post),
    ):
        a, b = run_graph(name, feeds)
        np.testing.assert_allclose(a, dist.a.numpy(), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(b, dist.b.numpy(), rtol=1e-5, atol=1e-5)
        assert read_metadata(out / name)["robostriker_format"] == "latent-skills-1"
    sess = ort.InferenceSession(str(out / "prior.onnx"), providers=["CPUExecutionProvider"])
    assert [o.name for o in sess.get_outputs()] == list(parameter_names(kind))
    assert main(["export", "skills", str(tmp_path / "nope"), "-o", str(tmp_path / "x")]) == 2


def test_release_codes_cover_every_frame_and_plot_as_a_picture(
    setup: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from robostriker.skills.latent.latents import release_codes

    run = tmp_path / "run"
    distill(config(setup, iterations=1), run)
    rc = release_codes(run)
    assert rc.codes.shape == (51, 32) and rc.names == ("raise",) and rc.tags == ("strike",)
    assert torch.allclose(
        torch.from_numpy(rc.codes).norm(dim=-1), torch.ones(51, dtype=torch.float32), atol=1e-5
    )
    # The encoder reads the reference window: codes change along the clip.
    assert float(torch.from_numpy(rc.codes).std(dim=0).max()) > 1e-4
    assert main(["plot", "latents", str(run), "-o", str(tmp_path / "latents.png")]) == 0
    assert (tmp_path / "latents.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", "latents", str(run), "-o", str(tmp_path / "latents.jpg")]) == 2
    assert "expected a .png" in capsys.readouterr().err


def test_equal_codes_land_on_one_point_of_the_t_sne_picture() -> None:
    from robostriker.skills.latent.latents import embed_codes

    rng = np.random.default_rng(0)
    moving = rng.normal(size=(40, 8))
    held = np.tile(rng.normal(size=8), (60, 1))  # a held pose: 60 equal codes
    xy = embed_codes(np.concatenate([moving, held]), seed=0)
    assert xy.shape == (100, 2) and np.isfinite(xy).all()
    np.testing.assert_array_equal(xy[40:], np.tile(xy[40], (60, 1)))
    assert len({tuple(p) for p in xy[:40]}) == 40
    with pytest.raises(ValueError, match="at least 5 distinct codes, got 1"):
        embed_codes(held)
