"""An adversarial motion prior (AMP, Peng et al. 2021) as the paper's warm-up uses it: a least-squares
discriminator on state transitions, and the style reward it gives.

- **Observation** of one frame (:func:`amp_observation`): the robot's joint angles and velocities (the
  G1's joints are single hinges, so these are its local joint rotations) and its base angular velocity
  in the base frame: 61 values; a transition ``(o_t, o_{t+1})`` is 122.
- **Real** transitions come from the library release's clips at the control rate
  (:func:`reference_transitions`), **fake** ones from the policy's rollouts.
- **Loss**: ``E_real[(C - 1)^2] + E_fake[(C + 1)^2] + w_gp E_real[||grad_x C||^2]``, least squares with
  targets +1 and -1 and the gradient penalty on the real samples only.
- **Style reward**: ``r_style = max(0, 1 - 0.25 (C - 1)^2)``.

Written here rather than taken from ``amp-rsl-rl``: its discriminator offers binary cross-entropy and
Wasserstein losses, not the least-squares loss with these targets, and the whole of this one is the
small network below and its loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from rsl_rl.modules import MLP, EmpiricalNormalization
from torch import nn

from robostriker.mocap import rotations as rot
from robostriker.skills.tracker.reference import ReferenceMotion

FRAME_DIM = 29 + 29 + 3
TRANSITION_DIM = 2 * FRAME_DIM


@dataclass(frozen=True)
class AmpConfig:
    """Attributes:
    hidden_dims: Hidden layer sizes of the discriminator.
    gradient_penalty: Weight ``w_gp`` of the gradient penalty on real samples.
    learning_rate: Adam's learning rate for the discriminator.
    """

    hidden_dims: tuple[int, ...] = (256, 128)
    gradient_penalty: float = 10.0
    learning_rate: float = 1e-4


def amp_observation(
    joint_pos: NDArray[np.float64], joint_vel: NDArray[np.float64], base_ang_vel_b: NDArray[np.float64]
) -> NDArray[np.float32]:
    """(N, 61) one frame's AMP observation from (N, 29) joint angles [rad], (N, 29) joint velocities
    [rad/s] and (N, 3) base angular velocity in the base frame [rad/s]."""
    return np.concatenate((joint_pos, joint_vel, base_ang_vel_b), axis=-1).astype(np.float32)


def reference_transitions(reference: ReferenceMotion) -> NDArray[np.float32]:
    """(M, 122) every pair of consecutive frames of every clip (the real samples)."""
    pairs = []
    for c, length in enumerate(reference.lengths):
        frames = np.arange(int(length), dtype=np.int64)
        s = reference.state(np.full(frames.size, c, dtype=np.int64), frames)
        ang_b = rot.rotate(rot.conj(s.root_quat), s.body_ang_vel_w[:, 0])
        obs = amp_observation(s.joint_pos, s.joint_vel, ang_b)
        pairs.append(np.concatenate((obs[:-1], obs[1:]), axis=-1))
    return np.concatenate(pairs)


def style_reward(score: torch.Tensor) -> torch.Tensor:
    """``max(0, 1 - 0.25 (C - 1)^2)`` of discriminator scores ``C``."""
    return torch.clamp(1.0 - 0.25 * (score - 1.0) ** 2, min=0.0)


@dataclass(frozen=True)
class DiscriminatorLoss:
    """One batch's discriminator loss and its parts."""

    total: torch.Tensor
    real: torch.Tensor
    fake: torch.Tensor
    gradient_penalty: torch.Tensor


class AmpDiscriminator(nn.Module):
    """The discriminator ``C(o_t, o_{t+1})``, its inputs normalised by running statistics."""

    def __init__(self, cfg: AmpConfig = AmpConfig(), *, input_dim: int = TRANSITION_DIM) -> None:
        super().__init__()
        self.cfg = cfg
        self.norm = EmpiricalNormalization(input_dim)
        self.net = MLP(input_dim, 1, list(cfg.hidden_dims), activation="elu")

    def forward(self, transitions: torch.Tensor) -> torch.Tensor:
        """(N,) scores of (N, D) transitions."""
        return self.net(self.norm(transitions)).squeeze(-1)

    def loss(self, real: torch.Tensor, fake: torch.Tensor) -> DiscriminatorLoss:
        """The least-squares loss with the gradient penalty on ``real`` (see the module docstring)."""
        real = real.detach().requires_grad_(True)
        score_real = self(real)
        score_fake = self(fake.detach())
        loss_real = ((score_real - 1.0) ** 2).mean()
        loss_fake = ((score_fake + 1.0) ** 2).mean()
        (grad,) = torch.autograd.grad(score_real.sum(), real, create_graph=True)
        penalty = grad.pow(2).sum(-1).mean()
        total = loss_real + loss_fake + self.cfg.gradient_penalty * penalty
        return DiscriminatorLoss(total, loss_real, loss_fake, penalty)

    @torch.no_grad()
    def reward(self, transitions: torch.Tensor) -> torch.Tensor:
        """(N,) the style reward of (N, D) transitions."""
        return style_reward(self(transitions))
