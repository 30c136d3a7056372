"""Stages I and II: motion trackers and the latent skills distilled from them.

- top: what every trainer shares (:mod:`.configio` for configs as JSON, :mod:`.ppo_config` for PPO's
  settings, :mod:`.runlog` for run folders, checkpoints and metrics, :mod:`.curves` for learning curves);
- :mod:`.tracker`: Stage I, a DeepMimic-style PPO tracker of library clips (environment, physics,
  rewards, training, evaluation, ONNX export, and the mjlab GPU backend);
- :mod:`.latent`: Stage II, the encoder, decoder and prior distilled from trackers by DAgger.

Each subpackage imports only those before it (``tests/test_layout.py`` checks).
"""
