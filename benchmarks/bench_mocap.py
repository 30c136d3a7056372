"""Benchmark the BVH reader and forward kinematics on the real clips in ``../shared/mocap``.

For every ``.bvh`` file it reports the size, the parse rate of :func:`robostriker.mocap.bvh.read_bvh`
(file to :class:`~robostriker.mocap.motion.Motion`) and the rate of :meth:`Motion.global_transforms`
over all joints, each the best of ``--repeat`` runs, then the totals.

Both run on one core: the code is single-threaded (numpy ufuncs and its text parser), which the CPU
column shows, since a process using more than one core would spend more CPU time than wall time. On a
busy machine the wall-clock rate drops while the CPU-time rate stays close to what one idle core does.

Usage::

    python benchmarks/bench_mocap.py [--clips DIR] [--repeat N] [--tokenizers]

``--tokenizers`` also times the candidate ways of turning the frame text into numbers, which is how
the reader's choice of ``np.loadtxt`` was made.
"""

from __future__ import annotations

import argparse
import functools
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from robostriker.mocap.bvh import read_bvh

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "mocap"


def best_time(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Shortest wall time and shortest CPU time of ``repeat`` calls [s]."""
    wall = cpu = float("inf")
    for _ in range(repeat):
        start_wall, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - start_wall)
        cpu = min(cpu, time.process_time() - start_cpu)
    return wall, cpu


def bench_files(files: list[Path], clips: Path, repeat: int, console: Console) -> None:
    table = Table(title=f"BVH parse and FK, best of {repeat}")
    columns = (
        "file",
        "size [MB]",
        "frames",
        "joints",
        "parse [MB/s]",
        "parse, CPU time [MB/s]",
        "FK [frames/s]",
    )
    for column in columns:
        # escape(): rich would read "[frames/s]" as a style tag and drop it.
        table.add_column(escape(column), justify="left" if column == "file" else "right")
    total_bytes, total_frames = 0, 0
    total_parse, total_parse_cpu, total_fk = 0.0, 0.0, 0.0
    for path in files:
        size = path.stat().st_size
        parse, parse_cpu = best_time(functools.partial(read_bvh, path), repeat)
        motion = read_bvh(path)
        fk, _ = best_time(motion.global_transforms, repeat)
        table.add_row(
            path.relative_to(clips).as_posix(),
            f"{size / 1e6:.3f}",
            str(motion.num_frames),
            str(motion.skeleton.num_joints),
            f"{size / 1e6 / parse:.1f}",
            f"{size / 1e6 / parse_cpu:.1f}",
            f"{motion.num_frames / fk:,.0f}",
        )
        total_bytes += size
        total_frames += motion.num_frames
        total_parse += parse
        total_parse_cpu += parse_cpu
        total_fk += fk
    table.add_section()
    table.add_row(
        "total",
        f"{total_bytes / 1e6:.3f}",
        str(total_frames),
        "",
        f"{total_bytes / 1e6 / total_parse:.1f}",
        f"{total_bytes / 1e6 / total_parse_cpu:.1f}",
        f"{total_frames / total_fk:,.0f}",
    )
    console.print(table)


def bench_tokenizers(path: Path, repeat: int, console: Console) -> None:
    """Time the ways of reading the frame block of ``path`` into floats."""
    text = path.read_text()
    start = text.index("\n", text.index("Frame Time")) + 1
    body = text[start:]
    candidates: dict[str, Callable[[], object]] = {
        "np.loadtxt(lines) (used)": lambda: np.loadtxt(body.split("\n"), comments=None, ndmin=2),
        "np.fromstring(sep=' ')": lambda: np.fromstring(body, sep=" "),
        "np.array(str.split(), float)": lambda: np.array(body.split(), dtype=np.float64),
        "np.fromiter(map(float, ...))": lambda: np.fromiter(map(float, body.split()), dtype=np.float64),
    }
    table = Table(
        title=f"Frame-text tokenizers on {path.name} ({len(body) / 1e6:.2f} MB), best of {repeat}",
        min_width=70,
    )
    table.add_column("method")
    table.add_column("MB/s", justify="right")
    for name, fn in candidates.items():
        table.add_row(name, f"{len(body) / 1e6 / best_time(fn, repeat)[0]:.1f}")
    console.print(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="folder searched for .bvh files")
    parser.add_argument("--repeat", type=int, default=3, help="runs per measurement; the best is kept")
    parser.add_argument("--tokenizers", action="store_true", help="also compare frame-text tokenizers")
    args = parser.parse_args()

    files = sorted(args.clips.rglob("*.bvh")) if args.clips.is_dir() else []
    if not files:
        sys.exit(f"no .bvh files under {args.clips}: the benchmark needs the shared third-party clips there")
    # The boxing clip's frame-count warning would repeat once per run and break up the table.
    logging.getLogger("robostriker.mocap.bvh").setLevel(logging.ERROR)

    console = Console()
    if not console.is_terminal:
        console = Console(width=140)  # Piped output: wide enough that file names are not cut.
    console.print(f"numpy {np.__version__}")
    bench_files(files, args.clips, args.repeat, console)
    if args.tokenizers:
        bench_tokenizers(max(files, key=lambda p: p.stat().st_size), args.repeat, console)


if __name__ == "__main__":
    main()
