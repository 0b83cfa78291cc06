"""The import graph, read from the code: the core (model, state, builder, solver, simulation, walls, materials and the
kernels) imports nothing from warpgut.stomach, and no module of it imports pxr, trimesh or h5py at module level."""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
CORE = ["warpgut/model.py", "warpgut/state.py", "warpgut/builder.py", "warpgut/solver.py", "warpgut/simulation.py",
        "warpgut/walls.py", "warpgut/materials.py", "warpgut/errors.py", *sorted(
            str(p.relative_to(ROOT)) for p in (ROOT / "kernels").glob("*.py"))]


def _imports(path: pathlib.Path):
    """(module name, at module level?) of every import in path."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((a.name, id(node) in top) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            yield node.module, id(node) in top


def test_core_imports_nothing_from_the_stomach_and_no_io_library_at_module_level():
    bad = []
    for rel in CORE:
        for mod, top in _imports(ROOT / rel):
            if mod.startswith("warpgut.stomach") or (top and mod.split(".")[0] in ("pxr", "trimesh", "h5py")):
                bad.append(f"{rel}: {mod}{' (module level)' if top else ''}")
    assert len(CORE) > 12 and not bad, bad


def test_no_function_in_the_package_is_80_lines_or_more():
    """Every function and method in warpgut/ (docstring included, as ast counts it) is under 80 lines."""
    long = []
    files = sorted((ROOT / "warpgut").rglob("*.py"))
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno + 1 >= 80:
                long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} "
                            f"({node.end_lineno - node.lineno + 1} lines)")
    assert len(files) > 20 and not long, long
