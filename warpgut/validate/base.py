"""The validation case registry and its result contract."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from warpgut.errors import InputError


@dataclass(frozen=True)
class Param:
    """One parameter of a case: the flag is --name with '_' written '-'."""

    name: str
    default: float | int | str
    help: str
    unit: str = ""
    positive: bool = True
    choices: tuple = ()

    @property
    def kind(self):
        return type(self.default)


@dataclass
class Case:
    """A validation case: its parameters and the function that runs it."""

    name: str
    summary: str
    params: list[Param]
    runner: Callable[[dict], dict] = field(repr=False)

    def resolve(self, overrides: dict | None = None) -> dict:
        """Every parameter's value (defaults filled in, types and signs checked)."""
        overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
        known = {p.name for p in self.params}
        unknown = set(overrides) - known
        if unknown:
            raise InputError(f"case {self.name!r} has no parameter(s) {sorted(unknown)}; known: {sorted(known)}")
        out = {}
        for p in self.params:
            val = overrides.get(p.name, p.default)
            if p.choices:
                if val not in p.choices:
                    raise InputError(f"{self.name}: --{p.name.replace('_', '-')} must be one of {p.choices}, got {val!r}")
            else:
                val = p.kind(val)
                if p.positive and not (val > 0 and math.isfinite(val)):
                    raise InputError(
                        f"{self.name}: --{p.name.replace('_', '-')} must be positive{' [' + p.unit + ']' if p.unit else ''}, "
                        f"got {val!r}"
                    )
            out[p.name] = val
        return out


CASES: dict[str, Case] = {}


def register(name: str, summary: str, params: list[Param]):
    """Decorator that registers a case runner under ``name``."""

    def deco(fn):
        CASES[name] = Case(name, summary, params, fn)
        return fn

    return deco


def run_case(name: str, overrides: dict | None = None) -> dict:
    """Run a case with parameter overrides; returns the result dict (JSON contract)."""
    if name not in CASES:
        raise InputError(f"unknown validation case {name!r}; cases: {sorted(CASES)}")
    case = CASES[name]
    params = case.resolve(overrides)
    t0 = time.perf_counter()
    res = case.runner(params)
    res = {"case": name, "params": params, **res}
    res["wall_seconds"] = time.perf_counter() - t0
    return res


def neighbor_reuse_param() -> Param:
    """The switch between reused Verlet neighbour lists and a rebuild at every step (a cost-for-accuracy knob)."""
    return Param("neighbor_reuse", 1, "reuse the Verlet neighbour lists across steps (1) or rebuild them every "
                 "step (0)", choices=(0, 1))


def step_params() -> list[Param]:
    """The step's switches that trade cost for accuracy: neighbour-list reuse and the integrator."""
    from warpgut.solver import INTEGRATORS

    return [neighbor_reuse_param(),
            Param("integrator", "epec", "time integrator: epec (the paper's, two rate evaluations a step) or pec "
                  "(one)", positive=False, choices=INTEGRATORS)]


def kernel_param() -> Param:
    """The smoothing kernel switch (ModelBuilder kernel): the cubic spline or Wendland C2."""
    from warpgut.model import KERNELS

    return Param("kernel", "cubic", "smoothing kernel: " + " or ".join(KERNELS), positive=False, choices=KERNELS)


def sim_options(params: dict) -> dict:
    """Simulation keyword arguments from a case's numerical flags (cfl, neighbor_reuse, integrator)."""
    return {"cfl": params["cfl"], "neighbor_reuse": bool(params.get("neighbor_reuse", 1)),
            "integrator": params.get("integrator", "epec")}


def common_params(dx: float, device_default: str | None = None) -> list[Param]:
    """Numerical parameters shared by the fluid cases."""
    return [
        Param("dx", dx, "initial particle spacing", "m"),
        Param("smoothing_ratio", 1.3, "h / dx"),
        kernel_param(),
        Param("cfl", 1.0, "factor on the eq-4 time step"),
        *step_params(),
        Param("device", device_default or "", "Warp device (cpu, cuda:0; empty = best present)", positive=False),
    ]


def device_of(params: dict):
    import warp as wp

    dev = params.get("device") or None
    return wp.get_device(dev) if dev else wp.get_preferred_device()
