"""The import graph keeps the rooms apart: analysis reads stored runs and never imports execution;
the method and the baselines never import the benchmark. Read from the source, every import
(those inside functions too), followed through the modules they reach."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("rlbnk", "baselines", "suites")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """The project modules ``path`` imports (``from a.b import c`` counts as a.b and a.b.c)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return {m for m in out if m.split(".")[0] in PACKAGES}


GRAPH = {module_name(p): imports_of(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def reach(module: str) -> set[str]:
    """Every project module ``module`` imports, directly or through others."""
    seen, todo = set(), [module]
    while todo:
        for dep in GRAPH.get(todo.pop(), ()):
            if dep in GRAPH and dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def under(prefix: str) -> list[str]:
    return sorted(m for m in GRAPH if m == prefix or m.startswith(prefix + "."))


def test_the_graph_was_read():
    assert len(under("suites.analysis")) >= 8 and len(under("suites.execution")) >= 8
    assert "suites.store.runs" in reach("suites.analysis.report")  # imports are followed


@pytest.mark.parametrize("room,forbidden", [
    ("suites.analysis", ("suites.execution",)),
    ("suites.store", ("suites.execution", "suites.analysis")),
    ("suites.definition", ("suites.execution", "suites.analysis", "suites.store")),
    ("rlbnk", ("suites", "baselines")),
    ("baselines", ("suites",)),
])
def test_a_room_never_reaches_into_another(room, forbidden):
    bad = {m: sorted(d for d in reach(m) if d.startswith(forbidden)) for m in under(room)}
    assert not {m: d for m, d in bad.items() if d}, f"{room} imports {forbidden}"
