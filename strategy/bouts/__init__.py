"""Bouts as played and judged, by every later evaluation.

- :mod:`.record`: the step-by-step record of a bout and one robot's counts in it;
- :mod:`.entrant`: a trained warm-up or self-play policy, ready to box;
- :mod:`.evaluate`: ``robostriker eval warmup``;
- :mod:`.tournament`: the cross-play tournament (``robostriker tournament``) and single matches;
- :mod:`.render`: a bout on video (``robostriker bout``).

May import every other part of :mod:`robostriker.strategy`.
"""
