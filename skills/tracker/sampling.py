"""Adaptive start-time sampling: start more episodes where the policy fails (BeyondMimic's idea).

The frames of every clip are cut into bins of ``bin_s`` seconds. Each failure (an early termination) is
counted against the bin in which it happened, and an exponential moving average of those counts gives a
failure weight per bin. Starts are then drawn from a mixture: with probability ``uniform_ratio`` uniformly
over all frames, otherwise from the failure weights smoothed a few bins backwards, because the state that
leads into a failure lies a little before it. With no failures yet, sampling is uniform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AdaptiveSamplingConfig:
    """Attributes:
    enabled: Sample adaptively; when off, starts are uniform over all frames.
    bin_s: Bin length [s].
    uniform_ratio: Share of starts drawn uniformly, whatever the failures.
    ema: Weight of the newest failure counts in the moving average, per control step.
    kernel_bins: How many earlier bins a bin's failures also raise (with weights 0.5^k).
    """

    enabled: bool = True
    bin_s: float = 1.0
    uniform_ratio: float = 0.1
    ema: float = 0.01
    kernel_bins: int = 1

    def __post_init__(self) -> None:
        if self.bin_s <= 0:
            raise ValueError(f"bin_s: expected a positive bin length [s], got {self.bin_s}")
        if not 0.0 <= self.uniform_ratio <= 1.0:
            raise ValueError(f"uniform_ratio: expected a value in [0, 1], got {self.uniform_ratio}")
        if not 0.0 < self.ema <= 1.0:
            raise ValueError(f"ema: expected a value in (0, 1], got {self.ema}")


class AdaptiveSampler:
    """Start times over clips of the given lengths [frames] at ``fps`` [Hz]."""

    def __init__(
        self, lengths: IntArray, *, fps: float, cfg: AdaptiveSamplingConfig = AdaptiveSamplingConfig()
    ):
        self.cfg = cfg
        self.usable = np.maximum(np.asarray(lengths, dtype=np.int64) - 1, 1)
        self.bin_frames = max(1, round(cfg.bin_s * fps))
        bins_per_clip = -(-self.usable // self.bin_frames)
        self.first_bin = np.concatenate(([0], np.cumsum(bins_per_clip)[:-1])).astype(np.int64)
        self.num_bins = int(bins_per_clip.sum())
        self.bin_clip = np.repeat(np.arange(len(self.usable)), bins_per_clip)
        self.bin_start = np.concatenate([np.arange(b) * self.bin_frames for b in bins_per_clip]).astype(
            np.int64
        )
        self.bin_size = np.minimum(self.bin_frames, self.usable[self.bin_clip] - self.bin_start)
        self.failure_rate = np.zeros(self.num_bins)
        self._counts = np.zeros(self.num_bins)

    def bins_of(self, clip: IntArray, frame: IntArray) -> IntArray:
        """Bin index of each (clip, frame) pair."""
        local = np.minimum(np.asarray(frame), self.usable[clip] - 1) // self.bin_frames
        return self.first_bin[clip] + local

    def record_failures(self, clip: IntArray, frame: IntArray) -> None:
        """Count early terminations at these (clip, frame) pairs."""
        if len(clip):
            np.add.at(self._counts, self.bins_of(clip, frame), 1.0)

    def update(self) -> None:
        """Fold this step's counts into the moving average (once per control step)."""
        if self.cfg.enabled:
            self.failure_rate += self.cfg.ema * (self._counts - self.failure_rate)
        self._counts[:] = 0.0

    def probabilities(self) -> FloatArray:
        """(num_bins,) probability of starting in each bin."""
        uniform = self.bin_size / self.bin_size.sum()
        weights = self.failure_rate.copy()
        if not self.cfg.enabled or weights.sum() <= 0:
            return uniform
        smoothed = weights.copy()
        for k in range(1, self.cfg.kernel_bins + 1):
            # A bin also inherits the failures of the bin k later within the same clip.
            later = np.zeros_like(weights)
            later[:-k] = weights[k:]
            same_clip = np.zeros(self.num_bins, dtype=bool)
            same_clip[:-k] = self.bin_clip[:-k] == self.bin_clip[k:]
            smoothed += 0.5**k * np.where(same_clip, later, 0.0)
        adaptive = smoothed / smoothed.sum()
        return self.cfg.uniform_ratio * uniform + (1.0 - self.cfg.uniform_ratio) * adaptive

    def sample(self, rng: np.random.Generator, n: int) -> tuple[IntArray, IntArray]:
        """``n`` start times: (n,) clip indices and (n,) frame indices."""
        b = rng.choice(self.num_bins, size=n, p=self.probabilities())
        frame = self.bin_start[b] + (rng.random(n) * self.bin_size[b]).astype(np.int64)
        return self.bin_clip[b].astype(np.int64), frame

    def state_dict(self) -> dict[str, FloatArray]:
        return {"failure_rate": self.failure_rate.copy()}

    def load_state_dict(self, state: dict[str, FloatArray]) -> None:
        if state["failure_rate"].shape != self.failure_rate.shape:
            raise ValueError(
                f"failure_rate: expected {self.failure_rate.shape[0]} bins, got {state['failure_rate'].shape}"
            )
        self.failure_rate[:] = state["failure_rate"]
