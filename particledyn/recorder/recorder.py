"""The recorder: a Rerun recording stream, its logging thread, and the frames that go into it.

:class:`Recorder` opens the stream and its sinks (a file through :class:`.sink.FileWriter`, a
spawned or running viewer), logs the static data and frame 0, and then one frame per
:meth:`Recorder.log`; a background thread turns the staged copies (:mod:`.staging`) into Rerun
data. Rerun is imported here, on the first recorder, never by ``import particledyn``.
"""

from __future__ import annotations

import atexit
import os
import queue
import sys
import threading
import time
import uuid
import weakref
from typing import NamedTuple

import numpy as np
import warp as wp

from .. import validate
from ..colliders import PlaneOutline
from ..errors import SceneError
from ..forces.springs import Springs
from .drawing import (_COOLWARM, _NAILED_COLOR, _PARTICLE_COLOR, _PLANE_COLOR, _SHAPE_COLOR, _SPRING_COLOR,
                      _SURFACE_COLOR, _VIRIDIS, COLOR_BY, Drawing, DrawsOutline, DrawsSegments, ShapePoses, _colormap,
                      _quad, drawn_segments, segment_strips, z_to)
from .sink import FileWriter, check_reachable, describe
from .staging import HostCopies

__all__ = ["Recorder", "RecordingError", "record"]


class RecordingError(RuntimeError):
    """A recording could not be written or streamed: names the file (or viewer) and the cause.

    Attributes:
        path: The ``.rrd`` file (or viewer URL) concerned, or None.
        cause: The underlying exception (e.g. an ``OSError`` with ``errno`` ENOSPC), or None.
    """

    def __init__(self, message: str, *, path: str | None = None, cause: BaseException | None = None):
        super().__init__(message)
        self.path = path
        self.cause = cause



_RERUN = None


def _import_rerun():
    """Imports Rerun with its own log output off (unless RUST_LOG says otherwise)."""
    global _RERUN
    if _RERUN is None:
        quiet = "rerun" not in sys.modules and "RUST_LOG" not in os.environ
        if quiet:
            os.environ["RUST_LOG"] = "off"  # Rerun sets up its logging when it is imported
        try:
            import rerun
            import rerun.blueprint  # noqa: F401
        finally:
            if quiet:
                del os.environ["RUST_LOG"]
        _RERUN = rerun
        # after Rerun's own exit handler is registered, so that this one runs first (last in, first out)
        atexit.register(_close_open_recorders)
    return _RERUN


_OPEN: "weakref.WeakSet[Recorder]" = weakref.WeakSet()


def _close_open_recorders() -> None:
    """Closes recordings left open at exit, so that their files are complete (footer written)."""
    for rec in list(_OPEN):
        try:
            rec.close()
        except Exception:
            pass



# --- what the logging thread does --------------------------------------------------------------------


class _Frame(NamedTuple):
    index: int
    time: float  # simulated time [s]
    ticket: object  # from HostCopies.take
    energies: tuple[float, float] | None  # kinetic, potential [J]
    step_ms: float | None  # wall time per step since the last frame (CPU) [ms]
    log_ms: float | None  # time spent in log() [ms]
    events: tuple | None  # CUDA timing events (previous frame's, this frame's) and the steps between
    poses: tuple | None = None  # the moving shapes' centers [k, 3] and quaternions [k, 4] at `time`


class _Message(NamedTuple):
    text: str


def _check_system(system, color_by, what: str) -> None:
    """Refuses a system the recording cannot show (``color_by="strain"`` without springs), before any file is made."""
    validate.system(system, what)
    if color_by == "strain" and not any(isinstance(f, Springs) and f.spring_count for f in system.forces):
        raise SceneError("Recorder: color_by='strain' needs springs, and the system has none")


#: The most frames a recording keeps in flight (``queue_size``): each holds a copy of the state and of its
#: drawing, allocated when the recording opens.
MAX_QUEUE = 1024


