"""The bookkeeping of a training run folder that every trainer shares: checkpoints, ``metrics.csv``, the
new-or-resumed decision (:func:`open_run`) and the iteration loop (:func:`run_iterations`).

A run folder keeps its checkpoints as ``checkpoints/model_<iteration>.pt`` and one ``metrics.csv`` row per
iteration. Rows are appended and synced one at a time; a run killed after its last checkpoint leaves rows
that the resumed run first cuts off (:func:`truncate_metrics`), so the file again holds exactly the
iterations the run has done.

A run asked to stop (SIGTERM, as ``timeout`` sends at the end of a budget, or Ctrl-C) finishes the iteration
it is in, writes a checkpoint of it and returns, so that a budgeted run loses no work; a second request
stops it at once.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import logging
import math
import os
import re
import signal
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

from robostriker.mocap.atomic import atomic_write
from robostriker.mocap.errors import InputError

METRICS_FILE = "metrics.csv"
C = TypeVar("C")
_CKPT = re.compile(r"model_(\d+)\.pt$")


def checkpoints(run_dir: str | os.PathLike[str]) -> list[tuple[int, Path]]:
    """(iteration, path) of the checkpoints in a run folder, oldest first."""
    folder = Path(run_dir) / "checkpoints"
    found = [(int(m.group(1)), p) for p in folder.glob("model_*.pt") if (m := _CKPT.search(p.name))]
    return sorted(found)


def read_run_config(run_dir: str | os.PathLike[str], cls: type[C], *, kind: str, label: str) -> C:
    """The ``cls`` config that a trainer of ``kind`` saved in a run folder's ``config.json`` (under the key
    ``kind``); ``label`` names the kind of run in the errors (``"warm-up"``, ...).

    Raises:
        InputError: No ``config.json``, a run of another kind, or a config that does not parse.
    """
    import json

    from robostriker.skills import configio

    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise InputError(f"not a {label} run folder (no config.json)", path=Path(run_dir))
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise InputError(f"unreadable run config: {exc}", path=path) from None
    if not isinstance(data, dict) or data.get("kind") != kind:
        found = data.get("kind", "tracker") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"not a {label} run (its kind is {found!r})", path=path)
    try:
        return configio.from_dict(cls, data[kind], where=kind)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"unreadable run config: {exc}", path=path) from None


def checkpoint_path(run_dir: str | os.PathLike[str], iteration: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"model_{iteration:06d}.pt"


def prune_checkpoints(run_dir: str | os.PathLike[str], *, keep_every: int, newest: int = 3) -> None:
    """Delete old checkpoints except the ``newest`` and those at multiples of ``keep_every``."""
    for it, old in checkpoints(run_dir)[:-newest]:
        if it % keep_every != 0:
            old.unlink(missing_ok=True)


def resolve_checkpoint(
    run_dir: str | os.PathLike[str], checkpoint: str | os.PathLike[str] | None = None
) -> Path:
    """``checkpoint`` if given, else the newest checkpoint of the run folder."""
    if checkpoint is not None:
        return Path(checkpoint)
    found = checkpoints(run_dir)
    if not found:
        raise InputError("the run has no checkpoint yet", path=Path(run_dir))
    return found[-1][1]


def start_metrics(path: Path, columns: Sequence[str]) -> None:
    """A new ``metrics.csv`` holding only the header."""
    with open(path, "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerow(columns)


def append_row(path: Path, row: Mapping[str, Any], columns: Sequence[str]) -> None:
    """Append one row (floats to 6 significant digits), synced to disk before returning."""
    values = [f"{v:.6g}" if isinstance(v, float) else v for v in (row.get(k, "") for k in columns)]
    with open(path, "a", newline="") as f:
        csv.writer(f, lineterminator="\n").writerow(values)
        f.flush()
        os.fsync(f.fileno())


def truncate_metrics(path: Path, last_iteration: int, columns: Sequence[str]) -> tuple[str, ...]:
    """Drop rows after ``last_iteration`` (written by a killed run after its last checkpoint).

    Returns:
        The file's columns, which new rows must follow: a run begun by an older toolkit keeps its own
        (``columns`` where the file is missing and is started anew).
    """
    if not path.exists():
        start_metrics(path, columns)
        return tuple(columns)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    keep = [rows[0]] + [r for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= last_iteration]
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(keep)
    atomic_write(path, buf.getvalue())
    return tuple(rows[0])


def read_metrics(run_dir: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a run's ``metrics.csv``."""
    with open(Path(run_dir) / METRICS_FILE, newline="") as f:
        return list(csv.DictReader(f))


