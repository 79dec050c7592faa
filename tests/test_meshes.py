"""Meshes: OBJ / PLY reading, the checks, welding and the cloth spring network of add_cloth_mesh.

Oracles: a quad grid written to OBJ builds exactly add_cloth_grid's structural, shear and two-apart
bend springs (the flip springs across a quad mesh's interior edges are the grid's two-apart
springs); a triangulated grid against a NumPy enumeration of its edges and flip pairs written from
the grid's rows and columns; the same mesh through OBJ and PLY (ASCII and binary); areas summing to
the cloth's area.
"""

import numpy as np
import pytest

import particledyn as pd
from particledyn.meshes import check_mesh, cloth_springs, save_obj, weld_vertices


def grid(nx, ny, h):
    cols, rows = np.meshgrid(np.arange(nx), np.arange(ny))
    idx = rows * nx + cols
    pos = np.zeros((nx * ny, 3))
    pos[:, 0] = cols.reshape(-1) * h
    pos[:, 2] = rows.reshape(-1) * h
    return pos, idx


def quad_grid(nx, ny, h):
    pos, idx = grid(nx, ny, h)
    return pos, np.stack([idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]], -1).reshape(-1, 4), idx


def sorted_pairs(pairs):
    pairs = np.sort(np.asarray(pairs).reshape(-1, 2), axis=1)
    return np.unique(pairs, axis=0)


def write_ply(path, vertices, faces, fmt):
    header = (f"ply\nformat {fmt} 1.0\ncomment made by a test\nelement vertex {len(vertices)}\n"
              "property float x\nproperty float y\nproperty float z\nproperty uchar red\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(path, "wb") as fh:
        fh.write(header.encode())
        if fmt == "ascii":
            for v in vertices:
                fh.write(f"{v[0]} {v[1]} {v[2]} 7\n".encode())
            for f in faces:
                fh.write((f"{len(f)} " + " ".join(str(int(i)) for i in f) + "\n").encode())
        else:
            order = "<" if fmt == "binary_little_endian" else ">"
            vt = np.dtype([("x", order + "f4"), ("y", order + "f4"), ("z", order + "f4"), ("r", "u1")])
            rows = np.zeros(len(vertices), dtype=vt)
            rows["x"], rows["y"], rows["z"], rows["r"] = vertices[:, 0], vertices[:, 1], vertices[:, 2], 7
            fh.write(rows.tobytes())
            ft = np.dtype([("n", "u1"), ("i", order + "i4", (faces.shape[1],))])
            frows = np.zeros(len(faces), dtype=ft)
            frows["n"], frows["i"] = faces.shape[1], faces
            fh.write(frows.tobytes())


def test_a_quad_grid_from_obj_builds_exactly_the_cloth_grids_springs(tmp_path):
    nx, ny, h = 6, 5, 0.1
    pos, quads, _ = quad_grid(nx, ny, h)
    save_obj(tmp_path / "grid.obj", pos, quads)
    v, f = pd.load_mesh(tmp_path / "grid.obj")
    assert f.shape == (len(quads), 4)  # the quads kept as quads
    b = pd.Builder()
    idx = b.add_cloth_mesh(v, f, density=1.0, stiffness=100.0, damping=0.1)
    ref = pd.Builder()
    ref.add_cloth_grid(nx, ny, h, stiffness=100.0, damping=0.1)
    assert b.spring_count == ref.spring_count
    mine = np.concatenate(b._spring_ends)
    theirs = np.concatenate(ref._spring_ends)
    np.testing.assert_array_equal(sorted_pairs(mine), sorted_pairs(theirs))
    # rest lengths from the mesh: the grid's h, h sqrt 2, 2 h
    rest = dict(zip(map(tuple, np.sort(mine, 1)), np.concatenate(b._spring_rest)))
    for (i, j), r in zip(map(tuple, np.sort(theirs, 1)), np.concatenate(ref._spring_rest)):
        assert rest[(i, j)] == pytest.approx(r, rel=1e-12)
    # masses: density times the area, a third of each triangle to its corners
    m = np.concatenate(b._mass)
    assert m.sum() == pytest.approx((nx - 1) * (ny - 1) * h * h)
    np.testing.assert_array_equal(idx, np.arange(nx * ny))


def test_a_triangulated_grid_matches_a_numpy_enumeration_of_edges_and_flip_pairs():
    nx, ny, h = 5, 4, 0.2
    pos, g = grid(nx, ny, h)
    a, b_, c, d = g[:-1, :-1], g[:-1, 1:], g[1:, :-1], g[1:, 1:]
    tris = np.concatenate([np.stack([a, c, b_], -1).reshape(-1, 3), np.stack([b_, c, d], -1).reshape(-1, 3)])
    net = cloth_springs(*check_mesh(pos, tris))
    edges = [np.stack([g[:, :-1], g[:, 1:]], -1), np.stack([g[:-1, :], g[1:, :]], -1), np.stack([b_, c], -1)]
    np.testing.assert_array_equal(net.structural, sorted_pairs(np.concatenate([e.reshape(-1, 2) for e in edges])))
    flips = [np.stack([a, d], -1),  # across each cell's diagonal
             np.stack([g[:-2, 1:], g[2:, :-1]], -1),  # across the interior row edges (j, i)-(j, i+1)
             np.stack([g[:-1, 2:], g[1:, :-2]], -1)]  # across the interior column edges (j, i)-(j+1, i)
    np.testing.assert_array_equal(net.bend, sorted_pairs(np.concatenate([f.reshape(-1, 2) for f in flips])))
    assert len(net.shear) == 0
    assert net.area.sum() == pytest.approx((nx - 1) * (ny - 1) * h * h)


def test_bend_stiffness_and_builder_springs_for_triangles():
    pos, quads, _ = quad_grid(4, 4, 0.1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    b = pd.Builder()
    b.add_cloth_mesh(pos, tris, stiffness=50.0, bend_stiffness=2.0)
    net = cloth_springs(pos, tris)
    ks = np.concatenate(b._spring_ks)
    assert b.spring_count == len(net.structural) + len(net.bend)
    assert (ks == 50.0).sum() == len(net.structural) and (ks == 2.0).sum() == len(net.bend)
    b0 = pd.Builder()
    b0.add_cloth_mesh(pos, tris, bend_stiffness=0.0)
    assert b0.spring_count == len(net.structural)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_reads_the_same_mesh_as_obj(tmp_path, fmt):
    pos, quads, _ = quad_grid(4, 3, 0.25)
    write_ply(tmp_path / "m.ply", pos, quads, fmt)
    v, f = pd.load_mesh(tmp_path / "m.ply")
    np.testing.assert_allclose(v, pos, rtol=1e-7)
    np.testing.assert_array_equal(f, quads)


def test_obj_keeps_vertex_identity_across_uv_seams(tmp_path):
    # two triangles sharing an edge whose corners have different texture coordinates on each side
    text = ("v 0 0 0\nv 1 0 0\nv 0 0 1\nv 1 0 1\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvt 0.5 0.5\nvt 0.2 0.2\n"
            "vn 0 1 0\nf 1/1/1 3/3/1 2/2/1\nf 2/5/1 3/6/1 4/4/1\n")
    (tmp_path / "seam.obj").write_text(text)
    v, f = pd.load_mesh(tmp_path / "seam.obj")
    assert v.shape == (4, 3)
    np.testing.assert_array_equal(f, [[0, 2, 1], [1, 2, 3]])
    net = cloth_springs(v, f)
    assert len(net.structural) == 5 and len(net.bend) == 1  # one shared edge: the cloth is not torn


def test_obj_polygons_of_mixed_sizes_are_fanned_into_triangles(tmp_path):
    (tmp_path / "mixed.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 2 0 0\nf 1 2 3 4\nf 2 5 3\nf -3 -1 -2\n")
    v, f = pd.load_mesh(tmp_path / "mixed.obj")
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [1, 4, 2], [2, 4, 3]])


