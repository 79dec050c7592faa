"""``particledyn sweep``: one scene, many worlds with varied parameters, one table row per world.

::

    particledyn sweep SCENE_OR_TOML --worlds N --vary NAME=LO:HI[:log] [--vary ...] [--grid]
                      [--steps N | --duration T] [--solver S] [--dt DT] [--device D] [--out DIR]
                      [--record 0,5,17 | --record-grid RxC]

The ``--vary`` names are the ``vary`` keys of :class:`particledyn.Batch` that take one number a
world (``gravity`` is its y component [m/s^2]; ``x0`` and ``v0`` are for the Python API). Several
``--vary`` are zipped over the N worlds (each from LO to HI, evenly or, with ``:log``, evenly in
log); ``--grid`` takes their product instead, N values on each axis (N^k worlds). ``--vary dt=...``
gives each world its own step (then ``--steps`` sets their common step count).

DIR/worlds.csv (and DIR/worlds.parquet where pyarrow is installed): one row per world, its
parameters, final time and energy [J], the largest spring strain and particle speed [m/s] over
the run (sampled at ``--samples`` points), and whether and where it blew up (with ``rk45`` and
``dop853``: each world's accepted and rejected internal steps). ``--record`` writes
DIR/worlds.rrd with the chosen worlds side by side, world i under ``/world/i``.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import validate
from .errors import SceneError

__all__ = ["build_parser", "run_sweep", "parse_range", "sweep_values"]

#: The files a sweep writes in its --out folder (worlds.parquet where pyarrow is installed, worlds.rrd with --record).
OUTPUTS = ("worlds.csv", "worlds.parquet", "worlds.rrd")
#: ``--vary`` names (one number per world).
CLI_KEYS = ("gravity", "stiffness_scale", "damping_scale", "mass_scale", "drag", "restitution", "friction", "dt")


def build_parser(p) -> None:
    """Adds the sweep command's arguments to its argparse (sub)parser ``p``."""
    from .cli.types import integer, positive_float, positive_int, seed

    p.add_argument("scene", metavar="SCENE_OR_TOML", help="a built-in scene name, a .toml scene file, or a .toml "
                   "sweep file (a [sweep] table: scene, worlds, vary, grid, steps, ...)")
    p.add_argument("--worlds", type=integer, help="number of worlds (with --grid: values per axis)")
    p.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI[:log]",
                   help="a parameter from LO to HI over the worlds: " + ", ".join(CLI_KEYS)
                   + " (stiffness_scale.FAMILY, damping_scale.FAMILY for a spring family: structural, shear, bend)")
    p.add_argument("--grid", action="store_true", help="the product of the --vary ranges instead of zipping them")
    length = p.add_mutually_exclusive_group()
    length.add_argument("--steps", type=positive_int, help="steps per world")
    length.add_argument("--duration", type=positive_float, help="simulated time [s] (default: the scene's)")
    p.add_argument("--solver", help="symplectic-euler, verlet, euler, midpoint, rk4, rk45, dop853, implicit-euler (default: the scene's, "
                   "or symplectic-euler where the scene's has no batched form)")
    p.add_argument("--dt", type=positive_float, help="time step [s] (default: the scene's)")
    p.add_argument("--device", help="Warp device (default: cpu)")
    p.add_argument("--precision", help="float32 (default) or float64")
    p.add_argument("--size", type=positive_int, help="scene size (built-in scenes)")
    p.add_argument("--seed", type=seed, help="random seed of the scene (default: 0)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: ./sweep)")
    p.add_argument("--force", action="store_true", help="replace the tables of an earlier sweep in DIR")
    record = p.add_mutually_exclusive_group()
    record.add_argument("--record", metavar="I,J,...", help="record these worlds side by side into DIR/worlds.rrd")
    record.add_argument("--record-grid", metavar="RxC", help="record the first R*C worlds in an R x C layout")
    p.add_argument("--samples", type=positive_int, help="points of the run where the largest strain and speed "
                   "are taken, and recorded frames (default: 20)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar and no summary")
    p.add_argument("--verbose", action="store_true", help="show Warp's messages")


