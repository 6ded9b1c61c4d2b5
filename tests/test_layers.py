"""The package's layers run one way (docs/architecture.md, "Layers").

Every module of taichirod/ is parsed with `ast` (nothing is imported) and its imports of the
package's own modules are collected, at module level and inside functions. The rules:

* no function-local import of an own module (only the optional heavy packages below are imported
  lazily, each in one place: `taichirod --help` stays fast and a missing extra is one clear error);
* no import of a module in a higher layer;
* no import cycle between modules.

A package's `__init__` counts as its own module (`taichirod.sweep`); importing `taichirod.a.b` is
an import of that module, not of the package `taichirod.a` (whose `__init__` Python runs first:
the package re-exports only what lies below it, so that is never a way up).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "taichirod"

# module (dotted, without "taichirod.") or package prefix -> layer; a lower layer never imports a higher one
LAYERS = {
    # 0 foundation
    "errors": 0, "layout": 0, "grid": 0, "runtime": 0, "messages": 0, "version": 0,
    # 1 configuration
    "units": 1, "electrostatics": 1, "tweezers": 1, "chain": 1, "scene": 1,
    # 2 model
    "initial": 2, "elastic": 2, "curvature": 2, "tridiagonal": 2, "banded": 2, "contact": 2, "thermal": 2, "writhe": 2,
    "diagnostics": 2, "shapes": 2, "regrid": 2,
    # the per-rod parameter rows the kernels read (from scenes and the step-size policy)
    "batch": 2,
    # 3 integrators (their step-size policy is arithmetic on scene values, layer 1: validation
    # asks it whether a hand-set run.dt is stable)
    "integrators": 3, "integrators.step_size": 1,
    # 4 simulation
    "simulation": 4,
    # 5 engine: the run loop, health checks, output, checkpoints, folder locks
    "runner": 5, "health": 5, "output": 5, "checkpoint": 5, "locks": 5,
    # 6 sweep
    "sweep": 6,
    # 7 analysis: reading output folders, statistics, the linearised rod's spectrum
    "results": 7, "stats": 7, "modes": 7,
    # 8 viz
    "plots": 8, "render": 8,
    # 9 cli, and the public names
    "cli": 9, "__main__": 9, "": 9,
}

# optional or heavy third-party packages imported inside functions, and where (one place each)
LAZY_IMPORTS = {
    "pyvista": {"render.draw"},
    "imageio": {"render.products"},
    "imageio_ffmpeg": {"render.products"},
    "matplotlib": {"plots"},
    "PIL": {"plots"},
    "pandas": {"sweep.table"},
    "distributed": {"sweep.dask_api"},
    "dask": set(),
}


# Imports against the map, each with its reason; (importing module, imported module)
UPWARD_ALLOWED: set = set()


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom | ast.Import) -> list[str]:
    """The own modules an import statement names (dotted, without "taichirod.")."""
    names = []
    if isinstance(node, ast.Import):
        for alias in node.names:
            if alias.name == "taichirod" or alias.name.startswith("taichirod."):
                names.append(alias.name[len("taichirod."):] if "." in alias.name else "")
        return names
    if node.level == 0:
        if node.module is None or not (node.module == "taichirod" or node.module.startswith("taichirod.")):
            return []
        base = node.module[len("taichirod."):] if "." in node.module else ""
    else:
        pkg = importer.split(".") if importer else []
        if not is_package:
            pkg = pkg[:-1]
        pkg = pkg[:len(pkg) - (node.level - 1)] if node.level > 1 else pkg
        base = ".".join(pkg + ([node.module] if node.module else []))
    for alias in node.names:                 # `from . import stats` imports the module stats
        sub = f"{base}.{alias.name}" if base else alias.name
        names.append(sub if sub in MODULES else base)
    return names


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(module: str, path: Path):
    """(own imports [(imported, lineno, local)], third-party lazy imports [(top package, lineno)])."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    own, lazy = [], []
    is_package = path.name == "__init__.py"

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                continue                      # annotations only: not a runtime import
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                targets = _resolve(module, is_package, child)
                own.extend((t, child.lineno, local) for t in targets)
                if not targets and local:
                    top = (child.names[0].name if isinstance(child, ast.Import) else (child.module or "")).split(".")[0]
                    lazy.append((top, child.lineno))
            visit(child, inner)

    visit(tree, False)
    return own, lazy


def _layer(module: str) -> int:
    parts = module.split(".") if module else [""]
    for i in range(len(parts), 0, -1):
        key = ".".join(parts[:i])
        if key in LAYERS:
            return LAYERS[key]
    raise AssertionError(f"taichirod.{module} has no layer in tests/test_layers.py's LAYERS (and docs/architecture.md)")


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def test_every_module_has_a_layer():
    for m in MODULES:
        _layer(m)


def test_no_function_local_imports_of_own_modules():
    local = sorted((m, t, line) for m, (own, _) in GRAPH.items() for t, line, is_local in own if is_local)
    unexpected = [f"taichirod/{MODULES[m].relative_to(ROOT)}:{line} imports taichirod.{t} inside a function"
                  for m, t, line in local]
    assert not unexpected, "\n".join(unexpected)


def test_lazy_third_party_imports_one_place_each():
    where: dict[str, set] = {}
    for m, (_, lazy) in GRAPH.items():
        for top, line in lazy:
            where.setdefault(top, set()).add(m)
    for top, modules in where.items():
        if top in LAZY_IMPORTS:
            assert modules <= LAZY_IMPORTS[top], f"{top} imported lazily in {sorted(modules)}, expected only " \
                                                  f"{sorted(LAZY_IMPORTS[top])}"


def test_no_import_goes_to_a_higher_layer():
    up = sorted({(m, t) for m, (own, _) in GRAPH.items() for t, _, _ in own if _layer(t) > _layer(m)})
    unexpected = [f"taichirod.{m} (layer {_layer(m)}) imports taichirod.{t} (layer {_layer(t)})"
                  for m, t in up if (m, t) not in UPWARD_ALLOWED]
    assert not unexpected, "\n".join(unexpected)
    stale = UPWARD_ALLOWED - set(up)
    assert not stale, f"remove from UPWARD_ALLOWED (gone): {sorted(stale)}"


def test_no_import_cycles():
    edges = {m: sorted({t for t, _, _ in own if t != m}) for m, (own, _) in GRAPH.items()}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def walk(m):
        state[m] = 1
        stack.append(m)
        for t in edges.get(m, ()):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                walk(t)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            walk(m)
    assert not cycles, "\n".join(" -> ".join(f"taichirod.{x}" if x else "taichirod" for x in c) for c in cycles)
