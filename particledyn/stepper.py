"""The stepper: many steps of one solver at one dt, on the fast path (the one home of the step loop).

``system.run(solver, dt, steps)`` goes through a :class:`Stepper`. Where the solver has a fused
step (``solver.fused_step``) and the scene's forces and colliders compose (particledyn.fused),
each step is one or a few launches of kernels generated for the scene, on double-buffered state:

- the state ping-pongs between two buffers (a fused kernel reads its neighbours from one and
  writes the other: race-free), with a device clock (time [s], step) beside each;
- the watchdog runs inside the step kernels and raises a device flag (step, particle); the host
  reads it once per ``run`` call (no synchronisation per step) and then raises
  ``InstabilityError`` with the system holding the last good state (the state before the bad
  step, which no kernel touched after the flag was raised);
- on CUDA, K steps are captured in a CUDA graph and replayed (two graphs, one per starting
  buffer); the graphs are captured again when the scene changes (``system.mark_changed``);
- on the CPU, whose launches run on one thread, each step is one launch of a kernel that loops
  over the particles (and computes each spring once).

Solvers without a fused step run their ``step`` (the Witkin loop) from here, so every caller can
use ``system.run`` whatever the solver. A fused step is a :class:`particledyn.solvers.base.FusedStep`
(its hooks are methods); the stepper hands its result back with ``system.adopt_state``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from . import validate
from .fused import NotFusable
from .kernels import fused as kernels
from .kernels.modules import one_module
from .watchdog import NO_BLOWUP, beyond_at_start, blowup_error, blown_up_component, singular_field

__all__ = ["Stepper", "Buffers"]


@dataclass(frozen=True)
class Buffers:
    """One of the two state buffers: the flat state, its x and v views, and its clock."""

    y: wp.array
    x: wp.array
    v: wp.array
    clock: wp.array


def _tag(solver) -> str:
    """The word that names a solver's fused-step modules (kernels/modules.py)."""
    return "step_" + "".join(c if c.isalnum() else "_" for c in type(solver).__name__.lower())


