"""Benchmark the G1 retargeter on the real clips in ``../shared/mocap`` against the goals of issue 3.

For every clip it prints the quality metrics of the retargeted robot clip (the same ones as the
``.report.json`` of ``robostriker retarget``) next to the goal each must meet, the IK rate, and the
self-penetration and ground penetration of the IK solution itself at the source rate (before the
smoothing and resampling of :mod:`robostriker.retarget.post`), which tells a limit that the IK missed
from one that post-processing broke.

Then:

- **Trim invariance.** Every clip longer than ``--trim + 4`` seconds is retargeted again without its
  first ``--trim`` seconds; the frames more than ``--settle`` seconds after the cut must agree with the
  full clip's within 1 mm (every body position) and 0.01 rad (every joint).
- **Smoothness.** Per clip, by one metric for every tool (:mod:`robostriker.retarget.smoothness`):
  p99 of |plain second difference| of the joint angles, the chatter share (consecutive second
  differences of opposite sign, both above 200 rad/s^2), the longest chatter run, spike frames (a joint
  over 500 rad/s^2), the peak joint speed and the frames with a joint at its velocity limit.
- **GMR side by side** (``--gmr DIR``, a checkout of GMR made outside this repository, never committed):
  GMR's own 120 Hz Xsens boxing clip is retargeted by GMR (its ``scripts/xsens_bvh_to_robot.py``, run
  headless by a wrapper that replaces its viewer with a do-nothing stub; ``--gmr-python`` names the
  interpreter of GMR's environment) and by ``robostriker retarget --fps 120``, both timed on one core,
  and both outputs are scored by the same smoothness metric.
- **Speed.** The whole ``robostriker retarget`` command (start-up, parsing, IK, post-processing, files)
  runs on ``--command-clip`` at its source rate, pinned to one core where ``taskset`` exists; it prints
  the wall time and frames/s. GMR needs about 21 s for a 4249-frame 120 Hz clip on this machine type.

Timings on a shared machine are noisy: the CPU-time columns are closer to what an idle core does.

Usage::

    python benchmarks/bench_retarget.py [--clips DIR] [--only NAME ...] [--trim S] [--no-command]
        [--gmr DIR [--gmr-python PYTHON]]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from robostriker.mocap.load import SUPPORTED_EXTENSIONS, load_motion
from robostriker.mocap.ops import drop_rest_pose
from robostriker.retarget.config import load_config
from robostriker.retarget.ik.human import HumanInput, human_input_from_clip
from robostriker.retarget.ik.pipeline import FLOOR_GEOM, RetargetResult, retarget_human, velocity_limits
from robostriker.retarget.robot import g1_model
from robostriker.retarget.robot.g1_constants import JOINT_NAMES
from robostriker.retarget.smoothness import Smoothness, joint_smoothness

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "mocap"
DEFAULT_COMMAND_CLIP = DEFAULT_CLIPS / "cmu" / "cmu_01_01_120hz.bvh"

#: (metric, goal, test) of issue 3's "done when", per clip.
GOALS: tuple[tuple[str, str, Any], ...] = (
    ("ground_penetration_m", "<= 5 mm", lambda v: v <= 0.005),
    ("stance_sole_height_median_m", "|.| <= 1 cm", lambda v: abs(v) <= 0.01),
    ("stance_skating_mean_mps", "<= 5 mm/s", lambda v: v <= 0.005),
    ("joint_limit_violation_frames", "0", lambda v: v == 0),
    ("peak_joint_velocity_ratio", "<= 1", lambda v: v <= 1.0 + 1e-6),
    ("self_penetration_max_m", "<= 5 mm", lambda v: v <= 0.005),
    ("fist_error_median_m", "<= 3 cm", lambda v: v <= 0.03),
)

#: GMR's own Xsens boxing take, inside a GMR checkout.
GMR_CLIP = Path("assets/xsens_bvh_test/251021_04_boxing_120Hz_cm_3DsMax.bvh")

#: Runs a GMR script with its viewer (and the Qt curve editor it imports) replaced by do-nothing stubs:
#: GMR's viewer is also what throttles it to real time, so this runs it headless and unthrottled.
GMR_WRAPPER = """
import runpy, sys, types
class _Anything:
    def __init__(self, *a, **k): pass
    def __getattr__(self, name): return _Anything()
    def __call__(self, *a, **k): return _Anything()
def _attr(name):
    if name.startswith("__"): raise AttributeError(name)
    return _Anything
for name in ("PyQt6", "PyQt6.QtWidgets", "PyQt6.QtCore", "PyQt6.QtGui", "matplotlib.backends.backend_qtagg"):
    mod = types.ModuleType(name); mod.__getattr__ = _attr; sys.modules[name] = mod
