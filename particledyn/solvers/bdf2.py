"""The second-order backward differentiation formula, linearized as Baraff & Witkin linearize
backward Euler (kernels/solvers/bdf2.py), on implicit Euler's solve."""

from __future__ import annotations

import warp as wp

from ..kernels.solvers import bdf2 as kernels
from ..kernels.modules import typed_launch
from .. import validate
from .implicit import ImplicitEuler

__all__ = ["BDF2"]


class BDF2(ImplicitEuler):
    """Linearized BDF2: stable at any dt (A-stable), second order, damping far less than backward
    Euler at frame-sized steps.

    Each step solves, with beta = 2h/3 and the predictors xh = (4 x0 - x_1)/3, vh = (4 v0 - v_1)/3
    from the last two states,

        (M - beta df/dv - beta^2 df/dx) dv = M (vh - v0) + beta (f0 + df/dx (xh - x0 + beta v0));
        v1 = v0 + dv;  x1 = xh + beta v1

    the implicit Euler system with h -> 2h/3: the same matrix, CG and preconditioners (block Jacobi
    or multigrid, ``preconditioner``). One linear solve a step with the Jacobian at the step's start
    (a Rosenbrock-W-like linearization, not Newton iterated to convergence): exact BDF2 on linear
    forces, second order on smooth nonlinear ones. On an undamped linear spring the amplitude
    shrinks as 1 - (omega h)^4 / 8 a step for small omega h (backward Euler: (omega h)^2 / 2).

    The first step, and the first after the state was set from outside (``set_state``, a nail,
    an edit), after a change of dt, or after any step of a scene with colliders (their response
    changes the state outside the formula), is a backward Euler step: the two-step history
    restarts. Runs on the reference path (``system.run`` uses ``step``).

    Args: as :class:`ImplicitEuler`.

    Attributes: as :class:`ImplicitEuler`; ``restarts``: steps taken as backward Euler.
    """

    name = "bdf2"
    order = 2

    @validate.keywords(passes_to=lambda: ImplicitEuler.__init__)
    def __init__(self, **options):
        super().__init__(**options)
        self._history = None  # (system uid, state version after the step, dt, the state before it)
        self.restarts = 0

    def dissipates(self, system) -> list[str]:
        """What the method itself takes from the mechanical energy: an undamped oscillation of
        frequency omega loses about (omega h)^4 / 8 of its amplitude a step (backward Euler's first
        steps after a restart: (omega h)^2 / 2). With colliders every step is a backward Euler step."""
        if system.colliders:  # (it said BDF2's, whose damping is far less, of a run that took none of its steps)
            return ["implicit Euler's numerical damping (bdf2 takes backward Euler steps in a scene with colliders)"]
        return ["BDF2's numerical damping"]

    def __repr__(self) -> str:
        return f"BDF2(tol={self.tol:g}, max_iter={self.max_iter})"

    def fused_step(self, stepper):
        """None: no fused step (not implicit Euler's): ``system.run`` takes ``step`` (the two-step
        history lives on the host's side)."""
        return None

    def step(self, system, dt: float, *, fast: bool = False) -> None:
        super().step(system, dt, fast=fast)
        hist = self._history
        if hist is not None and hist[0] == system.uid:  # this step's start state is the next one's x_1
            self._history = (system.uid, system.state_version, float(dt), hist[3], hist[4])

    def advance(self, system, dt):
        self.check_tol(system.precision)
        hist = self._history
        prev = hist[3] if hist is not None and hist[0] == system.uid else None
        if prev is None or prev.size != system.dim:
            prev = wp.empty(system.dim, dtype=system.precision.scalar, device=system.device)
        restart = not (hist is not None and hist[0] == system.uid and hist[1] == system.state_version
                       and hist[2] == float(dt) and hist[4] and not system.colliders)
        start = system.get_state()  # x0, v0: after the step, the history's x_1, v_1
        if restart:
            self.restarts += 1
            super().advance(system, dt)
        else:
            self._advance_bdf2(system, dt, prev)
        wp.copy(prev, start)
        self._history = (system.uid, None, float(dt), prev, True)

    def _advance_bdf2(self, system, dt, prev):
        multigrid = self.uses_multigrid(system, 2.0 * dt / 3.0)
        y, w = self.buffers(system, 2)
        pcg, _ = self._workspace(system)
        dev, n, beta = system.device, system.particle_count, 2.0 * dt / 3.0
        system.get_state(y)
        x, v = system.views(y)
        x_1, v_1 = system.views(prev)
        wx, _ = system.views(w)
        _, a = system.views(system.deriv_eval(y, system.time))   # f0 / m at the start of the step
        typed_launch(kernels.bdf2_rhs, dim=n, inputs=[system.mass, system.free, x, v, x_1, v_1, a, system.scalar(beta)],
                  outputs=[pcg.b, wx], device=dev)
        system.jacobian_product(y, wx, beta, 0.0, pcg.b)
        self.solve(system, y, beta, multigrid)
        typed_launch(kernels.bdf2_update, dim=n, inputs=[system.free, x_1, pcg.dv, system.scalar(beta)], outputs=[x, v],
                  device=dev)
        system.set_state(y)
