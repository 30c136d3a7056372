"""Batched work split into contiguous chunks, one per thread: the stepping loop of every batched simulator.

MuJoCo releases the GIL inside ``mj_step``, so a thread pool over chunks of environments steps them in
parallel without copying state between processes. With one thread the work runs inline.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def available_cpus() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class ChunkPool:
    """``n`` items in ``threads`` contiguous chunks (at most one per item; default: the CPUs this process
    may use), each chunk handed to a worker thread."""

    def __init__(self, n: int, threads: int | None = None) -> None:
        self.threads = max(1, min(available_cpus() if threads is None else threads, n))
        bounds = np.linspace(0, n, self.threads + 1).astype(int)
        self.chunks = [range(bounds[i], bounds[i + 1]) for i in range(self.threads)]
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None

    def map(self, fn: Callable[..., None], *args: object) -> None:
        """Run ``fn(chunk, *args)`` on every chunk and wait for all of them (re-raising their errors)."""
        if self._pool is None:
            fn(self.chunks[0], *args)
            return
        for f in [self._pool.submit(fn, chunk, *args) for chunk in self.chunks]:
            f.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
