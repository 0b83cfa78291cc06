"""Material descriptions, validated on construction (SI units)."""

from __future__ import annotations

import math
import operator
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


SOLID_KINDS = ("elastic", "plastic", "brittle")
"""Solid rheologies: elastic (§2.1.2), elastic-plastic (§2.1.3) and elastic-brittle (§2.1.4)."""


@dataclass(frozen=True)
class SolidMaterial:
    """A soft solid for the SPH beads (paper §2.1.2-2.1.4, Table 1: rho 1005, K 21 kPa, nu 0.45).

    kind "plastic" uses yield_stress and hardening (eq 12-16); kind "brittle" uses threshold_strain,
    weibull_modulus, flaw_density and crack_speed (eq 17-19). Defaults that the paper does not give are
    marked design (REFERENCE §2): crack_speed 0.4 sqrt((K + 4G/3) / rho), weibull_modulus 6, and a flaw
    density that activates one flaw per (0.6 mm)^3 at the threshold strain, k = 1 / ((6e-4 m)^3 TS^m).
    """

    density: float = 1005.0
    """Reference density rho0 [kg/m^3]."""
    bulk_modulus: float = 21000.0
    """Bulk modulus K [Pa]; the sound speed is sqrt(K / rho0) (eq 7)."""
    poisson_ratio: float = 0.45
    """Poisson's ratio nu, -1 < nu < 0.5 [-]."""
    kind: str = "elastic"
    """"elastic", "plastic" or "brittle"."""
    yield_stress: float = 100.0
    """Initial von Mises yield stress YS [Pa] (plastic; Table 1 baseline 100 Pa)."""
    hardening: float = 0.0
    """Linear hardening modulus H [Pa] (plastic)."""
    threshold_strain: float = 0.025
    """Threshold strain TS for damage growth [-] (brittle; baseline 0.025)."""
    weibull_modulus: float = 6.0
    """Weibull modulus m [-] (brittle; design default)."""
    flaw_density: float | None = None
    """Flaw density k [1/m^3] (brittle); None: 1 / ((6e-4 m)^3 TS^m) (design)."""
    crack_speed: float | None = None
    """Crack growth speed C_g [m/s] (brittle); None: 0.4 sqrt((K + 4G/3) / rho0) (design)."""
    tensile_correction: float = 0.3
    """Coefficient of Gray et al.'s (2001) artificial stress [-]; 0 turns the correction off."""
    gradient_correction: bool = False
    """Kernel-gradient correction of Bonet & Lok (1999) within the body: the velocity gradient, the density rate
    and the stress force of a particle use grad W corrected by M_a^-T, M_a = sum_b V_b (x_b - x_a) (x) grad W_ab
    over its own body's neighbours, so that linear velocity fields give their exact gradient next to free
    surfaces too (where the plain sums lose the neighbours beyond the face). Off by default (the paper's
    equations); it halves the free-surface error of a bending plate (docs/validation.md, plate)."""
    av_alpha: float = 1.0
    """Linear coefficient of Monaghan's artificial viscosity Pi_ab in eq 5 [-]."""
    av_beta: float = 1.0
    """Quadratic coefficient of the artificial viscosity [-]."""
    name: str = "solid"

    def __post_init__(self):
        owner = f"solid material {self.name!r}"
        _positive("density", self.density, owner)
        _positive("bulk_modulus K", self.bulk_modulus, owner)
        nu = float(self.poisson_ratio)
        if not (math.isfinite(nu) and -1.0 < nu < 0.5):
            raise InputError(f"{owner}: poisson_ratio must lie in (-1, 0.5), got {self.poisson_ratio!r}")
        if self.kind not in SOLID_KINDS:
            raise InputError(f"{owner}: kind must be one of {SOLID_KINDS}, got {self.kind!r}")
        _positive("yield_stress", self.yield_stress, owner)
        if not (math.isfinite(float(self.hardening)) and float(self.hardening) >= 0.0):
            raise InputError(f"{owner}: hardening must be >= 0 Pa, got {self.hardening!r}")
        _positive("threshold_strain", self.threshold_strain, owner)
        _positive("weibull_modulus", self.weibull_modulus, owner)
        if self.flaw_density is not None:
            _positive("flaw_density", self.flaw_density, owner)
        if self.crack_speed is not None:
            _positive("crack_speed", self.crack_speed, owner)
        if not isinstance(self.gradient_correction, (bool, int)) or self.gradient_correction not in (0, 1):
            raise InputError(f"{owner}: gradient_correction must be true or false, got {self.gradient_correction!r}")
        for name in ("tensile_correction", "av_alpha", "av_beta"):
            val = float(getattr(self, name))
            if not (math.isfinite(val) and val >= 0.0):
                raise InputError(f"{owner}: {name} must be >= 0, got {val!r}")

    @property
    def shear_modulus(self) -> float:
        """G = 3K (1 - 2 nu) / (2 (1 + nu)) [Pa]."""
        return 3.0 * self.bulk_modulus * (1.0 - 2.0 * self.poisson_ratio) / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def youngs_modulus(self) -> float:
        """E = 3K (1 - 2 nu) [Pa]."""
        return 3.0 * self.bulk_modulus * (1.0 - 2.0 * self.poisson_ratio)

    @property
    def sound_speed(self) -> float:
        """Bulk sound speed sqrt(K / rho0) of eq 7 [m/s]."""
        return math.sqrt(self.bulk_modulus / self.density)

    @property
    def p_wave_speed(self) -> float:
        """Longitudinal wave speed sqrt((K + 4G/3) / rho0) [m/s] (used in the time step)."""
        return math.sqrt((self.bulk_modulus + 4.0 * self.shear_modulus / 3.0) / self.density)

    @property
    def effective_crack_speed(self) -> float:
        return self.crack_speed if self.crack_speed is not None else 0.4 * self.p_wave_speed

    @property
    def effective_flaw_density(self) -> float:
        if self.flaw_density is not None:
            return self.flaw_density
        return 1.0 / ((6.0e-4) ** 3 * self.threshold_strain**self.weibull_modulus)

    @property
    def alpha_cbrt(self) -> float:
        """alpha^(1/3) of eq 18, alpha = 8 pi C_g^3 k / ((m+1)(m+2)(m+3)) [1/s... per eps^(m/3)]."""
        m = self.weibull_modulus
        alpha = 8.0 * math.pi * self.effective_crack_speed**3 * self.effective_flaw_density / ((m + 1) * (m + 2) * (m + 3))
        return alpha ** (1.0 / 3.0)


