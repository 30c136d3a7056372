"""mjlab-trained tracking policies read with plain torch: checkpoints, the actor, and its ONNX export.

An mjlab run (:mod:`~.mjlab_launch`) leaves rsl-rl 5.4.2 checkpoints; this module turns
their actor back into a torch module, so that this toolkit can export it (:func:`export_mjlab_onnx`) or
evaluate it (:mod:`~.mjlab_obs`) without mjlab or rsl-rl's own classes.

Facts read from mjlab 1.6.0 and rsl-rl-lib 5.4.2 (their sources, not their docs):

- A checkpoint is the dict ``actor_state_dict``, ``critic_state_dict``, ``optimizer_state_dict``, ``iter``
  and ``infos`` (mjlab keeps its step counter there).
- The actor (rsl-rl ``MLPModel``: hidden sizes 512, 256, 128, ELU, observation normalisation, a Gaussian
  with a scalar std) has the state-dict keys ``obs_normalizer._mean``, ``._var``, ``._std`` (each
  (1, D)) and ``.count``; ``mlp.<i>.weight``/``.bias`` for the linear layers at i = 0, 2, 4, 6 (the
  activations sit at the odd indices); and ``distribution.std_param``. The mean action is
  ``mlp((obs - mean) / (std + 0.01))``.
- The G1 of mjlab has our joint and body order (the official MuJoCo order), the action order is that
  joint order, and its gains, action scale (0.25 effort / stiffness) and default pose (the "knees bent"
  keyframe) are those of :mod:`robostriker.retarget.robot.g1_constants`: joint targets are
  ``default_joint_pos + action_scale * action``.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from robostriker.mocap.errors import InputError
from robostriker.skills.tracker.mjlab_command import ACTOR_OBSERVATIONS, CONTROL_DT, EXPERIMENT, MJLAB_VERSION
from robostriker.skills.tracker.mjlab_launch import LOG_DIR, checkpoints, read_run_config

logger = logging.getLogger(__name__)

_ACTIVATIONS = {
    "elu": "ELU",
    "selu": "SELU",
    "relu": "ReLU",
    "crelu": "CELU",
    "lrelu": "LeakyReLU",
    "tanh": "Tanh",
    "sigmoid": "Sigmoid",
    "softplus": "Softplus",
    "gelu": "GELU",
    "swish": "SiLU",
    "mish": "Mish",
    "identity": "Identity",
}
"""rsl-rl's activation names and the torch modules they stand for."""

NORMALIZER_EPS = 1e-2
"""rsl-rl's ``EmpiricalNormalization`` adds this to the std before dividing."""


def _torch_module(name: str) -> type[torch.nn.Module]:
    try:
        cls: type[torch.nn.Module] = getattr(torch.nn, _ACTIVATIONS[name.lower()])
    except KeyError:
        raise InputError(f"activation: expected one of {', '.join(_ACTIVATIONS)}; got {name!r}") from None
    return cls


