"""Implicit Euler for a batch of worlds (pd.Batch): the block-Jacobi PCG per world, in one launch per
phase for all worlds (kernels/batch_implicit.py).

Each world solves its own system (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0) with its own
alpha, beta, iteration count and convergence test, as the solo fused step (solvers/implicit.py) on
the same scene alone, with the same reductions in the same order: world w's bits are the solo
run's. The loop runs while any world's solve runs (a graph's while node where the device has them,
else the host's reads); a converged world's kernels do nothing. A world whose solve does not
converge (``max_iter``, or a matrix that stops being definite) is frozen at its last good state and
reported (its ConvergenceError from :meth:`particledyn.Batch.failure`); the others go on.

The multigrid preconditioner is not batched: ``preconditioner="auto"`` runs block Jacobi in a
batch, ``"multigrid"`` is a SceneError.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import validate
from .errors import SceneError
from .fused import row_fields
from .kernels import batch_implicit as kernels
from .kernels.modules import made_once, one_module
from .kernels.solvers import cg as cg_kernels
from .solvers.cg import PCG, conditional_graphs

__all__ = ["BatchImplicit", "compose_batch_jacobians"]


def compose_batch_jacobians(shard):
    """The batched Jacobian code of ``shard``'s template (solvers/implicit.py's compose_jacobians
    with the world index, varied parameters read by their world's row), or None if a force with a
    Jacobian has no terms."""
    from .solvers.implicit import compose_jacobians

    system = shard.template
    parts = []
    for force in system.forces:
        if force.has_jacobian:
            got = force.jacobian_terms(system)
            if got is None:
                return None
            parts += [(force, t) for t in got]

    def fields(k, part, term, types):
        return row_fields(k, part, term, types, "J", lambda part, prm: shard._rows.get((id(part), prm.name)))

    return compose_jacobians(system, parts=parts, fields=fields, world=True,
                             accumulator_shape=(shard.world_count, shard.particle_count))


class _BatchLoop:
    """The PCG's loop machinery (solvers/cg.py's PCG.loop and run_host) over the batch's condition."""

    iterations_per_pass = PCG.iterations_per_pass
    loop = PCG.loop
    run_host = PCG.run_host

    def __init__(self, device, cond):
        self.device, self.cond, self.cpu, self._graphs = device, cond, device.is_cpu, {}


