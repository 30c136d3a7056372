"""The adversarial motion prior: its loss falls on separable data, the gradient penalty is the real samples'
own, the style reward's formula, and real transitions read from a release."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from robostriker.strategy.warmup.amp import (
    TRANSITION_DIM,
    AmpConfig,
    AmpDiscriminator,
    reference_transitions,
    style_reward,
)


def test_the_style_reward_formula() -> None:
    scores = torch.tensor([1.0, 0.0, -1.0, 3.0, 2.0])
    torch.testing.assert_close(style_reward(scores), torch.tensor([1.0, 0.75, 0.0, 0.0, 0.75]))


def test_the_loss_falls_on_separable_data_and_the_scores_reach_their_targets() -> None:
    torch.manual_seed(0)
    real = torch.randn(512, 8) + 2.0
    fake = torch.randn(512, 8) - 2.0
    disc = AmpDiscriminator(AmpConfig(hidden_dims=(32, 32), gradient_penalty=0.1), input_dim=8)
    disc.train()
    disc.norm.update(torch.cat((real, fake)))
    opt = torch.optim.Adam(disc.parameters(), lr=3e-3)
    first = float(disc.loss(real, fake).total.detach())
    for _ in range(300):
        terms = disc.loss(real, fake)
        opt.zero_grad()
        terms.total.backward()
        opt.step()
    last = float(disc.loss(real, fake).total.detach())
    assert last < 0.2 * first, (first, last)
    with torch.no_grad():
        mean_real, mean_fake = float(disc(real).mean()), float(disc(fake).mean())
    assert mean_real == pytest.approx(1.0, abs=0.2)
    assert mean_fake == pytest.approx(-1.0, abs=0.2)
    assert float(disc.reward(real).mean()) > 0.9 and float(disc.reward(fake).mean()) < 0.1


def test_the_gradient_penalty_is_taken_on_the_real_samples_only() -> None:
    torch.manual_seed(1)
    disc = AmpDiscriminator(AmpConfig(hidden_dims=(16,)), input_dim=5)
    real, fake = torch.randn(64, 5), torch.randn(64, 5)
    x = real.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(disc(x).sum(), x)
    expected = grad.pow(2).sum(-1).mean()
    terms = disc.loss(real, fake)
    torch.testing.assert_close(terms.gradient_penalty, expected)
    # Other fake samples change the fake term, not the penalty.
    other = disc.loss(real, 10 * torch.randn(64, 5))
    torch.testing.assert_close(other.gradient_penalty, terms.gradient_penalty)
    assert not torch.allclose(other.fake, terms.fake)
    torch.testing.assert_close(terms.total, terms.real + terms.fake + 10.0 * terms.gradient_penalty)


def test_real_transitions_are_consecutive_frames_of_each_clip(tmp_path: Path) -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    from test_tracker_env import punch_clip

    from robostriker.retarget.clip import save_clip
    from robostriker.retarget.library.store import init_library
    from robostriker.skills.tracker.reference import ReferenceMotion

    save_clip(punch_clip(1.0), tmp_path / "a.npz")
    save_clip(punch_clip(0.5), tmp_path / "b.npz")
    lib = init_library(tmp_path / "lib")
    lib.add([tmp_path / "a.npz", tmp_path / "b.npz"], validate=False)
    lib.release("v1.0.0", "two")
    ref = ReferenceMotion.from_library(tmp_path / "lib", version="v1.0.0")
    pairs = reference_transitions(ref)
    assert pairs.shape == (int((ref.lengths - 1).sum()), TRANSITION_DIM)
    # The second half of each pair is the first half of the next, within a clip.
    np.testing.assert_array_equal(
        pairs[:-1, TRANSITION_DIM // 2 :][: ref.lengths[0] - 2],
        pairs[1 : ref.lengths[0] - 1, : TRANSITION_DIM // 2],
    )
