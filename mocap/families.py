"""Skeleton families: which source joint plays which canonical joint, and which joints are left/right.

Every mocap rig names its joints its own way. Everything downstream (height, segment lengths, mirroring,
retargeting) speaks one vocabulary instead, :data:`CANONICAL_JOINTS`. Each canonical joint is the source
joint at the *proximal* end of its segment: ``upper_arm`` is the shoulder joint, ``forearm`` the elbow,
``hand`` the wrist, ``thigh`` the hip joint, ``shin`` the knee, ``foot`` the ankle, ``toe`` the ball of
the foot, ``neck`` the base of the neck and ``head`` the top of the neck. ``spine`` is the lowest spine
joint above the pelvis and ``chest`` the highest one below the neck and the collars. Optional end points
(:data:`END_POINTS`) come from BVH End Sites or MVNX anatomical points where the rig has them.

A *family* is a TOML file (``data/skeletons/<family>.toml``; a user writes the same format for a rig that no
shipped family knows, see :func:`load_name_map`)::

    name = "lafan_mixamo"
    description = "LAFAN1 and Mixamo rigs"
    identify = ["Hips", "LeftUpLeg", "LeftArm"]        # names that are typical of the family

    [[sides]]                                           # left/right naming, tried in order
    kind = "prefix"                                     # "prefix" or "suffix"
    left = "Left"
    right = "Right"

    [joints]                                            # canonical -> source name, or alternatives
    pelvis = "Hips"
    chest = ["Spine2", "Spine1", "Spine"]               # the first one present (and plausible) wins

Names are matched after removing namespaces (``Beta:Hips``, ``mixamorig:Hips``), a prefix that every joint
shares (``mixamorig_``), case and punctuation, so ``Toes_L``, ``toes_l`` and ``ToesL`` are one name. A
candidate is accepted only where the tree agrees with it (a shin must hang below its thigh, the chest must
carry the neck and both arms), which lets one name mean different joints in different families
(``RightShoulder`` is the upper arm in an MVN BVH and the collar in MVNX). The chest is defined by the tree
(the lowest common ancestor of the neck and the two shoulder chains), whatever the names say. A spine, neck
or end point that no name gives is found from the tree too: the spine is the chest's ancestor just above
the pelvis, the neck the head's ancestor just above the chest, an end point the farthest leaf below its
joint, and in a rig without toe joints the toe is the foot's end site. End sites of zero length
(``OFFSET 0 0 0``) never stand for anything.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from robostriker import data
from robostriker.mocap.errors import InputError
from robostriker.mocap.motion import Skeleton

__all__ = [
    "CANONICAL_JOINTS",
    "END_POINTS",
    "REQUIRED_JOINTS",
    "Family",
    "SideRule",
    "SkeletonMap",
    "builtin_families",
    "load_families",
    "load_name_map",
    "map_skeleton",
    "recognize",
    "side_pairs",
    "strip_namespace",
]

logger = logging.getLogger(__name__)

SIDES = ("left", "right")
_LIMB_JOINTS = ("collar", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toe")

#: The canonical joints, in the order every canonical array uses.
CANONICAL_JOINTS: tuple[str, ...] = (
    "pelvis",
    "spine",
    "chest",
    "neck",
    "head",
    *(f"{side}_{joint}" for side in SIDES for joint in _LIMB_JOINTS),
)

#: Optional canonical end points (no rotation of their own): crown, finger tips, toe tips, heels.
END_POINTS: tuple[str, ...] = (
    "head_top",
    "left_hand_end",
    "right_hand_end",
    "left_toe_end",
    "right_toe_end",
    "left_heel",
    "right_heel",
)

#: Canonical joints that height, normalisation and retargeting cannot do without. Collars are optional:
#: many rigs hang the upper arm straight from the chest.
REQUIRED_JOINTS: tuple[str, ...] = tuple(n for n in CANONICAL_JOINTS if not n.endswith("_collar"))

_VALID_MAP_KEYS = (*CANONICAL_JOINTS, *END_POINTS)

Relation = Literal["below", "below_or_self", "above", "above_or_self"]

#: What the tree must say about a candidate, relative to canonical joints already mapped: "below" means
#: a strict descendant. Checks against joints not (yet) mapped are skipped.
_CONSTRAINTS: dict[str, tuple[tuple[str, Relation], ...]] = {
    "pelvis": (),
    "head": (("pelvis", "below"),),
    "neck": (("pelvis", "below"), ("head", "above")),
    "chest": (
        ("pelvis", "below"),
        ("neck", "above"),
        ("head", "above"),
        *((f"{s}_{j}", "above") for s in SIDES for j in ("collar", "upper_arm")),
    ),
    "spine": (("pelvis", "below"), ("chest", "above_or_self")),
    "head_top": (("head", "below"),),
}
for _s in SIDES:
    _CONSTRAINTS.update(
        {
            f"{_s}_thigh": (("pelvis", "below"),),
            f"{_s}_shin": ((f"{_s}_thigh", "below"),),
            f"{_s}_foot": ((f"{_s}_shin", "below"),),
            f"{_s}_toe": ((f"{_s}_foot", "below"),),
            f"{_s}_collar": (("pelvis", "below"),),
            f"{_s}_upper_arm": ((f"{_s}_collar", "below"), ("pelvis", "below")),
            f"{_s}_forearm": ((f"{_s}_upper_arm", "below"),),
            f"{_s}_hand": ((f"{_s}_forearm", "below"),),
            f"{_s}_hand_end": ((f"{_s}_hand", "below"),),
            f"{_s}_toe_end": ((f"{_s}_toe", "below"), (f"{_s}_foot", "below")),
            f"{_s}_heel": ((f"{_s}_foot", "below"),),
        }
    )

# The head and the limbs are resolved before the chest, which the tree defines from the neck and both
# shoulder chains, and the spine after it so that it can be checked against the chest. A neck that no name
# gives is looked for once more after the chest, from the tree.
_RESOLVE_ORDER: tuple[str, ...] = (
    "pelvis",
    "head",
    "neck",
    *(f"{side}_{joint}" for side in SIDES for joint in _LIMB_JOINTS),
    "chest",
    "spine",
    "neck",
    *END_POINTS,
)

#: Where an end point is searched for structurally: the canonical joints it may hang from, in order.
_END_POINT_PARENTS: dict[str, tuple[str, ...]] = {
    "head_top": ("head",),
    **{f"{s}_hand_end": (f"{s}_hand",) for s in SIDES},
    **{f"{s}_toe_end": (f"{s}_toe", f"{s}_foot") for s in SIDES},
}

_SEPARATORS = "_ .-|"


@dataclass(frozen=True)
class SideRule:
    """One left/right naming convention, e.g. prefix ``Left``/``Right`` or suffix ``_L``/``_R``.

    Matching is case-sensitive (``l``/``r`` as a prefix must not pair ``LowerBack`` with anything).
    """

    kind: Literal["prefix", "suffix"]
    left: str
    right: str

    def counterpart(self, name: str) -> tuple[str, str] | None:
        """The twin's name and the side of ``name`` (``"left"``/``"right"``); None if the rule fails."""
        for this, other, side in ((self.left, self.right, "left"), (self.right, self.left, "right")):
            if self.kind == "prefix" and name.startswith(this) and len(name) > len(this):
                return other + name[len(this) :], side
            if self.kind == "suffix" and name.endswith(this) and len(name) > len(this):
                return name[: -len(this)] + other, side
        return None


