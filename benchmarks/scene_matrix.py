"""Every built-in scene x every solver x float32/float64, run through the command line at its defaults.

    python benchmarks/scene_matrix.py                                   # all of them (~96 runs)
    python benchmarks/scene_matrix.py --scenes rope,stiff-cloth --solvers rk45,dop853 --precisions float32
    python benchmarks/scene_matrix.py --timeout 150 --out docs/scene-matrix.md --machine "this laptop's CPU"

Each combination runs as a user would run it, ``particledyn run SCENE --solver S --precision P``
(no ``--dt``, default size and duration), in its own process under ``--timeout`` seconds. The
summary is kept (not ``-q``) to read the steps and steps/s from it; with stdout and stderr not a
terminal there is no progress bar, so the run does exactly the work of ``-q``. Recorded per run:
the exit status, the wall time and the CPU time of the process (``resource.getrusage`` of the
children, user + system: Warp's kernel loading included), the summary's steps and steps/s, the
choice line when the solver or step differ from the scene's, and the one-line message when the
run is refused (exit 2 before the first step) or fails.

A run is **ok** (exit 0, state finite), **refused** (exit 2, a message naming the solvers that can
run the scene), or **failed** (anything else: a traceback, exit 1, a timeout, a non-finite state,
an instability, a refusal that names no alternative). The scene's default solver runs first for
every scene, then the others, so a cut-short run still has the default column.

The Markdown table is printed and written to ``--out`` (rewritten after every run, so a session
cut short keeps what it measured). A benchmark: nothing here is asserted by the tests.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import resource
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass

PRECISIONS = ("float32", "float64")


@dataclass
class Result:
    """One run: scene, solver, precision and what came of it."""

    scene: str
    solver: str
    precision: str
    status: str = "?"  # ok, refused, failed
    rc: int | None = None
    wall: float = 0.0  # [s]
    cpu: float = 0.0  # [s], user + system of the process
    steps: str = ""
    rate: str = ""  # steps/s from the summary
    energy: str = ""  # the summary's energy, start -> end
    note: str = ""


def _cli() -> list[str]:
    exe = shutil.which("particledyn", path=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    return [exe] if exe else [sys.executable, "-m", "particledyn"]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _field(text: str, name: str) -> str:
    m = re.search(rf"^{re.escape(name)}\s+(.*)$", text, re.MULTILINE)
    return m.group(1).strip() if m else ""


def run_one(scene: str, solver: str, precision: str, timeout: float) -> Result:
    """Runs one combination in a subprocess; returns its :class:`Result`."""
    res = Result(scene, solver, precision)
    cmd = _cli() + ["run", scene, "--solver", solver, "--precision", precision]
    env = dict(os.environ, RERUN_ANALYTICS="0")
    cpu0, t0 = _children_cpu(), time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:  # subprocess.run kills and reaps it: its CPU time is counted
        res.wall, res.cpu = time.perf_counter() - t0, _children_cpu() - cpu0
        res.status, res.note = "failed", f"timed out after {timeout:g} s"
        return res
    res.wall, res.cpu, res.rc = time.perf_counter() - t0, _children_cpu() - cpu0, p.returncode
    out, err = p.stdout, p.stderr.strip()
    res.steps = _field(out, "steps")
    rate = _field(out, "steps/s")
    res.rate = rate.split(" (")[0] if rate else ""
    res.energy = _field(out, "energy").split(" (")[0]
    choice = _field(out, "choice")
    state = _field(out, "state")
    last = err.splitlines()[-1] if err else ""
    if p.returncode == 0 and state == "finite":
        res.status, res.note = "ok", choice
    elif p.returncode == 0:
        res.status, res.note = "failed", f"state {state or '(no summary)'}"
    elif p.returncode == 2 and "solvers that can" in err and not res.steps and len(err.splitlines()) == 1:
        res.status, res.note = "refused", last
    else:
        res.status = "failed"
        res.note = f"exit {p.returncode}: " + ("traceback: " if "Traceback" in err else "") + (last or "(no message)")
    return res


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def table(results: list[Result], machine: str, timeout: float, complete: bool, order=None) -> str:
    """The Markdown report of ``results`` (rows sorted by ``order(result)`` when given)."""
    if order is not None:
        results = sorted(results, key=order)
    counts = {k: sum(r.status == k for r in results) for k in ("ok", "refused", "failed")}
    lines = [
        "# Scene x solver x precision matrix",
        "",
        f"`python benchmarks/scene_matrix.py` on {machine} "
        f"(Python {platform.python_version()}, {platform.machine()}); each run "
        f"`particledyn run SCENE --solver S --precision P` at the scene's defaults (no --dt, default size "
        f"and duration), one process each, timeout {timeout:g} s. CPU = user + system time of the process "
        f"(Warp's start-up and kernel loading included, about 1 s); steps/s from the run's summary, after its "
        f"first step." + ("" if complete else " **Partial: the matrix was cut short.**"),
        "",
        f"{len(results)} runs: {counts['ok']} ok, {counts['refused']} refused up front, {counts['failed']} failed.",
        "",
        "| scene | solver | precision | result | wall [s] | CPU [s] | steps | steps/s | energy | note |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        lines.append(f"| {r.scene} | {r.solver} | {r.precision} | {r.status} | {r.wall:.1f} | {r.cpu:.1f} | "
                     f"{r.steps} | {r.rate} | {r.energy} | {_cell(r.note)} |")
    ran = sorted((r for r in results if r.status != "refused"), key=lambda r: -r.cpu)[:8]
    if ran:
        lines += ["", "Slowest by CPU time:", ""]
        lines += [f"- {r.scene} / {r.solver} / {r.precision}: {r.cpu:.1f} s CPU, {r.wall:.1f} s wall ({r.status})"
                  for r in ran]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", help="comma-separated scene names (default: every built-in scene)")
    parser.add_argument("--solvers", help="comma-separated solver names (default: every registered solver)")
    parser.add_argument("--precisions", default=",".join(PRECISIONS), help="float32,float64 (default: both)")
    parser.add_argument("--timeout", type=float, default=150.0, help="seconds per run (default: 150)")
    parser.add_argument("--out", default="docs/scene-matrix.md", help="Markdown file to write ('' for none)")
    parser.add_argument("--machine", default="the dev machine's 2-core CPU, shared",
                        help="what the numbers were measured on, for the report")
    args = parser.parse_args(argv)

    from particledyn.scenes import SCENES
    from particledyn.solvers import SOLVERS

    scenes = args.scenes.split(",") if args.scenes else list(SCENES)
    solvers = args.solvers.split(",") if args.solvers else list(SOLVERS)
    precisions = args.precisions.split(",")
    for name, known, what in ((scenes, SCENES, "scene"), (solvers, SOLVERS, "solver"), (precisions, PRECISIONS,
                                                                                        "precision")):
        bad = [n for n in name if n not in known]
        if bad:
            parser.error(f"unknown {what} {', '.join(bad)} (choose from: {', '.join(known)})")
    # the scenes' default solvers first, then the rest (a cut-short run keeps the default column)
    order = [(s, SCENES[s].solver, p) for s in scenes for p in precisions if SCENES[s].solver in solvers]
    order += [(s, v, p) for v in solvers for s in scenes for p in precisions if v != SCENES[s].solver]

    def rank(r):
        return scenes.index(r.scene), solvers.index(r.solver), precisions.index(r.precision)

    results = []
    for i, (scene, solver, precision) in enumerate(order, 1):
        r = run_one(scene, solver, precision, args.timeout)
        results.append(r)
        print(f"[{i}/{len(order)}] {scene} {solver} {precision}: {r.status}, {r.wall:.1f} s wall, {r.cpu:.1f} s CPU"
              f"{', ' + r.note if r.note else ''}", file=sys.stderr, flush=True)
        if args.out:
            with open(args.out, "w") as f:
                f.write(table(results, args.machine, args.timeout, complete=i == len(order), order=rank))
    print(table(results, args.machine, args.timeout, complete=True, order=rank), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