def build_actor(
    state: Mapping[str, torch.Tensor], *, activation: str = "elu", path: Path | None = None
) -> tuple[torch.nn.Module, int]:
    """The deterministic actor of an rsl-rl 5.4.2 ``MLPModel`` state dict as a plain torch module.

    The module maps observations (batch, D) to the mean action (batch, 29): the normaliser, then the
    MLP; the Gaussian's std parameter is not needed for the mean.

    Returns:
        The module (eval mode) and its input size D.

    Raises:
        InputError: The state dict is not that of an MLP actor with 29 outputs.
    """
    from robostriker.retarget.robot.g1_constants import NUM_JOINTS

    layer_keys = sorted((int(m.group(1)), k) for k in state if (m := re.fullmatch(r"mlp\.(\d+)\.weight", k)))
    known = {"obs_normalizer._mean", "obs_normalizer._var", "obs_normalizer._std", "obs_normalizer.count"}
    known |= {f"mlp.{i}.{p}" for i, _ in layer_keys for p in ("weight", "bias")}
    unknown = sorted(k for k in state if k not in known and not k.startswith("distribution."))
    if not layer_keys or unknown:
        raise InputError(
            "expected an rsl-rl MLP actor (obs_normalizer.*, mlp.<i>.weight/bias, distribution.*); "
            f"got keys {', '.join(unknown or sorted(state))}",
            path=path,
            where="actor_state_dict",
        )
    indices = [i for i, _ in layer_keys]
    if indices != list(range(0, 2 * len(indices), 2)):
        raise InputError(
            f"expected linear layers at mlp.0, mlp.2, ...; got mlp.{', mlp.'.join(map(str, indices))}",
            path=path,
            where="actor_state_dict",
        )
    act = _torch_module(activation)
    modules: list[torch.nn.Module] = []
    width = None
    for n, (i, key) in enumerate(layer_keys):
        weight = state[key].detach().to(torch.float32).cpu()
        bias = state.get(f"mlp.{i}.bias")
        if weight.ndim != 2 or bias is None or bias.shape != (weight.shape[0],):
            raise InputError(f"mlp.{i}: expected a weight (out, in) and a bias (out,)", path=path)
        if width is not None and weight.shape[1] != width:
            raise InputError(f"mlp.{i}: expected {width} inputs, got {weight.shape[1]}", path=path)
        linear = torch.nn.Linear(weight.shape[1], weight.shape[0])
        with torch.no_grad():
            linear.weight.copy_(weight)
            linear.bias.copy_(bias.detach().to(torch.float32).cpu())
        modules.append(linear)
        if n < len(layer_keys) - 1:
            modules.append(act())
        width = weight.shape[0]
    obs_dim = int(state[layer_keys[0][1]].shape[1])
    if width != NUM_JOINTS:
        raise InputError(
            f"expected {NUM_JOINTS} actions from the last layer, got {width} (rsl-rl's GaussianDistribution "
            "is the only distribution whose mean is the MLP's output)",
            path=path,
        )
    if "obs_normalizer._mean" in state:
        mean = state["obs_normalizer._mean"].detach().to(torch.float32).cpu().reshape(1, -1)
        std = state["obs_normalizer._std"].detach().to(torch.float32).cpu().reshape(1, -1)
        eps = NORMALIZER_EPS
        if mean.shape[1] != obs_dim or std.shape[1] != obs_dim:
            raise InputError(f"obs_normalizer: expected {obs_dim} entries, got {mean.shape[1]}", path=path)
    else:
        mean, std, eps = torch.zeros(1, obs_dim), torch.ones(1, obs_dim), 0.0
    return MjlabActor(mean, std, eps, torch.nn.Sequential(*modules)).eval(), obs_dim