class Stepper:
    """Steps ``system`` with ``solver`` at ``dt`` [s]; see the module docstring.

    Args:
        system: The particle system.
        solver: Any solver; fused when ``solver.fused_step(self)`` returns a step.
        dt: The step [s].
        graph_steps: Steps per captured CUDA graph (even; CUDA only). 0 disables graphs.

    Attributes:
        fused: Whether the steps run on the fast path (False: the solver's own ``step``).
        reason: Why not, when ``fused`` is False.
    """

    def __init__(self, system, solver, dt: float, *, graph_steps: int = 64):
        dt = validate.time_step(dt)
        validate.step_in_range(dt, system.precision)  # (1e-300 in float32 stepped by zero, 1e39 by inf)
        validate.solver(solver, "run: solver")
        self.system, self.solver, self.dt = system, solver, dt
        self.graph_steps = max(0, int(graph_steps) // 2 * 2)
        self._model_version = None
        self.fused = False
        self.reason = "not built yet"

    # --- building ---------------------------------------------------------------------------------

    def _build(self) -> None:
        system = self.system
        self._model_version = system.model_version
        self._graphs = {}
        self._recorded = {}
        self._fresh_state = None
        self._step = None
        try:
            self.comp = system.composition()
        except NotFusable as e:
            self.fused, self.reason = False, str(e)
            return
        self.device, self.precision = system.device, system.precision
        p, dev, n = system.precision, system.device, system.particle_count
        self.cpu = dev.is_cpu
        y = system.state_array
        self._ys = [y, wp.empty_like(y)]
        self._clocks = [wp.zeros(2, dtype=wp.float64, device=dev) for _ in range(2)]
        self.flag = wp.full(2, NO_BLOWUP, dtype=wp.int32, device=dev)
        scatters = self.cpu and self.comp.has_scatter
        #: The CPU's scatter accumulator (each particle kernel reads its entry and resets it to 0).
        self.acc = wp.zeros(n if scatters else 1, dtype=p.vec3, device=dev)
        self.ext = wp.zeros(n if self.comp.external else 1, dtype=p.vec3, device=dev)
        self.limit = p.scalar(system.blowup_limit)
        self.evaluation = kernels.evaluation(self.comp, p, self.cpu)
        # the step's kernels, made together (before their first launch): one module per scene and solver
        with one_module(_tag(self.solver), self.evaluation.key):
            self._scatter = kernels.cached_kernel(kernels.make_scatter_kernel, self.evaluation) if scatters else None
            self._step = self.solver.fused_step(self)
        if self._step is None:
            self.fused, self.reason = False, f"{self.solver.name} has no fused step for this scene"
            return
        self.fused, self.reason = True, ""

    @property
    def capturable(self) -> bool:
        """Whether steps are replayed from captured graphs (graph_steps > 0, even, and no forces that
        run through their own ``apply``, whose host-side time a graph cannot follow; a fused step may
        refuse, e.g. one whose loop needs graph features the device lacks). CUDA graphs on a GPU; on
        the CPU Warp's own graphs, which replay a step's launches without Python."""
        return (self.fused and self.graph_steps > 0 and self.graph_steps % 2 == 0 and not self.comp.external
                and self._step.capturable)

    def buffers(self, k: int) -> Buffers:
        y = self._ys[k]
        x, v = self.system.views(y)
        return Buffers(y, x, v, self._clocks[k])

    def common(self):
        """The arguments every fused kernel takes first: the composition and the model arrays."""
        s = self.system
        return [self.comp.value, s.mass, s.inv_mass, s.free]

    def record(self, kernel, inputs) -> callable:
        """A recorded launch of a fused kernel, one thread per particle."""
        return wp.launch(kernel, dim=self.system.particle_count, inputs=inputs, device=self.device,
                         record_cmd=True).launch

    def before_evaluation(self, x, v, clock, t_offset: float) -> list:
        """The launches that must precede a fused evaluation at (x, v, clock time + t_offset): the
        forces without fused terms into ``self.ext``; on the CPU, the scatter pass into ``self.acc``."""
        out = []
        for force in self.system.forces:  # what keeps a force's own structures valid (self-contact's grid)
            out += force.prepare(self.system, x, v)
        if self.comp.external:
            system, ext = self.system, self.ext

            def apply():
                ext.zero_()
                for force in self.comp.external:
                    force.apply(system, x, v, self._host_time + t_offset, ext)

            out.append(apply)
        if self._scatter is not None:
            for k, count in enumerate(self.comp.scatter_counts):
                out.append(wp.launch(self._scatter, dim=count, inputs=[self.comp.value, k, x, v, clock,
                                                                      wp.float64(t_offset), self.flag, self.acc],
                                     device=self.device, record_cmd=True).launch)
        return out

    # --- running ----------------------------------------------------------------------------------

    def run(self, steps: int) -> None:
        """Advances ``steps`` steps; raises InstabilityError (the system at its last good state)."""
        system = self.system
        steps = validate.count(steps, "stepper.run: steps")  # (int() ran 2.7 as 2 steps and True as 1, in silence)
        system.preflight(self.solver, self.dt)
        if self._model_version != system.model_version:
            self._build()
        if not self.fused:
            for _ in range(steps):
                self.solver.step(system, self.dt, fast=True)
            return
        if steps == 0:
            return
        y = system.state_array
        cur = 0 if y is self._ys[0] else 1
        if y is not self._ys[cur]:  # the system's state array was replaced: start over
            self._build()
            cur = 0
        if self.limit != self.precision.scalar(system.blowup_limit):  # baked into the launches: record again
            self.limit = self.precision.scalar(system.blowup_limit)
            self._recorded.clear()
            self._graphs.clear()
        fresh = self._fresh_state != self._state_key()
        if fresh:  # set from outside (or first run): the device clock follows the host
            self._clocks[cur].assign(np.array([system.time, float(system.step_count)]))
            self.acc.zero_()
        first = self._step.start(fresh)  # a fused step's own view of the first step (Verlet's cache)
        self._first = first
        start_step, start_cur = system.step_count, cur
        self._host_time = system.time
        left = steps
        while left:
            if self.capturable and not first and left >= self.graph_steps:
                wp.capture_launch(self._graph(cur))
                left -= self.graph_steps
                continue
            for launch in self._launches(cur, first):
                launch()
            first = False
            cur = 1 - cur
            left -= 1
            if self.comp.external:
                self._host_time += self.dt
        self._finish(start_step, start_cur, cur, steps)

    def _launches(self, cur: int, first: bool) -> list:
        key = (cur, first)
        got = self._recorded.get(key)
        if got is None:
            got = self._recorded[key] = self._step.launches(self.buffers(cur), self.buffers(1 - cur), first=first)
        return got

    def _graph(self, cur: int):
        graph = self._graphs.get(cur)
        if graph is None:
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                k = cur
                for _ in range(self.graph_steps):
                    for launch in self._launches(k, False):
                        launch()
                    k = 1 - k
            graph = self._graphs[cur] = capture.graph
        return graph

    def _state_key(self) -> tuple:
        """What an outside change alters: the state (set_state, nails), time, the step count."""
        s = self.system
        return (s.state_version, s.step_count, s.time)

    def _finish(self, start_step: int, start_cur: int, cur: int, steps: int) -> None:
        system = self.system
        self._step.synced()  # a fused step's own counts (e.g. CG iterations)
        flag = self.flag.numpy()
        if flag[0] != NO_BLOWUP:
            self._blew_up(int(flag[0]), int(flag[1]), start_step, start_cur)
        clock = self._clocks[cur].numpy()
        system.adopt_state(self._ys[cur], float(clock[0]), int(clock[1]))
        system.eval_count += self._step.evaluations(steps, self._first)  # (Verlet's fresh starts count)
        self._fresh_state = self._state_key()
        self._step.finished()  # a good run's end (Verlet's shared cache)

    def _blew_up(self, bad: int, particle: int, start_step: int, start_cur: int) -> None:
        system = self.system
        good = start_cur if (bad - start_step) % 2 == 0 else 1 - start_cur
        clock = self._clocks[good].numpy()
        broken = self.buffers(1 - good)
        system.adopt_state(self._ys[good], float(clock[0]), int(clock[1]), restored=True)
        self.flag.fill_(NO_BLOWUP)
        self._fresh_state = None
        error = self._step.failure()  # a fused step's own report (e.g. a failed solve)
        if error is not None:
            raise error
        component = blown_up_component(broken.x, broken.v, particle, system.blowup_limit)
        raise blowup_error(component, particle, step=bad + 1, time=system.time + self.dt,
                           good=f"step {bad}, t = {system.time:.6g} s", limit=system.blowup_limit,
                           start=beyond_at_start(system.x, system.v, particle, system.blowup_limit),
                           singular=singular_field(system.forces, system.x, particle, system.colliders, system.v,
                                                   system.time, self.dt))
