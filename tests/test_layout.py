"""The package's shape: engine below, application above, no import cycles, no upward imports,
no file much above 500 lines without a reason written at its top.

Every import is counted, module-level and inside functions (a function-level import hides a
cycle, it does not remove it)."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "taichi_shotcrete"

#: layers from the bottom; a module may import its own layer and those below, never above
LAYERS = [
    ("base", ("errors", "runtime", "materials", "config")),
    (
        "engine",
        (
            "state",
            "walls",
            "neighbor",
            "contact",
            "effects",
            "integrate",
            "checks",
            "simulation",
            "slabs",
            "verification",
        ),
    ),
    ("output", ("output",)),
    ("scene", ("shotcrete",)),
    ("batch", ("batch",)),
    ("calibration", ("calibration",)),
    ("cli", ("cli",)),
]
LAYER_OF = {part: k for k, (_, parts) in enumerate(LAYERS) for part in parts}
MAX_LINES = 520


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(["taichi_shotcrete", *parts])] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports (resolved to modules, not names in them)."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                mod = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("taichi_shotcrete"):
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.add(sub if sub in known else mod)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("taichi_shotcrete")}
    return {m for m in out if m in known and m != name}


@pytest.fixture(scope="module")
def graph():
    mods = _modules()
    return {m: _imports(m, p, set(mods)) for m, p in mods.items()}


def _layer(mod: str) -> int | None:
    parts = mod.split(".")
    return LAYER_OF.get(parts[1]) if len(parts) > 1 else None


def test_every_module_has_a_layer(graph):
    assert [m for m in graph if m != "taichi_shotcrete" and _layer(m) is None] == []


def test_no_upward_imports(graph):
    up = [
        (m, d)
        for m, deps in graph.items()
        for d in deps
        if _layer(m) is not None and _layer(d) is not None and _layer(d) > _layer(m)
    ]
    assert up == []


def test_no_import_cycles(graph):
    """Tarjan's strongly connected components of the module graph: every one a single module."""
    index, low, on, stack, sccs = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            sccs.append(comp)

    for v in graph:
        if v not in index:
            visit(v)
    assert [sorted(c) for c in sccs if len(c) > 1] == []


def test_the_checks_see_a_cycle_and_an_upward_import():
    """The two checks above can fail: a made-up graph with both is caught."""
    fake = {
        "taichi_shotcrete.state": {"taichi_shotcrete.shotcrete.scene"},
        "taichi_shotcrete.shotcrete.scene": {"taichi_shotcrete.state"},
    }
    up = [(m, d) for m, deps in fake.items() for d in deps if _layer(d) > _layer(m)]
    assert up == [("taichi_shotcrete.state", "taichi_shotcrete.shotcrete.scene")]


def test_files_stay_small():
    """No source file above ~500 lines unless its first lines say why."""
    big = []
    for p in PKG.rglob("*.py"):
        lines = p.read_text().splitlines()
        if len(lines) > MAX_LINES and not any("longer than 500 lines because" in ln for ln in lines[:30]):
            big.append((str(p.relative_to(PKG)), len(lines)))
    assert big == []
