"""The package's import graph, read with ``ast``: no import cycles, and no layer imports a layer above it.

Every import counts (module level or inside a function) except those under ``if TYPE_CHECKING:``. Layers, from
the bottom (the README's Layout section lists them too):
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "shepherding"

# Each module's layer is that of its longest listed prefix; a module may import its own layer and those below.
LAYERS: list[tuple[str, ...]] = [
    ("limits", "_build_info", "_target"),  # _target: the code-generation target, chosen before Numba loads
    ("params",),
    ("engine",),  # the kernels' building blocks: model-agnostic
    ("models",),  # one folder per model: flock, its dogs, parameters, NumPy reference
    ("registry",),  # names -> models, flocks, strategies
    ("strategies", "profiles", "init"),  # the plug-in API; readings; initial states
    ("scenario",),
    ("kernels", "reference"),  # a scenario's compiled kernel and NumPy reference
    ("results",),
    ("simulate",),
    ("envs.registration",),  # the Gymnasium id, registered on import
    ("",),  # the package itself: ``from shepherding import Scenario, simulate``
    ("experiments",),
    ("analysis",),
    ("instances",),  # the difficulty finder: adaptive sweeps along an axis
    ("report", "viz.palette", "viz.frames", "viz.replay", "viz.video", "viz"),
    ("envs",),  # the stepping core and the RL environments
    ("suite",),  # suites of instances: the file, its build, evaluation and leaderboard report
    ("serve",),  # the live simulator on the stepping core
    ("reproduce",),
    ("options", "progress"),  # the CLI's shared scenario options and progress display
    ("viz.cli", "instances.cli", "suite.cli"),
    ("cli", "__main__"),
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(path: Path, modules: set[str]) -> set[str]:
    """The package modules ``path`` imports (``from a import b`` counts as ``a.b`` where that is a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = _type_checking_lines(tree)
    me = module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                root = f"{base}.{node.module}" if node.module else base
            else:
                root = node.module or ""
            names = [f"{root}.{a.name}" if f"{root}.{a.name}" in modules else root for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:  # "shepherding.engine.world.W_GX" -> the module
                name = name.rpartition(".")[0]
            if name.startswith("shepherding") and name != me:
                out.add(name)
    return out


def graph() -> dict[str, set[str]]:
    files = {module_name(p): p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}
    modules = set(files)
    return {m: imports_of(p, modules) - {"shepherding"} for m, p in files.items()}


def layer(module: str) -> int:
    rel = module.removeprefix("shepherding").lstrip(".")
    best, best_len = None, -1
    for k, names in enumerate(LAYERS):
        for name in names:
            if (rel == name or rel.startswith(name + ".")) and len(name) > best_len:
                best, best_len = k, len(name)
    if best is None:
        pytest.fail(f"{module} is in no layer of tests/test_layers.py: add it to LAYERS")
    return best


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(edges.get(m, ())):
            if state.get(n) == 1:
                return [*stack[stack.index(n) :], n]
            if n not in state and (found := visit(n)):
                return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_graph_is_read():
    g = graph()
    assert "shepherding.engine.world" in g["shepherding.engine.loop"]
    assert "shepherding.registry" in g["shepherding.scenario"]
    assert "shepherding.models.elfiqi.dogs" in g["shepherding.models.elfiqi"]  # `from pkg import module`


def test_no_import_cycles():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_a_cycle_is_found():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_layer_imports_a_layer_above_it():
    upward = [
        f"{m} (layer {layer(m)}) imports {n} (layer {layer(n)})"
        for m, deps in sorted(graph().items())
        for n in sorted(deps)
        if layer(n) > layer(m) and not n.startswith(m + ".")  # a package may import its own modules
    ]
    assert not upward, "\n".join(upward)


def test_engine_knows_no_model():
    for m, deps in graph().items():
        if m.startswith("shepherding.engine"):
            assert not [d for d in deps if not d.startswith(("shepherding.engine", "shepherding.limits"))], m
