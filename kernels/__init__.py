"""Warp kernels of warpgut, installed as ``warpgut.kernels`` (setuptools ``package-dir``).

The folder lives at the top of the repository as ``kernels/`` but is importable only under
its installed name, so that one copy of the kernels exists in a process and Warp's module
cache keys stay stable.
"""

if __name__ != "warpgut.kernels":
    raise ImportError(
        f"the kernels package was imported as {__name__!r}; import it as 'warpgut.kernels' "
        "(install the project with `pip install -e .` so that kernels/ maps to warpgut.kernels)"
    )
