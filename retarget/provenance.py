"""Provenance: where a clip came from and what made it, recorded in every output."""

from __future__ import annotations

import hashlib
import os
import shlex
import sys
from importlib import metadata
from pathlib import Path


def toolkit_version() -> str:
    """The installed robostriker version (``"unknown"`` when run from a bare source tree)."""
    try:
        return metadata.version("robostriker")
    except metadata.PackageNotFoundError:
        return "unknown"


def file_sha256(path: str | os.PathLike[str], *, chunk: int = 1 << 20) -> str:
    """sha256 of a file's bytes, read in chunks so a large file never sits in memory."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def command_line() -> str:
    """The command that is running, quoted so it can be pasted back into a shell."""
    argv = list(sys.argv)
    if argv and argv[0].endswith(("main.py", "__main__.py")):
        argv[0] = "robostriker"
    else:
        argv[0] = Path(argv[0]).name if argv else "robostriker"
    return shlex.join(argv)
