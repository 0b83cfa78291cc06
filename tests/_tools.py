"""Load a script of tools/ (not a package) as a module, for the tests of the tools."""

import importlib.util
import pathlib


def load_tool(name: str):
    path = pathlib.Path(__file__).resolve().parents[1] / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"warpgut_tools_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
