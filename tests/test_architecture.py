"""The package's shape: its import graph has no cycle, and lower wings never import higher ones.

Read from the code with ``ast`` (imports inside functions included), so a cycle cannot hide
behind a deferred import.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hrcsim"

# Wing -> the hrcsim wings it may import (besides itself). Top-level modules are wings of one file.
ALLOWED = {
    "errors": set(),
    "trust": {"errors"},
    "model": {"errors"},
    "config": {"errors"},
    "dynamics": {"model", "errors", "config"},
    "planning": {"model", "errors", "config"},
    "stats": {"errors"},
    "tables": {"errors", "stats"},
    "validate": {"model", "dynamics", "planning", "config", "errors"},
    "run": {"model", "dynamics", "planning", "config", "validate", "stats", "errors"},
    "paper": {"model", "run", "config", "validate", "stats", "tables", "errors", "trust"},
    "userstudy": {"model", "run", "config", "validate", "stats", "tables", "errors"},
    "pictures": {"model", "dynamics", "run", "config", "errors"},
    "app": {"model", "dynamics", "planning", "run", "paper", "userstudy", "pictures", "config", "validate",
            "stats", "tables", "errors", "trust"},
    "cli": {"app", "config", "errors", "paper", "trust"},
}
LOWER = ("model", "dynamics", "planning")
HIGHER = ("run", "paper", "userstudy", "app", "cli")


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The hrcsim module an import of ``name`` loads (the longest existing prefix)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in MODULES:
            return cand
    return None


def imports_of(mod: str) -> set[str]:
    """Every hrcsim module ``mod`` imports, at any depth of its code."""
    tree = ast.parse(MODULES[mod].read_text())
    pkg = mod if MODULES[mod].name == "__init__.py" else mod.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for n in names:
            if n == "hrcsim" or n.startswith("hrcsim."):
                r = _resolve(n)
                if r and r != mod and r != "hrcsim":
                    found.add(r)
    return found


def wing(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "hrcsim"


GRAPH = {m: imports_of(m) for m in MODULES}


def test_every_module_is_in_a_declared_wing():
    assert {wing(m) for m in MODULES} - {"hrcsim"} <= set(ALLOWED)


def test_import_graph_has_no_cycle():
    # A package imports its own submodules' parents implicitly; edges to one's own package are not cycles.
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in GRAPH.items()}
    try:
        list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import cycle: {' -> '.join(exc.args[1])}")


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_module_imports_only_allowed_wings(mod):
    w = wing(mod)
    if w == "hrcsim":
        return
    bad = sorted(d for d in GRAPH[mod] if wing(d) not in ALLOWED[w] | {w, "hrcsim"})
    assert not bad, f"{mod} ({w}) imports {bad}; {w} may import {sorted(ALLOWED[w])}"


def test_lower_wings_never_import_higher_ones():
    for m, deps in GRAPH.items():
        if wing(m) in LOWER:
            assert not {wing(d) for d in deps} & set(HIGHER), (m, sorted(deps))


def test_nothing_imports_the_cli():
    assert [m for m, deps in GRAPH.items() if "hrcsim.cli" in deps] == []


def test_the_checker_sees_imports_inside_functions(tmp_path):
    # The rule must not be fooled by a deferred import: one of the app's functions imports lazily.
    lazy = [m for m in MODULES if wing(m) == "cli"]
    assert lazy and "hrcsim.app.run" in GRAPH["hrcsim.cli"]


def _config_like(src: str) -> bool:
    """Whether the object of a getattr names a config section (cfg, *_cfg, obj.<section>, g: a world's)."""
    return "cfg" in src or src.startswith("obj.") or src == "g"


def test_no_config_value_is_read_with_a_default_of_its_own():
    """Every config key has one default, the schema's: ``getattr(cfg, "key", default)`` would be a second."""
    import ast

    found = []
    for path in sorted(PKG.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "getattr"
                    and len(node.args) == 3 and _config_like(ast.unparse(node.args[0]))):
                found.append(f"{path.relative_to(PKG.parent)}:{node.lineno}: {ast.unparse(node)}")
    assert not found, "config read with a default beside the schema's:\n" + "\n".join(found)
