"""A two-player zero-sum game on the latent hypersphere whose answer is known: the benchmark that tells
whether a self-play method converges, since boxing itself cannot be checked against an equilibrium.

Each player picks a point on the unit sphere S^{d-1} (a latent code); the row player receives
``u(x, y) = x^T A y`` and the column player ``-u``. Mixed strategies are distributions on the sphere, and
since ``u`` is bilinear only their means matter: with ``m_x = E[x]`` and ``m_y = E[y]``,

- the row player's best response to ``m_y`` is the pure point ``A m_y / ||A m_y||``, worth ``||A m_y||``;
- the column player's is ``-A^T m_x / ||A^T m_x||``, worth ``||A^T m_x||`` to it;
- for an invertible ``A`` the value of the game is 0, and the equilibria are exactly the pairs of
  zero-mean strategies (the uniform distribution on the sphere among them); no pure strategy is one;
- the **exploitability** (NashConv, as OpenSpiel computes it) of a strategy pair is what both players
  gain by best-responding: ``||A m_y|| + ||A^T m_x||``, zero exactly at an equilibrium.

With ``A`` a rotation, every pure strategy is exploitable by 1 and best responses chase each other around
the sphere: the continuous rock-paper-scissors on which naive self-play cycles.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def normalise(x: FloatArray) -> FloatArray:
    """Rows of ``x`` scaled onto the unit sphere (a zero row stays finite)."""
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class LatentGame:
    """The bilinear game ``u(x, y) = x^T A y`` on the sphere (see the module docstring).

    Attributes:
        payoff: (d, d) the matrix ``A``.
    """

    payoff: FloatArray

    @staticmethod
    def rotation(dim: int = 8, *, seed: int = 0) -> LatentGame:
        """The game of a random rotation ``A`` (orthogonal, determinant +1), ``dim`` at least 2."""
        if dim < 2:
            raise ValueError(f"dim: expected at least 2, got {dim}")
        q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(dim, dim)))
        q = q * np.sign(np.diag(r))
        if np.linalg.det(q) < 0:
            q[:, 0] = -q[:, 0]
        return LatentGame(q)

    @property
    def dim(self) -> int:
        return int(self.payoff.shape[0])

    def payoffs(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """(N,) the row player's payoffs of (N, d) row and column points."""
        return np.einsum("ni,ij,nj->n", x, self.payoff, y)

    def best_response(self, opponent_mean: FloatArray, *, player: int) -> FloatArray:
        """(d,) the pure best response of ``player`` (0 row, 1 column) to an opponent strategy's mean."""
        if player == 0:
            return normalise(self.payoff @ opponent_mean)
        return normalise(-self.payoff.T @ opponent_mean)

    def exploitability(self, row: FloatArray, column: FloatArray) -> float:
        """NashConv of two strategies given by samples (M, d) and (K, d) (or by their means, (d,))."""
        m_x = np.mean(np.atleast_2d(row), axis=0)
        m_y = np.mean(np.atleast_2d(column), axis=0)
        return float(np.linalg.norm(self.payoff @ m_y) + np.linalg.norm(self.payoff.T @ m_x))


class SphereLearner:
    """A best-response learner of the latent game: a pure strategy (a point ``b`` on the sphere) that takes
    a projected gradient-ascent step towards its best response to the opponent's sampled mean.

    Args:
        game: The game.
        player: 0 (row) or 1 (column).
        lr: Step size; with a large one it jumps to the best response at once.
        samples: Opponent actions drawn per update.
        seed: Seed of the starting point.
    """

    def __init__(
        self, game: LatentGame, player: int, *, lr: float = 0.3, samples: int = 256, seed: int = 0
    ) -> None:
        if player not in (0, 1):
            raise ValueError(f"player: expected 0 (row) or 1 (column), got {player}")
        self.game, self.player, self.lr, self.samples = game, player, lr, samples
        self.point = normalise(np.random.default_rng(seed).normal(size=game.dim))

    def act(self, n: int) -> FloatArray:
        return np.tile(self.point, (n, 1))

    def update(self, opponent: Callable[[int], FloatArray]) -> None:
        mean = opponent(self.samples).mean(axis=0)
        grad = self.game.payoff @ mean if self.player == 0 else -self.game.payoff.T @ mean
        self.point = normalise(self.point + self.lr * grad)

    def snapshot(self) -> Callable[[int], FloatArray]:
        point = self.point.copy()
        return lambda n: np.tile(point, (n, 1))