def test_weld_merges_duplicated_vertices_of_sewn_panels():
    pos, quads, _ = quad_grid(3, 3, 0.5)
    # the right panel: a copy shifted by one grid width, its left column duplicating the left panel's right one
    right = pos + np.array([1.0, 0.0, 0.0]) + 1e-9
    faces = np.concatenate([quads, quads + len(pos)])
    v, f = weld_vertices(np.vstack([pos, right]), faces, 1e-6)
    assert len(v) == 2 * len(pos) - 3
    b = pd.Builder()
    b.add_cloth_mesh(np.vstack([pos, right]), faces, weld=1e-6)
    ref = pd.Builder()
    ref.add_cloth_grid(5, 3, 0.5)
    assert b.particle_count == 15 and b.spring_count == ref.spring_count


@pytest.mark.parametrize("vertices,faces,message", [
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "face 0 .* out of range"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, -1, 2]], "face 0 .* out of range"),
    ([[0, 0, 0], [1, 0, 0], [0, float("nan"), 0]], [[0, 1, 2]], "vertex 2 is not finite"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 3, 1], [0, 1, 2]], "face 1 .* zero area"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 1]], "face 0 .* repeats a vertex"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], [[0, 1, 2], [1, 0, 3], [0, 1, 4]],
     r"edge \(0, 1\) is shared by 3 faces"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]], [[0, 1, 2]], "vertex 3 is in no face"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "faces must be a non-empty integer array"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], r"vertices must have shape \(V, 3\)"),
])
def test_bad_meshes_are_refused_naming_the_item(vertices, faces, message):
    with pytest.raises(pd.SceneError, match="cloth mesh: " + message):
        pd.Builder().add_cloth_mesh(vertices, faces)


def test_bad_mesh_files_are_refused(tmp_path):
    with pytest.raises(pd.SceneError, match="does not exist"):
        pd.load_mesh(tmp_path / "none.obj")
    (tmp_path / "m.stl").write_text("solid")
    with pytest.raises(pd.SceneError, match="unknown format"):
        pd.load_mesh(tmp_path / "m.stl")
    (tmp_path / "bad.obj").write_text("v 0 0 zero\n")
    with pytest.raises(pd.SceneError, match="bad.obj:1: bad vertex"):
        pd.load_mesh(tmp_path / "bad.obj")
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n")
    with pytest.raises(pd.SceneError, match="bad.ply"):
        pd.load_mesh(tmp_path / "bad.ply")


def test_a_cloth_mesh_draped_on_a_sphere_runs_fused_and_stays_outside():
    pos, quads, _ = quad_grid(8, 8, 0.05)
    pos += np.array([-0.175, 0.6, -0.175])
    b = pd.Builder()
    b.add_cloth_mesh(pos, quads, density=1.0, stiffness=50.0, damping=0.01)
    b.add_force(pd.Gravity((0, -9.81, 0)))
    b.add_sphere((0, 0, 0), 0.5, friction=0.3, restitution=0.0)
    system = b.build()
    system.run(pd.SymplecticEuler(), 1e-3, 600)
    x = system.positions()
    assert np.isfinite(x).all()
    assert (np.linalg.norm(x, axis=1) > 0.5 - 1e-5).all()
    assert np.linalg.norm(x, axis=1).min() < 0.5 + 1e-3  # it reached the sphere and lies on it
