"""Crash-safe file writes for every output of the toolkit.

A file is written to a temporary name in its destination folder, flushed and fsynced, then renamed over
(or, when it must not replace anything, linked to) its final name, and the folder is fsynced so that the
rename survives a power cut. A reader therefore sees the old file or the new one, never half of one, and
a process killed at any point leaves at most a stray ``.<name>.<random>.tmp`` file behind.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path

TEMP_SUFFIX = ".tmp"


def default_mode() -> int:
    """The permission bits a plain ``open()`` would give a new file under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (new names, renames, deletions) to disk."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_path(path: Path, *, keep_suffix: bool = False) -> Path:
    """A fresh temporary name beside ``path`` (``keep_suffix`` ends it in ``path``'s suffix too, for
    tools such as ffmpeg that choose the format from the extension)."""
    tail = f"{TEMP_SUFFIX}{path.suffix}" if keep_suffix else TEMP_SUFFIX
    return path.with_name(f".{path.stem if keep_suffix else path.name}.{secrets.token_hex(6)}{tail}")


def _commit(tmp: Path, path: Path, *, exclusive: bool) -> None:
    if exclusive:
        # os.link fails rather than replaces, so even a writer that ignores locks cannot overwrite it.
        os.link(tmp, path)
        tmp.unlink()
    else:
        os.replace(tmp, path)
    fsync_dir(path.parent)


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike[str],
    *,
    exclusive: bool = False,
    mode: int | None = None,
    keep_suffix: bool = False,
) -> Iterator[Path]:
    """Yield a temporary path to write; on success it takes ``path``'s name, on failure it is removed.

    For writers that need a file name of their own (savefig, an ffmpeg pipe, a streamed XML file). The
    folder is created if needed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path, keep_suffix=keep_suffix)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, default_mode() if mode is None else mode)
        _commit(tmp, path, exclusive=exclusive)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(
    path: str | os.PathLike[str],
    data: bytes | str,
    *,
    exclusive: bool = False,
    mode: int | None = None,
    before_commit: Callable[[], None] | None = None,
) -> None:
    """Write ``data`` (text is UTF-8 with ``\\n`` line ends) so that ``path`` holds its old bytes or all
    of ``data``.

    Args:
        path: Destination file; its folder is created if needed.
        data: The new contents.
        exclusive: Refuse to replace an existing file (``FileExistsError``).
        mode: Permission bits (default: what ``open()`` would give under the umask).
        before_commit: Called after the temp file is durable and before it takes the final name; crash
            tests use it to stop a writer at the worst moment.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    tmp = temp_path(path)
    try:
        with open(tmp, "xb") as f:
            f.write(raw)
            f.flush()
            os.fchmod(f.fileno(), default_mode() if mode is None else mode)
            os.fsync(f.fileno())
        if before_commit is not None:
            before_commit()
        _commit(tmp, path, exclusive=exclusive)
    finally:
        tmp.unlink(missing_ok=True)
