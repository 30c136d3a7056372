"""The shipped sample clip: reproducible, the same motion in both formats, planted feet, jab before cross."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robostriker import data
from robostriker.mocap import rotations as rot
from robostriker.mocap.bvh import read_bvh
from robostriker.mocap.motion import Motion
from robostriker.mocap.mvnx import read_mvnx
from robostriker.mocap.sample import (
    FPS,
    MVN_BVH_NAMES,
    SAMPLE_FILES,
    Z_UP_TO_MVN_BVH,
    boxing_motion,
    write_samples,
)

SHIPPED = data.path("samples")


def extra(motion: Motion, key: str) -> Any:
    """A format-specific fact from ``meta.extra``, whose values are typed ``object`` there."""
    return motion.meta.extra[key]


@pytest.fixture(scope="module")
def mvnx() -> Motion:
    return read_mvnx(SHIPPED / SAMPLE_FILES[0])


@pytest.fixture(scope="module")
def world(mvnx: Motion) -> dict[str, np.ndarray]:
    """World positions (T, 3) of every joint of the shipped MVNX clip, by name [m]."""
    pos = mvnx.global_transforms()[0]
    return {name: pos[:, j] for j, name in enumerate(mvnx.skeleton.names)}


def test_regenerating_gives_the_shipped_bytes(tmp_path: Path) -> None:
    written = write_samples(tmp_path)
    assert [p.name for p in written] == list(SAMPLE_FILES)
    for name in SAMPLE_FILES:
        fresh, shipped = (tmp_path / name).read_bytes(), (SHIPPED / name).read_bytes()
        assert fresh == shipped, (
            f"{name} differs from a fresh run: regenerate with python -m robostriker.mocap.sample"
        )
        assert len(shipped) < 1_000_000


def test_clip_shape(mvnx: Motion) -> None:
    assert mvnx.fps == FPS
    assert 6.0 <= mvnx.duration <= 8.0
    assert int(np.sum(~mvnx.skeleton.is_end_site)) == 23
    assert mvnx.meta.foot_contacts is not None
    assert extra(mvnx, "foot_contacts_raw").shape == (mvnx.num_frames, 4)


def test_performer_is_178_cm(world: dict[str, np.ndarray], mvnx: Motion) -> None:
    # In the rest (identity calibration) pose the performer stands upright with the soles on the floor.
    rest = extra(mvnx, "calibration")["identity"]["pos"]
    head = mvnx.skeleton.index("Head")
    top = rest[head, 2] + mvnx.skeleton.offsets[mvnx.skeleton.index("pTopOfHead"), 2]
    assert top == pytest.approx(1.78, abs=1e-6)
    # In the guard stance the knees bend, so the head is lower than standing.
    assert 1.55 < world["pTopOfHead"][:, 2].max() < 1.78


def test_bvh_and_mvnx_agree(world: dict[str, np.ndarray]) -> None:
    bvh = read_bvh(SHIPPED / SAMPLE_FILES[1])
    assert bvh.fps == FPS
    pos_bvh = bvh.global_transforms()[0]
    # Undo the export convention: cm -> m, and (x, y, z)_BVH = C (x, y, z)_Z-up with C orthogonal.
    pos_z_up = (pos_bvh / 100.0) @ Z_UP_TO_MVN_BVH
    compared = 0
    for mvnx_name, bvh_name in MVN_BVH_NAMES.items():
        j = bvh.skeleton.index(bvh_name)
        np.testing.assert_allclose(pos_z_up[:, j], world[mvnx_name], atol=1e-3, err_msg=bvh_name)
        compared += 1
    assert compared == 28
    # The BVH is Y-up: the head is high on Y, the feet near Y = 0.
    head = bvh.skeleton.index("Head_End")
    assert pos_bvh[:, head, 1].min() > 150.0


@pytest.mark.parametrize(("side", "column"), [("Left", 0), ("Right", 1)])
def test_stance_feet_are_planted(mvnx: Motion, world: dict[str, np.ndarray], side: str, column: int) -> None:
    assert mvnx.meta.foot_contacts is not None
    stance = mvnx.meta.foot_contacts[:, column]
    assert 0.5 < stance.mean() < 1.0  # it stands most of the time, and steps
    foot_points = np.stack(
        [world[n] for n in (f"p{side}HeelFoot", f"p{side}Toe", f"{side}Foot", f"{side}Toe")], axis=1
    )
    lowest = foot_points[..., 2].min(axis=1)
    assert np.all(np.abs(lowest[stance]) < 0.01)
    assert lowest.min() > -1e-5  # never through the floor
    assert lowest[~stance].max() > 0.04  # a swinging foot clears the floor
    # The flagged contact points (heel, toe tip) do not slide or lift while flagged.
    raw = extra(mvnx, "foot_contacts_raw")
    labels = extra(mvnx, "foot_contact_labels")
    for point, label in ((f"p{side}HeelFoot", f"{side}Foot_Heel"), (f"p{side}Toe", f"{side}Foot_Toe")):
        flagged = raw[:, labels.index(label)]
        both = flagged[1:] & flagged[:-1]
        speed = np.linalg.norm(np.diff(world[point], axis=0), axis=1) * mvnx.fps
        assert speed[both].max() < 0.005, label
        assert np.all(np.abs(world[point][flagged, 2]) < 0.01), label


def test_rear_heel_rises_in_the_cross(mvnx: Motion, world: dict[str, np.ndarray]) -> None:
    raw = extra(mvnx, "foot_contacts_raw")
    labels = extra(mvnx, "foot_contact_labels")
    heel_up = ~raw[:, labels.index("RightFoot_Heel")] & raw[:, labels.index("RightFoot_Toe")]
    assert heel_up.any()
    assert world["pRightHeelFoot"][heel_up, 2].max() > 0.02


def test_jab_then_cross(world: dict[str, np.ndarray], mvnx: Motion) -> None:
    reach = {
        side: np.linalg.norm(world[f"p{side}TopOfHand"] - world[f"{side}UpperArm"], axis=1)
        for side in ("Left", "Right")
    }
    jab, cross = int(np.argmax(reach["Left"])), int(np.argmax(reach["Right"]))
    assert jab < cross
    # Both punches nearly straighten the arm (upper arm + forearm + hand = 0.715 m); in guard the fists
    # stay close.
    assert reach["Left"][jab] > 0.6 and reach["Right"][cross] > 0.6
    assert reach["Left"][0] < 0.5 and reach["Right"][0] < 0.5
    # The jab is thrown while the rear hand stays home, and the other way round.
    assert reach["Right"][jab] < 0.5 and reach["Left"][cross] < 0.5
    # The cross turns the hips: the pelvis faces the target more squarely at the cross than at the jab.
    quat = mvnx.global_transforms()[1][:, 0]
    yaw = rot.to_euler("ZYX", quat, degrees=True)[:, 0]
    assert yaw[cross] - yaw[jab] > 20.0


def test_step_forward_and_back(world: dict[str, np.ndarray]) -> None:
    pelvis_x = world["Pelvis"][:, 0]
    frames = {t: round(t * FPS) for t in (3.8, 4.8, 6.5)}
    assert pelvis_x[frames[4.8]] - pelvis_x[frames[3.8]] == pytest.approx(0.25, abs=0.01)
    assert pelvis_x[frames[6.5]] == pytest.approx(pelvis_x[frames[3.8]], abs=0.01)


def test_generation_is_deterministic() -> None:
    a, b = boxing_motion(), boxing_motion()
    np.testing.assert_array_equal(a.local_quat, b.local_quat)
    np.testing.assert_array_equal(a.local_pos, b.local_pos)
