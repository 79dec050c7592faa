"""Meshes: reading OBJ and PLY files, checking them, and the spring network of a cloth mesh.

``load_mesh(path)`` keeps vertex identity: a face refers to its position indices only, so a vertex
shared by faces on both sides of a UV seam (or a normal crease) stays one vertex and the cloth does
not tear there. ``cloth_springs`` turns triangles or quads into the springs of
``Builder.add_cloth_mesh``; everything here is NumPy over whole arrays (no loop over faces or edges).
"""

from __future__ import annotations

import os
import re
from typing import NamedTuple

import numpy as np

from . import validate
from .errors import SceneError
from .sorting import unique

__all__ = ["load_mesh", "save_obj", "check_mesh", "weld_vertices", "cloth_springs", "ClothNetwork", "triangles"]


# --- checks ---------------------------------------------------------------------------------------

#: The largest vertex coordinate [m] a mesh may have: squares of lengths up to twice it stay finite in float64.
MAX_COORDINATE = 1.0e150


def _faces_array(faces, what: str) -> np.ndarray:
    try:
        f = np.asarray(faces)
    except (TypeError, ValueError):
        raise SceneError(f"{what}: faces must be an integer array of shape (F, 3) or (F, 4), got {faces!r}") from None
    if f.ndim != 2 or f.shape[1] not in (3, 4) or f.shape[0] == 0 or f.dtype.kind not in "iu":
        raise SceneError(f"{what}: faces must be a non-empty integer array of shape (F, 3) or (F, 4), "
                         f"got shape {f.shape} of {f.dtype}")
    return f.astype(np.int64)


def triangles(faces: np.ndarray) -> np.ndarray:
    """Quads (a, b, c, d) as the triangles (a, b, c), (a, c, d); triangles as they are; shape [T, 3]."""
    if faces.shape[1] == 3:
        return faces
    return np.concatenate([faces[:, [0, 1, 2]], faces[:, [0, 2, 3]]])


