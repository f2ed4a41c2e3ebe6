"""The package's layers: solver_lib imports run one way, with no cycle, and never reach bpy."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOLVER = ROOT / "solver_lib"

#: layer of each top-level module or subpackage of solver_lib; an import must go to a lower layer
#: or stay inside its own subpackage
LAYERS = {
    "__init__": 0, "options": 0,
    "core": 1,
    "varieties": 2,
    "projection": 3, "mesh": 3,
    "optimize": 4, "hexmesh": 4,
    "analysis": 5,
    "fieldio": 6,
    "pipeline": 8,
    "commands": 9, "__main__": 10,
}


def _module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules():
    return {_module_name(p): p for p in SOLVER.rglob("*.py")}


def _imports(name, path):
    """Absolute names of everything ``name`` imports (at any depth: lazy imports count)."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            found.append((target, node.lineno))
            found += [(f"{target}.{a.name}", node.lineno) for a in node.names]
    return found


def _internal_graph():
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        edges = set()
        for target, line in _imports(name, path):
            if target in modules and target != name and not name.startswith(target + "."):
                edges.add((target, line))
        graph[name] = edges
    return modules, graph


def _layer(module):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_layer():
    missing = sorted({_layer(m) for m in _modules()} - set(LAYERS))
    assert not missing, f"add these to LAYERS: {missing}"


def test_imports_only_go_down_the_layers():
    _, graph = _internal_graph()
    upward = []
    for name, edges in graph.items():
        for target, line in edges:
            a, b = _layer(name), _layer(target)
            if a != b and LAYERS[b] >= LAYERS[a]:
                upward.append(f"{name}:{line} imports {target} ({a} is layer {LAYERS[a]}, {b} is {LAYERS[b]})")
    assert not upward, "\n".join(sorted(upward))


def test_hexmesh_needs_only_core_and_mesh():
    """The hex mesher is an algorithm on a tet mesh and its frames: no command, file or field code
    (options is the schema its hex size is checked by, at layer 0)."""
    _, graph = _internal_graph()
    reached = {_layer(t) for name, edges in graph.items() if _layer(name) == "hexmesh" for t, _ in edges}
    assert reached <= {"hexmesh", "core", "mesh", "options"}, sorted(reached)


def test_no_import_cycle():
    _, graph = _internal_graph()
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for target, _ in sorted(graph[node]):
            if state.get(target) == "open":
                cycles.append(" -> ".join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node)
    assert not cycles, "\n".join(cycles)


def test_solver_lib_never_imports_bpy_and_imports_itself_relatively():
    bad = []
    for name, path in _modules().items():
        for target, line in _imports(name, path):
            top = target.split(".")[0]
            if top in ("bpy", "bmesh", "mathutils", "framefield_addon"):
                bad.append(f"{name}:{line} imports {target}")
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").startswith("solver_lib"):
                bad.append(f"{name}:{node.lineno} imports solver_lib absolutely (the add-on vendors it)")
            if isinstance(node, ast.Import) and any(a.name.startswith("solver_lib") for a in node.names):
                bad.append(f"{name}:{node.lineno} imports solver_lib absolutely (the add-on vendors it)")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", ["worker.job", "worker.worker"])
def test_add_on_worker_never_imports_bpy(module):
    path = ROOT / "framefield_addon" / (module.replace(".", "/") + ".py")
    tops = {t.split(".")[0] for t, _ in _imports("framefield_addon." + module, path)}
    assert not tops & {"bpy", "bmesh", "mathutils"}


def test_largest_module_is_small():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines())
             for p in list(SOLVER.rglob("*.py")) + list((ROOT / "framefield_addon").rglob("*.py"))
             if "framefield_addon/solver_lib" not in str(p)}
    big = {p: n for p, n in sizes.items() if n > 500}
    assert not big, big
