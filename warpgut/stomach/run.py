"""`warpgut run`: a meal scene in the moving antrum, with time-sampled USD for playback and HDF5 for numbers
(metrics over time, particle snapshots, a checkpoint that --resume continues from)."""

from __future__ import annotations

import json
import math
import os
import time as _time

import numpy as np

from warpgut.errors import InputError, InstabilityError

CPU_PRESET = {"dx": 2.5e-3, "end_time": 0.05, "output_interval": 0.01}
"""The default scene on a CPU: coarse (beads 5 particles across) and short, to show the pipeline in ~2 minutes."""

LEAK_TOLERANCE = 0.5
"""A fluid particle farther than this many dx outside the moving wall surface has gone through it."""


def _flow_metrics(model, info, x, v, dx, prev):
    """Peak speed, sphincter speeds (mean and largest axial velocity in the throat, + toward the duodenum) and
    volume flux, terminal-antrum jet speeds, duodenal volume and transpyloric flux [SI]."""
    nf = model.fluid_count
    xf, vf = x[:nf], v[:nf]
    speed = np.linalg.norm(vf, axis=1)
    rel = xf - info.pylorus_point
    along = rel @ info.pylorus_tangent
    radial = np.linalg.norm(rel - along[:, None] * info.pylorus_tangent, axis=1)
    vt = vf @ info.pylorus_tangent
    vol = dx**3  # fluid particle volume at rho0
    duo = float(np.count_nonzero(along > 0.0)) * vol
    throat = (np.abs(along) < 1.5 * dx) & (radial < info.geometry.rings[-1].rest_radius)
    terminal = (along < 0.0) & (along > -0.030) & (radial < 0.02)
    out = {
        "flow/peak_speed": float(speed.max()) if nf else 0.0,
        "flow/duodenal_volume": duo,
        "flow/sphincter_speed": float(vt[throat].mean()) if np.any(throat) else 0.0,
        # volume rate through the pylorus section: the throat slab's volume flux over its length 3 dx
        "flow/sphincter_flux": float(vt[throat].sum()) * vol / (3.0 * dx),
        "flow/sphincter_peak_speed": float(vt[throat][np.argmax(np.abs(vt[throat]))]) if np.any(throat) else 0.0,
        "flow/peak_retrograde_speed": float(max(0.0, -vt[terminal].min())) if np.any(terminal) else 0.0,
        "flow/peak_forward_speed": float(max(0.0, vt[terminal].max())) if np.any(terminal) else 0.0,
        # the table's opening, held at min_gap or wider as the run's wall is (AntralMotility.min_gap)
        "flow/sphincter_diameter": (max(float(info.motility.sphincter_diameter(prev["t"])), info.min_gap)
                                    if hasattr(info.motility, "sphincter_diameter") else math.nan),
    }
    out["flow/transpyloric_flux"] = (duo - prev["duo"]) / (prev["t"] - prev["t_prev"]) if prev["t"] > prev["t_prev"] else 0.0
    return out


class _LeakMeter:
    """Fluid particles outside the moving wall (wp.Mesh of the wall at the output time, signed distance)."""

    def __init__(self, model, info):
        import warp as wp

        from warpgut.walls import warp_mesh

        self.wp = wp
        self.info = info
        self.dev = model.device
        self.nf = model.fluid_count
        self.mesh, _ = warp_mesh(info.geometry.mesh.vertices, info.geometry.mesh.faces, self.dev)
        self.d = wp.zeros(self.nf, dtype=float, device=self.dev)

    def __call__(self, t, particle_x, dx):
        from warpgut.kernels import geometry as gk

        wp = self.wp
        self.mesh.points.assign(np.asarray(self.info.motility.node_positions(t), np.float32))
        self.mesh.refit()
        if self.nf == 0:
            return 0, 0.0
        wp.launch(gk.mesh_signed_distance, dim=self.nf, inputs=[self.mesh.id, particle_x[: self.nf], 0.05],
                  outputs=[self.d], device=self.dev)
        d = self.d.numpy()
        return int(np.count_nonzero(d > LEAK_TOLERANCE * dx)), float(d.max())


def _state_arrays(state) -> dict:
    return {k: v for k, v in state.numpy().items() if k != "time"}


def _or_nan(value) -> float:
    """A metric that analysis.bead_metrics may leave None (nothing to measure) as NaN."""
    return math.nan if value is None else float(value)


