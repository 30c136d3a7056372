"""Deterministic, pickle-free ``.npz`` files.

``numpy.savez`` stamps each member with the current time, so saving the same arrays twice gives
different bytes. Content-addressed motion libraries need the same bytes for the same data, so members are
written here with a fixed timestamp and a fixed order. The files are ordinary npz files that
``numpy.load(path, allow_pickle=False)`` reads.
"""

from __future__ import annotations

import io
import os
import zipfile
from collections.abc import Mapping
from typing import Any

import numpy as np

from robostriker.mocap.atomic import atomic_write

_EPOCH = (1980, 1, 1, 0, 0, 0)


def write_npz(path: str | os.PathLike[str], arrays: Mapping[str, Any], *, compress: bool = True) -> None:
    """Write ``arrays`` atomically (see :mod:`robostriker.mocap.atomic`) in key order as given."""
    buf = io.BytesIO()
    # Level 1 deflate: most of the size gain of the default level at a fraction of its time (a long
    # clip's body arrays take about a second at level 6).
    with zipfile.ZipFile(buf, "w") as zf:
        for key, value in arrays.items():
            arr = np.asarray(value)
            if arr.dtype == object:
                raise ValueError(f"arrays[{key!r}]: object arrays need pickle and are not allowed")
            member = io.BytesIO()
            # np.ascontiguousarray would turn a 0-d array into shape (1,); copy only when needed instead.
            arr = arr if arr.flags.c_contiguous else arr.copy(order="C")
            np.lib.format.write_array(member, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue(), compresslevel=1 if compress else None)
    atomic_write(path, buf.getvalue())
