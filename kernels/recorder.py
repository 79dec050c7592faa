"""Drawing kernels of the recorder: what a frame shows, computed on the simulation's device.

A recording stores each frame's positions once; what is drawn from them (a surface's shading,
colours by spring strain or particle speed) is computed here, one thread per vertex, spring or
segment, so that only positions and 4-byte colours travel to the host and the logging thread has
no array work to do (NumPy indexing would hold Python's GIL and stall the next steps).

No atomics: the colour scale's maximum is found in two deterministic passes (strided partial
maxima, then one thread). Positions and velocities are generic over precision; drawn values,
normals and colours are float32 / packed uint32 (Rerun's 0xRRGGBBAA).
"""

from typing import Any

import warp as wp

from .signatures import named

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})

#: The drawing kernels' vocabulary (kernels/signatures.py's ``named``): each name one thing in every kernel
#: that takes it. The state's positions ``x`` and velocities ``v`` (generic over precision); a CSR of the
#: items at each vertex or particle (``offsets``, ``items``: the triangles at a vertex, the springs at a
#: particle); the springs' ends and rest lengths (``ends``, ``rest``); per-item float32 ``values``; and
#: the float32 outputs ``normals_out``, ``mean_out``, ``max_out``.
DRAWING = {"x": wp.array(dtype=Any), "v": wp.array(dtype=Any), "offsets": wp.array(dtype=wp.int32),
           "items": wp.array(dtype=wp.int32), "ends": wp.array(dtype=wp.vec2i), "rest": wp.array(dtype=wp.float32),
           **dict.fromkeys(("values", "mean_out", "max_out"), wp.array(dtype=wp.float32)),
           "normals_out": wp.array(dtype=wp.vec3)}


# n_t = (x_b - x_a) x (x_c - x_a) of triangle t = (a, b, c): twice its area along its normal
@wp.kernel
@named(DRAWING)
def face_normals(
    # Model:
    triangles: wp.array(dtype=wp.vec3i),
    # State in:
    x,
    # out:
    normals_out,
):
    t = wp.tid()
    f = triangles[t]
    a = x[f[0]]
    n = wp.cross(x[f[1]] - a, x[f[2]] - a)
    normals_out[t] = wp.vec3(wp.float32(n[0]), wp.float32(n[1]), wp.float32(n[2]))


# n_i = normalize(sum of n_t over the triangles t at vertex i (CSR)): area weighted
@wp.kernel
@named(DRAWING)
def vertex_normals(
    # Model:
    offsets, items,
    # State in:
    face: wp.array(dtype=wp.vec3),
    # out:
    normals_out,
):
    i = wp.tid()
    n = wp.vec3(0.0)
    for k in range(offsets[i], offsets[i + 1]):
        n += face[items[k]]
    length = wp.length(n)
    if length > 0.0:
        n = n / length
    normals_out[i] = n


# eps = (|l| - r) / r of a spring l = x_a - x_b (its length |l| in float32) of rest length r (0 for a zero
# rest length)
@wp.func
def strain_of(l: Any, r: wp.float32):
    length = wp.float32(wp.length(l))
    eps = wp.float32(0.0)
    if r > 0.0:
        eps = (length - r) / r
    return eps


# eps_s = strain_of(x_a - x_b, r_s)
@wp.kernel
@named(DRAWING)
def spring_strain(
    # Model:
    ends, rest,
    # State in:
    x,
    # out:
    strain_out: wp.array(dtype=wp.float32),
):
    s = wp.tid()
    e = ends[s]
    strain_out[s] = strain_of(x[e[0]] - x[e[1]], rest[s])


# |v_i|
@wp.kernel
@named(DRAWING)
def particle_speed(
    # State in:
    v,
    # out:
    speed_out: wp.array(dtype=wp.float32),
):
    i = wp.tid()
    speed_out[i] = wp.float32(wp.length(v[i]))


