"""Shape colliders (sphere, box, capsule, triangle mesh, user SDF): one thread per particle.

Each shape is a signed distance d(p) with outward normal n(p) in the shape's own frame (its
thickness included: a sphere of radius r and thickness h is the sphere of radius r + h, a box
is rounded by h). Near the surface the shape acts on a particle as its tangent plane does: the
plane response of ``kernels/colliders.py`` (``respond_to_plane``: the bounce where it happened,
rest, Coulomb friction over the step that never reverses the motion) is applied against the plane
through the closest surface point (or, for a particle that entered the shape within the step,
through the point where the segment x0 -> x1 entered it: the swept test), in the frame moving
with the shape, so friction drags particles with a moving body.

The physics is written once per shape kind, as two ``@wp.func`` s made by :func:`make_terms`
(``contact`` and ``respond``), which the reference kernels (also made there) and the fast path's
generated kernels both call. A moving shape is posed at the time its caller passes (``t``: the
evaluation's time for the contact force, the step's start for the response; on the fast path the
device clock's, so graph capture holds). Each thread writes only its own particle: deterministic.
Generic over precision.
"""

from typing import Any

import warp as wp

from .colliders import respond_to_plane, respond_to_plane_resting
from .signatures import COLLIDERS, CONTACT_STATE, RESPOND_STATE, named, signature

# Forward kernels only: no adjoints are compiled (particledyn does not differentiate through them).
wp.set_module_options({"enable_backward": False})


# --- rigid motion: R(t) = rotation by |w| t about w, c(t) = c0 + vel t -------------------------------


# the rotation by th = |w| t about w as (k, cos th, sin th), k = w / |w| (w = 0: k = 0, th = 0); its inverse
# is (k, cos th, -sin th): one sine and cosine a time, however many vectors are turned
@wp.func
def rotation(w: Any, t: Any):
    speed = wp.length(w)
    if speed == type(t)(0.0):
        return type(w)(), type(t)(1.0), type(t)(0.0)
    th = speed * t
    return w / speed, wp.cos(th), wp.sin(th)


# Rodrigues: R v = v cos(th) + (k x v) sin(th) + k (k . v)(1 - cos(th))
@wp.func
def turn(v: Any, k: Any, c: Any, s: Any):
    return v * c + wp.cross(k, v) * s + k * (wp.dot(k, v) * (type(c)(1.0) - c))


# R(w t) v (the rotation by |w| t about w)
@wp.func
def rotate(v: Any, w: Any, t: Any):
    k, c, s = rotation(w, t)
    return turn(v, k, c, s)


# --- signed distances in the shape's frame: (d, n), d < 0 inside --------------------------------------


# sphere: d = |p| - r, n = p (1 / |p|)   (one division, not three)
@wp.func
def sphere_sdf(size: Any, radius: Any, mesh: Any, p: Any, reach: Any):
    length = wp.length(p)
    if length == type(radius)(0.0):
        return -radius, type(p)(type(radius)(0.0), type(radius)(1.0), type(radius)(0.0))
    return length - radius, p * (type(radius)(1.0) / length)


