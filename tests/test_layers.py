"""Layers point one way: fleet_env below its command layer imports neither baselines nor training, and no
module imports itself back through others (lazy imports inside functions included)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fleet_env", "baselines", "training")
COMMAND_LAYER = {"fleet_env.cli", "fleet_env.benchmark", "fleet_env.reproduce", "fleet_env.rollout"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _imports(path: Path, modules: dict) -> set[str]:
    """Every project module ``path`` imports, at any depth of the file."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(path, modules) - {name} for name, path in modules.items()}


def test_the_env_imports_neither_policies_nor_training():
    graph = _graph()
    bad = {m: sorted(d for d in deps if d.split(".")[0] in ("baselines", "training"))
           for m, deps in graph.items() if m.startswith("fleet_env") and m not in COMMAND_LAYER}
    assert not {m: d for m, d in bad.items() if d}, bad
    assert not [m for m, deps in graph.items() if m.startswith("baselines") and any(d.startswith("training") for d in deps)]


def test_no_import_circles():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                raise AssertionError(f"import circle: {' -> '.join(stack[stack.index(d):] + [m, d]) if d in stack else m + ' -> ' + d}")
            if d not in state:
                visit(d, stack + [m])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
