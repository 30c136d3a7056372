"""Stage II commands: ``train distill`` and ``eval distill``."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro


@dataclass(frozen=True)
class TrainDistill:
    """Distil tracker runs into a latent skill space (encoder, decoder, prior) by DAgger; writes RUN/."""

    library: tyro.conf.Positional[Path | None] = None
    """Motion library folder (omit with --resume)."""
    version: str | None = None
    """Library release whose clips the student learns (required for a new run)."""
    teacher: tuple[Path, ...] = ()
    """Tracker run folders (either backend); each clip of the release must be one a teacher trained on."""
    out: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Run folder (config, metrics.csv, TensorBoard logs, checkpoints)."""
    clips: tuple[str, ...] = ()
    """Clip names (default: every clip of the release)."""
    tags: tuple[str, ...] = ()
    """Learn the clips carrying any of these tags."""
    latent_dim: int = 32
    """Dimension of the latent code."""
    latent: Literal["gaussian", "power-spherical"] = "gaussian"
    """gaussian: the paper's Gaussian encoder and prior, KL before the normalisation; power-spherical:
    distributions on the sphere itself (README, Stage II)."""
    iterations: int | None = None
    """Iterations in all (default 1000; with --resume, the saved count)."""
    envs: int = 128
    """Environments stepped together."""
    seed: int = 0
    """Seed of everything random in the run."""
    threads: int | None = None
    """Physics threads (default: the CPUs this process may use)."""
    torch_threads: int = 1
    """Threads of the network evaluations and updates."""
    save_every: int = 50
    """Iterations between checkpoints."""
    handover_iterations: int = 100
    """Iterations over which control passes from the teachers to the student (linearly)."""
    learning_rate: float = 5e-4
    """Adam's learning rate at the first iteration."""
    final_learning_rate: float = 5e-5
    """Adam's learning rate at the last iteration (a half cosine between the two)."""
    prior_share: float = 0.0
    """Share of the environments where the student acts on codes sampled from its prior, not its encoder
    (the teachers label those states too: the prior-driven policy then learns to recover)."""
    randomize: bool | None = None
    """Domain randomisation (default: as the first teacher was trained)."""
    resume: Path | None = None
    """Continue the run in this folder from its newest checkpoint (with its own saved settings)."""

    def run(self) -> int:
        from robostriker.mocap.errors import InputError
        from robostriker.skills.latent.distill import DistillConfig, distill
        from robostriker.skills.latent.model import LatentConfig

        if self.resume is not None:
            last = distill(
                None, self.resume, resume=True, iterations=self.iterations, on_iteration=_progress()
            )
            sys.stdout.write(f"{last}\n")
            return 0
        if self.library is None or self.version is None or self.out is None:
            raise InputError("train distill: LIBRARY, --version and -o RUN are required (or --resume RUN)")
        if not self.teacher:
            raise InputError("train distill: --teacher RUN [RUN ...] is required")
        try:
            latent = LatentConfig(latent_dim=self.latent_dim, kind=self.latent)
            cfg = DistillConfig(
                library=str(self.library),
                version=self.version,
                teachers=tuple(str(t) for t in self.teacher),
                clips=self.clips,
                tags=self.tags,
                iterations=self.iterations or 1000,
                save_every=self.save_every,
                num_envs=self.envs,
                seed=self.seed,
                threads=self.threads,
                torch_threads=self.torch_threads,
                randomize=self.randomize,
                handover_iterations=self.handover_iterations,
                prior_share=self.prior_share,
                learning_rate=self.learning_rate,
                final_learning_rate=self.final_learning_rate,
                latent=latent,
            )
        except ValueError as exc:
            raise InputError(f"train distill: {exc}") from None
        last = distill(cfg, self.out, on_iteration=_progress())
        sys.stdout.write(f"{last}\n")
        return 0


def _progress() -> Callable[[dict[str, object]], None]:
    """One line per iteration on stderr: steps/s, seconds, beta, losses, success."""

    def show(row: dict[str, object]) -> None:
        sys.stderr.write(
            f"it {row['iteration']:>5}  {row['steps_per_s']:7.0f} steps/s  {row['iteration_s']:5.1f} s/it  "
            f"beta {row['beta']:.2f}  action error {row['reconstruction']:7.4f}  kl {row['kl']:7.3f}  "
            f"success {row['success']:.2f}\n"
        )

    return show


