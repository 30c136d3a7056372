"""Skeleton-family recognition: synthetic rigs of every family, user maps, errors, and the real clips."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robostriker.mocap.errors import InputError
from robostriker.mocap.families import (
    CANONICAL_JOINTS,
    END_POINTS,
    REQUIRED_JOINTS,
    SideRule,
    builtin_families,
    load_families,
    load_name_map,
    recognize,
    side_pairs,
    strip_namespace,
)
from robostriker.mocap.motion import Skeleton

SIDES = {"left": "Left", "right": "Right"}


def make_rig(
    names: Mapping[str, str],
    *,
    root: str | None = None,
    spine_links: Sequence[str] = (),
    neck_links: Sequence[str] = (),
    hip_links: Mapping[str, str] | None = None,
    zero_spine: bool = False,
    end_names: Mapping[str, str] | None = None,
    prefix: str = "",
) -> Skeleton:
    """A Y-up human standing in a T-pose, facing +Z, left = +X [cm], named per ``names``.

    ``names`` maps canonical joints to joint names; ``spine_links`` are extra joints between spine and
    chest, ``neck_links`` between neck and head, ``hip_links`` zero-length joints between the pelvis and
    each thigh (CMU's LHipJoint), ``zero_spine`` puts the spine joint at the pelvis (CMU's LowerBack).
    End sites are named ``<parent>_End`` unless ``end_names`` (canonical end point -> name) says otherwise.
    """
    rows: list[tuple[str, str | None, tuple[float, float, float], bool]] = []
    end_names = dict(end_names or {})

    def add(name: str, parent: str | None, offset: tuple[float, float, float], end: bool = False) -> str:
        rows.append((prefix + name, None if parent is None else prefix + parent, offset, end))
        return name

    top = None
    if root is not None:
        top = add(root, None, (0.0, 0.0, 0.0))
    pelvis = add(names["pelvis"], top, (0.0, 95.0, 0.0))
    spine = add(names["spine"], pelvis, (0.0, 0.0 if zero_spine else 10.0, 0.0))
    chain = [spine, *spine_links, names["chest"]]
    rise = 25.0 + (10.0 if zero_spine else 0.0)
    for parent, child in itertools.pairwise(chain):
        add(child, parent, (0.0, rise / (len(chain) - 1), 0.0))
    chest = names["chest"]
    neck = add(names["neck"], chest, (0.0, 20.0, 0.0))
    chain = [neck, *neck_links, names["head"]]
    for parent, child in itertools.pairwise(chain):
        add(child, parent, (0.0, 10.0 / (len(chain) - 1), 0.0))
    head = names["head"]
    add(end_names.get("head_top", f"{head}_End"), head, (0.0, 18.0, 0.0), True)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        collar = add(names[f"{side}_collar"], chest, (3.0 * sign, 18.0, 0.0))
        arm = add(names[f"{side}_upper_arm"], collar, (14.0 * sign, 0.0, 0.0))
        fore = add(names[f"{side}_forearm"], arm, (28.0 * sign, 0.0, 0.0))
        hand = add(names[f"{side}_hand"], fore, (25.0 * sign, 0.0, 0.0))
        add(end_names.get(f"{side}_hand_end", f"{hand}_End"), hand, (18.0 * sign, 0.0, 0.0), True)
        hip_parent = pelvis
        if hip_links:
            hip_parent = add(hip_links[side], pelvis, (0.0, 0.0, 0.0))
        thigh = add(names[f"{side}_thigh"], hip_parent, (9.0 * sign, -5.0, 0.0))
        shin = add(names[f"{side}_shin"], thigh, (0.0, -42.0, 0.0))
        foot = add(names[f"{side}_foot"], shin, (0.0, -42.0, 0.0))
        toe = add(names[f"{side}_toe"], foot, (0.0, -6.0, 13.0))
        add(end_names.get(f"{side}_toe_end", f"{toe}_End"), toe, (0.0, 0.0, 6.0), True)
    index = {name: k for k, (name, _, _, _) in enumerate(rows)}
    return Skeleton(
        names=tuple(r[0] for r in rows),
        parents=np.array([-1 if r[1] is None else index[r[1]] for r in rows], dtype=np.int64),
        offsets=np.array([r[2] for r in rows], dtype=np.float64),
        is_end_site=np.array([r[3] for r in rows], dtype=np.bool_),
    )


def sided(torso: Mapping[str, str], limb: Mapping[str, str], fmt: str) -> dict[str, str]:
    """Canonical -> name for a family whose limb names are ``fmt.format(side=..., part=...)``."""
    out = dict(torso)
    for side, word in SIDES.items():
        short = word[0]
        for part, name in limb.items():
            out[f"{side}_{part}"] = fmt.format(Side=word, S=short, s=short.lower(), part=name)
    return out


XSENS_BVH = sided(
    {"pelvis": "Hips", "spine": "Chest", "chest": "Chest4", "neck": "Neck", "head": "Head"},
    {
        "collar": "Collar",
        "upper_arm": "Shoulder",
        "forearm": "Elbow",
        "hand": "Wrist",
        "thigh": "Hip",
        "shin": "Knee",
        "foot": "Ankle",
        "toe": "Toe",
    },
    "{Side}{part}",
)
XSENS_MVNX = sided(
    {"pelvis": "Pelvis", "spine": "L5", "chest": "T8", "neck": "Neck", "head": "Head"},
    {
        "collar": "Shoulder",
        "upper_arm": "UpperArm",
        "forearm": "ForeArm",
        "hand": "Hand",
        "thigh": "UpperLeg",
        "shin": "LowerLeg",
        "foot": "Foot",
        "toe": "Toe",
    },
    "{Side}{part}",
)
LAFAN = sided(
    {"pelvis": "Hips", "spine": "Spine", "chest": "Spine2", "neck": "Neck", "head": "Head"},
    {
        "collar": "Shoulder",
        "upper_arm": "Arm",
        "forearm": "ForeArm",
        "hand": "Hand",
        "thigh": "UpLeg",
        "shin": "Leg",
        "foot": "Foot",
        "toe": "Toe",
    },
    "{Side}{part}",
)
MIXAMO = {**LAFAN, "left_toe": "LeftToeBase", "right_toe": "RightToeBase"}
BANDAI = sided(
    {"pelvis": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head"},
    {
        "collar": "Shoulder",
        "upper_arm": "UpperArm",
        "forearm": "LowerArm",
        "hand": "Hand",
        "thigh": "UpperLeg",
        "shin": "LowerLeg",
        "foot": "Foot",
        "toe": "Toes",
    },
    "{part}_{S}",
)
CMU_BVH = sided(
    {"pelvis": "Hips", "spine": "LowerBack", "chest": "Spine1", "neck": "Neck", "head": "Head"},
    {
        "collar": "Shoulder",
        "upper_arm": "Arm",
        "forearm": "ForeArm",
        "hand": "Hand",
        "thigh": "UpLeg",
        "shin": "Leg",
        "foot": "Foot",
        "toe": "ToeBase",
    },
    "{Side}{part}",
)
CMU_ASF = sided(
    {"pelvis": "root", "spine": "lowerback", "chest": "thorax", "neck": "lowerneck", "head": "head"},
    {
        "collar": "clavicle",
        "upper_arm": "humerus",
        "forearm": "radius",
        "hand": "wrist",
        "thigh": "femur",
        "shin": "tibia",
        "foot": "foot",
        "toe": "toes",
    },
    "{s}{part}",
)
BIOVISION = sided(
    {"pelvis": "Hips", "spine": "Ab", "chest": "Chest", "neck": "Neck", "head": "Head"},
    {
        "collar": "Collar",
        "upper_arm": "Shoulder",
        "forearm": "Elbow",
        "hand": "Wrist",
        "thigh": "Hip",
        "shin": "Knee",
        "foot": "Ankle",
        "toe": "Toes",
    },
    "{Side}{part}",
)

RIGS: dict[str, tuple[dict[str, str], dict[str, Any]]] = {
    "xsens_bvh": (XSENS_BVH, {"spine_links": ("Chest2", "Chest3")}),
    "xsens_mvnx": (
        XSENS_MVNX,
        {
            "spine_links": ("L3", "T12"),
            "end_names": {
                "head_top": "pTopOfHead",
                "left_hand_end": "pLeftTopOfHand",
                "right_hand_end": "pRightTopOfHand",
                "left_toe_end": "pLeftToe",
                "right_toe_end": "pRightToe",
            },
        },
    ),
    "lafan": (LAFAN, {"spine_links": ("Spine1",)}),
    "mixamo": (MIXAMO, {"spine_links": ("Spine1",), "prefix": "mixamorig:"}),
    "bandai": (BANDAI, {"root": "joint_Root"}),
    "cmu_bvh": (
        CMU_BVH,
        {
            "zero_spine": True,
            "spine_links": ("Spine",),
            "neck_links": ("Neck1",),
            "hip_links": {"left": "LHipJoint", "right": "RHipJoint"},
        },
    ),
    "cmu_asf": (
        CMU_ASF,
        {
            "zero_spine": True,
            "spine_links": ("upperback",),
            "neck_links": ("upperneck",),
            "hip_links": {"left": "lhipjoint", "right": "rhipjoint"},
        },
    ),
    "biovision": (BIOVISION, {}),
}
EXPECTED_FAMILY = {
    "xsens_bvh": "xsens_bvh",
    "xsens_mvnx": "xsens_mvnx",
    "lafan": "lafan_mixamo",
    "mixamo": "lafan_mixamo",
    "bandai": "bandai",
    "cmu_bvh": "cmu",
    "cmu_asf": "cmu",
    "biovision": "biovision",
}


@pytest.mark.parametrize("rig", sorted(RIGS))
def test_every_family_is_recognised_with_every_canonical_joint(rig: str) -> None:
    names, options = RIGS[rig]
    skeleton = make_rig(names, **options)
    smap = recognize(skeleton)
    assert smap.family == EXPECTED_FAMILY[rig]
    prefix = str(options.get("prefix", ""))
    # Each canonical joint is exactly the joint the rig was built with for it.
    assert smap.mapped == {
        **{c: prefix + names[c] for c in CANONICAL_JOINTS},
        **{c: smap.mapped[c] for c in END_POINTS if c in smap.mapped},
    }
    assert not [c for c in smap.unmapped if c in CANONICAL_JOINTS]
    # The synthetic end sites all have length, so every rig has its head top, finger and toe tips.
    for end in ("head_top", "left_hand_end", "right_hand_end", "left_toe_end", "right_toe_end"):
        assert end in smap.joints


def test_namespaces_and_shared_prefixes_are_ignored() -> None:
    names, options = RIGS["xsens_bvh"]
    plain = recognize(make_rig(names, **options))
    for prefix in ("Beta:", "rig|Beta:", "mixamorig_", "Char1 "):
        smap = recognize(make_rig(names, prefix=prefix, **options))
        assert smap.family == "xsens_bvh", prefix
        assert smap.joints == plain.joints, prefix
    assert strip_namespace("mixamorig:Hips") == "Hips"
    assert strip_namespace("a|b:Hips") == "Hips"


def test_one_name_can_mean_different_joints_in_different_families() -> None:
    """RightShoulder is the upper arm in an MVN BVH and the collar in MVNX."""
    bvh = recognize(make_rig(XSENS_BVH, spine_links=("Chest2", "Chest3")))
    mvnx = recognize(make_rig(XSENS_MVNX, spine_links=("L3", "T12")))
    assert bvh.mapped["right_upper_arm"] == "RightShoulder"
    assert mvnx.mapped["right_collar"] == "RightShoulder"


def test_chest_and_spine_follow_the_tree_when_names_do_not_say() -> None:
    """A LAFAN rig with three spine links above Spine: the chest is the joint carrying neck and collars."""
    names = {**LAFAN, "chest": "UpperChest"}
    smap = recognize(make_rig(names, spine_links=("Spine1", "Spine2")))
    assert smap.family == "lafan_mixamo"
    assert smap.mapped["chest"] == "UpperChest"
    assert smap.mapped["spine"] == "Spine"


def test_a_neck_is_found_from_the_tree_when_no_name_gives_it() -> None:
    names = {**LAFAN, "neck": "Collum"}
    smap = recognize(make_rig(names, spine_links=("Spine1",)))
    assert smap.family == "lafan_mixamo"
    assert smap.mapped["neck"] == "Collum" and smap.mapped["chest"] == "Spine2"


def test_zero_length_end_sites_are_not_end_points() -> None:
    names, options = RIGS["bandai"]
    skeleton = make_rig(names, **options)
    offsets = skeleton.offsets.copy()
    offsets[skeleton.is_end_site] = 0.0
    smap = recognize(Skeleton(skeleton.names, skeleton.parents, offsets, skeleton.is_end_site))
    assert not [e for e in END_POINTS if e in smap.joints]
    assert len([c for c in CANONICAL_JOINTS if c in smap.joints]) == len(CANONICAL_JOINTS)


@pytest.mark.parametrize("rig", ["bandai", "cmu_bvh", "cmu_asf", "xsens_mvnx", "mixamo"])
def test_side_pairs_swap_every_left_joint_with_its_right_twin(rig: str) -> None:
    names, options = RIGS[rig]
    skeleton = make_rig(names, **options)
    smap = recognize(skeleton)
    twin = smap.mirror_permutation()
    assert np.array_equal(twin[twin], np.arange(skeleton.num_joints))
    for part in (
        "collar",
        "upper_arm",
        "forearm",
        "hand",
        "thigh",
        "shin",
        "foot",
        "toe",
        "hand_end",
        "toe_end",
    ):
        assert twin[smap.index(f"left_{part}")] == smap.index(f"right_{part}")
    # Every joint off the midline is paired, and each pair is the rig's mirror image (left at +X).
    rest = np.zeros((skeleton.num_joints, 3))
    for j, p in enumerate(skeleton.parents):
        rest[j] = skeleton.offsets[j] + (rest[p] if p >= 0 else 0.0)
    lateral = set(np.flatnonzero(np.abs(rest[:, 0]) > 1e-9).tolist())
    assert lateral <= {j for pair in smap.side_pairs for j in pair}
    for left, right in smap.side_pairs:
        assert rest[left, 0] >= 0.0
        np.testing.assert_allclose(rest[left], rest[right] * [-1.0, 1.0, 1.0], atol=1e-12)


def test_cmu_prefix_rules_do_not_pair_midline_joints() -> None:
    """The CMU rule "l"/"r" must not pair LowerBack or lowerback with anything."""
    skeleton = make_rig(CMU_ASF, zero_spine=True, hip_links={"left": "lhipjoint", "right": "rhipjoint"})
    rules = [SideRule("prefix", "L", "R"), SideRule("prefix", "l", "r")]
    paired = {skeleton.names[j] for pair in side_pairs(skeleton, rules) for j in pair}
    assert "lowerback" not in paired and "lowerneck" not in paired
    assert {"lhipjoint", "rhipjoint", "lfemur", "rfemur"} <= paired


def test_user_name_map_maps_an_unknown_rig(tmp_path: Path) -> None:
    torso = {"pelvis": "root_j", "spine": "back_lo", "chest": "back_hi", "neck": "nek", "head": "skull"}
    limbs = {
        "collar": "clav",
        "upper_arm": "arm_a",
        "forearm": "arm_b",
        "hand": "paw",
        "thigh": "leg_a",
        "shin": "leg_b",
        "foot": "ped",
        "toe": "digit",
    }
    names = dict(torso)
    for side, tag in (("left", "sx"), ("right", "dx")):
        names.update({f"{side}_{part}": f"{tag}_{n}" for part, n in limbs.items()})
    skeleton = make_rig(names)

    # No shipped family knows these names: the error lists what is missing and what the file has.
    with pytest.raises(InputError) as err:
        recognize(skeleton, path="odd_rig.bvh")
    message = str(err.value)
    assert message.startswith("odd_rig.bvh: ")
    assert "left_thigh" in message and "right_hand" in message
    assert "sx_leg_a" in message and "root_j" in message

    toml = tmp_path / "odd_rig.toml"
    lines = [
        'name = "odd_rig"',
        "",
        "[[sides]]",
        'kind = "prefix"',
        'left = "sx_"',
        'right = "dx_"',
        "",
        "[joints]",
    ]
    lines += [f'{c} = ["not_there", "{n}"]' for c, n in names.items()]
    toml.write_text("\n".join(lines) + "\n")
    family = load_name_map(toml)
    assert family.name == "odd_rig"
    smap = recognize(skeleton, families=[family])
    assert smap.family == "odd_rig"
    assert {c: smap.mapped[c] for c in CANONICAL_JOINTS} == names
    assert smap.mirror_permutation()[smap.index("left_hand")] == smap.index("right_hand")
    # A user family with a shipped family's name replaces it.
    renamed = tmp_path / "bandai.toml"
    renamed.write_text(toml.read_text().replace('name = "odd_rig"', 'name = "bandai"'))
    families = load_families(extra=[renamed])
    assert len(families) == len(builtin_families())
    assert recognize(skeleton, families=families).family == "bandai"


def test_recognize_can_report_instead_of_raising() -> None:
    names = {**LAFAN}
    skeleton = make_rig(names)
    keep = [j for j, n in enumerate(skeleton.names) if "Toe" not in n]
    # Drop the toes (they are leaves with their end sites): the rig is then incomplete.
    remap = {old: new for new, old in enumerate(keep)}
    reduced = Skeleton(
        names=tuple(skeleton.names[j] for j in keep),
        parents=np.array([remap.get(int(skeleton.parents[j]), -1) for j in keep], dtype=np.int64),
        offsets=skeleton.offsets[keep],
        is_end_site=skeleton.is_end_site[keep],
    )
    with pytest.raises(InputError, match="left_toe"):
        recognize(reduced)
    smap = recognize(reduced, required=())
    assert smap.family == "lafan_mixamo"
    assert "left_toe" in smap.unmapped and "left_toe" in REQUIRED_JOINTS


def test_a_rig_without_toe_joints_uses_the_foot_end_site_as_its_toe() -> None:
    skeleton = make_rig(LAFAN)
    names = list(skeleton.names)
    keep = [j for j, n in enumerate(names) if not n.endswith("Toe")]
    remap = {old: new for new, old in enumerate(keep)}
    parents = []
    for j in keep:
        p = int(skeleton.parents[j])
        # The toe's end site now hangs from the foot.
        parents.append(-1 if p < 0 else remap[p] if p in remap else remap[int(skeleton.parents[p])])
    reduced = Skeleton(
        names=tuple(names[j] for j in keep),
        parents=np.array(parents, dtype=np.int64),
        offsets=skeleton.offsets[keep],
        is_end_site=skeleton.is_end_site[keep],
    )
    smap = recognize(reduced)
    assert smap.mapped["left_toe"] == "LeftToe_End" and smap.mapped["right_toe"] == "RightToe_End"
    assert "left_toe_end" in smap.unmapped


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('[joints]\nleft_elbow = "x"\n', "unknown canonical joint 'left_elbow'; valid names: pelvis"),
        ("[joints]\npelvis = 3\n", "expected a joint name"),
        ('name = "x"\n', r"expected a \[joints\] table"),
        ('[joints]\npelvis = "a"\n[[sides]]\nkind = "infix"\nleft = "L"\nright = "R"\n', "kind"),
        ("[joints\n", "not valid TOML"),
    ],
)
def test_bad_name_maps_say_what_is_wrong(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "map.toml"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        load_name_map(path)
    assert str(path) in str(err.value)


def test_shipped_families_load() -> None:
    names = {f.name for f in builtin_families()}
    assert {"xsens_bvh", "xsens_mvnx", "lafan_mixamo", "bandai", "cmu", "biovision"} <= names


SHARED_FAMILIES = {
    "xsens_bvh": "xsens_bvh",
    "mvnx": "xsens_mvnx",
    "bandai": "bandai",
    "boxing": "biovision",
    "cmu": "cmu",
}


@pytest.mark.shared_mocap
def test_real_clips_are_recognised_with_every_canonical_joint(shared_mocap: Path) -> None:
    from robostriker.mocap.load import read_motion

    files = sorted(p for p in shared_mocap.glob("*/*") if p.suffix.lower() in (".bvh", ".mvnx"))
    assert files, f"no clips under {shared_mocap}"
    for path in files:
        smap = recognize(read_motion(path).skeleton, path=path)
        assert smap.family == SHARED_FAMILIES[path.parent.name], path
        assert [c for c in CANONICAL_JOINTS if c not in smap.joints] == [], path
        assert "head_top" in smap.joints or path.parent.name == "bandai", path
