"""CPU cost of the fast path, counted without the machine's load: instructions per call and per step.

Wall-clock times on a shared machine swing 2-3x with the other jobs' load; instruction counts do
not. For each case this script prints the instructions per unit (one call, one step), counted by
Valgrind's callgrind over ``--calls`` units after a warm-up (compile, allocation, graph capture
excluded), split into the JIT-compiled Warp kernels (callgrind attributes the kernels' code, which
has no symbols, to the libffi trampoline that ctypes calls them through) and everything else
(Python, ctypes, Warp's launch code); and the process CPU time per unit (``time.process_time``,
the minimum over ``--repeats`` interleaved repeats, all cases in one process). Cases:

- ``deriv32``: ``system.derivative()`` of the 32 x 32 bench cloth (``bench.cloth_scene``), float64
  (target: <= 60 us); with its kernels alone (the springs' scatter pass, the particle pass);
- ``step256``: ``system.run(SymplecticEuler(), 2e-4, 64)`` of the 256 x 256 bench cloth, float32, per
  step (one replay of the stepper's CPU graph of 64 steps); with its kernels alone;
- ``newton256``: Newton 1.8's ``SolverSemiImplicit`` on the same cloth (``bench.newton_peer``), per
  step (``clear_forces`` and ``step``, as benchmarks/newton_peer.py); the target: step256 at
  >= 1.2x Newton's speed.

Callgrind needs ``valgrind`` and a C compiler with ``<valgrind/callgrind.h>`` (for the start and stop
of the count around the measured calls); without them (``--no-callgrind``) only process times are
printed. ``perf stat`` would count cycles, but virtual machines often have no hardware counters
(``perf stat -e instructions true`` says ``<not supported>``).

    python benchmarks/cpu_cost.py                      # all cases, callgrind + process time
    python benchmarks/cpu_cost.py --cases deriv32 --no-callgrind --repeats 30
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

#: Calls per segment counted under callgrind, per case (a step256 "total" call is 64 steps).
CALLGRIND_CALLS = {"deriv32": 200, "step256": 1, "newton256": 16}
#: Calls per segment and repeat for process time.
TIMED_CALLS = {"deriv32": 1000, "step256": 1, "newton256": 32}
DT = 2.0e-4

_TOGGLE_C = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; CALLGRIND_TOGGLE_COLLECT; }
void cg_stop(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_DUMP_STATS; CALLGRIND_STOP_INSTRUMENTATION; }
"""


# --- the cases: each returns {segment: (fn(calls), units per call, unit, reset or None)} -----------
# (reset runs after a segment's counted calls: the scatter pass alone leaves forces in its accumulator)


def _deriv32():
    from particledyn.bench import cloth_scene

    s = cloth_scene(32).build(device="cpu", precision="float64")
    for _ in range(20):
        s.derivative()
    segments = {"total": (lambda n: [s.derivative() for _ in range(n)], 1, "call", None)}
    fast = s.fused_derivative()
    evaluate = next(iter(fast.launches.values()), None)  # FusedDerivative.record's function of t
    launches = evaluate if isinstance(evaluate, list) else getattr(evaluate, "launches", None)
    if isinstance(launches, list) and all(hasattr(x, "launch") for x in launches):
        names = ["scatter kernel", "particle kernel"] if len(launches) == 2 else [f"kernel {k}" for k in range(len(launches))]

        def one(launch):
            return lambda n: [launch.launch() for _ in range(n)]

        for name, launch in zip(names, launches):
            segments[name] = (one(launch), 1, "call", fast.acc.zero_)
    return segments


def _step256():
    import particledyn as pd
    from particledyn.bench import cloth_scene

    s = cloth_scene(256).build(device="cpu")
    s.watchdog_every = 0
    solver = pd.SymplecticEuler()
    s.run(solver, DT, 130)  # compile, allocate, capture
    stepper = s.stepper(solver, DT)
    segments = {"total": (lambda n: s.run(solver, DT, 64 * n), 64, "step", None)}
    launches = stepper._launches(0 if s.state_array is stepper._ys[0] else 1, False)
    names = ["scatter kernel", "step kernel"] if len(launches) == 2 else [f"kernel {k}" for k in range(len(launches))]

    def one(launch):
        return lambda n: [launch() for _ in range(n)]

    for name, launch in zip(names, launches):
        segments[name] = (one(launch), 1, "step", stepper.acc.zero_)
    return segments


