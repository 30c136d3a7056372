"""The Stage III benchmark: warm-up against the standing opponent (latent policy and the 29-DoF
baseline), self-play with every method, and the cross-play tournament, from one Stage II export.
Every step is a plain ``robostriker`` command, printed before it runs, pinned to two cores under a
wall-time budget, and each long step continues where it stopped (``--resume``), so that the benchmark
can be spread over several sittings. ``--minutes`` is each run's whole budget: a resumed run trains
only for what its ``metrics.csv`` says is left.

1. ``warmup``: ``train warmup SKILLS`` for ``--minutes`` of wall time each, the latent policy
   (``OUT/warmup/latent``) and the 29-DoF baseline (``OUT/warmup/joint``, ``--joint-space``);
2. ``evaluate``: ``eval warmup`` of both over ``--bouts`` bouts, against the goals of issue 16 for the
   latent policy (hit efficiency >= 0.21, engagement rate >= 0.45, BOS >= 0.9, no fall in >= 90% of the
   bouts), the baseline's figures beside them;
3. ``selfplay``: ``train selfplay`` for each ``--algos`` entry (``--minutes`` each) from the latent
   warm-up, ``joint-space`` from the baseline's;
4. ``tournament``: every self-play run and the latent warm-up policy (the static-target specialist),
   ``--bouts`` bouts per pair, and LS-NFSP's win rate against each other entrant.

Usage::

    python benchmarks/bench_strategy.py warmup --skills SKILLS --out OUT [--minutes 119]
        [--policies latent joint]
    python benchmarks/bench_strategy.py evaluate --out OUT [--bouts 20]
    python benchmarks/bench_strategy.py selfplay --out OUT [--minutes 30] [--algos ls-nfsp naive-sp ...]
    python benchmarks/bench_strategy.py tournament --out OUT [--bouts 20]
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from robostriker.skills.runlog import METRICS_FILE, read_metrics

RS = [sys.executable, "-m", "robostriker.cli.main"]
ALGOS = ["ls-nfsp", "naive-sp", "fictitious-sp", "ls-nfsp-no-amp", "ppo-only", "no-warmup", "joint-space"]
#: Issue 16's goals for the latent warm-up policy: (figure, lowest value).
WARMUP_GOALS = {"hit_efficiency": 0.21, "engagement_rate": 0.45, "bos": 0.9, "no_fall": 0.9}
TRAIN_FLAGS = ["--envs", "64", "--save-every", "25", "--seed", "0", "--iterations", "100000"]
#: The warm-up recipe both policies share: every training bout starts in a frame of the skills'
#: release, within reach at first (0.5-0.9 m), the range moving out to the evaluation's 1.0-2.5 m over
#: 8000 iterations, against a free opponent balanced by the skills' prior. From standing starts at the
#: evaluation's distances no variant tried learnt more than to stand and face, and against the welded
#: opponent the curriculum's policy learnt to lean on it (README, "Warm-up status").
CURRICULUM = [
    *("--reference-start-share", "1", "--opponent", "prior"),
    *("--near-start", "0.5", "0.9", "--near-start-iterations", "8000"),
]
WARMUP_FLAGS = {
    "latent": [*CURRICULUM, "--latent-noise-std", "0.2"],
    "joint": [*CURRICULUM, "--joint-space"],
}


def run(cmd: list[str], *, check: bool = True, prefix: list[str] | None = None) -> int:
    shown = [*(prefix or []), "robostriker", *cmd[len(RS) :]] if cmd[: len(RS)] == RS else cmd
    print("$", shlex.join(shown), flush=True)
    return subprocess.run([*(prefix or []), *cmd], check=check).returncode


def budget(minutes: float) -> list[str]:
    return ["timeout", "-s", "TERM", f"{minutes}m", "taskset", "-c", "0,1"]


def spent_minutes(run_dir: Path) -> float:
    """Training wall time a run has used so far [min]: the sum of ``metrics.csv``'s ``iteration_s``.

    A resumed run truncates its metrics to the checkpoint it resumes from, so the sum counts the
    iterations the policy kept, not those a stop threw away.
    """
    if not (run_dir / METRICS_FILE).is_file():
        return 0.0
    return sum(float(row["iteration_s"]) for row in read_metrics(run_dir)) / 60.0


def train(kind: str, source: Path, run_dir: Path, minutes: float, extra: list[str]) -> None:
    """Start ``train KIND SOURCE -o RUN_DIR`` or resume it for what is left of its ``minutes``.

    The budget is the run's, not the sitting's: a resumed run gets ``minutes`` less the time it has
    trained already, so that stopping and resuming never buys more than the benchmark allows. A run
    stopped by its budget is not an error.
    """
    left = minutes - spent_minutes(run_dir)
    if left <= 0.5:
        print(f"{run_dir}: its {minutes:g} min are spent", flush=True)
        return
    if (run_dir / "config.json").exists():
        cmd = [*RS, "train", kind, "--resume", str(run_dir)]
    else:
        cmd = [*RS, "train", kind, str(source), "-o", str(run_dir), *TRAIN_FLAGS, *extra]
    run(cmd, check=False, prefix=budget(round(left, 1)))


def warmup(skills: Path, out: Path, minutes: float, policies: list[str]) -> None:
    if not (skills / "skills.json").is_file():
        sys.exit(f"error: --skills: {skills} is not a `robostriker export skills` folder")
    for name in policies:
        train("warmup", skills, out / "warmup" / name, minutes, WARMUP_FLAGS[name])


def evaluate(out: Path, bouts: int) -> int:
    results = {}
    for name in ("latent", "joint"):
        run_dir = out / "warmup" / name
        if not (run_dir / "config.json").exists():
            sys.exit(f"error: no warm-up run at {run_dir}: run the warmup step first")
        target = out / f"eval_warmup_{name}.json"
        with target.open("w") as f:
            print(
                "$",
                shlex.join(["robostriker", "eval", "warmup", str(run_dir), "--bouts", str(bouts), "--json"]),
            )
            subprocess.run(
                [*RS, "eval", "warmup", str(run_dir), "--bouts", str(bouts), "--json"], stdout=f, check=True
            )
        results[name] = json.loads(target.read_text())
    ok = True
    print(f"\n{'figure':>16}  {'latent':>8}  {'29-DoF':>8}  goal (latent)")
    for key in ("no_fall", "hit_efficiency", "engagement_rate", "bos", "torque_smoothness", "mean_bout_s"):
        goal = WARMUP_GOALS.get(key)
        met = goal is None or results["latent"][key] >= goal
        ok &= met
        mark = "" if goal is None else f">= {goal}  {'ok' if met else 'MISSED'}"
        print(f"{key:>16}  {results['latent'][key]:8.3f}  {results['joint'][key]:8.3f}  {mark}")
    print("\nall goals met" if ok else "\nsome goals missed")
    return 0 if ok else 1


def selfplay(out: Path, minutes: float, algos: list[str]) -> None:
    for algo in algos:
        warm = out / "warmup" / ("joint" if algo == "joint-space" else "latent")
        if not (warm / "config.json").exists():
            sys.exit(f"error: no warm-up run at {warm}: run the warmup step first")
        train("selfplay", warm, out / "selfplay" / algo, minutes, ["--algo", algo])


def tournament(out: Path, bouts: int) -> int:
    entrants = [out / "selfplay" / a for a in ALGOS if (out / "selfplay" / a / "config.json").exists()]
    entrants.append(out / "warmup" / "latent")
    if len(entrants) < 2:
        sys.exit("error: fewer than two entrants: run the warmup and selfplay steps first")
    target = out / "tournament"
    run([*RS, "tournament", *map(str, entrants), "-o", str(target), "--bouts", str(bouts)])
    print((target / "winrate.md").read_text())
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    w = sub.add_parser("warmup")
    w.add_argument("--skills", type=Path, required=True, help="a `robostriker export skills` folder")
    w.add_argument("--out", type=Path, required=True)
    w.add_argument("--minutes", type=float, default=119.0)
    w.add_argument(
        "--policies",
        nargs="+",
        default=["latent", "joint"],
        choices=["latent", "joint"],
        help="which warm-up runs to train or continue (latent: the residual latent policy; joint: 29-DoF)",
    )
    e = sub.add_parser("evaluate")
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--bouts", type=int, default=20)
    s = sub.add_parser("selfplay")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--minutes", type=float, default=30.0)
    s.add_argument("--algos", nargs="+", default=ALGOS, choices=ALGOS)
    t = sub.add_parser("tournament")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--bouts", type=int, default=20)
    args = parser.parse_args()
    if args.step in ("warmup", "selfplay") and (
        shutil.which("taskset") is None or shutil.which("timeout") is None
    ):
        sys.exit("error: this step needs taskset and timeout (util-linux, coreutils)")
    if args.step == "warmup":
        warmup(args.skills, args.out, args.minutes, args.policies)
        return 0
    if args.step == "evaluate":
        return evaluate(args.out, args.bouts)
    if args.step == "selfplay":
        selfplay(args.out, args.minutes, args.algos)
        return 0
    return tournament(args.out, args.bouts)


if __name__ == "__main__":
    sys.exit(main())
