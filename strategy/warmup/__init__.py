"""The warm-up (``robostriker train warmup``): a policy learns to approach and strike a standing opponent.

- :mod:`.rewards`: the paper's task reward terms;
- :mod:`.amp`: the adversarial motion prior (least-squares discriminator, style reward);
- :mod:`.env`: the warm-up environment, an rsl-rl ``VecEnv`` over the arenas;
- :mod:`.train`: PPO training, run folders, checkpoints and the skills check.

May import :mod:`robostriker.strategy.arena`.
"""
