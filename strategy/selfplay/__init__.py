"""Self-play (``robostriker train selfplay``): LS-NFSP between two G1s, and its baselines.

- :mod:`.nfsp`: LS-NFSP, naive and fictitious self-play against a small game interface (reservoir,
  average policies, the eta mixture);
- :mod:`.latent_game`: a game on the latent sphere whose equilibrium and exploitability are known;
- :mod:`.competitive`: the competitive reward terms (the paper's Table 4);
- :mod:`.env`: the self-play environment, the red robot against an opponent strategy;
- :mod:`.train`: training of both agents, run folders and checkpoints.

May import :mod:`robostriker.strategy.arena` and :mod:`robostriker.strategy.warmup`.
"""
