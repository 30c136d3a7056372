"""PPO settings of the tracker, BeyondMimic's G1 values, turned into rsl-rl-lib's runner dictionary.

BeyondMimic (whole_body_tracking, G1 flat tracking) trains with actor and critic MLPs of 512-256-128 ELU
units, observation normalisation, an initial action standard deviation of 1.0, 24 steps per environment
per iteration, 5 epochs of 4 mini-batches, clip 0.2, entropy 0.005, learning rate 1e-3 with rsl-rl's
adaptive schedule (desired KL 0.01), gamma 0.99, lambda 0.95, value loss coefficient 1.0 with clipping and
gradient norm 1.0. Those are the defaults here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class PPOConfig:
    """Attributes:
    hidden_dims: Hidden layer sizes of the actor and of the critic.
    activation: Activation function (an rsl-rl name).
    obs_normalization: Normalise observations with running statistics.
    init_noise_std: Initial standard deviation of the Gaussian actions.
    num_steps_per_env: Rollout length per environment per iteration.
    num_learning_epochs: Passes over each rollout.
    num_mini_batches: Mini-batches per pass.
    clip_param: PPO ratio clip.
    entropy_coef: Entropy bonus.
    learning_rate: Initial learning rate.
    schedule: ``adaptive`` (KL-driven) or ``fixed``.
    desired_kl: Target KL of the adaptive schedule.
    gamma: Discount.
    lam: GAE lambda.
    value_loss_coef: Weight of the value loss.
    max_grad_norm: Gradient clipping norm.
    """

    hidden_dims: tuple[int, ...] = (512, 256, 128)
    activation: str = "elu"
    obs_normalization: bool = True
    init_noise_std: float = 1.0
    num_steps_per_env: int = 24
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    clip_param: float = 0.2
    entropy_coef: float = 0.005
    learning_rate: float = 1.0e-3
    schedule: str = "adaptive"
    desired_kl: float = 0.01
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    max_grad_norm: float = 1.0

    def __post_init__(self) -> None:
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"schedule: expected 'adaptive' or 'fixed', got {self.schedule!r}")
        if self.num_steps_per_env < 1 or self.num_mini_batches < 1 or self.num_learning_epochs < 1:
            raise ValueError(
                "num_steps_per_env, num_learning_epochs, num_mini_batches: expected positive counts, got "
                f"{self.num_steps_per_env}, {self.num_learning_epochs}, {self.num_mini_batches}"
            )
        if not self.hidden_dims or any(int(n) != n or n < 1 for n in self.hidden_dims):
            raise ValueError(
                f"hidden_dims: expected one or more positive layer sizes, got {self.hidden_dims}"
            )


def runner_dict(cfg: PPOConfig) -> dict[str, Any]:
    """The configuration dictionary rsl-rl-lib's PPO construction reads."""
    model = {
        "class_name": "MLPModel",
        "hidden_dims": list(cfg.hidden_dims),
        "activation": cfg.activation,
        "obs_normalization": cfg.obs_normalization,
    }
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "actor": {
            **model,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": cfg.init_noise_std},
        },
        "critic": dict(model),
        "algorithm": {
            "class_name": "PPO",
            "num_learning_epochs": cfg.num_learning_epochs,
            "num_mini_batches": cfg.num_mini_batches,
            "clip_param": cfg.clip_param,
            "gamma": cfg.gamma,
            "lam": cfg.lam,
            "value_loss_coef": cfg.value_loss_coef,
            "entropy_coef": cfg.entropy_coef,
            "learning_rate": cfg.learning_rate,
            "max_grad_norm": cfg.max_grad_norm,
            "use_clipped_value_loss": True,
            "schedule": cfg.schedule,
            "desired_kl": cfg.desired_kl,
        },
        "multi_gpu": None,
    }


def restore_ppo(alg: Any, saved: Mapping[str, Any]) -> None:
    """Load rsl-rl-lib's PPO (``alg``) from a checkpoint entry with its ``"alg"`` state and the adaptive
    ``"learning_rate"`` it had reached, which PPO keeps beside its optimiser and must be put back in both."""
    alg.load(saved["alg"], None, strict=True)
    alg.learning_rate = saved["learning_rate"]
    for group in alg.optimizer.param_groups:
        group["lr"] = alg.learning_rate