def _areas(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    e1 = vertices[tris[:, 1]] - vertices[tris[:, 0]]
    e2 = vertices[tris[:, 2]] - vertices[tris[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)


def _edges(faces: np.ndarray) -> np.ndarray:
    """Every face's sides (face-major, side k from corner k to k + 1), each sorted, shape [F * n, 2]."""
    sides = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    return np.sort(sides, axis=1)


def check_mesh(vertices, faces, what: str = "mesh", *, only_triangles: bool = False, isolated: bool = True,
               manifold: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Checks a mesh; returns (vertices float64 [V, 3], faces int64 [F, 3] or [F, 4]).

    Raises:
        SceneError: naming the item: a non-finite vertex, a face index out of range, a face with a
            repeated vertex or zero area, an edge shared by more than two faces (``manifold``), a
            vertex in no face (``isolated``), a face given twice (with ``manifold``); quads where only
            triangles are taken (``only_triangles``).
    """
    try:
        v = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise SceneError(f"{what}: vertices must be an array of shape (V, 3), got {vertices!r}") from None
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise SceneError(f"{what}: vertices must have shape (V, 3) with V >= 3, got {v.shape}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise SceneError(f"{what}: vertex {k} is not finite: {tuple(float(c) for c in v[k])}")
    far = np.abs(v).max(axis=1) > MAX_COORDINATE
    if far.any():
        k = int(np.argmax(far))
        raise SceneError(f"{what}: vertex {k} {tuple(float(c) for c in v[k])} is beyond {MAX_COORDINATE:.0e} m "
                         f"from the origin (the squares of its edges' lengths would overflow): use other units")
    f = _faces_array(faces, what)
    if only_triangles and f.shape[1] != 3:
        raise SceneError(f"{what}: faces must be triangles (F, 3), got shape {f.shape}")
    out = (f < 0) | (f >= len(v))
    if out.any():
        k = int(np.argmax(out.any(axis=1)))
        raise SceneError(f"{what}: face {k} {tuple(int(i) for i in f[k])} refers to a vertex out of range "
                         f"(the mesh has {len(v)} vertices)")
    srt = np.sort(f, axis=1)
    repeated = (srt[:, 1:] == srt[:, :-1]).any(axis=1)
    if repeated.any():
        k = int(np.argmax(repeated))
        raise SceneError(f"{what}: face {k} {tuple(int(i) for i in f[k])} repeats a vertex (zero area)")
    tris = triangles(f)
    # The zero-area test compares squares of lengths, so it does not depend on the mesh's size: it runs on
    # the vertices scaled by a power of two (exact) to coordinates within [-1, 1], where no square
    # overflows (a mesh 1e200 m across) or underflows to 0 (one 1e-200 m across).
    u = np.ldexp(v, -int(np.frexp(np.abs(v).max())[1]))
    area = _areas(u, tris)
    longest = np.max([np.sum((u[tris[:, a]] - u[tris[:, b]]) ** 2, axis=1) for a, b in ((0, 1), (1, 2), (2, 0))],
                     axis=0)
    flat = area <= 1e-12 * longest
    if flat.any():
        k = int(np.argmax(flat)) % len(f)
        raise SceneError(f"{what}: face {k} {tuple(int(i) for i in f[k])} has zero area")
    if manifold:
        corners = np.sort(f, axis=1)  # a face given twice (any order of its corners) would count its area twice
        order = np.lexsort(corners.T[::-1])  # (stable: equal rows keep their order)
        twice = (corners[order[1:]] == corners[order[:-1]]).all(axis=1)
        if twice.any():
            j, k = (int(i) for i in order[[np.argmax(twice), np.argmax(twice) + 1]])
            raise SceneError(f"{what}: face {k} {tuple(int(i) for i in f[k])} has the corners of face {j} "
                             f"{tuple(int(i) for i in f[j])} (a face given twice)")
        edges, counts = _unique_rows(_edges(f), return_counts=True)
        if (counts > 2).any():
            k = int(np.argmax(counts > 2))
            raise SceneError(f"{what}: edge {tuple(int(i) for i in edges[k])} is shared by {int(counts[k])} faces "
                             f"(non-manifold: at most 2)")
    if isolated:
        used = np.zeros(len(v), dtype=bool)
        used[f.reshape(-1)] = True
        if not used.all():
            k = int(np.argmax(~used))
            raise SceneError(f"{what}: vertex {k} is in no face (isolated)")
    return v, f


def weld_vertices(vertices, faces, tol: float, *, index: bool = False) -> tuple:
    """Merges vertices closer than ``tol`` [m] (sewn panels): each group becomes its first vertex;
    returns (vertices [V', 3], faces), faces renumbered, and with ``index`` also each given vertex's
    index among the kept ones, int64 [V]. Vertex order is kept (first occurrences)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    # (the faces are renumbered by indexing: -1 would wrap round to the last vertex, in silence)
    if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all() or f.ndim != 2 or f.dtype.kind not in "iu" \
            or ((f < 0) | (f >= len(v))).any():
        check_mesh(v, f, "weld")  # names the problem
    pairs = cKDTree(v).query_pairs(tol, output_type="ndarray") if tol > 0 else np.zeros((0, 2), dtype=np.int64)
    n = len(v)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    keep = np.sort(first)  # the kept vertices, in their original order
    new_index = np.empty(label.max() + 1, dtype=np.int64)
    new_index[label[keep]] = np.arange(len(keep))
    if index:
        return v[keep], new_index[label[f]], new_index[label]
    return v[keep], new_index[label[f]]


# --- the spring network of a cloth mesh -----------------------------------------------------------


class ClothNetwork(NamedTuple):
    """The springs and masses of a cloth mesh (vertex index pairs, each pair once, sorted rows).

    Attributes:
        structural: Unique edges (quad sides or triangle edges), shape [E, 2].
        shear: Both diagonals of each quad (empty for triangles), shape [S, 2].
        bend: Flip springs: triangles, the two vertices opposite each interior edge; quads, across
            each interior edge the two vertices next to each of its ends (the grid's two-apart
            springs), shape [B, 2].
        area: The area lumped at each vertex (a third of each triangle's) [m^2], shape [V].
        triangles: The mesh as triangles (quads split), shape [T, 3].
    """

    structural: np.ndarray
    shear: np.ndarray
    bend: np.ndarray
    area: np.ndarray
    triangles: np.ndarray


def _unique_rows(pairs: np.ndarray, **options):
    """``np.unique(pairs, axis=0, **options)`` for [m, 2] non-negative ints, through one int64 key a row
    (the same rows, order, inverse and counts; a sort of m keys instead of m rows)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    base = int(pairs.max()) + 1 if len(pairs) else 1
    keys = pairs[:, 0] * base + pairs[:, 1]
    got = np.unique(keys, **options) if options else unique(keys)
    keys, rest = (got[0], got[1:]) if isinstance(got, tuple) else (got, ())
    rows = np.stack([keys // base, keys % base], axis=1)
    return (rows, *rest) if rest else rows


def _unique_pairs(pairs: np.ndarray) -> np.ndarray:
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    return _unique_rows(pairs) if len(pairs) else pairs.reshape(0, 2)


def cloth_springs(vertices: np.ndarray, faces: np.ndarray) -> ClothNetwork:
    """The cloth network of a checked mesh (see :class:`ClothNetwork`)."""
    v, f = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    n = f.shape[1]
    tris = triangles(f)
    area = np.zeros(len(v))
    np.add.at(area, tris.reshape(-1), np.repeat(_areas(v, tris) / 3.0, 3))
    sides = _edges(f)  # occurrence r = face r // n, side r % n
    structural, inverse = _unique_rows(sides, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    counts = np.bincount(inverse, minlength=len(structural))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    interior = np.flatnonzero(counts == 2)
    first, second = order[starts[interior]], order[starts[interior] + 1]  # the two occurrences
    face = np.arange(len(f)).repeat(n)
    side = np.tile(np.arange(n), len(f))
    if n == 3:
        opposite = f[face, (side + 2) % 3]
        bend = _unique_pairs(np.stack([opposite[first], opposite[second]], axis=1))
        shear = np.zeros((0, 2), dtype=np.int64)
    else:
        start, end = f[face, side], f[face, (side + 1) % 4]
        before, after = f[face, (side - 1) % 4], f[face, (side + 2) % 4]  # start's and end's other neighbours
        low_is_start = start < end
        next_low = np.where(low_is_start, before, after)   # the neighbour of the edge's lower vertex
        next_high = np.where(low_is_start, after, before)  # the neighbour of its higher vertex
        bend = _unique_pairs(np.concatenate([np.stack([next_low[first], next_low[second]], axis=1),
                                             np.stack([next_high[first], next_high[second]], axis=1)]))
        shear = _unique_pairs(np.concatenate([f[:, [0, 2]], f[:, [1, 3]]]))
    return ClothNetwork(structural.astype(np.int64), shear, bend, area, tris.astype(np.int64))


# --- files ----------------------------------------------------------------------------------------


def _polygons(rows: list, where: str) -> np.ndarray:
    """Faces as (F, 3) or (F, 4) when all have that many corners, else every polygon fanned into triangles."""
    if not rows:
        raise SceneError(f"{where}: no faces")
    sizes = np.array([len(r) for r in rows])
    if (sizes < 3).any():
        k = int(np.argmax(sizes < 3))
        raise SceneError(f"{where}: face {k} has {int(sizes[k])} corners (at least 3)")
    try:
        if (sizes == 3).all() or (sizes == 4).all():
            return np.asarray(rows, dtype=np.int64)
        flat = np.concatenate([np.asarray(r, dtype=np.int64) for r in rows])
    except OverflowError:
        raise SceneError(f"{where}: a face index is beyond the 64-bit integer range") from None
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    owner = np.repeat(np.arange(len(rows)), sizes - 2)
    k = np.arange(len(owner)) - np.repeat(np.cumsum(sizes - 2) - (sizes - 2), sizes - 2)
    base = start[owner]
    return np.stack([flat[base], flat[base + k + 1], flat[base + k + 2]], axis=1)


def _plain_numbers(text: str) -> bool:
    """Whether ``text`` holds numbers as C reads them: ASCII, no ``_`` (Python's ``float()`` and ``int()``
    also read ``1_0`` as 10 and other scripts' digits, ``\u0663`` as 3)."""
    return text.isascii() and "_" not in text


def _load_obj(path: str) -> tuple[np.ndarray, np.ndarray]:
    with open(path, "r", encoding="utf-8-sig", errors="replace") as fh:  # (-sig: a byte-order mark is no text)
        lines = fh.read().splitlines()
    verts, faces = [], []
    highest = (0, 0)  # the largest positive index and its line
    pending, start = "", 0  # a line ending in a backslash goes on over the next one (named by its first line)
    for number, line in enumerate(lines, 1):  # reading a text file: one pass over its lines
        if not pending:
            start = number
        line = line.split("#", 1)[0]  # a comment runs from '#' to the line's end (after data too)
        stripped = line.rstrip()
        if stripped.endswith("\\"):
            pending += stripped[:-1] + " "
            if number == len(lines):
                raise SceneError(f"{path}:{start}: the file ends in a backslash (a line continued onto no line)")
            continue
        line, pending, number = pending + line, "", start
        parts = line.split()
        if not parts:
            continue
        if parts[0] in ("v", "f") and not _plain_numbers(line):  # (Python's float() and int() read "1_0" as 10)
            raise SceneError(f"{path}:{number}: bad {'vertex' if parts[0] == 'v' else 'face'} {line.strip()!r} "
                             f"(a number is ASCII digits, no '_')")
        if parts[0] == "v":
            try:
                verts.append([float(c) for c in parts[1:4]])
            except ValueError:
                raise SceneError(f"{path}:{number}: bad vertex {line.strip()!r}") from None
            if len(verts[-1]) != 3:
                raise SceneError(f"{path}:{number}: a vertex needs 3 coordinates, got {line.strip()!r}")
        elif parts[0] == "f":
            try:  # 'i', 'i/t', 'i//n', 'i/t/n': the position index only (vertex identity kept)
                ids = [int(p.split("/")[0]) for p in parts[1:]]
            except ValueError:
                raise SceneError(f"{path}:{number}: bad face {line.strip()!r}") from None
            for i in ids:  # 1-based; negative: relative to the vertices read so far
                if i == 0 or i < -len(verts):
                    why = "OBJ indices start at 1" if i == 0 else f"only {len(verts)} vertices before this line"
                    raise SceneError(f"{path}:{number}: face index {i} refers to no vertex ({why}): {line.strip()!r}")
            highest = max(highest, (max(ids, default=0), number))
            faces.append([i - 1 if i > 0 else len(verts) + i for i in ids])
    if not verts:
        raise SceneError(f"{path}: no vertices")
    if highest[0] > len(verts):
        raise SceneError(f"{path}:{highest[1]}: face index {highest[0]} refers to no vertex (the file has "
                         f"{len(verts)} vertices)")
    return np.asarray(verts, dtype=np.float64), _polygons(faces, path)


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


_PLY_END = re.compile(rb"^end_header[ \t]*\r?$", re.MULTILINE)
_PLY_INTEGER = re.compile(rb"[+-]?[0-9]+")
#: The integer types' ranges (a float type as a count or an index: no range, refused).
_PLY_RANGES = {code: (int(np.iinfo(code).min), int(np.iinfo(code).max)) for code in set(_PLY_TYPES.values())
               if np.dtype(code).kind in "iu"}


def _ply_int(token: bytes, code: str, path: str, where: str) -> int:
    """An ASCII PLY token of integer type ``code`` ("u1", "i4" ...): digits only, within the type's range
    (``int()`` took ``300`` as a uchar, ``0_2`` as 2, and a float literal was its ValueError)."""
    low, high = _PLY_RANGES.get(code, (None, None))
    if low is None:
        raise SceneError(f"{path}: {where}: the header declares {np.dtype(code).name}, where an integer type goes")
    if _PLY_INTEGER.fullmatch(token) is None:
        raise SceneError(f"{path}: {where}: {token.decode(errors='replace')!r} is not an integer (the header "
                         f"declares {np.dtype(code).name})")
    value = int(token)
    if not low <= value <= high:
        raise SceneError(f"{path}: {where}: {value} is beyond {np.dtype(code).name}'s range ({low} .. {high}), "
                         f"the type the header declares")
    return value


def _ply_column(tokens, code: str, path: str, where, values=None) -> None:
    """Refuses an ASCII PLY column (``tokens``, one per row) that its type ``code`` cannot hold: an integer
    type's non-integer token (``0.5`` or ``1e3``) or value beyond its range, a float type's finite value
    beyond it (``1e39`` as float); NumPy's, no loop over the rows. ``where(row)`` names the column's row in
    errors; ``values``: the tokens already read as float64 (else they are read here)."""
    text = np.asarray(tokens, dtype=bytes)
    under = np.char.find(text, b"_") >= 0 if text.size else np.zeros(0, dtype=bool)
    if under.any():  # (NumPy reads b"1_0" as 10, as Python's float() does)
        k = int(np.argmax(under))
        raise SceneError(f"{path}: {where(k)}: {text[k].decode(errors='replace')!r} is not a number (no '_' in one)")
    if np.dtype(code).kind in "iu":
        digits = np.char.isdigit(np.char.lstrip(text, b"+-")) if text.size else np.zeros(0, dtype=bool)
        k = int(np.argmin(digits)) if text.size and not digits.all() else None
        if k is not None:
            _ply_int(text[k], code, path, where(k))
        values = np.asarray(text, dtype=np.float64) if values is None else values
        info = np.iinfo(code)
        out = (values < info.min) | (values > info.max)
    else:
        values = np.asarray(text, dtype=np.float64) if values is None else values
        with np.errstate(over="ignore"):
            out = np.isfinite(values) & ~np.isfinite(values.astype(code))
    if out.any():
        k = int(np.argmax(out))
        if np.dtype(code).kind in "iu":
            _ply_int(text[k], code, path, where(k))
        raise SceneError(f"{path}: {where(k)}: {text[k].decode(errors='replace')} is beyond "
                         f"{np.dtype(code).name}'s range, the type the header declares")



def _load_ply(path: str) -> tuple[np.ndarray, np.ndarray]:
    with open(path, "rb") as fh:
        data = fh.read()
    # the header ends at the first line that is end_header itself (a comment may hold the words)
    found = _PLY_END.search(data)
    if not data.startswith(b"ply") or found is None:
        raise SceneError(f"{path}: not a PLY file (no 'ply' ... 'end_header')")
    end = found.start()
    body_start = data.index(b"\n", end) + 1
    header = data[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for line in header:
        p = line.split()
        if not p:
            continue
        if p[0] == "format":
            fmt = p[1]
        elif p[0] == "element":
            if "_" in p[2]:  # (int() read a count of 0_1 as 1)
                raise SceneError(f"{path}: element {p[1]} has count {p[2]!r} (a count is digits only)")
            elements.append([p[1], int(p[2]), []])
            if elements[-1][1] < 0:  # (a binary count of -1 went to np.frombuffer as "every byte left")
                raise SceneError(f"{path}: element {p[1]} has count {p[2]} (a count is 0 or more)")
        elif p[0] == "property" and elements:
            name = p[4] if p[1] == "list" else p[2]
            if any(q[0] == name for q in elements[-1][2]):  # (an ASCII table read the first one, in silence)
                raise SceneError(f"{path}: element {elements[-1][0]} has property {name!r} twice")
            if p[1] == "list":
                elements[-1][2].append((p[4], "list", _PLY_TYPES[p[2]], _PLY_TYPES[p[3]]))
            else:
                elements[-1][2].append((p[2], _PLY_TYPES[p[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise SceneError(f"{path}: unknown PLY format {fmt!r}")
    verts = faces = None
    if fmt == "ascii":
        tokens = data[body_start:].split()
        pos = 0
        for name, count, props in elements:
            if name == "vertex":
                listed = [q[0] for q in props if len(q) == 4]
                if listed:  # (the vertex table is read as rows of one token per property)
                    raise SceneError(f"{path}: the vertex element's list property {listed[0]!r} is not supported")
                width = len(props)
                table = np.asarray(tokens[pos:pos + count * width], dtype=np.float64).reshape(count, width)
                for j, (prop, code) in enumerate(props):  # (each property's type, as a binary file reads it)
                    _ply_column(tokens[pos + j:pos + count * width:width], code, path,
                                lambda row, prop=prop: f"vertex {row}: property {prop!r}", table[:, j])
                pos += count * width
                names = [q[0] for q in props]
                verts = table[:, [names.index(c) for c in "xyz"]]
            elif name == "face":
                # the faces are the vertex_indices list (any other list, MeshLab's texcoord: skipped by its count)
                lists = [q for q in props if len(q) == 4]
                index = next((q for q in lists if q[0] in ("vertex_indices", "vertex_index")),
                             lists[0] if len(lists) == 1 else None)
                if index is None:
                    raise SceneError(f"{path}: the face element has no vertex_indices list")
                rows = []
                for k in range(count):  # a text file: read in order
                    row = None
                    for prop in props:
                        if pos >= len(tokens):
                            raise SceneError(f"{path}: the file ends before face {k} (the header has {count} faces)")
                        if len(prop) != 4:  # (a scalar: checked as its type, then skipped)
                            _ply_column(tokens[pos:pos + 1], prop[1], path,
                                        lambda _, k=k, prop=prop: f"face {k}: property {prop[0]!r}")
                            pos += 1
                            continue
                        m = _ply_int(tokens[pos], prop[2], path, f"face {k}: the count of {prop[0]!r}")
                        if pos + 1 + m > len(tokens):  # (a slice would give the items left, in silence)
                            raise SceneError(f"{path}: face {k} has {m} {'corners' if prop is index else 'items'}, "
                                             f"but the file ends after {len(tokens) - pos - 1} of them (a truncated "
                                             f"file)")
                        if prop is index:
                            row = [_ply_int(t, prop[3], path, f"face {k}: corner {c}")
                                   for c, t in enumerate(tokens[pos + 1:pos + 1 + m])]
                        else:
                            _ply_column(tokens[pos + 1:pos + 1 + m], prop[3], path,
                                        lambda row, k=k, prop=prop: f"face {k}: {prop[0]!r} item {row}")
                        pos += 1 + m
                    rows.append(row)
                faces = _polygons(rows, path)
            elif any(len(q) == 4 for q in props):  # another element's lists: skipped row by row, each by its count
                for k in range(count):
                    for prop in props:
                        pos += 1 + _ply_int(tokens[pos], prop[2], path, f"{name} {k}: the count of {prop[0]!r}") \
                            if len(prop) == 4 else 1
            else:
                pos += count * len(props)
        if pos < len(tokens):  # (the rest was dropped, in silence: a face added without raising the count)
            raise SceneError(f"{path}: {len(tokens) - pos} values after the last element (the header's element "
                             f"counts read fewer than the file holds: raise them, or remove the rest)")
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = body_start
        for name, count, props in elements:
            lists = [q for q in props if len(q) == 4]
            if not lists:
                dtype = np.dtype([(q[0], order + q[1]) for q in props])
                table = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
                offset += dtype.itemsize * count
                if name == "vertex":
                    verts = np.stack([table[c].astype(np.float64) for c in "xyz"], axis=1)
                continue
            if name != "face":
                raise SceneError(f"{path}: binary PLY element {name!r} with list properties is not supported")
            # the faces are the vertex_indices list (as in ASCII files); the row layout, every list's
            # length included, is the first face's, and every row must have it (one table, no loop)
            index = next((q for q in lists if q[0] in ("vertex_indices", "vertex_index")),
                         lists[0] if len(lists) == 1 else None)
            if index is None:
                raise SceneError(f"{path}: the face element has no vertex_indices list")
            fields, lengths, at = [], {}, offset
            for k, q in enumerate(props):
                if len(q) != 4:
                    fields.append((f"s{k}", order + q[1]))
                    at += np.dtype(q[1]).itemsize
                    continue
                # a list's count, and the corner indices, are integers (a float index 1.7 was read as 1)
                integers = ((q[2], f"the count of {q[0]!r}"),) + (((q[3], f"{q[0]!r}"),) if q is index else ())
                for code, what in integers:
                    if code not in _PLY_RANGES:
                        raise SceneError(f"{path}: face element: {what}: the header declares {np.dtype(code).name}, "
                                         f"where an integer type goes")
                n = int(np.frombuffer(data, dtype=order + q[2], count=1, offset=at)[0])
                if q is index and n < 3:  # (as the ASCII faces: a face has at least 3 corners)
                    raise SceneError(f"{path}: face 0 has {n} corners (at least 3)")
                fields += [(f"n{k}", order + q[2]), (f"l{k}", order + q[3], (n,))]
                lengths[k] = n
                at += np.dtype(q[2]).itemsize + n * np.dtype(q[3]).itemsize
            dtype = np.dtype(fields)
            table = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            for k, n in lengths.items():
                if (table[f"n{k}"] != n).any():
                    raise SceneError(f"{path}: binary PLY faces of mixed sizes are not supported (the face element's "
                                     f"{props[k][0]!r} lists: save triangles or quads)")
            faces = table[f"l{props.index(index)}"].astype(np.int64)
            offset += dtype.itemsize * count
    if verts is None or faces is None:
        raise SceneError(f"{path}: a PLY mesh needs 'vertex' and 'face' elements")
    return verts, faces


def load_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Reads an OBJ or PLY (ASCII or binary) mesh: returns (vertices float64 [V, 3], faces int64
    [F, 3] or [F, 4]; polygons of mixed sizes fanned into triangles).

    Faces refer to position indices only (texture and normal indices are dropped), so vertices are
    never split at UV seams. Checking is left to the user of the mesh (``add_cloth_mesh`` checks).

    Raises:
        SceneError: for a missing file, an unknown extension or a malformed file.
    """
    path = validate.path(path, "load_mesh: path")  # (5 and None were TypeErrors; bytes an "unknown format")
    if os.path.isdir(path):
        raise SceneError(f"mesh file {path!r} is a folder, not a mesh file")
    if not os.path.isfile(path):
        raise SceneError(f"mesh file {path!r} does not exist")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        return _load_obj(path)
    if ext == ".ply":
        try:
            return _load_ply(path)
        except (ValueError, KeyError, IndexError) as err:
            if isinstance(err, SceneError):
                raise
            raise SceneError(f"{path}: malformed PLY ({err})") from None
    raise SceneError(f"mesh file {path!r}: unknown format {ext!r} (.obj or .ply)")


def save_obj(path, vertices, faces) -> None:
    """Writes vertices [V, 3] and faces [F, k] (0-based, k >= 3) as an OBJ file.

    Raises:
        SceneError: before the file is opened, for vertices that are not finite 3-vectors, or faces
            that are not integer indices of those vertices (a float index was truncated, -1 and 2.7
            written as 0 and 3, ``True`` as 1: a file naming other vertices or none), ragged or of
            fewer than 3 corners.
    """
    path = validate.path(path, "save_obj: path")
    v = validate.vec3s(vertices, None, "save_obj: vertices")
    try:
        shape = np.shape(faces)
    except ValueError:  # (ragged rows)
        shape = None
    if shape is None or len(shape) != 2 or shape[0] == 0 or shape[1] < 3:
        raise SceneError(f"save_obj: faces must be a non-empty table of shape (F, k), k >= 3, got "
                         f"{validate.short(faces)}")
    f = validate.indices(faces, "save_obj: faces", len(v), item="vertex", shape=(-1, shape[1])) + 1
    with open(path, "w", encoding="utf-8") as fh:
        np.savetxt(fh, v, fmt="v %.17g %.17g %.17g")
        np.savetxt(fh, f, fmt="f" + " %d" * f.shape[1])
