"""The antral wall of a model: the stomach's geometry sampled, rigged to its rings and moved by its motility."""

from __future__ import annotations

from warpgut.errors import InputError
from warpgut.stomach.geometry import AntrumGeometry
from warpgut.stomach.motility import AntralMotility, MotilityTable
from warpgut.walls import RingMotion, sample_mesh


def add_antrum_wall(builder, geometry: AntrumGeometry, motility=None, *, layers: int | None = None) -> int:
    """Add the antral wall of geometry to builder (a warpgut.ModelBuilder), moved by the antral motility (paper
    §2.2.2); returns its wall group id.

    The mesh is sampled at the builder's dx (walls.sample_mesh: fluid inside, closed, the first layer dx/2 behind
    the surface), each particle is rigged to the rings (geometry.rig_samples: the layers behind the surface move
    with their surface point), and the group moves as x = rest - c radial with the motility's ring contractions
    c(t) (walls.RingMotion), through ModelBuilder.add_wall_moving_mesh. motility: an AntralMotility of this
    geometry, a MotilityTable, or None for the default pattern; layers: as ModelBuilder.wall_layers. One antral
    wall per model.
    """
    if not isinstance(geometry, AntrumGeometry):
        raise InputError(f"add_antrum_wall needs an AntrumGeometry, got {type(geometry).__name__}")
    if motility is None or isinstance(motility, MotilityTable):
        motility = AntralMotility(geometry, motility)
    if not isinstance(motility, AntralMotility):
        raise InputError(f"motility must be an AntralMotility or a MotilityTable, got {type(motility).__name__}")
    if motility.geometry is not geometry:
        raise InputError("the motility was made for another geometry: pass AntralMotility(geometry, table)")
    builder.check_no_moving_wall()  # before the sampling
    samples = sample_mesh(geometry.mesh, builder.dx, fluid_side="inside", layers=builder.wall_layers(layers),
                          closed=True, depth0=0.5 * builder.dx, spacing=builder.wall_spacing,
                          sort_nodes=builder.sort_particles)
    return builder.add_wall_moving_mesh(samples, RingMotion(motility, geometry.rig_samples(samples)))
