"""The solver base: a solver sees only Witkin's solver interface of a system; a fused step is a
solver's fast path (the hooks the stepper calls)."""

from __future__ import annotations

import math

import warp as wp

from .. import validate
from ..errors import InstabilityError

__all__ = ["Solver", "FusedStep"]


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
    #: CLI name -> solver class: the solvers a refusal may suggest (``particledyn.solvers`` fills it).
    registry: dict = {}

    @validate.keywords()
    def __init__(self):
        self._evaluate = None
        self._buffer_key = None
        self._buffers = []

    def settings(self) -> tuple:
        """The options a stepper of this solver is made with (``system.run`` makes a new one when they change)."""
        return ()

    def dissipates(self, system) -> list[str]:
        """What the method itself takes from the energy (its numerical damping), in words; a solver
        that adds no damping of its own says nothing."""
        return []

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

    def refusal(self, system, dt: float, limit: float) -> InstabilityError:
        """The pre-flight check's error for a step ``dt`` [s] beyond this solver's estimated limit
        ``limit`` [s] on ``system`` (solvers/stability.py words it)."""
        from .stability import refusal

        able = ([name for name, cls in self.registry.items() if system.max_stable_dt(cls()) > 0.0]
                if limit == 0.0 else [])
        return refusal(self.name, dt, limit, system.omega_max(), system.damping_rate_max(), able,
                       step=system.step_count, time=system.time)

    def fused_step(self, stepper) -> FusedStep | None:
        """The solver's fast path on ``stepper``'s scene (a :class:`FusedStep`), or None: the stepper
        then runs :meth:`step` (the Witkin loop, on the fused derivative)."""
        return None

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
        validate.step_in_range(dt, system.precision)  # (1e-300 in float32 stepped by zero, 1e39 by inf)
        system.preflight(self, dt)
        system.begin_step()
        self._evaluate = system.derivative if fast else system.deriv_eval
        try:
            self.advance(system, dt)
        except BaseException:
            system.cancel_step()  # the step did not happen: the state is the one before it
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


class FusedStep:
    """A solver's fast path on one stepper: the launches of one step from one state buffer to the
    other, and the hooks the stepper calls around a run (the defaults do nothing).

    A subclass implements :meth:`launches`; its kernels come from ``kernels/solvers/<solver>.py``.

    Args:
        stepper: The :class:`particledyn.stepper.Stepper` (its system, dt, buffers, evaluation).

    Attributes:
        capturable: Whether the stepper may replay the steps from captured graphs (a step whose loop
            needs graph features the device lacks sets it False).
    """

    capturable = True

    def __init__(self, stepper):
        self.stepper = stepper

    def launches(self, src, dst, first: bool) -> list:
        """The callables that advance one step from buffer ``src`` to ``dst``
        (:class:`particledyn.stepper.Buffers`); ``first``: the first step after the state was set
        from outside."""
        raise NotImplementedError

    def start(self, fresh: bool) -> bool:
        """Whether a run's first step starts afresh (``launches``' ``first``), given whether the state
        was set from outside (``fresh``); a step with its own cache (Verlet's) may say otherwise."""
        return fresh

    def evaluations(self, steps: int, first: bool) -> int:
        """The force evaluations ``steps`` steps count (``first``: the run started afresh)."""
        return steps * self.stepper.solver.evals_per_step

    def synced(self) -> None:
        """Called after each run, before the watchdog flag is read (e.g. to fold in device counts)."""

    def finished(self) -> None:
        """Called after a run without a blow-up, the system holding its result."""

    def failure(self) -> InstabilityError | None:
        """Called when the watchdog flag was raised, the system restored to the last good state: the
        step's own error (e.g. a failed solve), or None for a blow-up."""
        return None
