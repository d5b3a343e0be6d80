"""The package's modules import each other without circles, deferred imports included."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def _modules() -> dict[str, Path]:
    out = {}
    for p in (SRC / "shapeservo").rglob("*.py"):
        parts = p.relative_to(SRC).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its code (functions too).

    ``from pkg import sub`` counts as importing ``pkg.sub`` only (not ``pkg``'s
    ``__init__``) when every imported name is a module.
    """
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                subs = [f"{node.module}.{a.name}" for a in node.names]
                subs = [s for s in subs if s in mods]
                targets = subs if len(subs) == len(node.names) else [node.module, *subs]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            graph[m].update(t for t in targets if t in mods and t != m)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_deferred_circle() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circles_deferred_imports_included() -> None:
    graph = import_graph()
    assert len(graph) > 50 and graph["shapeservo.loop.runner"]
    assert cycles(graph) == []


# ------------------------------------------------------------------------------------ layers

#: The four layers, lowest first: each top-level module or package of ``shapeservo`` is in
#: one. A module imports its own layer and the ones below it, never one above; see
#: docs/architecture.md.
LAYERS: dict[str, tuple[str, ...]] = {
    "base": (
        "shapeservo",
        "_moved",
        "_jit",
        "_kernels",
        "_validate",
        "convergence",
        "errors",
        "frames",
        "io",
        "polyline",
        "robust",
        "roi",
        "ros2bag",
    ),
    "domain": (
        "robot",
        "features",
        "estimation",
        "control",
        "saturation",
        "joint_limits",
        "lyapunov",
        "plants",
        "perception",
        "sim",
        "cameras",
    ),
    "loop": ("loop", "record"),
    "application": (
        "experiments",
        "bench",
        "episode",
        "perf",
        "report",
        "cli",
        "worlds",
        "testing",
        "ur",
    ),
}

#: Rooms of one layer that must not import each other (either way).
SIBLINGS_APART = (("perception", "sim"),)


def room_of(module: str) -> str:
    """``shapeservo.perception.centreline`` -> ``perception``; the package itself -> itself."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def layer_of(module: str) -> int:
    room = room_of(module)
    for rank, rooms in enumerate(LAYERS.values()):
        if room in rooms:
            return rank
    raise KeyError(f"{module}: room {room!r} is in no layer of LAYERS (add it there)")


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """Each import that runs up a layer or across :data:`SIBLINGS_APART`, as ``a -> b``."""
    names = list(LAYERS)
    out = []
    for m in sorted(graph):
        for d in sorted(graph[m]):
            if layer_of(d) > layer_of(m):
                out.append(f"{m} ({names[layer_of(m)]}) -> {d} ({names[layer_of(d)]})")
            elif any({room_of(m), room_of(d)} == set(pair) for pair in SIBLINGS_APART):
                out.append(f"{m} -> {d} (siblings kept apart)")
    return out


def test_every_module_has_a_layer() -> None:
    unplaced = sorted({room_of(m) for m in _modules()} - {r for rs in LAYERS.values() for r in rs})
    assert unplaced == []


def test_the_layer_check_sees_an_upward_a_sideways_and_a_deferred_import() -> None:
    graph = {
        "shapeservo.sim.targets": {"shapeservo.worlds"},
        "shapeservo.perception.x": {"shapeservo.sim.world"},
        "shapeservo.loop.runner": {"shapeservo.control.smc", "shapeservo.errors"},
        "shapeservo.bench.driver": {"shapeservo.loop"},
    }
    assert layer_violations(graph) == [
        "shapeservo.perception.x -> shapeservo.sim.world (siblings kept apart)",
        "shapeservo.sim.targets (domain) -> shapeservo.worlds (application)",
    ]
    # import_graph reads imports inside functions too (the "deferred" ones)
    assert "shapeservo.experiments.config" in import_graph()["shapeservo.episode.assemble"]


def test_imports_run_only_downward_deferred_imports_included() -> None:
    assert layer_violations(import_graph()) == []


def test_moved_modules_answer_at_their_old_path_and_nothing_inside_uses_it() -> None:
    import importlib

    from shapeservo._moved import MOVED

    mods = _modules()
    for old, new in MOVED.items():
        assert new in mods and old not in mods, (old, new)
        assert importlib.import_module(old) is importlib.import_module(new)
    users = {m: sorted(set(MOVED) & deps) for m, deps in import_graph().items()}
    assert {m: u for m, u in users.items() if u} == {}


def test_the_structure_page_names_every_room_of_every_layer() -> None:
    page = (SRC.parent / "docs" / "architecture.md").read_text(encoding="utf-8")
    rooms = [r for rs in LAYERS.values() for r in rs if r != "shapeservo"]
    assert [r for r in rooms if f"`{r}" not in page and f" {r}/" not in page] == []