def open_run(
    cfg: C | None,
    run: Path,
    *,
    resume: bool,
    iterations: int | None,
    read_config: Callable[[Path], C],
    config_file: str = "config.json",
) -> tuple[C, Path | None]:
    """The config a run goes on with and, when resuming, its newest checkpoint.

    Args:
        cfg: The new run's config; with ``resume`` it may be None (the saved one is read).
        run: The run folder.
        resume: Continue the run in ``run``.
        iterations: With ``resume``, a new total iteration count (default: the saved one).
        read_config: Reads the saved config of a run folder.
        config_file: The run folder's config file, whose presence marks an existing run.

    Raises:
        InputError: A new run would overwrite an existing one, or a resumed run has no checkpoint.
        ValueError: No config for a new run.
    """
    if resume:
        saved = read_config(run)
        cfg = saved if cfg is None else cfg
        if iterations is not None:
            cfg = dataclasses.replace(cfg, iterations=iterations)  # type: ignore[type-var]
        found = checkpoints(run)
        if not found:
            raise InputError("nothing to resume: the run has no checkpoint yet", path=run)
        return cfg, found[-1][1]
    if cfg is None:
        raise ValueError("cfg: expected a config for a new run, got None")
    if (run / config_file).exists():
        raise InputError("a run already exists here; continue it with --resume or pick another -o", path=run)
    return cfg, None


@contextlib.contextmanager
def stop_requests() -> Iterator[list[int]]:
    """While active, SIGTERM and SIGINT only record themselves in the yielded list (the signal numbers),
    and restore the previous handlers, so that a second signal acts as it would have. Outside the main
    thread, where Python cannot take signals, the list stays empty."""
    requests: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield requests
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}

    def record(signum: int, _frame: object) -> None:
        requests.append(signum)
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    for sig in previous:
        signal.signal(sig, record)
    try:
        yield requests
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_iterations(
    run: Path,
    *,
    start: int,
    iterations: int,
    save_every: int,
    iteration: Callable[[int], Mapping[str, Any]],
    save: Callable[[int], Path],
    columns: Sequence[str],
    tag: str,
    plot: Callable[[], object],
    on_iteration: Callable[[dict[str, Any]], None] | None = None,
    last: Path | None = None,
) -> Path:
    """The loop every trainer runs: iterations ``start + 1 .. iterations``, each row appended to
    ``metrics.csv`` and its finite float figures written to TensorBoard under ``tag/``, a checkpoint
    (``save``) and the learning curve (``plot``) every ``save_every`` iterations and at the last one, and
    at the iteration during which a stop was asked for (see the module docstring).

    Returns:
        The newest checkpoint (``last`` when no iteration was left).

    Raises:
        InputError: The run was already complete and no checkpoint was given.
    """
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run / "tb"), purge_step=start + 1 if start else None)
    try:
        with stop_requests() as stop:
            for it in range(start + 1, iterations + 1):
                row = dict(iteration(it))
                append_row(run / METRICS_FILE, row, columns)
                for key, value in row.items():
                    if key != "iteration" and isinstance(value, float) and math.isfinite(value):
                        writer.add_scalar(f"{tag}/{key}", value, it)
                if on_iteration is not None:
                    on_iteration(row)
                if it % save_every == 0 or it == iterations or stop:
                    writer.flush()
                    last = save(it)
                    plot()
                if stop:
                    logging.getLogger(__name__).warning(
                        "%s: stopped by %s after iteration %d, checkpoint saved; --resume %s continues it",
                        run,
                        signal.Signals(stop[0]).name,
                        it,
                        run,
                    )
                    break
    finally:
        writer.close()
    if last is None:
        raise InputError("the run is already complete; raise --iterations to continue it", path=run)
    return last


def begin_run(
    run: Path,
    newest: Path | None,
    *,
    load: Callable[[Path], int],
    config: Callable[[], Mapping[str, Any]],
    columns: Sequence[str],
    config_file: str = "config.json",
) -> tuple[int, tuple[str, ...]]:
    """Set a run folder up for :func:`run_iterations`: restore ``newest`` (``load`` returns its iteration)
    and cut ``metrics.csv`` back to it, or, for a new run, write the resolved ``config()`` and a fresh
    ``metrics.csv``.

    Returns:
        The iteration to continue from, and the columns new rows must follow.
    """
    import json

    if newest is not None:
        start = load(newest)
        logging.getLogger(__name__).info("resuming %s at iteration %d", run, start)
        return start, truncate_metrics(run / METRICS_FILE, start, columns)
    run.mkdir(parents=True, exist_ok=True)
    atomic_write(run / config_file, json.dumps(config(), indent=2, sort_keys=True) + "\n")
    start_metrics(run / METRICS_FILE, columns)
    return 0, tuple(columns)