@dataclass(frozen=True)
class EvalDistill:
    """Evaluate a distilled skill model: the student against its teachers on the same starts, latent
    usage, and the decoder driven by the prior alone."""

    run_dir: tyro.conf.Positional[Path]
    """Distillation run folder."""
    episodes: int = 64
    """Episodes per clip (the same random start times for student and teacher)."""
    prior_episodes: int = 64
    """Episodes per start kind (standing, clip states) with codes from the prior alone."""
    prior_seconds: float = 10.0
    """Length of a prior-only episode [s]."""
    render: Path | None = None
    """Write one MP4 per clip here: the student next to the reference."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""
    seed: int = 1
    """Seed of the start times."""
    json: bool = False
    """Print the figures as JSON."""

    def run(self) -> int:
        from robostriker.mocap.errors import InputError
        from robostriker.skills.latent.evaluate import DistillEvalConfig, evaluate_distill

        try:
            cfg = DistillEvalConfig(
                episodes=self.episodes,
                prior_episodes=self.prior_episodes,
                prior_seconds=self.prior_seconds,
                seed=self.seed,
                checkpoint=None if self.checkpoint is None else str(self.checkpoint),
                render_dir=None if self.render is None else str(self.render),
            )
        except ValueError as exc:
            raise InputError(f"eval distill: {exc}") from None
        result = evaluate_distill(self.run_dir, cfg)
        if self.json:
            sys.stdout.write(json.dumps(result.to_dict(), indent=2) + "\n")
        else:
            sys.stdout.write(distill_tables(result) + "\n")
        return 0


def distill_tables(result: Any) -> str:
    """The figures of ``robostriker eval distill`` as three tables."""
    from robostriker.cli.render import records, to_text

    rows = []
    for r in (*result.clips, result.overall):
        s, t = r.student, r.teacher
        rows.append(
            (
                r.name,
                f"{s['success_rate']:.1%} / {t['success_rate']:.1%}",
                f"{s['body_pos_error_w']:.4f} / {t['body_pos_error_w']:.4f}",
                f"{s['tracked_pos_error_anchor']:.4f} / {t['tracked_pos_error_anchor']:.4f}",
                f"{s['joint_error']:.4f} / {t['joint_error']:.4f}",
                f"{s['mean_episode_s']:.2f} / {t['mean_episode_s']:.2f}",
            )
        )
    columns = (
        "clip",
        "success",
        "body pos err [m]",
        "14-body anchor err [m]",
        "joint err [rad]",
        "mean episode [s]",
    )
    name = result.checkpoint.rsplit("/", 1)[-1]
    u = result.usage
    usage = (
        (
            f"{u.active_dims} of {len(u.variance)}",
            f"{u.participation_ratio:.1f}",
            f"{min(u.variance):.2e} .. {max(u.variance):.2e}",
            u.states,
        ),
    )
    prior = [
        (p.start, p.episodes, f"{p.stayed_up:.1%}", f"{p.mean_up_s:.2f}", f"{p.bos:.3f}")
        for p in result.prior
    ]
    return to_text(
        records(f"student / teacher ({name})", columns, rows),
        records(
            "latent usage (normalised encoder codes)",
            ("dimensions carrying information", "participation ratio", "variance per dimension", "states"),
            usage,
        ),
        records("prior only", ("start", "episodes", "stayed up", "mean time up [s]", "BOS"), prior),
    )


@dataclass(frozen=True)
class ExportSkills:
    """Export a distilled skill model (decoder, prior, encoder) as torch and ONNX files with metadata."""

    run_dir: tyro.conf.Positional[Path]
    """Distillation run folder."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("skills")
    """Output folder."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""

    def run(self) -> int:
        from robostriker.skills.latent.export import export_skills

        path = export_skills(
            self.run_dir, self.out, checkpoint=None if self.checkpoint is None else str(self.checkpoint)
        )
        sys.stdout.write(f"{path}\n")
        return 0


@dataclass(frozen=True)
class PlotLatents:
    """A t-SNE picture of a distilled model's codes over its release, coloured by the clips' tags."""

    run_dir: tyro.conf.Positional[Path]
    """Distillation run folder."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("latents.png")
    """Output PNG."""
    perplexity: float = 30.0
    """t-SNE perplexity."""
    seed: int = 0
    """Seed of t-SNE and of the subsampling."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""

    def run(self) -> int:
        from robostriker.skills.latent.latents import plot_latents

        path = plot_latents(
            self.run_dir,
            self.out,
            perplexity=self.perplexity,
            seed=self.seed,
            checkpoint=None if self.checkpoint is None else str(self.checkpoint),
        )
        sys.stdout.write(f"{path}\n")
        return 0
