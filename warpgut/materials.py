"""Material descriptions, validated on construction (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from warpgut.errors import InputError


def _positive(name: str, value: float, owner: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise InputError(f"{owner}: {name} must be a positive finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class FluidMaterial:
    """A Newtonian liquid for the WCSPH fluid (paper §2.1.1, Table 1: digesta rho 1000, mu 0.2)."""

    density: float = 1000.0
    """Reference density rho0 [kg/m^3]."""
    viscosity: float = 0.2
    """Dynamic viscosity mu [Pa s]."""
    name: str = "fluid"

    def __post_init__(self):
        _positive("density", self.density, f"fluid material {self.name!r}")
        mu = float(self.viscosity)
        if not math.isfinite(mu) or mu < 0.0:
            raise InputError(f"fluid material {self.name!r}: viscosity must be >= 0 Pa s, got {self.viscosity!r}")

    @property
    def kinematic_viscosity(self) -> float:
        """nu = mu / rho0 [m^2/s]."""
        return self.viscosity / self.density