def _newton256():
    from particledyn.bench import cloth_scene, newton_peer

    s = cloth_scene(256).build(device="cpu")
    model, solver = newton_peer(s, "cpu")
    state = {"a": model.state(), "b": model.state()}

    def steps(n):
        for _ in range(n):
            state["a"].clear_forces()
            solver.step(state["a"], state["b"], None, None, DT)
            state["a"], state["b"] = state["b"], state["a"]

    steps(3)
    return {"total": (steps, 1, "step", None)}


CASES = {"deriv32": _deriv32, "step256": _step256, "newton256": _newton256}


# --- callgrind -----------------------------------------------------------------------------------


def _worker(case: str, calls: int, lib: str, only: list | None) -> None:
    """Runs under callgrind: each segment's calls between a start and a stop (one dump each); prints
    the segments (JSON: [name, units per call, unit]) in dump order."""
    _quiet_warp()
    cg = ctypes.CDLL(lib)
    segments = _select(CASES[case](), only)
    for fn, _, _, reset in segments.values():
        fn(1)  # warm
        cg.cg_start()
        fn(calls)
        cg.cg_stop()
        if reset is not None:
            reset()
    print(json.dumps([[name, units, unit] for name, (_, units, unit, _) in segments.items()]))


def _quiet_warp():
    """Warp without its messages (module loads, initialization); returns the module."""
    import warp as wp

    wp.config.quiet = True
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    return wp


def _select(segments: dict, only: list | None) -> dict:
    return {k: v for k, v in segments.items() if not only or k in only}


def _self_costs(path: str) -> tuple[int, dict]:
    """(total Ir, {object: self Ir}) of a callgrind dump."""
    obs, cost = {}, collections.Counter()
    ob, after_calls, total = None, False, None
    ref = re.compile(r"\((\d+)\)(?: (.*))?")
    for line in open(path):
        if line.startswith(("ob=", "cob=")):
            m = ref.match(line.split("=", 1)[1].rstrip("\n"))
            if m.group(2) is not None:
                obs[m.group(1)] = m.group(2)
            if line.startswith("ob="):
                ob = obs[m.group(1)]
        elif line.startswith("calls="):
            after_calls = True
        elif line.startswith("totals:"):
            total = int(line.split()[1])
        elif line[:1].isdigit() or line[:1] in "+-*":
            parts = line.split()
            if len(parts) >= 2:
                if after_calls:
                    after_calls = False  # a call's inclusive cost, not the caller's own
                else:
                    cost[ob] += int(parts[1])
    return total, cost


