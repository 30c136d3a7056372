"""Export of a distilled latent skill model: the frozen low level that Stage III acts through.

``export_skills(RUN, DIR)`` writes::

    DIR/
      skills.pt       the model's weights and shape (:func:`load_skills` rebuilds it), for torch users
      skills.json     the metadata below, for everyone
      decoder.onnx    inputs proprio (B, P), z (B, d) -> actions (B, 29); z is normalised inside
      prior.onnx      input proprio (B, P) -> the prior's parameters
      encoder.onnx    input obs (B, E) -> the encoder's parameters

The parameters are ``mean``, ``log_std`` (each (B, d)) for the Gaussian family and ``loc`` (B, d, unit),
``scale`` (B,) for the Power Spherical one. Every ONNX file carries the metadata in its
``metadata_props`` as well (values JSON):

- ``robostriker_format``: ``"latent-skills-1"``; ``latent_dim``, ``latent_kind``;
- ``joint_names`` (the action order), ``default_joint_pos`` [rad], ``action_scale`` [rad],
  ``stiffness`` [N m/rad], ``damping`` [N m s/rad]: target = default_joint_pos + action_scale * action;
- ``control_dt`` [s];
- ``proprio_layout`` and ``encoder_layout``: ``[[term, size], ...]`` in input order (the terms of
  :mod:`robostriker.skills.tracker.observations`);
- ``library_release`` and ``teachers``: what the model was distilled from; ``checkpoint``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import torch

from robostriker.mocap.atomic import atomic_path, atomic_write
from robostriker.mocap.errors import InputError
from robostriker.retarget.robot import g1_constants as c
from robostriker.skills import configio
from robostriker.skills.latent.distill import load_student
from robostriker.skills.latent.model import LatentConfig, LatentSkillModel
from robostriker.skills.tracker.env import TrackingEnvConfig
from robostriker.skills.tracker.export_policy import write_onnx_graph
from robostriker.skills.tracker.observations import TERM_KINDS

logger = logging.getLogger(__name__)

FORMAT = "latent-skills-1"
WEIGHTS_FILE = "skills.pt"
METADATA_FILE = "skills.json"


class _Decoder(torch.nn.Module):
    def __init__(self, model: LatentSkillModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, proprio: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.model.decode(proprio, z)


class _Prior(torch.nn.Module):
    def __init__(self, model: LatentSkillModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, proprio: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        d = self.model.prior_dist(proprio)
        return d.a, d.b


class _Encoder(torch.nn.Module):
    def __init__(self, model: LatentSkillModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        d = self.model.posterior(obs)
        return d.a, d.b


def parameter_names(kind: str) -> tuple[str, str]:
    """The output names of the prior's and encoder's graphs for a latent family."""
    return ("mean", "log_std") if kind == "gaussian" else ("loc", "scale")


def export_skills(
    run_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str], *, checkpoint: str | None = None
) -> Path:
    """Export a distillation run's model to ``out_dir`` (see the module docstring); returns the folder.

    Raises:
        InputError: Not a distillation run, no checkpoint, or an unreadable one.
    """
    model, config, path = load_student(run_dir, checkpoint)
    env_cfg = configio.from_dict(TrackingEnvConfig, config["env"], where="config.env")
    encoder_layout = [(str(n), int(k)) for n, k in config["observations"]["encoder"]]
    proprio_layout = [[n, k] for n, k in encoder_layout if TERM_KINDS[n] == "proprioception"]
    latent = model.cfg
    metadata: dict[str, Any] = {
        "robostriker_format": FORMAT,
        "latent_dim": latent.latent_dim,
        "latent_kind": latent.kind,
        "joint_names": list(c.JOINT_NAMES),
        "default_joint_pos": list(env_cfg.action.default_joint_pos),
        "action_scale": list(env_cfg.action.action_scale),
        "stiffness": list(env_cfg.action.stiffness),
        "damping": list(env_cfg.action.damping),
        "control_dt": env_cfg.control_dt,
        "proprio_layout": proprio_layout,
        "encoder_layout": [[n, k] for n, k in encoder_layout],
        "library_release": config.get("release", {}),
        "teachers": config.get("teachers", []),
        "checkpoint": str(path),
    }
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / WEIGHTS_FILE) as tmp:
        torch.save(
            {
                "format": FORMAT,
                "latent": configio.to_dict(latent),
                "encoder_obs_dim": model.encoder_obs_dim,
                "proprio_dim": model.proprio_dim,
                "num_actions": model.num_actions,
                "state_dict": model.state_dict(),
            },
            tmp,
        )
    atomic_write(out / METADATA_FILE, json.dumps(metadata, indent=2) + "\n")
    params = parameter_names(latent.kind)
    write_onnx_graph(
        _Decoder(model),
        {"proprio": model.proprio_dim, "z": latent.latent_dim},
        ("actions",),
        out / "decoder.onnx",
        metadata,
    )
    write_onnx_graph(_Prior(model), {"proprio": model.proprio_dim}, params, out / "prior.onnx", metadata)
    write_onnx_graph(_Encoder(model), {"obs": model.encoder_obs_dim}, params, out / "encoder.onnx", metadata)
    logger.info("exported the skills of %s to %s", run_dir, out)
    return out


def load_skills(folder: str | os.PathLike[str]) -> tuple[LatentSkillModel, dict[str, Any]]:
    """The model (eval mode) and metadata of an export folder: what Stage III loads.

    Raises:
        InputError: Not an export of :func:`export_skills`.
    """
    root = Path(folder)
    if not (root / WEIGHTS_FILE).is_file() or not (root / METADATA_FILE).is_file():
        raise InputError(f"not a skills export (expected {WEIGHTS_FILE} and {METADATA_FILE})", path=root)
    try:
        payload = torch.load(root / WEIGHTS_FILE, weights_only=False, map_location="cpu")
        if payload.get("format") != FORMAT:
            raise ValueError(f"format {payload.get('format')!r}, expected {FORMAT!r}")
        model = LatentSkillModel(
            encoder_obs_dim=int(payload["encoder_obs_dim"]),
            proprio_dim=int(payload["proprio_dim"]),
            num_actions=int(payload["num_actions"]),
            cfg=configio.from_dict(LatentConfig, payload["latent"], where="latent"),
        )
        model.load_state_dict(payload["state_dict"])
        metadata = json.loads((root / METADATA_FILE).read_text())
    except Exception as exc:  # torch and json raise many kinds of error for a file that is not theirs
        raise InputError(f"unreadable skills export: {type(exc).__name__}: {exc}", path=root) from None
    return model.eval(), metadata
