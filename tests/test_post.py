"""Post-processing facts: smoothing and resampling never break ranges or velocity limits, durations are
exact, and finite-difference velocities recover known rates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robostriker.mocap import rotations as rot
from robostriker.retarget.post import angular_velocity_w, resample_qpos, smooth_qpos


def random_limited_trajectory(rng: np.random.Generator, T: int, vmax: float, fps: float) -> np.ndarray:
    """Joint trajectories in [-1, 1] whose steps never exceed vmax / fps, plus a moving free base."""
    steps = rng.uniform(-1, 1, size=(T, 5)) * vmax / fps
    q = np.clip(np.cumsum(steps, axis=0), -1.0, 1.0)
    base = np.zeros((T, 7))
    base[:, 0] = np.linspace(0, 1, T)
    base[:, 3:7] = rot.from_euler("z", np.linspace(0, 2.0, T)[:, None])
    return np.concatenate((base, q), axis=1)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 10_000), sigma=st.floats(0.0, 0.05), fps_out=st.sampled_from([25.0, 30.0, 50.0, 77.0])
)
def test_smoothing_and_resampling_keep_ranges_and_velocity_bounds(
    seed: int, sigma: float, fps_out: float
) -> None:
    fps, vmax = 120.0, 3.0
    q = random_limited_trajectory(np.random.default_rng(seed), 240, vmax, fps)
    out = resample_qpos(smooth_qpos(q, fps=fps, sigma=sigma), fps_in=fps, fps_out=fps_out)
    joints = out[:, 7:]
    assert joints.min() >= -1.0 - 1e-12 and joints.max() <= 1.0 + 1e-12
    assert np.max(np.abs(np.diff(joints, axis=0))) * fps_out <= vmax * (1 + 1e-9)


def test_resampling_keeps_the_duration_and_the_end_points() -> None:
    q = random_limited_trajectory(np.random.default_rng(0), 121, 2.0, 120.0)  # exactly 1 s
    out = resample_qpos(q, fps_in=120.0, fps_out=50.0)
    assert len(out) == 51
    np.testing.assert_allclose(out[0], q[0])
    np.testing.assert_allclose(out[-1, 7:], q[-1, 7:], atol=1e-12)


def test_angular_velocity_recovers_a_constant_rate() -> None:
    fps, rate = 100.0, 2.5
    angle = np.arange(50) / fps * rate
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    quat = rot.from_matrix(np.stack([_axis_angle(axis, a) for a in angle]))
    w = angular_velocity_w(quat, fps=fps)
    np.testing.assert_allclose(w, np.broadcast_to(axis * rate, w.shape), atol=1e-9)


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


@pytest.mark.parametrize("sigma", [0.0, 0.02])
def test_smoothing_keeps_unit_quaternions(sigma: float) -> None:
    q = random_limited_trajectory(np.random.default_rng(1), 60, 2.0, 60.0)
    q[::2, 3:7] *= -1.0  # the same rotations with flipped signs
    out = smooth_qpos(q, fps=60.0, sigma=sigma)
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:7], axis=1), 1.0, atol=1e-12)
    if sigma:
        assert np.all(np.sum(out[1:, 3:7] * out[:-1, 3:7], axis=1) > 0.99)
