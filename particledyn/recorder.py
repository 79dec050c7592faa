"""Rerun recordings of a running simulation (``.rrd`` files, a live viewer, or both).

    import particledyn as pd
    with pd.Recorder("run.rrd", system) as rec:      # static topology, colliders and frame 0
        for _ in range(100):
            system.run(solver, dt, 10)
            rec.log()                                 # one frame: the state after these steps

or in one call, ``pd.record(system, solver, dt, steps, "run.rrd", every=10)``.

**Off the simulation's critical path.** ``rec.log()`` runs a few small drawing kernels on the
simulation's device (a surface's shading, colours by strain or speed: ``kernels/recorder.py``),
copies the positions and colours to host memory and returns; a background thread hands the
copies to Rerun, whose own threads encode and write them, while the next ``system.run`` goes on.
The thread does no array work of its own (NumPy indexing would hold Python's GIL and stall the
next steps). On a CUDA device the copy is a device-side snapshot followed by an asynchronous copy
into pinned host memory on a stream of its own, so ``log()`` does not wait for the GPU either.
At most ``queue_size`` frames wait; a ``log()`` beyond that waits for the oldest (memory stays
bounded when logging cannot keep up). Energies, when logged, are computed in ``log()`` itself
(a few kernels and a read-back).

**Failures surface at once, in the caller's thread.** The file is written by this module from a
pipe that Rerun writes into, so a failed write (a full disk, ``/dev/full``, a file too large)
is seen with its cause; it, and any failure of the logging thread, is raised as
:class:`RecordingError` (a ``RuntimeError`` naming the file and the cause) by the next
``log()``, by :meth:`Recorder.check`, or by ``close()``, each failure once.

**Each frame stores the positions once**, as ``Points3D:positions`` of ``/world/<body>/particles``.
A body with a surface (a cloth's ``system.triangles``) is drawn from the same data: its static
``Mesh3D`` triangles sit on the same entity, and the default blueprint maps the mesh's vertex
positions to the points' positions (a visualizer component mapping, Rerun >= 0.28). The surface
is shaded by baked vertex colours (4 bytes a vertex; ``shading="normals"`` logs true normals, 12
bytes a vertex, ``shading=None`` flat). ``color_by="strain"`` or ``"speed"`` colours the
surface, the springs or the particles by spring strain (|l| - r) / r or particle speed [m/s].

Entities: ``/world`` (y up); ``/world/<body>/particles`` (Points3D, and the Mesh3D surface);
``/world/<body>/springs`` (LineStrips3D segments, when drawn); ``/world/colliders/plane_<k>``
(static quads); ``/metrics/energy/{kinetic,potential,total}`` [J]; ``/timing/step_ms`` (time per
step between frames) and ``/timing/log_ms`` (time spent in ``log()``) [ms];
``/coloring/max_<color_by>`` (the largest strain or speed of each frame); ``/log`` (errors).

**What to draw** is found through a small drawing protocol, never by names: a force with a
``segments()`` method (:class:`DrawsSegments`: ``Springs``, ``AngleSprings``) contributes the
particle index pairs it joins; a collider with an ``outline()`` method (:class:`DrawsOutline`)
returns shapes such as :class:`particledyn.colliders.PlaneOutline`, drawn by type.

**Quiet.** Rerun is imported when a recorder is created, never by ``import particledyn``; if
this module imports it first, Rerun's own log output is switched off (``RUST_LOG=off`` for the
import, unless ``RUST_LOG`` is set), so nothing Rerun logs reaches the terminal.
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
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import warp as wp

from .colliders import PlaneOutline
from .forces.springs import Springs

__all__ = ["Recorder", "RecordingError", "record", "vertex_normals", "DrawsSegments", "DrawsOutline"]

_SURFACE_COLOR = (90, 150, 220, 255)
_SPRING_COLOR = (200, 200, 200, 255)
_PARTICLE_COLOR = (240, 160, 60, 255)
_NAILED_COLOR = (220, 40, 40, 255)
_PLANE_COLOR = (120, 120, 120, 110)
_LIGHT = np.array([0.3, 1.0, 0.5]) / np.linalg.norm([0.3, 1.0, 0.5])  # baked shading: light from above

# Colour maps as anchor colours, interpolated to 256 entries: viridis (speed), coolwarm (strain).
_VIRIDIS = [(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)]
_COOLWARM = [(59, 76, 192), (144, 178, 254), (221, 221, 221), (245, 156, 125), (180, 4, 38)]
COLOR_BY = ("strain", "speed")
#: The automatic colour scale never goes below these (0.1 % strain, 1 mm/s): rounding noise stays neutral.
COLOR_FLOOR = {"strain": 1.0e-3, "speed": 1.0e-3}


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


# --- the drawing protocol ------------------------------------------------------------------------


@runtime_checkable
class DrawsSegments(Protocol):
    """A force that is drawn as lines between particles (``Springs``, ``AngleSprings``)."""

    def segments(self) -> np.ndarray:
        """Particle index pairs, shape [count, 2]."""


@runtime_checkable
class DrawsOutline(Protocol):
    """A collider that can be drawn: ``outline()`` returns shapes such as ``PlaneOutline``."""

    def outline(self) -> list:
        """The shapes to draw (static)."""


def drawn_segments(system) -> np.ndarray:
    """The unique particle index pairs that a system's forces ask to draw, shape [count, 2] (int64),
    in the forces' order (springs first), each line once."""
    parts = [np.asarray(f.segments(), dtype=np.int64).reshape(-1, 2) for f in system.forces
             if isinstance(f, DrawsSegments)]
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(parts), axis=1)  # (a, b) and (b, a) are the same line
    keys = pairs[:, 0] * max(system.particle_count, 1) + pairs[:, 1]
    _, first = np.unique(keys, return_index=True)
    return pairs[np.sort(first)]


