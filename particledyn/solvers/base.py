"""The solver base: a solver sees only Witkin's solver interface of a system."""

from __future__ import annotations

import math

import warp as wp

from .. import validate

__all__ = ["Solver"]


class Solver:
    """Advances a system by ``dt`` through ``dim`` / ``get_state`` / ``set_state`` / ``deriv_eval``.

    Subclasses implement :meth:`advance`; :meth:`step` wraps it with the system's step hooks
    (collider response, time, watchdog). Scratch arrays live on the device between steps.
    """

    #: CLI name.
    name = "solver"
    #: Order of accuracy.
    order = 1
    #: deriv_eval calls per step.
    evals_per_step = 1
    #: Stability limit theta = omega dt on an undamped spring (0: never stable, inf: always).
    stability_limit = 0.0
    #: Stability limit c dt on pure damping x' = -c x (the negative real axis).
    damping_limit = 2.0

    def __init__(self):
        self._evaluate = None
        self._buffer_key = None
        self._buffers = []

    def max_stable_dt(self, system) -> float:
        """Estimated largest stable step [s] on ``system`` (inf: unconditional, 0: none).

        The default: omega_max dt < ``stability_limit`` and c_max dt < ``damping_limit``, from the
        system's Gershgorin bounds; explicit Runge-Kutta and symplectic solvers refine it
        (solvers/stability.py).
        """
        theta = self.stability_limit
        if theta == math.inf:
            return math.inf
        w, c = system.omega_max(), system.damping_rate_max()
        return min(theta / w if w > 0.0 else math.inf, self.damping_limit / c if c > 0.0 else math.inf)

    def step(self, system, dt: float, *, fast: bool = False) -> None:
        """Advances ``system`` by ``dt`` [s] (the Witkin loop: the reference path).

        Args:
            fast: Evaluate the derivative with ``system.derivative`` (one generated kernel, the
                same [v, f/m] as ``deriv_eval``; bit-identical on the CPU) instead of the Witkin
                loop. ``system.run`` passes it for solvers without a fused step (RK45, DOP853).

        Raises:
            InstabilityError: before the first step, if dt is beyond the solver's estimated
                stability limit on the scene (``system.check_stability = False`` opts out); or a
                blow-up caught by the watchdog.
        """
        dt = validate.time_step(dt)
        validate.system(system, f"{self.name}.step: system")
        system.preflight(self, dt)
        system.begin_step()
        self._evaluate = system.derivative if fast else system.deriv_eval
        try:
            self.advance(system, dt)
        except BaseException:
            system._in_step = False  # the step did not happen: the state is the one before it
            raise
        finally:
            self._evaluate = None
        system.end_step(dt)

    def evaluate(self, system, state, t: float, out):
        """The derivative [v, f/m] of ``state`` at ``t`` into ``out``, for ``advance``: Deriv Eval
        (``system.deriv_eval``), or its fused twin ``system.derivative`` in a ``fast`` step."""
        return (self._evaluate or system.deriv_eval)(state, t, out=out)

    def advance(self, system, dt: float) -> None:
        raise NotImplementedError

    def buffers(self, system, count: int) -> list[wp.array]:
        """``count`` scratch arrays shaped like the state, allocated once per system."""
        key = (system.uid, system.dim)
        if key != self._buffer_key or len(self._buffers) < count:
            template = system.get_state()
            self._buffers = [template] + [wp.empty_like(template) for _ in range(count - 1)]
            self._buffer_key = key
        return self._buffers[:count]

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
