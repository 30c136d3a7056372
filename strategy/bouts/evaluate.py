"""Evaluation of a warm-up run (``robostriker eval warmup``): bouts against the run's standing opponent,
scored with the boxing metrics of :mod:`~robostriker.strategy.metrics`.

Every arena plays one bout with the policy's mean action, from the run's own start distances and headings
(seeded) and always standing (a run's mid-motion training starts are not the boxing task),
until the learner goes down or leaves the ring, or to the time limit. Reported over all bouts: the share
without a fall, hit efficiency (landed strikes over attempts), engagement rate, base orientation
stability over the steps before a fall, torque smoothness, and the mean bout length. The trajectories can
be kept for rendering (:func:`~robostriker.strategy.bouts.render.render_bout`); recording and counting are
:mod:`~robostriker.strategy.bouts.record`', shared with the tournament.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from robostriker.mocap.errors import InputError
from robostriker.skills.runlog import resolve_checkpoint
from robostriker.strategy.bouts.record import BoutRecord, score
from robostriker.strategy.warmup.train import CHECKPOINT_FORMAT, build, read_config

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class WarmupEval:
    """Attributes:
    run, checkpoint: What was evaluated.
    bouts: Bouts played.
    no_fall: Share of bouts the learner ended on its feet and in the ring.
    hit_efficiency: Landed strikes over attempts (0 without attempts).
    hits, attempts: Their counts.
    engagement_rate: Share of steps in range and facing the opponent.
    bos: Base orientation stability over the steps before a fall.
    torque_smoothness: Mean change of the torque vector between control steps [N m].
    mean_bout_s: Mean bout length [s].
    """

    run: str
    checkpoint: str
    bouts: int
    no_fall: float
    hit_efficiency: float
    hits: int
    attempts: int
    engagement_rate: float
    bos: float
    torque_smoothness: float
    mean_bout_s: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def play_bouts(
    run_dir: str | os.PathLike[str], *, bouts: int = 20, seed: int = 1, checkpoint: str | None = None
) -> tuple[list[BoutRecord], Path]:
    """Play one bout per arena with the run's deterministic policy; the records and the checkpoint."""
    run = Path(run_dir)
    cfg = read_config(run)
    path = resolve_checkpoint(run, checkpoint)
    arena_cfg = dataclasses.replace(cfg.env.arena, num_arenas=bouts)
    env_cfg = dataclasses.replace(cfg.env, arena=arena_cfg, reference_start_share=0.0)
    cfg = dataclasses.replace(cfg, seed=seed, env=env_cfg)
    t = build(cfg)
    payload = torch.load(path, weights_only=False, map_location="cpu")
    if payload.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"not a warm-up checkpoint (format {payload.get('format')!r})", path=path)
    t.alg.load(payload["alg"], None, strict=True)
    t.disc.load_state_dict(payload["disc"])
    policy = t.alg.get_policy().eval()
    env = t.env
    env.set_task_share(1.0)
    records = [BoutRecord(both_box=False) for _ in range(bouts)]
    active = np.ones(bouts, dtype=bool)
    obs = env.get_observations()
    try:
        for _ in range(env.max_episode_length + 1):
            if not active.any():
                break
            with torch.inference_mode():
                actions = policy(obs)
            # Ended arenas have already restarted inside step(), so a bout's final step is not recorded.
            obs, _, _, _ = env.step(actions)
            ended = env.last_ended
            s, grav = env.arena.sim.state, env.arena.gravity_b()
            for i in np.flatnonzero(active):
                if i in ended.arena:
                    k = int(np.flatnonzero(ended.arena == i)[0])
                    records[i].red_fell = bool(ended.down[k, 0] or ended.out[k, 0])
                    active[i] = False
                    continue
                records[i].append(s, grav, i)
    finally:
        env.close()
    return records, path


def evaluate_warmup(
    run_dir: str | os.PathLike[str], *, bouts: int = 20, seed: int = 1, checkpoint: str | None = None
) -> WarmupEval:
    """Play ``bouts`` bouts and score them (see the module docstring)."""
    if bouts < 1:
        raise ValueError(f"bouts: expected at least 1, got {bouts}")
    records, path = play_bouts(run_dir, bouts=bouts, seed=seed, checkpoint=checkpoint)
    dt = read_config(run_dir).env.arena.control_dt
    scores = [score(r, 0) for r in records]
    hits, attempts = sum(c.hits for c in scores), sum(c.attempts for c in scores)
    steps = sum(c.steps for c in scores)
    return WarmupEval(
        run=str(run_dir),
        checkpoint=str(path),
        bouts=bouts,
        no_fall=float(np.mean([not r.red_fell for r in records])),
        hit_efficiency=hits / attempts if attempts else 0.0,
        hits=hits,
        attempts=attempts,
        engagement_rate=sum(c.engaged_steps for c in scores) / steps if steps else 0.0,
        bos=sum(c.bos_sum for c in scores) / steps if steps else 0.0,
        torque_smoothness=float(np.mean([c.torque_smoothness for c in scores if c.steps])) if steps else 0.0,
        mean_bout_s=float(np.mean([c.steps for c in scores])) * dt,
    )