#: Rules used for a family (or a user's map) that lists none.
DEFAULT_SIDE_RULES: tuple[SideRule, ...] = (
    SideRule("prefix", "Left", "Right"),
    SideRule("prefix", "left", "right"),
    SideRule("prefix", "LEFT", "RIGHT"),
    SideRule("suffix", "_Left", "_Right"),
    SideRule("suffix", "_left", "_right"),
    SideRule("suffix", "_L", "_R"),
    SideRule("suffix", "_l", "_r"),
    SideRule("suffix", ".L", ".R"),
    SideRule("suffix", ".l", ".r"),
    SideRule("prefix", "L_", "R_"),
    SideRule("prefix", "l_", "r_"),
    SideRule("prefix", "L", "R"),
    SideRule("prefix", "l", "r"),
    SideRule("suffix", "L", "R"),
)


@dataclass(frozen=True)
class Family:
    """A skeleton family: how its joint names map onto the canonical joints.

    Attributes:
        name: Family name, e.g. ``"xsens_bvh"``.
        joints: Canonical joint or end point -> source names to try, first present wins.
        identify: Source names typical of the family; they break ties between families.
        sides: Left/right naming rules for mirroring (:data:`DEFAULT_SIDE_RULES` where empty).
        description: One line for humans.
        source: The TOML file the family was read from.
    """

    name: str
    joints: Mapping[str, tuple[str, ...]]
    identify: tuple[str, ...] = ()
    sides: tuple[SideRule, ...] = ()
    description: str = ""
    source: str = ""


