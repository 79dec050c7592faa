"""Baraff & Witkin's linearized backward Euler, solved matrix-free by the modified PCG (solvers/cg.py)."""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import warp as wp

from .. import validate
from ..errors import InstabilityError, SceneError
from ..fused import generate, term_fields
from ..kernels.solvers import cg as cg_kernels
from ..kernels.modules import made_once
from ..kernels.solvers import implicit as kernels
from ..kernels.solvers.symplectic import kick_drift
from ..kernels.watchdog import NO_BLOWUP
from ..kernels.modules import typed_launch
from .base import FusedStep, Solver
from .cg import PCG, conditional_graphs

__all__ = ["ImplicitEuler", "ConvergenceError", "compose_jacobians", "PRECONDITIONERS"]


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

    by conjugate gradients, matrix-free: the system supplies the Jacobian products and 3x3 diagonal
    blocks (``system.jacobian_product``, ``system.jacobian_diagonal``: Baraff & Witkin's extension
    of Witkin's solver interface) for the block-Jacobi preconditioner. Nailed particles are
    filtered out of the system (the paper's modified PCG, solvers/cg.py). On a linear spring it
    multiplies the phase-space norm sqrt(omega^2 x^2 + v^2) by exactly 1 / sqrt(1 + (omega h)^2)
    per step.

    Forces without a Jacobian (``has_jacobian = False``: user ``Field`` s, ``Attractor``,
    ``Vortex``, ``AngleSprings``) and colliders' contact forces are treated explicitly: they are
    in f0 but not in the matrix, so they keep their own explicit step limits. The colliders'
    response after the step works from the acceleration the step applied, ``dv / h`` plus the
    normal push the contact force took out (``a0 - a``), not from f0 / m alone: with stiff springs
    at a large step f0 / m is far from what the solve applied, and a bounce or a rest computed from
    it throws the cloth off a collider. Springs use the
    compression clamp that keeps the matrix definite, and drop the damping force's x-derivative.

    The solver uses the solver interface (``get_state``, ``set_state``, ``deriv_eval``: f0 = m
    vdot), the documented state layout and views (``system.views``), the Jacobian calls and the
    model arrays ``mass`` and ``free``.

    On the fast path (``system.run``) a step is a few launches: one for f0, b and the
    preconditioner, then the CG loop (per iteration one launch for the product q = A p of every
    force and the mass term together with p . q, two for the vector updates, two one-block
    reductions), then one for the update. The loop runs without host reads (a graph's while node:
    CUDA 12.4+, and Warp's CPU graphs), so the stepper captures many steps in one graph; a solve
    that does not converge stops the run at the next host read with the system at its last good
    state.

    Args:
        tol: Relative residual |b - A dv| / |b| (recursive CG residual) at which the solve stops.
        max_iter: Most CG iterations per step; a solve that has not converged by then raises
            :class:`ConvergenceError` (the state is left at the start of the step).
        check_every: Iterations between convergence checks on the host (``step``, and the fast
            path where CUDA has no conditional graph nodes); None: 1 on the CPU, 10 on CUDA.
        preconditioner: "jacobi" (block Jacobi: the 3x3 diagonal blocks, inside the fused step),
            "multigrid" (a smoothed-aggregation V-cycle over the assembled matrix,
            particledyn/solvers/multigrid.py: CG iterations nearly flat in size and omega_max dt; a
            host-driven loop) or "auto" (multigrid where :func:`multigrid_pays` says it is faster:
            large, stiff steps; else Jacobi).
        refresh_every: Steps between refreshes of the multigrid's coarse operators (their Galerkin
            products of the current matrix); the finest level is the current matrix at every step.

    Attributes:
        last_iterations: CG iterations of the last step (fast path: read from the device on access).
        last_residual: Relative residual reached in the last step.
        total_iterations: CG iterations of all steps so far, on either path.
        most_iterations: The most CG iterations of one step so far, on either path.
    """

    name = "implicit-euler"
    order = 1
    evals_per_step = 1
    stability_limit = math.inf

    def dissipates(self, system) -> list[str]:
        """What the method itself takes from the mechanical energy: an oscillation of frequency
        omega loses a factor 1 / sqrt(1 + (omega h)^2) of its amplitude each step."""
        return ["implicit Euler's numerical damping"]

    #: Whether the multigrid solve runs its CG loop as a graph's while node where the device has them
    #: (:func:`cg.conditional_graphs`); False: the host loop, reading the convergence flag.
    graph_loop = True

    @validate.keywords()
    def __init__(self, *, tol: float = 1e-6, max_iter: int = 1000, check_every: int | None = None,
                 preconditioner: str = "auto", refresh_every: int = 1):
        super().__init__()
        self.preconditioner = preconditioner
        self.refresh_every = refresh_every
        self._mg = None
        self._fine = None
        self._mg_loop = None
        self.tol = tol
        self.max_iter = max_iter
        self.check_every = check_every
        self._last_iterations = 0
        self._last_residual = 0.0
        self._total_iterations = 0
        self._most_iterations = 0
        self._last_fused = None   # the fused step that ran last (its counts are on the device)
        self._unread = {}         # fused steps whose device counts are not folded in yet
        self._work = None

    def __repr__(self) -> str:
        return f"ImplicitEuler(tol={self.tol:g}, max_iter={self.max_iter})"

    # (checked when set, also after construction: the steppers and workspaces made with the earlier values are
    # made again, ``settings`` naming what they were made with)
    @property
    def tol(self) -> float:
        """Relative residual at which the solve stops, in (0, 1)."""
        return self._tol

    @tol.setter
    def tol(self, value) -> None:
        tol = validate.finite(value, f"{self.name}: tol")
        if not 0.0 < tol < 1.0:
            raise SceneError(f"{self.name}: tol must be in (0, 1), got {tol!r}")
        self._tol = tol

    @property
    def max_iter(self) -> int:
        """Most conjugate-gradient iterations a step (>= 1)."""
        return self._max_iter

    @max_iter.setter
    def max_iter(self, value) -> None:
        self._max_iter = validate.count(value, f"{self.name}: max_iter", minimum=1)

    @property
    def check_every(self) -> int | None:
        """Iterations between convergence checks on a GPU (None: the default)."""
        return self._check_every

    @check_every.setter
    def check_every(self, value) -> None:
        self._check_every = None if value is None else validate.count(value, f"{self.name}: check_every", minimum=1)

    @property
    def preconditioner(self) -> str:
        """"auto", "jacobi" or "multigrid"."""
        return self._preconditioner

    @preconditioner.setter
    def preconditioner(self, value) -> None:
        self._preconditioner = _check_preconditioner(value, self.name)

    @property
    def refresh_every(self) -> int:
        """Steps between refreshes of the multigrid's coarse operators (>= 1)."""
        return self._refresh_every

    @refresh_every.setter
    def refresh_every(self, value) -> None:
        self._refresh_every = validate.count(value, f"{self.name}: refresh_every", minimum=1)

    def settings(self) -> tuple:
        """What the solve's steppers and workspaces are made with: one made with other settings is stale."""
        return self.tol, self.max_iter, self.check_every, self.preconditioner, self.refresh_every

    # --- reporting ---------------------------------------------------------------------------------

    @property
    def last_iterations(self) -> int:
        self._read_device()
        return self._last_iterations

    @property
    def last_residual(self) -> float:
        self._read_device()
        return self._last_residual

    @property
    def total_iterations(self) -> int:
        self._read_device()
        return self._total_iterations

    @property
    def most_iterations(self) -> int:
        self._read_device()
        return self._most_iterations

    @property
    def multigrid_setup_seconds(self) -> float | None:
        """Wall time of the last multigrid hierarchy's set-up [s] (the host's aggregation and the
        device's first refresh: part of the first step's time), None where no hierarchy was built."""
        return None if self._mg is None else self._mg.setup_seconds

    def _read_device(self) -> None:
        unread, self._unread = self._unread, {}
        for fused in unread.values():
            total, iterations, residual, most = fused.counts()
            self._total_iterations += total - fused.counted
            self._most_iterations = max(self._most_iterations, most)
            fused.counted = total
            if fused is self._last_fused:
                self._last_iterations, self._last_residual = iterations, residual

    def _ran_fused(self, fused) -> None:
        """A fused step's run ended (the stepper's host read): its counts are read on demand."""
        self._unread[id(fused)] = fused
        self._last_fused = fused

    # --- step (the reference path) ------------------------------------------------------------------

    def uses_multigrid(self, system, dt: float) -> bool:
        """Whether a step of ``dt`` on ``system`` runs the multigrid-preconditioned solve."""
        if self.preconditioner == "jacobi":
            return False
        from .multigrid import multigrid_pays

        if self.preconditioner == "auto" and not multigrid_pays(system, dt):
            return False
        from ..assembly import SystemMatrix

        if SystemMatrix.couplings(system) is None:
            if self.preconditioner == "multigrid":
                raise SceneError(f"{self.name}: preconditioner 'multigrid' needs every force with a Jacobian to "
                                 "give its couplings (Force.jacobian_couplings); use 'jacobi'")
            return False
        return True

    def check_tol(self, precision) -> None:
        """Refuses a tol below the precision's machine epsilon: a relative residual the solve's arithmetic
        cannot reach (tol = 1e-30 in float32 ran to max_iter at every step, and the error advised raising
        max_iter)."""
        if self.tol < precision.eps:
            raise SceneError(f"{self.name}: tol = {self.tol:g} is below {precision.name}'s machine epsilon "
                             f"({precision.eps:.3g}): a relative residual its arithmetic cannot reach; use tol >= "
                             f"{precision.eps:.2g}" + (" or precision float64" if precision.name == "float32" else ""))

    def advance(self, system, dt):
        self.check_tol(system.precision)
        multigrid = self.uses_multigrid(system, dt)
        (y,) = self.buffers(system, 1)
        pcg, _ = self._workspace(system)
        dev, n, h = system.device, system.particle_count, dt
        system.get_state(y)
        x, v = system.views(y)
        _, a = system.views(system.deriv_eval(y, system.time))   # f0 / m at the start of the step
        # right-hand side b = h M a + h^2 df/dx v0
        typed_launch(kernels.mass_product, dim=n, inputs=[system.mass, a, system.scalar(h)], outputs=[pcg.b],
                  device=dev)
        system.jacobian_product(y, v, h * h, 0.0, pcg.b)
        self.solve(system, y, h, multigrid)
        start = system.step_start
        if start is not None:  # the colliders respond from the acceleration this step applied
            typed_launch(kernels.response_acceleration, dim=n, inputs=[a, pcg.dv, system.scalar(h)], outputs=[start[2]],
                      device=dev)
        # v1 = v0 + dv;  x1 = x0 + h v1   (nailed particles: dv = 0, v0 = 0)
        typed_launch(kick_drift, dim=n, inputs=[pcg.dv, system.scalar(1.0), system.scalar(h)], outputs=[x, v],
                     device=dev)
        system.set_state(y)

    def solve(self, system, y: wp.array, h: float, multigrid: bool) -> None:
        """Solves (M - h df/dv - h^2 df/dx) dv = b at the state ``y`` for the free particles, b in the
        workspace's ``b``, dv into its ``dv`` (the PCG's: ``self._workspace(system)[0]``), with the
        block-Jacobi or the multigrid preconditioner; raises :class:`ConvergenceError` if it does not
        converge. The iteration counts are recorded."""
        pcg, diag = self._workspace(system)
        dev, n = system.device, system.particle_count
        if multigrid:
            self._solve_multigrid(system, y, h, pcg)
        else:
            # block-Jacobi preconditioner: inverse 3x3 diagonal blocks of A = M - h df/dv - h^2 df/dx
            diag.zero_()
            system.jacobian_diagonal(y, -h * h, -h, diag)
            typed_launch(kernels.block_jacobi, dim=n, inputs=[system.mass, system.free, diag], outputs=[pcg.pinv],
                      device=dev)

            def product():  # q = S A p = S (M p - h df/dv p - h^2 df/dx p), and the partial sums of p . q
                typed_launch(kernels.mass_product, dim=n, inputs=[system.mass, pcg.p, system.scalar(1.0)], outputs=[pcg.q],
                             device=dev)
                system.jacobian_product(y, pcg.p, -h * h, -h, pcg.q)
                pcg.dot_launch()

            pcg.init_launch()
            pcg.start_launch()()
            pcg.run_host(pcg.iteration([product]), self.check_every or (1 if dev.is_cpu else 10))
        status, iterations, residual = pcg.result()
        self._read_device()
        self._last_fused = None
        self._last_iterations, self._last_residual = iterations, residual
        self._total_iterations += iterations
        self._most_iterations = max(self._most_iterations, iterations)
        if status != cg_kernels.CONVERGED:
            raise self.convergence_error(system, pcg, status, iterations, residual)

    def _workspace(self, system) -> tuple[PCG, wp.array]:
        w = self._work
        if w is None or w[0]() is not system or w[1] != (system.particle_count, system.precision.name, self.settings()):
            p, n = system.precision, system.particle_count
            pcg = PCG(n, system.device, p, free=system.free, tol=self.tol, max_iter=self.max_iter)
            diag = wp.zeros(n, dtype=p.mat33, device=system.device)
            w = self._work = (weakref.ref(system), (n, p.name, self.settings()), pcg, diag)
        return w[2], w[3]

    def _solve_multigrid(self, system, y, h, pcg):
        """The PCG with the multigrid preconditioner: the matrix assembled at ``y``
        (``system.system_matrix``: the coarse levels' Galerkin products read it), z = B r by a V-cycle
        whose finest level is matrix-free, q = S A p by the system's matrix-free product (the fused
        step's; the assembled matrix's where the forces have no fused Jacobian terms)."""
        from .multigrid import hierarchy

        dev, n, s = system.device, system.particle_count, system.scalar
        matrix = system.system_matrix(y, -h * h, -h)
        self._mg = mg = hierarchy(self._mg, system, matrix, self.refresh_every, system.views(y)[0])
        first_direction, dot_rz, matrix_product = mg.cg_kernels(system.precision, dev.is_cpu)
        fine = self._fine_level(system)
        mg.fine = fine
        pcg.pinv.zero_()  # the PCG's own preconditioner off: z = 0, replaced by the V-cycle's z = B r
        if fine is not None:
            fine.bind(y, -h * h, -h)
        vcycle = mg.recorded(pcg.r, pcg.z)  # z = B r: the V-cycle's launches, recorded
        key = (id(mg), id(pcg), id(matrix), None if fine is None else (id(fine), fine.version), float(h))
        got = self._mg_loop
        if got is None or got[0] != key or got[1] is not vcycle:
            rz = pcg.record(dot_rz, [n, pcg.flags, pcg.r, pcg.z, pcg.rz_part])
            if fine is not None:  # q = S A p matrix-free, and the partial sums of p . q
                kernel = fine.product
                product = [*fine.scatter_launches(pcg.p, pcg.flags[cg_kernels.DONE:], cg_kernels.RUNNING),
                           pcg.record(kernel, [system.mass, system.free, fine.jac.value, n, pcg.flags, fine.x,
                                               fine.v, pcg.p, s(-h * h), s(-h), pcg.q, pcg.pq_part])]
            else:  # q = S A p by the assembled matrix (the matrix-free product's, to rounding)
                A = matrix.matrix
                product = [pcg.record(matrix_product, [n, pcg.flags, A.offsets, A.columns, A.values, system.free,
                                                       pcg.p, pcg.q, pcg.pq_part])]
            first = pcg.record(first_direction, [n, pcg.r, pcg.z, pcg.p, pcg.rz_part])
            body = [*product, pcg.alpha_launch, pcg.update_launch, *vcycle, rz, pcg.beta_launch,
                    pcg.direction_launch]
            every = self.check_every or (1 if dev.is_cpu else 4)
            # (on the CPU the rigid-body modes' V-cycle runs the host loop: a second system's CPU graph of
            # it did not converge and corrupted the heap in this Warp; CUDA graphs are not affected)
            graph = self.graph_loop and conditional_graphs(dev) and not (dev.is_cpu and mg.rigid)
            # the loop as a graph's while node where the device has them (no host reads), else the host's
            loop = pcg.loop(body, every=every) if graph else (lambda: pcg.run_host(body, every))
            got = self._mg_loop = (key, vcycle, first, loop, body)
        _, vcycle, first, loop, _ = got
        pcg.init_launch()
        for launch in vcycle:
            launch()
        first()
        pcg.start_launch()()
        loop()

    def _fine_level(self, system, mode: str | None = None):
        """The multigrid's matrix-free finest level (:class:`multigrid.FineLevel`) of ``system``, made
        once per system and parameters; None (the assembled matrix at the finest level) where the
        forces have no fused Jacobian terms or the finest level is assembled (``mode``, default
        :func:`multigrid.planned_fine_level`: "assembled" on the CPU)."""
        from ..fused import NotFusable
        from ..kernels import fused as fused_kernels
        from .multigrid import FineLevel, planned_fine_level

        if (mode or planned_fine_level(system)) == "assembled":
            return None

        key = (getattr(system, "model_version", 0), getattr(system, "_nail_version", 0),
               getattr(system, "_param_version", 0), system.precision.name)
        got = self._fine
        if got is not None and got[0]() is system and got[1] == key:
            return got[2]
        fine = None
        try:
            jac = compose_jacobians(system)
            if jac is not None:
                ev = fused_kernels.evaluation(system.composition(), system.precision, system.device.is_cpu)
                fine = FineLevel(system, ev, jac)
        except NotFusable:
            fine = None
        self._fine = (weakref.ref(system), key, fine)
        return fine

    def convergence_error(self, system, pcg: PCG, status: int, iterations: int, residual: float):
        """The :class:`ConvergenceError` of a solve that stopped with ``status`` at the system's
        current step (the step that was not taken)."""
        particle = pcg.largest_residual()
        where = f"step {system.step_count} (t = {system.time:.6g} s)"
        if status == cg_kernels.BROKE_DOWN:
            why = ("the system matrix stopped being positive definite or finite (p . A p <= 0 or NaN; "
                   "check the state and the forces' Jacobians)")
        else:
            why = (f"relative residual {residual:.3g} > tol {self.tol:g} after {iterations} iterations "
                   f"(max_iter = {self.max_iter})")
        return ConvergenceError(
            f"{self.name}: conjugate gradients did not converge at {where}: {why}; largest residual at "
            f"particle {particle}; raise max_iter, loosen tol or reduce dt",
            step=system.step_count, time=system.time, particle=particle, iterations=iterations, residual=residual)

    # --- the fast path -------------------------------------------------------------------------------

    def fused_step(self, stepper):
        self.check_tol(stepper.system.precision)
        if self.uses_multigrid(stepper.system, stepper.dt):  # the host-driven multigrid solve: the reference step
            return None
        jac = compose_jacobians(stepper.system)
        if jac is None:  # a force with a Jacobian but no Jacobian terms: the reference step
            return None
        return _FusedImplicitEuler(stepper, self, jac)


#: The implicit solve's preconditioners (``ImplicitEuler(preconditioner=...)``, CLI ``--preconditioner``).
PRECONDITIONERS = ("auto", "multigrid", "jacobi")


def _check_preconditioner(name, solver: str = "implicit-euler") -> str:
    if not isinstance(name, str) or name.strip().lower() not in PRECONDITIONERS:
        raise SceneError(f"{solver}: preconditioner must be one of {', '.join(PRECONDITIONERS)}, got {name!r}")
    return name.strip().lower()


class _FusedImplicitEuler(FusedStep):
    """The fast path of :class:`ImplicitEuler` (kernels/solvers/implicit.py, kernels/solvers/cg.py):

    ``prepare`` (f0, b, P, the first residual), ``start``, the CG loop (each iteration: the fused
    product, alpha, update, beta, direction), ``finish`` (the update, colliders, watchdog). The
    same functions as the reference step, so the same bits on the CPU.

    Attributes:
        capturable: Whether the stepper may capture the steps in a graph (the CG loop needs graphs
            with while nodes: CUDA 12.4+, or Warp's CPU graphs).
        counted: Total iterations already folded into the solver's ``total_iterations``.
    """

    def __init__(self, stepper, solver: ImplicitEuler, jac):
        self.stepper, self.solver, self.jac = stepper, solver, jac
        system, ev = stepper.system, stepper.evaluation
        p, dev, n = stepper.precision, stepper.device, system.particle_count
        self.pcg = PCG(n, dev, p, free=system.free, tol=solver.tol, max_iter=solver.max_iter)
        k = self.pcg.k
        self.prepare = _cached(kernels.make_implicit_prepare, ev, jac, k)
        self.product = _cached(kernels.make_implicit_product, ev, jac, k)
        self.finish = _cached(kernels.make_implicit_finish, ev)
        self.scatter = _cached(kernels.make_jacobian_scatter, ev, jac) if jac.scatter_count else None
        self.a0 = wp.zeros(n if ev.has_respond else 1, dtype=p.vec3, device=dev)
        self.total = wp.zeros(2, dtype=wp.int64, device=dev)  # iterations: the sum over the steps, the most in one
        self.counted = 0
        self.capturable = conditional_graphs(dev)
        self._start = self.pcg.start_launch(stepper.flag)

    def launches(self, src, dst, first: bool) -> list:
        st, pcg, system = self.stepper, self.pcg, self.stepper.system
        s, h, n = st.precision.scalar, st.dt, system.particle_count
        prepare = pcg.record(self.prepare, [*st.common(), self.jac.value, n, src.x, src.v, src.clock, st.ext, s(h),
                                            s(h * h), st.acc, st.flag, self.a0, pcg.pinv, pcg.dv, pcg.r, pcg.z,
                                            pcg.p, pcg.rz_part, pcg.rr_part])
        product = pcg.record(self.product, [system.mass, system.free, self.jac.value, n, pcg.flags, src.x, src.v,
                                            pcg.p, s(-h * h), s(-h), pcg.q, pcg.pq_part])
        # the scatter terms' passes (CPU): h^2 df/dx v0 before prepare, A p before each product
        rhs = self._scatter(src, src.v, s(h * h), s(0.0), st.flag, NO_BLOWUP)
        matrix = self._scatter(src, pcg.p, s(-h * h), s(-h), pcg.flags[cg_kernels.DONE:], cg_kernels.RUNNING)
        loop = pcg.loop(pcg.iteration([*matrix, product]), every=self.solver.check_every or 10)
        finish = st.record(self.finish, [*st.common(), src.x, src.v, src.clock, self.a0, pcg.dv, pcg.flags, s(h),
                                         wp.float64(h), st.limit, self.total, st.flag, dst.x, dst.v, dst.clock])
        return [*st.before_evaluation(src.x, src.v, src.clock, 0.0), *rhs, prepare, self._start, loop, finish]

    def _scatter(self, src, p, kx, kv, guard, go) -> list:
        """The launches of the Jacobian scatter terms' pass (zero the accumulators, then every
        element), doing nothing unless guard[0] == go; none without scatter terms."""
        if self.scatter is None:
            return []
        launch = wp.launch(self.scatter, dim=self.jac.scatter_count, inputs=[self.jac.value, guard, go, src.x, src.v,
                                                                             p, kx, kv],
                           device=self.stepper.device, record_cmd=True).launch
        return [acc.zero_ for acc in self.jac.accumulators] + [launch]

    # --- the stepper's host reads --------------------------------------------------------------------

    def synced(self) -> None:
        """Called by the stepper after each run: the iteration counts are read when asked for."""
        self.solver._ran_fused(self)

    def counts(self) -> tuple[int, int, float, int]:
        """(total iterations, last step's iterations, last step's relative residual, the most iterations of
        one step), from the device."""
        _, iterations, residual = self.pcg.result()
        total = self.total.numpy()
        return int(total[0]), iterations, residual, int(total[1])

    def failure(self) -> ConvergenceError | None:
        """Called by the stepper when its watchdog flag was raised, with the system restored to the last
        good state: the ConvergenceError if the flagged step's solve failed, else None (a blow-up)."""
        status, iterations, residual = self.pcg.result()
        if status == cg_kernels.CONVERGED:
            return None
        return self.solver.convergence_error(self.stepper.system, self.pcg, status, iterations, residual)


def _cached(factory, ev, *parts):
    """``factory(ev, *parts)``, made once per (factory, generated code, precision, device kind) in the
    open group of kernels (kernels/modules.py: the stepper's, one module per scene and solver)."""
    key = (factory.__qualname__, ev.key, tuple(getattr(x, "key", None) or id(x) for x in parts))
    return made_once(key, lambda: factory(ev, *parts))


# --- the Jacobians of a force set, composed into generated functions (for the fused kernels) ---------

#: The state arguments that the generated code passes to each kind of Jacobian term.
_JACOBIAN_ARGS = {"jacobian_product": "i, x, v, p, xi, vi, pi, kx, kv", "jacobian_diagonal": "i, x, v, xi, vi, kx, kv",
                  "jacobian_scatter": "e, x, v, p, kx, kv",
                  "jacobian_product_diagonal": "i, x, v, p, xi, vi, pi, kx, kv, dkx, dkv"}


@dataclass
class JacobianComposition:
    """The generated Jacobian code of one system's force set (see :func:`compose_jacobians`).

    Attributes:
        struct: The Warp struct type holding every term's parameters; ``value`` this system's.
        product: ``@wp.func (J, i, x, v, p, xi, vi, pi, kx, kv, q0) -> vec3``: q0 plus particle i's
            row of (kx df/dx + kv df/dv) p, the forces' terms added in force order.
        diagonal: ``@wp.func (J, i, x, v, xi, vi, kx, kv, d0) -> mat33``: d0 plus particle i's 3x3
            diagonal block of (kx df/dx + kv df/dv).
        product_diagonal: ``@wp.func (J, i, x, v, p, xi, vi, pi, kx, kv, q0, dkx, dkv, d0) -> (vec3,
            mat33)``: ``product`` and (with dkx, dkv) ``diagonal`` at once, the same bits; a force's
            ``"jacobian_product_diagonal"`` term, where it has one, computes its share of both in
            one walk.
        scatter: ``@wp.func (J, e, x, v, p, kx, kv)``: element e of every scatter term adds its
            products into the term's accumulator (``accumulators``, zeroed before each pass over the
            ``scatter_count`` elements), which ``product`` then adds in the term's place.
        mat33: The precision's matrix type.
        key: Identifies the generated code (equal keys share compiled kernels).
        source: The generated source (for reading and debugging).
    """

    struct: type
    value: object
    product: object
    diagonal: object
    product_diagonal: object
    scatter: object
    scatter_count: int
    accumulators: list
    mat33: type
    key: str
    source: str


def compose_jacobians(system, *, parts: list | None = None, fields=None, world: bool = False,
                      accumulator_shape=None) -> JacobianComposition | None:
    """Generates (or reuses) the Jacobian functions of ``system``'s forces from their terms
    (``system.jacobian_terms()``), or None if a force with a Jacobian has no terms. The generated
    functions add the terms in force order, as ``system.jacobian_product`` / ``jacobian_diagonal``
    add the forces' reference kernels, so both paths compute the same bits.

    A batch of worlds (particledyn/batch.py) passes ``parts`` (the (force, term) pairs), ``fields``
    (``fields(k, force, term, types) -> (field lines, values, call arguments)``: a varied parameter
    read by its world's row), ``world=True`` (each function takes the world index ``w`` after the
    struct; a scatter term's accumulator is a row per world, shape ``accumulator_shape``)."""
    if parts is None:
        terms = system.jacobian_terms()
        if terms is None:
            return None
        parts = [(None, t) for t in terms]
    terms = [t for _, t in parts]
    if fields is None:
        def fields(k, part, term, types):
            return term_fields(k, term, types, "J")
    p = system.precision
    w_arg, acc_row = ("w: int, ", "[w]") if world else ("", "")
    types: dict = {"vec3": p.vec3, "scalar": p.scalar, "mat33": p.mat33}
    funcs, lines, values, accumulators = {}, [], [], []
    calls = {kind: [] for kind in _JACOBIAN_ARGS}
    both = [None] * len(terms)  # per term: its line in product_diagonal (None: replaced by a combined term)
    scatter_count = 0
    term_args = {}
    for k, term in enumerate(terms):
        if term.kind not in _JACOBIAN_ARGS:
            raise ValueError(f"Jacobian term {term.func} has kind {term.kind!r} (expected one of {list(_JACOBIAN_ARGS)})")
        funcs[f"term{k}"] = term.func
        if term.kind == "jacobian_product_diagonal":
            # stands for the product and diagonal terms just before it (same force), with their parameters
            if k < 2 or (terms[k - 2].kind, terms[k - 1].kind) != ("jacobian_product", "jacobian_diagonal"):
                raise ValueError(f"Jacobian term {term.func}: a jacobian_product_diagonal term must follow its "
                                 "force's jacobian_product and jacobian_diagonal terms")
            call = f"term{k}({', '.join(term_args[k - 2] + [_JACOBIAN_ARGS[term.kind]])})"
            both[k - 2] = both[k - 1] = None
            both[k] = f"    qk, dk = {call}\n    q = q + qk\n    d = d + dk\n"
            continue
        f_lines, f_values, args = fields(k, parts[k][0], term, types)
        term_args[k] = args
        lines += f_lines
        values += f_values
        call = f"term{k}({', '.join(args + [_JACOBIAN_ARGS[term.kind]])}"
        if term.kind == "jacobian_scatter":  # its products land in an accumulator, added in its place
            acc = wp.zeros(accumulator_shape or system.particle_count, dtype=p.vec3, device=system.device)
            accumulators.append(acc)
            dims = ", ndim=2" if world else ""
            lines += [f"    t{k}_count: int", f"    t{k}_acc: wp.array(dtype=vec3{dims})"]
            values += [(f"t{k}_count", int(term.count)), (f"t{k}_acc", acc)]
            scatter_count = max(scatter_count, int(term.count))
            calls["jacobian_scatter"].append(f"    if e < J.t{k}_count:\n        {call}, J.t{k}_acc{acc_row})\n")
            calls["jacobian_product"].append(f"    out = out + J.t{k}_acc{acc_row}[i]\n")
            both[k] = f"    q = q + J.t{k}_acc{acc_row}[i]\n"
        else:
            calls[term.kind].append(f"    out = out + {call})\n")
            if term.kind == "jacobian_product":
                both[k] = f"    q = q + {call})\n"
            else:  # the diagonal's coefficients are dkx, dkv there
                both[k] = f"    d = d + term{k}({', '.join(args + ['i, x, v, xi, vi, dkx, dkv'])})\n"
    arrays = "x: wp.array(dtype=vec3), v: wp.array(dtype=vec3)"
    source = (
        f"@wp.struct\nclass Jacobians:\n{chr(10).join(lines) or '    unused: int'}\n\n\n"
        f"@wp.func\ndef jacobian_product(J: Jacobians, {w_arg}i: int, {arrays}, p: wp.array(dtype=vec3), xi: vec3, vi: vec3,"
        f" pi: vec3, kx: scalar, kv: scalar, q0: vec3):\n    out = q0\n{''.join(calls['jacobian_product'])}"
        f"    return out\n\n\n"
        f"@wp.func\ndef jacobian_diagonal(J: Jacobians, {w_arg}i: int, {arrays}, xi: vec3, vi: vec3, kx: scalar, kv: scalar,"
        f" d0: mat33):\n    out = d0\n{''.join(calls['jacobian_diagonal'])}    return out\n\n\n"
        f"@wp.func\ndef jacobian_scatter(J: Jacobians, {w_arg}e: int, {arrays}, p: wp.array(dtype=vec3), kx: scalar,"
        f" kv: scalar):\n{''.join(calls['jacobian_scatter'])}    return 0\n\n\n"
        f"@wp.func\ndef jacobian_product_diagonal(J: Jacobians, {w_arg}i: int, {arrays}, p: wp.array(dtype=vec3), xi: vec3,"
        f" vi: vec3, pi: vec3, kx: scalar, kv: scalar, q0: vec3, dkx: scalar, dkv: scalar, d0: mat33):\n"
        f"    q = q0\n    d = d0\n{''.join(line for line in both if line)}    return q, d\n"
    )
    digest, struct, product, diagonal, scatter, product_diagonal = generate(
        source, ("Jacobians", "jacobian_product", "jacobian_diagonal", "jacobian_scatter", "jacobian_product_diagonal"),
        funcs, types, "jacobians-batch" if world else "jacobians")
    value = struct()
    for name, v in values:
        setattr(value, name, v)
    return JacobianComposition(struct=struct, value=value, product=product, diagonal=diagonal,
                               product_diagonal=product_diagonal, scatter=scatter,
                               scatter_count=scatter_count, accumulators=accumulators, mat33=p.mat33, key=digest,
                               source=source)
