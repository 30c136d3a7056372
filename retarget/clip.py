"""The robot clip: the toolkit's own motion format, one ``.npz`` per clip.

Every array is world frame, SI units, quaternions wxyz, bodies in MuJoCo order (world excluded) and
joints in the official G1 order. Provenance is a JSON string, so the file loads with
``numpy.load(path, allow_pickle=False)`` in any tool.

Keys:
    fps () float64 [Hz]; source_fps () float64 [Hz]
    joint_names (29,) str; body_names (B,) str
    root_pos (T, 3) [m]; root_quat (T, 4) wxyz
    joint_pos (T, 29) [rad]; joint_vel (T, 29) [rad/s]
    body_pos_w (T, B, 3) [m]; body_quat_w (T, B, 4) wxyz
    body_lin_vel_w (T, B, 3) [m/s] (velocity of the body origin); body_ang_vel_w (T, B, 3) [rad/s]
    contacts (T, 2) bool: stance flags of the left and right foot
    human_names (K,) str; human_pos_w (T, K, 3) [m]: the source skeleton's canonical joints (for viewing)
    provenance () str: JSON (source file and sha256, rates, mapping config and hash, robot model hash,
        toolkit version, command line, and anything an importer adds)
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robostriker.mocap.errors import InputError
from robostriker.retarget.npz import write_npz

FloatArray = NDArray[np.float64]

FORMAT_VERSION = 1


@dataclass(frozen=True)
class RobotClip:
    """A robot motion clip (see the module docstring for units and frames)."""

    fps: float
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    root_pos: FloatArray
    root_quat: FloatArray
    joint_pos: FloatArray
    joint_vel: FloatArray
    body_pos_w: FloatArray
    body_quat_w: FloatArray
    body_lin_vel_w: FloatArray
    body_ang_vel_w: FloatArray
    contacts: NDArray[np.bool_]
    provenance: dict[str, Any] = field(default_factory=dict)
    source_fps: float = 0.0
    human_names: tuple[str, ...] = ()
    human_pos_w: FloatArray | None = None

    def __post_init__(self) -> None:
        T = self.root_pos.shape[0]
        J, B = len(self.joint_names), len(self.body_names)
        expect = {
            "root_pos": (T, 3),
            "root_quat": (T, 4),
            "joint_pos": (T, J),
            "joint_vel": (T, J),
            "body_pos_w": (T, B, 3),
            "body_quat_w": (T, B, 4),
            "body_lin_vel_w": (T, B, 3),
            "body_ang_vel_w": (T, B, 3),
            "contacts": (T, 2),
        }
        for key, shape in expect.items():
            got = getattr(self, key).shape
            if got != shape:
                raise ValueError(f"{key}: expected shape {shape}, got {got}")
        if self.human_pos_w is not None and self.human_pos_w.shape != (T, len(self.human_names), 3):
            raise ValueError(
                f"human_pos_w: expected shape {(T, len(self.human_names), 3)}, got {self.human_pos_w.shape}"
            )

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last frame [s]."""
        return (self.num_frames - 1) / self.fps

    @property
    def qpos(self) -> FloatArray:
        """(T, 7 + 29) MuJoCo configurations."""
        return np.concatenate((self.root_pos, self.root_quat, self.joint_pos), axis=1)


def save_clip(clip: RobotClip, path: str | os.PathLike[str]) -> None:
    """Write a clip atomically with deterministic bytes (same clip, same file)."""
    arrays: dict[str, Any] = {
        "format_version": np.int64(FORMAT_VERSION),
        "fps": np.float64(clip.fps),
        "source_fps": np.float64(clip.source_fps),
        "joint_names": np.array(clip.joint_names, dtype=str),
        "body_names": np.array(clip.body_names, dtype=str),
        "root_pos": clip.root_pos.astype(np.float64),
        "root_quat": clip.root_quat.astype(np.float64),
        "joint_pos": clip.joint_pos.astype(np.float64),
        "joint_vel": clip.joint_vel.astype(np.float64),
        "body_pos_w": clip.body_pos_w.astype(np.float64),
        "body_quat_w": clip.body_quat_w.astype(np.float64),
        "body_lin_vel_w": clip.body_lin_vel_w.astype(np.float64),
        "body_ang_vel_w": clip.body_ang_vel_w.astype(np.float64),
        "contacts": clip.contacts.astype(bool),
        "provenance": np.array(json.dumps(clip.provenance, sort_keys=True)),
    }
    if clip.human_pos_w is not None:
        arrays["human_names"] = np.array(clip.human_names, dtype=str)
        arrays["human_pos_w"] = clip.human_pos_w.astype(np.float64)
    write_npz(path, arrays)


_REQUIRED = (
    "fps",
    "joint_names",
    "body_names",
    "root_pos",
    "root_quat",
    "joint_pos",
    "joint_vel",
    "body_pos_w",
    "body_quat_w",
    "body_lin_vel_w",
    "body_ang_vel_w",
    "contacts",
)


def load_clip(path: str | os.PathLike[str]) -> RobotClip:
    """Read a clip written by :func:`save_clip`.

    Raises:
        InputError: The file is not an npz, a key is missing, or an array has the wrong shape.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _REQUIRED if k not in z.files]
            if missing:
                raise InputError(
                    f"not a robostriker clip: missing keys {', '.join(missing)} (has {', '.join(z.files)})",
                    path=path,
                )
            arr = {k: z[k] for k in z.files}
    except InputError:
        raise
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"cannot read as npz: {exc}", path=path) from None
    try:
        provenance = json.loads(str(arr["provenance"])) if "provenance" in arr else {}
        return RobotClip(
            fps=float(arr["fps"]),
            source_fps=float(arr.get("source_fps", arr["fps"])),
            joint_names=tuple(str(n) for n in arr["joint_names"]),
            body_names=tuple(str(n) for n in arr["body_names"]),
            root_pos=arr["root_pos"].astype(np.float64),
            root_quat=arr["root_quat"].astype(np.float64),
            joint_pos=arr["joint_pos"].astype(np.float64),
            joint_vel=arr["joint_vel"].astype(np.float64),
            body_pos_w=arr["body_pos_w"].astype(np.float64),
            body_quat_w=arr["body_quat_w"].astype(np.float64),
            body_lin_vel_w=arr["body_lin_vel_w"].astype(np.float64),
            body_ang_vel_w=arr["body_ang_vel_w"].astype(np.float64),
            contacts=arr["contacts"].astype(bool),
            provenance=provenance,
            human_names=tuple(str(n) for n in arr.get("human_names", ())),
            human_pos_w=arr["human_pos_w"].astype(np.float64) if "human_pos_w" in arr else None,
        )
    except (ValueError, json.JSONDecodeError) as exc:
        raise InputError(str(exc), path=path) from None
