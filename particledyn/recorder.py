"""Rerun recordings of a running simulation (``.rrd`` files, or a live viewer).

    from particledyn.recorder import Recorder
    with Recorder("cloth.rrd", body="cloth") as rec:
        rec.open(system)                       # static topology, colliders, frame 0
        for frame in range(1, 101):
            for _ in range(10):
                solver.step(system, dt)
            rec.log_frame(system)              # positions on the "frame" and "sim_time" timelines

Entities: ``/world`` (y up), ``/world/<body>/particles`` (Points3D), ``/world/<body>/surface``
(Mesh3D: static triangles, per-frame vertex positions) when the system has ``triangles``,
``/world/<body>/springs`` (LineStrips3D segments) when it has springs and no surface (or on
request), ``/world/colliders/plane_<k>`` (static quads), ``/metrics/energy/{kinetic,potential,
total}`` [J], ``/timing/step_ms`` and ``/timing/log_ms`` [ms]. The default blueprint puts a 3-D
view beside the time series.

Rerun is imported when a recorder is created, never by ``import particledyn``. Every frame logs
fresh copies of the simulation's arrays (``system.positions()`` copies): the Rerun batcher keeps
references to logged NumPy buffers until it flushes, so logging a live buffer would corrupt
earlier frames.
"""

from __future__ import annotations

import time
import uuid

import numpy as np
import warp as wp

__all__ = ["Recorder", "vertex_normals"]

_SURFACE_COLOR = (90, 150, 220, 255)
_SPRING_COLOR = (200, 200, 200, 255)
_PARTICLE_COLOR = (240, 160, 60, 255)
_NAILED_COLOR = (220, 40, 40, 255)
_PLANE_COLOR = (120, 120, 120, 110)


def _quad(point: np.ndarray, normal: np.ndarray, half_box: np.ndarray) -> np.ndarray:
    """Corners [4, 3] (float32) of a square patch of the plane (point, unit normal) that covers a box
    of half-extents ``half_box`` [m] seen along the normal."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    hu, hw = np.abs(u) @ half_box, np.abs(w) @ half_box
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    return np.array([point + a * hu * u + b * hw * w for a, b in corners], dtype=np.float32)


def vertex_normals(x: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit vertex normals [n, 3] (float32): area-weighted sums of the incident faces' normals."""
    x = np.asarray(x, dtype=np.float32)
    t = triangles
    face = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])  # |face| = 2 area
    idx = t.reshape(-1)
    n = len(x)
    out = np.empty((n, 3), dtype=np.float32)
    for axis in range(3):  # three bincounts, not a loop over vertices
        out[:, axis] = np.bincount(idx, weights=np.repeat(face[:, axis], 3), minlength=n)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.where(norm > 0, norm, 1.0)


def _collider_planes(collider) -> tuple[np.ndarray, np.ndarray] | None:
    """(points, normals) of a plane collider as NumPy arrays [k, 3], or None if it is not one."""
    for pts, nrm in (("points", "normals"), ("plane_points", "plane_normals"), ("point", "normal")):
        if hasattr(collider, pts) and hasattr(collider, nrm):
            p, n = getattr(collider, pts), getattr(collider, nrm)
            p = p.numpy() if hasattr(p, "numpy") else p
            n = n.numpy() if hasattr(n, "numpy") else n
            p = np.array(p, dtype=np.float64).reshape(-1, 3)
            n = np.array(n, dtype=np.float64).reshape(-1, 3)
            if len(p) == len(n) and len(p):
                return p, n
    return None