@dataclass(frozen=True)
class SkeletonMap:
    """The result of recognising a skeleton.

    Attributes:
        family: Name of the family whose names were used.
        joints: Canonical joint or end point -> joint index in the skeleton (only those found).
        unmapped: Canonical joints, then end points, that no joint of the skeleton plays.
        side_pairs: (left, right) joint-index pairs for every left/right pair of the skeleton, end sites
            included; joints on the midline are not listed.
        joint_names: The skeleton's joint names, for messages.
    """

    family: str
    joints: Mapping[str, int]
    unmapped: tuple[str, ...]
    side_pairs: tuple[tuple[int, int], ...]
    joint_names: tuple[str, ...] = field(default=(), repr=False)

    def has(self, canonical: str) -> bool:
        return canonical in self.joints

    def index(self, canonical: str) -> int:
        """Joint index of a canonical joint; the error lists the canonical names that are mapped."""
        try:
            return self.joints[canonical]
        except KeyError:
            raise ValueError(
                f"canonical: {canonical!r} is not mapped in this skeleton; mapped: {', '.join(self.joints)}"
            ) from None

    @property
    def mapped(self) -> dict[str, str]:
        """Canonical name -> source joint name, in canonical order."""
        order = [n for n in (*CANONICAL_JOINTS, *END_POINTS) if n in self.joints]
        return {n: self.joint_names[self.joints[n]] for n in order}

    def mirror_permutation(self, num_joints: int | None = None) -> NDArray[np.int64]:
        """(J,) index of each joint's mirror twin (itself on the midline); an involution."""
        n = len(self.joint_names) if num_joints is None else num_joints
        perm = np.arange(n, dtype=np.int64)
        for left, right in self.side_pairs:
            perm[left], perm[right] = right, left
        return perm


# ---------------------------------------------------------------------------------------------------------
# Names


def strip_namespace(name: str) -> str:
    """The joint name without a namespace or DAG path: ``"Beta:Hips"`` and ``"rig|Hips"`` -> ``"Hips"``."""
    return re.split(r"[:|]", name)[-1]


def _bare_names(skeleton: Skeleton) -> list[str]:
    """Joint names without namespaces and without a prefix that every (non end site) joint shares."""
    names = [strip_namespace(n) for n in skeleton.names]
    joints = [n for n, end in zip(names, skeleton.is_end_site, strict=True) if not end]
    if len(joints) > 1:
        prefix = os.path.commonprefix(joints)  # noqa: RUF071 (a character prefix is what is wanted)
        # Only a prefix that ends at a separator is a prefix; "Left" shared by chance is not.
        cut = max(prefix.rfind(c) for c in _SEPARATORS) + 1
        prefix = prefix[:cut]
        if prefix:
            names = [n[len(prefix) :] if n.startswith(prefix) and len(n) > len(prefix) else n for n in names]
    return names


def _key(name: str) -> str:
    """Matching key: lower case, letters and digits only."""
    return re.sub(r"[^0-9a-z]", "", name.lower())


# ---------------------------------------------------------------------------------------------------------
# Family files


def _as_names(value: object, *, path: Path, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value):
        raise InputError(
            f"expected a joint name or a non-empty list of joint names, got {value!r}", path=path, where=where
        )
    return tuple(value)


