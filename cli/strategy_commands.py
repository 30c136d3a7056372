"""Stage III commands: ``train warmup``, ``eval warmup``, ``bout``, ``tournament``, ``train selfplay``."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro


@dataclass(frozen=True)
class TrainWarmup:
    """Train the warm-up: a residual latent policy that approaches and strikes a standing opponent,
    with an adversarial motion prior keeping its style; writes RUN/."""

    skills: tyro.conf.Positional[Path | None] = None
    """Stage II export folder (robostriker export skills; omit with --resume)."""
    out: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Run folder (config, metrics.csv, TensorBoard logs, checkpoints)."""
    iterations: int | None = None
    """PPO iterations in all (default 1000; with --resume, the saved count)."""
    envs: int = 64
    """Arenas stepped together."""
    seed: int = 0
    """Seed of everything random in the run."""
    threads: int | None = None
    """Physics threads (default: the CPUs this process may use)."""
    torch_threads: int = 1
    """Threads of the network evaluations and updates."""
    save_every: int = 50
    """Iterations between checkpoints."""
    joint_space: bool = False
    """The 29-DoF baseline: PPO acts on joint targets directly instead of latent residuals."""
    start_distance: tuple[float, float] | None = None
    """Range of the starting distance between the robots [m] (default 1.0 2.5)."""
    reference_start_share: float | None = None
    """Share of training episodes that start mid-motion in release states (default 0.5)."""
    latent_noise_std: float | None = None
    """Initial standard deviation of the latent residual per dimension (default 0.05)."""
    opponent: Literal["held", "prior"] = "held"
    """How the standing opponent stands: welded at the pelvis, or free and balanced by the skills' prior."""
    near_start: tuple[float, float] | None = None
    """A curriculum: training bouts start within this range [m] at first, moving to --start-distance."""
    near_start_iterations: int = 0
    """Iterations over which the curriculum's range moves to --start-distance."""
    resume: Path | None = None
    """Continue the run in this folder from its newest checkpoint (with its own saved settings)."""

    def run(self) -> int:
        import dataclasses

        from robostriker.mocap.errors import InputError
        from robostriker.strategy.warmup.train import WarmupConfig, warmup

        if self.resume is not None:
            last = warmup(
                None, self.resume, resume=True, iterations=self.iterations, on_iteration=_progress()
            )
            sys.stdout.write(f"{last}\n")
            return 0
        if self.skills is None or self.out is None:
            raise InputError("train warmup: SKILLS and -o RUN are required (or --resume RUN)")
        base = WarmupConfig(skills=str(self.skills))
        arena = dataclasses.replace(
            base.env.arena,
            num_arenas=self.envs,
            threads=self.threads,
            start_distance=self.start_distance or base.env.arena.start_distance,
        )
        share = (
            base.env.reference_start_share
            if self.reference_start_share is None
            else self.reference_start_share
        )
        env = dataclasses.replace(
            base.env,
            arena=arena,
            joint_space=self.joint_space,
            reference_start_share=share,
            opponent=self.opponent,
        )
        cfg = dataclasses.replace(
            base,
            iterations=self.iterations or 1000,
            save_every=self.save_every,
            seed=self.seed,
            torch_threads=self.torch_threads,
            latent_noise_std=base.latent_noise_std
            if self.latent_noise_std is None
            else self.latent_noise_std,
            near_start=self.near_start,
            near_start_iterations=self.near_start_iterations,
            env=env,
        )
        last = warmup(cfg, self.out, on_iteration=_progress())
        sys.stdout.write(f"{last}\n")
        return 0


