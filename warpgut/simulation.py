"""Simulation: drives a solver through time with the eq-4 step, health checks and output callbacks."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable

import numpy as np
import warp as wp

from warpgut.errors import InstabilityError
from warpgut.kernels import diagnostics, reduce
from warpgut.model import Model
from warpgut.solver import SolverConfig, SolverWCSPH
from warpgut.state import State


class Simulation:
    """Owns two states and swaps them each step (Newton style).

    Args:
        model: the Model.
        cfl: factor on the eq-4 time step.
        check_interval: steps between health checks (non-finite values, particles outside the domain,
            density error above density_tolerance).
        density_tolerance: largest |rho / rho0 - 1| of a fluid particle accepted before the run is declared unstable.
        solid_density_tolerance: the same for a solid particle (None: density_tolerance). A plastic bead's particles
            that pair up and part again dip by more for a few milliseconds (docs/model.md, "Health checks").
        dt_interval: steps between re-evaluations of the eq-4 time step.
        neighbor_reuse: reuse the Verlet neighbour lists across steps (False: rebuild every step).
        integrator: the step's scheme, "epec" (the paper's) or "pec" (one rate evaluation a step;
            warpgut.solver.INTEGRATORS).
        graph: step by captured graphs (see the attribute).
    """

    def __init__(self, model: Model, *, cfl: float = 1.0, check_interval: int = 50,
                 density_tolerance: float = 0.1, solid_density_tolerance: float | None = None, dt_interval: int = 10,
                 neighbor_reuse: bool = True, integrator: str = "epec", graph: bool = False):
        self.model = model
        self.solver = SolverWCSPH(model, SolverConfig(integrator=integrator, cfl=cfl, neighbor_reuse=neighbor_reuse))
        self.state = model.state()
        self._next = model.state()
        self.solver.update_walls(0.0, *self.solver.wall_arrays(self.state))
        self.check_interval = int(check_interval)
        self.density_tolerance = float(density_tolerance)
        self.solid_density_tolerance = None if solid_density_tolerance is None else float(solid_density_tolerance)
        self.dt_interval = int(dt_interval)
        self.steps = 0
        self.dt = self.solver.time_step(self.state)
        self._counts = wp.zeros(2, dtype=wp.int32, device=model.device)
        self._extrema = wp.zeros(3, dtype=float, device=model.device)
        self._health_partial = wp.zeros((3, reduce.partial_threads(model.particle_count)), dtype=float,
                                        device=model.device)
        self._warned_overflow = False
        self.graph = bool(graph)
        """Take each step's advance (SolverWCSPH.advance: everything after the neighbour lists) as one launch of a
        captured graph, where the solver allows it (capture_refusal); the lists are checked and rebuilt between the
        launches as in an eager step (docs/model.md, "The step as a graph"). A graph is captured per state pair and
        solver configuration (SolverWCSPH.capture_key) at its first use."""
        self._graphs: dict = {}

    @property
    def time(self) -> float:
        return self.state.time

    @property
    def solid_tolerance(self) -> float:
        """The solid particles' density tolerance in force (solid_density_tolerance, else density_tolerance)."""
        return self.density_tolerance if self.solid_density_tolerance is None else self.solid_density_tolerance

    def health(self, state: State | None = None) -> dict:
        """Health figures of a state: non-finite and escaped particle counts, max density error (all particles, the
        fluid's, the solids'), max speed."""
        s = state or self.state
        m = self.model
        self._counts.zero_()
        self._extrema.zero_()
        wp.launch(
            diagnostics.particle_health,
            dim=self._health_partial.shape[1],
            inputs=[s.particle_x, s.particle_v, s.particle_rho, m.particle_material, m.material_rho0, s.solid_damage,
                    m.fluid_count, wp.vec3(*m.bounds_lo), wp.vec3(*m.bounds_hi)],
            outputs=[self._counts, self._health_partial],
            device=m.device,
        )
        for k in range(3):
            reduce.launch_max(self._health_partial[k], self._extrema[k:k + 1], m.device)
        c, e = self._counts.numpy(), self._extrema.numpy()
        return {"nonfinite": int(c[0]), "escaped": int(c[1]), "density_error": float(max(e[0], e[2])),
                "fluid_density_error": float(e[0]), "solid_density_error": float(e[2]), "max_speed": float(e[1]),
                "contact_history_overflow": self.solver.contact_history_overflow}

    def _worst_density(self, solid: bool) -> str:
        """Where the density departs most from its material's reference among the fluid (or the solid) particles,
        relative to that phase's tolerance (host side, on a failed check only)."""
        m = self.model
        rho = self.state.particle_rho.numpy()
        ratio = rho / m.material_rho0.numpy()[m.particle_material.numpy()]
        off = np.abs(ratio - 1.0)
        if m.solid_count:  # as particle_health: a fully damaged solid particle's expansion is not counted
            loose = np.zeros(len(off), bool)
            loose[m.fluid_count:m.fluid_count + m.solid_count] = self.state.solid_damage.numpy() >= 1.0
            off[loose & (ratio < 1.0)] = 0.0
        phase = np.arange(len(off)) >= m.fluid_count
        off[phase != solid] = 0.0
        tol = self.solid_tolerance if solid else self.density_tolerance
        i = int(np.argmax(off))
        x = self.state.particle_x.numpy()[i]
        if i < m.fluid_count:
            what = f"fluid particle {i}"
        else:
            body = m.particle_body_np[i] if m.particle_body_np is not None else -1
            what = f"solid particle {i} (body {int(body)})"
        return (f"worst: {what} at ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m, rho / rho0 = {ratio[i]:.3f}, "
                f"{int(np.count_nonzero(off > tol))} particles beyond the limit")

    def check(self) -> dict:
        """Raise InstabilityError, naming what failed, if the current state is unhealthy; its report is health()'s,
        with "worst_fluid" / "worst_solid" (where the failed density bound's worst particle is, as text) added."""
        rep = self.health()
        msg = []
        if rep["nonfinite"]:
            msg.append(f"{rep['nonfinite']} particles have non-finite position, velocity or density")
        if rep["escaped"]:
            msg.append(f"{rep['escaped']} particles left the domain"
                       + (" (through a wall whose penalty is too soft or that is too thin, or thrown out by a blow-up)"
                          if self.model.wall_count else ""))
        for solid, where, advice in (
                (False, "in the liquid", "the fluid is too compressible here; raise the reference speed (sound speed) "
                 "or lower the CFL factor"),
                (True, "in a solid", "a solid straining or breaking up (refine dx, lower the CFL factor, or raise "
                 "Simulation.solid_density_tolerance for large strains)")):
            err = rep["solid_density_error" if solid else "fluid_density_error"]
            tol = self.solid_tolerance if solid else self.density_tolerance
            if err > tol:
                msg.append(f"density departs {100 * err:.1f}% from the reference {where} (limit {100 * tol:.0f}%): "
                           + advice)
                rep["worst_solid" if solid else "worst_fluid"] = self._worst_density(solid=solid)
                msg.append(rep["worst_solid" if solid else "worst_fluid"])
        if rep["contact_history_overflow"] and not self._warned_overflow:
            self._warned_overflow = True
            warnings.warn(
                f"{rep['contact_history_overflow']} contact evaluations found no free history slot by t = "
                f"{self.time:.6g} s: their tangential springs restarted from zero; raise ContactParams.history_slots",
                RuntimeWarning, stacklevel=2)
        if msg:
            raise InstabilityError(
                f"simulation unstable at t = {self.time:.6g} s (step {self.steps}): " + "; ".join(msg),
                time=self.time, step=self.steps, report=rep,
            )
        return rep

    def step(self) -> None:
        """One step of the eq-4 size."""
        if self.steps % self.dt_interval == 0:
            self.dt = self.solver.time_step(self.state)
            if not math.isfinite(self.dt) or self.dt <= 0.0:
                raise InstabilityError(
                    f"simulation unstable at t = {self.time:.6g} s (step {self.steps}): the eq-4 time step became "
                    f"{self.dt:.3g} s (a density went non-positive or non-finite); lower the CFL factor",
                    self.time, self.steps)
        if self._graph_ready():
            self._graph_step()
        else:
            self.solver.step(self.state, self._next, self.dt)
        self.state, self._next = self._next, self.state
        self.steps += 1
        if self.check_interval and self.steps % self.check_interval == 0:
            self.check()

    # --- captured steps ------------------------------------------------------------------------------------------

    def _graph_ready(self) -> bool:
        return self.graph and self.solver.capture_ready()

    def _graph_step(self) -> None:
        """This step as SolverWCSPH.step takes it, its advance the launch of a graph (captured at its first use)."""
        s = self.solver
        t, dt = self.state.time, self.dt
        s.set_clock(t, dt)
        s.update_neighbors(self.state)
        s.carry_order(self.state, self._next)
        s.prepare_stages(t, dt)
        key = (id(self.state), id(self._next), *s.capture_key())
        graph = self._graphs.get(key)
        if graph is None:
            s.capturing = True
            try:
                with wp.ScopedCapture(device=self.model.device) as capture:
                    s.advance(self.state, self._next, t, dt)
                graph = self._graphs[key] = capture.graph
            except RuntimeError as e:  # a driver or device without what the capture needs
                warnings.warn(f"the step could not be captured as a graph on {self.model.device} ({e}); stepping "
                              f"eagerly", RuntimeWarning, stacklevel=3)
                self.graph = False
            finally:
                s.capturing = False
        if graph is None:
            s.advance(self.state, self._next, t, dt)
        else:
            wp.capture_launch(graph)
        self._next.time = t + dt

    def restore(self, arrays: dict, time: float, steps: int, dt: float) -> None:
        """Continue from a checkpoint: the state's arrays (State.numpy() keys), its time [s], the step count and the
        step size dt [s] in use, so that the run goes on as it would have without the stop. With the "pec"
        integrator, arrays may hold the solver's lagged rates (SolverWCSPH.lagged_rates' keys) for a bitwise
        continuation; without them the first step evaluates its predictor's rates afresh, a change of the order of
        the scheme's truncation error."""
        rates = {k: a for k, a in arrays.items() if k in self.solver.LAGGED_RATES}
        for k, a in arrays.items():
            if k != "time" and k not in rates:
                getattr(self.state, k).assign(a)
        self.state.time, self.steps, self.dt = float(time), int(steps), float(dt)
        # a sorted checkpoint's order (SolverWCSPH.sort_liquid): the model's rows and the other state's ids with it
        self.solver.adopt_order(self.state)
        wp.copy(self._next.particle_id, self.state.particle_id)
        # the walls at that time (a checkpoint written before State held wall areas and volumes lacks them)
        self.solver.update_walls(self.state.time, *self.solver.wall_arrays(self.state))
        self.solver.update_neighbors(self.state, force=True)
        self.solver.reset_rates()
        if rates:
            self.solver.restore_lagged_rates(rates)

    def settle(self, duration: float, *, relaxation_time: float | None = None, progress: bool = False) -> None:
        """Let the particles come to rest for ``duration`` [s] of simulated time, damping velocities by
        exp(-dt / relaxation_time) each step (default: a quarter of duration). Time is reset to 0 after,
        so the physical run starts from the settled state. Solids stay elastic meanwhile
        (SolverWCSPH.material_failure): the start-up transient of a lattice-filled liquid (in the stomach at dx 3
        mm, liquid speeds to 1 m/s in the first steps, pressure swings of +-400 Pa at the beads) is not a load of
        the meal, and it fully damaged five particles of a brittle bead within 0.003 s. progress: a tqdm bar over
        the settling time (closed when done)."""
        from warpgut.kernels import integrate

        tau = relaxation_time or duration / 4.0
        start = self.time
        self.solver.material_failure = False
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=duration, desc="settle", unit="s", leave=False,
                       bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s before t = 0 [{elapsed}<{remaining}]")
        try:
            while self.time < start + duration:
                self.step()
                wp.launch(integrate.damp_velocity, dim=self.model.particle_count,
                          inputs=[math.exp(-self.dt / tau)], outputs=[self.state.particle_v], device=self.model.device)
                if bar is not None and self.steps % 20 == 0:
                    bar.n = min(self.time - start, duration)
                    bar.refresh()
        finally:
            self.solver.material_failure = True
            if bar is not None:
                bar.close()
        self.state.time = 0.0
        self.solver.reset_rates()  # the damped rates are not the undamped run's
        self.steps = 0

    def run(self, *, end_time: float | None = None, steps: int | None = None,
            callback: Callable[[Simulation], None] | None = None, callback_interval: float | None = None,
            progress: bool = False) -> None:
        """Step until end_time [s] or for a number of steps; callback(sim) every callback_interval [s]
        of simulated time (and at the end)."""
        if end_time is None and steps is None:
            raise ValueError("give end_time or steps")
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=end_time if end_time is not None else steps, unit="s" if end_time else "step",
                       bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} [{elapsed}<{remaining}{postfix}]")
        next_out = self.time + callback_interval if callback_interval else math.inf
        start_steps, start_time = self.steps, self.time
        try:
            while True:
                if steps is not None and self.steps - start_steps >= steps:
                    break
                if end_time is not None and self.time >= end_time - 1e-12:
                    break
                self.step()
                if callback is not None and self.time >= next_out - 1e-12:
                    callback(self)
                    next_out += callback_interval
                if bar is not None and self.steps % 20 == 0:
                    bar.n = self.time - start_time if end_time is not None else self.steps - start_steps
                    bar.set_postfix_str(f"t={self.time:.4g} s, dt={self.dt:.3g} s")
        finally:
            if bar is not None:
                bar.close()
        if self.check_interval:
            self.check()
