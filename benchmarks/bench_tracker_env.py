"""Benchmark the tracking environment against raw ``mj_step`` of the same model, on one core, in one run.

Two figures for the same N robots, the same model and the same actions:

- **raw**: plain ``mujoco.mj_step(model, data, 4)`` of the tracking model on exactly the states and
  controls the environment stepped: every environment's physics state is recorded before each control
  step, and the raw loop sets it (untimed) and times the ``mj_step`` call alone. This is the physics of
  the same work, contacts included, and nothing else.
- **env**: :class:`~robostriker.skills.tracker.env.TrackingEnv` stepping the same batch: physics, kinematics
  refresh, contacts, reward, terminations, adaptive sampling, resets and both observation groups.

Both use one thread, and each is timed twice: wall-clock time, and the thread's CPU time
(``time.thread_time``), which other processes on a busy machine do not inflate. The actions are the
reference joint angles mapped through the action scale
(a feed-forward "policy" that keeps the robots up for a while, then lets them fall and reset), computed
outside the timed region. The goal is env steps/s at least 70% of raw steps/s.

The clip is the project's own sample, retargeted into a temporary library (or any library release).

Usage::

    taskset -c 0 python benchmarks/bench_tracker_env.py [--envs 64] [--steps 400] [--library DIR --version V]
"""

from __future__ import annotations

import argparse
import logging
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch

from robostriker.retarget.library.store import init_library
from robostriker.skills.tracker.env import TrackingEnv, TrackingEnvConfig
from robostriker.skills.tracker.randomization import DomainRandomizationConfig
from robostriker.skills.tracker.reference import ReferenceMotion
from robostriker.skills.tracker.sim import DECIMATION, tracking_model
from robostriker.skills.tracker.tracking import pd_targets

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "data" / "samples" / "boxing_sample.bvh"


def sample_library(folder: Path) -> tuple[Path, str]:
    """Retarget the shipped sample into a library release (the toolkit's own command line)."""
    out = folder / "rt"
    subprocess.run(
        [sys.executable, "-m", "robostriker.cli.main", "retarget", str(SAMPLE), "-o", str(out)],
        check=True,
        capture_output=True,
    )
    lib = init_library(folder / "lib")
    lib.add([out / "boxing_sample.npz"], tags=["strike"], validate=False)
    lib.release("v0.1.0", "benchmark sample")
    return folder / "lib", "v0.1.0"


def feed_forward(env: TrackingEnv) -> np.ndarray:
    """Actions that send each joint to its next reference angle."""
    ref = env.reference.state(env.clip, np.minimum(env.frame + 1, env.reference.lengths[env.clip] - 1))
    cfg = env.env_cfg.action
    return (ref.joint_pos - np.asarray(cfg.default_joint_pos)) / np.asarray(cfg.action_scale)


def bench_env(
    reference: ReferenceMotion, *, envs: int, steps: int
) -> tuple[tuple[float, float], list[np.ndarray]]:
    """Env steps/s (wall, CPU), and the physics states and controls it stepped (for the raw loop)."""
    cfg = TrackingEnvConfig(num_envs=envs, threads=1, randomization=DomainRandomizationConfig(enabled=False))
    env = TrackingEnv(reference, cfg)
    records = []
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(env.sim.base_model, spec)
    wall = cpu = 0.0
    try:
        for _ in range(steps):
            a = feed_forward(env)
            states = np.zeros((envs, size))
            for i, (m, d) in enumerate(zip(env.sim.models, env.sim.datas, strict=True)):
                mujoco.mj_getState(m, d, states[i], spec)
            records.append((states, pd_targets(a.astype(np.float32).astype(np.float64), env.env_cfg.action)))
            t = torch.from_numpy(a.astype(np.float32))
            t0, c0 = time.perf_counter(), time.thread_time()
            env.step(t)
            wall += time.perf_counter() - t0
            cpu += time.thread_time() - c0
    finally:
        env.close()
    return (envs * steps / wall, envs * steps / cpu), records


def bench_raw(records: list[tuple[np.ndarray, np.ndarray]]) -> tuple[float, float]:
    """Raw ``mj_step`` steps/s (wall, CPU) of the tracking model on the recorded states and controls."""
    model = tracking_model()
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    wall = cpu = 0.0
    n = 0
    for states, ctrl in records:
        for i in range(len(states)):
            mujoco.mj_setState(model, data, states[i], spec)
            data.ctrl[:] = ctrl[i]
            t0, c0 = time.perf_counter(), time.thread_time()
            mujoco.mj_step(model, data, DECIMATION)
            wall += time.perf_counter() - t0
            cpu += time.thread_time() - c0
            n += 1
    return n / wall, n / cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--library", type=Path)
    parser.add_argument("--version", default="v0.1.0")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        lib, version = (args.library, args.version) if args.library else sample_library(Path(tmp))
        reference = ReferenceMotion.from_library(lib, version=version)
    print(
        f"clips: {', '.join(reference.names)}; {args.envs} envs x {args.steps} control steps, "
        f"{DECIMATION} physics steps each, one thread"
    )
    env_rates, raw_rates = [], []
    for _ in range(args.repeats):
        env_rate, records = bench_env(reference, envs=args.envs, steps=args.steps)
        raw_rate = bench_raw(records)
        env_rates.append(env_rate)
        raw_rates.append(raw_rate)
        print(
            f"  wall: env {env_rate[0]:7.0f} raw {raw_rate[0]:7.0f} steps/s "
            f"ratio {env_rate[0] / raw_rate[0]:.2f}   cpu: env {env_rate[1]:7.0f} raw {raw_rate[1]:7.0f} "
            f"steps/s ratio {env_rate[1] / raw_rate[1]:.2f}"
        )
    for k, name in ((0, "wall"), (1, "cpu")):
        env_best = max(r[k] for r in env_rates)
        raw_best = max(r[k] for r in raw_rates)
        print(
            f"best of {args.repeats} ({name}): env {env_best:.0f} control steps/s per core, raw mj_step "
            f"{raw_best:.0f}, ratio {env_best / raw_best:.2f} (goal >= 0.70)"
        )


if __name__ == "__main__":
    main()
