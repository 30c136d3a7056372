"""Arena speed against raw MuJoCo on the same machine, in one run, on one core.

Two figures for the same N two-robot arenas, the same start states and the same number of control steps
(4 physics steps each):

- **raw**: ``mj_step(model, data, 4)`` over the arenas' ``MjData`` in a plain loop, controls held at the
  standing pose;
- **arena**: a full control step of :class:`~robostriker.strategy.arena.arena.Arena` as a trainer runs it:
  both robots' codes through the Stage II decoder (a model of the default shape, weights as
  initialised: its speed does not depend on them), the physics, the gathered state with the strike forces
  and floor contacts, both robots' observations (proprioception and ``s_goal``) and both robots' task
  reward, with ended bouts restarted.

The ratio arena / raw is the share of raw physics speed left after everything else (goal: at least 0.6).

Usage::

    python benchmarks/bench_arena.py [--arenas 32] [--steps 200]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np
import torch

from robostriker.skills.latent.model import LatentConfig, LatentSkillModel
from robostriker.strategy.arena.arena import PROPRIO_DIM, Arena, ArenaConfig
from robostriker.strategy.warmup.rewards import StrikeState, task_reward


def raw(arena: Arena, steps: int) -> float:
    """Control steps per second of bare ``mj_step`` from the arena's current states."""
    sim = arena.sim
    datas = [mujoco.MjData(sim.model) for _ in sim.datas]
    for d, src in zip(datas, sim.datas, strict=True):
        d.qpos[:], d.qvel[:], d.ctrl[:] = src.qpos, src.qvel, src.ctrl
    start = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            mujoco.mj_step(sim.model, d, 4)
    return len(datas) * steps / (time.perf_counter() - start)


def full(arena: Arena, steps: int) -> float:
    """Control steps per second of the arena with decoding, observations and rewards for both robots."""
    n = arena.cfg.num_arenas
    z = torch.randn(n, 2, 32)
    start = time.perf_counter()
    for _ in range(steps):
        arena.step_latent(z)
        arena.proprio()
        arena.goal()
        s = arena.sim.state
        for k in range(2):
            task_reward(StrikeState.of_robot(s, k))
    return n * steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arenas", type=int, default=32)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)
    torch.manual_seed(0)
    skills = LatentSkillModel(
        encoder_obs_dim=269, proprio_dim=PROPRIO_DIM, num_actions=29, cfg=LatentConfig()
    ).eval()
    arena = Arena(ArenaConfig(num_arenas=args.arenas, threads=1, bout_s=60.0), skills=skills)
    try:
        a = full(arena, args.steps)
        r = raw(arena, args.steps)
    finally:
        arena.close()
    print(f"arenas {args.arenas}, control steps {args.steps} each, one core")
    print(f"raw mj_step:  {r:8.0f} arena control steps/s")
    print(f"full arena:   {a:8.0f} arena control steps/s (both decoders, observations, rewards)")
    print(f"ratio:        {a / r:8.2f}   (goal >= 0.6)")
    print(f"numpy {np.__version__}, mujoco {mujoco.__version__}, torch {torch.__version__}")


if __name__ == "__main__":
    main()
