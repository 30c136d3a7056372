"""Exploitability of self-play methods on the induced latent game, whose answer is known.

The game (:mod:`robostriker.strategy.selfplay.latent_game`): both players pick codes on
S^{d-1}, the row player receives ``x^T A y`` with ``A`` a random rotation; its equilibria are the
zero-mean strategies and the exploitability (NashConv) of a strategy pair is
``||A E[y]|| + ||A^T E[x]||``, 2 for any pure pair. The same self-play code as for boxing
(:mod:`robostriker.strategy.selfplay.nfsp`) runs on it with pure
best-response learners (projected gradient ascent), and each method's output strategy is scored:

- LS-NFSP with the distributional average (a Power Spherical mixture fitted by maximum likelihood);
- LS-NFSP with the paper's mean-squared-error average (the conditional mean, projected onto the sphere);
- naive self-play (the latest best response) and fictitious self-play (the population of snapshots).

Usage::

    python benchmarks/bench_latent_game.py [--dim 8] [--iterations 300]
        [--out docs/figures/latent_game_exploitability.png]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from robostriker.strategy.selfplay.latent_game import LatentGame, SphereLearner
from robostriker.strategy.selfplay.nfsp import SelfPlay, SelfPlayConfig

METHODS = (
    ("LS-NFSP, mixture average", "ls-nfsp", "mixture"),
    ("LS-NFSP, MSE average (paper)", "ls-nfsp", "mse"),
    ("naive self-play", "naive-sp", "mixture"),
    ("fictitious self-play", "fictitious-sp", "mixture"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dim", type=int, default=8)
    parser.add_argument("--iterations", type=int, default=300)
    parser.add_argument("--every", type=int, default=10)
    parser.add_argument("--samples", type=int, default=16384)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/figures/latent_game_exploitability.png"))
    args = parser.parse_args()
    game = LatentGame.rotation(args.dim, seed=args.seed)
    curves: dict[str, tuple[list[int], list[float]]] = {}
    for label, algo, average in METHODS:
        start = time.perf_counter()
        learners = (SphereLearner(game, 0, seed=args.seed + 1), SphereLearner(game, 1, seed=args.seed + 2))
        sp = SelfPlay(learners, game.dim, SelfPlayConfig(algo=algo, average=average, seed=args.seed))  # type: ignore[arg-type]
        its, ex = [0], [game.exploitability(sp.strategy(0)(args.samples), sp.strategy(1)(args.samples))]
        for it in range(1, args.iterations + 1):
            sp.step()
            if it % args.every == 0:
                its.append(it)
                ex.append(game.exploitability(sp.strategy(0)(args.samples), sp.strategy(1)(args.samples)))
        curves[label] = (its, ex)
        print(
            f"{label:>30}: exploitability {ex[0]:.3f} -> {ex[-1]:.3f} ({ex[-1] / ex[0]:.3f} of the start), "
            f"min {min(ex):.3f}; {time.perf_counter() - start:.1f} s"
        )
    noise = 2 * np.sqrt(1.0 / args.samples)
    print(f"sampling noise floor of the estimate: about {noise:.3f} (means of {args.samples} unit vectors)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    for label, (its, ex) in curves.items():
        # The MSE average and naive self-play both sit at 2: dashes keep the one under the other visible.
        ax.plot(its, ex, label=label, linestyle="--" if "MSE" in label else "-")
    ax.axhline(noise, color="grey", linestyle=":", linewidth=1, label="sampling noise floor")
    ax.set_yscale("log")
    ax.set_xlabel("self-play iterations")
    ax.set_ylabel("exploitability (NashConv)")
    ax.set_title(f"induced latent game on S^{args.dim - 1}: x^T A y, A a rotation")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