# box of half extents s rounded by r: q = |p| - s; d = |max(q, 0)| + min(max(q), 0) - r
# (the normal's signs taken from p where they are needed, not held: fewer registers)
@wp.func
def box_sdf(size: Any, radius: Any, mesh: Any, p: Any, reach: Any):
    zero = type(radius)(0.0)
    one = type(radius)(1.0)
    q = type(p)(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
    outside = type(p)(wp.max(q[0], zero), wp.max(q[1], zero), wp.max(q[2], zero))
    # (|outside| > 0 exactly when its squares' sum is: a particle on a face or inside takes no square root)
    if wp.dot(outside, outside) > zero:
        length = wp.length(outside)
        return length - radius, type(p)(wp.where(p[0] < zero, -outside[0], outside[0]),
                                        wp.where(p[1] < zero, -outside[1], outside[1]),
                                        wp.where(p[2] < zero, -outside[2], outside[2])) * (one / length)
    # inside: the nearest face (the first of equals), its side from p's sign (+ on the mid-plane)
    if q[1] > q[0]:
        if q[2] > q[1]:
            return q[2] - radius, type(p)(zero, zero, wp.where(p[2] < zero, -one, one))
        return q[1] - radius, type(p)(zero, wp.where(p[1] < zero, -one, one), zero)
    if q[2] > q[0]:
        return q[2] - radius, type(p)(zero, zero, wp.where(p[2] < zero, -one, one))
    return q[0] - radius, type(p)(wp.where(p[0] < zero, -one, one), zero, zero)


# the box's d alone (box_sdf's, to the bit): q = |p| - s; d = |max(q, 0)| - r outside, max(q) - r inside
@wp.func
def box_distance(size: Any, radius: Any, p: Any):
    zero = type(radius)(0.0)
    q = type(p)(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
    length = wp.length(type(p)(wp.max(q[0], zero), wp.max(q[1], zero), wp.max(q[2], zero)))
    if length > zero:
        return length - radius
    return wp.max(wp.max(q[0], q[1]), q[2]) - radius


# --- far tests (no square root, no normal): whether d(p) >= reach surely; a cheap first test where most
# particles are far from the shape -----------------------------------------------------------------------


# sphere: |p|^2 >= (r + reach)^2
@wp.func
def sphere_far(size: Any, radius: Any, p: Any, reach: Any):
    bound = radius + reach
    return wp.dot(p, p) >= bound * bound


# box: |max(|p| - s, 0)|^2 >= (r + reach)^2 (inside the box's slabs: never far)
@wp.func
def box_far(size: Any, radius: Any, p: Any, reach: Any):
    zero = type(radius)(0.0)
    q = type(p)(wp.max(wp.abs(p[0]) - size[0], zero), wp.max(wp.abs(p[1]) - size[1], zero),
                wp.max(wp.abs(p[2]) - size[2], zero))
    bound = radius + reach
    return wp.dot(q, q) >= bound * bound


# capsule: |p - clamp(p.s / s.s, -1, 1) s|^2 >= (r + reach)^2
@wp.func
def capsule_far(size: Any, radius: Any, p: Any, reach: Any):
    ss = wp.dot(size, size)
    h = type(radius)(0.0)
    if ss > h:
        h = wp.clamp(wp.dot(p, size) / ss, -type(radius)(1.0), type(radius)(1.0))
    r = p - h * size
    bound = radius + reach
    return wp.dot(r, r) >= bound * bound


# capsule: the segment -s .. s, radius r: d = |p - clamp(p.s / s.s, -1, 1) s| - r
@wp.func
def capsule_sdf(size: Any, radius: Any, mesh: Any, p: Any, reach: Any):
    one = type(radius)(1.0)
    ss = wp.dot(size, size)
    h = type(radius)(0.0)
    if ss > h:
        h = wp.clamp(wp.dot(p, size) / ss, -one, one)
    return sphere_sdf(size, radius, mesh, p - h * size, reach)


# --- triangle meshes: the closest face within reach -----------------------------------------------------


@wp.struct
class FaceGrid:
    """A static triangle mesh for closest-face queries: the ``wp.Mesh`` (its BVH) and a grid of ``dims``
    cells of width 1 / inv_cell [m] from ``lower`` that lists, in each cell, every face (but slivers, which
    Warp's queries skip too) within ``band`` [m] of a point of it: cell c's faces are
    ``faces[start[b]:start[b + 1]]``, b = (c's linear index * ``bucket_mult`` mod 2^32) >> ``bucket_shift`` (one
    bucket a cell: 1, 0; else a hash into ``buckets`` = 2^k, cells sharing a bucket share its list). Built by
    ``particledyn.shapes.face_grid``. For a closed mesh, ``normals`` holds face f's angle-weighted pseudo-normals
    (Baerentzen and Aanaes) at 6f .. 6f + 5: its corners a, b, c, then its edges ab, bc, ca."""

    mesh: wp.uint64
    tri: wp.array(dtype=wp.vec3f)  # face f's box (lower, upper corner) at 5f, 5f + 1, its corners at 5f + 2 .. 5f + 4
    start: wp.array(dtype=wp.int32)
    faces: wp.array(dtype=wp.int32)
    lower: wp.vec3f
    inv_cell: wp.float32
    dims: wp.vec3i
    buckets: wp.int32
    bucket_mult: wp.uint32
    bucket_shift: wp.uint32
    band: wp.float32
    normals: wp.array(dtype=wp.vec3f)
    corners: wp.array(dtype=wp.vec3f)  # the corners of the face at faces[k], in the lists' order: at 3k .. 3k + 2


# --- the BVH's queries (the rare paths), out of line: one copy each for the four inlined distance calls ---


# the closest face strictly within reach of p by the BVH: (found, face, u, v)
@wp.func(inline=False)
def bvh_closest(mesh: wp.uint64, p: wp.vec3f, reach: wp.float32):
    q = wp.mesh_query_point_no_sign(mesh, p, reach)
    return q.result, q.face, q.u, q.v


# inside (-1) or outside (1) of the mesh at p (Warp's sign query: by winding number where the mesh has its
# solid-angle data, else by a vote of ray casts along the axes)
@wp.func(inline=False)
def bvh_sign(mesh: wp.uint64, p: wp.vec3f, reach: wp.float32):
    s = wp.mesh_query_point_sign_winding_number(mesh, p, reach, wp.float32(2.0), wp.float32(0.5))
    return s.sign


# the first face the ray p0 + s u (|u| = 1), 0 <= s < length, meets: (hit, s, face normal)
@wp.func(inline=False)
def bvh_ray(mesh: wp.uint64, p0: wp.vec3f, u: wp.vec3f, length: wp.float32):
    q = wp.mesh_query_ray(mesh, p0, u, length)
    return q.result, q.t, q.normal


# (ab . q, ac . q): the two edges' projections of q = p - a corner, the tests' operands in Ericson's closest point
@wp.func
def edge_dots(ab: wp.vec3f, ac: wp.vec3f, q: wp.vec3f):
    return wp.dot(ab, q), wp.dot(ac, q)


# (near, t, w): p's closest point is corner x (t = 1, w = 0) or on edge a-x at t = a_own / (a_own - x_own), else not
# near; w = a_own x_other - x_own a_other (p - a's and p - x's projections on edge a-x (own) and the other edge from a)
@wp.func
def corner_or_edge(a_own: wp.float32, a_other: wp.float32, x_own: wp.float32, x_other: wp.float32):
    zero = wp.float32(0.0)
    if x_own >= zero and x_other <= x_own:
        return True, wp.float32(1.0), zero
    w = a_own * x_other - x_own * a_other
    if w <= zero and a_own >= zero and x_own <= zero:
        return True, a_own / (a_own - x_own), w
    return False, zero, w


# Ericson's closest point of triangle (a, b, c) to p, as barycentric (u, v): closest = u a + v b + (1 - u - v) c
# (the regions tested in Warp's own order, so the grid and the BVH agree)
@wp.func
def triangle_closest(a: wp.vec3f, b: wp.vec3f, c: wp.vec3f, p: wp.vec3f):
    zero = wp.float32(0.0)
    one = wp.float32(1.0)
    ab = b - a
    ac = c - a
    d1, d2 = edge_dots(ab, ac, p - a)
    if d1 <= zero and d2 <= zero:
        return one, zero
    d3, d4 = edge_dots(ab, ac, p - b)
    near, v, vc = corner_or_edge(d1, d2, d3, d4)  # corner b, or the edge ab
    if near:
        return one - v, v
    d5, d6 = edge_dots(ab, ac, p - c)
    near, w, vb = corner_or_edge(d2, d1, d6, d5)  # corner c, or the edge ac
    if near:
        return one - w, zero
    va = d3 * d6 - d5 * d4
    if va <= zero and (d4 - d3) >= zero and (d5 - d6) >= zero:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        v = one - w
        return one - v - w, v
    denom = one / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return one - v - w, v


# face k (corners a, b, c) against the closest so far (squared distance best, list place found, barycentrics v, w of
# b and c): the face's box first (farther than the closest so far, the face is too), then its closest point; the
# first of equals kept
@wp.func
def closer_face(a: wp.vec3f, b: wp.vec3f, c: wp.vec3f, p: wp.vec3f, k: int, best: wp.float32, found: int,
                v: wp.float32, w: wp.float32):
    lo = wp.min(wp.min(a, b), c)
    hi = wp.max(wp.max(a, b), c)
    gap = wp.max(wp.max(lo - p, p - hi), wp.vec3f())
    if wp.dot(gap, gap) < best:
        fu, fv = triangle_closest(a, b, c, p)
        fw = wp.float32(1.0) - fu - fv
        r = fu * a + fv * b + fw * c - p
        d2 = wp.dot(r, r)
        if d2 < best:
            return d2, k, fv, fw
    return best, found, v, w


# the closest face strictly within reach <= band of p among the faces listed in p's cell (every face within band
# of p is; outside the grid none is): (found, k, u, v), k its place in the lists (its corners at 3k .. 3k + 2, its
# index faces[k])
@wp.func
def grid_closest_listed(g: FaceGrid, p: wp.vec3f, reach: wp.float32):
    cell = (p - g.lower) * g.inv_cell
    zero = wp.float32(0.0)
    inside = cell[0] >= zero and cell[1] >= zero and cell[2] >= zero and cell[0] < wp.float32(g.dims[0]) \
        and cell[1] < wp.float32(g.dims[1]) and cell[2] < wp.float32(g.dims[2])
    if not inside:  # (a NaN position too)
        return False, int(-1), zero, zero
    linear = (int(cell[2]) * g.dims[1] + int(cell[1])) * g.dims[0] + int(cell[0])
    bucket = int((wp.uint32(linear) * g.bucket_mult) >> g.bucket_shift)
    best = reach * reach
    found = int(-1)
    v = zero
    w = zero
    # the faces two at a time, in the list's order (both faces' corners loaded before either is tested: one
    # memory latency a pair), each face's corners side by side (no load waits on a face's index)
    k = g.start[bucket]
    end = g.start[bucket + 1]
    while k + 1 < end:
        a = g.corners[3 * k]
        b = g.corners[3 * k + 1]
        c = g.corners[3 * k + 2]
        a2 = g.corners[3 * k + 3]
        b2 = g.corners[3 * k + 4]
        c2 = g.corners[3 * k + 5]
        best, found, v, w = closer_face(a, b, c, p, k, best, found, v, w)
        best, found, v, w = closer_face(a2, b2, c2, p, k + 1, best, found, v, w)
        k += 2
    if k < end:
        best, found, v, w = closer_face(g.corners[3 * k], g.corners[3 * k + 1], g.corners[3 * k + 2], p, k, best, found,
                                        v, w)
    return found >= 0, found, wp.float32(1.0) - v - w, v


# the closest face strictly within reach <= band of p: (found, face, u, v), among the faces listed in p's cell
@wp.func
def grid_closest(g: FaceGrid, p: wp.vec3f, reach: wp.float32):
    found, k, u, v = grid_closest_listed(g, p, reach)
    face = int(-1)
    if found:
        face = g.faces[k]
    return found, face, u, v


# the closest face strictly within reach of p: (found, face, u, v). reach <= band: the grid's (grid_closest);
# farther: the BVH (wp.mesh_query_point_no_sign)
@wp.func
def closest_face(g: FaceGrid, p: wp.vec3f, reach: wp.float32):
    if reach > g.band:
        return bvh_closest(g.mesh, p, reach)
    return grid_closest(g, p, reach)


# triangle mesh: d = sign |p - closest| - thickness; the sign from the face's normal where the closest point is
# inside a face, else by winding number (robust where faces meet, and for meshes that are not watertight);
# farther than `reach`: d = reach (nothing near)
@wp.func
def mesh_sdf(size: Any, radius: Any, mesh: FaceGrid, p: Any, reach: Any):
    up = type(p)(type(radius)(0.0), type(radius)(1.0), type(radius)(0.0))
    pf = wp.vec3f(p)
    found, face, u, v = closest_face(mesh, pf, wp.float32(reach + radius))
    if not found:
        return reach, up
    a = mesh.tri[5 * face + 2]
    b = mesh.tri[5 * face + 3]
    c = mesh.tri[5 * face + 4]
    closest = type(p)(a * u + b * v + c * (wp.float32(1.0) - u - v))
    face_n = type(p)(wp.normalize(wp.cross(b - a, c - a)))
    r = p - closest
    dist = wp.length(r)
    inner = wp.float32(1.0e-4)
    sign = type(radius)(1.0)
    if u > inner and v > inner and wp.float32(1.0) - u - v > inner:
        if wp.dot(r, face_n) < type(radius)(0.0):
            sign = -sign
    else:
        sign = type(radius)(bvh_sign(mesh.mesh, pf, wp.float32(reach + radius)))
    if dist > type(radius)(0.0):
        return sign * dist - radius, r * (sign / dist)
    return -radius, face_n


# closed triangle mesh (every edge shared by two faces, wound opposite ways), from the grid alone (no BVH in the
# kernel: its traversals' registers): d = sign |p - closest| - thickness, the sign from the angle-weighted
# pseudo-normal of the closest point's face, edge or corner (exact for a closed mesh); nothing within
# q = min(reach + thickness, band): d = q - thickness (a lower bound on the distance)
@wp.func
def closed_mesh_sdf(size: Any, radius: Any, mesh: FaceGrid, p: Any, reach: Any):
    up = type(p)(type(radius)(0.0), type(radius)(1.0), type(radius)(0.0))
    pf = wp.vec3f(p)
    q = wp.min(wp.float32(reach + radius), mesh.band)
    found, k, u, v = grid_closest_listed(mesh, pf, q)
    if not found:
        return type(radius)(q) - radius, up
    a = mesh.corners[3 * k]
    b = mesh.corners[3 * k + 1]
    c = mesh.corners[3 * k + 2]
    w = wp.float32(1.0) - u - v
    closest = type(p)(a * u + b * v + c * w)
    face_n = wp.normalize(wp.cross(b - a, c - a))
    r = p - closest
    dist = wp.length(r)
    inner = wp.float32(1.0e-4)
    pseudo = face_n
    if u <= inner or v <= inner or w <= inner:  # an edge or a corner: its pseudo-normal
        slot = int(5)  # edge ca (v = 0)
        if v <= inner and w <= inner:
            slot = int(0)  # corner a (u = 1)
        elif u <= inner and w <= inner:
            slot = int(1)  # corner b
        elif u <= inner and v <= inner:
            slot = int(2)  # corner c
        elif w <= inner:
            slot = int(3)  # edge ab
        elif u <= inner:
            slot = int(4)  # edge bc
        pseudo = mesh.normals[6 * mesh.faces[k] + slot]
    sign = type(radius)(1.0)
    if wp.dot(r, type(p)(pseudo)) < type(radius)(0.0):
        sign = -sign
    if dist > type(radius)(0.0):
        return sign * dist - radius, r * (sign / dist)
    return -radius, type(p)(face_n)


# the ray p0 + s u (|u| = 1) against triangle (a, b, c) from either side (Moeller-Trumbore, the edges' rounding
# covered by a margin of 1e-6 in the barycentrics): s, or -1 for a miss
@wp.func
def ray_triangle(a: wp.vec3f, b: wp.vec3f, c: wp.vec3f, p0: wp.vec3f, u: wp.vec3f):
    miss = wp.float32(-1.0)
    margin = wp.float32(1.0e-6)
    e1 = b - a
    e2 = c - a
    pv = wp.cross(u, e2)
    det = wp.dot(e1, pv)
    if det == wp.float32(0.0):
        return miss
    inv = wp.float32(1.0) / det
    tv = p0 - a
    bu = wp.dot(tv, pv) * inv
    if bu < -margin or bu > wp.float32(1.0) + margin:
        return miss
    qv = wp.cross(tv, e1)
    bv = wp.dot(u, qv) * inv
    if bv < -margin or bu + bv > wp.float32(1.0) + margin:
        return miss
    return wp.dot(e2, qv) * inv


# the first face the segment p0 + s u (|u| = 1), 0 <= s < length, meets: (hit, s, face normal). Points along the
# segment (within the grid's box) 1.98 band apart: every point of it is within band of one, so a face it meets is
# listed in that one's cell; the cells' faces tested in turn (a cell once while the points stay in it), done once
# the nearest hit so far is within half a spacing beyond the last point (no nearer hit is left). Few registers
# held (a point, not a walk's nine cell counters): it is inlined beside the rest of the step
@wp.func
def grid_ray(g: FaceGrid, p0: wp.vec3f, u: wp.vec3f, length: wp.float32):
    zero = wp.float32(0.0)
    # the segment clipped to the grid's box
    s0 = zero
    s1 = length
    for k in range(3):
        lo = g.lower[k]
        hi = g.lower[k] + wp.float32(g.dims[k]) / g.inv_cell
        if u[k] != zero:
            sa = (lo - p0[k]) / u[k]
            sb = (hi - p0[k]) / u[k]
            s0 = wp.max(s0, wp.min(sa, sb))
            s1 = wp.min(s1, wp.max(sa, sb))
        elif p0[k] < lo or p0[k] > hi:
            s1 = wp.float32(-1.0)
    best = length
    face = int(-1)  # (its place in the lists)
    if not (s0 <= s1):  # (a NaN too)
        return False, best, wp.vec3f()
    spacing = wp.float32(1.98) * g.band
    last = int(-1)
    for it in range(int((s1 - s0) / spacing) + 2):
        at = wp.min(s0 + wp.float32(it) * spacing, s1)
        cell = (p0 + at * u - g.lower) * g.inv_cell
        ix = wp.clamp(int(cell[0]), 0, g.dims[0] - 1)
        iy = wp.clamp(int(cell[1]), 0, g.dims[1] - 1)
        iz = wp.clamp(int(cell[2]), 0, g.dims[2] - 1)
        bucket = int((wp.uint32((iz * g.dims[1] + iy) * g.dims[0] + ix) * g.bucket_mult) >> g.bucket_shift)
        if bucket != last:
            last = bucket
            for k in range(g.start[bucket], g.start[bucket + 1]):
                a = g.corners[3 * k]
                b = g.corners[3 * k + 1]
                c = g.corners[3 * k + 2]
                s = ray_triangle(a, b, c, p0, u)
                if s >= zero and s < best:
                    best = s
                    face = k
        if face >= 0 and best <= at + wp.float32(0.5) * spacing:
            break
    if face < 0:
        return False, best, wp.vec3f()
    a = g.corners[3 * face]  # (the face's normal once, after the walk: fewer registers held through it)
    return True, best, wp.cross(g.corners[3 * face + 1] - a, g.corners[3 * face + 2] - a)


# --- the surface falling away under a particle sliding at w_t (tangential): kappa |w_t|^2 [m/s^2] -------


# sphere: kappa = 1 / r in every direction (kappa: the shape's curvature, 1 / r, held: no division)
@wp.func
def sphere_bend(size: Any, kappa: Any, p: Any, w_t: Any):
    return wp.dot(w_t, w_t) * kappa


# capsule: the end spheres as a sphere; on the cylinder only the motion across the axis, |w_t - (w_t.k) k|^2 / r
@wp.func
def capsule_bend(size: Any, kappa: Any, p: Any, w_t: Any):
    ss = wp.dot(size, size)
    if ss > type(kappa)(0.0):
        h = wp.dot(p, size) / ss
        if h > -type(kappa)(1.0) and h < type(kappa)(1.0):
            across = w_t - (wp.dot(w_t, size) / ss) * size
            return wp.dot(across, across) * kappa
    return wp.dot(w_t, w_t) * kappa


# flat (box faces, mesh triangles) or unknown (a user SDF): 0
@wp.func
def flat_bend(size: Any, kappa: Any, p: Any, w_t: Any):
    return type(kappa)(0.0)


# --- where the segment p0 + s u, 0 <= s <= L (p0 outside) enters the shape: convex (hit, s), mesh (hit, plane
# point, normal) ---


# |p0 + s u|^2 = r^2: s = -b - sqrt(b^2 - c), b = p0.u, c = |p0|^2 - r^2
@wp.func
def ray_sphere(center: Any, radius: Any, p0: Any, u: Any):
    r = p0 - center
    b = wp.dot(r, u)
    c = wp.dot(r, r) - radius * radius
    disc = b * b - c
    if disc < type(radius)(0.0):
        return type(radius)(-1.0)
    return -b - wp.sqrt(disc)


@wp.func
def sphere_entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
    s = ray_sphere(type(p0)(), radius, p0, u)
    if s < type(radius)(0.0) or s > length:
        return int(0), s
    return int(1), s


# the two end spheres and the cylinder between them (|r - (r.k) k| = radius, 0 < (r.k) < 2|s|): the first
@wp.func
def capsule_entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
    zero = type(radius)(0.0)
    best = length + type(radius)(1.0)
    s = ray_sphere(size, radius, p0, u)
    if s >= zero and s < best:
        best = s
    s = ray_sphere(-size, radius, p0, u)
    if s >= zero and s < best:
        best = s
    axis_len = wp.length(size)
    if axis_len > zero:
        k = size / axis_len
        r = p0 + size
        rp = r - wp.dot(r, k) * k
        up = u - wp.dot(u, k) * k
        a = wp.dot(up, up)
        if a > zero:
            b = wp.dot(rp, up)
            c = wp.dot(rp, rp) - radius * radius
            disc = b * b - a * c
            if disc >= zero:
                s = (-b - wp.sqrt(disc)) / a
                y = wp.dot(r + s * u, k)
                if s >= zero and s < best and y > zero and y < type(radius)(2.0) * axis_len:
                    best = s
    if best > length:
        return int(0), best
    return int(1), best


# slabs of the box grown by r (it holds the rounded box), then sphere tracing onto the rounded box
@wp.func
def box_entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
    zero = type(radius)(0.0)
    lo = zero
    hi = length
    for k in range(3):
        half = size[k] + radius
        if wp.abs(u[k]) > zero:
            a = (-half - p0[k]) / u[k]
            b = (half - p0[k]) / u[k]
            lo = wp.max(lo, wp.min(a, b))
            hi = wp.min(hi, wp.max(a, b))
        elif wp.abs(p0[k]) > half:
            hi = -type(radius)(1.0)
    if lo > hi:
        return int(0), lo
    # (the distance alone while tracing, the normal once at the end: fewer registers held through the loop)
    s = lo
    d = box_distance(size, radius, p0 + s * u)
    for it in range(8):  # corners of a rounded box only: d = 0 at once for r = 0
        if d <= type(radius)(0.5) * eps:
            break
        s = s + d
        d = box_distance(size, radius, p0 + s * u)
    if s > length or d > eps:
        return int(0), s
    return int(1), s


# a ray's hit at s on a face of normal +-normal (turned against u): (1, the hit lifted by the thickness along it, it)
@wp.func
def lifted_entry(hit: bool, s: wp.float32, normal: wp.vec3f, p0: Any, u: Any, radius: Any):
    if not hit:
        return int(0), p0, u
    n = wp.normalize(type(p0)(normal))
    if wp.dot(n, u) > type(radius)(0.0):
        n = -n
    at = p0 + type(radius)(s) * u
    return int(1), at + radius * n, n


# the first triangle the segment crosses from its front (outward winding) side; the plane lifted by the thickness
@wp.func
def mesh_entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
    hit, s, normal = bvh_ray(mesh.mesh, wp.vec3f(p0), wp.vec3f(u), wp.float32(length + radius))
    found, at, n = lifted_entry(hit, s, normal, p0, u, radius)
    return found, at, n


# a closed mesh: the first triangle the segment crosses, found by walking the grid (no BVH); as mesh_entry
@wp.func
def closed_mesh_entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
    hit, s, normal = grid_ray(mesh, wp.vec3f(p0), wp.vec3f(u), wp.float32(length + radius))
    found, at, n = lifted_entry(hit, s, normal, p0, u, radius)
    return found, at, n


# --- the shape's physics, made per shape kind --------------------------------------------------------

_SDF = {"sphere": sphere_sdf, "box": box_sdf, "capsule": capsule_sdf, "mesh": mesh_sdf, "closed-mesh": closed_mesh_sdf}
_ENTRY = {"sphere": sphere_entry, "box": box_entry, "capsule": capsule_entry, "mesh": mesh_entry,
          "closed-mesh": closed_mesh_entry}
_BEND = {"sphere": sphere_bend, "capsule": capsule_bend}
_FAR = {"sphere": sphere_far, "box": box_far, "capsule": capsule_far}
_CONVEX = {"sphere": True, "box": True, "capsule": True, "mesh": False, "closed-mesh": False, "sdf": False}

_made: dict = {}
_structs: dict = {}


def shape_params(vec3, scalar, mesh_type=wp.uint64):
    """The Warp struct of a shape's parameters in a precision (``vec3``, ``scalar``): center, velocity,
    omega (the angular velocity) and size (vec3); radius (the shape's radius plus thickness, or the
    thickness); curvature (a sphere's or capsule's 1 / radius, the thickness in it; else 0); mesh
    (``mesh_type``: a :class:`FaceGrid`, else an unused uint64); restitution, friction, eps, eps_v (scalars). One struct a (precision, mesh type), made once."""
    key = (vec3, scalar, mesh_type)
    if key not in _structs:
        name = f"ShapeParams_{scalar.__name__}_{getattr(mesh_type, 'key', mesh_type.__name__)}"
        fields = {"center": vec3, "velocity": vec3, "omega": vec3, "size": vec3, "radius": scalar, "curvature": scalar,
                  "mesh": mesh_type,
                  "restitution": scalar, "friction": scalar, "eps": scalar, "eps_v": scalar}
        _structs[key] = wp.struct(type(name, (), {"__annotations__": fields, "__module__": __name__,
                                                  "__qualname__": name}))
    return _structs[key]


# a user SDF's normal made unit; one with no direction (zero, NaN or inf: no contact plane) is NaN, so a particle
# touching the shape there is a blow-up that the watchdog names the shape for (not a contact pushing nowhere)
@wp.func
def user_normal(n: Any):
    length = wp.length(n)
    if length > type(length)(0.0) and wp.isfinite(length):
        return n / length
    return n * type(length)(wp.nan)


def make_terms(kind: str, moving: bool = False, motion=None, sdf=None):
    """The ``contact`` and ``respond`` terms of a shape kind and their reference kernels.

    Args:
        kind: "sphere", "box", "capsule", "mesh" (by the BVH beyond the grid's band, the winding number's sign at
            edges and corners), "closed-mesh" (a closed mesh: the grid alone, pseudo-normals' signs) or "sdf".
        moving: Whether the shape moves (rigidly: constant velocity and angular velocity about its
            center, or ``motion``): its pose is taken at the time ``t`` the terms are given.
        motion: A user ``@wp.func (t) -> (offset [m], velocity [m/s])`` of the center, or None.
        sdf: For kind "sdf", the user's ``@wp.func (x, t) -> (distance [m], normal)`` in world space.

    Returns:
        (contact func, respond func, contact kernel, respond kernel). The terms' one parameter: the
        shape's :func:`shape_params` struct; both take the time ``t`` [s] after their kind's state
        arguments (``Term.timed``); the kernels take the struct first.
    """
    key = (kind, bool(moving), motion, sdf)
    if key in _made:
        return _made[key]
    convex = _CONVEX[kind]
    user = kind == "sdf"
    shape_sdf = _SDF.get(kind, sphere_sdf)
    shape_entry = _ENTRY.get(kind, sphere_entry)
    shape_bend = _BEND.get(kind, flat_bend)
    curved = kind in _BEND
    shape_far = _FAR.get(kind, sphere_far)
    # a curved surface's sliding particles head in at every step: the plane response that skips the bounce of one
    # that surely rests (flat faces' resting particles do not head in: the plain one, fewer registers)
    plane_response = respond_to_plane_resting if curved or user else respond_to_plane
    # a still sphere, box or capsule: the far test first (a particle far from it skips the distance, its square
    # root and its normal; one far beyond its step's reach skips the response)
    cheap = kind in _FAR and not moving
    with_motion = motion is not None
    # a moving sphere: turned about its center it is the same sphere, so its swept test follows the step's straight
    # path in the frame moving with its center (the turning frame's chord of the path cut into it), its curvature
    # test the motion relative to that frame, and its spin acts through friction alone (the response's change of
    # velocity turned back to the world, the surface's velocity taken where the step ended)
    spun = moving and kind == "sphere"

    # the shape's center and velocity at time t
    @wp.func
    def pose(center: Any, velocity: Any, t: Any):
        if wp.static(with_motion):
            offset, vel = motion(t)
            return center + type(center)(offset), type(center)(vel)
        return center + velocity * t, velocity

    # d, n of the shape at world point x, time t (n in world space)
    @wp.func
    def distance(center: Any, velocity: Any, omega: Any, size: Any, radius: Any, mesh: Any, x: Any, t: Any,
                 reach: Any):
        if wp.static(user):
            d, n = sdf(x, t)
            return type(radius)(d) - radius, user_normal(type(x)(n))
        if wp.static(moving):
            c, vel = pose(center, velocity, t)
            k, cs, sn = rotation(omega, t)
            d, n = shape_sdf(size, radius, mesh, turn(x - c, k, cs, -sn), reach)
            return d, turn(n, k, cs, sn)
        return shape_sdf(size, radius, mesh, x - center, reach)

    # d, n at point p of the response's frame at time t: the shape's own (a user SDF's frame is the world)
    @wp.func
    def frame_distance(center: Any, velocity: Any, omega: Any, size: Any, radius: Any, mesh: Any, p: Any, t: Any,
                       reach: Any):
        if wp.static(user):
            return distance(center, velocity, omega, size, radius, mesh, p, t, reach)
        return shape_sdf(size, radius, mesh, p, reach)

    # where the segment enters the shape: (1, the plane point, its normal) or (0, p0, u); a convex shape's entry
    # p0 + s u put on its surface by the distance there (hit - d n), a mesh's lifted off the face it crosses
    @wp.func
    def entry(size: Any, radius: Any, mesh: Any, p0: Any, u: Any, length: Any, eps: Any):
        if wp.static(convex):
            found, s = shape_entry(size, radius, mesh, p0, u, length, eps)
            if found == 0:
                return int(0), p0, u
            hit = p0 + s * u
            d, n = shape_sdf(size, radius, mesh, hit, eps)
            return int(1), hit - d * n, n
        else:
            found, at, n = shape_entry(size, radius, mesh, p0, u, length, eps)
            return found, at, n

    # user SDF: sphere tracing along the segment (its own 64 steps at most)
    @wp.func
    def user_entry(radius: Any, x0: Any, u: Any, length: Any, eps: Any, t: Any):
        zero = type(radius)(0.0)
        s = zero
        d, n = sdf(x0, t)
        d = type(radius)(d) - radius
        for it in range(64):
            s = s + d
            if s > length:
                return int(0), x0, u
            hit = x0 + s * u
            d, n = sdf(hit, t)
            d = type(radius)(d) - radius
            if d <= type(radius)(0.5) * eps:
                nn = user_normal(type(x0)(n))
                return int(1), hit - d * nn, nn
        return int(0), x0, u

    # Contact force (Witkin) against the tangent plane: d < eps, |N.(V - V_body)| < eps_v, F.N < 0 => F' = F - (F.N) N
    @wp.func
    @signature(model={"s": Any}, state={**CONTACT_STATE, "t": Any})
    def shape_contact(
        # Model:
        s,
        # State in:
        i, xi, vi, f, inv_m, free, t,
    ):
        center, velocity, omega, size, radius, mesh = s.center, s.velocity, s.omega, s.size, s.radius, s.mesh
        restitution, friction, eps, eps_v = s.restitution, s.friction, s.eps, s.eps_v
        zero = type(eps)(0.0)
        if free == zero:
            return f
        if wp.static(cheap):
            if shape_far(size, radius, xi - center, eps):
                return f
        d, n = distance(center, velocity, omega, size, radius, mesh, xi, t, eps)
        if d >= eps:
            return f
        vb = type(vi)()
        p = xi - center
        k = type(vi)()
        cs = type(eps)(1.0)
        sn = type(eps)(0.0)
        if wp.static(moving):
            c, vel = pose(center, velocity, t)
            k, cs, sn = rotation(omega, t)
            vb = vel + wp.cross(omega, xi - c)
            p = turn(xi - c, k, cs, -sn)
        w = vi - vb
        wn = wp.dot(w, n)
        fn = wp.dot(f, n)
        # pushed in harder than the surface falls away under it (a sphere: v_t^2 / r)
        bend = zero
        if wp.static(not user):
            w_t = w - wn * n
            if wp.static(spun):  # (the motion relative to the frame moving with the center: v_t^2 / r)
                c_s, vel_s = pose(center, velocity, t)
                u = vi - vel_s
                w_t = u - wp.dot(u, n) * n
            if wp.static(moving):
                w_t = turn(w_t, k, cs, -sn)
            bend = shape_bend(size, s.curvature, p, w_t)
        if wp.abs(wn) < eps_v and fn < zero and fn * inv_m + bend < zero:
            return f - fn * n
        return f

    # Response (Witkin, against a tangent plane, in the frame moving with the shape): the plane through the
    # point where x0 -> x1 entered the shape (the swept test), else through the closest point when d1 < eps
    @wp.func
    @signature(model={"s": Any}, state={**RESPOND_STATE, "t": Any})
    def shape_respond(
        # Model:
        s,
        # State in (the start of the step, then the end of the step before the response; t: the start's time):
        i, x0, v0, a0, xi, vi, free, dt, t,
    ):
        center, velocity, omega, size, radius, mesh = s.center, s.velocity, s.omega, s.size, s.radius, s.mesh
        restitution, friction, eps, eps_v = s.restitution, s.friction, s.eps, s.eps_v
        zero = type(dt)(0.0)
        if free == zero:
            return xi, vi
        t0 = t
        t1 = t + dt
        # into the shape's frame: p = R^T (x - c), w = R^T (v - v_body(x))
        p0 = x0
        w0 = v0
        p1 = xi
        w1 = vi
        a = a0
        c1 = type(xi)()
        vel1 = type(xi)()
        k1 = type(xi)()
        cs1 = type(dt)(1.0)
        sn1 = zero
        if wp.static(moving and not user):
            c0, vel0 = pose(center, velocity, t0)
            c1, vel1 = pose(center, velocity, t1)
            k0, cs0, sn0 = rotation(omega, t0)
            k1, cs1, sn1 = rotation(omega, t1)
            p0 = turn(x0 - c0, k0, cs0, -sn0)
            w0 = turn(v0 - vel0 - wp.cross(omega, x0 - c0), k0, cs0, -sn0)
            p1 = turn(xi - c1, k1, cs1, -sn1)
            w1 = turn(vi - vel1 - wp.cross(omega, xi - c1), k1, cs1, -sn1)
            a = turn(a0, k1, cs1, -sn1)
        elif wp.static(not user):  # a still shape: its center (no pose to hold through the response)
            p0 = x0 - center
            p1 = xi - center
        seg = p1 - p0
        if wp.static(cheap):  # d1 >= eps and d1 > |p1 - p0|: no contact, and the segment cannot have crossed
            # (|p1 - p0| bounded by the sum of its components' sizes: a far particle takes no square root)
            if shape_far(size, radius, p1, wp.abs(seg[0]) + wp.abs(seg[1]) + wp.abs(seg[2]) + eps):
                return xi, vi
        length = wp.length(seg)
        reach = length + eps
        d1, n1 = frame_distance(center, velocity, omega, size, radius, mesh, p1, t1, reach)
        found = int(0)
        plane_p = p1 - d1 * n1
        plane_n = n1
        if wp.static(spun):  # the straight path x0 -> x1 about the moving center, then turned as p1 is
            c0_s, vel0_s = pose(center, velocity, t0)
            q0 = x0 - c0_s
            q_seg = (xi - c1) - q0
            q_length = wp.length(q_seg)
            if q_length > zero and (d1 < -eps or (d1 >= eps and q_length > d1)):
                d0, n0 = shape_sdf(size, radius, mesh, q0, reach)
                if d0 > zero:
                    found, plane_p, plane_n = entry(size, radius, mesh, q0, q_seg / q_length, q_length, eps)
                    plane_p = turn(plane_p, k1, cs1, -sn1)
                    plane_n = turn(plane_n, k1, cs1, -sn1)
                    if found == 1:  # (relative to the surface where it entered: its velocity there is along the plane)
                        w1 = turn(vi - vel1 - wp.cross(omega, turn(plane_p, k1, cs1, sn1)), k1, cs1, -sn1)
        elif length > zero and (d1 < -eps or (d1 >= eps and length > d1)):  # in deep, or could have crossed
            d0, n0 = frame_distance(center, velocity, omega, size, radius, mesh, p0, t0, reach)
            if d0 > zero:  # it started outside: where it entered
                u = seg / length
                if wp.static(user):
                    found, plane_p, plane_n = user_entry(radius, p0, u, length, eps, t1)
                else:
                    found, plane_p, plane_n = entry(size, radius, mesh, p0, u, length, eps)
        if found == 0 and d1 >= eps:
            return xi, vi
        if found == 0:
            plane_p = p1 - d1 * n1
            plane_n = n1
        # a curved surface falls away under a sliding particle: its normal acceleration relative to the tangent
        # plane is a.n + kappa |w_t|^2 (it leaves a sphere where v^2 / r exceeds the normal push)
        # (for a particle sliding on it: in the contact band, pushed in and about to rest, not one that bounces)
        if wp.static(curved):  # (flat faces: kappa = 0, nothing to add)
            a_n = wp.dot(a, plane_n)
            w_n = wp.dot(w1, plane_n)
            if found == 0 and a_n < zero and wp.abs(w_n) < eps_v - a_n * dt:
                w_t = w1 - w_n * plane_n
                if wp.static(spun):  # (relative to the frame moving with the center)
                    u1 = turn(vi - vel1, k1, cs1, -sn1)
                    w_t = u1 - wp.dot(u1, plane_n) * plane_n
                a = a + shape_bend(size, s.curvature, plane_p, w_t) * plane_n
        if wp.static(spun):  # the start's height over the plane: its own distance from the sphere (p0 lies where the
            # turning frame took it, off the tangent plane by the turn; its place along the plane kept, for friction)
            d0_s, n0_s = shape_sdf(size, radius, mesh, p0, reach)
            p0 = p0 + (d0_s - wp.dot(p0 - plane_p, plane_n)) * plane_n
        p, w = plane_response(p1, w1, p0, w0, a, plane_p, plane_n, restitution, friction, eps, eps_v, dt)
        if wp.static(not convex) and (found == 1 or d1 < -eps):  # non-convex: still inside after it -> onto it
            d2, n2 = frame_distance(center, velocity, omega, size, radius, mesh, p, t1, eps)
            if d2 < zero:
                p = p - d2 * n2
                wn = wp.dot(w, n2)
                if wn < zero:
                    w = w - wn * n2
        if wp.static(user):
            return p, w
        if wp.static(spun):  # back to the world: x = c + R p, v = v1 + R (w - w1) (the response's change alone)
            return c1 + turn(p, k1, cs1, sn1), vi + turn(w - w1, k1, cs1, sn1)
        if wp.static(moving):  # back to the world: x = c + R p, v = R w + v_body(x)
            x = c1 + turn(p, k1, cs1, sn1)
            return x, turn(w, k1, cs1, sn1) + vel1 + wp.cross(omega, x - c1)
        return center + p, w

    # f_out[i] = shape_contact(f_out[i])
    @wp.kernel(enable_backward=False, module="unique")
    @named(COLLIDERS)
    def contact_forces(
        # Model:
        s, free, inv_mass,
        # State in:
        x, v, t,
        # out:
        f_out,
    ):
        i = wp.tid()
        f_out[i] = shape_contact(s, i, x[i], v[i], f_out[i], inv_mass[i], free[i], t)

    # (x, v)_out[i] = shape_respond(start of the step, (x, v)_out[i])
    @wp.kernel(enable_backward=False, module="unique")
    @named(COLLIDERS)
    def respond_kernel(
        # Model:
        s, free,
        # State in (at the start of the step, time t):
        x_start, v_start, a_start, dt, t,
        # out:
        x_out, v_out,
    ):
        i = wp.tid()
        xi, vi = shape_respond(s, i, x_start[i], v_start[i], a_start[i], x_out[i], v_out[i], free[i], dt, t)
        x_out[i] = xi
        v_out[i] = vi

    made = (shape_contact, shape_respond, contact_forces, respond_kernel)
    _made[key] = made
    return made


_probes: dict = {}


def make_sdf_probe(sdf):
    """A kernel writing a user SDF's distance and normal at points [m] at time t (as the SDF gives them, before
    :func:`user_normal`): ``probe(points, t, d_out, n_out)``, for the watchdog's account of a blow-up."""
    if sdf not in _probes:

        @wp.kernel(enable_backward=False, module="unique")
        def probe(points: wp.array(dtype=Any), t: Any, d_out: wp.array(dtype=Any), n_out: wp.array(dtype=Any)):
            i = wp.tid()
            d, n = sdf(points[i], t)
            d_out[i] = type(t)(d)
            n_out[i] = type(points[i])(n)

        _probes[sdf] = probe
    return _probes[sdf]
