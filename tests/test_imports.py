"""The package's layers: imports point one way, bottom to top, with no cycles and no private
names taken from another module (module-level and function-level imports alike).

Bottom to top: models, objects and dynamics -> systems (every LeafSystem, the MPC factory,
fault injection, the policy file the adapter loads) -> scenario and station -> closed_loop
(assembly) -> episode (log, monitor, run, metrics) -> rl -> evaluation -> cli. A module may
import its own layer and the ones below; every module of the package must have a layer.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "dart_drake"

# (layer name, module name prefixes), bottom first. A prefix ending in "." takes a
# subpackage; any other prefix names exactly one module.
LAYERS = (
    ("base", ("dart_drake", "dart_drake.names", "dart_drake.grid", "dart_drake.objects",
              "dart_drake.parser", "dart_drake.xarm7_description", "dart_drake.dynamics",
              "dart_drake.dynamics.")),
    ("systems", ("dart_drake.systems", "dart_drake.systems.")),
    ("scenario", ("dart_drake.scenario", "dart_drake.station", "dart_drake.controllers",
                  "dart_drake.files", "dart_drake.ray_cluster")),
    ("closed_loop", ("dart_drake.closed_loop",)),
    ("episode", ("dart_drake.episode", "dart_drake.metrics")),
    ("rl", ("dart_drake.rl", "dart_drake.rl.")),
    ("evaluation", ("dart_drake.evaluation", "dart_drake.evaluation.")),
    ("cli", ("dart_drake.cli",)),
)


def modules(package: Path) -> dict[str, Path]:
    """Module name -> file, for every .py file of `package` (a package is its __init__)."""
    root = package.parent
    found = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known) -> list[tuple[str, str | None, int]]:
    """(imported module, imported name or None, line) of every import in the file, at any
    depth; relative imports are resolved; only modules in `known` are kept."""
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = name.split(".")
                parent = parent if is_package else parent[:-1]
                parent = parent[:len(parent) - (node.level - 1)]
                base = ".".join(parent + ([base] if base else []))
            # `from M import x`: x is a submodule of M or a name defined in M.
            targets = [(f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base,
                        None if f"{base}.{alias.name}" in known else alias.name)
                       for alias in node.names]
        else:
            continue
        for module, imported in targets:
            while module and module not in known:
                module = module.rpartition(".")[0]
            if module and module != name:
                found.append((module, imported, node.lineno))
    return found


def layer_of(module: str, layers=LAYERS) -> int | None:
    for index, (_, prefixes) in enumerate(layers):
        for prefix in prefixes:
            if module == prefix or (prefix.endswith(".") and module.startswith(prefix)):
                return index
    return None


def cycles(graph: dict[str, set]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def problems(package: Path, layers=LAYERS) -> list[str]:
    """Every module without a layer, upward import, cycle and cross-module private name."""
    known = modules(package)
    graph, found = {}, []
    for name, path in known.items():
        if layer_of(name, layers) is None:
            found.append(f"{name} has no layer")
        graph.setdefault(name, set())
        for module, imported, line in imports(name, path, known):
            graph[name].add(module)
            low, high = layer_of(name, layers), layer_of(module, layers)
            if low is not None and high is not None and high > low:
                found.append(f"{name}:{line} imports {module}: layer {layers[high][0]} is "
                             f"above {layers[low][0]}")
            if imported and imported.startswith("_") and not imported.startswith("__"):
                found.append(f"{name}:{line} imports the private name {imported} of {module}")
    found += [f"import cycle: {' <-> '.join(c)}" for c in cycles(graph)]
    return found


def test_the_package_imports_only_downwards_without_cycles_or_private_names():
    assert problems(PACKAGE) == []


def test_the_check_finds_an_upward_import_a_cycle_a_private_name_and_a_stray_module(
        tmp_path):
    package = tmp_path / "dart_drake"
    for folder in ("systems", "rl"):
        (package / folder).mkdir(parents=True)
        (package / folder / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    # systems -> rl (upward, inside a function), rl <-> rl (a cycle), a private name.
    (package / "systems" / "a.py").write_text("def f():\n    from dart_drake.rl import b\n")
    (package / "rl" / "b.py").write_text("from dart_drake.rl.c import _helper\n")
    (package / "rl" / "c.py").write_text("from . import b\n")
    (package / "stray.py").write_text("import os\n")
    found = problems(package)
    assert "dart_drake.systems.a:2 imports dart_drake.rl.b: layer rl is above systems" in found
    assert "dart_drake.rl.b:1 imports the private name _helper of dart_drake.rl.c" in found
    assert "import cycle: dart_drake.rl.b <-> dart_drake.rl.c" in found
    assert "dart_drake.stray has no layer" in found
    assert len(found) == 4, found
