"""What a frame shows: the drawing protocol, colour maps, and the per-frame drawing kernels'
launcher (surface shading, strain or speed, colours; kernels in ``kernels/recorder.py``).

Nothing here imports Rerun: the arrays built here are handed to it by :mod:`.recorder`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
import warp as wp

from ..kernels.modules import typed_launch

__all__ = ["DrawsSegments", "DrawsOutline", "ShapePoses", "drawn_segments", "vertex_normals", "COLOR_BY",
           "COLOR_FLOOR"]

_SURFACE_COLOR = (90, 150, 220, 255)
_SPRING_COLOR = (200, 200, 200, 255)
_PARTICLE_COLOR = (240, 160, 60, 255)
_NAILED_COLOR = (220, 40, 40, 255)
_PLANE_COLOR = (120, 120, 120, 110)
_SHAPE_COLOR = (150, 155, 165, 255)
_LIGHT = np.array([0.3, 1.0, 0.5]) / np.linalg.norm([0.3, 1.0, 0.5])  # baked shading: light from above

# Colour maps as anchor colours, interpolated to 256 entries: viridis (speed), coolwarm (strain).
_VIRIDIS = [(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)]
_COOLWARM = [(59, 76, 192), (144, 178, 254), (221, 221, 221), (245, 156, 125), (180, 4, 38)]
COLOR_BY = ("strain", "speed")
#: The automatic colour scale never goes below these (0.1 % strain, 1 mm/s): rounding noise stays neutral.
COLOR_FLOOR = {"strain": 1.0e-3, "speed": 1.0e-3}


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


# --- shapes: where each is at time t ------------------------------------------------------------


def axis_angle_quaternions(w: np.ndarray, t: float) -> np.ndarray:
    """Unit quaternions (x, y, z, w) [k, 4] of the rotations by |w_i| t about w_i [rad/s], shape [k, 3]."""
    w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
    speed = np.linalg.norm(w, axis=1)
    half = 0.5 * speed * t
    axis = w / np.where(speed > 0.0, speed, 1.0)[:, None]
    return np.concatenate([axis * np.sin(half)[:, None], np.cos(half)[:, None]], axis=1)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton products a b of quaternions (x, y, z, w), shapes [k, 4]."""
    av, aw = a[:, :3], a[:, 3:]
    bv, bw = b[:, :3], b[:, 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, axis=1, keepdims=True)],
                          axis=1)


def z_to(direction: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) [k, 4] turning +z onto each ``direction`` [k, 3] (any length > 0)."""
    d = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    z = np.array([0.0, 0.0, 1.0])
    q = np.concatenate([np.cross(z, d), 1.0 + d[:, 2:3]], axis=1)  # half-way quaternion (z x d, 1 + z.d)
    opposite = q[:, 3] < 1e-12  # d = -z: half a turn about x
    q[opposite] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class ShapePoses:
    """Where moving shapes are at time t: center(t) = center + velocity t (or center + offset(t)
    from the shape's ``motion`` function), rotated by |w| t about w (the shapes' own model,
    ``kernels/shapes.py``). Constant motions in NumPy; a ``motion`` function through one small
    CPU kernel per function (made here, so a scene without one compiles nothing).

    Args:
        outlines: The moving shapes' :class:`~particledyn.shapes.ShapeOutline` s.
        precision: The system's precision (``particledyn.precision``): a motion function is called
            with its scalar type, as the simulation calls it.
    """

    def __init__(self, outlines: list, precision):
        self.count = len(outlines)
        self._center = np.array([o.center for o in outlines], dtype=np.float64).reshape(-1, 3)
        self._velocity = np.array([o.velocity for o in outlines], dtype=np.float64).reshape(-1, 3)
        self._omega = np.array([o.angular_velocity for o in outlines], dtype=np.float64).reshape(-1, 3)
        self._motions = [(k, o.motion) for k, o in enumerate(outlines) if o.motion is not None]
        self._precision = precision
        self._kernels = {}

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Centers [count, 3] [m] and rotations (quaternions x, y, z, w) [count, 4] at time ``t`` [s]."""
        centers = self._center + self._velocity * t
        for k, motion in self._motions:
            centers[k] = self._center[k] + self._offset(motion, t)
        return centers, axis_angle_quaternions(self._omega, t)

    def _offset(self, motion, t: float) -> np.ndarray:
        kernel = self._kernels.get(motion)
        if kernel is None:
            kernel = self._kernels[motion] = _offset_kernel(motion)
        p = self._precision
        out = wp.zeros(1, dtype=p.vec3, device="cpu")
        wp.launch(kernel, dim=1, inputs=[p.scalar(t)], outputs=[out], device="cpu")
        return out.numpy()[0].astype(np.float64)


