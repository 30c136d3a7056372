"""The package layout stays true: imports run one way, mocap -> retarget -> skills -> strategy, inside
``retarget`` from the robot model up to the report (see ``retarget/__init__.py``), and inside ``strategy``
from the arena up to the bouts (see ``strategy/__init__.py``).

Every import of every module is read with ``ast`` (those inside functions and ``TYPE_CHECKING`` blocks
too), resolved to the module it names and checked against :data:`ALLOWED`. A failure lists each back edge
with its file and line.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = ("mocap", "retarget", "skills", "strategy", "cli", "data")

_RETARGET_TOP = {"data", "mocap", "retarget"}
#: Layer -> the layers its modules may import (each layer may import itself).
ALLOWED: dict[str, set[str]] = {
    "data": set(),
    "mocap": {"data"},
    "retarget": {"data", "mocap"},
    "retarget.robot": _RETARGET_TOP,
    "retarget.ik": _RETARGET_TOP | {"retarget.robot"},
    "retarget.formats": _RETARGET_TOP | {"retarget.robot", "retarget.ik"},
    "retarget.library": _RETARGET_TOP | {"retarget.robot"},
    "retarget.report": _RETARGET_TOP | {"retarget.robot", "retarget.library"},
}
_RETARGET_ALL = {"data", "mocap", *(k for k in ALLOWED if k.startswith("retarget"))}
ALLOWED["skills"] = _RETARGET_ALL
ALLOWED["skills.tracker"] = _RETARGET_ALL | {"skills"}
ALLOWED["skills.latent"] = _RETARGET_ALL | {"skills", "skills.tracker"}
_SKILLS_ALL = {"skills", "skills.tracker", "skills.latent"}
_STRATEGY_BELOW = _RETARGET_ALL | _SKILLS_ALL | {"strategy"}
ALLOWED["strategy"] = _RETARGET_ALL | _SKILLS_ALL
ALLOWED["strategy.arena"] = _STRATEGY_BELOW
ALLOWED["strategy.warmup"] = _STRATEGY_BELOW | {"strategy.arena"}
ALLOWED["strategy.selfplay"] = _STRATEGY_BELOW | {"strategy.arena", "strategy.warmup"}
ALLOWED["strategy.bouts"] = _STRATEGY_BELOW | {"strategy.arena", "strategy.warmup", "strategy.selfplay"}
_STRATEGY_ALL = {k for k in ALLOWED if k.startswith("strategy")}
ALLOWED["cli"] = _RETARGET_ALL | _SKILLS_ALL | _STRATEGY_ALL

#: Folders whose subpackages are layers of their own.
SUBPACKAGES = {
    top: {k.split(".")[1] for k in ALLOWED if k.startswith(f"{top}.")}
    for top in ("retarget", "skills", "strategy")
}


def layer(module: str) -> str:
    """The layer of a ``robostriker.*`` module name: its folder, and for ``retarget``, ``skills`` and
    ``strategy`` its subpackage."""
    parts = module.split(".")[1:]
    if parts[0] in SUBPACKAGES and len(parts) > 1 and parts[1] in SUBPACKAGES[parts[0]]:
        return f"{parts[0]}.{parts[1]}"
    return parts[0]


@dataclass(frozen=True)
class Edge:
    source: str  # file, relative to the repository
    line: int
    importer: str
    imported: str


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(["robostriker", *parts])


def _is_module(name: str) -> bool:
    """Whether ``robostriker.<...>`` names a module or package of this repository."""
    rel = REPO.joinpath(*name.split(".")[1:])
    return rel.with_suffix(".py").is_file() or (rel / "__init__.py").is_file()


def imports(source: str, *, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """``(line, module)`` for every ``robostriker`` module that ``source`` imports.

    ``from P import name`` counts as an import of ``P.name`` where that is a module, else of ``P``;
    relative imports are resolved against ``module``.
    """
    package = module if is_package else module.rpartition(".")[0]
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names if a.name.startswith("robostriker."))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            if base != "robostriker" and not base.startswith("robostriker."):
                continue
            for alias in node.names:
                full = f"{base}.{alias.name}"
                out.append((node.lineno, full if _is_module(full) else base))
    return out


def back_edges(edges: list[Edge]) -> list[Edge]:
    """The edges that :data:`ALLOWED` forbids."""
    bad = []
    for e in edges:
        if e.imported == "robostriker":
            bad.append(e)  # the bare top package has no code; an import of it hides what is used
            continue
        src, dst = layer(e.importer), layer(e.imported)
        if src != dst and dst not in ALLOWED[src]:
            bad.append(e)
    return bad


def tree_edges() -> list[Edge]:
    edges = []
    for folder in FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            name = module_name(path)
            for line, imported in imports(
                path.read_text(), module=name, is_package=path.name == "__init__.py"
            ):
                edges.append(Edge(str(path.relative_to(REPO)), line, name, imported))
    return edges


def describe(e: Edge) -> str:
    src = layer(e.importer)
    return f"{e.source}:{e.line}: {e.importer} imports {e.imported} ({src} may import {sorted(ALLOWED[src])})"


def test_the_tree_imports_one_way() -> None:
    edges = tree_edges()
    assert len(edges) > 300  # the reader sees the real imports, not an empty tree
    bad = back_edges(edges)
    assert not bad, "back edges:\n" + "\n".join(map(describe, bad))


@pytest.mark.parametrize(
    ("module", "source"),
    [
        # The robot model reaching up into the IK.
        ("robostriker.retarget.robot.frames", "from robostriker.retarget.ik.targets import TargetSet"),
        # The library reaching sideways into the formats, inside a function.
        (
            "robostriker.retarget.library.store",
            "def f():\n    from robostriker.retarget.formats import export",
        ),
        # retarget importing a later stage, by a plain import.
        ("robostriker.retarget.clip", "import robostriker.skills.tracker.env"),
        # A relative import out of the robot model into the report.
        ("robostriker.retarget.robot.g1_model", "from ..report import render"),
        # mocap importing retarget through the package: `from robostriker.retarget import clip`.
        ("robostriker.mocap.bvh", "from robostriker.retarget import clip"),
        # The arena reaching up into the warm-up's rewards.
        ("robostriker.strategy.arena.sim", "from robostriker.strategy.warmup.rewards import task_reward"),
        # The tracker reaching into Stage II.
        ("robostriker.skills.tracker.env", "from robostriker.skills.latent.model import LatentSkillModel"),
        # The warm-up reaching into self-play.
        ("robostriker.strategy.warmup.env", "from robostriker.strategy.selfplay import nfsp"),
    ],
)
def test_a_back_edge_added_on_purpose_is_caught(module: str, source: str) -> None:
    found = imports(source, module=module)
    assert found, "the import was not read"
    assert back_edges([Edge("x.py", line, module, imported) for line, imported in found])


def test_allowed_edges_pass() -> None:
    for module, source in [
        ("robostriker.retarget.ik.pipeline", "from robostriker.retarget.robot import g1_model"),
        ("robostriker.retarget.report.site", "from robostriker.retarget.library.store import Library"),
        ("robostriker.skills.tracker.env", "from robostriker.retarget.robot import g1_constants as c"),
        ("robostriker.retarget.ik.run", "from . import pipeline"),
        (
            "robostriker.strategy.selfplay.env",
            "from robostriker.strategy.warmup.rewards import TaskRewardConfig",
        ),
        ("robostriker.strategy.bouts.render", "from robostriker.strategy import metrics as m"),
    ]:
        edges = [Edge("x.py", line, module, imported) for line, imported in imports(source, module=module)]
        assert edges and not back_edges(edges), source


@pytest.mark.parametrize("folder", ["retarget", "skills", "strategy"])
def test_a_layered_folder_has_a_small_top_and_each_subpackage_says_what_it_may_import(folder: str) -> None:
    top = sorted(p.name for p in (REPO / folder).glob("*.py"))
    assert len(top) <= 15, top
    subpackages = {p.parent.name for p in (REPO / folder).glob("*/__init__.py")}
    assert subpackages == SUBPACKAGES[folder]
    for name in subpackages:
        doc = ast.get_docstring(ast.parse((REPO / folder / name / "__init__.py").read_text()))
        assert doc and "May import" in doc, name
