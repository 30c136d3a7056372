"""LS-NFSP's pieces and the induced latent game whose answer is known: the reservoir's uniform sample,
the mixing rate, the average policies' fits, exploitability, and convergence against naive self-play."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robostriker.strategy.selfplay.latent_game import LatentGame, SphereLearner, normalise
from robostriker.strategy.selfplay.nfsp import (
    MeanAverage,
    MixtureAverage,
    ReservoirBuffer,
    SelfPlay,
    SelfPlayConfig,
    fit_average,
    mixed,
)


def test_the_reservoir_keeps_a_uniform_sample_of_a_known_stream() -> None:
    buf = ReservoirBuffer(2000, 1, seed=0)
    buf.add(np.arange(20_000, dtype=float)[:, None])
    assert buf.size == 2000 and buf.seen == 20_000
    counts, _ = np.histogram(buf.items()[:, 0], bins=10, range=(0, 20_000))
    chi2 = float(((counts - 200) ** 2 / 200).sum())
    assert chi2 < 27.9, counts  # chi-square, 9 degrees of freedom, p = 0.001
    # A stream shorter than the capacity is kept whole, in order.
    small = ReservoirBuffer(10, 1)
    small.add(np.arange(4, dtype=float)[:, None])
    assert small.items()[:, 0].tolist() == [0, 1, 2, 3]


def test_the_mixing_rate_is_honoured() -> None:
    rng = np.random.default_rng(0)
    sample = mixed(lambda n: np.ones((n, 1)), lambda n: np.zeros((n, 1)), 0.1, rng)
    share = float(sample(100_000).mean())
    assert share == pytest.approx(0.1, abs=4 * np.sqrt(0.1 * 0.9 / 100_000))
    with pytest.raises(ValueError, match="eta"):
        mixed(lambda n: np.ones((n, 1)), lambda n: np.zeros((n, 1)), 1.5, rng)


@pytest.mark.parametrize("kind", ["mse", "mixture"])
def test_the_average_policy_loss_falls_on_a_fixed_buffer(kind: str) -> None:
    torch.manual_seed(0)
    model = MeanAverage(0, 4) if kind == "mse" else MixtureAverage(0, 4)
    # A cluster of actions on the sphere.
    points = torch.tensor([[0.6, 0.8, 0.0, 0.0]]) + 0.05 * torch.randn(2000, 4)
    points = points / points.norm(dim=-1, keepdim=True)
    losses = fit_average(model, torch.zeros(2000, 1), points, steps=300)
    assert np.mean(losses[-20:]) < losses[0] - 0.5


def test_the_mixture_keeps_a_two_point_strategy_that_the_mean_collapses() -> None:
    torch.manual_seed(1)
    centres = torch.tensor([[1.0, 0, 0, 0], [-1.0, 0, 0, 0]])
    points = centres[torch.randint(0, 2, (2000,))] + 0.05 * torch.randn(2000, 4)
    points = points / points.norm(dim=-1, keepdim=True)
    mixture, mean = MixtureAverage(0, 4), MeanAverage(0, 4)
    fit_average(mixture, torch.zeros(2000, 1), points, steps=600, lr=1e-2)
    fit_average(mean, torch.zeros(2000, 1), points, steps=400)
    drawn = mixture.sample(torch.zeros(4000, 1))
    assert torch.allclose(drawn.norm(dim=-1), torch.ones(4000), atol=1e-5)
    # Both halves are kept: the draws' mean is near zero while each draw is near one of the two points.
    assert abs(float(drawn[:, 0].mean())) < 0.1 and float(drawn[:, 0].abs().mean()) > 0.7
    # The regression's mean is near zero, and its projection onto the sphere is one pure point.
    one = mean.sample(torch.zeros(4000, 1))
    assert float(one.std(dim=0).max()) < 1e-5


def test_exploitability_is_zero_at_a_known_equilibrium_and_two_for_a_pure_strategy() -> None:
    game = LatentGame.rotation(6, seed=3)
    assert np.allclose(game.payoff @ game.payoff.T, np.eye(6))
    uniform = normalise(np.random.default_rng(0).normal(size=(200_000, 6)))
    assert game.exploitability(uniform, uniform[::-1]) < 0.02
    point = normalise(np.ones(6))
    assert game.exploitability(point, point) == pytest.approx(2.0)
    # The best response gains exactly what the exploitability says.
    br = game.best_response(point, player=0)
    assert game.payoffs(br[None], point[None])[0] == pytest.approx(np.linalg.norm(game.payoff @ point))


def test_ls_nfsp_converges_on_the_latent_game_where_naive_self_play_does_not() -> None:
    game = LatentGame.rotation(4, seed=0)
    result = {}
    for algo in ("ls-nfsp", "naive-sp"):
        learners = (SphereLearner(game, 0, seed=1), SphereLearner(game, 1, seed=2))
        sp = SelfPlay(learners, game.dim, SelfPlayConfig(algo=algo, fit_every=10))  # type: ignore[arg-type]
        start = game.exploitability(sp.strategy(0)(8192), sp.strategy(1)(8192))
        for _ in range(200):
            sp.step()
        result[algo] = (start, game.exploitability(sp.strategy(0)(8192), sp.strategy(1)(8192)))
    start, end = result["ls-nfsp"]
    assert end < 0.1 * start, result
    assert end < result["naive-sp"][1]
