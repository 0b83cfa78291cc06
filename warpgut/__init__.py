"""warpgut: SPH simulation of digesta flow and soft solid food breakdown in the stomach antrum, on NVIDIA Warp.

The core (model, state, builder, solver) imports only warp and numpy.
"""

__version__ = "0.1.0"

from warpgut.builder import ModelBuilder, cleary_xi
from warpgut.errors import InputError, InstabilityError
from warpgut.materials import ContactParams, FluidMaterial, SolidMaterial
from warpgut.model import KERNELS, Model
from warpgut.simulation import Simulation
from warpgut.solver import SolverConfig, SolverWCSPH
from warpgut.state import State
from warpgut.walls import (LinearMotion, OscillatingMotion, PeristalticMotion, RingMotion, SampledMeshMotion,
                           StaticMotion, WallSamples, sample_mesh, sample_plane)

__all__ = [
    "ContactParams",
    "SolidMaterial",
    "FluidMaterial",
    "InputError",
    "InstabilityError",
    "KERNELS",
    "LinearMotion",
    "RingMotion",
    "SampledMeshMotion",
    "Model",
    "ModelBuilder",
    "OscillatingMotion",
    "PeristalticMotion",
    "Simulation",
    "SolverConfig",
    "SolverWCSPH",
    "State",
    "StaticMotion",
    "WallSamples",
    "__version__",
    "cleary_xi",
    "sample_mesh",
    "sample_plane",
]
