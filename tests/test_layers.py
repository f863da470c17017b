"""The package's import layers: no import cycles, and no import from a higher layer.

The layers, lowest first::

    config < maps < world < controllers < sensors < simulation
      < faces (crowd_env, gym_env, vec_env) / planning / policies / oracle
      < evaluation < curriculum < training < study < bench < commands < cli

A module may import from its own layer or lower ones, at any depth (an import inside a function
counts too: it only defers the arrow). Single top-level utility modules (config, rng, stats,
plain_json, threads, executors) sit in the lowest layer; reward and render (drawing the world) beside
the simulation; the oracle with planning and the policies; bench just under the commands.
"""

from __future__ import annotations

import ast
from pathlib import Path

import marl_evo

PACKAGE = Path(marl_evo.__file__).parent

LAYERS = (
    "config",
    "maps",
    "world",
    "controllers",
    "sensors",
    "simulation",
    "faces",
    "evaluation",
    "curriculum",
    "training",
    "study",
    "bench",
    "commands",
    "cli",
)

# the layer of each top-level module or subpackage of marl_evo
PLACES = {
    "config": "config",
    "rng": "config",
    "stats": "config",
    "plain_json": "config",
    "shared_files": "config",
    "threads": "config",
    "fields": "config",
    "registry": "config",
    "executors": "config",
    "data": "config",
    "maps": "maps",
    "world": "world",
    "controllers": "controllers",
    "sensors": "sensors",
    "simulation": "simulation",
    "reward": "simulation",
    # drawing reads only the world state and the maps; the environments' render() uses it
    "render": "simulation",
    "crowd_env": "faces",
    "gym_env": "faces",
    "vec_env": "faces",
    "planning": "faces",
    "policies": "faces",
    "oracle": "faces",
    "evaluation": "evaluation",
    "curriculum": "curriculum",
    "training": "training",
    "study": "study",
    "bench": "bench",
    "commands": "commands",
    "cli": "cli",
    # the package itself re-exports the environments: a face
    "": "faces",
}

# Arrows up that remain, as (importer, imported) with the reason each is tolerated for now; the test
# fails on any other, and on an entry here that no longer exists.
KNOWN_UPWARD: dict[tuple[str, str], str] = {}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = ("marl_evo", *path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module of marl_evo that importing ``name`` loads last (``name`` or its longest existing prefix)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(module: str, path: Path) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for each import of a marl_evo module in ``module``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_package = path.name == "__init__.py"
    package = module if is_package else module.rpartition(".")[0]
    top_level = set()
    for node in tree.body:
        # module level includes imports under a top-level `if`/`try` (not under TYPE_CHECKING)
        stack = [node]
        while stack:
            n = stack.pop()
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
                continue
            if isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
                stack.extend(n.orelse)
                continue
            top_level.add(id(n))
            stack.extend(ast.iter_child_nodes(n))
    out = []
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            # `from pkg import submodule` imports the submodule
            targets = [prefix]
            targets += [name for alias in node.names if (name := f"{prefix}.{alias.name}") in MODULES]
        for target in targets:
            resolved = _resolve(target) if target.startswith("marl_evo") else None
            if resolved is not None and resolved != module:
                out.append((resolved, node.lineno, id(node) in top_level))
    return out


IMPORTS = {module: _imports(module, path) for module, path in MODULES.items()}


def layer_of(module: str) -> int:
    parts = module.split(".")
    head = parts[1] if len(parts) > 1 else ""
    assert head in PLACES, f"{module} has no layer: add it to PLACES"
    return LAYERS.index(PLACES[head])


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_upward_imports():
    found = set()
    bad = []
    for module, imports in IMPORTS.items():
        for target, line, _ in imports:
            if layer_of(target) > layer_of(module):
                found.add((module, target))
                if (module, target) not in KNOWN_UPWARD:
                    bad.append(
                        f"{MODULES[module].relative_to(PACKAGE.parent)}:{line}: {module} "
                        f"({LAYERS[layer_of(module)]}) imports {target} ({LAYERS[layer_of(target)]})"
                    )
    assert not bad, "imports from a higher layer:\n" + "\n".join(sorted(bad))
    stale = sorted(set(KNOWN_UPWARD) - found)
    assert not stale, f"known upward imports that no longer exist (drop them from KNOWN_UPWARD): {stale}"


def test_no_module_level_import_cycles():
    # a module's module-level imports (not the packages above a submodule, which Python runs first)
    graph: dict[str, set[str]] = {module: set() for module in MODULES}
    for module, imports in IMPORTS.items():
        for target, _, top in imports:
            if top:
                graph[module].add(target)
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, "module-level import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_no_private_name_is_imported_from_another_module():
    """A name with a leading underscore stays in its module: what others need is public."""
    found = []
    for module, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("marl_evo"):
                found += [f"{module}: from {node.module} import {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
    assert not found, "private names imported across modules:\n" + "\n".join(found)
