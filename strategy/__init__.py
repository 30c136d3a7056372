"""Stage III: boxing between two G1s acting through the Stage II latent skills.

Subpackages, each importing only those before it (``tests/test_layout.py`` checks):

- :mod:`.metrics` (a module): the paper's boxing metrics (win rate, hit efficiency, engagement, base
  orientation stability, torque smoothness);
- :mod:`.arena`: the two-robot scene, its batched physics, contact forces, bouts and their endings, and a
  PettingZoo view of one arena;
- :mod:`.warmup`: the warm-up against a standing opponent (task reward, AMP style reward, environment,
  PPO training);
- :mod:`.selfplay`: LS-NFSP and its baselines (the self-play algorithms against a small game interface,
  the latent game whose answer is known, the competitive reward, environment, training);
- :mod:`.bouts`: bouts as played and judged (the bout record and its counts, entrants, ``eval warmup``,
  the tournament, the bout video).

Reads the Stage II export (``robostriker export skills``) and library releases only.
"""
