"""The boxing arena: two G1s in one MuJoCo scene, batched over many arenas.

- :mod:`.scene`: the scene, each robot under its own name prefix;
- :mod:`.sim`: many arenas stepped as one batch on a thread pool, their state gathered in arrays;
- :mod:`.contacts`: contact forces between bodies (the strikes a robot lands and takes);
- :mod:`.arena`: bouts (starts, observations, endings) driven by latent codes or joint targets;
- :mod:`.pettingzoo_env`: one arena as a PettingZoo ``ParallelEnv``.

May import :mod:`robostriker.strategy.metrics` and the earlier stages.
"""