_OFFSET_KERNELS: dict = {}


def _offset_kernel(motion):
    """A one-thread kernel writing ``motion(t)``'s offset [m] (made once per motion function)."""
    if motion in _OFFSET_KERNELS:
        return _OFFSET_KERNELS[motion]

    # offset_out[0] = motion(t).offset
    @wp.kernel(enable_backward=False, module="unique")
    def offset_at(
        # State in:
        t: Any,
        # out:
        offset_out: wp.array(dtype=Any),
    ):
        offset, velocity = motion(t)
        offset_out[0] = type(offset_out[0])(offset)

    _OFFSET_KERNELS[motion] = offset_at
    return offset_at


# --- what a frame shows, computed on the device -----------------------------------------------------


def _csr(items_of: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of a [k, arity] index array: offsets [count + 1] and the row of each slot, both int32."""
    flat = np.asarray(items_of, dtype=np.int64).reshape(-1)
    order = np.argsort(flat, kind="stable")
    offsets = np.zeros(count + 1, dtype=np.int32)
    np.cumsum(np.bincount(flat, minlength=count), out=offsets[1:])
    return offsets, (order // items_of.shape[1]).astype(np.int32)


class Drawing:
    """Per-frame drawing data (kernels in ``kernels/recorder.py``), launched on the simulation's
    stream: surface shading, strain or speed, colours. ``fields`` names what each frame copies
    to the host: name -> (Warp dtype, shape)."""

    def __init__(self, system, *, triangles, segments, springs, color_by, color_range, shading, lut):
        from ..kernels import recorder as kernels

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
            typed_launch(k.face_normals, dim=self._face.shape[0], inputs=[self._triangles, x], outputs=[self._face],
                      device=dev)
            typed_launch(k.vertex_normals, dim=n, inputs=[*self._tri, self._face], outputs=[normals], device=dev)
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
            typed_launch(k.particle_speed, dim=n, inputs=[system.v], outputs=[self._particle_values], device=dev)
            if self.lines:
                typed_launch(k.segment_mean, dim=self._segment_values.shape[0], inputs=[self._pairs, self._particle_values],
                          outputs=[self._segment_values], device=dev)
            return self._particle_values, self._particle_values
        typed_launch(k.incident_strain, dim=n, inputs=[*self._incident, *self._springs, x],
                  outputs=[self._particle_values, self._strain_max], device=dev)
        if self.lines:
            typed_launch(k.spring_strain, dim=self._segment_values.shape[0], inputs=[self._pairs, self._segment_rest, x],
                      outputs=[self._segment_values], device=dev)
        # the scale follows what is shown: a surface's vertex means, else the lines, else the particles
        shown = self._particle_values if self.surface or not self.lines else self._segment_values
        return self._strain_max, shown  # the largest |strain| of any spring is the largest of the particles

    def _max(self, values, *, grow: bool, out=None) -> None:
        k, dev = self.k, self.device
        parts = self._partial[: max(1, min(self._partial.shape[0], values.shape[0]))]
        typed_launch(k.abs_max_partial, dim=parts.shape[0], inputs=[values], outputs=[parts], device=dev)
        typed_launch(k.reduce_max, dim=1, inputs=[parts, int(grow)],
                  outputs=[self._scale, self._frame_max if out is None else out], device=dev)

    def _colorize(self, values, normals, marked, colors_out, count: int) -> None:
        auto = self._range is None
        lo, hi = (0.0, 1.0) if auto else self._range
        base = _SURFACE_COLOR[:3] if self.surface else _PARTICLE_COLOR[:3]
        typed_launch(self.k.colorize, dim=count,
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


def segment_strips(x: np.ndarray, ends: np.ndarray):
    """LineStrips3D strips for segments (particle index pairs), built as one Arrow array of Rerun's
    ``LineStrip3D`` layout, list<fixed_size_list<float32, 3>> (no Python loop per segment)."""
    import pyarrow as pa

    seg = x[ends.reshape(-1)]  # [2 m, 3] float32, a fresh array
    point = pa.list_(pa.field("item", pa.float32(), nullable=False), 3)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(seg.reshape(-1), type=pa.float32()), type=point)
    offsets = pa.array(np.arange(0, len(seg) + 1, 2, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=pa.list_(pa.field("item", point, nullable=False)))