class Recorder:
    """Writes a simulation into a Rerun recording: a file, a live viewer, or both.

    Args:
        path: ``.rrd`` file to write, or None.
        body: Name of the simulated body: entities go under ``/world/<body>/``.
        spawn: Also stream to a newly spawned Rerun viewer.
        connect: Also stream to a running viewer at this gRPC URL
            (e.g. ``rerun+http://127.0.0.1:9876/proxy``).
        springs: Draw springs as line segments: True, False, or None for "when there is no
            surface mesh and at most ``max_springs`` springs".
        energy: Log kinetic, potential and total energy each frame (a few kernel launches).
        normals: Log vertex normals of the surface mesh each frame (shading): True, False, or None
            for "up to ``max_normals`` vertices" (they cost about 0.3 s per million vertices).
        max_springs: Limit for ``springs=None``.
        flush_every: Send the buffered time series every this many frames.
        application_id, recording_id: Rerun identifiers (a fresh recording id if None).
    """

    def __init__(self, path=None, *, body: str = "body", spawn: bool = False, connect: str | None = None,
                 springs: bool | None = None, energy: bool = True, max_springs: int = 200_000,
                 normals: bool | None = None, max_normals: int = 250_000,
                 flush_every: int = 64, application_id: str = "particledyn", recording_id: str | None = None):
        import rerun as rr

        if path is None and not spawn and not connect:
            raise ValueError("Recorder needs a path, spawn=True or a connect URL")
        self._rr = rr
        self.path = None if path is None else str(path)
        self.body = str(body).strip("/") or "body"
        self.springs = springs
        self.energy = energy
        self.max_springs = int(max_springs)
        self.normals = normals
        self.max_normals = int(max_normals)
        self._log_normals = False
        self.flush_every = max(1, int(flush_every))
        #: Frames logged so far (the next frame's index on the "frame" timeline).
        self.frame_count = 0
        #: Wall time spent inside the recorder [s].
        self.log_seconds = 0.0
        self.closed = False
        self._series = {}  # entity -> (frames, times, values), sent in batches
        self._buffered = 0
        self._last_wall = None
        self._last_step = 0
        self._ends = None
        self._has_surface = False
        self._triangles = None

        self.blueprint = self.default_blueprint()
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
        sinks = []
        if self.path is not None:
            sinks.append(rr.FileSink(self.path))
        if spawn:
            self.rec.spawn(connect=False)
            sinks.append(rr.GrpcSink())
        if connect:
            _check_reachable(connect)
            sinks.append(rr.GrpcSink(connect))
        if len(sinks) == 1 and self.path is not None:
            self.rec.save(self.path, default_blueprint=self.blueprint)
        else:
            self.rec.set_sinks(*sinks, default_blueprint=self.blueprint)

    def default_blueprint(self):
        """The default layout: the 3-D scene beside energy and step-time plots."""
        import rerun.blueprint as rrb

        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="/world", name="scene"),
                rrb.Vertical(rrb.TimeSeriesView(origin="/metrics", name="energy [J]"),
                             rrb.TimeSeriesView(origin="/timing", name="time per step [ms]")),
                column_shares=[3, 2],
            ),
            collapse_panels=True,
        )

    # --- the recording's life ----------------------------------------------------------------

    def open(self, system, *, log_first_frame: bool = True) -> "Recorder":
        """Logs static data (view coordinates, topology, colliders) and, by default, frame 0."""
        rr, rec = self._rr, self.rec
        t0 = time.perf_counter()
        root = f"/world/{self.body}"
        rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        n = system.particle_count
        nailed = system.nailed
        colors = np.tile(np.array(_PARTICLE_COLOR, dtype=np.uint8), (n, 1))
        colors[nailed] = _NAILED_COLOR
        x0 = system.positions()
        scale = float(np.max(np.ptp(x0, axis=0))) if n > 1 else 1.0
        triangles = getattr(system, "triangles", None)
        radius = self._particle_radius(system, x0, scale) * (0.5 if triangles is not None else 1.0)
        rec.log(f"{root}/particles", rr.Points3D.from_fields(radii=np.float32(radius), colors=colors), static=True)

        self._has_surface = triangles is not None and len(triangles) > 0
        if self._has_surface:
            self._triangles = np.ascontiguousarray(triangles, dtype=np.int64)
            self._log_normals = self.normals if self.normals is not None else n <= self.max_normals
            rec.log(f"{root}/surface", rr.Mesh3D.from_fields(
                triangle_indices=np.ascontiguousarray(triangles, dtype=np.uint32), albedo_factor=_SURFACE_COLOR),
                static=True)
        ends = self._spring_ends(system)
        draw = self.springs if self.springs is not None else (
            not self._has_surface and ends is not None and len(ends) <= self.max_springs)
        if draw and ends is not None and len(ends):
            self._ends = ends
            rec.log(f"{root}/springs", rr.LineStrips3D.from_fields(radii=np.float32(0.2 * radius),
                                                                   colors=_SPRING_COLOR), static=True)
        self._log_colliders(system, x0)
        for name in ("kinetic", "potential", "total"):
            rec.log(f"/metrics/energy/{name}", rr.SeriesLines(names=name), static=True)
        rec.log("/timing/step_ms", rr.SeriesLines(names="wall time per step"), static=True)
        rec.log("/timing/log_ms", rr.SeriesLines(names="logging per frame"), static=True)
        self.log_seconds += time.perf_counter() - t0
        if log_first_frame:
            self.log_frame(system)
        return self

    def log_frame(self, system) -> None:
        """Logs the system's current positions (and energies, step time) as the next frame.

        The step time is the wall time since the previous frame divided by the steps taken
        (not logged for frame 1, whose steps include compiling or loading the kernels).
        """
        wp.synchronize_device(system.device)  # the steps since the last frame are done
        now = time.perf_counter()
        rr, rec = self._rr, self.rec
        frame = self.frame_count
        steps = system.step_count - self._last_step
        step_ms = None
        if self._last_wall is not None and steps > 0 and frame > 1:  # frame 1 includes the kernels' compile
            step_ms = 1e3 * (now - self._last_wall) / steps
        rec.set_time("frame", sequence=frame)
        rec.set_time("sim_time", duration=float(system.time))
        root = f"/world/{self.body}"
        x = np.ascontiguousarray(system.positions(), dtype=np.float32)  # a fresh copy, never a live buffer
        rec.log(f"{root}/particles", rr.Points3D.from_fields(positions=x))
        if self._has_surface:
            normals = vertex_normals(x, self._triangles) if self._log_normals else None
            rec.log(f"{root}/surface", rr.Mesh3D.from_fields(vertex_positions=x, vertex_normals=normals))
        if self._ends is not None:
            rec.log(f"{root}/springs", rr.LineStrips3D.from_fields(strips=_segments(x, self._ends)))
        t = float(system.time)
        if self.energy:
            ke, pe = system.kinetic_energy(), system.potential_energy()
            self._add_series("/metrics/energy/kinetic", ke, frame, t)
            self._add_series("/metrics/energy/potential", pe, frame, t)
            self._add_series("/metrics/energy/total", ke + pe, frame, t)
        if step_ms is not None:
            self._add_series("/timing/step_ms", step_ms, frame, t)
        self.frame_count += 1
        self._last_step = system.step_count
        if self._buffered >= 5 * self.flush_every:
            self._flush_series()
        end = time.perf_counter()
        if frame > 0:  # frame 0's logging includes compiling the energy kernels
            self._add_series("/timing/log_ms", 1e3 * (end - now), frame, t)
        self.log_seconds += end - now
        self._last_wall = end

    def log_error(self, message: str) -> None:
        """Logs an error message (e.g. an InstabilityError) at the current time under ``/log``."""
        self.rec.log("/log", self._rr.TextLog(str(message), level=self._rr.TextLogLevel.ERROR))

    def close(self) -> None:
        """Sends buffered time series and closes the recording (writes the file's footer).

        Raises:
            RuntimeError: if a live viewer could not be reached; the file is closed all the same.
        """
        if self.closed:
            return
        t0 = time.perf_counter()
        error = None
        try:
            self._flush_series()
            self.rec.flush()
        except RuntimeError as e:  # a gRPC sink that never connected
            error = e
        finally:
            self.rec.disconnect()
            self.closed = True
            self.log_seconds += time.perf_counter() - t0
        if error is not None:
            raise RuntimeError(f"streaming to the Rerun viewer failed: {error}") from None

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is not None and not self.closed:
            try:
                self.log_error(f"{type(exc).__name__}: {exc}")
            except Exception:
                pass
        self.close()

    # --- helpers ---------------------------------------------------------------------------------

    @staticmethod
    def _particle_radius(system, x0: np.ndarray, scale: float) -> float:
        """A drawing radius [m]: a tenth of the typical spring length, or of the mean spacing."""
        ends = Recorder._spring_ends(system)
        if ends is not None and len(ends):
            sample = ends[:: max(1, len(ends) // 4096)]
            typical = float(np.median(np.linalg.norm(x0[sample[:, 0]] - x0[sample[:, 1]], axis=1)))
            if typical > 0:
                return 0.1 * typical
        extents = np.ptp(x0, axis=0) if len(x0) > 1 else np.zeros(3)
        spread = extents[extents > 1e-9]
        if not len(spread):
            return 0.02
        spacing = float(np.prod(spread) / len(x0)) ** (1.0 / len(spread))
        return max(1e-4, min(0.1 * spacing, 0.02 * scale))

    @staticmethod
    def _spring_ends(system) -> np.ndarray | None:
        ends = [f.ends for f in system.forces if getattr(f, "name", "") == "springs" and hasattr(f, "ends")]
        return np.concatenate(ends) if ends else None

    def _log_colliders(self, system, x0: np.ndarray) -> None:
        """Draws plane colliders as translucent quads sized to the scene (static)."""
        rr = self._rr
        planes = [p for p in (_collider_planes(c) for c in getattr(system, "colliders", [])) if p is not None]
        if not planes:
            return
        points = np.concatenate([p for p, _ in planes])
        normals = np.concatenate([n for _, n in planes])
        normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        # the region to show: the particles and the planes' points, grown a little
        lo = np.minimum(x0.min(axis=0), points.min(axis=0))
        hi = np.maximum(x0.max(axis=0), points.max(axis=0))
        half_box = 0.5 * (hi - lo) + np.maximum(0.1 * (hi - lo).max(), 0.25)
        center = 0.5 * (lo + hi)
        quad = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        for k, (p, n) in enumerate(zip(points, normals)):  # a loop over planes (a handful), not particles
            foot = center - np.dot(center - p, n) * n
            verts = _quad(foot, n, half_box)
            self.rec.log(f"/world/colliders/plane_{k}", rr.Mesh3D(
                vertex_positions=verts, triangle_indices=quad,
                vertex_normals=np.repeat(n[None, :].astype(np.float32), 4, axis=0),
                albedo_factor=_PLANE_COLOR), static=True)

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


def _check_reachable(url: str, timeout: float = 2.0) -> None:
    """Raises ConnectionError unless something listens at the host and port of a gRPC URL."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.split("+", 1)[1] if url.startswith("rerun+") else url)
    host, port = parts.hostname, parts.port or (443 if parts.scheme == "https" else 9876)
    if host is None:
        raise ConnectionError(f"{url!r} is not a gRPC URL such as rerun+http://127.0.0.1:9876/proxy")
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as e:
        raise ConnectionError(f"no Rerun viewer or server listens at {url} ({e.strerror or e})") from None


def _segments(x: np.ndarray, ends: np.ndarray):
    """LineStrips3D strips for springs, built as one Arrow array (no Python loop per spring)."""
    import pyarrow as pa
    import rerun as rr

    seg = x[ends.reshape(-1)]  # [2 m, 3] float32, a fresh array
    inner = pa.FixedSizeListArray.from_arrays(
        pa.array(seg.reshape(-1), type=pa.float32()), type=pa.list_(pa.field("item", pa.float32(), nullable=False), 3))
    offsets = pa.array(np.arange(0, len(seg) + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=rr.components.LineStrip3DBatch._ARROW_DATATYPE)