def load_name_map(toml_path: str | PathLike[str]) -> Family:
    """Read a family file (the shipped ones or a user's map for a rig no family knows).

    Only ``[joints]`` is required; ``name`` defaults to the file's stem. Unknown keys are errors, so a
    misspelt canonical name never passes silently.

    Raises:
        InputError: The file is missing, is not TOML, or holds a key or value this format does not have.
    """
    path = Path(toml_path)
    try:
        with path.open("rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise InputError("name map not found", path=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None

    allowed = {"name", "description", "identify", "sides", "joints"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise InputError(f"unknown keys {unknown}; valid keys: {', '.join(sorted(allowed))}", path=path)
    name = doc.get("name", path.stem)
    description = doc.get("description", "")
    if not isinstance(name, str) or not name or not isinstance(description, str):
        raise InputError("name and description must be strings", path=path)

    table = doc.get("joints")
    if not isinstance(table, dict) or not table:
        raise InputError("expected a [joints] table mapping canonical joints to source names", path=path)
    joints: dict[str, tuple[str, ...]] = {}
    for canonical, value in table.items():
        if canonical not in _VALID_MAP_KEYS:
            raise InputError(
                f"unknown canonical joint {canonical!r}; valid names: {', '.join(_VALID_MAP_KEYS)}",
                path=path,
                where=f"[joints] {canonical}",
            )
        joints[canonical] = _as_names(value, path=path, where=f"[joints] {canonical}")

    identify = _as_names(doc["identify"], path=path, where="identify") if "identify" in doc else ()

    sides_doc = doc.get("sides", [])
    if not isinstance(sides_doc, list):
        raise InputError("expected [[sides]] tables with kind, left and right", path=path, where="sides")
    sides: list[SideRule] = []
    for k, rule in enumerate(sides_doc):
        where = f"[[sides]] #{k + 1}"
        if not isinstance(rule, dict) or set(rule) != {"kind", "left", "right"}:
            raise InputError(
                f"expected exactly the keys kind, left, right; got {rule!r}", path=path, where=where
            )
        if rule["kind"] not in ("prefix", "suffix"):
            raise InputError(
                f'kind: expected "prefix" or "suffix", got {rule["kind"]!r}', path=path, where=where
            )
        if (
            not all(isinstance(rule[s], str) and rule[s] for s in ("left", "right"))
            or rule["left"] == rule["right"]
        ):
            raise InputError("left and right must be different non-empty strings", path=path, where=where)
        sides.append(SideRule(rule["kind"], rule["left"], rule["right"]))

    return Family(
        name=name,
        joints=joints,
        identify=identify,
        sides=tuple(sides),
        description=description,
        source=str(path),
    )


@functools.cache
def builtin_families() -> tuple[Family, ...]:
    """The families shipped in ``data/skeletons``, sorted by name."""
    folder = data.path("skeletons")
    return tuple(load_name_map(p) for p in sorted(folder.glob("*.toml")))


def load_families(*, extra: Iterable[str | PathLike[str] | Family] = ()) -> tuple[Family, ...]:
    """The shipped families plus the user's; a user family with a shipped family's name replaces it."""
    families = {f.name: f for f in builtin_families()}
    for item in extra:
        family = item if isinstance(item, Family) else load_name_map(item)
        families[family.name] = family
    return tuple(families.values())


# ---------------------------------------------------------------------------------------------------------
# Mapping one skeleton with one family


class _Tree:
    """A skeleton prepared for mapping: ancestor queries, chain lengths and name lookup."""

    def __init__(self, skeleton: Skeleton):
        self.skeleton = skeleton
        self.parents = skeleton.parents
        bare = _bare_names(skeleton)
        self.bare = bare
        # A length scale for "zero" tests that works in any unit.
        self.scale = float(np.max(np.linalg.norm(skeleton.offsets, axis=1), initial=0.0))
        self.by_key: dict[str, list[int]] = {}
        for j, n in enumerate(bare):
            self.by_key.setdefault(_key(n), []).append(j)

    def below(self, j: int, a: int) -> bool:
        """Whether ``j`` is a strict descendant of ``a``."""
        if j == a:
            return False
        k = j
        while k >= 0:
            k = int(self.parents[k])
            if k == a:
                return True
        return False

    def lca(self, joints: Sequence[int]) -> int:
        """Lowest common ancestor (or self) of several joints."""
        paths = []
        for j in joints:
            path = []
            while j >= 0:
                path.append(j)
                j = int(self.parents[j])
            paths.append(path[::-1])
        common = -1
        for level in zip(*paths, strict=False):
            if all(v == level[0] for v in level):
                common = level[0]
            else:
                break
        return common

    def lookup(self, names: Sequence[str]) -> Iterable[int]:
        """Joints matching the names, in the order of the names."""
        for name in names:
            bare = strip_namespace(name)
            hits = self.by_key.get(_key(bare), [])
            # An exact spelling beats a case- or punctuation-insensitive match.
            yield from sorted(hits, key=lambda j: self.bare[j] != bare)

    def chain_length(self, j: int, stop: int) -> float:
        """Sum of offset lengths from ``stop`` (exclusive) down to ``j`` (inclusive)."""
        total = 0.0
        while j != stop and j >= 0:
            total += float(np.linalg.norm(self.skeleton.offsets[j]))
            j = int(self.parents[j])
        return total


def _satisfies(tree: _Tree, canonical: str, j: int, mapping: Mapping[str, int]) -> bool:
    for other, relation in _CONSTRAINTS.get(canonical, ()):
        a = mapping.get(other)
        if a is None:
            continue
        ok = {
            "below": tree.below(j, a),
            "below_or_self": j == a or tree.below(j, a),
            "above": tree.below(a, j),
            "above_or_self": j == a or tree.below(a, j),
        }[relation]
        if not ok:
            return False
    return True


def _has_length(tree: _Tree, canonical: str, j: int, mapping: Mapping[str, int]) -> bool:
    """False for an end point at zero distance from its joint (exporters write "OFFSET 0 0 0" End Sites)."""
    if canonical not in END_POINTS:
        return True
    start = next((mapping[p] for p in _END_POINT_PARENTS.get(canonical, ("",)) if p in mapping), None)
    if canonical.endswith("_heel"):
        start = mapping.get(canonical.replace("_heel", "_foot"))
    return start is None or tree.chain_length(j, start) > 1e-6 * tree.scale


def _structural(tree: _Tree, canonical: str, mapping: Mapping[str, int]) -> int | None:
    """A joint for ``canonical`` from the tree alone, or None."""
    parents = tree.parents
    if canonical == "chest":
        tops = [mapping.get("neck", mapping.get("head"))]
        for side in SIDES:
            tops.append(mapping.get(f"{side}_collar", mapping.get(f"{side}_upper_arm")))
        if any(t is None for t in tops):
            return None
        chest = tree.lca([t for t in tops if t is not None])
        neck = mapping.get("neck")
        # Rigs that hang the collars from the neck: the chest is then the joint below the neck.
        while chest >= 0 and chest in (neck, mapping.get("head")):
            chest = int(parents[chest])
        pelvis = mapping.get("pelvis")
        if chest < 0 or (pelvis is not None and not tree.below(chest, pelvis)):
            return None
        return chest
    if canonical == "spine":
        top, pelvis = mapping.get("chest"), mapping.get("pelvis")
        if top is None or pelvis is None or not tree.below(top, pelvis):
            return None
        j = top
        while int(parents[j]) != pelvis:
            j = int(parents[j])
        return j
    if canonical == "neck":
        base, head = mapping.get("chest"), mapping.get("head")
        if base is None or head is None or not tree.below(head, base):
            return None
        j = head
        while int(parents[j]) != base:
            j = int(parents[j])
        return None if j == head else j
    if canonical in _END_POINT_PARENTS:
        start = next((mapping[p] for p in _END_POINT_PARENTS[canonical] if p in mapping), None)
        if start is None:
            return None
        return _farthest_leaf(tree, start, set(mapping.values()))
    if canonical.endswith("_toe"):
        # A rig without toe joints still marks where the foot ends (a BVH End Site): that point stands in
        # for the toe, so the foot keeps a direction.
        foot = mapping.get(canonical.replace("_toe", "_foot"))
        return None if foot is None else _farthest_leaf(tree, foot, set(mapping.values()))
    return None


def _farthest_leaf(tree: _Tree, start: int, taken: set[int]) -> int | None:
    """The leaf below ``start`` with the longest chain from it, not passing another canonical joint."""
    n = tree.skeleton.num_joints
    has_child = np.zeros(n, dtype=bool)
    has_child[tree.parents[tree.parents >= 0]] = True
    best, best_len = None, 1e-6 * tree.scale
    for j in range(n):
        if has_child[j] or not tree.below(j, start):
            continue
        k, blocked = int(tree.parents[j]), j in taken
        while k != start:
            blocked |= k in taken
            k = int(tree.parents[k])
        length = tree.chain_length(j, start)
        # A zero-length end site (some exporters write "OFFSET 0 0 0") says nothing about where the end is.
        if not blocked and length > best_len:
            best, best_len = j, length
    return best


def map_skeleton(skeleton: Skeleton, family: Family) -> tuple[SkeletonMap, int]:
    """Map a skeleton with one family.

    Returns:
        The map, and how many of :data:`CANONICAL_JOINTS` the family's *names* gave (the recognition
        score; joints found from the tree alone are in the map but not in the score).
    """
    tree = _Tree(skeleton)
    mapping: dict[str, int] = {}
    by_name = 0
    for canonical in _RESOLVE_ORDER:
        if canonical in mapping:
            continue
        used = set(mapping.values())
        if canonical == "spine" and "chest" in mapping:
            # A rig with a single spine joint has spine and chest on the same joint.
            used.discard(mapping["chest"])
        candidates = [
            j
            for j in tree.lookup(family.joints.get(canonical, ()))
            if j not in used
            and _satisfies(tree, canonical, j, mapping)
            and _has_length(tree, canonical, j, mapping)
        ]
        if canonical == "chest":
            # The chest is defined by the tree (the joint that carries the neck and both shoulder chains),
            # so the tree decides and the names only count towards the score, or stand in where the
            # neck or an arm is missing.
            found = _structural(tree, canonical, mapping)
            chosen = found if found is not None else (candidates[0] if candidates else None)
            by_name += chosen is not None and chosen in candidates
        elif candidates:
            chosen = candidates[0]
            by_name += canonical in CANONICAL_JOINTS
        else:
            chosen = _structural(tree, canonical, mapping)
            if chosen is not None and chosen in used and canonical != "spine":
                chosen = None
        if chosen is not None:
            mapping[canonical] = chosen

    order = (*CANONICAL_JOINTS, *END_POINTS)
    mapping = {n: mapping[n] for n in order if n in mapping}
    unmapped = tuple(n for n in order if n not in mapping)
    pairs = side_pairs(skeleton, family.sides or DEFAULT_SIDE_RULES)
    smap = SkeletonMap(
        family=family.name,
        joints=mapping,
        unmapped=unmapped,
        side_pairs=pairs,
        joint_names=skeleton.names,
    )
    return smap, by_name


def _check_sides(smap: SkeletonMap) -> None:
    """Warn where the canonical left and right joints are not twins by the naming rules."""
    twin = {a: b for a, b in smap.side_pairs} | {b: a for a, b in smap.side_pairs}
    for joint in _LIMB_JOINTS:
        left, right = smap.joints.get(f"left_{joint}"), smap.joints.get(f"right_{joint}")
        if left is not None and right is not None and twin.get(left) != right:
            logger.warning(
                "left_%s (%s) and right_%s (%s) are not a left/right pair by name; mirror() keeps them",
                joint,
                smap.joint_names[left],
                joint,
                smap.joint_names[right],
            )


def side_pairs(
    skeleton: Skeleton, rules: Sequence[SideRule] = DEFAULT_SIDE_RULES
) -> tuple[tuple[int, int], ...]:
    """(left, right) joint-index pairs by the naming rules; end sites pair through their parents.

    Exported end sites are often named after their parent with a suffix (``Toes_L_End``), which a suffix
    rule cannot see, so an end site that no rule pairs is paired with the end site at the same place
    among the children of its parent's twin.
    """
    bare = _bare_names(skeleton)
    index: dict[str, int] = {}
    for j, n in enumerate(bare):
        index.setdefault(n, j)
    twin = list(range(skeleton.num_joints))
    pairs: list[tuple[int, int]] = []
    for j, name in enumerate(bare):
        if twin[j] != j:
            continue
        for rule in rules:
            hit = rule.counterpart(name)
            if hit is None:
                continue
            other, side = hit
            k = index.get(other)
            if k is not None and k != j and twin[k] == k:
                twin[j], twin[k] = k, j
                pairs.append((j, k) if side == "left" else (k, j))
                break
    left_of = {a for a, _ in pairs}
    for p in range(skeleton.num_joints):
        q = twin[p]
        if q <= p:
            continue
        ends_p = [c for c in skeleton.children(p) if skeleton.is_end_site[c] and twin[c] == c]
        ends_q = [c for c in skeleton.children(q) if skeleton.is_end_site[c] and twin[c] == c]
        for a, b in zip(ends_p, ends_q, strict=False):
            twin[a], twin[b] = b, a
            pairs.append((a, b) if p in left_of else (b, a))
    return tuple(sorted(pairs))


# ---------------------------------------------------------------------------------------------------------
# Recognition


def recognize(
    skeleton: Skeleton,
    *,
    families: Sequence[Family] | None = None,
    required: Sequence[str] = REQUIRED_JOINTS,
    path: str | PathLike[str] | None = None,
) -> SkeletonMap:
    """Find the family that explains a skeleton best and map it.

    The winner is the family whose names give the most canonical joints; ties go to the family with more
    of its identifying names present.

    Args:
        skeleton: The source skeleton (names as in the file).
        families: Families to consider; the shipped ones by default. Pass ``[load_name_map(p)]`` to use a
            user's map alone.
        required: Canonical joints that must be mapped; pass ``()`` to accept any result (``inspect``).
        path: The file the skeleton came from, for the error message.

    Raises:
        InputError: A required joint is unmapped; the message lists the canonical joints still unmapped
            and the file's joint names.
    """
    candidates = builtin_families() if families is None else tuple(families)
    tree = _Tree(skeleton)
    best: tuple[int, int, str] | None = None
    best_map: SkeletonMap | None = None
    for family in candidates:
        smap, score = map_skeleton(skeleton, family)
        identified = sum(1 for n in family.identify if _key(strip_namespace(n)) in tree.by_key)
        rank = (score, identified, family.name)
        # Highest score, then most identifying names; the name only makes the choice deterministic.
        if best is None or rank[:2] > best[:2] or (rank[:2] == best[:2] and rank[2] < best[2]):
            best, best_map = rank, smap
        logger.debug(
            "family %s: %d canonical joints by name, %d identifying names", family.name, score, identified
        )

    if best_map is None or best is None:
        return _checked(
            SkeletonMap(
                "unknown", {}, (*CANONICAL_JOINTS, *END_POINTS), side_pairs(skeleton), skeleton.names
            ),
            closest="none",
            required=required,
            path=path,
        )
    closest = best_map.family
    if best[0] < len(CANONICAL_JOINTS) // 2 and len(candidates) > 1:
        # A few generic names ("Head", "Neck") in common do not make a rig a member of a family.
        best_map = dataclasses.replace(best_map, family="unknown")
    return _checked(best_map, closest=closest, required=required, path=path)


def _checked(
    smap: SkeletonMap, *, closest: str, required: Sequence[str], path: str | PathLike[str] | None
) -> SkeletonMap:
    if any(n not in smap.joints for n in required):
        still = [n for n in CANONICAL_JOINTS if n not in smap.joints]
        raise InputError(
            f"skeleton not recognised (closest family: {closest}); canonical joints still unmapped: "
            f"{', '.join(still)}; the file's joints: {', '.join(smap.joint_names)}. Write a name map "
            "(a TOML file like those in data/skeletons) and pass it with --name-map (name_map= in Python)",
            path=path,
        )
    _check_sides(smap)
    return smap