def _check_neck_change(info, t0: float, old: float, new: float, dx: float, h5_path: str) -> None:
    """InputError unless a resume at t0 [s] from neck_gap old to new [m] leaves every ring where it is (no ring
    then narrower than either gap): a wall that jumps at the resume would push or open the liquid at once."""
    mot = info.motility
    if not hasattr(mot, "with_min_gap"):
        raise InputError(f"{h5_path}: neck_gap applies to a wall moved by the motility table; this scene's is not")
    r_old = mot.with_min_gap(info.min_gap, old).ring_radii(t0)
    r_new = mot.with_min_gap(info.min_gap, new).ring_radii(t0)
    k = int(np.argmax(np.abs(r_new - r_old)))
    if abs(r_new[k] - r_old[k]) > 1e-3 * dx:
        raise InputError(
            f"{h5_path}: a neck_gap of {new * 1e3:.3g} mm instead of the run's {old * 1e3:.3g} mm would move the wall "
            f"at the resume (t = {t0:.4g} s): the ring {mot.ring_distance[k] * 1e3:.1f} mm before the pylorus is "
            f"{2 * r_old[k] * 1e3:.3g} mm across and would be {2 * r_new[k] * 1e3:.3g}; resume with the run's "
            f"neck_gap, or change it from a checkpoint where every ring is wider than both")