def parse_range(spec: str, what: str | None = None) -> tuple[str, float, float, bool]:
    """``NAME=LO:HI[:log]`` -> (name, lo, hi, log); SceneError naming the spec as ``what`` (default: the
    ``--vary`` option that gave it)."""
    what = what or f"--vary {spec!r}"
    name, eq, rest = str(spec).partition("=")
    name = name.strip()
    parts = rest.split(":")
    if not eq or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2].strip().lower() != "log"):
        raise SceneError(f"{what}: expected NAME=LO:HI or NAME=LO:HI:log")
    if name.partition(".")[0] not in CLI_KEYS:
        raise SceneError(f"{what}: unknown parameter {name!r} (known: {', '.join(CLI_KEYS)})")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise SceneError(f"{what}: LO and HI must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SceneError(f"{what}: LO and HI must be finite")
    log = len(parts) == 3
    if log and not (lo > 0 and hi > 0):
        raise SceneError(f"{what}: a log range needs LO and HI > 0")
    return name, lo, hi, log


def sweep_values(specs: list, worlds: int, grid: bool) -> dict:
    """The per-world values of the ``--vary`` specs: zipped over ``worlds``, or their product with
    ``worlds`` values per axis (``grid``). Returns name -> array [world count]."""
    if isinstance(worlds, bool) or not isinstance(worlds, int) or worlds < 1:
        raise SceneError(f"--worlds must be an integer >= 1, got {worlds!r}")
    if grid and not specs:  # (it was ignored: N identical worlds)
        raise SceneError("--grid takes the product of the --vary ranges, but none is given")
    ranges = [parse_range(s) for s in specs]
    names = [r[0] for r in ranges]
    if len(set(names)) != len(names):
        raise SceneError(f"--vary names a parameter twice: {', '.join(names)}")
    axes = [np.geomspace(lo, hi, worlds) if log else np.linspace(lo, hi, worlds) for _, lo, hi, log in ranges]
    if not grid or not axes:
        return dict(zip(names, axes))
    total = worlds ** len(axes)
    if total > 1 << 24:
        raise SceneError(f"--grid: {worlds}^{len(axes)} = {total} worlds is too many")
    grids = np.meshgrid(*axes, indexing="ij")  # (the product's order: the first range slowest; no tuple per world)
    return {name: g.reshape(-1) for name, g in zip(names, grids)}


def _recorded(args, worlds: int) -> list:
    import argparse

    from .cli.types import integer

    if args.record is not None:
        try:  # every item an index: an empty one ("0,,1", "0,1,") is a typo, not skipped
            chosen = [integer(t) for t in args.record.split(",")]
        except argparse.ArgumentTypeError:
            raise SceneError(f"--record {args.record!r}: expected world indices such as 0,5,17") from None
        bad = [i for i in chosen if not 0 <= i < worlds]
        if bad:
            raise SceneError(f"--record: world {bad[0]} out of range (the sweep has {worlds} worlds)")
        twice = [i for k, i in enumerate(chosen) if i in chosen[:k]]
        if twice:
            raise SceneError(f"--record: world {twice[0]} is named twice")
        return chosen
    if args.record_grid:
        r, _, c = args.record_grid.lower().partition("x")
        if not (r.isascii() and r.isdigit() and c.isascii() and c.isdigit()) or int(r) * int(c) < 1:
            raise SceneError(f"--record-grid {args.record_grid!r}: expected RxC such as 4x4")
        if int(r) * int(c) > worlds:  # (was clamped to the worlds there are, in silence)
            raise SceneError(f"--record-grid {args.record_grid}: {int(r) * int(c)} worlds, but the sweep has "
                             f"{worlds}")
        return list(range(int(r) * int(c)))
    return []


class _Recording:
    """The chosen worlds side by side in one .rrd: world i under /world/i, shifted along x."""

    def __init__(self, path: Path, worlds: list, batch, columns: int):
        import rerun as rr

        from .recorder.sink import FileWriter

        self.rr = rr
        self.path = str(path)
        self.closed = False
        self.rec = rr.RecordingStream("particledyn-sweep")
        self.writer = None
        if FileWriter.available():  # the file written here: a failed write comes back with its cause (Rerun's
            self.writer = FileWriter(self.path)  # own file sink blocked for ever on a full disk)
            self.rec.set_sinks(rr.FileSink(self.writer.sink_path))
        else:
            self.rec.save(self.path)
        self.worlds = worlds
        x = batch.positions(worlds[0])
        extent = float(np.ptp(x, axis=0).max()) if len(x) > 1 else 1.0
        gap = 1.5 * max(extent, 1e-3)
        k = np.arange(len(worlds))
        self.offsets = np.stack([(k % columns) * gap, np.zeros(len(k)), (k // columns) * gap], axis=1)
        got = batch.shards[0].spring_arrays()
        self.ends = None if got is None else got[0]

    def frame(self, batch) -> None:
        """One frame of the chosen worlds, each at its own time (worlds varying dt are at other times)."""
        rr = self.rr
        times = batch.times()
        for k, w in enumerate(self.worlds):
            self.rec.set_time("sim_time", duration=float(times[w]))  # (all were stamped with the first world's)
            x = batch.positions(w) + self.offsets[k]
            self.rec.log(f"world/{w}/particles", rr.Points3D(x, radii=0.005))
            if self.ends is not None:
                self.rec.log(f"world/{w}/springs", rr.LineStrips3D(x[self.ends], radii=0.001))

    def failure(self) -> str | None:
        """What went wrong writing the file (a full disk), naming it and the cause; None if nothing."""
        if self.writer is None or self.writer.error is None:
            return None
        from .recorder.sink import describe

        return f"cannot write the recording {self.path}: {describe(self.writer.error)}"

    def check(self, where: str) -> None:
        """SceneError if writing the file has failed, saying where the sweep stopped."""
        failed = self.failure()
        if failed is not None:
            raise SceneError(f"{failed}; the sweep stopped {where}")

    def close(self) -> None:
        """Closes the recording (its footer) and waits for the file to be complete."""
        if self.closed:
            return
        self.closed = True
        try:
            self.rec.disconnect()
        finally:
            if self.writer is not None:
                self.writer.finish()


#: What a sweep file's [sweep] table may set (the command line's options win), and their defaults.
_FILE_KEYS = {"scene": None, "worlds": None, "vary": None, "grid": False, "steps": None, "duration": None,
              "solver": None, "dt": None, "device": "cpu", "precision": "float32", "size": None, "seed": 0,
              "out": "sweep", "samples": 20}


def _check_file_value(what: str, key: str, value) -> None:
    """A [sweep] value of the type and range of its command-line option; SceneError naming it."""
    from . import validate

    if key in ("worlds", "steps", "size", "samples"):
        validate.count(value, what, minimum=1)
    elif key == "seed":
        validate.count(value, what, minimum=0)
    elif key in ("duration", "dt"):
        validate.positive(value, what)
    elif key == "grid":
        validate.boolean(value, what)
    elif key in ("scene", "solver", "device", "precision", "out") and not isinstance(value, str):
        raise SceneError(f"{what} must be a string, got {value!r}")


def apply_sweep_file(args) -> None:
    """Fills ``args`` from a sweep file (a TOML file with a ``[sweep]`` table) where the command line
    left them unset; ``vary`` is a table NAME = "LO:HI[:log]". A scene file (no ``[sweep]``) is
    left to the scene loader. Then the defaults."""
    path = Path(str(args.scene))
    table = None
    args.named = {}  # option -> how messages name it where the sweep file gave it
    if path.suffix.lower() == ".toml" and path.is_file():
        import tomllib

        try:
            data = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # (as scene files: a byte-order mark is no text)
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
            raise SceneError(f"{path}: not a readable TOML file ({e})") from None
        table = data.get("sweep")
        if table is not None and not isinstance(table, dict):
            raise SceneError(f"{path}: sweep must be a table: write [sweep]")
    if table is not None:
        unknown = sorted(set(table) - set(_FILE_KEYS))
        if unknown:
            raise SceneError(f"{path}: [sweep].{unknown[0]} is not a sweep setting (allowed: {', '.join(_FILE_KEYS)})")
        if "scene" not in table or not isinstance(table["scene"], str):
            raise SceneError(f"{path}: [sweep].scene must name a built-in scene or a scene file")
        scene = table["scene"]
        if scene.lower().endswith(".toml") and not Path(scene).is_absolute():
            scene = str(path.parent / scene)
        args.scene = scene
        vary = table.get("vary", {})
        if not isinstance(vary, dict):
            raise SceneError(f"{path}: [sweep.vary] must be a table of NAME = \"LO:HI[:log]\"")
        specs = []  # (a family's scale as a dotted key, stiffness_scale.bend = "1:2", is a table in TOML)
        for name, value in vary.items():
            for key, spec in ((f"{name}.{k}", v) for k, v in value.items()) if isinstance(value, dict) else [(name, value)]:
                if not isinstance(spec, str):
                    raise SceneError(f'{path}: [sweep.vary].{key} must be a string "LO:HI[:log]", got {spec!r}')
                parse_range(f"{key}={spec}", f"{path}: [sweep.vary].{key} = {spec!r}")  # (named by its key)
                specs.append(f"{key}={spec}")
        # the command line's --vary replaces the file's range of that name; the file's others are kept (they
        # were all dropped, in silence, by any --vary)
        given = {parse_range(spec)[0] for spec in args.vary}
        kept = [spec for spec in specs if spec.partition("=")[0] not in given]
        args.vary = list(args.vary) + kept
        for spec in kept:  # (messages named --vary: an option not given)
            args.named[f"vary.{spec.partition('=')[0]}"] = f"{path}: [sweep.vary].{spec.partition('=')[0]}"
        for key, value in table.items():  # typed as the command line's options (never coerced)
            _check_file_value(f"{path}: [sweep].{key}", key, value)
        if "steps" in table and "duration" in table:  # (as [scene]: the steps won, the duration was dropped)
            raise SceneError(f"{path}: [sweep] takes duration or steps, not both")
        if not args.grid:
            args.grid = bool(table.get("grid", False))
        for key in ("worlds", "steps", "duration", "solver", "dt", "device", "precision", "size", "seed", "out",
                    "samples"):
            if getattr(args, key) is None and key in table:
                if args.steps is not None and key == "duration" or args.duration is not None and key == "steps":
                    continue  # the command line chose the other one
                setattr(args, key, table[key])
                args.named[key] = f"{path}: [sweep].{key}"  # (the messages named --solver, --dt: options not given)
    for key, default in _FILE_KEYS.items():
        if key not in ("scene", "vary", "grid") and getattr(args, key) is None:
            setattr(args, key, default)
    if args.worlds is None:
        raise SceneError("sweep needs --worlds N (or worlds in the sweep file's [sweep] table)")


def run_sweep(args) -> int:
    """The sweep command (arguments from :func:`build_parser`); returns the exit status."""
    seed_given = getattr(args, "seed", None) is not None
    samples_given = getattr(args, "samples", None) is not None  # (the default 20 is cut to the steps; a given one not)
    apply_sweep_file(args)
    from .batch import BATCH_SOLVERS, Batch

    from .cli.inputs import resolve_scene  # (the module itself: the command line's package imports this one)

    from .quiet import init_warp

    init_warp(args.verbose)
    from .cli.inputs import check_device

    named = getattr(args, "named", {})
    # one line, before Warp looks the device up (and prints its errors)
    check_device(args.device, args.verbose, named.get("device", "--device"))
    scene = resolve_scene(args.scene)
    if seed_given or "seed" in named:  # (a scene without randomness ignored it, in silence)
        from .cli.inputs import check_seed

        check_seed(scene, args.seed, named.get("seed", "--seed"))
    builder = scene.builder(args.size, args.seed)
    from .batch import check_memory

    if isinstance(args.worlds, int) and args.worlds >= 1:  # (before the per-world values are allocated)
        grid = args.grid and args.vary
        total = args.worlds ** len(args.vary) if grid else args.worlds  # (a grid's product)
        if not grid or total <= 1 << 24:  # (a larger grid: sweep_values refuses it by its count)
            check_memory(builder, total, args.precision)
    values = sweep_values(args.vary, args.worlds, args.grid)
    worlds = len(next(iter(values.values()))) if values else args.worlds
    vary = {k: v for k, v in values.items()}
    asked = args.solver or (scene.solver if scene.solver in BATCH_SOLVERS else "symplectic-euler")
    solver = asked.strip().lower().replace("_", "-")  # (the names run takes: Verlet, implicit_euler)
    if solver not in BATCH_SOLVERS:
        raise SceneError(f"{named.get('solver', '--solver')} {asked!r}: a sweep runs {', '.join(BATCH_SOLVERS)}")
    from .cli.inputs import check_dt, scene_dt_name
    from .precision import resolve_precision

    precision = resolve_precision(args.precision)
    if "dt" in vary:
        in_file = "vary.dt" in named  # (the sweep file's [sweep.vary].dt)
        varied = named["vary.dt"] if in_file else "--vary dt=..."
        if args.dt is not None:
            raise SceneError(f"{named.get('dt', '--dt')} and {varied} exclude each other")
        if args.steps is None:
            raise SceneError(f"{varied} needs {'--steps or [sweep].steps' if in_file else '--steps'} (the worlds' "
                             "common step count)")
        validate.steps_in_range(vary["dt"], precision, varied if in_file else "--vary dt")  # (as --dt: never 0 or inf)
        dt, steps = None, args.steps
    else:
        dt = float(args.dt if args.dt is not None else scene.dt)
        if not (math.isfinite(dt) and dt > 0):
            raise SceneError(f"--dt must be finite and > 0, got {dt!r}")
        # (as run: below the precision's smallest normal number, or beyond its range)
        check_dt(dt, precision, named.get("dt", "--dt") if args.dt is not None else scene_dt_name(scene))
        if args.steps is not None:
            steps = args.steps
        else:
            duration = args.duration if args.duration is not None else scene.duration
            if duration / dt < 0.5:  # (as run: one step of dt was taken for any shorter duration)
                source = "--duration" if args.duration is not None else "the scene's duration"
                raise SceneError(f"{source} {duration:g} s is under half a step (dt = {dt:g} s): a run takes whole "
                                 f"steps; give a duration of at least {dt:g} s or a smaller --dt")
            steps = round(duration / dt)
    if steps < 1:
        raise SceneError(f"--steps must be >= 1, got {steps}")
    from .cli.inputs import MAX_STEPS

    if steps > MAX_STEPS:  # (as `particledyn run`: simulated time stops advancing beyond that)
        raise SceneError(f"the sweep would take {steps:.3g} steps: at most 2^52 = {MAX_STEPS:.3g}")
    if (samples_given or "samples" in named) and args.samples > steps:  # (it was cut to the steps, in silence)
        raise SceneError(f"{named.get('samples', '--samples')} {args.samples} is more than the {steps:,} steps: a "
                         f"sample is taken after a step; give at most {steps:,}")
    samples = max(1, min(int(args.samples), steps))
    out = Path(args.out)
    from .cli.paths import check_output_folder

    # a writable folder, its tables not there unless --force: before any work
    check_output_folder(args.out, OUTPUTS, force=args.force)
    recorded = _recorded(args, worlds)

    t0 = time.perf_counter()
    batch = Batch(builder, worlds, vary, device=args.device, precision=args.precision)
    built = time.perf_counter() - t0
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # what the checks above cannot see (a read-only file system, /proc)
        raise SceneError(f"--out {out}: cannot create the folder ({e.strerror or e})") from None
    recording = None
    if recorded:
        columns = int(args.record_grid.lower().partition("x")[2]) if args.record_grid else len(recorded)
        recording = _Recording(out / "worlds.rrd", recorded, batch, columns)
    progress = None
    try:  # (a Ctrl-C, a failed write: the recording is closed all the same, with its footer)
        if recording is not None:
            recording.frame(batch)
            recording.check("before the first step")
        d = batch.diagnostics()
        strain, speed = d[:, 3], d[:, 4]
        if not args.quiet and sys.stderr.isatty():
            try:
                from tqdm import tqdm

                progress = tqdm(total=steps * worlds, unit="world-step", unit_scale=True, file=sys.stderr,
                                leave=False)
            except ImportError:
                progress = None
        t1 = time.perf_counter()
        done = 0
        for k in range(samples):
            chunk = (steps * (k + 1)) // samples - done
            batch.run(solver, dt, chunk)
            done += chunk
            d = batch.diagnostics()
            strain, speed = np.maximum(strain, d[:, 3]), np.maximum(speed, d[:, 4])
            if recording is not None:
                recording.frame(batch)
                recording.check(f"at step {done:,} of {steps:,}")
            if progress is not None:
                progress.update(chunk * worlds)
        ran = time.perf_counter() - t1
    finally:
        if progress is not None:
            progress.close()
        if recording is not None:
            recording.close()
    failed = None if recording is None else recording.failure()  # (at its close: the tables are still written)
    columns = _table(batch, values, strain, speed, batch.other_potentials())
    if solver in ("rk45", "dop853"):  # each world's own internal steps
        counts = batch.internal_steps()
        columns["accepted_steps"], columns["rejected_steps"] = counts[:, 0], counts[:, 1]
    try:
        written = _write(out, columns) + (["worlds.rrd"] if recording is not None else [])
        if args.force:  # an earlier sweep's outputs that this one does not write are not left beside its own
            for name in OUTPUTS:
                if name not in written and ((out / name).is_file() or (out / name).is_symlink()):
                    (out / name).unlink()
    except OSError as e:  # a full disk, a file that became a folder
        raise SceneError(f"--out {out}: cannot write the table ({e.strerror or e}: {e.filename or out})") from None
    if failed is not None:
        raise SceneError(f"{failed}; the sweep ran its {steps:,} steps and {out / 'worlds.csv'} holds its table")
    if not args.quiet:
        bad = batch.blown_up()
        print(f"{_count(worlds, 'world')} x {_count(steps, 'step')} of {solver} in {ran:.3g} s with compilation "
              f"({worlds * steps / ran:.3g} world-steps/s; built in {built:.3g} s); {len(bad)} blew up; "
              f"{out / 'worlds.csv'}")
    return 0


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _table(batch, values: dict, strain, speed, others=None) -> dict:
    """The per-world columns (name -> list); ``others``: the potentials ``Batch.energies`` leaves out
    (``Batch.other_potentials``: the table's energy left them out, in silence: a rope's bending energy)."""
    n = batch.world_count
    e = batch.energies()
    if others is not None:
        e = dict(e, total=e["total"] + others)
    bad = np.zeros(n, dtype=bool)
    bad[batch.blown_up()] = True
    step = np.full(n, -1, dtype=np.int64)
    when = np.full(n, np.nan)
    particle = np.full(n, -1, dtype=np.int64)
    for w in np.flatnonzero(bad):  # only the worlds that blew up
        err = batch.failure(int(w))
        step[w], when[w], particle[w] = err.step, err.time, err.particle
    columns = {"world": np.arange(n)}
    columns.update({k: v for k, v in values.items()})
    columns.update({"steps": batch.step_counts(), "time": batch.times(), "energy": e["total"],
                    "kinetic_energy": e["kinetic"], "max_strain": strain, "max_speed": speed, "blew_up": bad,
                    "blowup_step": step, "blowup_time": when, "blowup_particle": particle})
    return columns


def _replace_whole(path: Path, write) -> None:
    """``write(temporary path)``, then the temporary file renamed to ``path``: a table is there whole
    or not at all (a full disk or a Ctrl-C while writing left a truncated table under the final
    name); the temporary file is removed if writing fails."""
    partial = path.with_name(f".{path.name}.partial")
    try:
        write(partial)
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise


#: Columns whose NaN means "none" (a world that did not blow up): an empty CSV cell, a Parquet null.
_MISSING_AS_NAN = ("blowup_time",)


def _write(out: Path, columns: dict) -> list[str]:
    """Writes the tables; returns the names written (worlds.parquet only where pyarrow is installed)."""
    names = list(columns)

    def cells(name):
        values = np.asarray(columns[name]).tolist()
        return ["" if v != v else v for v in values] if name in _MISSING_AS_NAN else values  # (v != v: NaN)

    rows = zip(*[cells(k) for k in names])

    def write_csv(path: Path) -> None:
        with open(path, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(names)
            writer.writerows(rows)

    _replace_whole(out / "worlds.csv", write_csv)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return ["worlds.csv"]
    table = pa.table({k: pa.array(np.asarray(v), from_pandas=k in _MISSING_AS_NAN) for k, v in columns.items()})
    _replace_whole(out / "worlds.parquet", lambda path: pq.write_table(table, path))
    return ["worlds.csv", "worlds.parquet"]