def _progress() -> Callable[[dict[str, object]], None]:
    """One line per iteration on stderr."""

    def show(row: dict[str, object]) -> None:
        sys.stderr.write(
            f"it {row['iteration']:>5}  {row['steps_per_s']:7.0f} steps/s  {row['iteration_s']:5.1f} s/it  "
            f"task share {row['task_share']:.2f}  task {row['task_reward']:6.3f}  "
            f"approach {row.get('approach_reward', float('nan')):5.3f}  "
            f"style {row['style_reward']:5.3f}  hits {row['hit_steps']:.3f}  "
            f"ep len {row['episode_length']:6.1f}\n"
        )

    return show


@dataclass(frozen=True)
class EvalWarmup:
    """Evaluate a warm-up run: bouts against the run's standing opponent, scored with the boxing metrics."""

    run_dir: tyro.conf.Positional[Path]
    """Warm-up run folder."""
    bouts: int = 20
    """Bouts to play (one per arena, all at once)."""
    seed: int = 1
    """Seed of the start states."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""
    json: bool = False
    """Print the figures as JSON."""

    def run(self) -> int:
        from robostriker.cli.render import key_values, to_text
        from robostriker.strategy.bouts.evaluate import evaluate_warmup

        result = evaluate_warmup(
            self.run_dir,
            bouts=self.bouts,
            seed=self.seed,
            checkpoint=None if self.checkpoint is None else str(self.checkpoint),
        )
        if self.json:
            sys.stdout.write(json.dumps(result.to_dict(), indent=2) + "\n")
            return 0
        rows = {
            "bouts": result.bouts,
            "no fall": f"{result.no_fall:.0%}",
            "hit efficiency": f"{result.hit_efficiency:.2f} ({result.hits} of {result.attempts} attempts)",
            "engagement rate": f"{result.engagement_rate:.2f}",
            "BOS": f"{result.bos:.3f}",
            "torque smoothness [N m]": f"{result.torque_smoothness:.2f}",
            "mean bout [s]": f"{result.mean_bout_s:.2f}",
        }
        name = result.checkpoint.rsplit("/", 1)[-1]
        sys.stdout.write(to_text(key_values(f"warm-up against a standing opponent ({name})", rows)) + "\n")
        return 0


@dataclass(frozen=True)
class Bout:
    """Play one bout and render it to an MP4: a warm-up run against its standing opponent, or two
    Stage III runs against each other (the first in the red corner)."""

    runs: tyro.conf.Positional[tuple[Path, ...]]
    """One warm-up run, or two Stage III runs (warm-up or self-play)."""
    render: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("bout.mp4")
    """Output MP4."""
    seed: int = 1
    """Seed of the start state."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""

    def run(self) -> int:
        from robostriker.mocap.errors import InputError
        from robostriker.strategy.arena.arena import ArenaConfig
        from robostriker.strategy.bouts.evaluate import play_bouts
        from robostriker.strategy.bouts.render import render_bout
        from robostriker.strategy.warmup.train import read_config

        if len(self.runs) not in (1, 2):
            raise InputError(f"bout: expected one or two runs, got {len(self.runs)}")
        if len(self.runs) == 2:
            from robostriker.strategy.bouts.entrant import load_entrant
            from robostriker.strategy.bouts.tournament import play_match

            arena = ArenaConfig()
            record = play_match(
                load_entrant(self.runs[0]), load_entrant(self.runs[1]), seed=self.seed, arena=arena
            )
            path = render_bout(record, self.render, fps=1.0 / arena.control_dt, ring_radius=arena.ring_radius)
            sys.stdout.write(f"{path}\n")
            return 0
        cfg = read_config(self.runs[0])
        records, _ = play_bouts(
            self.runs[0],
            bouts=1,
            seed=self.seed,
            checkpoint=None if self.checkpoint is None else str(self.checkpoint),
        )
        path = render_bout(
            records[0],
            self.render,
            fps=1.0 / cfg.env.arena.control_dt,
            ring_radius=cfg.env.arena.ring_radius,
        )
        sys.stdout.write(f"{path}\n")
        return 0


