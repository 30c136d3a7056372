"""Stage I: a DeepMimic-style PPO policy that tracks the clips of a library release.

- :mod:`.reference`: the reference motion of a release, on the control grid;
- :mod:`.sim`: the G1 scene and batched MuJoCo stepping, on the thread pool of :mod:`.pool`;
- :mod:`.observations`, :mod:`.tracking`: the policy's observation and the tracking reward and errors;
- :mod:`.sampling`, :mod:`.randomization`: adaptive start times and domain randomisation;
- :mod:`.env`: the tracking environment (an rsl-rl ``VecEnv``);
- :mod:`.train`, :mod:`.evaluate`, :mod:`.export_policy`: ``train tracker``, ``eval tracker``,
  ``export policy``;
- ``mjlab_*``: the mjlab GPU backend (its command line, launching, observation and checkpoints).

May import the top of :mod:`robostriker.skills`.
"""
