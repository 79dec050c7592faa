"""Baraff & Witkin's modified PCG, the driver of kernels/solvers/cg.py (which holds the iteration).

Solves S A S dv = S b for the free particles (the filter S zeroes the nailed rows), A symmetric and
positive definite on the free subspace, given matrix-free by the caller as launches that write
q = S A p into ``pcg.q`` and the partial sums of p . q into ``pcg.pq_part`` (or q = A p, then
``dot_launch``, which filters it).
Every scalar lives on the device, so the loop needs no host read:

- where graphs have while nodes (CUDA 12.4+; Warp's CPU graphs, which replay in C++), the loop
  is a graph's while node: inside the stepper's capture of many steps it becomes part of that
  graph, outside one it is its own small graph, captured once and launched (:meth:`PCG.loop`);
- otherwise the host loops, reading ``cond`` every few iterations; iterations after convergence
  do nothing, so the batch size does not change a bit of the result.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..kernels.solvers import cg as kernels
from ..kernels.watchdog import NO_BLOWUP

__all__ = ["PCG", "conditional_graphs"]


_while_graphs: dict = {}


def conditional_graphs(device) -> bool:
    """Whether graphs with a while node (a loop without host reads) work on ``device``: on CUDA, the
    driver and toolkit support conditional nodes (12.4+); on the CPU, this Warp captures a while loop
    into a CPU graph (tried once: a loop that must run three times)."""
    device = wp.get_device(device)
    if device.is_cuda:
        return wp.is_conditional_graph_supported()
    got = _while_graphs.get(device.alias)
    if got is None:
        got = _while_graphs[device.alias] = _cpu_while_graph_works(device)
    return got


def _cpu_while_graph_works(device) -> bool:
    try:
        cond = wp.ones(1, dtype=wp.int32, device=device)
        count = wp.zeros(1, dtype=wp.int32, device=device)
        body = wp.launch(kernels.count_to, dim=1, inputs=[3], outputs=[count, cond], device=device, record_cmd=True)
        with wp.ScopedCapture(device=device, force_module_load=False) as capture:
            wp.capture_while(cond, body.launch)
        count.zero_()
        cond.fill_(1)
        wp.capture_launch(capture.graph)
        return int(count.numpy()[0]) == 3 and int(cond.numpy()[0]) == 0
    except Exception:  # an older Warp: no CPU graphs, or none with while loops
        return False


class PCG:
    """The workspace and the recorded launches of one modified PCG solve of ``particle_count`` vec3.

    Args:
        particle_count: n.
        device, precision: Where and in what the solve runs.
        free: The filter S, shape [n] (1 free, 0 nailed): the system's ``free`` array.
        tol: Relative residual |r| / |S b| at which the solve stops.
        max_iter: Most iterations; then ``flags[DONE]`` = MAX_ITER.

    Attributes:
        b, dv, r, z, p, q: vec3 arrays of shape [n]: right-hand side, solution, residual,
            preconditioned residual, search direction, product A p.
        pinv: The block-Jacobi preconditioner P (inverse 3x3 diagonal blocks, symmetric: each as its
            upper triangle), shape [n] of ``precision.sym33``.
        rz_part, rr_part, pq_part: Per-block partial sums of r . z, r . r and p . q.
        scal, flags, cond: The device scalars (kernels/solvers/cg.py: RZ .. BETA; ITER, DONE) and
            the loop condition (1 while running).
        threads, block: Launch size (n padded to whole blocks) and threads per block.
    """

    #: CG iterations per pass of a graph's while loop (the loop's condition is tested between passes;
    #: iterations after convergence do nothing, so this changes no bit of a result). Four: on an H100
    #: at 1024 x 1024 1.9 / 0.8 us less per iteration than two (eager / in 64-step graphs), 2 us less
    #: than one on an H200, for 1.5 iterations' no-op launches per solve (docs/performance.md).
    iterations_per_pass = 4

    def __init__(self, particle_count: int, device, precision, *, free: wp.array, tol: float, max_iter: int):
        self.particle_count = n = int(particle_count)
        self.device, self.precision = device, precision
        self.free, self.tol, self.max_iter = free, float(tol), int(max_iter)
        self.cpu = device.is_cpu
        self.k = k = kernels.pcg_kernels(precision, self.cpu)
        self.block = k.block
        blocks = max(1, -(-n // k.block))
        self.threads = blocks * k.block
        vec3, scalar = precision.vec3, precision.scalar
        for name in ("b", "dv", "r", "z", "p", "q"):
            setattr(self, name, wp.zeros(n, dtype=vec3, device=device))
        self.pinv = wp.zeros(n, dtype=precision.sym33, device=device)
        self.rz_part, self.rr_part, self.pq_part = (wp.zeros(blocks, dtype=scalar, device=device) for _ in range(3))
        self.scal = wp.zeros(kernels.SCALAR_COUNT, dtype=scalar, device=device)
        self.flags = wp.zeros(kernels.FLAG_COUNT, dtype=wp.int32, device=device)
        self.cond = wp.zeros(1, dtype=wp.int32, device=device)
        self._no_blowup = wp.full(1, NO_BLOWUP, dtype=wp.int32, device=device)
        self._graphs = {}
        self._starts = {}
        self._tol = scalar(self.tol)
        self.alpha_launch = self.record_reduce(k.alpha, [self.pq_part, self.scal, self.flags, self.cond])
        self.update_launch = self.record(k.update, [n, self.scal, self.flags, self.pinv, self.q, self.r, self.z,
                                                    self.rz_part, self.rr_part])
        self.beta_launch = self.record_reduce(k.beta, [self.max_iter, self.rz_part, self.rr_part, self.scal,
                                                       self.flags, self.cond])
        self.direction_launch = self.record(k.direction, [n, self.scal, self.flags, self.z, self.dv, self.p])
        self.init_launch = self.record(k.init, [n, free, self.pinv, self.b, self.dv, self.r, self.z, self.p,
                                                self.rz_part, self.rr_part])
        self.dot_launch = self.record(k.dot, [n, free, self.p, self.q, self.pq_part])

    # --- launches --------------------------------------------------------------------------------

    def record(self, kernel, inputs) -> callable:
        """A recorded launch of a per-particle kernel (padded to whole blocks)."""
        return wp.launch(kernel, dim=self.threads, inputs=inputs, device=self.device, block_dim=self.block,
                         record_cmd=True).launch

    def record_reduce(self, kernel, inputs) -> callable:
        """A recorded launch of a one-block kernel (the sums of the partials)."""
        b = self.k.reduce_block
        return wp.launch(kernel, dim=b, inputs=inputs, device=self.device, block_dim=b, record_cmd=True).launch

    def start_launch(self, blowup: wp.array | None = None) -> callable:
        """The launch that starts the solve from the partial sums of the first residual (``init`` or
        a fused kernel's); it does nothing but stop the loop once ``blowup`` (a stepper's watchdog
        flag) is raised."""
        key = id(blowup)
        got = self._starts.get(key)
        if got is None:
            got = self._starts[key] = (self.record_reduce(self.k.start, [
                self._tol, self._no_blowup if blowup is None else blowup, self.rz_part, self.rr_part, self.scal,
                self.flags, self.cond]), blowup)
        return got[0]

    def iteration(self, product: list) -> list:
        """One iteration's launches, given the product's (q = A p and the partial sums of p . q)."""
        return [*product, self.alpha_launch, self.update_launch, self.beta_launch, self.direction_launch]

    # --- the loop --------------------------------------------------------------------------------

    def run_host(self, body: list, every: int) -> None:
        """Iterates ``body`` until ``cond`` drops, reading it on the host every ``every`` iterations."""
        cond = self.cond
        while int(cond.numpy()[0]):
            for _ in range(every):
                for launch in body:
                    launch()

    def loop(self, body: list, *, every: int = 10) -> callable:
        """The whole loop as one callable without host reads where the device allows it (a graph's
        while node, :func:`conditional_graphs`), else the host loop of :meth:`run_host`."""
        device = self.device
        if not conditional_graphs(device):
            every = 1 if self.cpu else int(every)
            return lambda: self.run_host(body, every)

        def iterate():
            for _ in range(self.iterations_per_pass):
                for launch in body:
                    launch()

        def run():
            if device.is_capturing:  # inside the stepper's capture: a while node of its graph
                wp.capture_while(self.cond, iterate)
                return
            graph = self._graphs.get(id(body))
            if graph is None:
                with wp.ScopedCapture(device=device, force_module_load=False) as capture:
                    wp.capture_while(self.cond, iterate)
                graph = self._graphs[id(body)] = (capture.graph, body)
            wp.capture_launch(graph[0])

        return run

    # --- results ---------------------------------------------------------------------------------

    def result(self) -> tuple[int, int, float]:
        """(status, iterations, relative residual sqrt(r.r / |S b|^2)) of the last solve (reads the
        device). Status: kernels.cg CONVERGED, BROKE_DOWN or MAX_ITER."""
        flags, s = self.flags.numpy(), self.scal.numpy()
        rr, rr0 = float(s[kernels.RR]), float(s[kernels.RR0])
        residual = math.sqrt(rr / rr0) if rr0 > 0.0 and rr >= 0.0 else (0.0 if rr0 == 0.0 else math.nan)
        return int(flags[kernels.DONE]), int(flags[kernels.ITER]), residual

    def largest_residual(self) -> int:
        """The particle with the largest residual |r_i| (NaN counts as largest)."""
        rn = np.linalg.norm(np.nan_to_num(self.r.numpy().astype(np.float64), nan=np.inf), axis=1)
        return int(np.argmax(rn)) if rn.size else 0
