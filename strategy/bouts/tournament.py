"""The cross-play tournament (``robostriker tournament``): every pair of entrants boxes, both sides.

For each pair, ``bouts`` bouts: half with the first entrant in the red corner and half with it in the
blue one, **from the same seeded start states**, so that a pair of identical entrants scores exactly 50%
and the corner's advantage cancels out. Entrants act with their mean action. A bout is won by the robot
that stays up and in the ring longest (the arena's rule: the one that goes down or out first loses), and
a draw (the time limit, or both at once) counts half.

Written to the output folder:

- ``winrate.csv`` and ``winrate.md``: the row entrant's win rate against the column entrant (the paper's
  Table 1 layout), the Markdown with a 95% Wilson interval from the bout count;
- ``winrate.png``: the same as a heatmap;
- ``metrics.csv`` and ``metrics.md``: per entrant over all its bouts, hit efficiency, engagement rate,
  BOS and torque smoothness (the paper's Tables 2 and 3), and its overall win rate;
- ``tournament.json``: everything above, with the entrants' runs and checkpoints.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robostriker.mocap.atomic import atomic_path, atomic_write
from robostriker.strategy.arena.arena import Arena, ArenaConfig
from robostriker.strategy.bouts.entrant import Entrant
from robostriker.strategy.bouts.record import BoutRecord, BoutScore, score

logger = logging.getLogger(__name__)


@dataclass
class Tally:
    """One entrant's figures summed over bouts."""

    bouts: int = 0
    score: float = 0.0
    hits: int = 0
    attempts: int = 0
    engaged: int = 0
    steps: int = 0
    bos_sum: float = 0.0
    ts: list[float] = field(default_factory=list)

    def add(self, counts: BoutScore, outcome: int) -> None:
        """Add one bout: the entrant's counts and its outcome (+1 won, -1 lost, 0 draw)."""
        self.bouts += 1
        self.score += (outcome + 1) / 2
        self.hits += counts.hits
        self.attempts += counts.attempts
        self.engaged += counts.engaged_steps
        self.steps += counts.steps
        self.bos_sum += counts.bos_sum
        if counts.steps:
            self.ts.append(counts.torque_smoothness)

    def summary(self) -> dict[str, float]:
        return {
            "bouts": self.bouts,
            "win_rate": self.score / self.bouts if self.bouts else float("nan"),
            "hit_efficiency": self.hits / self.attempts if self.attempts else 0.0,
            "hits": self.hits,
            "attempts": self.attempts,
            "engagement_rate": self.engaged / self.steps if self.steps else 0.0,
            "bos": self.bos_sum / self.steps if self.steps else 0.0,
            "torque_smoothness": float(np.mean(self.ts)) if self.ts else 0.0,
        }


def play_recorded(
    red: Entrant, blue: Entrant, *, bouts: int, seed: int, arena: ArenaConfig
) -> tuple[list[BoutRecord], np.ndarray]:
    """Play ``bouts`` bouts at once: their records and (bouts,) outcomes (+1 red won, -1 blue won, 0
    draw)."""
    cfg = dataclasses.replace(arena, num_arenas=bouts, seed=seed)
    a = Arena(cfg, auto_reset=False)
    entrants = (red, blue)
    records = [BoutRecord(both_box=True) for _ in range(bouts)]
    outcome = np.zeros(bouts, dtype=np.int64)
    active = np.ones(bouts, dtype=bool)
    try:
        for _ in range(a.max_steps):
            obs = np.concatenate((a.goal(), a.proprio()), axis=-1)
            actions = np.stack([entrants[k].act(obs[:, k]) for k in range(2)], axis=1)
            ended = a.step(actions)
            new = active[ended.arena]
            outcome[ended.arena[new]] = ended.outcome[new]
            for k in np.flatnonzero(new):
                i = int(ended.arena[k])
                records[i].red_fell = bool(ended.down[k, 0] or ended.out[k, 0])
            active[ended.arena] = False
            s, grav = a.sim.state, a.gravity_b()
            for i in np.flatnonzero(active):
                records[i].append(s, grav, int(i))
            if not active.any():
                break
    finally:
        a.close()
    return records, outcome


def play(
    red: Entrant, blue: Entrant, *, bouts: int, seed: int, arena: ArenaConfig, tallies: tuple[Tally, Tally]
) -> np.ndarray:
    """Play ``bouts`` bouts at once; (bouts,) outcomes (+1 red won, -1 blue won, 0 draw). Each robot's
    figures are added to its tally."""
    records, outcome = play_recorded(red, blue, bouts=bouts, seed=seed, arena=arena)
    for record, result in zip(records, outcome, strict=True):
        tallies[0].add(score(record, 0), int(result))
        tallies[1].add(score(record, 1), -int(result))
    return outcome


