"""Reference motions for tracking: library clips at the control rate, looked up in batches.

Clips are read only through the library API and a release version, so a training run names exactly the
data it saw. Every clip is resampled to the control rate and all of them are stored end to end in flat
arrays; clip ``c`` occupies rows ``offsets[c] : offsets[c] + lengths[c]``. A batch of (clip, frame)
pairs then becomes one fancy-indexing operation per array, with no Python loop over environments.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from robostriker.mocap import rotations as rot
from robostriker.mocap.errors import InputError
from robostriker.retarget.clip import RobotClip, load_clip
from robostriker.retarget.library.store import open_library
from robostriker.retarget.post import resample_grid, resample_qpos
from robostriker.retarget.robot import g1_model
from robostriker.retarget.robot.kinematics import clip_from_qpos, robot_body_names

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CONTROL_FPS = 50.0
"""Control rate of the tracking environment [Hz]: 200 Hz physics, 4 physics steps per action."""

HORIZON = 3
"""Number of future reference steps the actor observes beyond the current one."""


@dataclass(frozen=True)
class RobotState:
    """Kinematic state of a batch of robots (or of their references), world frame, wxyz quaternions.

    Every array shares the leading batch shape ``L`` (``(N,)`` for N environments, ``(N, K)`` for K
    steps of a reference window).

    Attributes:
        root_pos: (*L, 3) base position [m].
        root_quat: (*L, 4) base orientation, wxyz.
        joint_pos: (*L, 29) joint angles in the official G1 order [rad].
        joint_vel: (*L, 29) joint velocities [rad/s].
        body_pos_w: (*L, B, 3) body origins, bodies in MuJoCo order [m].
        body_quat_w: (*L, B, 4) body orientations, wxyz.
        body_lin_vel_w: (*L, B, 3) velocities of the body origins [m/s].
        body_ang_vel_w: (*L, B, 3) body angular velocities [rad/s].
    """

    root_pos: FloatArray
    root_quat: FloatArray
    joint_pos: FloatArray
    joint_vel: FloatArray
    body_pos_w: FloatArray
    body_quat_w: FloatArray
    body_lin_vel_w: FloatArray
    body_ang_vel_w: FloatArray


_FIELDS = tuple(RobotState.__dataclass_fields__)


class ReferenceMotion:
    """Clips of one library release at the control rate, concatenated for vectorised lookup.

    Attributes:
        names: (C,) clip names, sorted.
        body_names: (B,) body names in MuJoCo order, shared by every clip.
        fps: Control rate the clips were resampled to [Hz].
        lengths: (C,) frames per clip.
        offsets: (C,) first row of each clip in the concatenated arrays.
        frames: All clips end to end, as one :class:`RobotState` with leading shape (sum(lengths),).
        contacts: (sum(lengths), 2) left and right foot stance flags.
    """

    def __init__(
        self,
        clips: Sequence[RobotClip],
        *,
        names: Sequence[str],
        fps: float = CONTROL_FPS,
        dtype: type[np.floating] = np.float64,
    ) -> None:
        if not clips:
            raise ValueError("clips: expected at least one clip, got none")
        if len(names) != len(clips):
            raise ValueError(f"names: expected {len(clips)} names (one per clip), got {len(names)}")
        if fps <= 0:
            raise ValueError(f"fps: expected a positive control rate [Hz], got {fps}")
        body_names = clips[0].body_names
        for name, clip in zip(names, clips, strict=True):
            if clip.body_names != body_names:
                raise InputError(
                    f"body names differ from those of clip {names[0]!r}; every clip must come from one "
                    f"robot model (expected {len(body_names)} bodies, got {len(clip.body_names)})",
                    where=name,
                )
        model: mujoco.MjModel | None = None
        resampled: list[RobotClip] = []
        for clip in clips:
            if np.isclose(clip.fps, fps):
                resampled.append(clip)
                continue
            if model is None:
                model = g1_model.load_model(scene=False)
            resampled.append(_resample(clip, fps=fps, model=model))
        self.names: tuple[str, ...] = tuple(names)
        self.body_names: tuple[str, ...] = body_names
        self.fps = float(fps)
        self.lengths: IntArray = np.array([c.num_frames for c in resampled], dtype=np.int64)
        self.offsets: IntArray = np.concatenate(([0], np.cumsum(self.lengths)[:-1])).astype(np.int64)
        self.frames = RobotState(
            **{f: np.concatenate([getattr(c, f) for c in resampled]).astype(dtype) for f in _FIELDS}
        )
        self.contacts: NDArray[np.bool_] = np.concatenate([c.contacts for c in resampled])
        self._precompute_relative()
        logger.info(
            "reference: %d clips, %d frames at %g Hz (%.1f s)",
            len(self.names),
            int(self.lengths.sum()),
            self.fps,
            float((self.lengths - 1).sum() / self.fps),
        )

    @classmethod
    def from_library(
        cls,
        root: str | os.PathLike[str],
        *,
        version: str,
        names: Iterable[str] | None = None,
        tags: Iterable[str] | None = None,
        fps: float = CONTROL_FPS,
        dtype: type[np.floating] = np.float64,
    ) -> ReferenceMotion:
        """Load the clips of a release (all of them, or those named or tagged).

        Raises:
            InputError: The library, release or a named clip does not exist (the message lists those
                that do), or no clip of the release carries any of the tags.
        """
        library = open_library(root)
        tags = None if tags is None else list(tags)
        pairs = library.clips(version=version, names=names, tags=tags)
        if not pairs:
            present = sorted({t for e in library.list(version) for t in e.tags})
            raise InputError(
                f"no clip of release {version} carries any of the tags {', '.join(tags or [])} "
                f"(tags: {', '.join(present) or 'none'})",
                path=library.root,
            )
        return cls(
            [load_clip(path) for _, path in pairs],
            names=[e.name for e, _ in pairs],
            fps=fps,
            dtype=dtype,
        )

    def _precompute_relative(self) -> None:
        """Body poses in each frame's root frame, which the reward compares against at every step."""
        q_inv = rot.conj(self.frames.root_quat)[:, None, :]
        self.body_pos_b: FloatArray = rot.rotate(
            q_inv, self.frames.body_pos_w - self.frames.root_pos[:, None, :]
        )
        self.body_quat_b: FloatArray = rot.mul(q_inv, self.frames.body_quat_w)

    def relative(self, clip: IntArray, frame: IntArray) -> tuple[FloatArray, FloatArray]:
        """(N, B, 3) body positions [m] and (N, B, 4) orientations in the reference root frame."""
        rows = self.rows(clip, frame)[:, 0]
        return self.body_pos_b[rows], self.body_quat_b[rows]

    def single(self, index: int) -> ReferenceMotion:
        """Clip ``index`` as a reference of its own (views of this one's arrays, nothing recomputed)."""
        if not 0 <= index < self.num_clips:
            raise ValueError(f"index: expected a clip index in [0, {self.num_clips}), got {index}")
        start, length = int(self.offsets[index]), int(self.lengths[index])
        rows = slice(start, start + length)
        out = object.__new__(ReferenceMotion)
        out.names = (self.names[index],)
        out.body_names = self.body_names
        out.fps = self.fps
        out.lengths = np.array([length], dtype=np.int64)
        out.offsets = np.array([0], dtype=np.int64)
        out.frames = RobotState(**{f: getattr(self.frames, f)[rows] for f in _FIELDS})
        out.contacts = self.contacts[rows]
        out.body_pos_b = self.body_pos_b[rows]
        out.body_quat_b = self.body_quat_b[rows]
        return out

    @property
    def num_clips(self) -> int:
        return len(self.names)

    def clip_index(self, name: str) -> int:
        """Index of a clip by name."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"name: expected one of {', '.join(self.names)}, got {name!r}") from None

    def rows(self, clip: IntArray, frame: IntArray, *, steps: int = 0) -> IntArray:
        """Rows of ``frame + k`` for k = 0 .. steps, clamped at each clip's last frame.

        Args:
            clip: (N,) clip indices.
            frame: (N,) frame indices within the clips.
            steps: Future steps beyond the current one.

        Returns:
            (N, steps + 1) rows of the concatenated arrays.
        """
        clip = np.asarray(clip, dtype=np.int64)
        frame = np.asarray(frame, dtype=np.int64)
        if clip.shape != frame.shape or clip.ndim != 1:
            raise ValueError(
                f"clip, frame: expected two (N,) arrays, got shapes {clip.shape} and {frame.shape}"
            )
        if clip.size and (clip.min() < 0 or clip.max() >= self.num_clips):
            raise ValueError(
                f"clip: expected indices in [0, {self.num_clips}), got {clip.min()}..{clip.max()}"
            )
        if frame.size and frame.min() < 0:
            raise ValueError(f"frame: expected non-negative frame indices, got {frame.min()}")
        last = self.lengths[clip] - 1
        k = np.arange(steps + 1, dtype=np.int64)
        # Past the clip's end the reference holds its last frame, which is what the policy should do
        # until the episode is cut by the time-out.
        local = np.minimum(frame[:, None] + k[None, :], last[:, None])
        return self.offsets[clip][:, None] + local

    def state(self, clip: IntArray, frame: IntArray) -> RobotState:
        """The reference at the current step, leading shape (N,)."""
        rows = self.rows(clip, frame)[:, 0]
        return RobotState(**{f: getattr(self.frames, f)[rows] for f in _FIELDS})

    def window(self, clip: IntArray, frame: IntArray, *, steps: int = HORIZON) -> RobotState:
        """The reference at the current step and the next ``steps``, leading shape (N, steps + 1)."""
        rows = self.rows(clip, frame, steps=steps)
        return RobotState(**{f: getattr(self.frames, f)[rows] for f in _FIELDS})

    def at_end(self, clip: IntArray, frame: IntArray) -> NDArray[np.bool_]:
        """(N,) whether each frame is at or past its clip's last frame."""
        return np.asarray(frame) >= self.lengths[np.asarray(clip)] - 1

    def sample_starts(self, rng: np.random.Generator, n: int) -> tuple[IntArray, IntArray]:
        """Reference state initialisation: ``n`` uniform random start times over all clip frames.

        Each frame of the release is equally likely (a long clip gets more starts than a short one), and
        the last frame of a clip is left out because an episode starting there would end at once.

        Returns:
            (n,) clip indices and (n,) frame indices.
        """
        if n < 0:
            raise ValueError(f"n: expected a non-negative number of starts, got {n}")
        usable = np.maximum(self.lengths - 1, 1)
        row = rng.integers(0, int(usable.sum()), size=n)
        ends = np.cumsum(usable)
        clip = np.searchsorted(ends, row, side="right").astype(np.int64)
        frame = (row - (ends[clip] - usable[clip])).astype(np.int64)
        return clip, frame


def _resample(clip: RobotClip, *, fps: float, model: mujoco.MjModel) -> RobotClip:
    """The clip on the time grid ``k / fps``: configurations interpolated, then body states and
    velocities recomputed by forward kinematics so that they stay consistent with the new rate."""
    names = robot_body_names(model)
    if names != clip.body_names:
        raise InputError(
            f"clip bodies do not match the G1 model's ({len(clip.body_names)} vs {len(names)}); "
            "the clip was made for another robot model"
        )
    qpos = resample_qpos(clip.qpos, fps_in=clip.fps, fps_out=fps)
    # Stance flags are not interpolated: the nearest source frame decides.
    i0, w = resample_grid(clip.num_frames, fps_in=clip.fps, fps_out=fps)
    nearest = np.minimum(i0 + (w >= 0.5), clip.num_frames - 1) if clip.num_frames > 1 else np.zeros(1, int)
    return clip_from_qpos(
        model,
        qpos,
        fps=fps,
        contacts=clip.contacts[nearest],
        provenance=clip.provenance,
        source_fps=clip.source_fps,
    )
