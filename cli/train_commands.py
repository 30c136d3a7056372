"""`train tracker`, `eval tracker` and `export policy`: Stage I from the command line."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import tyro

# A plain dataclass module (no torch), so the CLI can take its defaults without slowing its start.
from robostriker.skills.ppo_config import PPOConfig

if TYPE_CHECKING:
    from robostriker.skills.tracker.tracking import TrackingRewardConfig


@dataclass(frozen=True)
class TrainTracker:
    """Train a motion tracker (PPO, rsl-rl-lib) on the clips of a library release; writes RUN/."""

    library: tyro.conf.Positional[Path | None] = None
    """Motion library folder (omit with --resume)."""
    version: str | None = None
    """Library release, e.g. v1.0.0 (required for a new run)."""
    clips: tuple[str, ...] = ()
    """Clip names (default: every clip of the release)."""
    tags: tuple[str, ...] = ()
    """Train on the clips carrying any of these tags."""
    out: Annotated[Path | None, tyro.conf.arg(aliases=["-o"])] = None
    """Run folder (config, metrics.csv, TensorBoard logs, checkpoints)."""
    envs: int = 128
    """Environments stepped together."""
    iterations: int | None = None
    """PPO iterations in all (default 1000; with --resume, the saved count)."""
    seed: int = 0
    """Seed of everything random in the run."""
    threads: int | None = None
    """Physics threads (default: the CPUs this process may use)."""
    torch_threads: int = 1
    """Threads of the network updates. One is the robust choice on a shared CPU: with more, torch's
    OpenMP workers stall whenever another process holds a core (measured: 5 to 15 times slower updates)."""
    save_every: int = 50
    """Iterations between checkpoints."""
    init_noise_std: float = 0.5
    """Initial action standard deviation of the policy."""
    mini_batches: int = PPOConfig.num_mini_batches
    """PPO mini-batches per learning epoch (BeyondMimic's). At 128 environments, 1 keeps the adaptive
    learning rate off its floor: faster early progress, but no closer tracking at the end (README)."""
    hidden_dims: tuple[int, ...] = PPOConfig.hidden_dims
    """Hidden layer sizes of the actor and of the critic (BeyondMimic's). On a slow CPU most of an
    iteration is the network update, whose cost grows with these sizes."""
    randomize: bool = True
    """Domain randomisation (friction, masses, gains, pushes)."""
    reward_sigma: tuple[str, ...] = ()
    """Replace tracking terms' sigma, as TERM=SIGMA (e.g. root_pos=0.1); the defaults are the paper's."""
    reward_form: Literal["mjlab", "root"] = "mjlab"
    """mjlab: anchor terms on the torso, body terms in its heading-aligned frame over mjlab's 14 bodies
    (mjlab's and BeyondMimic's reward); root: pelvis terms, body terms in the full pelvis frame over all 30
    bodies (this toolkit's earlier reward)."""
    termination_form: Literal["mjlab", "root"] = "mjlab"
    """mjlab: torso height and the gravity direction in the torso frame (a heading drift is no failure);
    root: pelvis height and the full pelvis angle, heading included (the earlier terminations)."""
    state_estimation: bool = True
    """Whether the actor observes the reference root pose relative to the robot's, which needs odometry and
    a drift-free heading; --no-state-estimation leaves the actor proprioception and the reference only (the
    critic keeps them). With --backend mjlab it trains mjlab's no-state-estimation task."""
    resume: Path | None = None
    """Continue the run in this folder from its newest checkpoint (with its own saved settings)."""
    backend: Literal["cpu", "mjlab"] = "cpu"
    """cpu: this toolkit's MuJoCo environment; mjlab: export the release and run mjlab's G1 tracking task."""

    def run(self) -> int:
        from robostriker.mocap.errors import InputError
        from robostriker.skills.tracker.train import run_backend

        backend = self.backend if self.resume is None else run_backend(self.resume)
        if backend == "mjlab":
            from robostriker.skills.tracker.mjlab_launch import launch_from_cli

            return launch_from_cli(self)
        if self.resume is not None:
            from robostriker.skills.tracker.train import train

            last = train(None, self.resume, resume=True, iterations=self.iterations, on_iteration=_progress())
            sys.stdout.write(f"{last}\n")
            return 0
        if self.library is None or self.version is None or self.out is None:
            raise InputError("train tracker: LIBRARY, --version and -o RUN are required (or --resume RUN)")
        from robostriker.skills.tracker.env import TrackingEnvConfig
        from robostriker.skills.tracker.randomization import DomainRandomizationConfig
        from robostriker.skills.tracker.tracking import TerminationConfig
        from robostriker.skills.tracker.train import TrainConfig, train

        cfg = TrainConfig(
            library=str(self.library),
            version=self.version,
            clips=self.clips,
            tags=self.tags,
            iterations=self.iterations or 1000,
            save_every=self.save_every,
            torch_threads=self.torch_threads,
            env=TrackingEnvConfig(
                num_envs=self.envs,
                seed=self.seed,
                threads=self.threads,
                state_estimation=self.state_estimation,
                randomization=DomainRandomizationConfig(enabled=self.randomize),
                reward=_reward_config(self.reward_sigma, form=self.reward_form),
                termination=TerminationConfig(form=self.termination_form),
            ),
            ppo=PPOConfig(
                init_noise_std=self.init_noise_std,
                num_mini_batches=self.mini_batches,
                hidden_dims=self.hidden_dims,
            ),
        )
        last = train(cfg, self.out, on_iteration=_progress())
        sys.stdout.write(f"{last}\n")
        return 0


def _reward_config(pairs: tuple[str, ...], *, form: str = "mjlab") -> TrackingRewardConfig:
    """The paper's reward of the given form with the ``TERM=SIGMA`` overrides of ``--reward-sigma``
    applied."""
    from robostriker.mocap.errors import InputError
    from robostriker.skills.tracker.tracking import TrackingRewardConfig

    sigmas: dict[str, float] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            sigma = float(value) if sep else None
        except ValueError:
            sigma = None
        if sigma is None:
            raise InputError(f"--reward-sigma: expected TERM=SIGMA such as root_pos=0.1, got {pair!r}")
        sigmas[name.strip()] = sigma
    try:
        return TrackingRewardConfig(form=form).with_sigmas(sigmas)  # type: ignore[arg-type]
    except ValueError as err:
        raise InputError(f"--reward-sigma: {err}") from None


def _progress() -> Callable[[dict[str, object]], None]:
    """A progress printer: one line per iteration on stderr (iteration, collection steps/s, seconds per
    iteration, reward, length, success)."""

    def show(row: dict[str, object]) -> None:
        sys.stderr.write(
            f"it {row['iteration']:>5}  {row['steps_per_s']:7.0f} steps/s  {row['iteration_s']:5.1f} s/it  "
            f"reward {row['mean_reward']:6.3f}  ep len {row['episode_length']:6.1f}  "
            f"success {row['success']:.2f}\n"
        )

    return show


@dataclass(frozen=True)
class EvalTracker:
    """Evaluate a trained tracker: success rate and tracking errors per clip and overall."""

    run_dir: tyro.conf.Positional[Path]
    """Run folder."""
    clips: tuple[str, ...] = ()
    """Clips to evaluate (default: the run's clips)."""
    episodes: int = 64
    """Episodes per clip, each from a random start time (and, with --randomize, as many from the first
    frame for the full-clip success)."""
    render: Path | None = None
    """Write one MP4 per clip here: the policy next to the reference."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""
    randomize: bool = False
    """Keep domain randomisation (pushes included) during evaluation."""
    seed: int = 1
    """Seed of the start times."""
    termination_form: Literal["mjlab", "root"] | None = None
    """Score with this form of the early terminations instead of the run's own (see train tracker), so
    that runs trained with either can be compared."""
    json: bool = False
    """Print the figures as JSON."""

    def run(self) -> int:
        from robostriker.cli.render import eval_table
        from robostriker.skills.tracker.evaluate import evaluate

        result = evaluate(
            self.run_dir,
            clips=self.clips or None,
            episodes=self.episodes,
            checkpoint=self.checkpoint,
            randomize=self.randomize,
            seed=self.seed,
            render_dir=self.render,
            termination_form=self.termination_form,
        )
        if self.json:
            sys.stdout.write(json.dumps(result.to_dict(), indent=2) + "\n")
        else:
            sys.stdout.write(eval_table(result) + "\n")
        return 0


@dataclass(frozen=True)
class ExportPolicy:
    """Export a trained tracker's policy as ONNX, with the metadata a deployment needs."""

    run_dir: tyro.conf.Positional[Path]
    """Run folder (a CPU run of this toolkit or an mjlab run)."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("policy.onnx")
    """Output .onnx file."""
    checkpoint: Path | None = None
    """A checkpoint file (default: the run's newest)."""

    def run(self) -> int:
        from robostriker.skills.tracker.export_policy import export_onnx

        path = export_onnx(self.run_dir, self.out, checkpoint=self.checkpoint)
        sys.stdout.write(f"{path}\n")
        return 0
