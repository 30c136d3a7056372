"""Self-play between two G1s: every method runs, resumption after kill -9 is exact, a wrong warm-up run
is a one-line error, and a self-play run enters a tournament."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robostriker.cli.main import main
from robostriker.skills.runlog import read_metrics

sys.path.insert(0, str(Path(__file__).parent))
from killrun import kill_after_checkpoint
from test_warmup import skills, small  # noqa: F401 (the module fixture is used by name)


@pytest.fixture(scope="module")
def warm(skills: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:  # noqa: F811
    from robostriker.strategy.warmup.train import warmup

    run = tmp_path_factory.mktemp("selfplay") / "warm"
    warmup(small(skills, iterations=1), run)
    return run


def config(warm: Path, **kw: object):  # type: ignore[no-untyped-def]
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.selfplay.env import SelfPlayEnvConfig
    from robostriker.strategy.selfplay.train import SelfPlayTrainConfig

    base = SelfPlayTrainConfig(
        warmup=str(warm),
        iterations=2,
        save_every=1,
        num_envs=3,
        reservoir=500,
        fit_every=2,
        snapshot_every=1,
        env=SelfPlayEnvConfig(arena=ArenaConfig(threads=1, bout_s=1.0)),
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "algo", ["ls-nfsp", "naive-sp", "fictitious-sp", "ppo-only", "ls-nfsp-no-amp", "no-warmup"]
)
def test_every_method_runs_and_records_both_agents(algo: str, warm: Path, tmp_path: Path) -> None:
    from robostriker.strategy.selfplay.train import selfplay

    selfplay(config(warm, algo=algo), tmp_path / "run")
    rows = read_metrics(tmp_path / "run")
    assert [r["iteration"] for r in rows] == ["1", "2"]
    assert rows[-1]["policy_hash_0"] and rows[-1]["policy_hash_1"]
    if algo in ("ls-nfsp", "ls-nfsp-no-amp", "no-warmup"):
        assert rows[-1]["average_loss_0"] not in ("", "nan")


def test_resume_after_kill_9_repeats_the_next_iteration_exactly(warm: Path, tmp_path: Path) -> None:
    from robostriker.strategy.selfplay.train import selfplay

    script = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from test_selfplay import config; "
        "from robostriker.strategy.selfplay.train import selfplay; "
        "from pathlib import Path; "
        f"selfplay(config(Path({str(warm)!r}), iterations=6, save_every=2), sys.argv[1])"
    )
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    subprocess.run([sys.executable, "-c", script, str(whole)], check=True, env=env, capture_output=True)
    saved = kill_after_checkpoint([sys.executable, "-c", script, str(killed)], killed, env=env)
    assert saved < 6, "the run finished before it could be killed"
    selfplay(None, killed, resume=True)
    a = {r["iteration"]: r for r in read_metrics(whole)}
    b = {r["iteration"]: r for r in read_metrics(killed)}
    assert sorted(b, key=int) == [str(i) for i in range(1, 7)]
    nxt = str(saved + 1)
    for key in ("policy_hash_0", "policy_hash_1", "mean_reward_0", "average_loss_1"):
        assert b[nxt][key] == a[nxt][key], key
    assert b["6"]["policy_hash_1"] == a["6"]["policy_hash_1"]


def test_joint_space_needs_a_joint_space_warmup_and_says_so(
    warm: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "train",
        "selfplay",
        str(warm),
        "-o",
        str(tmp_path / "run"),
        "--algo",
        "joint-space",
        "--envs",
        "2",
    ]
    assert main([*args, "--iterations", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "joint-space warm-up run" in err and len(err.splitlines()) == 1
    assert main(["train", "selfplay", str(tmp_path / "nope"), "-o", str(tmp_path / "r2")]) == 2
    assert "not a warm-up run folder" in capsys.readouterr().err


def test_a_selfplay_run_enters_a_tournament_with_its_average_policy(warm: Path, tmp_path: Path) -> None:
    from robostriker.strategy.bouts.entrant import load_entrant
    from robostriker.strategy.bouts.tournament import tournament
    from robostriker.strategy.selfplay.train import selfplay

    selfplay(config(warm), tmp_path / "nfsp")
    entrant = load_entrant(tmp_path / "nfsp")
    assert entrant.average is not None
    result = tournament([entrant, load_entrant(warm)], bouts=2)
    assert 0.0 <= result.win_rate[0, 1] <= 1.0 and result.win_rate[0, 1] + result.win_rate[1, 0] == 1.0
    assert json.loads((tmp_path / "nfsp" / "config.json").read_text())["kind"] == "selfplay"


def test_a_match_between_two_runs_renders(warm: Path, tmp_path: Path) -> None:
    from robostriker.retarget.report.render import RenderUnavailable
    from robostriker.strategy.arena.arena import ArenaConfig
    from robostriker.strategy.bouts.entrant import load_entrant
    from robostriker.strategy.bouts.render import render_bout
    from robostriker.strategy.bouts.tournament import play_match
    from robostriker.strategy.selfplay.train import selfplay

    selfplay(config(warm, algo="naive-sp", iterations=1), tmp_path / "naive")
    record = play_match(load_entrant(tmp_path / "naive"), load_entrant(warm), arena=ArenaConfig(bout_s=0.2))
    assert (
        1 <= len(record) <= 10
        and record.both_box
        and np.asarray(record.fist_force).shape == (len(record), 2, 2)
    )
    try:
        out = render_bout(record, tmp_path / "match.mp4", fps=50.0, ring_radius=2.5, width=320, height=240)
    except RenderUnavailable as exc:
        pytest.skip(f"no OpenGL backend for offscreen rendering: {exc}")
    assert out.read_bytes()[4:8] == b"ftyp"


def test_a_selfplay_entrant_loads_after_its_warmup_folder_has_moved(warm: Path, tmp_path: Path) -> None:
    """A self-play run keeps its warm-up's config, so its agents can box without the warm-up folder."""
    from robostriker.strategy.bouts.entrant import load_entrant
    from robostriker.strategy.selfplay.train import selfplay

    moved_warm = tmp_path / "warm_copy"
    shutil.copytree(warm, moved_warm)
    selfplay(config(moved_warm, algo="naive-sp", iterations=1), tmp_path / "naive")
    obs = np.zeros((3, 12 + 93))
    before = load_entrant(tmp_path / "naive").act(obs)
    shutil.rmtree(moved_warm)
    after = load_entrant(tmp_path / "naive").act(obs)
    np.testing.assert_array_equal(after, before)