class MjlabActor(torch.nn.Module):
    """rsl-rl's mean action: the observation normaliser (its statistics frozen), then the MLP.

    Args:
        mean: (1, D) running mean of the observations.
        std: (1, D) running standard deviation.
        eps: Added to ``std`` before dividing (rsl-rl's 0.01; 0 without a normaliser).
        mlp: Linear layers and activations, (batch, D) -> (batch, 29).
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, mean: torch.Tensor, std: torch.Tensor, eps: float, mlp: torch.nn.Module) -> None:
        super().__init__()
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.eps = eps
        self.mlp = mlp

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp((obs - self.mean) / (self.std + self.eps))


def _actor_activation(log_dir: Path) -> str:
    """The actor's activation from mjlab's ``params/agent.yaml`` beside the checkpoint (ELU, the tracking
    task's, when the file or a YAML reader is missing)."""
    path = log_dir / "params" / "agent.yaml"
    try:
        import yaml
    except ImportError:
        return "elu"
    if not path.is_file():
        return "elu"

    class _Loader(yaml.SafeLoader):
        """Safe YAML plus the tuples that mjlab's ``yaml.dump`` of a dataclass writes."""

    _Loader.add_constructor(
        "tag:yaml.org,2002:python/tuple", lambda loader, node: loader.construct_sequence(node)
    )
    try:
        data = yaml.load(path.read_text(), Loader=_Loader)
        return str(data["actor"]["activation"])
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        logger.warning("%s: cannot read the actor's activation (%s); assuming elu", path, exc)
        return "elu"


@dataclass(frozen=True)
class LoadedActor:
    """The actor of one mjlab checkpoint, checked against its run's task.

    Attributes:
        module: (batch, D) observations -> (batch, 29) mean actions, eval mode.
        task: The run's mjlab task (a key of :data:`ACTOR_OBSERVATIONS`).
        checkpoint: The checkpoint file it came from.
        config: The run's ``config.json``.
    """

    module: torch.nn.Module
    task: str
    checkpoint: Path
    config: dict[str, Any]

    @property
    def obs_dim(self) -> int:
        """The actor's input size D (160, or 154 without state estimation)."""
        return sum(size for _, size in ACTOR_OBSERVATIONS[self.task])


def load_actor(
    run_dir: str | os.PathLike[str], *, checkpoint: str | os.PathLike[str] | None = None
) -> LoadedActor:
    """The actor of an mjlab run's newest (or the given) checkpoint.

    Raises:
        InputError: Not an mjlab run, no checkpoint, an unknown task, or a checkpoint that is not an rsl-rl
            MLP actor of the run's task.
    """
    run = Path(run_dir)
    config = read_run_config(run)
    if checkpoint is None:
        found = checkpoints(run)
        if not found:
            raise InputError("the run has no checkpoint yet", path=run / LOG_DIR / EXPERIMENT)
        ckpt = found[-1][1]
    else:
        ckpt = Path(checkpoint)
        if not ckpt.is_file():
            raise InputError("no such checkpoint file", path=ckpt)
    try:
        payload = torch.load(ckpt, map_location="cpu", weights_only=True)
        state = payload["actor_state_dict"]
    except Exception as exc:  # torch raises many kinds of error for a file that is not a checkpoint
        raise InputError(f"not an rsl-rl checkpoint: {type(exc).__name__}: {exc}", path=ckpt) from None
    module, obs_dim = build_actor(state, activation=_actor_activation(ckpt.parent), path=ckpt)
    task = config["mjlab"]["task"]
    if task not in ACTOR_OBSERVATIONS:
        raise InputError(f"unknown mjlab task {task!r} (known: {', '.join(ACTOR_OBSERVATIONS)})", path=run)
    expected = sum(size for _, size in ACTOR_OBSERVATIONS[task])
    if obs_dim != expected:
        raise InputError(f"the actor takes {obs_dim} inputs, but task {task} observes {expected}", path=ckpt)
    return LoadedActor(module=module, task=task, checkpoint=ckpt, config=config)


def export_mjlab_onnx(
    run_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    checkpoint: str | os.PathLike[str] | None = None,
) -> Path:
    """Export the actor of an mjlab run's newest (or the given) checkpoint to ONNX with deployment metadata.

    The graph maps ``obs`` (batch, 160; 154 for the no-state-estimation task) to ``actions`` (batch, 29):
    joint targets are ``default_joint_pos + action_scale * actions`` in the official MuJoCo joint order.

    Raises:
        InputError: As :func:`load_actor`.
    """
    from robostriker.retarget.robot import g1_constants as c
    from robostriker.skills.tracker.export_policy import write_onnx

    actor = load_actor(run_dir, checkpoint=checkpoint)
    config = actor.config
    metadata = {
        "backend": "mjlab",
        "joint_names": list(c.JOINT_NAMES),
        "default_joint_pos": [c.DEFAULT_JOINT_POS[j] for j in c.JOINT_NAMES],
        "action_scale": [c.ACTION_SCALE[j] for j in c.JOINT_NAMES],
        "stiffness": [c.STIFFNESS[j] for j in c.JOINT_NAMES],
        "damping": [c.DAMPING[j] for j in c.JOINT_NAMES],
        "control_dt": CONTROL_DT,
        "observation_layout": [list(t) for t in ACTOR_OBSERVATIONS[actor.task]],
        "library_release": config.get("release", {}),
        "checkpoint": actor.checkpoint.name,
        "mjlab_task": actor.task,
        "mjlab_version": config["mjlab"].get("version", MJLAB_VERSION),
    }
    return write_onnx(actor.module, actor.obs_dim, out, metadata)
