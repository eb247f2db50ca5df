"""The import graph keeps the rooms apart: analysis reads stored runs and never imports execution;
the method and the baselines never import the benchmark. Read from the source, every import
(those inside functions too), followed through the modules they reach."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("rlbnk", "rlbnk_baselines", "suites")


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
    ("rlbnk", ("suites", "rlbnk_baselines")),
    ("rlbnk_baselines", ("suites",)),
])
def test_a_room_never_reaches_into_another(room, forbidden):
    bad = {m: sorted(d for d in reach(m) if d.startswith(forbidden)) for m in under(room)}
    assert not {m: d for m, d in bad.items() if d}, f"{room} imports {forbidden}"


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted: every circle
    of imports lies inside one."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                out.append(sorted(part))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _without_packages(graph):
    """Edges to a package's ``__init__`` only where it holds code: ``from suites.execution import rates``
    reads the package's face, which imports nothing of its own."""
    faces = {m for m in graph if not graph[m] and any(k.startswith(m + ".") for k in graph)}
    return {m: {d for d in deps if d not in faces} for m, deps in graph.items()}


def room_of(module: str) -> str:
    """A module's room: a top-level package's first two name parts (``suites.execution``), a file of
    ``suites`` itself (``suites.cli``) its own."""
    return ".".join(module.split(".")[:2])


def test_no_module_imports_itself_through_others():
    """No circle of imports, those inside functions too (a lazy import hides a circle, it does not
    remove it); so the floors of the import graph are a true order and no arrow runs back up."""
    assert cycles(_without_packages(GRAPH)) == []


def test_the_rooms_form_an_order():
    rooms: dict[str, set[str]] = {}
    for module, deps in _without_packages(GRAPH).items():
        rooms.setdefault(room_of(module), set()).update(room_of(d) for d in deps if room_of(d) != room_of(module))
    assert cycles(rooms) == []


def test_a_circle_is_found():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]] and cycles({"a": {"b"}, "b": set()}) == []


def _where_a_new_thing_goes() -> list[str]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split("## Where a new thing goes", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"`([^`\n]+)`", section)


def _named_but_missing(names: list[str]) -> list[str]:
    """The files, folders and dotted names of docs/architecture.md's "Where a new thing goes" that
    do not exist: a path (``<name>`` and ``*`` stand for any, so their folder must exist), a file
    name alone (somewhere in the packages), or ``module.attribute`` under suites or a top package."""
    missing = []
    for name in names:
        if "/" in name and " " not in name:
            path = ROOT / name if (ROOT / name.split("/")[0]).exists() else ROOT / "suites" / name
            if "<" in name or "*" in name:
                path = path.parent
            if not path.exists():
                missing.append(name)
        elif re.fullmatch(r"\w+\.(py|toml)", name):
            if not any(ROOT.glob(f"*/**/{name}")):
                missing.append(name)
        elif re.fullmatch(r"[a-z_]+(\.[A-Za-z_]+)+", name) and not name.endswith(".toml"):
            if not any(_resolves(prefix + name) for prefix in ("", "suites.")):
                missing.append(name)
    return missing


def _resolves(dotted: str) -> bool:
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_where_a_new_thing_goes_names_what_exists():
    names = _where_a_new_thing_goes()
    assert len(names) > 30 and "suites/learners/<name>.py" in names and "suites/envs/<env>.py" in names
    assert _named_but_missing(names) == []


def test_a_stale_name_in_where_a_new_thing_goes_is_found():
    assert _named_but_missing(["execution/timing.py", "registry.LEARNER_CONFIGS", "suites/gone/<name>.py",
                               "nowhere.py", "suites/learners/<name>.py", "learners.Block"]) == \
        ["execution/timing.py", "registry.LEARNER_CONFIGS", "suites/gone/<name>.py", "nowhere.py"]
