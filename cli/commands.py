"""The subcommands as frozen dataclasses: each field is a flag, each ``run`` calls the library.

Imports of heavy modules (mujoco, the IK stack) happen inside ``run`` so that ``robostriker --help``
and light commands start fast.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import tyro

from robostriker.cli.clip_commands import Export, Import, Plot, Render, Validate
from robostriker.cli.distill_commands import EvalDistill, ExportSkills, PlotLatents, TrainDistill
from robostriker.cli.library_commands import LibraryCmd
from robostriker.cli.strategy_commands import Bout, EvalWarmup, Tournament, TrainSelfplay, TrainWarmup
from robostriker.cli.train_commands import EvalTracker, ExportPolicy, TrainTracker


def _print_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, sort_keys=False) + "\n")


@dataclass(frozen=True)
class Inspect:
    """Print what a mocap file holds: format, skeleton family, frames, rate, units, height, mapping."""

    file: tyro.conf.Positional[Path]
    """A .bvh or .mvnx file."""
    json: bool = False
    """Print one JSON object instead of a table."""
    unit: str | None = None
    """Force the source length unit (m, cm, mm, inch, cmu) instead of detecting it."""
    up: str | None = None
    """Force the source up axis (x, y, z, -x, -y, -z) instead of detecting it."""
    name_map: Path | None = None
    """A TOML name map for a skeleton that no shipped family recognises."""

    def run(self) -> int:
        from robostriker.mocap.inspect import format_inspection, inspect_clip

        info = inspect_clip(self.file, unit=self.unit, up=self.up, name_map=self.name_map)
        if self.json:
            _print_json(info)
        else:
            sys.stdout.write(format_inspection(info) + "\n")
        return 0


@dataclass(frozen=True)
class RobotInfo:
    """Print the robot model's facts: joints, limits, bodies, sites, mass, model hash."""

    robot: tyro.conf.Positional[str] = "g1"
    """Robot name."""
    json: bool = False
    """Print one JSON object instead of a table."""

    def run(self) -> int:
        from robostriker.cli.render import robot_info_text
        from robostriker.retarget.robot.registry import robot_info

        info = robot_info(self.robot)
        if self.json:
            _print_json(info)
        else:
            sys.stdout.write(robot_info_text(info) + "\n")
        return 0


@dataclass(frozen=True)
class RobotExport:
    """Write a self-contained robot model file (DIR/g1.xml or DIR/g1.urdf)."""

    robot: tyro.conf.Positional[str] = "g1"
    """Robot name."""
    format: Literal["mjcf", "urdf"] = "mjcf"
    """Output format."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("out/robot")
    """Output folder."""

    def run(self) -> int:
        from robostriker.retarget.robot.registry import export_robot

        path = export_robot(self.robot, fmt=self.format, out_dir=self.out)
        sys.stdout.write(f"{path}\n")
        return 0


@dataclass(frozen=True)
class RobotStand:
    """Write the robot's default standing pose, held still, as a clip (DIR/stand.npz and its report):
    the quiet stance a library needs for a latent prior to fall back on."""

    robot: tyro.conf.Positional[str] = "g1"
    """Robot name."""
    seconds: float = 10.0
    """Duration [s]."""
    fps: float = 50.0
    """Frame rate [Hz]."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("out/stand")
    """Output folder."""

    def run(self) -> int:
        from robostriker.retarget.formats.importers import write_clip
        from robostriker.retarget.robot.poses import standing_clip
        from robostriker.retarget.robot.registry import robot_info

        robot_info(self.robot)  # an unknown robot is an error that lists the known ones
        path, _ = write_clip(standing_clip(seconds=self.seconds, fps=self.fps), self.out, "stand")
        sys.stdout.write(f"{path}\n")
        return 0


Robot = (
    Annotated[RobotInfo, tyro.conf.subcommand("info")]
    | Annotated[RobotExport, tyro.conf.subcommand("export")]
    | Annotated[RobotStand, tyro.conf.subcommand("stand")]
)


@dataclass(frozen=True)
class RobotCmd:
    """Robot models: `robot info g1`, `robot export g1 --format urdf -o DIR`, `robot stand g1 -o DIR`."""

    action: Robot

    def run(self) -> int:
        return self.action.run()


