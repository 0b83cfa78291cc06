"""Built-in scenes. Until the USD stomach scenes land (issue 4), the default is a wave tank: liquid in a
periodic-width tank driven by an oscillating paddle at the paper's TAC jet speed."""

from __future__ import annotations

import math
import os
import time


def wave_tank(dx: float, device=None, *, depth=0.01, length=0.03, speed=0.07, frequency=2.0, viscosity=0.2):
    """Model of the wave tank: paddle at x = 0 oscillating with peak speed ``speed`` [m/s]."""
    import warpgut as wg

    n = 9
    width = n * dx
    builder = wg.ModelBuilder(dx, gravity=(0, 0, -9.81), reference_speed=max(speed, math.sqrt(2 * 9.81 * depth)))
    mat = builder.add_fluid_material(wg.FluidMaterial(1000.0, viscosity, name="digesta"))
    amp = speed / (2 * math.pi * frequency)
    builder.add_fluid_block((amp + 0.5 * dx, 0, 0.5 * dx), (length - 0.5 * dx, width, 0.5 * dx + depth), mat,
                            hydrostatic=True)
    nx, nz = int(round(length / dx)) + 8, int(round(3 * depth / dx))
    builder.add_wall(wg.sample_plane((-4 * dx, 0, 0), (1, 0, 0), (0, 1, 0), nx, n, dx, (0, 0, 1)))
    builder.add_wall(wg.sample_plane((length, 0, -dx), (0, 0, 1), (0, 1, 0), nz, n, dx, (-1, 0, 0)))
    paddle = wg.OscillatingMotion((amp, 0.0, 0.0), frequency, phase=-math.pi / 2)
    builder.add_wall(wg.sample_plane((amp, 0, -dx), (0, 0, 1), (0, 1, 0), nz, n, dx, (1, 0, 0)), paddle)
    builder.set_periodic((0, 0, 0), (0, width, 0), axes=(1,))
    return builder.finalize(device)


def run_default(out: str = "out", device=None, dx: float | None = None, end_time: float | None = None) -> int:
    """Run the default scene on the best device present (a short coarse preset on CPU); write HDF5 to ``out``."""
    import warp as wp

    import warpgut as wg
    from warpgut.output import HDF5Recorder

    dev = wp.get_device(device) if device else wp.get_preferred_device()
    cpu = dev.is_cpu
    dx = dx or (1.0e-3 if cpu else 0.25e-3)
    end_time = end_time or (0.1 if cpu else 1.0)
    model = wave_tank(dx, dev)
    sim = wg.Simulation(model)
    path = os.path.join(out, "wave_tank.h5")
    rec = HDF5Recorder(path, {"scene": "wave_tank", "version": wg.__version__, "dx": dx, "device": str(dev)})
    print(f"warpgut {wg.__version__}: wave tank, {model.particle_count} fluid + {model.wall_count} wall particles, "
          f"dx = {dx * 1e3:.2f} mm, device {dev}, to t = {end_time} s")

    def output(s):
        rep = s.health()
        rec.write(s.time, {"max_speed": rep["max_speed"], "density_error": rep["density_error"], "dt": s.dt},
                  s.state)

    t0 = time.perf_counter()
    try:
        output(sim)
        sim.run(end_time=end_time, callback=output, callback_interval=end_time / 10, progress=True)
    finally:
        rec.close()
    wall = time.perf_counter() - t0
    rep = sim.health()
    print(f"done: {sim.steps} steps in {wall:.1f} s ({sim.steps * model.particle_count / wall:.3g} particle-steps/s), "
          f"peak speed {rep['max_speed'] * 1e3:.1f} mm/s, density error {rep['density_error'] * 100:.2f} %; "
          f"output {path}")
    return 0