import general_motion_retargeting as gmr
class _NoViewer:
    def __init__(self, *a, **k): pass
    def step(self, *a, **k): pass
    def close(self): pass
gmr.RobotMotionViewer = _NoViewer
script, *args = sys.argv[1:]
sys.argv = [script, *args]
runpy.run_path(script, run_name="__main__")
"""

#: Trimmed and full clip must agree this well on frames far from the cut [m], [rad].
TRIM_POS_TOL = 1e-3
TRIM_JOINT_TOL = 1e-2


@dataclass(frozen=True)
class ClipRun:
    name: str
    human: HumanInput
    result: RetargetResult
    cpu_s: float
    family: str


def trimmed(human: HumanInput, start: int) -> HumanInput:
    """The clip without its first ``start`` frames."""
    contacts = None if human.foot_contacts is None else human.foot_contacts[start:]
    return replace(human, pos_w={k: v[start:] for k, v in human.pos_w.items()}, foot_contacts=contacts)


def source_rate_penetration(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[float, float]:
    """(deepest self-penetration, deepest geom below the floor) of a trajectory, frame by frame [m]."""
    data = mujoco.MjData(model)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    self_depth = floor_depth = 0.0
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for c in data.contact[: data.ncon]:
            if c.geom1 == floor or c.geom2 == floor:
                floor_depth = max(floor_depth, -c.dist)
            else:
                self_depth = max(self_depth, -c.dist)
    return self_depth, floor_depth


def body_positions(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """(T, nbody, 3) world body positions [m]."""
    data = mujoco.MjData(model)
    out = np.empty((len(qpos), model.nbody, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[t] = data.xpos
    return out


def run_clip(path: Path, name: str) -> ClipRun:
    clip = load_motion(path)
    # As `robostriker retarget` does: a rest pose written before the take is dropped.
    clip = dataclasses.replace(clip, motion=drop_rest_pose(clip.motion)[0])
    config = load_config(family=clip.skeleton_map.family)
    # As `robostriker retarget` does: the human motion is resampled to the output rate before the IK.
    human = human_input_from_clip(clip, fps=config.post.fps, resample_method=config.post.resample)
    start = time.process_time()
    result = retarget_human(human, config=config)
    return ClipRun(name, human, result, time.process_time() - start, clip.skeleton_map.family)


def quality_table(runs: list[ClipRun], model: mujoco.MjModel) -> tuple[Table, int]:
    table = Table(
        title="Retargeting quality per clip (output clip; the last two columns: IK at the source rate)"
    )
    for col in ("clip", "frames", "IK [frames/s]", "it/frame", "CPU [s]"):
        table.add_column(col, justify="right" if col != "clip" else "left")
    for _, goal, _ in GOALS:
        table.add_column(goal, justify="right")
    table.add_column("IK self-pen [mm]", justify="right")
    table.add_column("IK floor-pen [mm]", justify="right")
    for col in SMOOTH_COLUMNS:
        table.add_column(col, justify="right")
    failures = 0
    for run in runs:
        m = run.result.metrics
        cells = [
            run.name,
            f"{run.human.num_frames} @ {run.human.fps:g} Hz",
            f"{m['ik_frames_per_s']:.0f}",
            f"{m['ik_iterations_mean']:.2f}",
            f"{run.cpu_s:.2f}",
        ]
        for key, _, ok in GOALS:
            value = m[key]
            passed = bool(ok(value))
            failures += not passed
            text = f"{value * 1000:.1f}" if key.endswith(("_m", "_mps")) else f"{value:.3g}"
            cells.append(text if passed else f"[red]{text}[/red]")
        self_pen, floor_pen = source_rate_penetration(model, run.result.qpos_source_rate)
        cells += [f"{self_pen * 1000:.1f}", f"{floor_pen * 1000:.1f}"]
        cells += smooth_cells(clip_smoothness(run.result.clip.joint_pos, run.result.clip.fps))
        table.add_row(*cells)
    return table, failures


#: Smoothness columns of both tables: p99 |a| [rad/s^2], chatter [% of entries], longest chatter run
#: [s], spike frames [%], peak |v| [rad/s], frames with a joint at its velocity limit.
SMOOTH_COLUMNS = ("p99|a|", "chatter %", "run [s]", "a>500 %", "peak|v|", "at v-lim")


def clip_smoothness(joint_pos: np.ndarray, fps: float) -> Smoothness | None:
    """The smoothness figures, or None for a clip too short to have any (fewer than 4 frames)."""
    if len(joint_pos) < 4:
        return None
    limits = velocity_limits()
    return joint_smoothness(joint_pos, fps=fps, velocity_limits=[limits[n] for n in JOINT_NAMES])


def smooth_cells(s: Smoothness | None) -> list[str]:
    if s is None:
        return ["-"] * len(SMOOTH_COLUMNS)
    return [
        f"{s.p99_acceleration:.0f}",
        f"{100 * s.chatter_fraction:.2f}",
        f"{s.chatter_run_s:.3f}",
        f"{100 * s.spike_frames:.1f}",
        f"{s.peak_velocity:.1f}",
        str(s.frames_at_velocity_limit),
    ]


def timed_run(cmd: list[str], **kwargs: Any) -> tuple[subprocess.CompletedProcess[str], float]:
    """Run a command to its end, capturing its output: (the finished process, wall time [s])."""
    start = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, **kwargs)
    return proc, time.perf_counter() - start


def gmr_side_by_side(gmr_dir: Path, gmr_python: str, console: Console) -> None:
    """Retarget GMR's own Xsens boxing clip with GMR and with robostriker at 120 Hz, one core each, and
    score both by the same smoothness metric."""
    clip = gmr_dir / GMR_CLIP
    if not clip.is_file():
        console.print(f"[red]--gmr: no {GMR_CLIP} under {gmr_dir}[/red]")
        return
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    exe = shutil.which("robostriker") or str(Path(sys.executable).parent / "robostriker")
    table = Table(title=f"GMR against robostriker on {clip.name} (120 Hz, one core, same metric)")
    for col in ("tool", "frames", "wall [s]", *SMOOTH_COLUMNS):
        table.add_column(col, justify="right" if col != "tool" else "left")
    with tempfile.TemporaryDirectory() as tmp:
        wrapper = Path(tmp) / "run_gmr_headless.py"
        wrapper.write_text(GMR_WRAPPER)
        out_pkl = Path(tmp) / "gmr.pkl"
        cmd = [*pin, gmr_python, str(wrapper), "scripts/xsens_bvh_to_robot.py", "--robot", "unitree_g1"]
        cmd += ["--scale", "0.01", "--reset_to_zero", "--bvh_format", "3DSM", "--bvh_file", str(clip)]
        cmd += ["--save_path", str(out_pkl)]
        env = {**os.environ, "PYTHONPATH": str(gmr_dir)}
        proc, gmr_wall = timed_run(cmd, cwd=gmr_dir, env=env)
        if proc.returncode != 0 or not out_pkl.is_file():
            console.print(f"[red]GMR failed ({proc.returncode}):[/red] {escape(proc.stderr.strip()[-2000:])}")
            return
        with out_pkl.open("rb") as f:
            gmr_q = np.asarray(pickle.load(f)["dof_pos"], dtype=np.float64)
        ours_out = Path(tmp) / "ours"
        cmd = [*pin, exe, "retarget", str(clip), "-o", str(ours_out), "--fps", "120", "--force"]
        proc, ours_wall = timed_run(cmd)
        if proc.returncode != 0:
            console.print(f"[red]robostriker failed ({proc.returncode}):[/red] {escape(proc.stderr[-2000:])}")
            return
        ours = np.load(next(ours_out.glob("*.npz")))
        ours_q = np.asarray(ours["joint_pos"], dtype=np.float64)
    # GMR stores the G1's 29 joints in the official order, as robostriker does.
    table.add_row("GMR", str(len(gmr_q)), f"{gmr_wall:.1f}", *smooth_cells(clip_smoothness(gmr_q, 120.0)))
    table.add_row(
        "robostriker", str(len(ours_q)), f"{ours_wall:.1f}", *smooth_cells(clip_smoothness(ours_q, 120.0))
    )
    console.print(table)
    console.print(f"speed: robostriker {gmr_wall / ours_wall:.1f}x GMR (whole commands, start-up included)")


def goals_legend() -> str:
    """Which metric each goal column shows, and its unit."""
    units = {"_mps": "mm/s", "_m": "mm"}
    parts = []
    for key, goal, _ in GOALS:
        unit = next((u for suffix, u in units.items() if key.endswith(suffix)), "")
        parts.append(f"{goal}: {key}" + (f" ({unit})" if unit else ""))
    return "columns: " + "; ".join(parts)


def trim_check(
    run: ClipRun, path: Path, model: mujoco.MjModel, *, trim: float, settle: float
) -> tuple[float, float]:
    """(max body position difference [m], max joint difference [rad]) between the full clip and the clip
    trimmed by ``trim`` seconds, on the frames more than ``settle`` seconds after the cut."""
    cut = round(trim * run.human.fps)
    clip = load_motion(path)
    config = load_config(family=clip.skeleton_map.family)
    short = retarget_human(trimmed(run.human, cut), config=config)
    first = round(settle * run.human.fps)
    full_q = run.result.qpos_source_rate[cut + first :]
    short_q = short.qpos_source_rate[first:]
    pos = np.abs(body_positions(model, full_q) - body_positions(model, short_q)).max()
    joints = np.abs(full_q[:, 7:] - short_q[:, 7:]).max()
    return float(pos), float(joints)


def time_command(clip: Path, console: Console) -> None:
    """Time ``robostriker retarget CLIP --fps <source rate>`` end to end."""
    exe = shutil.which("robostriker") or str(Path(sys.executable).parent / "robostriker")
    fps = load_motion(clip).motion.fps
    frames = load_motion(clip).motion.num_frames
    with tempfile.TemporaryDirectory() as out:
        cmd = [exe, "retarget", str(clip), "-o", out, "--fps", f"{fps:g}", "--force"]
        if shutil.which("taskset"):
            cmd = ["taskset", "-c", "0", *cmd]
        proc, wall = timed_run(cmd)
    if proc.returncode != 0:
        console.print(f"[red]command failed ({proc.returncode}):[/red] {proc.stderr.strip()[-2000:]}")
        return
    console.print(
        f"whole command on {clip.name} ({frames} frames at {fps:g} Hz, --fps {fps:g}, one core): "
        f"{wall:.2f} s wall, {frames / wall:.0f} frames/s (GMR: about 21 s for 4249 frames at 120 Hz, "
        f"{4249 / 21:.0f} frames/s)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="folder of .bvh / .mvnx clips")
    parser.add_argument("--only", nargs="*", default=None, help="clip file names (stems) to run")
    parser.add_argument(
        "--trim", type=float, default=3.0, help="seconds cut from the start for the trim check"
    )
    parser.add_argument(
        "--settle", type=float, default=3.5, help="seconds after the cut left out of the comparison"
    )
    parser.add_argument(
        "--command-clip", type=Path, default=DEFAULT_COMMAND_CLIP, help="clip for the command timing"
    )
    parser.add_argument("--no-command", action="store_true", help="skip timing the whole command")
    parser.add_argument(
        "--gmr", type=Path, default=None, help="a GMR checkout (outside this repository): run it side by side"
    )
    parser.add_argument(
        "--gmr-python", default=sys.executable, help="Python of GMR's environment (default: this one)"
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    console = Console(width=240)
    if not args.clips.is_dir():
        console.print(f"no clips at {args.clips}: the third-party clips are on development machines only")
        if args.gmr is not None:
            gmr_side_by_side(args.gmr.resolve(), args.gmr_python, console)
        return 0
    files = sorted(p for p in args.clips.rglob("*") if p.suffix.lower() in SUPPORTED_EXTENSIONS)
    if args.only:
        files = [p for p in files if p.stem in args.only or p.name in args.only]
    model = g1_model.load_model(scene=True)
    runs: list[tuple[Path, ClipRun]] = []
    for path in files:
        try:
            runs.append((path, run_clip(path, str(path.relative_to(args.clips)))))
        except Exception as exc:  # One clip that cannot be read must not hide the others' figures.
            console.print(f"[red]{path.name}: {type(exc).__name__}: {exc}[/red]")
    table, failures = quality_table([r for _, r in runs], model)
    console.print(table)
    console.print(escape(goals_legend()))
    trim_table = Table(
        title=f"Trim invariance: first {args.trim:g} s cut, frames {args.settle:g} s after the cut"
    )
    for col in ("clip", "body position [mm]", "joint [rad]", "ok"):
        trim_table.add_column(col)
    for path, run in runs:
        if run.human.num_frames / run.human.fps < args.trim + args.settle + 2.0:
            continue
        pos, joints = trim_check(run, path, model, trim=args.trim, settle=args.settle)
        ok = pos <= TRIM_POS_TOL and joints <= TRIM_JOINT_TOL
        failures += not ok
        trim_table.add_row(run.name, f"{pos * 1000:.3f}", f"{joints:.4f}", "yes" if ok else "[red]no[/red]")
    console.print(trim_table)
    if args.gmr is not None:
        gmr_side_by_side(args.gmr.resolve(), args.gmr_python, console)
    if not args.no_command and args.command_clip.is_file():
        time_command(args.command_clip, console)
    console.print(f"{failures} goal(s) missed" if failures else "every goal met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