@dataclass(frozen=True)
class ContactParams:
    """Linear spring-dashpot contact between bodies and with walls (paper §2.1.5; friction 0.25, e 0.6).

    Normal: a spring k_n with a dashpot set from the restitution e. Tangential: a spring k_t on the tangential
    displacement accumulated over the contact, with a dashpot, capped by Coulomb friction mu F_n (Cundall &
    Strack 1979): below the cap the contact sticks, at the cap it slides.
    """

    stiffness: float = 10.0
    """Normal stiffness k_n per particle pair [N/m], independent of the material moduli."""
    restitution: float = 0.6
    """Coefficient of restitution e in (0, 1] [-]."""
    friction: float = 0.25
    """Coulomb friction coefficient mu >= 0 [-]."""
    tangential_stiffness: float | None = None
    """Tangential stiffness k_t per particle pair [N/m]; None: 2/7 k_n (design). For a sphere the contact
    point's tangential motion couples translation and rolling: its effective mass is m / (1 + m R^2 / I) =
    2/7 m for a solid sphere (I = 2/5 m R^2), so k_t = 2/7 k_n gives the tangential oscillation the period of
    the normal one (the usual DEM choice, e.g. Silbert et al. 2001), and being below k_n it needs no shorter
    time step. Must be positive: the tangential dashpot scales as sqrt(k_t), so a zero spring would remove
    friction altogether."""
    tangential_damping_ratio: float | None = None
    """Damping ratio zeta_t >= 0 of the tangential dashpot c_t = 2 zeta_t sqrt(k_t m*) [-]; None: the normal
    damping_ratio (from e)."""
    history_slots: int = 16
    """Particle-contact history slots per solid particle (each particle has one more for the wall) [-]:
    the most other-body particles one particle may touch at once with its tangential spring kept; a contact
    beyond them still acts but its spring restarts each step, and is counted
    (SolverWCSPH.contact_history_overflow)."""

    def __post_init__(self):
        _positive("contact stiffness", self.stiffness, "contact")
        e = float(self.restitution)
        if not (math.isfinite(e) and 0.0 < e <= 1.0):
            raise InputError(f"contact: restitution must lie in (0, 1], got {self.restitution!r}")
        mu = float(self.friction)
        if not (math.isfinite(mu) and mu >= 0.0):
            raise InputError(f"contact: friction must be >= 0, got {self.friction!r}")
        if self.tangential_stiffness is not None:
            _positive("contact tangential_stiffness", self.tangential_stiffness, "contact")
        if self.tangential_damping_ratio is not None:
            zt = float(self.tangential_damping_ratio)
            if not (math.isfinite(zt) and zt >= 0.0):
                raise InputError(f"contact: tangential_damping_ratio must be >= 0, got {zt!r}")
        slots = self.history_slots
        try:
            ok = not isinstance(slots, bool) and operator.index(slots) >= 1
        except TypeError:
            ok = False
        if not ok:
            raise InputError(f"contact: history_slots must be an integer >= 1, got {slots!r}")

    @property
    def damping_ratio(self) -> float:
        """zeta = -ln e / sqrt(pi^2 + ln^2 e) (REFERENCE §5) [-]."""
        le = math.log(self.restitution)
        return -le / math.sqrt(math.pi**2 + le * le)

    @property
    def effective_tangential_stiffness(self) -> float:
        """k_t [N/m]: tangential_stiffness, or 2/7 k_n when not set."""
        if self.tangential_stiffness is not None:
            return float(self.tangential_stiffness)
        return 2.0 / 7.0 * self.stiffness

    @property
    def effective_tangential_damping_ratio(self) -> float:
        """zeta_t [-]: tangential_damping_ratio, or the normal damping_ratio when not set."""
        if self.tangential_damping_ratio is not None:
            return float(self.tangential_damping_ratio)
        return self.damping_ratio