class Recorder:
    """Writes a simulation into a Rerun recording: a file, a live viewer, or both.

    Args:
        path: ``.rrd`` file to write, or None (then ``spawn`` or ``connect``).
        system: The system to record. Given here, the recording opens at once (static data and
            frame 0: see :meth:`open`); otherwise call :meth:`open` before logging.
        body: Name of the simulated body: entities go under ``/world/<body>/`` (letters, digits, ``_``,
            ``-`` and ``.``: one path part, not ``.`` or ``..``).
        spawn: Also stream to a newly spawned Rerun viewer (needs a display).
        connect: Also stream to a running viewer at this gRPC URL
            (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
        color_by: ``"strain"`` (of the springs, (|l| - r) / r; a surface vertex gets the mean of
            its springs), ``"speed"`` (of the particles [m/s]) or None (fixed colours).
        color_range: (low, high) values mapped to the ends of the colour scale, or None for
            automatic: 0 to the largest speed so far, or +-the largest |strain| so far (a
            surface's vertex means), at least ``COLOR_FLOOR`` (1 mm/s, 0.1 % strain).
        springs: Draw springs (the forces' ``segments()``) as lines: True, False, or None for "when
            there is no surface and at most ``max_springs`` segments". Lines store both ends.
        shading: How a surface is shaded: ``"baked"`` (vertex colours lit from above, 4 bytes a
            vertex and frame), ``"normals"`` (vertex normals for the viewer's lighting, 12 bytes),
            or None (flat).
        energy: Log kinetic, potential and total energy each frame (a few kernels per frame).
        queue_size: Frames that may wait for the logging thread before ``log()`` waits (1 to
            :data:`MAX_QUEUE`; each holds a copy of the state).
        max_springs: Limit for ``springs=None``.
        flush_every: Send the buffered time series every this many frames.
        overwrite: Replace ``path`` if it exists (by default an existing file is refused, as the
            command line refuses it without ``--force``).
        application_id, recording_id: Rerun identifiers (a fresh recording id if None).

    Raises:
        RecordingError: the file exists (without ``overwrite``) or cannot be created, no viewer
            can be spawned (no display) or none listens at ``connect``.
        SceneError: an option of the wrong type or value, named (no destination, an unknown ``color_by`` or
            ``shading``, ``queue_size=0``, ``body=None`` ...), before any file is touched.
    """

    def __init__(self, path=None, system=None, *, body: str = "body", spawn: bool = False,
                 connect: str | None = None, color_by: str | None = None, color_range=None,
                 springs: bool | None = None, shading: str | None = "baked", energy: bool = True,
                 queue_size: int = 4, max_springs: int = 200_000, flush_every: int = 64,
                 overwrite: bool = False,
                 application_id: str = "particledyn", recording_id: str | None = None):
        if path is not None:
            path = validate.path(path, "Recorder: path")
        if system is not None:
            _check_system(system, color_by, "Recorder: system")  # (before the file is touched)
        # flags are booleans: overwrite="no" is truthy (it replaced the file), never parsed or coerced
        overwrite = validate.boolean(overwrite, "Recorder: overwrite")
        spawn = validate.boolean(spawn, "Recorder: spawn")
        energy = validate.boolean(energy, "Recorder: energy")
        if springs is not None:
            springs = validate.boolean(springs, "Recorder: springs")
        if path is None and not spawn and not connect:
            raise SceneError("Recorder needs a path, spawn=True or a connect URL")
        # counts and names are checked, never coerced (int() clamped or truncated them, or failed inside)
        # (each frame in flight holds a copy of the state, allocated at open: 10**9 of them exhausted the memory)
        queue_size = validate.count(queue_size, "Recorder: queue_size", minimum=1, maximum=MAX_QUEUE)
        flush_every = validate.count(flush_every, "Recorder: flush_every", minimum=1)
        max_springs = validate.count(max_springs, "Recorder: max_springs")
        validate.entity_name(body, "Recorder: body")  # (one path part: "" and ".." made odd entity paths)
        for name, value in (("application_id", application_id), ("recording_id", recording_id)):
            if value is not None and not isinstance(value, str):
                raise SceneError(f"Recorder: {name} must be a string, got {validate.short(value)}")
        if color_by is not None and color_by not in COLOR_BY:
            raise SceneError(f"Recorder: color_by must be one of {COLOR_BY} or None, got {color_by!r}")
        if shading not in ("baked", "normals", None):
            raise SceneError(f"Recorder: shading must be 'baked', 'normals' or None, got {shading!r}")
        if color_range is not None:
            lo, hi = validate.reals(color_range, 2, "Recorder: color_range")  # (a number is read as (c, c): refused)
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise SceneError(f"Recorder: color_range must be finite (low, high) with high > low, "
                                 f"got {color_range!r}")
            if color_by is None:  # (the scale was dropped, in silence)
                raise SceneError("Recorder: color_range sets the scale of color_by ('strain' or 'speed'), and "
                                 "color_by is None")
            color_range = (float(lo), float(hi))
        if path is not None and not overwrite and os.path.isfile(path):  # a device (/dev/null) is written to
            raise RecordingError(f"the recording {path} already exists: pass overwrite=True to replace it",
                                 path=str(path), cause=FileExistsError(str(path)))
        rr = _import_rerun()
        self._rr = rr
        self.path = None if path is None else str(path)
        self.body = body
        self.color_by = color_by
        self.color_range = color_range
        self.springs = springs
        self.shading = shading
        self.energy = energy
        self.max_springs = max_springs
        self.flush_every = flush_every
        self.queue_size = queue_size
        #: The system being recorded (set by :meth:`open`).
        self.system = None
        #: Frames logged so far (the next frame's index on the "frame" timeline).
        self.frame_count = 0
        #: Wall time spent in the caller's thread inside the recorder [s] (what the simulation pays).
        self.log_seconds = 0.0
        #: Wall time the logging thread spent turning frames into Rerun data [s] (overlapped).
        self.background_seconds = 0.0
        self.closed = False
        self._error: RecordingError | None = None
        self._reported = False
        self._series = {}  # entity -> (frames, times, values), sent in batches
        self._buffered = 0
        self._last_wall = None
        self._last_step = 0
        self._last_event = None
        self._queue: queue.Queue | None = None
        self._poses: ShapePoses | None = None  # the moving shapes (None: none moves)
        self._moving_entities: list[str] = []
        self._worker: threading.Thread | None = None
        self._writer: FileWriter | None = None
        self._grpc = bool(spawn or connect)

        self.rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
        sinks = []
        try:
            if self.path is not None:
                if FileWriter.available():
                    self._writer = FileWriter(self.path)
                    sinks.append(rr.FileSink(self._writer.sink_path))
                else:
                    sinks.append(rr.FileSink(self.path))
            if spawn:
                self._spawn_viewer()
                sinks.append(rr.GrpcSink())
            if connect:
                check_reachable(connect)
                sinks.append(rr.GrpcSink(connect))
            self.rec.set_sinks(*sinks)
        except (RecordingError, ConnectionError) as e:  # (before OSError: a ConnectionError is one)
            self._abandon()
            if isinstance(e, RecordingError):
                raise
            raise RecordingError(str(e), path=connect, cause=e) from None
        except OSError as e:
            self._abandon()
            raise RecordingError(f"cannot create the recording {self.path}: {describe(e)}", path=self.path,
                                 cause=e) from None
        except Exception as e:
            self._abandon()
            raise RecordingError(f"cannot start the recording {self.path or connect or 'viewer'}: {e}",
                                 path=self.path, cause=e) from None
        _OPEN.add(self)
        if system is not None:
            try:
                self.open(system)
            except BaseException:
                try:
                    self.close()
                except RecordingError:
                    pass
                raise

    def _spawn_viewer(self) -> None:
        """Starts a Rerun viewer, failing at once where it cannot show a window."""
        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise RecordingError("cannot spawn a Rerun viewer: no display (neither DISPLAY nor WAYLAND_DISPLAY "
                                 "is set); record to a file and open it elsewhere, or connect to a running viewer")
        env_set = "RUST_LOG" not in os.environ
        if env_set:
            os.environ["RUST_LOG"] = "off"  # the viewer process inherits this: no log lines on our terminal
        try:
            self.rec.spawn(connect=False)
        except RuntimeError as e:
            raise RecordingError(f"cannot spawn a Rerun viewer: {str(e).strip().splitlines()[0]}", cause=e) from None
        finally:
            if env_set:
                del os.environ["RUST_LOG"]

    def _abandon(self) -> None:
        """Undoes a half-made start: closes the stream and the file writer."""
        self.closed = True
        try:
            self.rec.disconnect()
        except Exception:
            pass
        if self._writer is not None:
            self._writer.discard()

    def default_blueprint(self, surface_entity: str | None = None, coloring: bool = False):
        """The default layout: the 3-D scene beside energy and step-time plots.

        Args:
            surface_entity: An entity holding Points3D positions and a static Mesh3D: its mesh
                takes its vertex positions from the points' positions (stored once).
            coloring: Also plot the colour scale's ``/coloring`` series.
        """
        rr = self._rr
        rrb = rr.blueprint
        overrides = None
        if surface_entity is not None:
            mapping = rrb.encodings.VisualizerComponentMapping(
                target="Mesh3D:vertex_positions", source_kind=rrb.encodings.ComponentSourceKind.SourceComponent,
                source_component="Points3D:positions")
            overrides = {surface_entity: [rr.Points3D.from_fields().visualizer(),
                                          rr.Mesh3D.from_fields().visualizer(mappings=[mapping])]}
        plots = [rrb.TimeSeriesView(origin="/metrics", name="energy [J]"),
                 rrb.TimeSeriesView(origin="/timing", name="time [ms]")]
        if coloring:
            plots.append(rrb.TimeSeriesView(origin="/coloring", name=f"largest {self.color_by}"))
        return rrb.Blueprint(
            rrb.Horizontal(rrb.Spatial3DView(origin="/world", name="scene", overrides=overrides),
                           rrb.Vertical(*plots), column_shares=[3, 2]),
            collapse_panels=True,
        )

    # --- the recording's life ----------------------------------------------------------------

    def open(self, system, *, log_first_frame: bool = True) -> "Recorder":
        """Logs static data (view coordinates, topology, colliders, the blueprint) and, by default,
        frame 0 (the current state); starts the logging thread. Returns the recorder."""
        _check_system(system, self.color_by, "Recorder.open: system")
        if self.system is not None:
            raise RuntimeError("Recorder.open: this recording is already open")
        if self.closed:
            raise RecordingError(f"the recording {self.path} is closed", path=self.path)
        spring_forces = [f for f in system.forces if isinstance(f, Springs) and f.spring_count]
        rr, rec = self._rr, self.rec
        t0 = time.perf_counter()
        self.system = system
        root = f"/world/{self.body}"
        self._particles = f"{root}/particles"
        n = system.particle_count
        self._count = n
        x0 = system.positions()
        triangles = system.triangles
        self._triangles = (np.ascontiguousarray(triangles, dtype=np.int64)
                           if triangles is not None and len(triangles) else None)
        surface = self._triangles is not None
        segments = drawn_segments(system) if self.springs or (self.springs is None and not surface) else None
        draw = segments is not None and len(segments) and (self.springs or len(segments) <= self.max_springs)
        self._segments = segments if draw else None
        self._nailed = system.nailed

        rec.send_blueprint(self.default_blueprint(self._particles if surface else None, self.color_by is not None),
                           make_active=False, make_default=True)
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        scale = float(np.max(np.ptp(x0, axis=0))) if n > 1 else 1.0
        radius = self._particle_radius(x0, scale, system) * (0.5 if surface else 1.0)
        colors = np.tile(np.array(_PARTICLE_COLOR, dtype=np.uint8), (n, 1))
        colors[self._nailed] = _NAILED_COLOR
        per_frame_point_colors = self.color_by is not None and not surface
        rec.log(self._particles, rr.Points3D.from_fields(
            radii=np.float32(radius), colors=None if per_frame_point_colors else colors), static=True)
        if surface:  # per-frame vertex colours (baked shading, colouring) carry the colour themselves
            tinted = self.shading != "baked" and self.color_by is None
            rec.log(self._particles, rr.Mesh3D.from_fields(
                triangle_indices=np.ascontiguousarray(self._triangles, dtype=np.uint32),
                albedo_factor=_SURFACE_COLOR if tinted else None), static=True)
        if self._segments is not None:
            per_frame_line_colors = self.color_by is not None
            rec.log(f"{root}/springs", rr.LineStrips3D.from_fields(
                radii=np.float32(0.2 * radius), colors=None if per_frame_line_colors else _SPRING_COLOR), static=True)
        self._log_colliders(system, x0)
        for name in ("kinetic", "potential", "total"):
            rec.log(f"/metrics/energy/{name}", rr.SeriesLines(names=name), static=True)
        rec.log("/timing/step_ms", rr.SeriesLines(names="wall time per step"), static=True)
        rec.log("/timing/log_ms", rr.SeriesLines(names="in log() per frame"), static=True)
        if self.color_by is not None:
            unit = "" if self.color_by == "strain" else " [m/s]"
            rec.log(f"/coloring/max_{self.color_by}", rr.SeriesLines(names=f"largest {self.color_by}{unit}"),
                    static=True)

        drawing = Drawing(system, triangles=self._triangles, segments=self._segments, springs=spring_forces,
                           color_by=self.color_by, color_range=self.color_range, shading=self.shading,
                           lut=_colormap(_COOLWARM if self.color_by == "strain" else _VIRIDIS))
        slots = self.queue_size + 1
        need = slots * (HostCopies.slot_bytes(system, drawing) + 4096)  # (and each array's own overhead)
        available = validate.physical_memory()
        if available is not None and need > available // 2:  # (before the copies: an allocation past it was killed)
            raise SceneError(f"Recorder: queue_size = {self.queue_size}: {slots} copies of the state and its drawing "
                             f"need about {need / 1e9:.3g} GB, more than half of the {available / 1e9:.3g} GB of "
                             f"memory; give a smaller queue_size")
        self._copies = HostCopies(system, drawing, slots=slots)
        self._cuda = self._copies.device.is_cuda
        self._queue = queue.Queue(maxsize=self.queue_size)
        self._worker = threading.Thread(target=self._work, name=f"particledyn-recorder:{self.path}", daemon=True)
        self._worker.start()
        self._last_step = system.step_count
        self.log_seconds += time.perf_counter() - t0
        if log_first_frame:
            self.log()
        return self

    def log(self, system=None) -> None:
        """Logs the system's current state as the next frame, on the "frame" and "sim_time" timelines.

        Returns once the state is copied (and the energies computed); the rest happens in the
        background. The step time logged is the wall time per step since the previous frame
        (not for frame 1, whose steps include compiling or loading the kernels).

        Raises:
            RecordingError: an earlier frame could not be written (the file and the cause).
        """
        self.check()
        if self.system is None:
            raise RuntimeError("Recorder.log: call open(system) first (or pass the system to Recorder)")
        if self.closed:
            raise RecordingError(f"the recording {self.path} is closed", path=self.path)
        system = self.system if system is None else validate.system(system, "Recorder.log: system")
        if system.particle_count != self._count:
            raise SceneError(f"Recorder.log: the system has {system.particle_count} particles, the recording "
                             f"{self._count}; start a new recording for a changed scene")
        mine = self.system
        if (system.precision.name, str(system.device)) != (mine.precision.name, str(mine.device)):
            # (the copy into the recording's buffers failed inside Warp, and held one of them for good: a few
            # such calls and log() waited for ever)
            raise SceneError(f"Recorder.log: the system is {system.precision.name} on {system.device}, the "
                             f"recording's {mine.precision.name} on {mine.device}; start a new recording for it")
        now = time.perf_counter()
        frame = self.frame_count
        steps = system.step_count - self._last_step
        step_ms = events = None
        if self._cuda:
            event = wp.Event(self._copies.device, enable_timing=True)
            wp.get_stream(self._copies.device).record_event(event)
            if self._last_event is not None and steps > 0 and frame > 1:
                events = (self._last_event, event, steps)
            self._last_event = event
        elif self._last_wall is not None and steps > 0 and frame > 1:  # frame 1: the kernels' compile
            step_ms = 1e3 * (now - self._last_wall) / steps
        deferred = self._copies.deferred  # CPU: the logging thread draws and computes the energies
        energies = (system.kinetic_energy(), system.potential_energy()) if self.energy and not deferred else None
        ticket = self._copies.take(system, energies=self.energy and deferred)
        self._last_step = system.step_count
        end = time.perf_counter()
        log_ms = 1e3 * (end - now) if frame > 0 else None  # frame 0's includes compiling the energy kernels
        poses = self._poses.at(float(system.time)) if self._poses is not None else None
        self._put(_Frame(frame, float(system.time), ticket, energies, step_ms, log_ms, events, poses))
        self.frame_count += 1
        end = time.perf_counter()
        self.log_seconds += end - now
        self._last_wall = end

    def run(self, solver, dt: float, steps: int, *, every: int = 1) -> None:
        """Takes ``steps`` steps of ``dt`` [s] through ``system.run``, logging a frame after every
        ``every`` steps and after the last one (the library's frame loop,
        :func:`particledyn.loop.simulate`, as the command line runs it)."""
        if self.system is None:
            raise RuntimeError("Recorder.run: call open(system) first (or pass the system to Recorder)")
        steps = validate.count(steps, "Recorder.run: steps")  # (int() ran 2.5 steps as 2, every=1.5 as 1)
        every = validate.count(every, "Recorder.run: every", minimum=1)
        from ..loop import simulate

        simulate(self.system, solver, dt, steps, every=every, recorder=self, energies=False)

    def log_error(self, message: str) -> None:
        """Logs an error message (e.g. an InstabilityError) under ``/log``, at the last frame's time."""
        if self._worker is None or self.closed:
            self.rec.log("/log", self._rr.TextLog(str(message), level=self._rr.TextLogLevel.ERROR))
        else:
            self._put(_Message(str(message)))

    def check(self) -> None:
        """Raises :class:`RecordingError` if writing the recording has failed since the last check
        (the background threads keep the failure until it is raised here, by ``log`` or ``close``)."""
        if self._reported:
            return
        if self._error is None and self._writer is not None and self._writer.error is not None:
            e = self._writer.error
            self._error = RecordingError(f"cannot write the recording {self.path}: {describe(e)}",
                                         path=self.path, cause=e)
        if self._error is not None:
            self._reported = True
            raise self._error

    def close(self) -> None:
        """Writes every queued frame, sends the buffered time series and closes the recording (the
        file's footer); waits for the file to be complete.

        Raises:
            RecordingError: writing failed (and was not yet raised), or a live viewer could not be
                reached; the file is closed all the same.
        """
        if self.closed:
            return
        t0 = time.perf_counter()
        try:
            if self._worker is not None and self._worker.is_alive():
                self._put(None)
                self._worker.join()
            if self._error is None:
                try:
                    self._flush_series()
                except Exception as e:
                    self._fail("sending the time series", e)
            if self._grpc:
                try:
                    self.rec.flush(timeout_sec=10.0)
                except Exception as e:  # a gRPC sink that never connected
                    if self._error is None:
                        self._error = RecordingError(f"streaming to the Rerun viewer failed: {e}", cause=e)
        finally:
            self.closed = True
            _OPEN.discard(self)
            try:
                self.rec.disconnect()  # writes the footer
            finally:
                if self._writer is not None:
                    self._writer.finish()
                self.log_seconds += time.perf_counter() - t0
        self.check()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self.close()
            return
        if not self.closed and not isinstance(exc, RecordingError):
            try:
                self.log_error(f"{type(exc).__name__}: {exc}")
            except Exception:
                pass
        try:
            self.close()
        except RecordingError:
            pass  # the exception in flight is the one to see

    # --- the logging thread --------------------------------------------------------------------------

    def _put(self, item) -> None:
        while True:  # wait for room, but not forever if the logging thread has died
            try:
                self._queue.put(item, timeout=0.5)
                return
            except queue.Full:
                if not self._worker.is_alive():
                    self.check()
                    raise RecordingError(f"the recording {self.path}: the logging thread stopped", path=self.path)

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                if isinstance(item, _Frame):
                    self._copies.release(item.ticket)  # gives its slot back
                continue  # keep draining: the caller learns of the failure from log() or check()
            t0 = time.perf_counter()
            try:
                if isinstance(item, _Message):
                    self.rec.log("/log", self._rr.TextLog(item.text, level=self._rr.TextLogLevel.ERROR))
                else:
                    self._write_frame(item)
            except Exception as e:
                self._fail(f"logging frame {getattr(item, 'index', '?')}", e)
            self.background_seconds += time.perf_counter() - t0

    def _fail(self, what: str, e: BaseException) -> None:
        if self._error is None:
            if self._writer is not None and self._writer.error is not None:
                e = self._writer.error
                self._error = RecordingError(f"cannot write the recording {self.path}: {describe(e)}",
                                             path=self.path, cause=e)
            else:
                self._error = RecordingError(f"the recording {self.path or 'stream'}: {what} failed: {describe(e)}",
                                             path=self.path, cause=e)

    def _write_frame(self, frame: _Frame) -> None:
        rr, rec = self._rr, self.rec
        a = self._copies.wait(frame.ticket)
        x = a["x"] if a["x"].dtype == np.float32 else a["x"].astype(np.float32)
        t = frame.time
        rec.set_time("frame", sequence=frame.index)
        rec.set_time("sim_time", duration=t)
        rec.log(self._particles, rr.Points3D.from_fields(positions=x, colors=a.get("point_colors")))
        if "vertex_colors" in a or "normals" in a:
            rec.log(self._particles, rr.Mesh3D.from_fields(vertex_colors=a.get("vertex_colors"),
                                                           vertex_normals=a.get("normals")))
        if frame.poses is not None:
            for entity, c, q in zip(self._moving_entities, *frame.poses):
                rec.log(entity, rr.Transform3D(translation=c, quaternion=q))
        if self._segments is not None:
            rec.log(f"{self.body_root}/springs", rr.LineStrips3D.from_fields(
                strips=segment_strips(x, self._segments), colors=a.get("line_colors")))
        if "max" in a:
            self._add_series(f"/coloring/max_{self.color_by}", float(a["max"][0]), frame.index, t)
        energies = frame.energies if frame.energies is not None else a.get("energies")
        if energies is not None:
            ke, pe = energies
            self._add_series("/metrics/energy/kinetic", ke, frame.index, t)
            self._add_series("/metrics/energy/potential", pe, frame.index, t)
            self._add_series("/metrics/energy/total", ke + pe, frame.index, t)
        step_ms = frame.step_ms
        if frame.events is not None:
            start, end, steps = frame.events
            with wp.ScopedDevice(self._copies.device):
                step_ms = wp.get_event_elapsed_time(start, end, synchronize=True) / steps
        if step_ms is not None:
            self._add_series("/timing/step_ms", step_ms, frame.index, t)
        if frame.log_ms is not None:
            self._add_series("/timing/log_ms", frame.log_ms, frame.index, t)
        if self._buffered >= 5 * self.flush_every:
            self._flush_series()
        if self._writer is not None and self._writer.error is not None:
            raise self._writer.error

    @property
    def body_root(self) -> str:
        return f"/world/{self.body}"

    # --- helpers ---------------------------------------------------------------------------------

    @staticmethod
    def _particle_radius(x0: np.ndarray, scale: float, system) -> float:
        """A drawing radius [m]: a tenth of the typical segment length, or of the mean spacing."""
        segments = next((np.asarray(f.segments()).reshape(-1, 2) for f in system.forces
                         if isinstance(f, DrawsSegments) and len(f.segments())), None)
        if segments is not None:
            sample = segments[:: max(1, len(segments) // 4096)]
            typical = float(np.median(np.linalg.norm(x0[sample[:, 0]] - x0[sample[:, 1]], axis=1)))
            if typical > 0:
                return 0.1 * typical
        extents = np.ptp(x0, axis=0) if len(x0) > 1 else np.zeros(3)
        spread = extents[extents > 1e-9]
        if not len(spread):
            return 0.02
        spacing = float(np.prod(spread) / len(x0)) ** (1.0 / len(spread))
        return max(1e-4, min(0.1 * spacing, 0.02 * scale))

    def _log_colliders(self, system, x0: np.ndarray) -> None:
        """Draws the colliders' outlines: planes as translucent quads sized to the scene, shapes
        (:class:`~particledyn.shapes.ShapeOutline`) as spheres, boxes, capsules and meshes. Static
        ones are logged once; a moving shape's pose (``Transform3D``) is logged with each frame."""
        shapes = [s for c in system.colliders if isinstance(c, DrawsOutline) for s in c.outline()]
        planes = [s for s in shapes if isinstance(s, PlaneOutline) and len(s.points)]
        if planes:
            self._log_planes(planes, x0)
        from ..shapes import ShapeOutline

        solids = [s for s in shapes if isinstance(s, ShapeOutline) and s.kind in ("sphere", "box", "capsule", "mesh")]
        if solids:
            self._log_shapes(solids, system)

    def _log_planes(self, planes: list, x0: np.ndarray) -> None:
        rr = self._rr
        points = np.concatenate([np.asarray(p.points, dtype=np.float64).reshape(-1, 3) for p in planes])
        normals = np.concatenate([np.asarray(p.normals, dtype=np.float64).reshape(-1, 3) for p in planes])
        normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        # the region to show: the particles and the planes' points, grown a little
        lo = np.minimum(x0.min(axis=0), points.min(axis=0))
        hi = np.maximum(x0.max(axis=0), points.max(axis=0))
        half_box = 0.5 * (hi - lo) + np.maximum(0.1 * (hi - lo).max(), 0.25)
        center = 0.5 * (lo + hi)
        quad = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        for k, (p, n) in enumerate(zip(points, normals)):  # a loop over planes (a handful), not particles
            foot = center - np.dot(center - p, n) * n
            self.rec.log(f"/world/colliders/plane_{k}", rr.Mesh3D(
                vertex_positions=_quad(foot, n, half_box), triangle_indices=quad,
                vertex_normals=np.repeat(n[None, :].astype(np.float32), 4, axis=0),
                albedo_factor=_PLANE_COLOR), static=True)

    def _log_shapes(self, shapes: list, system) -> None:
        """Each shape at ``/world/colliders/<kind>_<k>``: its geometry in its own frame (static) and
        its pose (a ``Transform3D``: static, or per frame for a moving shape)."""
        rr, rec = self._rr, self.rec
        solid = rr.components.FillMode.Solid
        counts: dict = {}
        moving = []
        for s in shapes:  # a loop over shapes (a handful)
            k = counts[s.kind] = counts.get(s.kind, -1) + 1
            entity = f"/world/colliders/{s.kind}_{k}"
            if s.kind == "sphere":
                rec.log(entity, rr.Ellipsoids3D(half_sizes=[s.size], colors=_SHAPE_COLOR, fill_mode=solid), static=True)
            elif s.kind == "box":
                rec.log(entity, rr.Boxes3D(half_sizes=[s.size], colors=_SHAPE_COLOR, fill_mode=solid), static=True)
            elif s.kind == "capsule":  # Rerun's capsule runs from its translation along +z: from -size to +size
                length = 2.0 * float(np.linalg.norm(s.size))
                turn = z_to(s.size) if length > 0.0 else np.array([[0.0, 0.0, 0.0, 1.0]])
                rec.log(entity, rr.Capsules3D(lengths=[length], radii=[s.radius], translations=[-s.size],
                                              quaternions=turn, colors=_SHAPE_COLOR, fill_mode=solid), static=True)
            else:
                rec.log(entity, rr.Mesh3D(vertex_positions=s.vertices.astype(np.float32),
                                          triangle_indices=s.faces.astype(np.uint32), albedo_factor=_SHAPE_COLOR),
                        static=True)
                continue  # meshes are static and placed by their vertices
            if s.motion is not None or np.any(s.velocity) or np.any(s.angular_velocity):
                moving.append((entity, s))
            else:
                rec.log(entity, rr.Transform3D(translation=s.center), static=True)
        if moving:
            self._moving_entities = [e for e, _ in moving]
            self._poses = ShapePoses([s for _, s in moving], system.precision)

    def _add_series(self, entity: str, value: float, frame: int, t: float) -> None:
        frames, times, values = self._series.setdefault(entity, ([], [], []))
        frames.append(frame)
        times.append(t)
        values.append(float(value))
        self._buffered += 1

    def _flush_series(self) -> None:
        """Sends each buffered scalar history in one ``send_columns`` call (far cheaper than a log per value)."""
        rr = self._rr
        for entity, (frames, times, values) in self._series.items():
            if not values:
                continue
            self.rec.send_columns(
                entity,
                indexes=[rr.TimeColumn("frame", sequence=np.array(frames, dtype=np.int64)),
                         rr.TimeColumn("sim_time", duration=np.array(times, dtype=np.float64))],
                columns=rr.Scalars.columns(scalars=np.array(values, dtype=np.float64)),
            )
            frames.clear(), times.clear(), values.clear()
        self._buffered = 0


def record(system, solver, dt: float, steps: int, path=None, *, every: int = 1, **options) -> Recorder:
    """Records ``steps`` steps of ``dt`` [s] of ``system`` with ``solver`` into ``path`` (a ``.rrd``
    file, or None with ``spawn=True`` / ``connect=URL``): frame 0 and a frame after every ``every``
    steps and after the last. ``options`` go to :class:`Recorder`. Returns the closed recorder
    (``frame_count``, ``log_seconds``)."""
    validate.system(system, "record: system"), validate.solver(solver, "record: solver")
    validate.time_step(dt, "record: time step dt"), validate.count(steps, "record: steps")
    validate.count(every, "record: every", minimum=1)
    # a step refused before the first one (its precision, its stability) touches no file, as on the command line
    validate.step_in_range(dt, system.precision, "record: time step dt")
    system.preflight(solver, dt)
    with Recorder(path, system, **options) as rec:
        rec.run(solver, dt, steps, every=every)
    return rec
