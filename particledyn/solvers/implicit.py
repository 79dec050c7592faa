"""Baraff & Witkin's linearized backward Euler, solved matrix-free by preconditioned CG."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..errors import InstabilityError, SceneError
from ..kernels.solvers import cg
from ..kernels.solvers import implicit as kernels
from .base import Solver

__all__ = ["ImplicitEuler", "ConvergenceError"]


class ConvergenceError(InstabilityError):
    """An implicit solver's linear solve did not converge (or broke down); the step was not taken.

    A subclass of :class:`particledyn.InstabilityError`, so callers (and the CLI) that handle
    blow-ups handle it too.

    Attributes:
        iterations: CG iterations run.
        residual: Relative residual |r| / |b| reached (nan if it stopped being finite).
        step, time, particle: As for InstabilityError; ``particle`` has the largest residual.
    """

    def __init__(self, message: str, *, step: int, time: float, particle: int, iterations: int, residual: float):
        super().__init__(message, step=step, time=time, particle=particle)
        self.iterations = iterations
        self.residual = residual


class ImplicitEuler(Solver):
    """Linearized backward Euler (Baraff & Witkin 1998): stable at any dt, first order, damps.

    Each step solves, for the velocity change dv of the free particles,

        (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0);   v1 = v0 + dv;   x1 = x0 + h v1

    by conjugate gradients, matrix-free: each force object adds its own Jacobian products
    (``Force.add_jacobian_product``) and 3x3 diagonal blocks (for the block-Jacobi
    preconditioner). Nailed particles are filtered out of the system (the paper's modified PCG).
    On a linear spring it multiplies the phase-space norm sqrt(omega^2 x^2 + v^2) by exactly
    1 / sqrt(1 + (omega h)^2) per step.

    Forces without a Jacobian (``has_jacobian = False``: user ``Field`` s, ``Attractor``,
    ``Vortex``, ``AngleSprings``) and colliders' contact forces are treated explicitly: they are
    in f0 but not in the matrix, so they keep their own explicit step limits. Springs use the
    compression clamp that keeps the matrix definite, and drop the damping force's x-derivative.

    Beyond the four interface calls the solver uses the documented state layout and views
    (``system.views``), the force accumulator after ``deriv_eval`` (``system.forces_accumulated``),
    the bound force objects (``system.forces``) and the model arrays ``mass`` and ``free``.

    On CUDA the CG loop keeps its scalars on the device and reads convergence back only every
    ``check_every`` iterations; the iterations after convergence within a batch do nothing.

    Args:
        tol: Relative residual |b - A dv| / |b| (recursive CG residual) at which the solve stops.
        max_iter: Most CG iterations per step; a solve that has not converged by then raises
            :class:`ConvergenceError` (the state is left at the start of the step).
        check_every: Iterations between convergence checks on the host; None: 1 on the CPU,
            10 on CUDA.

    Attributes:
        last_iterations: CG iterations of the last step.
        last_residual: Relative residual reached in the last step.
        total_iterations: CG iterations of all steps so far.
    """

    name = "implicit-euler"
    order = 1
    evals_per_step = 1
    stability_limit = math.inf

    def __init__(self, *, tol: float = 1e-6, max_iter: int = 1000, check_every: int | None = None):
        super().__init__()
        tol = float(tol)
        if not (math.isfinite(tol) and 0.0 < tol < 1.0):
            raise SceneError(f"implicit-euler: tol must be in (0, 1), got {tol!r}")
        if int(max_iter) < 1:
            raise SceneError(f"implicit-euler: max_iter must be >= 1, got {max_iter!r}")
        if check_every is not None and int(check_every) < 1:
            raise SceneError(f"implicit-euler: check_every must be >= 1, got {check_every!r}")
        self.tol = tol
        self.max_iter = int(max_iter)
        self.check_every = None if check_every is None else int(check_every)
        self.last_iterations = 0
        self.last_residual = 0.0
        self.total_iterations = 0
        self._work_key = None

    def __repr__(self) -> str:
        return f"ImplicitEuler(tol={self.tol:g}, max_iter={self.max_iter})"

    # --- step ----------------------------------------------------------------------------------

    def advance(self, system, dt):
        (y,) = self.buffers(system, 1)
        w = self._workspace(system)
        dev, n, h = system.device, system.particle_count, dt
        system.get_state(y)
        x, v = system.views(y)
        system.deriv_eval(y, system.time)
        implicit = [f for f in system.forces if f.has_jacobian]
        # right-hand side b = h f0 + h^2 df/dx v0
        wp.launch(kernels.scaled_forces, dim=n, inputs=[system.forces_accumulated, system.scalar(h)],
                  outputs=[w["b"]], device=dev)
        for force in implicit:
            force.add_jacobian_product(system, x, v, v, h * h, 0.0, w["b"])
        # block-Jacobi preconditioner: inverse 3x3 diagonal blocks of A = M - h df/dv - h^2 df/dx
        w["diag"].zero_()
        for force in implicit:
            force.add_jacobian_diagonal(system, x, v, -h * h, -h, w["diag"])
        wp.launch(kernels.block_jacobi, dim=n, inputs=[system.mass, system.free, w["diag"]],
                  outputs=[w["pinv"]], device=dev)

        def matvec():  # q = A p = M p - h df/dv p - h^2 df/dx p on the workspace's p, q (S: in the CG update)
            w["launches"]["mass"].launch()
            for force in implicit:
                force.add_jacobian_product(system, x, v, w["p"], -h * h, -h, w["q"])

        self._pcg(system, matvec, w)
        wp.launch(kernels.implicit_update, dim=n, inputs=[w["dv"], system.scalar(h)], outputs=[x, v], device=dev)
        system.set_state(y)

    # --- the modified PCG ----------------------------------------------------------------------

    def _workspace(self, system) -> dict:
        key = (id(system), system.particle_count, system.precision.name)
        if key != self._work_key:
            p, dev, n = system.precision, system.device, system.particle_count
            self._work = {name: wp.zeros(n, dtype=p.vec3, device=dev) for name in ("b", "dv", "r", "z", "p", "q")}
            self._work["diag"] = wp.zeros(n, dtype=p.mat33, device=dev)
            self._work["pinv"] = wp.zeros(n, dtype=p.mat33, device=dev)
            self._work["scal"] = wp.zeros(cg.SCALAR_COUNT, dtype=p.scalar, device=dev)
            self._work["flags"] = wp.zeros(2, dtype=wp.int32, device=dev)
            self._work["slots"] = [self._work["scal"][i : i + 1] for i in range(cg.SCALAR_COUNT)]
            self._work["launches"] = self._record_launches(system, self._work)
            self._work_key = key
        return self._work

    @staticmethod
    def _record_launches(system, w) -> dict:
        """The CG loop's own launches, recorded once (their arguments never change)."""
        dev, n = system.device, system.particle_count
        scal, flags, free, pinv = w["scal"], w["flags"], system.free, w["pinv"]

        def record(kernel, dim, inputs=(), outputs=()):
            return wp.launch(kernel, dim=dim, inputs=list(inputs), outputs=list(outputs), device=dev, record_cmd=True)

        return {
            "mass": record(kernels.mass_product, n, [system.mass, w["p"]], [w["q"]]),
            "alpha": record(cg.cg_alpha, 1, outputs=[scal, flags]),
            "update": record(cg.cg_update, n, [scal, flags, free, pinv, w["p"], w["q"]], [w["dv"], w["r"], w["z"]]),
            "beta": record(cg.cg_beta, 1, outputs=[scal, flags]),
            "direction": record(cg.cg_direction, n, [scal, flags, w["z"]], [w["p"]]),
        }

    def _pcg(self, system, matvec, w) -> None:
        dev, n = system.device, system.particle_count
        free, pinv, b, x, r, z, p, q = system.free, w["pinv"], w["b"], w["dv"], w["r"], w["z"], w["p"], w["q"]
        scal, flags, launches = w["scal"], w["flags"], w["launches"]

        def inner(a, c, index):  # scal[index] = a . c, on the device (a deterministic reduction)
            wp.utils.array_inner(a, c, out=w["slots"][index])

        wp.launch(cg.cg_init, dim=n, inputs=[b, free, pinv], outputs=[x, r, z, p], device=dev)
        inner(r, z, cg.RZ)
        inner(r, r, cg.RR)
        wp.launch(cg.cg_start, dim=1, inputs=[system.scalar(self.tol)], outputs=[scal, flags], device=dev)
        every = self.check_every or (1 if dev.is_cpu else 10)
        done, run = int(flags.numpy()[cg.DONE]), 0
        while not done and run < self.max_iter:
            for _ in range(min(every, self.max_iter - run)):
                matvec()
                inner(p, q, cg.PQ)
                launches["alpha"].launch()      # alpha = r.z / p.Ap
                launches["update"].launch()     # x += alpha p, r -= alpha S q, z = P r
                inner(r, z, cg.RZ_NEW)
                inner(r, r, cg.RR)
                launches["beta"].launch()       # beta = r.z new / old; converged?
                launches["direction"].launch()  # p = z + beta p
            run += every
            done = int(flags.numpy()[cg.DONE])
        iterations, s = int(flags.numpy()[cg.ITER]), scal.numpy()
        residual = math.sqrt(s[cg.RR] / s[cg.RR0]) if s[cg.RR0] > 0.0 else 0.0
        self.last_iterations, self.last_residual = iterations, float(residual)
        self.total_iterations += iterations
        if done != 1:
            self._fail(system, done, iterations, float(residual), r)

    def _fail(self, system, status, iterations, residual, r) -> None:
        rn = np.linalg.norm(np.nan_to_num(r.numpy(), nan=np.inf), axis=1)
        particle = int(np.argmax(rn)) if rn.size else 0
        where = f"step {system.step_count} (t = {system.time:.6g} s)"
        if status == 2:
            why = ("the system matrix stopped being positive definite or finite (p . A p <= 0 or NaN; "
                   "check the state and the forces' Jacobians)")
        else:
            why = f"relative residual {residual:.3g} > tol {self.tol:g} after {iterations} iterations " \
                  f"(max_iter = {self.max_iter})"
        raise ConvergenceError(
            f"implicit-euler: conjugate gradients did not converge at {where}: {why}; largest residual at "
            f"particle {particle}; raise max_iter, loosen tol or reduce dt",
            step=system.step_count, time=system.time, particle=particle, iterations=iterations, residual=residual)
