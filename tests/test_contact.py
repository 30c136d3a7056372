"""Stance detection, the human floor and the foot lock, on synthetic feet with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robostriker.retarget.config import StanceConfig
from robostriker.retarget.ik.contact import detect_stance, human_floor, lock_foot, remove_short_phases, runs

FPS = 100.0


def walking_foot(
    T: int = 400, step: float = 1.0, floor: float = 0.02
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A foot that stands for 0.6 s, then swings 0.4 s forward by 0.5 m while lifting 10 cm, repeatedly.

    Returns (T,) lowest-point heights [m], (T, 2) horizontal positions [m] and (T,) true stance flags.
    """
    t = np.arange(T) / FPS
    phase = (t % step) / step
    stance = phase < 0.6
    swing = np.clip((phase - 0.6) / 0.4, 0.0, 1.0)
    # Smooth swing: the foot speeds up and slows down, lifting in the middle of the swing.
    s = 0.5 - 0.5 * np.cos(np.pi * swing)
    x = 0.5 * (np.floor(t / step) + np.where(stance, 0.0, s))
    z = floor + np.where(stance, 0.0, 0.1 * np.sin(np.pi * swing))
    return z, np.column_stack((x, np.zeros(T))), stance


def test_runs_and_short_phases() -> None:
    mask = np.array([0, 1, 1, 0, 1, 0, 0, 0, 1, 1, 1, 1], dtype=bool)
    assert runs(mask) == [(1, 3), (4, 5), (8, 12)]
    # Gaps shorter than 3 are filled first (1..5 merges), then runs shorter than 3 are dropped.
    out = remove_short_phases(mask, 3)
    assert runs(out) == [(1, 5), (8, 12)]


def test_stance_on_a_walking_foot() -> None:
    z, xy, truth = walking_foot()
    floor = human_floor(z[:, None], fps=FPS, window=2.0)
    np.testing.assert_allclose(floor, 0.02, atol=1e-12)
    found = detect_stance(z, xy, floor, fps=FPS, config=StanceConfig())
    # Every true stance phase is found, each boundary within 6 frames (the foot is slow and low right
    # after it lands and right before it leaves).
    true_runs, found_runs = runs(truth), runs(found)
    assert len(found_runs) == len(true_runs)
    for (a, b), (c, d) in zip(true_runs, found_runs, strict=True):
        assert abs(a - c) <= 6 and abs(b - d) <= 6
    assert np.mean(found == truth) > 0.95


def test_human_floor_is_local() -> None:
    rng = np.random.default_rng(0)
    low = 0.03 + 0.02 * rng.random((600, 2))
    floor = human_floor(low, fps=FPS, window=2.0)
    changed = low.copy()
    changed[:100] -= 0.5  # a different start of the clip (as if trimmed differently)
    floor2 = human_floor(changed, fps=FPS, window=2.0)
    # Frames more than a window and a half after the change see exactly the same floor, to the last bit:
    # the IK near a singular pose can tell a last-bit difference, and a trimmed clip must not.
    np.testing.assert_array_equal(floor[100 + 201 :], floor2[100 + 201 :])
    assert not np.allclose(floor[:100], floor2[:100])


def sole_targets(T: int, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    pos = np.column_stack(
        (0.01 * rng.standard_normal(T), 0.01 * rng.standard_normal(T), 0.02 + 0.005 * rng.random(T))
    )
    # A little pitch too: the lock keeps the heading only.
    rot = Rotation.from_euler("zyx", np.column_stack((yaw, np.full(T, 0.1), np.zeros(T)))).as_matrix()
    return pos, rot


def test_lock_holds_one_flat_pose_in_a_short_phase() -> None:
    T = 120
    stance = np.zeros(T, dtype=bool)
    stance[30:90] = True  # 0.6 s, shorter than half the lock window
    yaw = np.full(T, 3.1)  # near +-pi, where a plain mean of angles would fail
    yaw[60:] = -3.1
    pos, rot = sole_targets(T, yaw)
    config = StanceConfig()
    locked = lock_foot(pos, rot, stance, fps=FPS, config=config)
    inside = locked.pos_w[30:90]
    np.testing.assert_allclose(inside, inside[0][None].repeat(60, 0), atol=1e-12)
    assert inside[0, 2] == 0.0
    np.testing.assert_allclose(inside[0, :2], pos[30:90, :2].mean(axis=0), atol=1e-12)
    heading = locked.rot_w[30:90]
    np.testing.assert_allclose(heading, heading[0][None].repeat(60, 0), atol=1e-12)
    np.testing.assert_allclose(heading[0][:, 2], [0.0, 0.0, 1.0], atol=1e-12)  # flat: z up
    assert abs(abs(np.arctan2(heading[0][1, 0], heading[0][0, 0])) - np.pi) < 1e-6  # the mean of +-3.1 is pi
    # Held exactly inside, eased (weighted more than free, less than held) just outside, free far away.
    assert np.all(np.isinf(locked.weight[30:90]))
    assert 1.0 < locked.weight[29] < config.weight_scale and locked.weight[15] == 1.0
    assert np.linalg.norm(locked.pos_w[29] - inside[0]) < np.linalg.norm(pos[29] - inside[0])


def test_lock_of_a_long_phase_is_local_and_follows_the_drift() -> None:
    T = 800
    stance = np.ones(T, dtype=bool)
    pos, rot = sole_targets(T, np.zeros(T))
    pos[:, 0] += np.linspace(0.0, 0.08, T)  # the human foot drifts 8 cm over 8 s
    config = StanceConfig(hold=False)
    locked = lock_foot(pos, rot, stance, fps=FPS, config=config)
    cut = 250
    trimmed = lock_foot(pos[cut:], rot[cut:], stance[cut:], fps=FPS, config=config)
    half = round(0.5 * config.lock_window * FPS)
    # Beyond half a lock window from the cut the lock is the same: trimming does not move those frames.
    np.testing.assert_allclose(trimmed.pos_w[half:], locked.pos_w[cut + half :], atol=1e-12)
    # It follows the drift (1 cm/s here), not the noise (which moves the target at up to 1.4 m/s).
    speed = np.abs(np.diff(locked.pos_w[:, 0])) * FPS
    assert speed.max() < 0.03 and np.abs(np.diff(pos[:, 0])).max() * FPS > 1.0
    assert locked.weight.tolist() == [config.weight_scale] * T


@pytest.mark.parametrize("hold", [True, False])
def test_lock_leaves_swing_frames_alone(hold: bool) -> None:
    T = 200
    stance = np.zeros(T, dtype=bool)
    stance[50:80] = True
    pos, rot = sole_targets(T, np.zeros(T))
    locked = lock_foot(pos, rot, stance, fps=FPS, config=StanceConfig(hold=hold))
    blend = round(StanceConfig().blend * FPS)
    free = np.concatenate((np.arange(0, 50 - blend), np.arange(80 + blend, T)))
    np.testing.assert_array_equal(locked.pos_w[free], pos[free])
    np.testing.assert_array_equal(locked.rot_w[free], rot[free])
    assert np.all(locked.weight[free] == 1.0)
