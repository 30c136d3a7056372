"""The real tracking benchmark: train the Stage I tracker on one dev clip on 2 CPU cores, then evaluate it.

Steps, each a plain ``robostriker`` command (printed before it runs, so the run can be repeated by hand):

1. retarget the clip from ``../shared/mocap`` (default: Bandai's ``punch_normal_001``, 7.4 s) at 50 Hz,
   with the balance pass if ``--balance`` is given;
2. put it in a library and release it as ``v1.0.0``;
3. ``train tracker`` for a wall-clock budget (``timeout``; the newest checkpoint is what counts, and the
   run can be continued with ``--resume``), pinned to two cores with ``taskset``;
4. ``eval tracker`` from random start times (deterministic policy, no randomisation) and
   ``export policy``.

The figures to read: the success rate (goal >= 90%), the mean global body position error (goal < 5 cm),
and ``RUN/learning_curve.png``.

Usage::

    python benchmarks/bench_tracker_train.py [--clip PATH] [--out DIR] [--minutes 105] [--envs 128]
        [--reward-sigma root_pos=0.1] [--mini-batches 1] [--torch-threads 2] [--hidden-dims 256 128 64]
        [--balance] [--iterations 5000]
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIP = REPO.parent / "shared" / "mocap" / "bandai" / "punch_normal_001.bvh"


def run(cmd: list[str], *, check: bool = True) -> int:
    print("$", shlex.join(cmd), flush=True)
    return subprocess.run(cmd, check=check).returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, default=DEFAULT_CLIP)
    parser.add_argument("--out", type=Path, default=Path("out/bench_tracker"))
    parser.add_argument("--minutes", type=float, default=105.0)
    parser.add_argument("--envs", type=int, default=128)
    parser.add_argument("--episodes", type=int, default=256)
    parser.add_argument(
        "--reward-sigma",
        nargs="*",
        default=[],
        help="TERM=SIGMA overrides passed to train tracker (default: the paper's sigmas)",
    )
    parser.add_argument(
        "--mini-batches",
        type=int,
        default=None,
        help="PPO mini-batches per epoch passed to train tracker (default: the toolkit's, 4)",
    )
    parser.add_argument(
        "--torch-threads",
        type=int,
        default=None,
        help="threads of the network updates passed to train tracker (default: the toolkit's, 1); "
        "2 is faster only while nothing else runs on the two cores",
    )
    parser.add_argument(
        "--hidden-dims",
        type=int,
        nargs="+",
        default=None,
        help="actor and critic layer sizes passed to train tracker (default: the toolkit's, 512 256 128)",
    )
    parser.add_argument("--balance", action="store_true", help="retarget with the balance pass (--balance)")
    parser.add_argument(
        "--iterations",
        type=int,
        default=100000,
        help="stop training after this many iterations even if time is left (default: only the time budget)",
    )
    args = parser.parse_args()
    if not args.clip.is_file():
        print(f"skipped: {args.clip} is absent (the dev clips live in ../shared/mocap)")
        return 0
    rs = [sys.executable, "-m", "robostriker.cli.main"]
    out, lib, run_dir = args.out, args.out / "lib", args.out / "run"
    stem = args.clip.stem
    balance = ["--balance"] if args.balance else []
    run([*rs, "retarget", str(args.clip), "-o", str(out / "retarget"), "--fps", "50", *balance])
    run([*rs, "library", "init", str(lib)])
    run(
        [*rs, "library", "add", str(lib), str(out / "retarget" / f"{stem}.npz"), "--tag", "strike"],
        check=False,
    )
    run([*rs, "library", "release", str(lib), "v1.0.0", "-m", "tracker benchmark clip"], check=False)
    train = [
        *rs,
        "train",
        "tracker",
        str(lib),
        "--version",
        "v1.0.0",
        "-o",
        str(run_dir),
        "--envs",
        str(args.envs),
        "--iterations",
        str(args.iterations),
        "--save-every",
        "25",
        "--seed",
        "0",
        "--no-randomize",
        *(["--reward-sigma", *args.reward_sigma] if args.reward_sigma else []),
        *(["--mini-batches", str(args.mini_batches)] if args.mini_batches is not None else []),
        *(["--torch-threads", str(args.torch_threads)] if args.torch_threads is not None else []),
        *(["--hidden-dims", *map(str, args.hidden_dims)] if args.hidden_dims else []),
    ]
    if (run_dir / "config.json").exists():
        train = [*rs, "train", "tracker", "--resume", str(run_dir), "--iterations", str(args.iterations)]
    # timeout ends the run at the budget; exit status 124 is that, not a failure.
    run(["timeout", f"{args.minutes * 60:.0f}", "taskset", "-c", "0,1", *train], check=False)
    run([*rs, "eval", "tracker", str(run_dir), "--episodes", str(args.episodes)])
    run([*rs, "export", "policy", str(run_dir), "-o", str(run_dir / "policy.onnx")])
    print(f"learning curve: {run_dir / 'learning_curve.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
