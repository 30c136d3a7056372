"""Latent-Space Neural Fictitious Self-Play and its self-play baselines, against a small game interface.

NFSP (Heinrich and Silver, 2016), as the RoboStriker paper lifts it into the latent space: each player
keeps a **best-response** learner (reinforcement learning against the opponent) and an **average policy**
fitted by supervised learning to a **reservoir** of its own best-response actions. It acts with the mixed
strategy ``sigma = eta * average + (1 - eta) * best response``. The paper's Algorithm 1 labels the
Bernoulli the other way round from its main text and Appendix D; this follows the main text: with
probability ``eta`` (0.1) the average policy acts.

The baselines share the same learners: **naive** self-play (each best-responds to the other's latest
strategy) and **fictitious** self-play (each best-responds to a uniform draw from the other's population
of past snapshots; its strategy is that population, with no average network).

A game offers, per player, a :class:`Learner` (its ``act`` draws actions of the current best response,
its ``update`` takes one learning step against an opponent given as a sampler of actions). The induced
latent game (:mod:`~robostriker.strategy.selfplay.latent_game`) is one; the boxing arena is another.

Average policies (:class:`MeanAverage`, :class:`MixtureAverage`):

- the paper fits the average policy by **mean squared error**, which gives the conditional *mean* of
  the mixed strategy, a point inside the sphere that the decoder then projects onto it: one pure code;
- the **distributional** average is a mixture of Power Spherical components fitted by maximum likelihood
  and sampled on the sphere, which keeps the mixture.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

FloatArray = NDArray[np.float64]
Sampler = Callable[[int], FloatArray]
Algo = Literal["ls-nfsp", "naive-sp", "fictitious-sp"]
ALGOS: tuple[str, ...] = ("ls-nfsp", "naive-sp", "fictitious-sp")

#: Largest concentration of a mixture component (a spread of a few degrees on the sphere).
MAX_CONCENTRATION = 500.0


class ReservoirBuffer:
    """A uniform sample of at most ``capacity`` items of a stream (Vitter's algorithm R): the n-th item
    enters with probability ``capacity / n``, replacing a uniformly chosen one.

    Args:
        capacity: Items kept at most (the paper's K = 10^6).
        dim: Size of an item.
        seed: Seed of the replacement draws.
    """

    def __init__(self, capacity: int, dim: int, *, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected at least 1, got {capacity}")
        self.capacity = capacity
        # float32: at the paper's 10^6 items of a 137-value (observation, code) pair this is 0.5 GB, and
        # the pages are only touched as the reservoir fills.
        self.data = np.zeros((capacity, dim), dtype=np.float32)
        self.size = 0
        self.seen = 0
        self.rng = np.random.default_rng(seed)

    def add(self, items: FloatArray) -> None:
        """Offer (M, dim) items to the reservoir, in order."""
        for item in np.atleast_2d(items):
            self.seen += 1
            if self.size < self.capacity:
                self.data[self.size] = item
                self.size += 1
                continue
            j = int(self.rng.integers(0, self.seen))
            if j < self.capacity:
                self.data[j] = item

    def items(self) -> NDArray[np.float32]:
        return self.data[: self.size]


class MeanAverage(nn.Module):
    """The paper's average policy: a regression of the actions on the inputs by mean squared error.

    Its action is the fitted conditional mean, projected onto the sphere (what the decoder would read).
    """

    def __init__(self, input_dim: int, dim: int, *, hidden: int = 64) -> None:
        super().__init__()
        self.input_dim = max(input_dim, 1)
        self.net = nn.Sequential(nn.Linear(self.input_dim, hidden), nn.ELU(), nn.Linear(hidden, dim))

    def loss(self, inputs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return ((self.net(inputs) - actions) ** 2).sum(-1).mean()

    @torch.no_grad()
    def sample(self, inputs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        del generator
        out = self.net(inputs)
        return out / out.norm(dim=-1, keepdim=True).clamp_min(1e-8)


class MixtureAverage(nn.Module):
    """The distributional average policy: a mixture of ``components`` Power Spherical distributions whose
    weights, directions and concentrations are functions of the inputs, fitted by maximum likelihood."""

    def __init__(self, input_dim: int, dim: int, *, components: int = 8, hidden: int = 64) -> None:
        super().__init__()
        self.input_dim = max(input_dim, 1)
        self.k, self.dim = components, dim
        head = nn.Linear(hidden, components * (dim + 2))
        # Spread initial directions, so that components do not start on top of one another.
        with torch.no_grad():
            head.bias.normal_(0.0, 1.0)
        self.net = nn.Sequential(nn.Linear(self.input_dim, hidden), nn.ELU(), head)

    def _params(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        out = self.net(inputs).reshape(-1, self.k, self.dim + 2)
        logits = out[..., 0].log_softmax(-1)
        loc = out[..., 1 : 1 + self.dim]
        loc = loc / loc.norm(dim=-1, keepdim=True).clamp_min(1e-8)
        # Best responses are often pure, so the buffer can hold many copies of one point, whose likelihood
        # grows without bound with the concentration: capped, the fit stays finite.
        scale = (nn.functional.softplus(out[..., -1]) + 1e-3).clamp(max=MAX_CONCENTRATION)
        return logits, loc, scale

    def log_prob(self, inputs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        from power_spherical import PowerSpherical

        logits, loc, scale = self._params(inputs)
        comp = PowerSpherical(loc, scale).log_prob(actions[:, None, :].expand_as(loc))
        return torch.logsumexp(logits + comp, dim=-1)

    def loss(self, inputs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return -self.log_prob(inputs, actions).mean()

    @torch.no_grad()
    def sample(self, inputs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        from power_spherical import PowerSpherical

        logits, loc, scale = self._params(inputs)
        which = torch.multinomial(logits.exp(), 1, generator=generator).squeeze(-1)
        rows = torch.arange(loc.shape[0])
        return PowerSpherical(loc[rows, which], scale[rows, which]).rsample()


AverageKind = Literal["mse", "mixture"]


def make_average(kind: AverageKind, input_dim: int, dim: int) -> MeanAverage | MixtureAverage:
    if kind == "mse":
        return MeanAverage(input_dim, dim)
    if kind == "mixture":
        return MixtureAverage(input_dim, dim)
    raise ValueError(f"kind: expected 'mse' or 'mixture', got {kind!r}")


def fit_average(
    model: MeanAverage | MixtureAverage,
    inputs: torch.Tensor,
    actions: torch.Tensor,
    *,
    steps: int = 100,
    lr: float = 3e-3,
    batch: int = 512,
    generator: torch.Generator | None = None,
) -> list[float]:
    """Fit an average policy to a buffer, continuing from its current weights; the loss of each step."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        idx = torch.randint(0, actions.shape[0], (min(batch, actions.shape[0]),), generator=generator)
        loss = model.loss(inputs[idx], actions[idx])
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        losses.append(float(loss.detach()))
    return losses


def mixed(average: Sampler, best_response: Sampler, eta: float, rng: np.random.Generator) -> Sampler:
    """``sigma = eta * average + (1 - eta) * best response``: each action from the average with
    probability ``eta`` (the paper's main text and Appendix D)."""
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"eta: expected a probability in [0, 1], got {eta}")

    def sample(n: int) -> FloatArray:
        from_average = rng.uniform(size=n) < eta
        out = best_response(n)
        k = int(from_average.sum())
        if k:
            out[from_average] = average(k)
        return out

    return sample


class Learner(Protocol):
    """One player's best-response learner in a game."""

    def act(self, n: int) -> FloatArray:
        """(n, d) actions of the current best response."""
        ...

    def update(self, opponent: Sampler) -> None:
        """One learning step against an opponent given as a sampler of its actions."""
        ...

    def snapshot(self) -> Sampler:
        """A frozen copy of the current best response, as a sampler."""
        ...


@dataclass(frozen=True)
class SelfPlayConfig:
    """Attributes:
    algo: ``ls-nfsp``, ``naive-sp`` or ``fictitious-sp``.
    average: The average policy of LS-NFSP: ``mse`` (the paper's) or ``mixture``.
    eta: LS-NFSP's share of average-policy actions.
    reservoir: Reservoir capacity.
    batch: Actions each best response adds per iteration.
    fit_every: Iterations between fits of the average policies.
    seed: Seed of everything random.
    """

    algo: Algo = "ls-nfsp"
    average: AverageKind = "mixture"
    eta: float = 0.1
    reservoir: int = 20_000
    batch: int = 64
    fit_every: int = 10
    seed: int = 0


class SelfPlay:
    """Two players' learners under one of the self-play methods; :meth:`strategy` is each player's current
    output strategy (LS-NFSP: the average policy; naive: the latest best response; fictitious: the
    population of snapshots), as a sampler."""

    def __init__(
        self, learners: tuple[Learner, Learner], dim: int, cfg: SelfPlayConfig = SelfPlayConfig()
    ) -> None:
        if cfg.algo not in ALGOS:
            raise ValueError(f"algo: expected one of {', '.join(ALGOS)}, got {cfg.algo!r}")
        self.learners = learners
        self.cfg = cfg
        self.dim = dim
        self.rng = np.random.default_rng(cfg.seed)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        # The average networks' initial weights and the Power Spherical draws use torch's global random
        # state: seeded here, as every trainer of the toolkit seeds a run, so a run is its seed's.
        torch.manual_seed(cfg.seed)
        self.reservoirs = [ReservoirBuffer(cfg.reservoir, dim, seed=cfg.seed + k) for k in range(2)]
        self.averages = [make_average(cfg.average, 0, dim) for _ in range(2)]
        self.fitted = [False, False]
        self.populations: list[list[Sampler]] = [[learners[0].snapshot()], [learners[1].snapshot()]]
        self.iteration = 0

    def _average_sampler(self, k: int) -> Sampler:
        if not self.fitted[k]:
            return self.learners[k].act  # before the first fit the average is the best response itself

        def sample(n: int) -> FloatArray:
            return self.averages[k].sample(torch.zeros(n, 1), generator=self.gen).double().numpy()

        return sample

    def _population_sampler(self, k: int) -> Sampler:
        population = self.populations[k]

        def sample(n: int) -> FloatArray:
            which = self.rng.integers(0, len(population), size=n)
            out = np.zeros((n, self.dim))
            for j in np.unique(which):
                sel = which == j
                out[sel] = population[j](int(sel.sum()))
            return out

        return sample

    def strategy(self, k: int) -> Sampler:
        if self.cfg.algo == "ls-nfsp":
            return self._average_sampler(k)
        if self.cfg.algo == "fictitious-sp":
            return self._population_sampler(k)
        return self.learners[k].act

    def step(self) -> None:
        """One iteration: both players learn against the other, then record what they played."""
        cfg = self.cfg
        self.iteration += 1
        for k in range(2):
            other = 1 - k
            if cfg.algo == "ls-nfsp":
                opponent = mixed(self._average_sampler(other), self.learners[other].act, cfg.eta, self.rng)
            elif cfg.algo == "fictitious-sp":
                opponent = self._population_sampler(other)
            else:
                opponent = self.learners[other].act
            self.learners[k].update(opponent)
        for k in range(2):
            if cfg.algo == "ls-nfsp":
                # Only best-response actions go to the supervised memory.
                self.reservoirs[k].add(self.learners[k].act(cfg.batch))
                if self.iteration % cfg.fit_every == 0:
                    items = torch.as_tensor(self.reservoirs[k].items(), dtype=torch.float32)
                    fit_average(self.averages[k], torch.zeros(len(items), 1), items, generator=self.gen)
                    self.fitted[k] = True
            elif cfg.algo == "fictitious-sp":
                self.populations[k].append(self.learners[k].snapshot())