def wilson(p: float, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a rate ``p`` over ``n`` trials."""
    if n == 0:
        return (0.0, 1.0)
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class TournamentResult:
    names: tuple[str, ...]
    win_rate: np.ndarray  # (E, E), NaN on the diagonal
    bouts: int
    metrics: dict[str, dict[str, float]]
    entrants: list[dict[str, str]]

    def to_dict(self) -> dict[str, Any]:
        return {
            "names": list(self.names),
            "win_rate": [[None if math.isnan(v) else float(v) for v in row] for row in self.win_rate],
            "bouts_per_pair": self.bouts,
            "metrics": self.metrics,
            "entrants": self.entrants,
        }


def tournament(
    entrants: list[Entrant], *, bouts: int = 20, seed: int = 1, arena: ArenaConfig | None = None
) -> TournamentResult:
    """Every pair plays ``bouts`` bouts, half on each side from the same starts (see the module docstring)."""
    if len(entrants) < 2:
        raise ValueError(f"entrants: expected at least two, got {len(entrants)}")
    if bouts < 2 or bouts % 2:
        raise ValueError(f"bouts: expected an even number of at least 2 (half on each side), got {bouts}")
    names = [e.name for e in entrants]
    if len(set(names)) != len(names):
        raise ValueError(f"entrants: expected distinct names, got {', '.join(names)}")
    arena = arena or ArenaConfig()
    n = len(entrants)
    rate = np.full((n, n), np.nan)
    tallies = [Tally() for _ in entrants]
    for i in range(n):
        for j in range(i + 1, n):
            pair_seed = seed + 1000 * i + j
            half = bouts // 2
            first = play(
                entrants[i],
                entrants[j],
                bouts=half,
                seed=pair_seed,
                arena=arena,
                tallies=(tallies[i], tallies[j]),
            )
            second = play(
                entrants[j],
                entrants[i],
                bouts=half,
                seed=pair_seed,
                arena=arena,
                tallies=(tallies[j], tallies[i]),
            )
            # i's score: its red wins in the first half and its blue wins in the second, draws half.
            score = float(((first + 1) / 2).sum() + ((1 - second) / 2).sum())
            rate[i, j] = score / bouts
            rate[j, i] = 1.0 - rate[i, j]
            logger.info("%s vs %s: %.0f%%", names[i], names[j], 100 * rate[i, j])
    return TournamentResult(
        names=tuple(names),
        win_rate=rate,
        bouts=bouts,
        metrics={name: t.summary() for name, t in zip(names, tallies, strict=True)},
        entrants=[{"name": e.name, "run": str(e.run), "checkpoint": str(e.checkpoint)} for e in entrants],
    )


def write_tournament(result: TournamentResult, out_dir: str | os.PathLike[str]) -> Path:
    """Write the tables, the heatmap and the JSON (see the module docstring); returns the folder."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = result.names
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["row vs column", *names])
    for name, row in zip(names, result.win_rate, strict=True):
        w.writerow([name, *("" if math.isnan(v) else f"{v:.3f}" for v in row)])
    atomic_write(out / "winrate.csv", buf.getvalue())
    lines = [f"| win rate of row vs column ({result.bouts} bouts per pair) | " + " | ".join(names) + " |"]
    lines.append("|---" * (len(names) + 1) + "|")
    for name, row in zip(names, result.win_rate, strict=True):
        cells = []
        for v in row:
            if math.isnan(v):
                cells.append("-")
            else:
                lo, hi = wilson(float(v), result.bouts)
                cells.append(f"{v:.0%} ({lo:.0%}-{hi:.0%})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    atomic_write(out / "winrate.md", "\n".join(lines) + "\n")
    keys = ("win_rate", "hit_efficiency", "engagement_rate", "bos", "torque_smoothness", "bouts")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["entrant", *keys])
    for name in names:
        w.writerow([name, *(f"{result.metrics[name][k]:.4g}" for k in keys)])
    atomic_write(out / "metrics.csv", buf.getvalue())
    md = ["| entrant | win rate | hit efficiency | engagement rate | BOS | torque smoothness [N m] | bouts |"]
    md.append("|---|---|---|---|---|---|---|")
    for name in names:
        r = result.metrics[name]
        md.append(
            f"| {name} | {r['win_rate']:.0%} | {r['hit_efficiency']:.2f} "
            f"({r['hits']:.0f}/{r['attempts']:.0f}) | {r['engagement_rate']:.2f} | {r['bos']:.3f} | "
            f"{r['torque_smoothness']:.2f} | {r['bouts']:.0f} |"
        )
    atomic_write(out / "metrics.md", "\n".join(md) + "\n")
    atomic_write(out / "tournament.json", json.dumps(result.to_dict(), indent=2) + "\n")
    _heatmap(result, out / "winrate.png")
    return out


def _heatmap(result: TournamentResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result.names)
    fig, ax = plt.subplots(figsize=(1.2 * n + 2.5, 1.0 * n + 1.8), constrained_layout=True)
    image = ax.imshow(np.ma.masked_invalid(result.win_rate), vmin=0.0, vmax=1.0, cmap="RdYlGn")
    ax.set_xticks(range(n), result.names, rotation=30, ha="right")
    ax.set_yticks(range(n), result.names)
    for i in range(n):
        for j in range(n):
            v = result.win_rate[i, j]
            ax.text(j, i, "-" if math.isnan(v) else f"{v:.0%}", ha="center", va="center", fontsize=9)
    ax.set_title(f"win rate of row against column ({result.bouts} bouts per pair)")
    fig.colorbar(image, ax=ax, fraction=0.046)
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def play_match(red: Entrant, blue: Entrant, *, seed: int = 1, arena: ArenaConfig | None = None) -> BoutRecord:
    """One bout between two entrants, recorded for :func:`~robostriker.strategy.bouts.render.render_bout`."""
    cfg = dataclasses.replace(arena or ArenaConfig(), threads=1)
    [record], _ = play_recorded(red, blue, bouts=1, seed=seed, arena=cfg)
    return record