def _toggle_library(tmp: str) -> str | None:
    """Compiles the start / stop client requests into a small library; None without a compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    src, lib = os.path.join(tmp, "cgtoggle.c"), os.path.join(tmp, "cgtoggle.so")
    with open(src, "w") as f:
        f.write(_TOGGLE_C)
    done = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", lib, src], capture_output=True, text=True)
    return lib if done.returncode == 0 else None


def count_instructions(case: str, tmp: str, lib: str, only: list | None) -> dict:
    """{segment: (Ir per unit, Ir per unit in the JIT kernels)} of one case under callgrind."""
    calls = CALLGRIND_CALLS[case]
    out = os.path.join(tmp, f"cg.{case}")
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
           f"--callgrind-out-file={out}", sys.executable, os.path.abspath(__file__), "--worker", case,
           "--calls", str(calls), "--lib", lib] + (["--segments", ",".join(only)] if only else [])
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"callgrind run of {case} failed:\n{done.stderr[-3000:]}")
    result = {}
    for k, (name, units, _) in enumerate(json.loads(done.stdout.strip().splitlines()[-1]), start=1):
        total, cost = _self_costs(f"{out}.{k}")
        # the kernels' JIT code has no symbols: callgrind counts it in the ctypes call's libffi frame
        jit = sum(v for ob, v in cost.items() if ob is not None and ("libffi" in ob or ob == "???"))
        result[name] = (total / (calls * units), jit / (calls * units))
    return result


# --- process time ----------------------------------------------------------------------------------


def process_times(built: dict, repeats: int) -> dict:
    """{(case, segment): min process seconds per unit}, all cases in this process, repeats interleaved."""
    best = {}
    for _ in range(repeats):
        for case, segments in built.items():
            calls = TIMED_CALLS[case]
            for name, (fn, units, _, reset) in segments.items():
                t0 = time.process_time()
                fn(calls)
                dt = (time.process_time() - t0) / (calls * units)
                if reset is not None:
                    reset()
                best[(case, name)] = min(best.get((case, name), float("inf")), dt)
    return best


def _fmt_time(sec: float) -> str:
    return f"{sec * 1e6:.1f} us" if sec < 1e-3 else f"{sec * 1e3:.3f} ms"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", default=",".join(CASES))
    p.add_argument("--repeats", type=int, default=15, help="process-time repeats (the minimum is printed)")
    p.add_argument("--no-callgrind", action="store_true", help="process time only")
    p.add_argument("--no-time", action="store_true", help="instruction counts only")
    p.add_argument("--segments", help="only these segments (comma-separated: total,scatter kernel,...)")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--calls", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--lib", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    only = args.segments.split(",") if args.segments else None
    if args.worker:
        _worker(args.worker, args.calls, args.lib, only)
        return
    cases = [c for c in args.cases.split(",") if c]
    for c in cases:
        if c not in CASES:
            p.error(f"unknown case {c!r} (known: {', '.join(CASES)})")
    try:
        import newton
    except ImportError:  # not a dependency of particledyn (pip install newton==1.8.0)
        newton = None
        cases = [c for c in cases if c != "newton256"]
    wp = _quiet_warp()
    counts, note = {}, ""
    if not args.no_callgrind:
        with tempfile.TemporaryDirectory() as tmp:
            lib = _toggle_library(tmp) if shutil.which("valgrind") else None
            if lib is None:
                note = "(no callgrind: it needs valgrind and a C compiler with <valgrind/callgrind.h>)"
            else:
                for case in cases:
                    counts[case] = count_instructions(case, tmp, lib, only)
    built = {} if args.no_time else {case: _select(CASES[case](), only) for case in cases}
    times = process_times(built, args.repeats) if built else {}
    print(f"\nCPU cost per unit on this machine ({os.cpu_count()} cores), warp {wp.config.version}, newton "
          f"{newton.__version__ if newton else '(not installed)'}. Ir: instructions (callgrind); kernels: of which "
          f"in the JIT-compiled kernels; "
          f"time: process time, min of {args.repeats} {note}")
    widths = (10, 16, 5, 12, 12, 10, 10)
    heads = ("case", "segment", "unit", "Ir", "kernels", "other", "time")
    print("| " + " | ".join(f"{h:<{w}}" for h, w in zip(heads, widths)) + " |")
    print("| " + " | ".join("-" * w for w in widths) + " |")
    for case in cases:
        segments = built.get(case) or {}
        for name in list(counts.get(case, {})) or list(segments):
            unit = "call" if case == "deriv32" else "step"
            ir, t = counts.get(case, {}).get(name), times.get((case, name))
            cols = [f"{ir[0]:,.0f}", f"{ir[1]:,.0f}", f"{ir[0] - ir[1]:,.0f}"] if ir else ["-"] * 3
            row = [case, name, unit, *cols, _fmt_time(t) if t is not None else "-"]
            print("| " + " | ".join(f"{c:<{w}}" if k < 3 else f"{c:>{w}}" for k, (c, w) in enumerate(zip(row, widths)))
                  + " |")
    if "step256" in cases and "newton256" in cases:
        parts = []
        if "step256" in counts and "newton256" in counts:
            parts.append(f"by instructions {counts['newton256']['total'][0] / counts['step256']['total'][0]:.2f}x")
        if times:
            parts.append(f"by process time {times[('newton256', 'total')] / times[('step256', 'total')]:.2f}x")
        print(f"\nstep256's speed over Newton's (target >= 1.2x): {', '.join(parts)}")


if __name__ == "__main__":
    main()
