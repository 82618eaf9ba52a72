"""The layers of docs/DESIGN.md, checked on every module's imports (those inside functions too).

Layers, lowest first: ``models`` (data and the package map) < the library (``stack/<package>/``)
< ``systems/`` (Drake) < the commands (``stack/<command>.py``). A module may import only its own
layer or lower ones; the library imports neither ``systems`` nor pydrake; no two modules import
each other, directly or round a cycle; an import inside a function says why on its line or the
line above (a heavy or optional package that a light path must not pay for).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("models", "stack", "systems")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def all_modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((REPO / pkg).rglob("*.py")):
            if "__pycache__" not in p.parts:
                out[module_name(p)] = p
    return out


MODULES = all_modules()


def layer(name: str) -> str:
    """'models', 'library', 'systems' or 'command'."""
    parts = name.split(".")
    if parts[0] == "models":
        return "models"
    if parts[0] == "systems":
        return "systems"
    if parts[0] == "stack":
        if len(parts) == 1:
            return "library"  # the package's __init__
        top = REPO / "stack" / parts[1]
        return "library" if top.is_dir() else "command"
    raise ValueError(name)


RANK = {"models": 0, "library": 1, "systems": 2, "command": 3}


def _type_checking_block(node) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported module, line, inside a function) of every import, those under
    ``if TYPE_CHECKING:`` left out (annotations only, never run)."""
    tree = ast.parse(path.read_text())
    name = module_name(path)
    is_pkg = path.name == "__init__.py"
    out = []

    def visit(node, in_function: bool):
        for child in ast.iter_child_nodes(node):
            if _type_checking_block(child):  # its body never runs; an else branch does
                for other in child.orelse:
                    visit(ast.Module(body=[other], type_ignores=[]), in_function)
                continue
            if isinstance(child, ast.Import):
                out.extend((a.name, child.lineno, in_function) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - (child.level - 1)]
                    base = ".".join(pkg + ([base] if base else []))
                for a in child.names:  # "from pkg import module" imports the module
                    full = f"{base}.{a.name}"
                    out.append((full if full in MODULES else base, child.lineno, in_function))
            visit(child, in_function
                  or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(tree, False)
    return out


def project_edges() -> dict[str, set[str]]:
    edges = {}
    for name, path in MODULES.items():
        targets = set()
        for target, _, _ in imports(path):
            while target and target not in MODULES:  # "stack.x.y.Class" -> "stack.x.y"
                target = target.rpartition(".")[0]
            if target and target != name:
                targets.add(target)
        edges[name] = targets
    return edges


EDGES = project_edges()


def test_every_package_module_is_seen():
    assert "stack.detection.qd" in MODULES and "systems.task_planner" in MODULES
    assert layer("stack.run_clutter") == "command" and layer("stack.pick.cycle") == "library"
    assert "systems.station" in EDGES["systems.pick_loop"], "imports are read"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_stay_in_their_layer(name):
    mine = layer(name)
    for target in EDGES[name]:
        theirs = layer(target)
        assert RANK[theirs] <= RANK[mine] and not (mine == theirs == "command"), (
            f"{name} ({mine}) imports {target} ({theirs}): a module may import only its own layer "
            f"or lower ones (models < library < systems < commands), and no command another command")


@pytest.mark.parametrize("name", sorted(n for n in MODULES if layer(n) in ("library", "models")))
def test_the_library_imports_neither_drake_nor_systems(name):
    bad = [(t, line) for t, line, _ in imports(MODULES[name])
           if t.split(".")[0] in ("pydrake", "systems")]
    assert not bad, f"{name} imports {bad}: the library computes without a simulator (docs/DESIGN.md)"


def test_no_import_cycles():
    # Tarjan's strongly connected components over the module graph
    index, low, path, on, sccs = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        path.append(v)
        on.add(v)
        for w in sorted(EDGES[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = path.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            sccs.append(comp)

    import sys

    sys.setrecursionlimit(10_000)
    for v in sorted(EDGES):
        if v not in index:
            strong(v)
    cycles = [sorted(c) for c in sccs if len(c) > 1]
    assert not cycles, f"import cycles (function-level imports counted): {cycles}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_inside_functions_say_why(name):
    path = MODULES[name]
    lines = path.read_text().splitlines()

    def said(line: int) -> bool:
        # a comment on the import, or above the block of imports it belongs to
        if "#" in lines[line - 1]:
            return True
        k = line - 2
        while k >= 0 and lines[k].lstrip().startswith(("import ", "from ")):
            k -= 1
        return k >= 0 and lines[k].lstrip().startswith("#")

    silent = [(t, line) for t, line, inside in imports(path) if inside and not said(line)]
    assert not silent, (f"{name}: imports inside functions without a comment saying why "
                        f"(move them to the top of the module, or say why they are heavy or "
                        f"optional): {silent}")


def test_no_two_modules_or_classes_share_a_name():
    """One name, one thing: a module's file name and a top-level class name each appear once."""
    by_file: dict[str, list[str]] = {}
    by_class: dict[str, list[str]] = {}
    for name, path in MODULES.items():
        if path.name != "__init__.py":
            by_file.setdefault(path.stem, []).append(name)
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef):
                by_class.setdefault(node.name, []).append(name)
    same_file = {k: v for k, v in by_file.items() if len(v) > 1}
    same_class = {k: v for k, v in by_class.items() if len(v) > 1}
    assert not same_file, f"modules with the same name: {same_file}"
    assert not same_class, f"classes with the same name in different modules: {same_class}"
