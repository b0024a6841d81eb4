"""The package's import graph: no cycle, layers imported downward only (issue 14).

Read from the source with ``ast`` (no module is imported): every ``import`` of a package module,
at module level or inside a function, is an edge; importing ``a.b.c`` from outside ``a.b`` also
runs ``a.b/__init__.py``, so it is an edge to ``a.b`` too (that is how ``frames.py`` importing
``policies.config_base`` closed a cycle through ``policies/__init__.py``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "lerobot_chopsticks"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE
POLICIES = ("noise_bc", "knn", "bc_knn_ensemble", "chopsticks_expert")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in ROOT.rglob("*.py")}


def _imports(name: str, path: Path, top_level_only: bool = False) -> set[str]:
    """The package modules ``name`` imports (the nearest existing module of each imported name)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else ast.walk(tree)
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                if path.name != "__init__.py":
                    base = base[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join([*base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            targets = [module, *(f"{module}.{alias.name}" for alias in node.names)]
        else:
            continue
        for target in targets:
            if target.split(".")[0] != PACKAGE:
                continue
            while target not in MODULES:
                target = target.rsplit(".", 1)[0]
            found.add(target)
    found.discard(name)
    return found


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        deps = set()
        for target in _imports(name, path) - {PACKAGE}:
            deps.add(target)
            parts = target.split(".")
            for i in range(2, len(parts)):
                parent = ".".join(parts[:i])
                if name != parent and not name.startswith(parent + "."):
                    deps.add(parent)  # its __init__ runs first
        edges[name] = deps
    return edges


def test_the_import_graph_has_no_cycle():
    edges = _edges()
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(module: str) -> None:
        state[module] = 1
        stack.append(module)
        for dep in sorted(edges[module]):
            if state.get(dep) == 1:
                cycles.append([*stack[stack.index(dep) :], dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[module] = 2

    for module in sorted(edges):
        if module not in state:
            visit(module)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(cycle) for cycle in cycles)


def test_frames_depends_on_the_layout_only():
    assert _imports(f"{PACKAGE}.frames", MODULES[f"{PACKAGE}.frames"]) == {f"{PACKAGE}.layout"}


def test_the_job_runner_knows_no_stage():
    """``reproduce/jobs.py`` runs any stage: it imports none of the package (the stages import it)."""
    assert _imports(f"{PACKAGE}.reproduce.jobs", MODULES[f"{PACKAGE}.reproduce.jobs"]) == set()


@pytest.mark.parametrize("policy", POLICIES)
def test_no_policy_imports_another_policy(policy):
    prefix = f"{PACKAGE}.policies.{policy}"
    others = tuple(f"{PACKAGE}.policies.{other}" for other in POLICIES if other != policy)
    for name, path in MODULES.items():
        if name == prefix or name.startswith(prefix + "."):
            bad = sorted(t for t in _imports(name, path) if t.startswith(others))
            assert not bad, f"{name} imports {bad}: shared code goes to policies/common/"


def test_the_common_core_imports_no_policy():
    for name, path in MODULES.items():
        if name.startswith(f"{PACKAGE}.policies.common"):
            bad = sorted(
                t
                for t in _imports(name, path)
                if t.startswith(tuple(f"{PACKAGE}.policies.{p}" for p in POLICIES))
            )
            assert not bad, f"{name} imports {bad}"


@pytest.mark.parametrize("layer", ["robots", "teleoperators", "devices"])
def test_devices_take_their_constants_from_below(layer):
    """The robot and the teleoperators import neither the simulation nor the dataset code at module
    level (the robot's sim backend imports the env when it connects)."""
    for name, path in MODULES.items():
        if name == f"{PACKAGE}.{layer}" or name.startswith(f"{PACKAGE}.{layer}."):
            bad = sorted(
                t
                for t in _imports(name, path, top_level_only=True)
                if t.startswith((f"{PACKAGE}.sim", f"{PACKAGE}.data"))
            )
            assert not bad, f"{name} imports {bad} at module level"
