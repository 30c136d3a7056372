"""The Stage II benchmark: a three-clip release, one tracker per clip as teachers, then the latent skill
student of each latent family, evaluated against the issue's goals. Every step is a plain ``robostriker``
command, printed before it runs, and each long step continues where it stopped (``--resume``).

1. ``prepare``: retarget three clips of ``../shared/mocap`` at 50 Hz and release them as ``v1.0.0`` of
   ``OUT/lib``: Bandai's ``walk_normal_001`` (tag ``move``), ``punch_normal_001`` with the balance pass
   (``strike``; ``--punch-clip`` reuses an existing retarget, so that a tracker already trained on it
   covers it: teachers are matched to clips by content id), and the stretch 3-12 s of the assimp boxing
   take (warm-up footwork and punches, ``move+strike``); then add the default pose held for 10 s
   (``robostriker robot stand``, tag ``stand``) and release all four as ``v1.1.0``, the release the
   students learn;
2. ``teachers``: ``train tracker`` on each clip alone, ``--minutes`` of wall time each (the README's
   tracker settings), pinned to two cores; ``--teacher CLIP=RUN`` takes an existing run for a clip instead;
3. ``students``: ``train distill`` from those teachers for each ``--kinds`` entry, then ``eval distill``
   and ``plot latents``, and a summary against the goals: per clip, student success within 5 points of
   the teacher's and body error within 1 cm; from the prior alone, >= 90% of episodes up for 10 s from
   standing with BOS >= 0.9; at least 8 of the 32 dimensions carrying information.

Usage::

    python benchmarks/bench_distill.py prepare --out OUT [--punch-clip NPZ]
    python benchmarks/bench_distill.py teachers --out OUT [--minutes 119] [--iterations 5000]
        [--teacher punch_normal_001=RUN]
    python benchmarks/bench_distill.py students --out OUT [--iterations 1500]
        [--kinds gaussian power-spherical]
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MOCAP = REPO.parent / "shared" / "mocap"
RS = [sys.executable, "-m", "robostriker.cli.main"]

#: name -> (source, tag, extra retarget flags).
CLIPS = {
    "walk_normal_001": (MOCAP / "bandai" / "walk_normal_001.bvh", "move", []),
    "punch_normal_001": (MOCAP / "bandai" / "punch_normal_001.bvh", "strike", ["--balance"]),
    "boxing_toes_100hz": (
        MOCAP / "boxing" / "boxing_toes_100hz.bvh",
        "move+strike",
        ["--start", "3", "--end", "12"],
    ),
    # No source: `robostriker robot stand` writes the default pose held for 10 s, the quiet stance that
    # the prior-only runs start from and that no mocap clip holds.
    "stand": (None, "stand", []),
}
VERSION = "v1.1.0"
RELEASES = {
    "v1.0.0": ("walk_normal_001", "punch_normal_001", "boxing_toes_100hz"),
    "v1.1.0": tuple(CLIPS),
}
#: Wall-time caps of teachers that need less than ``--minutes`` [min]: a held pose trains quickly.
TEACHER_MINUTES = {"stand": 15.0}
TRACKER_FLAGS = [
    "--envs", "128", "--save-every", "25", "--seed", "0", "--no-randomize", "--torch-threads", "1",
    "--hidden-dims", "256", "128", "64", "--reward-sigma", "root_pos=0.1",
]  # fmt: skip


def run(cmd: list[str], *, check: bool = True, prefix: list[str] | None = None) -> int:
    shown = [*(prefix or []), "robostriker", *cmd[len(RS) :]] if cmd[: len(RS)] == RS else cmd
    print("$", shlex.join(shown), flush=True)
    return subprocess.run([*(prefix or []), *cmd], check=check).returncode


def prepare(out: Path, punch_clip: Path | None) -> None:
    missing = [str(src) for src, _, _ in CLIPS.values() if src is not None and not src.is_file()]
    if missing:
        sys.exit(
            f"error: development clips not found: {', '.join(missing)} (only development machines have them)"
        )
    rt = out / "rt"
    lib = out / "lib"
    if not (lib / "manifest.json").exists():
        run([*RS, "library", "init", str(lib)])
    # Each step is skipped where an earlier run of `prepare` did it, so a library released with fewer
    # clips grows a release (and keeps the teachers trained on its clips).
    manifest = json.loads((lib / "manifest.json").read_text())
    for version, names in RELEASES.items():
        for name in names:
            if name in manifest.get("clips", {}):
                continue
            src, tag, flags = CLIPS[name]
            if name == "punch_normal_001" and punch_clip is not None:
                path = punch_clip
            elif src is None:
                run([*RS, "robot", "stand", "g1", "-o", str(rt), "--seconds", "10", "--fps", "50"])
                path = rt / "stand.npz"
            else:
                run([*RS, "retarget", str(src), "-o", str(rt), "--fps", "50", *flags])
                path = rt / f"{name}.npz"
            run([*RS, "library", "add", str(lib), str(path), "--tag", tag])
        if not (lib / "releases" / f"{version}.json").exists():
            run(
                [
                    *RS,
                    "library",
                    "release",
                    str(lib),
                    version,
                    "-m",
                    f"Stage II benchmark: {', '.join(names)}",
                ]
            )
        manifest = json.loads((lib / "manifest.json").read_text())


def teachers(out: Path, minutes: float, iterations: int, given: dict[str, Path]) -> None:
    for name in CLIPS:
        if name in given:
            print(f"# {name}: teacher {given[name]} (given)")
            continue
        run_dir = out / "teachers" / name
        budget = ["timeout", "-s", "TERM", f"{min(minutes, TEACHER_MINUTES.get(name, minutes))}m"]
        budget += ["taskset", "-c", "0,1"]
        if (run_dir / "config.json").exists():
            cmd = [*RS, "train", "tracker", "--resume", str(run_dir)]
        else:
            cmd = [*RS, "train", "tracker", str(out / "lib"), "--version", VERSION, "--clips", name]
            cmd += ["-o", str(run_dir), "--iterations", str(iterations), *TRACKER_FLAGS]
        run(cmd, check=False, prefix=budget)
    (out / "teachers.json").write_text(
        json.dumps({n: str(given.get(n, out / "teachers" / n)) for n in CLIPS}, indent=2) + "\n"
    )


def students(out: Path, iterations: int, kinds: list[str], envs: int) -> int:
    table = json.loads((out / "teachers.json").read_text())
    results = {}
    for kind in kinds:
        run_dir = out / "students" / kind
        if (run_dir / "config.json").exists():
            cmd = [*RS, "train", "distill", "--resume", str(run_dir), "--iterations", str(iterations)]
        else:
            cmd = [
                *RS,
                "train",
                "distill",
                str(out / "lib"),
                "--version",
                VERSION,
                "--teacher",
                *table.values(),
            ]
            cmd += [
                "-o",
                str(run_dir),
                "--iterations",
                str(iterations),
                "--envs",
                str(envs),
                "--latent",
                kind,
            ]
        if run(cmd, check=False, prefix=["taskset", "-c", "0,1"]) != 0:
            sys.exit(f"error: training the {kind} student failed (above); nothing evaluated")
        evaluation = run_dir / "eval.json"
        with open(evaluation, "w") as f:
            print("$", shlex.join(["robostriker", "eval", "distill", str(run_dir), "--json"]), flush=True)
            subprocess.run([*RS, "eval", "distill", str(run_dir), "--json"], check=True, stdout=f)
        run([*RS, "plot", "latents", str(run_dir), "-o", str(run_dir / "latents.png")])
        results[kind] = json.loads(evaluation.read_text())
    return summary(results)


def summary(results: dict[str, dict]) -> int:
    ok = True
    for kind, r in results.items():
        print(f"\n== {kind}: {r['checkpoint']}")
        for c in r["clips"]:
            s, t = c["student"], c["teacher"]
            gap = 100 * (t["success_rate"] - s["success_rate"])
            err = 100 * (s["body_pos_error_w"] - t["body_pos_error_w"])
            good = gap <= 5 and err <= 1
            ok &= good
            print(
                f"{c['name']:>20}: success {s['success_rate']:.1%} (teacher {t['success_rate']:.1%}), "
                f"body error {100 * s['body_pos_error_w']:.1f} cm "
                f"(teacher {100 * t['body_pos_error_w']:.1f} cm)  {'ok' if good else 'MISSED'}"
            )
        u = r["usage"]
        used = u["active_dims"] >= 8
        ok &= used
        print(
            f"latent usage: {u['active_dims']} of {len(u['variance'])} dimensions carry information, "
            f"participation ratio {u['participation_ratio']:.1f}  {'ok' if used else 'MISSED'}"
        )
        for p in r["prior"]:
            good = p["stayed_up"] >= 0.9 and p["bos"] >= 0.9
            if p["start"] == "standing":
                ok &= good
            print(
                f"prior only from {p['start']}: {p['stayed_up']:.0%} up for the whole episode, "
                f"BOS {p['bos']:.3f}"
                + (f"  {'ok' if good else 'MISSED'}" if p["start"] == "standing" else "")
            )
    print("\nall goals met" if ok else "\nsome goals missed")
    return 0 if ok else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    p = sub.add_parser("prepare")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--punch-clip", type=Path, default=None)
    t = sub.add_parser("teachers")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--minutes", type=float, default=119.0)
    t.add_argument("--iterations", type=int, default=5000, help="iterations of each new teacher run")
    t.add_argument("--teacher", nargs="*", default=[], help="CLIP=RUN: an existing tracker run for a clip")
    s = sub.add_parser("students")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--iterations", type=int, default=1500)
    s.add_argument("--envs", type=int, default=128)
    s.add_argument("--kinds", nargs="+", default=["gaussian", "power-spherical"])
    args = parser.parse_args()
    if shutil.which("taskset") is None or shutil.which("timeout") is None:
        sys.exit("error: this benchmark needs taskset and timeout (util-linux, coreutils)")
    if args.step == "prepare":
        prepare(args.out, args.punch_clip)
        return 0
    if args.step == "teachers":
        given = {}
        for pair in args.teacher:
            name, sep, path = pair.partition("=")
            if not sep or name not in CLIPS:
                sys.exit(
                    f"error: --teacher: expected CLIP=RUN with CLIP one of {', '.join(CLIPS)}, got {pair!r}"
                )
            given[name] = Path(path)
        teachers(args.out, args.minutes, args.iterations, given)
        return 0
    return students(args.out, args.iterations, args.kinds, args.envs)


if __name__ == "__main__":
    sys.exit(main())
