"""What self-contact costs: a symplectic Euler step of a two-layer cloth with and without it.

    python benchmarks/self_contact_cost.py                                  # 64 x 64 and 256 x 256 on the CPU
    python benchmarks/self_contact_cost.py --device cuda:0 --sizes 256,1024

The scene at size N: N x N particles in two layers of N x N/2 (spacing s, springs structural, shear
and bend), the lower one nailed flat, the upper one lying on it at 0.75 h (h = s, the thickness) and
shifted by half its length, so about half the cloth is in contact and half hangs free; gravity. The
same scene is stepped through ``system.run`` bare and with ``Builder.self_contact(h)`` at the
same dt (half the stable step of the scene with contact). Times exclude compilation and graph
capture: a warm-up run, then the median over ``--repeats`` runs of ``--steps`` steps, the device
synchronized. "rebuilds" counts the neighbour lists' builds in the timed (graph-replayed) runs, per 100
steps, and "k" is the mean steps between two (100 / rebuilds: the rule is adaptive, not a fixed
period; the footnote states it and what it risks); "grid build" is one rebuild alone (the lead, the grid, then
each particle's partners), which a step adds whenever two displacements since the last may differ by more than
the margin (the worst case: a rebuild every step), and its phases (each synchronized: the lead time and the led
positions binned and counted by cell, the cells' ranges (the counts' scan) with the particles placed in cell order,
the partner lists; on CUDA "in a graph"
the rebuild, the partner search alone and the check before each evaluation (the drift pass and its conditional
nodes, no rebuild) captured in CUDA graphs and replayed: the device's time, without the host's launches and the
phases' synchronizations; the step's list walk is then what the self-contact step adds beyond the check and its
share of the rebuilds). "rows" and
"candidates" count the last build's search per particle (the rows of cells read, the particles whose
distance it tests: each pair once, by its end first in cell order; from the table and the build's positions, in
NumPy), "partners" the lists' mean length. The target: self-contact <= 3x the bare step at 1024 x 1024 on an H100 or H200.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time


def scene(pd, n: int, contact: bool):
    s = 0.01
    b = pd.Builder()
    half = max(n // 2, 2)
    low = b.add_cloth_grid(n, half, s, origin=(0.0, 0.0, 0.0), mass=0.001, stiffness=100.0, damping=0.01)
    b.nail(low.reshape(-1))
    b.add_cloth_grid(n, half, s, origin=(0.5 * s, 0.75 * s, 0.5 * half * s), mass=0.001, stiffness=100.0,
                     damping=0.01)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    if contact:
        b.self_contact(s, stiffness=100.0)
    return b


def search_counts(contact, kernels) -> tuple[float, float]:
    """(rows, candidates) per particle of the last build's partner search: the 3 x 3 rows of cells around
    each particle trimmed to the ball of ``REACH`` cells, less those whose keys all precede the particle's own,
    each row's particles after the particle's own place in cell order counted from the table's dense starts
    (what ``gather_partners`` reads and tests; NumPy, for the benchmark's table)."""
    import numpy as np

    n = contact._partner_count.shape[0]
    u = contact._x_sorted.numpy()[:n, :3] * np.float32(contact._inv_width)
    own = contact._keys.numpy()[:n].astype(np.int64)
    t = np.arange(n)
    home = np.floor(u).astype(np.int64)
    mask, start = contact._mask, contact._cell_start.numpy().astype(np.int64)

    def key(cx, cy, cz):
        row = (cy.astype(np.uint32) * np.uint32(kernels.ROW_HASH_Y)) ^ (cz.astype(np.uint32) * np.uint32(kernels.ROW_HASH_Z))
        return ((cx.astype(np.uint32) + row) & np.uint32(mask)).astype(np.int64)

    def gap(v, c):
        return np.maximum(np.maximum(c - v, v - (c + 1)), 0.0)

    rows = candidates = 0
    for dz in (-1, 0, 1):
        for dy in (-1, 0, 1):
            cy, cz = home[:, 1] + dy, home[:, 2] + dz
            r2 = np.float32(kernels.REACH) ** 2 - gap(u[:, 1], cy) ** 2 - gap(u[:, 2], cz) ** 2
            f = u[:, 0] - home[:, 0].astype(np.float32)
            lo = home[:, 0] - (f * f < r2)
            hi = home[:, 0] + ((1 - f) ** 2 <= r2)
            first = key(lo, cy, cz)
            last = first + hi - lo
            ok = (r2 > 0) & (last >= own)
            wrapped = last > mask
            a, b = start[first], start[np.minimum(last + 1, mask + 1)]
            a2, b2 = start[0], start[np.clip(last - mask, 0, mask + 1)]
            count = np.where(wrapped, (b - a) + (b2 - a2), np.maximum(b - np.maximum(a, t + 1), 0))
            rows += int(ok.sum())
            candidates += int(np.where(ok, count, 0).sum())
    return rows / n, candidates / n


def graph_build_ms(wp, contact, system, x, v, repeats) -> list:
    """"build / partners / check": one rebuild captured in a CUDA graph, the partner search alone (its counters
    zeroed first), and the check that runs before every evaluation (``SelfContact.prepare``: the drift pass and
    the two conditional nodes, at x just after the build: no rebuild), each replayed 20 times a run, median ms
    a replay over ``repeats`` runs: what a step's conditional rebuild and its check cost, without the host's
    launches and synchronizations of the phases' split. Returns the three, ms."""
    from particledyn.kernels.forces import contact as kernels
    from particledyn.kernels.modules import typed_launch

    offsets, excl = contact.exclusions(system)
    heads, hashed = contact.hashed_exclusions(system)
    n = system.particle_count

    def partners():
        contact._partner_count.zero_()
        typed_launch(kernels.gather_partners, dim=n,
                     inputs=[contact._scalars[1], contact._inv_width, contact._mask, contact.capacity, offsets, excl,
                             heads, hashed, contact._cell_start, contact._ids, contact._x_sorted, contact._keys],
                     outputs=[contact._partners, contact._partner_count, contact._flag, contact._shift,
                              contact._centers, contact._builds], device=system.device)

    builds = contact.rebuilds
    check = contact.prepare(system, x, v)[0]
    out = []
    for body in (lambda: contact.rebuild(system, x, v), partners, check):  # (the check last: the lists just built at x)
        body()  # (loads the kernels before the capture)
        with wp.ScopedCapture(device=system.device, force_module_load=False) as capture:
            body()
        times = []
        for _ in range(repeats):
            wp.synchronize_device(system.device)
            t0 = time.perf_counter()
            for _ in range(20):
                wp.capture_launch(capture.graph)
            wp.synchronize_device(system.device)
            times.append((time.perf_counter() - t0) / 20)
        out.append(1e3 * statistics.median(times))
    contact._builds.fill_(builds)  # (the replays counted no steps' rebuilds)
    return out


def timed(wp, system, solver, dt, steps, repeats) -> float:
    times = []
    for _ in range(repeats):
        wp.synchronize_device(system.device)
        t0 = time.perf_counter()
        system.run(solver, dt, steps)
        wp.synchronize_device(system.device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) / steps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=None, help="comma-separated N (default 64,256 on the CPU, 256,1024 on CUDA)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--precision", default="float32")
    parser.add_argument("--steps", type=int, default=None, help="steps per timed run (default 128, CPU 16)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--settle", type=int, default=0,
                        help="steps run after the warm-up, before timing (the free half falls faster)")
    parser.add_argument("--verbose", action="store_true", help="show Warp's messages")
    args = parser.parse_args(argv)

    import numpy as np
    import warp as wp

    if not args.verbose:
        wp.config.quiet = True
        if hasattr(wp, "LOG_WARNING"):
            wp.config.log_level = wp.LOG_WARNING
    import particledyn as pd
    from particledyn.kernels.forces import contact as kernels
    from particledyn.precision import resolve_device

    try:
        device = resolve_device(args.device)
    except pd.SceneError as e:
        raise SystemExit(f"self_contact_cost.py: {e}") from None
    sizes = [int(n) for n in (args.sizes or ("64,256" if device.is_cpu else "256,1024")).split(",")]
    steps = args.steps or (16 if device.is_cpu else 128)
    solver = pd.SymplecticEuler()
    print(f"self-contact cost, symplectic Euler, {args.precision}, {device} ({getattr(device, 'name', '')}), "
          f"median of {args.repeats} runs of {steps} steps")
    print()
    print("| N x N | particles | dt [s] | bare [ms/step] | self-contact [ms/step] | ratio | rebuilds / 100 steps | k | "
          "grid build [ms] | in a graph: build / partners / check [ms] (the step's list walk: the rest) | sort / cells / partners [ms] | rows / candidates / partners a particle |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    margins = set()
    for n in sizes:
        with_contact = scene(pd, n, True).build(device, args.precision)
        bare = scene(pd, n, False).build(device, args.precision)
        dt = 0.5 * with_contact.max_stable_dt(solver)
        contact = with_contact.forces[-1]
        bare.run(solver, dt, steps)  # warm-up: compile, capture
        with_contact.run(solver, dt, 1)
        with_contact.run(solver, dt, steps)
        if args.settle:  # the free half falling for longer: faster, so rebuilds come more often
            bare.run(solver, dt, args.settle)
            with_contact.run(solver, dt, args.settle)
        t_bare = timed(wp, bare, solver, dt, steps, args.repeats)
        before = contact.rebuilds
        t_contact = timed(wp, with_contact, solver, dt, steps, args.repeats)
        rebuilds = 100.0 * (contact.rebuilds - before) / (steps * args.repeats)
        x = wp.array(with_contact.positions(), dtype=with_contact.precision.vec3, device=device)
        v = wp.array(with_contact.velocities(), dtype=with_contact.precision.vec3, device=device)
        builds, phases = [], {}
        for _ in range(args.repeats):
            wp.synchronize_device(device)
            t0 = time.perf_counter()
            contact.rebuild(with_contact, x, v)
            wp.synchronize_device(device)
            builds.append(time.perf_counter() - t0)
            marks = [("start", time.perf_counter())]

            def mark(phase):  # (a second build, synchronized after each phase: where a build's time goes)
                wp.synchronize_device(device)
                marks.append((phase, time.perf_counter()))

            contact.rebuild(with_contact, x, v, mark)
            for (_, a), (phase, b) in zip(marks, marks[1:]):
                phases.setdefault(phase, []).append(b - a)
        t_build = statistics.median(builds)
        graphed = "-"
        if device.is_cuda:
            try:
                build_ms, partners_ms, check_ms = graph_build_ms(wp, contact, with_contact, x, v, args.repeats)
                walk_ms = 1e3 * (t_contact - t_bare) - check_ms - rebuilds / 100.0 * build_ms
                graphed = f"{build_ms:.3f} / {partners_ms:.3f} / {check_ms:.3f} (list walk ~{walk_ms:.3f})"
            except Exception as e:  # (a driver that refuses the capture: the table's other columns still stand)
                graphed = f"n/a ({type(e).__name__})"
        split = " / ".join(f"{1e3 * statistics.median(t):.3f}" for t in phases.values())
        rows, candidates = search_counts(contact, kernels)
        partners = contact._partner_count.numpy()
        over = partners > contact.capacity
        listed = f"{np.minimum(partners, contact.capacity).mean():.2f}" + (f" ({int(over.sum())} overflowed)" if over.any() else "")
        k = f"{100.0 / rebuilds:.1f}" if rebuilds > 0 else "none"
        margins.add((contact.thickness, contact.margin, dt))
        print(f"| {n} x {n} | {with_contact.particle_count:,} | {dt:.3g} | {1e3 * t_bare:.3f} | "
              f"{1e3 * t_contact:.3f} | {t_contact / t_bare:.2f} | {rebuilds:.1f} | {k} | {1e3 * t_build:.3f} | {graphed} | "
              f"{split} | {rows:.2f} / {candidates:.1f} / {listed} |")
        sys.stdout.flush()
    for h, margin, dt in sorted(margins):
        print()
        print(f"k (h = {h:g} m, margin = {margin:g} m): a build lists the partners within h + margin at led "
              f"positions y = x + s (v - c) (c the velocities' box's center, s = {kernels.LEAD:g} margin / its "
              f"diagonal: every y_i - y_j within {kernels.LEAD:g} margin of x_i - x_j, so the lists hold at the "
              f"build); before each evaluation they are kept where every displacement x - y since the build lies "
              f"within margin / 2 of one point (0, the displacements' box's center, that center extrapolated from "
              f"the last two evaluations', or, a second pass, the center of their ball), so no two differ by more "
              f"than the margin and every pair within h is listed; else rebuilt. k ~ {1.0 + kernels.LEAD:g} margin / "
              f"(v dt) for velocities spread over v and steady (margin / (v dt) without the lead), fewer where they "
              f"change. What it risks: no missed pair within h, however fast or erratically the particles move "
              f"(that only rebuilds more often, at most once an evaluation); the cost is the rebuilds. What self-contact "
              f"itself does not catch: a particle crossing more than about h in one step "
              f"(v dt > h: v > {h / dt:.3g} m/s here) tunnels, and edges or faces pass where particles are "
              f"farther apart than about 2 h.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