def run_meal(scene=None, *, out: str = "out", device=None, dx: float | None = None, end_time: float | None = None,
             output_interval: float | None = None, resume: bool = False, fluid_stride: int = 4,
             snapshot_every: int = 1, surface: bool = True, settle: bool = True, progress: bool = True,
             min_gap: float | None = None, neck_gap: float | None = None, kernel: str | None = None,
             density_tolerance: float = 0.1, solid_density_tolerance: float | None = None, log=print) -> dict:
    """Run a meal scene (a path to a USD stage, a MealScene, or None: the elastic-plastic baseline ep_ys100 on the
    best device, with CPU_PRESET on a CPU) and write <out>/<name>.usd and <out>/<name>.h5; returns a summary.

    Every output interval: the HDF5 metrics row (per bead: centroid, elongation, fragments, volume, surface area,
    average damage, peak plastic strain; flow: peak speed, sphincter and jet speeds, duodenal volume,
    transpyloric flux, fluid mass, leaks through the wall), a particle snapshot every ``snapshot_every`` outputs,
    a USD frame (wall, beads with damage / plastic strain / fragment primvars, centroid paths, every
    ``fluid_stride``-th fluid particle; 0 = no fluid), and the checkpoint. resume=True continues from the
    checkpoint in <out>/<name>.h5 (same scene and dx), truncating what was written after it; the neighbour lists
    are rebuilt at every checkpoint so that a resumed run repeats an uninterrupted one. progress: a tqdm bar;
    without it, a ``log`` line each output (simulated time, step, steps/s). settle: damp the start
    before t = 0 (meal.settle_meal; False starts from the lattice as built). min_gap: the narrowest the wall
    closes [m] (default meal.MIN_GAP spacings; build_meal); neck_gap: the same for every ring but the sphincter's
    (the TAC's neck; default min_gap), the one setting of the wall a resume may change, where no ring is then
    narrower than the old or the new neck_gap (the wall does not move at the resume). kernel: the smoothing
    kernel (ModelBuilder; default meal.KERNEL). density_tolerance: the largest |rho / rho0 - 1| of a liquid
    particle before the run stops as unstable (Simulation.density_tolerance); solid_density_tolerance: the same for
    a bead particle (default meal.SOLID_DENSITY_TOLERANCE).
    """
    import warp as wp

    import warpgut as wg
    from warpgut import analysis
    from warpgut.output import RunHDF5, RunUSD, open_h5, read_checkpoint
    from warpgut.stomach.author import paper_scene
    from warpgut.stomach.meal import KERNEL, SOLID_DENSITY_TOLERANCE, build_meal, open_to_min_gap, settle_meal
    from warpgut.stomach.scene import MealScene, read_scene, with_overrides

    dev = wp.get_device(device) if device else wp.get_preferred_device()
    kernel = KERNEL if kernel is None else kernel
    scene_text = None
    if scene is not None and not isinstance(scene, MealScene) and os.fspath(scene).endswith(".usda"):
        with open(os.fspath(scene)) as f:
            scene_text = f.read()  # the scene as authored, kept in the HDF5 attributes
    if scene is None:
        scene = paper_scene("ep_ys100")
        if dev.is_cpu:
            scene = with_overrides(scene, **CPU_PRESET)
    elif not isinstance(scene, MealScene):
        scene = read_scene(scene)
    h5_path, usd_path = os.path.join(out, f"{scene.name}.h5"), os.path.join(out, f"{scene.name}.usd")
    ckpt = None
    if resume:
        ckpt = read_checkpoint(h5_path)
        # the output frames go on where they stopped (frame * interval): a resumed run keeps its run's interval
        with open_h5(h5_path, "r") as f:
            run_interval = float(f.attrs.get("output_interval", 0.0)) or None
            neck_history = json.loads(f.attrs.get("neck_gap_from", "[]"))
        if output_interval is None:
            output_interval = run_interval
        elif run_interval is not None and abs(float(output_interval) - run_interval) > 1e-9 * run_interval:
            raise InputError(f"{h5_path}: this run writes an output every {run_interval:g} s; resume it with that "
                             f"interval (leave --output-interval out) or start a new run in another folder")
    scene = with_overrides(scene, dx=dx, end_time=end_time, output_interval=output_interval)
    dx, interval = float(scene.dx), float(scene.output_interval)
    if int(snapshot_every) < 1 or int(fluid_stride) < 0:
        raise InputError("snapshot_every must be >= 1 and fluid_stride >= 0")
    solid_density_tolerance = SOLID_DENSITY_TOLERANCE if solid_density_tolerance is None else solid_density_tolerance
    for name, tol in (("density_tolerance", density_tolerance), ("solid_density_tolerance", solid_density_tolerance)):
        if not 0.0 < float(tol) < 1.0:
            raise InputError(f"{name} must lie in (0, 1), got {tol!r}")
    os.makedirs(out, exist_ok=True)
    t_build = _time.perf_counter()
    model, info = build_meal(scene, dx=dx, device=dev, min_gap=min_gap, neck_gap=neck_gap, kernel=kernel)
    sim = wg.Simulation(model, density_tolerance=density_tolerance,
                        solid_density_tolerance=float(solid_density_tolerance))
    nf, ns = model.fluid_count, model.solid_count
    body_solid = model.particle_body_np[nf:]
    names = info.bead_names
    d0 = {b: d for b, d in zip(info.bead_bodies, info.bead_diameters)}
    solid_volume = model.particle_mass.numpy()[nf:] / model.particle_rho0[nf:]
    rho0 = model.material_rho0.numpy()[model.particle_material.numpy()]  # each particle's reference density
    leak = _LeakMeter(model, info)
    gap, neck = info.min_gap, info.neck_gap
    attrs = {"scene_name": scene.name, "version": wg.__version__, "dx": dx, "device": str(dev),
             "output_interval": interval, "end_time": float(scene.end_time), "particles": model.particle_count,
             "min_gap": gap, "neck_gap": neck, "kernel": kernel, "wall_crowding": bool(model.wall_crowding),
             "fluid_particles": nf, "solid_particles": ns, "wall_particles": model.wall_count, "scene_usda": scene_text,
             "scene": json.dumps({"name": scene.name, "fill_level": scene.fill_level, "beads": [
                 {"name": b.name, "center": list(b.center), "diameter": b.diameter, "material": b.material}
                 for b in scene.beads], "motility": scene.motility_table().to_dict()})}
    if ckpt is not None:
        t0, step0, arrays, extra, _ = ckpt
        if (extra.get("particles") != model.particle_count or abs(extra.get("dx", 0.0) - dx) > 1e-12 * dx
                or abs(extra.get("min_gap", gap) - gap) > 1e-12 * dx or extra.get("kernel", "cubic") != kernel):
            raise InputError(f"{h5_path}: its checkpoint is of another scene, dx, min_gap or kernel ({extra}); resume "
                             f"needs the same")
        if "particle_mass" in arrays:  # the masses as the run's start left them (equalize_duodenum)
            model.particle_mass.assign(arrays.pop("particle_mass"))
        old_neck = extra.get("neck_gap", gap)
        if abs(old_neck - neck) > 1e-12 * dx:
            _check_neck_change(info, t0, old_neck, neck, dx, h5_path)
            neck_history = (neck_history or [[0.0, old_neck]]) + [[t0, neck]]
        sim.restore(arrays, t0, step0, extra["dt"])
        frame = int(extra["frame"])
        prev = extra["prev"]
        h5 = RunHDF5(h5_path, {**attrs, "neck_gap_from": json.dumps(neck_history) if neck_history else None},
                     mode="a")
        h5.truncate_to(t0)
        if os.path.isfile(usd_path):
            usd = RunUSD.reopen(usd_path)
            usd.truncate_after(t0)
        else:  # the HDF5 alone (e.g. brought back from a GPU machine): the playback from here on
            usd = RunUSD(usd_path, time_codes_per_second=1.0 / interval, wall_faces=info.geometry.mesh.faces,
                         bead_names=names, fluid=fluid_stride > 0)
            log(f"warpgut: no {usd_path}: a new one from t = {t0:.4g} s (the HDF5 keeps the run from t = 0)")
        log(f"warpgut: resuming {scene.name} at t = {t0:.4g} s (step {step0})")
    else:
        frame = 0
        prev = {"t": 0.0, "t_prev": 0.0, "duo": 0.0}
        if settle:
            t_settle = _time.perf_counter()
            ts = settle_meal(sim, dx, scene.gravity, info)
            log(f"warpgut: settled the start over {ts:.3g} s ({_time.perf_counter() - t_settle:.1f} s wall)")
        h5 = RunHDF5(h5_path, attrs)
        h5.write_geometry(info.geometry.mesh.vertices, info.geometry.mesh.faces, info.geometry.centreline.points,
                          model.wall_rest_x.numpy())
        h5.file["geometry"].attrs["pylorus_point"] = info.pylorus_point
        h5.file["geometry"].attrs["pylorus_tangent"] = info.pylorus_tangent
        mats = [{**vars(scene.materials[b.material]), "name": b.material} for b in scene.beads]
        h5.write_bead_info(names, info.bead_diameters, mats)
        usd = RunUSD(usd_path, time_codes_per_second=1.0 / interval, wall_faces=info.geometry.mesh.faces,
                     bead_names=names, fluid=fluid_stride > 0)
    open_to_min_gap(sim, info)  # the run's wall: no ring closed below min_gap (built and settled without it)
    masses = model.particle_mass.numpy().copy()  # fixed from t = 0 (after the settle's equalize_duodenum)
    fluid_mass = float(masses[:nf].astype(np.float64).sum())
    log(f"warpgut {wg.__version__}: {scene.name} on {dev}: {nf} fluid + {ns} solid + {model.wall_count} wall particles, "
        f"dx = {dx * 1e3:.2f} mm, dt = {sim.dt:.3g} s, to t = {scene.end_time} s (built in "
        f"{_time.perf_counter() - t_build:.1f} s)")

    def output():
        nonlocal frame
        sim.check()  # an unstable state (non-finite, escaped, density) stops the run before it is written
        t = sim.time
        st = sim.state
        x, v = st.particle_x.numpy(), st.particle_v.numpy()
        prev["t_prev"], prev["t"] = prev["t"], t
        metrics = _flow_metrics(model, info, x, v, dx, prev)
        prev["duo"] = metrics["flow/duodenal_volume"]
        leaks, worst = leak(t, st.particle_x, dx)
        metrics.update({"flow/fluid_mass": fluid_mass, "flow/leaked_particles": leaks, "flow/max_outside_m": worst})
        beads_usd = {}
        snap = {"x": x, "v": v, "rho": st.particle_rho.numpy()}
        ratio = snap["rho"] / rho0  # how far the health check's density bound is (the trapped liquid, a squeezed bead)
        metrics["flow/peak_density_ratio"] = float(ratio[:nf].max()) if nf else math.nan
        if ns:
            xs = x[nf:]
            dmg, eps = st.solid_damage.numpy(), st.solid_plastic_strain.numpy()
            frags = analysis.fragments(xs, body_solid, dx, damage=dmg, volume=solid_volume)
            bm = analysis.bead_metrics(xs, body_solid, dx, damage=dmg, plastic_strain=eps, initial_diameter=d0,
                                       volume=solid_volume, reference=model.particle_q0[nf:], surface=surface,
                                       device=str(dev), precomputed_fragments=frags)
            for name, b in zip(names, info.bead_bodies):
                e = bm[b]
                key = f"beads/{name}/"
                metrics.update({key + "centroid": np.asarray(e["centroid"]), key + "elongation": e["elongation"],
                                key + "fragments": e["fragment_count"], key + "volume": e["volume"],
                                key + "surface_area": e["surface_area"] if surface else math.nan,
                                key + "average_damage": e["average_damage"],
                                key + "peak_plastic_strain": e["peak_plastic_strain"],
                                key + "debris_particles": e["debris_particles"],
                                key + "peak_density_ratio": float(ratio[nf:][body_solid == b].max()),
                                # the largest fragment's: a loose particle or two stretch the whole body's elongation
                                key + "largest_fragment_elongation": _or_nan(e["largest_fragment_elongation"])})
                sel = body_solid == b
                beads_usd[name] = {"points": xs[sel], "damage": dmg[sel], "plastic_strain": eps[sel],
                                   "fragment": frags.labels[sel].astype(np.int32), "centroid": np.asarray(e["centroid"])}
            snap.update({"body": body_solid.astype(np.int32), "damage": dmg, "plastic_strain": eps,
                         "fragment": frags.labels.astype(np.int32)})
        h5.write_metrics(t, metrics)
        if frame % int(snapshot_every) == 0:
            k = h5.write_snapshot(t, snap)
            h5.file["snapshots"][f"{k:06d}"].attrs["n_fluid"] = nf
        usd.add_frame(t, wall_points=info.motility.node_positions(t), beads=beads_usd,
                      fluid_points=x[:nf:fluid_stride] if fluid_stride else None, point_width=dx)
        frame += 1
        # checkpoint: fresh neighbour lists here, in this run and in any run resumed from here
        sim.solver.update_neighbors(sim.state, force=True)
        h5.write_checkpoint(t, sim.steps, {**_state_arrays(sim.state), "particle_mass": masses},
                            {"dt": sim.dt, "frame": frame, "prev": prev, "particles": model.particle_count, "dx": dx,
                             "min_gap": gap, "neck_gap": neck, "kernel": kernel})
        if leaks:
            raise InstabilityError(f"{leaks} fluid particles went through the wall by t = {t:.4g} s (farthest "
                                   f"{worst * 1e3:.2f} mm outside); outputs kept in {out}", t, sim.steps)
        return metrics

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=float(scene.end_time), initial=sim.time, unit="s", bar_format=
                   "{l_bar}{bar}| {n:.3f}/{total:.3g} s [{elapsed}<{remaining}{postfix}]")
    wall0, steps0, last = _time.perf_counter(), sim.steps, {}

    def rates():  # wall seconds so far, steps/s and particle-steps/s of this call
        wall_now = max(_time.perf_counter() - wall0, 1e-9)
        return wall_now, (sim.steps - steps0) / wall_now, (sim.steps - steps0) * model.particle_count / wall_now

    try:
        if ckpt is None:
            last = output()
        while sim.time < scene.end_time - 1e-9:
            t_next = min(frame * interval, float(scene.end_time))
            while sim.time < t_next - 1e-9:
                sim.step()
                if bar is not None and sim.steps % 50 == 0:
                    bar.n = min(sim.time, bar.total)
                    bar.set_postfix_str(f"dt {sim.dt:.2g} s, {rates()[2]:.3g} particle-steps/s")
            last = output()
            if bar is None:  # a line an output instead of the bar (logs of unattended runs show how far they got)
                wall_now, steps_s, psteps_s = rates()
                log(f"warpgut: t = {sim.time:.4f} s, step {sim.steps}, {steps_s:.4g} steps/s "
                    f"({psteps_s:.3g} particle-steps/s), {wall_now:.1f} s wall")
    except InstabilityError as e:
        rep = e.report or {}
        if rep.get("fluid_density_error", 0.0) > sim.density_tolerance:
            # in the stomach the liquid's bound trips where liquid is trapped between walls that close to the
            # narrowest passage (the TAC's neck beside the closed sphincter, docs/results.md session 18)
            raise InstabilityError(
                f"{e}. In a meal run this is most often liquid trapped where the wall closes to its narrowest passage "
                f"(a TAC neck beside the closed sphincter): the outputs up to the last one are kept in {out}; go on "
                f"from its checkpoint with --resume --density-tolerance 0.2 (the excursion is then in the snapshots), "
                f"or refine --dx", e.time, e.step, e.report) from e
        if rep.get("solid_density_error", 0.0) > sim.solid_tolerance:
            # a bead squeezed in the TAC's neck (the EB baseline at dx 1.5 mm: one particle at 1.26 rho0, 9.49 s)
            raise InstabilityError(
                f"{e}. In a meal run this is most often a bead squeezed where the wall closes on it: the outputs up "
                f"to the last one are kept in {out}; go on from its checkpoint with --resume "
                f"--solid-density-tolerance 0.5, or refine --dx", e.time, e.step, e.report) from e
        raise
    finally:
        if bar is not None:
            bar.n = min(sim.time, bar.total)
            bar.close()
        h5.close()
        usd.close()
    wall = _time.perf_counter() - wall0
    steps = sim.steps - steps0
    summary = {"scene": scene.name, "device": str(dev), "dx": dx, "end_time": sim.time, "steps": steps,
               "wall_s": wall, "particles": model.particle_count, "fluid": nf, "solid": ns, "walls": model.wall_count,
               "particle_steps_per_s": steps * model.particle_count / wall if wall > 0 else 0.0,
               "outputs": {"usd": usd_path, "hdf5": h5_path},
               "last": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in last.items()}}
    log(f"done: {steps} steps in {wall:.1f} s ({summary['particle_steps_per_s']:.3g} particle-steps/s); "
        f"outputs {usd_path}, {h5_path}")
    return summary
