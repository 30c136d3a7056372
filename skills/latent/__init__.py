"""Stage II: the latent skill space, distilled from Stage I trackers.

- :mod:`.model`: the encoder, the decoder and the state-conditioned prior over codes on the unit
  hypersphere, and the distillation loss;
- :mod:`.teachers`: tracker runs as teachers, which run labels which clip of a release;
- :mod:`.distill`: DAgger training with checkpoints that resume bit for bit (``robostriker train distill``);
- :mod:`.evaluate`, :mod:`.latents`, :mod:`.export`: ``eval distill``, ``plot latents``, ``export skills``.

May import the top of :mod:`robostriker.skills` and :mod:`robostriker.skills.tracker`.
"""