class BatchImplicit:
    """The workspace and launches of implicit Euler steps of one shard's worlds.

    Args:
        shard: The shard (particledyn.batch.Shard).
        solver: The :class:`particledyn.ImplicitEuler` (tol, max_iter, check_every).

    Attributes:
        capturable: Whether the steps may be captured in graphs (the loop needs while nodes).
        total: CG iterations of each world's steps so far, int64 [worlds] on the device.
    """

    def __init__(self, shard, solver):
        if solver.preconditioner == "multigrid":
            raise SceneError("pd.Batch: implicit-euler's multigrid preconditioner is not batched (one hierarchy "
                             "per world); use preconditioner='jacobi' (or 'auto', which runs block Jacobi in a batch)")
        self.jac = compose_batch_jacobians(shard)
        if self.jac is None:
            raise SceneError("pd.Batch: implicit-euler needs the Jacobian terms of every force with a Jacobian "
                             "(a force here has none)")
        solver.check_tol(shard.precision)
        self.shard, self.tol, self.max_iter = shard, float(solver.tol), int(solver.max_iter)
        self.check_every = solver.check_every
        p, dev, W, n = shard.precision, shard.device, shard.world_count, shard.particle_count
        ev = shard.evaluation
        self.k = k = cg_kernels.pcg_kernels(p, dev.is_cpu)
        self.kernels = _cached(ev, self.jac, k)
        self.block = k.block
        blocks = max(1, -(-n // k.block))
        self.threads = blocks * k.block
        validate.world_counts(f"implicit-euler over {W:,} worlds of {n:,} particles (threads of {k.block})", W,
                              self.threads)  # (its flat thread g = w T + t, T: the particles rounded up to blocks)
        vec3 = p.vec3
        for name in ("dv", "r", "z", "p", "q"):
            setattr(self, name, wp.zeros((W, n), dtype=vec3, device=dev))
        self.pinv = wp.zeros((W, n), dtype=p.sym33, device=dev)
        self.parts = {name: wp.zeros(W * blocks, dtype=p.scalar, device=dev) for name in ("rz", "rr", "pq")}
        self.rows = {name: wp.array(ptr=a.ptr, dtype=p.scalar, shape=(W, blocks), device=dev, copy=False)
                     for name, a in self.parts.items()}
        self.scal = wp.zeros((W, cg_kernels.SCALAR_COUNT), dtype=p.scalar, device=dev)
        flags = np.zeros((W, cg_kernels.FLAG_COUNT), dtype=np.int32)
        flags[:, cg_kernels.DONE] = cg_kernels.CONVERGED  # (a world frozen before its first solve stays out)
        self.flags = wp.array(flags, dtype=wp.int32, device=dev)
        self.cond = wp.zeros(1, dtype=wp.int32, device=dev)
        self.a0 = wp.zeros((W, n if ev.has_respond else 1), dtype=vec3, device=dev)
        self.total = wp.zeros(W, dtype=wp.int64, device=dev)
        self.capturable = conditional_graphs(dev)
        self._loop = _BatchLoop(dev, self.cond)

    def _record(self, kernel, dim, inputs, block_dim=None) -> callable:
        kw = {} if block_dim is None else {"block_dim": block_dim}
        return wp.launch(kernel, dim=dim, inputs=inputs, device=self.shard.device, record_cmd=True, **kw).launch

    def launches(self, dt, src: int, dst: int) -> list:
        """One step's launches for every world from buffer ``src`` into ``dst`` (dt None: each world's)."""
        sh, K, p = self.shard, self.kernels, self.shard.precision
        s, W, n, T, R = p.scalar, sh.world_count, sh.particle_count, self.threads, self.k.reduce_block
        x, v, clock = sh._x[src], sh._v[src], sh._clock[src]
        h = 0.0 if dt is None else float(dt)
        dts = sh.vary.get("dt", np.zeros(1))
        hh_w = sh._per_world("implicit_hh", dts * dts, p.scalar)
        neg_hh_w = sh._per_world("implicit_neg_hh", -(dts * dts), p.scalar)
        neg_h_w = sh._per_world("implicit_neg_h", -dts, p.scalar)
        zero_w = sh._per_world("implicit_zero", np.zeros(len(dts)), p.scalar)
        jv, rows, parts = self.jac.value, self.rows, self.parts
        flat = W * T
        block = self.block
        out = list(sh._scatters(x, v, clock, 0.0, sh._per_world("zero", np.zeros(len(dts)), wp.float64)))
        out += self._scatter(x, v, v, sh.flag, 0, kernels.NO_BLOWUP, s(h * h), s(0.0), hh_w, zero_w)
        out.append(self._record(K["prepare"], flat, [
            sh.comp.value, sh.mass, sh.inv_mass, sh.template.free, jv, n, T, x, v, clock, s(h), s(h * h), sh.h_world,
            hh_w, sh.acc, sh.flag, self.cond, self.a0, self.pinv, self.dv, self.r, self.z, self.p, parts["rz"],
            parts["rr"]], block))
        out.append(self._record(K["start"], W * R, [s(self.tol), sh.flag, rows["rz"], rows["rr"], self.scal,
                                                    self.flags, self.cond], R))
        matrix = self._scatter(x, v, self.p, self.flags, cg_kernels.DONE, cg_kernels.RUNNING, s(-h * h), s(-h),
                               neg_hh_w, neg_h_w)
        body = [*matrix,
                self._record(K["product"], flat, [sh.mass, sh.template.free, jv, n, T, self.flags, x, v, self.p,
                                                  s(-h * h), s(-h), neg_hh_w, neg_h_w, self.q, parts["pq"]], block),
                self._record(K["alpha"], W * R, [rows["pq"], self.scal, self.flags, self.cond], R),
                self._record(K["update"], flat, [n, T, self.scal, self.flags, self.pinv, self.q, self.r, self.z,
                                                 parts["rz"], parts["rr"]], block),
                self._record(K["beta"], W * R, [self.max_iter, rows["rz"], rows["rr"], self.scal, self.flags,
                                                self.cond], R),
                self._record(K["direction"], (W, n), [n, self.scal, self.flags, self.z, self.dv, self.p])]
        every = self.check_every or 10
        out.append(self._loop.loop(body, every=every) if self.capturable
                   else (lambda: self._loop.run_host(body, 1 if sh.cpu else every)))
        out.append(self._record(K["finish"], (W, n), [
            sh.comp.value, sh.template.free, x, v, clock, self.a0, self.dv, self.flags, s(h), wp.float64(h),
            sh.h_world, sh.dt_world, s(sh.template.blowup_limit), self.total, sh.flag, sh._x[dst], sh._v[dst],
            sh._clock[dst]]))
        return out

    def _scatter(self, x, v, p, guard, column: int, go: int, kx, kv, kx_w, kv_w) -> list:
        """The Jacobian scatter terms' pass (CPU): the accumulators zeroed, then every element of every
        world whose guard[w, column] == go; none without scatter terms."""
        if not self.jac.scatter_count:
            return []
        sh = self.shard
        launch = self._record(self.kernels["scatter"], sh.world_count,
                              [self.jac.value, self.jac.scatter_count, guard, column, go, x, v, p, kx, kv, kx_w, kv_w])
        return [acc.zero_ for acc in self.jac.accumulators] + [launch]

    # --- results -------------------------------------------------------------------------------------

    def status(self, worlds) -> list:
        """(status, iterations, relative residual) of the last solve of each world in ``worlds``."""
        flags, scal = self.flags.numpy(), self.scal.numpy()
        out = []
        for w in worlds:
            rr, rr0 = float(scal[w, cg_kernels.RR]), float(scal[w, cg_kernels.RR0])
            residual = math.sqrt(rr / rr0) if rr0 > 0.0 and rr >= 0.0 else (0.0 if rr0 == 0.0 else math.nan)
            out.append((int(flags[w, cg_kernels.DONE]), int(flags[w, cg_kernels.ITER]), residual))
        return out

    def largest_residual(self, w: int) -> int:
        """World w's particle with the largest residual |r_i| (NaN counts as largest)."""
        r = self.r.numpy()[w].astype(np.float64)
        rn = np.linalg.norm(np.nan_to_num(r, nan=np.inf), axis=1)
        return int(np.argmax(rn)) if rn.size else 0


def _cached(ev, jac, pcg):
    """The batch's implicit kernels, made once per (generated code, Jacobians, block), in one module."""
    key = (ev.key, jac.key, pcg.block)
    with one_module("batch_implicit", key):
        return made_once(key, lambda: kernels.make_batch_implicit_kernels(ev, jac, pcg))