# --- geometry helpers ----------------------------------------------------------------------------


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


def _colormap(anchors) -> np.ndarray:
    """A [256, 3] uint8 lookup table interpolated through the anchor colours."""
    anchors = np.asarray(anchors, dtype=np.float64)
    s = np.linspace(0.0, 1.0, len(anchors))
    t = np.linspace(0.0, 1.0, 256)
    return np.stack([np.interp(t, s, anchors[:, c]) for c in range(3)], axis=1).round().astype(np.uint8)


# --- what a frame shows, computed on the device -----------------------------------------------------


def _csr(items_of: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of a [k, arity] index array: offsets [count + 1] and the row of each slot, both int32."""
    flat = np.asarray(items_of, dtype=np.int64).reshape(-1)
    order = np.argsort(flat, kind="stable")
    offsets = np.zeros(count + 1, dtype=np.int32)
    np.cumsum(np.bincount(flat, minlength=count), out=offsets[1:])
    return offsets, (order // items_of.shape[1]).astype(np.int32)


class _Drawing:
    """Per-frame drawing data (kernels in ``kernels/recorder.py``), launched on the simulation's
    stream: surface shading, strain or speed, colours. ``fields`` names what each frame copies
    to the host: name -> (Warp dtype, shape)."""

    def __init__(self, system, *, triangles, segments, springs, color_by, color_range, shading, lut):
        from .kernels import recorder as kernels

        self.k = kernels
        dev = self.device = system.device
        n = self.count = system.particle_count
        self.color_by, self.shading = color_by, shading
        self.surface = triangles is not None
        self.lines = segments is not None
        f32, vec3 = wp.float32, wp.vec3
        self._empty_f = wp.empty(0, dtype=f32, device=dev)
        self._empty_v = wp.empty(0, dtype=vec3, device=dev)
        self._empty_i = wp.empty(0, dtype=wp.int32, device=dev)
        self.fields = {"x": (system.precision.vec3, (n,))}
        if self.surface:
            offsets, items = _csr(triangles, n)
            self._tri = (wp.array(offsets, dtype=wp.int32, device=dev), wp.array(items, dtype=wp.int32, device=dev))
            self._triangles = wp.array(triangles.astype(np.int32), dtype=wp.vec3i, device=dev)
            self._face = wp.empty(len(triangles), dtype=vec3, device=dev)
            if shading == "normals":
                self.fields["normals"] = (vec3, (n,))
            else:
                self._normals = wp.empty(n, dtype=vec3, device=dev) if shading == "baked" else self._empty_v
            if shading == "baked" or color_by is not None:
                self.fields["vertex_colors"] = (wp.uint32, (n,))
        self._range = color_range
        self._scale = self._empty_f  # the colour scale's running maximum
        if color_by is None:
            return
        self.fields["max"] = (f32, (1,))
        if not self.surface:
            self.fields["point_colors"] = (wp.uint32, (n,))
            self._nailed = wp.array(system.nailed.astype(np.int32), dtype=wp.int32, device=dev)
        m = len(segments) if self.lines else 0
        if self.lines:
            self.fields["line_colors"] = (wp.uint32, (m,))
            self._pairs = wp.array(segments.astype(np.int32), dtype=wp.vec2i, device=dev)
            self._segment_values = wp.empty(m, dtype=f32, device=dev)
        if color_by == "strain":
            ends = np.concatenate([f.ends for f in springs]).astype(np.int32)
            rest = np.concatenate([f.rest_length for f in springs])
            self._springs = (wp.array(ends, dtype=wp.vec2i, device=dev), wp.array(rest, dtype=f32, device=dev))
            self._strain_max = wp.empty(n, dtype=f32, device=dev)  # the largest |strain| at each particle
            offsets, items = _csr(ends, n)
            self._incident = (wp.array(offsets, dtype=wp.int32, device=dev), wp.array(items, dtype=wp.int32, device=dev))
            if self.lines:  # a segment's rest length: its spring's, or its length at the start (angle arms)
                x0 = system.positions()
                self._segment_rest = wp.array(_segment_rest(segments, ends, rest, x0), dtype=f32, device=dev)
        self._particle_values = wp.empty(n, dtype=f32, device=dev)
        self._scale = wp.zeros(1, dtype=f32, device=dev)
        self._partial = wp.empty(1024, dtype=f32, device=dev)
        self._frame_max = wp.empty(1, dtype=f32, device=dev)
        self._lut = wp.array(lut.astype(np.float32), dtype=vec3, device=dev)

    def compute(self, system, out: dict) -> None:
        """Launches the kernels of one frame, writing the fields (but "x") into ``out``."""
        k, dev, n = self.k, self.device, self.count
        x = system.x
        normals = self._empty_v
        if self.surface and self.shading is not None:
            normals = out["normals"] if self.shading == "normals" else self._normals
            wp.launch(k.face_normals, dim=self._face.shape[0], inputs=[self._triangles, x], outputs=[self._face],
                      device=dev)
            wp.launch(k.vertex_normals, dim=n, inputs=[*self._tri, self._face], outputs=[normals], device=dev)
            if self.shading == "normals":
                normals = self._empty_v  # the viewer lights the mesh: no baked shade
        if self.color_by is None:
            if "vertex_colors" in out:
                self._colorize(self._empty_f, normals, self._empty_i, out["vertex_colors"], n)
            return
        values, scale_of = self._values(system, x)
        self._max(scale_of, grow=True)
        self._max(values, grow=False, out=out["max"])
        if self.surface:
            self._colorize(self._particle_values, normals, self._empty_i, out["vertex_colors"], n)
        else:
            self._colorize(self._particle_values, self._empty_v, self._nailed, out["point_colors"], n)
        if self.lines:
            self._colorize(self._segment_values, self._empty_v, self._empty_i, out["line_colors"],
                           self._segment_values.shape[0])

    def _values(self, system, x):
        """Fills the drawn values; returns (the frame's values for the series, what the scale follows)."""
        k, dev, n = self.k, self.device, self.count
        if self.color_by == "speed":
            wp.launch(k.particle_speed, dim=n, inputs=[system.v], outputs=[self._particle_values], device=dev)
            if self.lines:
                wp.launch(k.segment_mean, dim=self._segment_values.shape[0], inputs=[self._pairs, self._particle_values],
                          outputs=[self._segment_values], device=dev)
            return self._particle_values, self._particle_values
        wp.launch(k.incident_strain, dim=n, inputs=[*self._incident, *self._springs, x],
                  outputs=[self._particle_values, self._strain_max], device=dev)
        if self.lines:
            wp.launch(k.spring_strain, dim=self._segment_values.shape[0], inputs=[self._pairs, self._segment_rest, x],
                      outputs=[self._segment_values], device=dev)
        # the scale follows what is shown: a surface's vertex means, else the lines, else the particles
        shown = self._particle_values if self.surface or not self.lines else self._segment_values
        return self._strain_max, shown  # the largest |strain| of any spring is the largest of the particles

    def _max(self, values, *, grow: bool, out=None) -> None:
        k, dev = self.k, self.device
        parts = self._partial[: max(1, min(self._partial.shape[0], values.shape[0]))]
        wp.launch(k.abs_max_partial, dim=parts.shape[0], inputs=[values], outputs=[parts], device=dev)
        wp.launch(k.reduce_max, dim=1, inputs=[parts, int(grow)],
                  outputs=[self._scale, self._frame_max if out is None else out], device=dev)

    def _colorize(self, values, normals, marked, colors_out, count: int) -> None:
        auto = self._range is None
        lo, hi = (0.0, 1.0) if auto else self._range
        base = _SURFACE_COLOR[:3] if self.surface else _PARTICLE_COLOR[:3]
        wp.launch(self.k.colorize, dim=count,
                  inputs=[self._lut if self.color_by is not None else self._empty_v, wp.vec3(*base), float(lo),
                          float(hi), int(auto), COLOR_FLOOR.get(self.color_by, 1.0), int(self.color_by == "strain"),
                          self._scale, wp.vec3(*_LIGHT),
                          marked, wp.vec3(*_NAILED_COLOR[:3]), values, normals],
                  outputs=[colors_out], device=self.device)


def _segment_rest(segments: np.ndarray, ends: np.ndarray, rest: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Rest length of each drawn segment [m]: its spring's (the first between the same particles), or
    for a segment that is no spring (an angle spring's arm) its length in ``x0``."""
    n = int(max(segments.max(initial=0), ends.max(initial=0))) + 1
    keys = np.sort(ends.astype(np.int64), axis=1) @ np.array([n, 1])
    order = np.argsort(keys, kind="stable")
    seg = np.sort(segments, axis=1) @ np.array([n, 1])
    pos = np.clip(np.searchsorted(keys[order], seg), 0, len(keys) - 1)
    found = keys[order][pos] == seg
    length = np.linalg.norm(x0[segments[:, 0]] - x0[segments[:, 1]], axis=1)
    return np.where(found, rest[order[pos]], length)


# --- host copies of each frame ---------------------------------------------------------------------


class _Slot(NamedTuple):
    device: dict  # name -> device array, written on the simulation's stream
    host: dict  # name -> pinned host array, filled on the copy stream
    done: wp.Event  # recorded on the copy stream after the copies


class _CpuSlot(NamedTuple):
    x: wp.array  # the frame's positions and velocities, copied by the caller
    v: wp.array
    out: dict  # name -> the drawing's output arrays, filled by the logging thread


class _CpuTicket(NamedTuple):
    slot: _CpuSlot
    system: object
    energies: bool  # the logging thread computes the frame's energies from the snapshot
    drawn: bool  # the caller drew the frame already (the first one)


class _Snapshot(NamedTuple):  # what the drawing kernels read of a system
    x: wp.array
    v: wp.array


class _HostCopies:
    """Each frame's positions and drawing fields, as NumPy arrays of their own for the logging thread.

    CPU: the first frame is drawn by the caller (which loads the drawing and energy kernels); after
    that ``take`` only copies x and v into a free slot (two memcpys) and the logging thread runs the
    drawing kernels (and, if asked, the energies) on that snapshot while the next steps run on the
    other core. CUDA: ``take`` snapshots the positions and runs the drawing kernels into a slot's
    device arrays on the simulation's stream (ordered before the next steps), then copies the slot
    into pinned host memory on a stream of its own, which overlaps the next steps; ``wait`` (in the
    logging thread) waits for that copy. At most ``slots`` frames are in flight; ``take`` waits for a
    free slot beyond that.
    """

    def __init__(self, system, drawing: _Drawing, *, slots: int):
        self.device = wp.get_device(system.device)
        self.drawing = drawing
        self.warm = False  # CPU: the first frame was drawn by the caller
        fields = drawing.fields
        self._free = queue.Queue()
        if not self.device.is_cuda:
            for _ in range(slots):
                out = {name: wp.empty(shape, dtype=dtype, device=self.device) for name, (dtype, shape) in fields.items()
                       if name != "x"}
                self._free.put(_CpuSlot(wp.empty_like(system.x), wp.empty_like(system.v), out))
            return
        self._stream = wp.Stream(self.device)
        for _ in range(slots):
            dev = {name: wp.empty(shape, dtype=dtype, device=self.device) for name, (dtype, shape) in fields.items()}
            host = {name: wp.empty(shape, dtype=dtype, device="cpu", pinned=True) for name, (dtype, shape) in fields.items()}
            self._free.put(_Slot(dev, host, wp.Event(self.device)))

    @property
    def deferred(self) -> bool:
        """Whether the next ``take`` leaves the drawing (and the energies) to the logging thread."""
        return not self.device.is_cuda and self.warm

    def take(self, system, *, energies: bool = False):
        """Draws the current state and starts copying it (CPU after the first frame: copies the state
        for the logging thread to draw, and with ``energies`` to compute the energies of); returns a
        ticket for :meth:`wait`."""
        if not self.device.is_cuda:
            slot = self._free.get()  # waits while every slot is still being logged
            wp.copy(slot.x, system.x)
            wp.copy(slot.v, system.v)
            drawn = not self.warm
            if drawn:  # the first frame: drawn here, so that the drawing kernels load in this thread
                self.drawing.compute(_Snapshot(slot.x, slot.v), slot.out)
                self.warm = True
            return _CpuTicket(slot, system, energies, drawn)
        slot = self._free.get()
        main = wp.get_stream(self.device)
        wp.copy(slot.device["x"], system.x, stream=main)
        self.drawing.compute(system, slot.device)
        self._stream.wait_stream(main)
        for name, a in slot.device.items():
            wp.copy(slot.host[name], a, stream=self._stream)
        self._stream.record_event(slot.done)
        return slot

    def wait(self, ticket) -> dict:
        """The NumPy arrays of a ticket (each its own copy; "energies": (kinetic, potential) [J] when
        the logging thread computed them)."""
        if isinstance(ticket, _CpuTicket):
            slot, system = ticket.slot, ticket.system
            try:
                if not ticket.drawn:
                    self.drawing.compute(_Snapshot(slot.x, slot.v), slot.out)
                copies = {name: np.array(a.numpy(), copy=True) for name, a in slot.out.items()}
                copies["x"] = np.array(slot.x.numpy(), copy=True)
                if ticket.energies:
                    copies["energies"] = (system.kinetic_energy(slot.v), system.potential_energy(slot.x))
            finally:
                self._free.put(slot)
            return copies
        with wp.ScopedDevice(self.device):  # this thread's CUDA context
            wp.synchronize_event(ticket.done)
        copies = {name: np.array(a.numpy(), copy=True) for name, a in ticket.host.items()}
        self._free.put(ticket)
        return copies

    def release(self, ticket) -> None:
        """Gives a ticket's slot back without drawing or copying (a frame that will not be written)."""
        if isinstance(ticket, _CpuTicket):
            self._free.put(ticket.slot)
        elif isinstance(ticket, _Slot):
            with wp.ScopedDevice(self.device):
                wp.synchronize_event(ticket.done)
            self._free.put(ticket)


# --- the file writer: Rerun writes into a pipe, this module into the file ----------------------------


class _FileWriter:
    """Copies what Rerun's file sink writes into a pipe to the file, so that a failed write is an
    ``OSError`` seen here (with its errno), not a line that Rerun prints. After a failure the pipe is
    still drained (Rerun never blocks), and the failure is kept in ``error``."""

    def __init__(self, path: str):
        self.path = path
        self.error: OSError | None = None
        self.bytes_written = 0
        self._created = not os.path.exists(path)
        self._file = open(path, "wb", buffering=0)  # noqa: SIM115 (closed by the pump)
        self._read_fd, self.write_fd = os.pipe()
        self.sink_path = f"/dev/fd/{self.write_fd}"
        self._thread = threading.Thread(target=self._pump, name=f"particledyn-rrd-writer:{path}", daemon=True)
        self._thread.start()

    @staticmethod
    def available() -> bool:
        return os.name == "posix" and os.path.isdir("/dev/fd")

    def _pump(self) -> None:
        try:
            while True:
                data = os.read(self._read_fd, 1 << 20)
                if not data:
                    break
                if self.error is None:
                    try:
                        view = memoryview(data)
                        while view:
                            view = view[self._file.write(view):]
                        self.bytes_written += len(data)
                    except OSError as e:
                        self.error = e
        finally:
            os.close(self._read_fd)
            try:
                self._file.close()
            except OSError as e:
                self.error = self.error or e

    def finish(self, timeout: float = 60.0) -> None:
        """Closes the write end (after Rerun closed its own) and waits for the rest to be written."""
        if self.write_fd is not None:
            os.close(self.write_fd)
            self.write_fd = None
        self._thread.join(timeout)

    def discard(self) -> None:
        """Finishes, and removes the file if this writer created it and nothing was written (a
        recording that never started leaves nothing behind)."""
        self.finish(timeout=5.0)
        if self._created and self.bytes_written == 0 and os.path.isfile(self.path):
            try:
                os.remove(self.path)
            except OSError:
                pass


def _describe(error: BaseException) -> str:
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    return f"{type(error).__name__}: {error}"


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
    ticket: object  # from _HostCopies.take
    energies: tuple[float, float] | None  # kinetic, potential [J]
    step_ms: float | None  # wall time per step since the last frame (CPU) [ms]
    log_ms: float | None  # time spent in log() [ms]
    events: tuple | None  # CUDA timing events (previous frame's, this frame's) and the steps between


class _Message(NamedTuple):
    text: str


class Recorder:
    """Writes a simulation into a Rerun recording: a file, a live viewer, or both.

    Args:
        path: ``.rrd`` file to write, or None (then ``spawn`` or ``connect``).
        system: The system to record. Given here, the recording opens at once (static data and
            frame 0: see :meth:`open`); otherwise call :meth:`open` before logging.
        body: Name of the simulated body: entities go under ``/world/<body>/``.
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
        queue_size: Frames that may wait for the logging thread before ``log()`` waits.
        max_springs: Limit for ``springs=None``.
        flush_every: Send the buffered time series every this many frames.
        normals, max_normals: Older options: ``normals=True`` is ``shading="normals"``,
            ``normals=False`` is ``shading=None``; ``max_normals`` is ignored.
        application_id, recording_id: Rerun identifiers (a fresh recording id if None).

    Raises:
        RecordingError: the file cannot be created, no viewer can be spawned (no display) or
            none listens at ``connect``.
        ValueError: no destination, or an unknown ``color_by`` or ``shading``.
    """

    def __init__(self, path=None, system=None, *, body: str = "body", spawn: bool = False,
                 connect: str | None = None, color_by: str | None = None, color_range=None,
                 springs: bool | None = None, shading: str | None = "baked", energy: bool = True,
                 queue_size: int = 4, max_springs: int = 200_000, flush_every: int = 64,
                 normals: bool | None = None, max_normals: int | None = None,
                 application_id: str = "particledyn", recording_id: str | None = None):
        if path is not None and not str(path):
            raise ValueError("Recorder: path is empty (give a .rrd file name, or None with spawn/connect)")
        if path is None and not spawn and not connect:
            raise ValueError("Recorder needs a path, spawn=True or a connect URL")
        if color_by is not None and color_by not in COLOR_BY:
            raise ValueError(f"Recorder: color_by must be one of {COLOR_BY} or None, got {color_by!r}")
        if normals is not None:
            shading = "normals" if normals else None
        if shading not in ("baked", "normals", None):
            raise ValueError(f"Recorder: shading must be 'baked', 'normals' or None, got {shading!r}")
        if color_range is not None:
            lo, hi = (float(v) for v in color_range)
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise ValueError(f"Recorder: color_range must be finite (low, high) with high > low, "
                                 f"got {color_range!r}")
            color_range = (lo, hi)
        rr = _import_rerun()
        self._rr = rr
        self.path = None if path is None else str(path)
        self.body = str(body).strip("/") or "body"
        self.color_by = color_by
        self.color_range = color_range
        self.springs = springs
        self.shading = shading
        self.energy = energy
        self.max_springs = int(max_springs)
        self.flush_every = max(1, int(flush_every))
        self.queue_size = max(1, int(queue_size))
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
        self._worker: threading.Thread | None = None
        self._writer: _FileWriter | None = None
        self._grpc = bool(spawn or connect)

        self.rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
        sinks = []
        try:
            if self.path is not None:
                if _FileWriter.available():
                    self._writer = _FileWriter(self.path)
                    sinks.append(rr.FileSink(self._writer.sink_path))
                else:
                    sinks.append(rr.FileSink(self.path))
            if spawn:
                self._spawn_viewer()
                sinks.append(rr.GrpcSink())
            if connect:
                _check_reachable(connect)
                sinks.append(rr.GrpcSink(connect))
            self.rec.set_sinks(*sinks)
        except OSError as e:
            self._abandon()
            raise RecordingError(f"cannot create the recording {self.path}: {_describe(e)}", path=self.path,
                                 cause=e) from None
        except (RecordingError, ConnectionError) as e:
            self._abandon()
            if isinstance(e, RecordingError):
                raise
            raise RecordingError(str(e), path=connect, cause=e) from None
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
        if self.system is not None:
            raise RuntimeError("Recorder.open: this recording is already open")
        if self.closed:
            raise RecordingError(f"the recording {self.path} is closed", path=self.path)
        spring_forces = [f for f in system.forces if isinstance(f, Springs) and f.spring_count]
        if self.color_by == "strain" and not spring_forces:
            raise ValueError("Recorder: color_by='strain' needs springs, and the system has none")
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

        drawing = _Drawing(system, triangles=self._triangles, segments=self._segments, springs=spring_forces,
                           color_by=self.color_by, color_range=self.color_range, shading=self.shading,
                           lut=_colormap(_COOLWARM if self.color_by == "strain" else _VIRIDIS))
        self._copies = _HostCopies(system, drawing, slots=self.queue_size + 1)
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
        system = self.system if system is None else system
        if system.particle_count != self._count:
            raise ValueError(f"Recorder.log: the system has {system.particle_count} particles, the recording "
                             f"{self._count}; start a new recording for a changed scene")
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
        self._put(_Frame(frame, float(system.time), ticket, energies, step_ms, log_ms, events))
        self.frame_count += 1
        end = time.perf_counter()
        self.log_seconds += end - now
        self._last_wall = end

    def log_frame(self, system=None) -> None:
        """The same as :meth:`log` (the older name)."""
        self.log(system)

    def run(self, solver, dt: float, steps: int, *, every: int = 1) -> None:
        """Takes ``steps`` steps of ``dt`` [s] through ``system.run``, logging a frame after every
        ``every`` steps and after the last one."""
        if self.system is None:
            raise RuntimeError("Recorder.run: call open(system) first (or pass the system to Recorder)")
        every = int(every)
        if every < 1:
            raise ValueError(f"Recorder.run: every must be >= 1, got {every}")
        done, steps = 0, int(steps)
        while done < steps:
            chunk = min(every, steps - done)
            self.system.run(solver, dt, chunk)
            done += chunk
            self.log()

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
            self._error = RecordingError(f"cannot write the recording {self.path}: {_describe(e)}",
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
                self._error = RecordingError(f"cannot write the recording {self.path}: {_describe(e)}",
                                             path=self.path, cause=e)
            else:
                self._error = RecordingError(f"the recording {self.path or 'stream'}: {what} failed: {_describe(e)}",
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
        if self._segments is not None:
            rec.log(f"{self.body_root}/springs", rr.LineStrips3D.from_fields(
                strips=_segments(x, self._segments), colors=a.get("line_colors")))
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
        """Draws the colliders' outlines: planes as translucent quads sized to the scene (static)."""
        rr = self._rr
        shapes = [s for c in system.colliders if isinstance(c, DrawsOutline) for s in c.outline()]
        planes = [s for s in shapes if isinstance(s, PlaneOutline) and len(s.points)]
        if not planes:
            return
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
    with Recorder(path, system, **options) as rec:
        rec.run(solver, dt, steps, every=every)
    return rec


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
    """LineStrips3D strips for segments (particle index pairs), built as one Arrow array of Rerun's
    ``LineStrip3D`` layout, list<fixed_size_list<float32, 3>> (no Python loop per segment)."""
    import pyarrow as pa

    seg = x[ends.reshape(-1)]  # [2 m, 3] float32, a fresh array
    point = pa.list_(pa.field("item", pa.float32(), nullable=False), 3)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(seg.reshape(-1), type=pa.float32()), type=point)
    offsets = pa.array(np.arange(0, len(seg) + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=pa.list_(pa.field("item", point, nullable=False)))