@dataclass(frozen=True)
class Retarget:
    """Retarget mocap clips (.bvh, .mvnx, or folders of them) to the G1; one .npz and report per clip."""

    inputs: tyro.conf.Positional[tuple[Path, ...]]
    """Files or folders of .bvh / .mvnx clips."""
    out: Annotated[Path, tyro.conf.arg(aliases=["-o"])] = Path("out/retarget")
    """Output folder."""
    fps: float = 50.0
    """Output frame rate [Hz]."""
    mirror: bool = False
    """Also write the robot-side left/right mirror of each clip (<stem>_mirror.npz)."""
    jobs: int = 1
    """Worker processes."""
    solver: Literal["mink", "placo"] = "mink"
    """IK backend."""
    config: Path | None = None
    """A TOML file layered over the shipped mapping config (weights, offsets, thresholds by name)."""
    executor: Literal["local", "ray"] = "local"
    """Run the batch in local processes or as tasks on a Ray cluster."""
    unit: str | None = None
    """Force the source length unit."""
    up: str | None = None
    """Force the source up axis."""
    name_map: Path | None = None
    """A TOML name map for a skeleton that no shipped family recognises."""
    force: bool = False
    """Redo clips whose outputs are up to date."""
    balance: bool = False
    """Move the centre of mass so that the zero-moment point stays on the stance soles, with low swing
    feet that the other foot cannot carry turned into sliding supports (README: Balance pass)."""
    start: float = 0.0
    """Retarget the source from this time on [s]."""
    end: float | None = None
    """Retarget the source up to this time [s] (default: its end)."""
    keep_rest_pose: bool = False
    """Keep a first frame that jumps to the second faster than a body moves (a rest pose that some
    exporters write before the take); by default it is dropped, with a warning."""

    def run(self) -> int:
        from tqdm import tqdm

        from robostriker.cli.render import retarget_summary_text
        from robostriker.retarget.ik.run import RetargetOptions, find_sources, run_batch

        sources = find_sources(self.inputs)
        options = RetargetOptions(
            fps=self.fps,
            mirror=self.mirror,
            solver=self.solver,
            config_file=self.config,
            unit=self.unit,
            up=self.up,
            name_map=self.name_map,
            force=self.force,
            balance=self.balance,
            start=self.start,
            end=self.end,
            keep_rest_pose=self.keep_rest_pose,
        )
        with tqdm(total=len(sources), unit="clip", desc="retarget", disable=len(sources) < 2) as bar:
            outcomes = run_batch(
                sources,
                self.out,
                options,
                jobs=self.jobs,
                executor=self.executor,
                progress=lambda _: bar.update(),
            )
        sys.stdout.write(retarget_summary_text(outcomes) + "\n")
        failed = [o for o in outcomes if o.status == "failed"]
        for o in failed:
            sys.stderr.write(f"error: {o.error}\n")
        return 1 if failed else 0


Command = (
    Annotated[Inspect, tyro.conf.subcommand("inspect")]
    | Annotated[Retarget, tyro.conf.subcommand("retarget")]
    | Annotated[Import, tyro.conf.subcommand("import")]
    | Annotated[Validate, tyro.conf.subcommand("validate")]
    | Annotated[Export, tyro.conf.subcommand("export")]
    | Annotated[Render, tyro.conf.subcommand("render")]
    | Annotated[Plot, tyro.conf.subcommand("plot")]
    | Annotated[LibraryCmd, tyro.conf.subcommand("library")]
    | Annotated[RobotCmd, tyro.conf.subcommand("robot")]
    | Annotated[Bout, tyro.conf.subcommand("bout")]
    | Annotated[Tournament, tyro.conf.subcommand("tournament")]
    | Annotated[TrainTracker, tyro.conf.subcommand("train-tracker")]
    | Annotated[TrainDistill, tyro.conf.subcommand("train-distill")]
    | Annotated[TrainWarmup, tyro.conf.subcommand("train-warmup")]
    | Annotated[TrainSelfplay, tyro.conf.subcommand("train-selfplay")]
    | Annotated[EvalTracker, tyro.conf.subcommand("eval-tracker")]
    | Annotated[EvalDistill, tyro.conf.subcommand("eval-distill")]
    | Annotated[EvalWarmup, tyro.conf.subcommand("eval-warmup")]
    | Annotated[ExportPolicy, tyro.conf.subcommand("export-policy")]
    | Annotated[ExportSkills, tyro.conf.subcommand("export-skills")]
    | Annotated[PlotLatents, tyro.conf.subcommand("plot-latents")]
)
