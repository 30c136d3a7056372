"""Deterministic, pickle-free ``.npz`` files.

``numpy.savez`` stamps each member with the current time, so saving the same arrays twice gives
different bytes. Content-addressed motion libraries need the same bytes for the same data, so members are
written here with a fixed timestamp and a fixed order. The files are ordinary npz files that
``numpy.load(path, allow_pickle=False)`` reads.
"""

from __future__ import annotations

import io
import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(
    path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray], *, compress: bool = True
) -> None:
    """Write ``arrays`` atomically (temp file, fsync, rename) in key order as given."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as raw:
            with zipfile.ZipFile(raw, "w") as zf:
                for key, value in arrays.items():
                    arr = np.asarray(value)
                    if arr.dtype == object:
                        raise ValueError(f"arrays[{key!r}]: object arrays need pickle and are not allowed")
                    buf = io.BytesIO()
                    # np.ascontiguousarray would turn a 0-d array into shape (1,); copy only when needed instead.
                    arr = arr if arr.flags.c_contiguous else arr.copy(order="C")
                    np.lib.format.write_array(buf, arr, allow_pickle=False)
                    info = zipfile.ZipInfo(f"{key}.npy", date_time=_EPOCH)
                    info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
                    info.external_attr = 0o644 << 16
                    zf.writestr(info, buf.getvalue())
            raw.flush()
            os.fsync(raw.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
