"""Crash-safe file primitives of the motion library: atomic writes and the writer lock.

Every file in a library is written the same way: the bytes go to a temp file in the destination folder,
the temp file is flushed and fsynced, renamed over (or linked to) its final name, and the folder is
fsynced so that the rename itself survives a power cut. A reader therefore sees either the old file or
the new one, never a half-written one, and a process killed at any point leaves at most a stray
``*.tmp`` file behind.

Writers serialise on an ``fcntl.flock`` of ``DIR/.lock``. The kernel drops the lock when its holder
exits, however it exits (SIGKILL included), so a crashed writer never leaves a stale lock to clean up.
``flock`` is advisory and is not reliable on every network file system; keep a library that several
machines write at once on a local disk and carry it with git, DVC or rsync instead.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from robostriker.mocap.errors import InputError

TEMP_SUFFIX = ".tmp"
LOCK_NAME = ".lock"


def fsync_dir(folder: Path) -> None:
    """Flush a folder's entries (new names, renames, deletions) to disk."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(
    path: Path,
    data: bytes,
    *,
    exclusive: bool = False,
    mode: int = 0o644,
    before_commit: Callable[[], None] | None = None,
) -> None:
    """Write ``data`` to ``path`` so that ``path`` holds either its old bytes or all of ``data``.

    Args:
        path: Destination file; its folder must exist.
        data: The new contents.
        exclusive: Refuse to replace an existing file (``FileExistsError``). The file is published with
            ``os.link``, which fails rather than replaces, so even a writer that ignores the lock cannot
            overwrite it.
        mode: Permission bits of the new file (temp files start as 0o600, too strict for a shared folder).
        before_commit: Called after the temp file is durable and before it takes the final name; the
            crash tests use it to stop a writer at the worst moment.
    """
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), mode)
            os.fsync(f.fileno())
        if before_commit is not None:
            before_commit()
        if exclusive:
            os.link(tmp, path)
            tmp.unlink()
        else:
            os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path, *, chunk: int = 1 << 20) -> str:
    """sha256 of a file, read in chunks so a large clip never sits in memory twice."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def writer_lock(root: Path, *, timeout_s: float = 120.0, poll_s: float = 0.02) -> Iterator[None]:
    """Hold the library's exclusive writer lock for the ``with`` block.

    The lock is not re-entrant: ``flock`` locks belong to an open file, so a second ``writer_lock`` in
    the same process waits for the first one like any other writer would.

    Args:
        root: The library folder.
        timeout_s: How long to wait for another writer [s].
        poll_s: Interval between attempts [s].

    Raises:
        InputError: Another writer held the lock for longer than ``timeout_s``.
    """
    lock_path = root / LOCK_NAME
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise InputError(
                        f"another process has held the library's writer lock for over {timeout_s:g} s; "
                        "wait for it to finish and try again",
                        path=lock_path,
                    ) from None
                time.sleep(poll_s)
        yield
    finally:
        # Closing the descriptor releases the lock.
        os.close(fd)
