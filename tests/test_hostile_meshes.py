"""Malformed mesh files: every one is a SceneError naming the file (and line) and the value, never
an OverflowError, a silently lost vertex or a numerical warning on the terminal."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import particledyn as pd

ROOT = Path(__file__).resolve().parents[1]
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("face,match", [
    ("f 0 1 2", r"mesh.obj:4: face index 0 refers to no vertex \(OBJ indices start at 1\)"),
    ("f -1 -2 -4", r"mesh.obj:4: face index -4 refers to no vertex \(only 3 vertices before this line\)"),
    ("f 1 2 4", r"mesh.obj:4: face index 4 refers to no vertex \(the file has 3 vertices\)"),
    ("f 1 2 99999999999999999999999", r"mesh.obj:4: face index 99999999999999999999999 refers to no vertex"),
])
def test_obj_face_indices_that_refer_to_no_vertex(tmp_path, face, match):
    # before: index 0 and -4 became -1 and 3 (NumPy wraps -1: a collider's face would take the last
    # vertex), the 23-digit index an OverflowError ("internal error" on the command line)
    path = write(tmp_path, "mesh.obj", TRI + face + "\n")
    with pytest.raises(pd.SceneError, match=match):
        pd.load_mesh(path)




def test_relative_and_forward_obj_indices_read(tmp_path):
    path = write(tmp_path, "rel.obj", TRI + "f -3 -2 -1\nv 1 1 0\nf 2 4 3\n")
    vertices, faces = pd.load_mesh(path)
    assert faces.tolist() == [[0, 1, 2], [1, 3, 2]]
    assert vertices.shape == (4, 3)


def test_a_byte_order_mark_does_not_drop_the_first_vertex(tmp_path):
    # before: the line '\ufeffv 0 0 0' was no 'v' line, so vertex 1 was lost and every index shifted
    path = tmp_path / "bom.obj"
    path.write_bytes(b"\xef\xbb\xbf" + (TRI + "f 1 2 3\n").encode())
    vertices, faces = pd.load_mesh(path)
    np.testing.assert_array_equal(vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert faces.tolist() == [[0, 1, 2]]


def test_an_ascii_ply_index_beyond_int64_is_a_scene_error(tmp_path):
    path = tmp_path / "huge.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                     b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                     b"0 0 0\n1 0 0\n0 1 0\n3 0 1 99999999999999999999999\n")
    # (beyond the int the header declares, before the 64-bit range: tests/test_hostile_round9_ply_types.py)
    with pytest.raises(pd.SceneError, match=r"huge.ply: face 0: corner 2: 99999999999999999999999 is beyond int32's"):
        pd.load_mesh(path)


def test_a_folder_is_named_as_a_folder(tmp_path):
    with pytest.raises(pd.SceneError, match="is a folder, not a mesh file"):
        pd.load_mesh(tmp_path)


@pytest.mark.parametrize("scale", [1e-200, 1e-150, 1e-100, 1e140])
def test_the_zero_area_check_does_not_depend_on_the_mesh_size(scale):
    # a right triangle scaled by 1e-150 has area; before, its squared edges underflowed to 0 and it
    # was refused as "zero area" (beyond 1e150 m a mesh is refused by its vertex: test_hostile_ranges)
    vertices = scale * np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    faces = np.array([[0, 1, 2], [1, 3, 2]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v, f = pd.meshes.check_mesh(vertices, faces)
    np.testing.assert_array_equal(v, vertices)
    flat = vertices.copy()
    flat[2] = scale * np.array([2.0, 0.0, 0.0])  # on the line of 0 and 1: zero area at any scale
    with pytest.raises(pd.SceneError, match="face 0 .* has zero area"):
        pd.meshes.check_mesh(flat, faces)


def test_cli_a_bad_mesh_index_is_one_line(tmp_path):
    write(tmp_path, "bad.obj", TRI + "f 1 2 99999999999999999999999\n")
    scene = write(tmp_path, "s.toml", '[[meshes]]\nfile = "bad.obj"\n')
    proc = subprocess.run([sys.executable, "-m", "particledyn", "run", str(scene), "--steps", "1", "-q"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "face index 99999999999999999999999 refers to no vertex" in lines[0], proc.stderr


@pytest.mark.parametrize("corners", [0, 2])
def test_binary_ply_faces_with_fewer_than_3_corners_are_named(tmp_path, corners):
    # before: the faces came back as an (F, 2) array, refused later as "faces must be ... (F, 3) or (F, 4)"
    import struct

    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
              b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
    body = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B", corners) + \
        struct.pack(f"<{corners}i", *range(corners))
    path = tmp_path / "thin.ply"
    path.write_bytes(header + body)
    with pytest.raises(pd.SceneError, match=rf"thin.ply: face 0 has {corners} corners \(at least 3\)"):
        pd.load_mesh(path)


@pytest.mark.parametrize("faces,named", [([[0, 2, 1], [0, 2, 1]], (1, 0)), ([[0, 2, 1], [1, 2, 3], [2, 0, 1]], (2, 0)),
                                         ([[1, 2, 3], [0, 2, 1], [3, 1, 2]], (2, 0))])
def test_a_face_given_twice_is_refused(faces, named):
    # before: each edge was shared by "2 faces" (manifold), and the duplicate doubled its corners' masses
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    used = vertices[: max(max(f) for f in faces) + 1]
    b = pd.Builder()
    with pytest.raises(pd.SceneError, match=rf"cloth mesh: face {named[0]} .* has the corners of face {named[1]} "
                                            r".* \(a face given twice\)"):
        b.add_cloth_mesh(used, np.array(faces))


def test_two_distinct_faces_masses_are_a_third_of_their_areas():
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    b = pd.Builder()
    b.add_cloth_mesh(vertices, np.array([[1, 2, 3], [0, 2, 1]]), density=0.3)
    np.testing.assert_allclose(b.build(precision="float64").masses, 0.3 * 0.5 / 3 * np.array([1, 2, 2, 1]))