@dataclass(frozen=True)
class Tournament:
    """Every pair of entrants boxes, half the bouts on each side from the same starts; writes the win-rate
    matrix (CSV, Markdown, heatmap) and per-entrant boxing metrics to DIR."""

    runs: tyro.conf.Positional[tuple[Path, ...]]
    """Entrants: Stage III run folders (at least two)."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("tournament")
    """Output folder."""
    bouts: int = 20
    """Bouts per pair (even: half on each side)."""
    seed: int = 1
    """Seed of the start states."""

    def run(self) -> int:
        from robostriker.mocap.errors import InputError
        from robostriker.strategy.bouts.entrant import load_entrant
        from robostriker.strategy.bouts.tournament import tournament, write_tournament

        if len(self.runs) < 2:
            raise InputError(f"tournament: expected at least two runs, got {len(self.runs)}")
        names = [r.name for r in self.runs]
        # Folders of one name (two runs called "run", say) are told apart by their parent folder.
        labels = [f"{r.parent.name}/{r.name}" if names.count(r.name) > 1 else r.name for r in self.runs]
        entrants = [load_entrant(r, name=label) for r, label in zip(self.runs, labels, strict=True)]
        result = tournament(entrants, bouts=self.bouts, seed=self.seed)
        folder = write_tournament(result, self.out)
        sys.stdout.write((folder / "winrate.md").read_text() + "\n" + (folder / "metrics.md").read_text())
        return 0


@dataclass(frozen=True)
class TrainSelfplay:
    """Self-play between two G1s from a warm-up run, LS-NFSP (default) or one of its baselines; writes
    RUN/."""

    warmup: tyro.conf.Positional[Path | None] = None
    """Warm-up run folder the agents start from (omit with --resume)."""
    out: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Run folder."""
    algo: Literal[
        "ls-nfsp", "naive-sp", "fictitious-sp", "ls-nfsp-no-amp", "ppo-only", "no-warmup", "joint-space"
    ] = "ls-nfsp"
    """The method (README, Stage III)."""
    iterations: int | None = None
    """Iterations in all (default 1000; with --resume, the saved count)."""
    envs: int = 64
    """Arenas per agent."""
    seed: int = 0
    """Seed of everything random in the run."""
    threads: int | None = None
    """Physics threads (default: the CPUs this process may use)."""
    save_every: int = 50
    """Iterations between checkpoints."""
    resume: Path | None = None
    """Continue the run in this folder from its newest checkpoint (with its own saved settings)."""

    def run(self) -> int:
        import dataclasses

        from robostriker.mocap.errors import InputError
        from robostriker.strategy.selfplay.train import SelfPlayTrainConfig, selfplay

        if self.resume is not None:
            last = selfplay(None, self.resume, resume=True, iterations=self.iterations)
            sys.stdout.write(f"{last}\n")
            return 0
        if self.warmup is None or self.out is None:
            raise InputError("train selfplay: WARMUP_RUN and -o RUN are required (or --resume RUN)")
        base = SelfPlayTrainConfig(warmup=str(self.warmup), algo=self.algo)
        arena = dataclasses.replace(base.env.arena, threads=self.threads)
        cfg = dataclasses.replace(
            base,
            iterations=self.iterations or 1000,
            save_every=self.save_every,
            seed=self.seed,
            num_envs=self.envs,
            env=dataclasses.replace(base.env, arena=arena),
        )
        last = selfplay(cfg, self.out, on_iteration=_selfplay_progress())
        sys.stdout.write(f"{last}\n")
        return 0


def _selfplay_progress() -> Callable[[dict[str, object]], None]:
    def show(row: dict[str, object]) -> None:
        sys.stderr.write(
            f"it {row['iteration']:>5}  {row['iteration_s']:5.1f} s/it  reward {row['mean_reward_0']:6.3f} / "
            f"{row['mean_reward_1']:6.3f}  hits {row['hit_steps_0']:.3f} / {row['hit_steps_1']:.3f}\n"
        )

    return show