# m_i = mean and M_i = max |eps_s| over the springs s at particle i (CSR), eps_s = strain_of(x_i - x_j, r_s);
# 0 for a particle without springs (the same eps_s at both ends: x_j - x_i = -(x_i - x_j) exactly)
@wp.kernel
@named(DRAWING)
def incident_strain(
    # Model:
    offsets, items, ends, rest,
    # State in:
    x,
    # out:
    mean_out, max_out,
):
    i = wp.tid()
    start = offsets[i]
    end = offsets[i + 1]
    total = wp.float32(0.0)
    largest = wp.float32(0.0)
    for k in range(start, end):
        s = items[k]
        e = ends[s]
        j = e[0]
        if j == i:
            j = e[1]
        eps = strain_of(x[i] - x[j], rest[s])
        total += eps
        largest = wp.max(largest, wp.abs(eps))
    if end > start:
        total = total / wp.float32(end - start)
    mean_out[i] = total
    max_out[i] = largest


# m_s = (values_a + values_b) / 2 over the segment (a, b)
@wp.kernel
@named(DRAWING)
def segment_mean(
    # Model:
    pairs: wp.array(dtype=wp.vec2i),
    # State in:
    values,
    # out:
    mean_out,
):
    s = wp.tid()
    p = pairs[s]
    mean_out[s] = 0.5 * (values[p[0]] + values[p[1]])


# partial_k = max |values_j| over j = k, k + B, k + 2B, ... (B = the number of partials)
@wp.kernel
def abs_max_partial(
    # State in:
    values: wp.array(dtype=wp.float32),
    # out:
    partial_out: wp.array(dtype=wp.float32),
):
    k = wp.tid()
    stride = partial_out.shape[0]
    m = wp.float32(0.0)
    for j in range(k, values.shape[0], stride):
        m = wp.max(m, wp.abs(values[j]))
    partial_out[k] = m


# max_out = max_k partial_k; with grow: scale = max(scale, max_out) (the colour scale only grows)
@wp.kernel
def reduce_max(
    # State in:
    partial: wp.array(dtype=wp.float32),
    grow: int,
    # out:
    scale_inout: wp.array(dtype=wp.float32),
    max_out: wp.array(dtype=wp.float32),
):
    m = wp.float32(0.0)
    for k in range(partial.shape[0]):
        m = wp.max(m, partial[k])
    max_out[0] = m
    if grow != 0:
        scale_inout[0] = wp.max(scale_inout[0], m)


# colour_i = lut[255 (value_i - lo) / (hi - lo)] (or base), times shade = 0.35 + 0.65 |n_i . L| (baked light),
# packed as Rerun's 0xRRGGBBAA; the range is [lo, hi] or, with auto_range, [-s, s] (symmetric) or [0, s],
# s = max(running scale, floor)
@wp.kernel
def colorize(
    # Model:
    lut: wp.array(dtype=wp.vec3),
    base: wp.vec3,
    lo: float,
    hi: float,
    auto_range: int,
    floor: float,
    symmetric: int,
    scale: wp.array(dtype=wp.float32),
    light: wp.vec3,
    marked: wp.array(dtype=wp.int32),
    mark: wp.vec3,
    # State in:
    values: wp.array(dtype=wp.float32),
    normals: wp.array(dtype=wp.vec3),
    # out:
    colors_out: wp.array(dtype=wp.uint32),
):
    i = wp.tid()
    c = base
    if values.shape[0] > 0:
        low = lo
        high = hi
        if auto_range != 0:
            s = wp.max(scale[0], floor)
            high = s
            low = 0.0
            if symmetric != 0:
                low = -s
        k = wp.clamp((values[i] - low) * (255.0 / (high - low)), 0.0, 255.0)
        c = lut[int(k)]
    if marked.shape[0] > 0:
        if marked[i] != 0:
            c = mark
    if normals.shape[0] > 0:
        c = c * (0.35 + 0.65 * wp.abs(wp.dot(normals[i], light)))
    r = wp.uint32(int(wp.clamp(c[0], 0.0, 255.0)))
    g = wp.uint32(int(wp.clamp(c[1], 0.0, 255.0)))
    b = wp.uint32(int(wp.clamp(c[2], 0.0, 255.0)))
    colors_out[i] = (r << wp.uint32(24)) | (g << wp.uint32(16)) | (b << wp.uint32(8)) | wp.uint32(255)
