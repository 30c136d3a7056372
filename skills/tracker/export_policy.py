"""ONNX export of a trained tracker: the deterministic actor (normaliser included) plus the metadata a
deployment needs to build its observation and turn actions into PD targets.

The graph has one input ``obs`` (batch, actor observation size, float32) and one output ``actions``
(batch, 29). Metadata (ONNX ``metadata_props``, every value a JSON string):

- ``robostriker_format``: ``"tracker-policy-1"``;
- ``backend``: ``"cpu"`` (this toolkit's environment) or ``"mjlab"``;
- ``joint_names``: the 29 joints in the official MuJoCo order of the action vector;
- ``default_joint_pos`` [rad], ``action_scale`` [rad], ``stiffness`` [N m/rad], ``damping`` [N m s/rad]:
  target = default_joint_pos + action_scale * action, tracked by a PD law with these gains;
- ``control_dt`` [s];
- ``observation_layout``: ``[[term, size], ...]`` in the order the actor's input is concatenated;
- ``library_release``: library path, version, manifest hash and clips the policy was trained on.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from rsl_rl.models import MLPModel

from robostriker.mocap.atomic import atomic_path
from robostriker.mocap.errors import InputError

logger = logging.getLogger(__name__)

FORMAT = "tracker-policy-1"


def write_onnx(
    module: torch.nn.Module, obs_dim: int, out: str | os.PathLike[str], metadata: dict[str, Any]
) -> Path:
    """Trace ``module`` (obs -> actions) to ONNX at ``out`` with ``metadata``; written atomically."""
    return write_onnx_graph(
        module, {"obs": obs_dim}, ("actions",), out, {"robostriker_format": FORMAT, **metadata}
    )


def write_onnx_graph(
    module: torch.nn.Module,
    inputs: Mapping[str, int],
    outputs: Sequence[str],
    out: str | os.PathLike[str],
    metadata: Mapping[str, Any],
) -> Path:
    """Trace ``module`` to ONNX at ``out``, written atomically.

    Args:
        module: Takes one (batch, size) float32 tensor per input, in the order of ``inputs``, and returns
            one tensor per output (a tuple where there are several).
        inputs: Input name -> size of its last axis.
        outputs: Output names.
        out: The ``.onnx`` file.
        metadata: ``metadata_props`` of the model, every value stored as JSON.
    """
    import onnx

    out = Path(out)
    if out.suffix != ".onnx":
        raise ValueError(f"out: expected a file name ending in .onnx, got {out}")
    module = module.to("cpu").eval()
    dummy = tuple(torch.zeros(1, size) for size in inputs.values())
    axes = {name: {0: "batch"} for name in (*inputs, *outputs)}
    with atomic_path(out) as tmp, warnings.catch_warnings():
        # The TorchScript exporter is deprecated in favour of torch.export, but it traces these plain MLPs
        # exactly and needs no extra packages; its warning would only repeat that on every export.
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            module,
            dummy,
            str(tmp),
            input_names=list(inputs),
            output_names=list(outputs),
            dynamic_axes=axes,
            opset_version=18,
            dynamo=False,
        )
        model = onnx.load(str(tmp))
        for key, value in metadata.items():
            entry = model.metadata_props.add()
            entry.key = key
            entry.value = json.dumps(value)
        onnx.save(model, str(tmp))
    logger.info("wrote %s", out)
    return out


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The metadata of an exported policy, values decoded from JSON."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    return {p.key: json.loads(p.value) for p in model.metadata_props}


class _DeterministicActor(torch.nn.Module):
    """The actor's mean action: normaliser, then MLP (rsl-rl's MLPModel without its distribution)."""

    def __init__(self, actor: MLPModel) -> None:
        super().__init__()
        self.normalizer = actor.obs_normalizer
        self.mlp = actor.mlp
        self.distribution = actor.distribution

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.mlp(self.normalizer(obs))
        if self.distribution is None:
            return out
        return self.distribution.deterministic_output(out)


def export_onnx(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    checkpoint: str | os.PathLike[str] | None = None,
) -> Path:
    """Export the policy of a run folder (this toolkit's CPU backend or an mjlab run) to ONNX."""
    run = Path(run_dir)
    config_path = run / "config.json"
    if not config_path.is_file():
        raise InputError("not a tracker run folder (no config.json)", path=run)
    config = json.loads(config_path.read_text())
    if config.get("backend") == "mjlab":
        from robostriker.skills.tracker.mjlab_policy import export_mjlab_onnx

        return export_mjlab_onnx(run, out, checkpoint=checkpoint)
    module, metadata, obs_dim = load_cpu_policy(run, checkpoint=checkpoint)
    return write_onnx(module, obs_dim, out, metadata)


def load_cpu_policy(
    run: Path, *, checkpoint: str | os.PathLike[str] | None = None
) -> tuple[torch.nn.Module, dict[str, Any], int]:
    """The deterministic actor of a CPU-backend run, its export metadata and its input size."""
    from robostriker.retarget.robot import g1_constants as c
    from robostriker.skills.runlog import resolve_checkpoint
    from robostriker.skills.tracker.train import build_policy, read_config

    cfg = read_config(run)
    checkpoint = resolve_checkpoint(run, checkpoint)
    actor, layout = build_policy(cfg, checkpoint)
    config = json.loads((run / "config.json").read_text())
    metadata = {
        "backend": "cpu",
        "joint_names": list(c.JOINT_NAMES),
        "default_joint_pos": list(cfg.env.action.default_joint_pos),
        "action_scale": list(cfg.env.action.action_scale),
        "stiffness": list(cfg.env.action.stiffness),
        "damping": list(cfg.env.action.damping),
        "control_dt": cfg.env.control_dt,
        "observation_layout": [list(t) for t in layout.actor],
        "library_release": config.get("release", {}),
        "checkpoint": Path(checkpoint).name,
    }
    return _DeterministicActor(actor), metadata, layout.actor_dim
