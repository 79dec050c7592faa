"""Rerun recordings: read back with rerun.chunk.RrdReader and compared with independent runs."""

import os
import subprocess
import sys

import numpy as np
import pytest

import particledyn as pd
from particledyn.cli import simulate
from particledyn.scenes import get_scene

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from particledyn.recorder import Recorder, vertex_normals  # noqa: E402

ENV = dict(os.environ, RERUN_ANALYTICS="0")


# --- reading recordings back --------------------------------------------------------------------


def _chunks(path, entity, component):
    store = RrdReader(str(path)).store()
    return [c for c in store.stream().filter(content=entity, components=component).to_chunks()
            if component in c.to_record_batch().schema.names]


def _rows(column):
    """Each row of an Arrow list column as a NumPy array (e.g. positions [count, 3], strips [m, 2, 3])."""
    return [np.array(row.as_py()) for row in column]


def frames_of(path, entity, component):
    """{frame: array} of a temporal component, and the number of static rows of it."""
    frames, static = {}, 0
    for chunk in _chunks(path, entity, component):
        rb = chunk.to_record_batch()
        if chunk.is_static:
            static += rb.num_rows
            continue
        for f, value in zip(rb.column("frame").to_pylist(), _rows(rb.column(component))):
            assert f not in frames, f"frame {f} of {entity} logged twice"
            frames[f] = value
    return frames, static


def static_of(path, entity, component):
    rows = []
    for chunk in _chunks(path, entity, component):
        if chunk.is_static:
            rows += _rows(chunk.to_record_batch().column(component))
    return rows


def scalars_of(path, entity):
    out = {}
    for chunk in _chunks(path, entity, "Scalars:scalars"):
        rb = chunk.to_record_batch()
        for f, v in zip(rb.column("frame").to_pylist(), rb.column("Scalars:scalars").to_pylist()):
            out[f] = v[0]
    return dict(sorted(out.items()))


def verify(path):
    r = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                       text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


# --- tests ------------------------------------------------------------------------------------------


def test_import_particledyn_does_not_import_rerun():
    code = ("import sys, particledyn, particledyn.cli, particledyn.scenes, particledyn.scenefile, "
            "particledyn.recorder; assert 'rerun' not in sys.modules, 'rerun imported'; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def _record(tmp_path, scene="hanging-cloth", size=4, solver="verlet", dt=1e-3, steps=10, every=3,
            precision="float32", **recorder_options):
    sc = get_scene(scene)
    system = sc.builder(size, 0).build(device="cpu", precision=precision)
    path = tmp_path / f"{scene}.rrd"
    with Recorder(path, body=sc.body, **recorder_options) as rec:
        rec.open(system)
        simulate(system, pd.make_solver(solver), dt, steps, every=every, recorder=rec)
    return path, system, sc


def _reference_states(scene, size, solver, dt, steps, every, precision="float32"):
    """Positions and energies after 0, every, 2 every, ... and `steps` steps, from an independent run."""
    system = get_scene(scene).builder(size, 0).build(device="cpu", precision=precision)
    s = pd.make_solver(solver)
    xs, energies = [system.positions()], [(system.kinetic_energy(), system.potential_energy())]
    for k in range(1, steps + 1):
        s.step(system, dt)
        if k % every == 0 or k == steps:
            xs.append(system.positions())
            energies.append((system.kinetic_energy(), system.potential_energy()))
    return system, xs, energies


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_frames_equal_states_of_an_independent_run(tmp_path, precision):
    steps, every = 10, 3
    path, system, sc = _record(tmp_path, steps=steps, every=every, precision=precision)
    verify(path)
    _, ref, _ = _reference_states("hanging-cloth", 4, "verlet", 1e-3, steps, every, precision)
    assert len(ref) == 5  # frames 0 (initial), after 3, 6, 9 steps, and the last after 10

    points, _ = frames_of(path, "/world/cloth/particles", "Points3D:positions")
    surface, _ = frames_of(path, "/world/cloth/surface", "Mesh3D:vertex_positions")
    assert sorted(points) == list(range(len(ref))) == sorted(surface)
    for k, x in enumerate(ref):
        np.testing.assert_array_equal(points[k], x.astype(np.float32), err_msg=f"frame {k}")
        np.testing.assert_array_equal(surface[k], x.astype(np.float32), err_msg=f"frame {k}")
    # the frames really differ: no frame aliases a live buffer that kept changing
    assert not np.array_equal(points[1], points[4])


def test_sim_time_timeline(tmp_path):
    path, _, _ = _record(tmp_path, steps=10, every=3, dt=2e-3)
    times = {}
    for chunk in _chunks(path, "/world/cloth/particles", "Points3D:positions"):
        rb = chunk.to_record_batch()
        if not chunk.is_static:
            ns = rb.column("sim_time").cast("int64").to_pylist()
            times.update(zip(rb.column("frame").to_pylist(), ns))
    expected = {0: 0.0, 1: 6e-3, 2: 12e-3, 3: 18e-3, 4: 20e-3}
    assert sorted(times) == sorted(expected)
    for f, t in expected.items():
        assert times[f] == pytest.approx(t * 1e9, abs=2)


def test_static_topology_logged_once(tmp_path):
    path, system, _ = _record(tmp_path)
    tris = static_of(path, "/world/cloth/surface", "Mesh3D:triangle_indices")
    assert len(tris) == 1
    np.testing.assert_array_equal(tris[0], system.triangles)
    _, temporal_tris = frames_of(path, "/world/cloth/surface", "Mesh3D:triangle_indices")
    assert temporal_tris == 1  # only the static row; none per frame
    store = RrdReader(str(path)).store()
    chunks = store.stream().filter(content="/world/cloth/surface", components="Mesh3D:triangle_indices").to_chunks()
    assert sum(not c.is_static for c in chunks) == 0
    colors = static_of(path, "/world/cloth/particles", "Points3D:colors")
    assert len(colors) == 1 and len(colors[0]) == system.particle_count
    # a cloth is drawn as its surface: no per-spring segments by default
    assert "/world/cloth/springs" not in store.schema().entity_paths()


def test_springs_as_segments(tmp_path):
    steps, every = 8, 4
    path, system, _ = _record(tmp_path, scene="rope", size=6, steps=steps, every=every)
    _, ref, _ = _reference_states("rope", 6, "verlet", 1e-3, steps, every)
    ends = system.forces[0].ends
    strips, _ = frames_of(path, "/world/rope/springs", "LineStrips3D:strips")
    assert sorted(strips) == [0, 1, 2]
    for k, x in enumerate(ref):
        seg = strips[k].reshape(len(ends), 2, 3)
        np.testing.assert_array_equal(seg[:, 0], x[ends[:, 0]].astype(np.float32))
        np.testing.assert_array_equal(seg[:, 1], x[ends[:, 1]].astype(np.float32))


def test_blueprint_present(tmp_path):
    path, _, _ = _record(tmp_path)
    reader = RrdReader(str(path))
    blueprints = reader.blueprints()
    assert len(blueprints) == 1 and blueprints[0].application_id == "particledyn"
    views = {}
    store = reader.store(store=blueprints[0])
    for chunk in store.stream().to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kind = rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
            origin = rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]
            views[origin] = kind
    assert views == {"/world": "3D", "/metrics": "TimeSeries", "/timing": "TimeSeries"}


def test_energy_and_timing_series(tmp_path):
    steps, every = 12, 4
    path, _, _ = _record(tmp_path, steps=steps, every=every)
    _, _, energies = _reference_states("hanging-cloth", 4, "verlet", 1e-3, steps, every)
    ke = scalars_of(path, "/metrics/energy/kinetic")
    pe = scalars_of(path, "/metrics/energy/potential")
    total = scalars_of(path, "/metrics/energy/total")
    assert list(ke) == list(pe) == list(total) == [0, 1, 2, 3]
    for f, (k_ref, p_ref) in enumerate(energies):
        assert ke[f] == pytest.approx(k_ref, rel=1e-6, abs=1e-12)
        assert pe[f] == pytest.approx(p_ref, rel=1e-6)
        assert total[f] == pytest.approx(ke[f] + pe[f], rel=1e-12)
    step_ms = scalars_of(path, "/timing/step_ms")
    assert list(step_ms) == [2, 3]  # frame 1's steps include the kernels' compile: left out
    assert all(v > 0 for v in step_ms.values())
    assert list(scalars_of(path, "/timing/log_ms")) == [1, 2, 3]


def test_planes_drawn_on_their_planes(tmp_path):
    b = pd.Builder()
    if not hasattr(b, "add_plane"):
        pytest.skip("Builder.add_plane is not available")
    b.add_particles(np.array([[0.0, 1.0, 0.0], [0.5, 1.2, 0.3]]))
    b.add_force(pd.Gravity())
    b.add_plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    b.add_plane((1.0, 0.0, 0.0), (-1.0, 0.0, 1.0))
    system = b.build()
    path = tmp_path / "planes.rrd"
    with Recorder(path, body="balls") as rec:
        rec.open(system)
    verify(path)
    for k, (p, n) in enumerate([((0, 0, 0), (0, 1, 0)), ((1, 0, 0), (-1, 0, 1))]):
        verts = static_of(path, f"/world/colliders/plane_{k}", "Mesh3D:vertex_positions")
        assert len(verts) == 1 and verts[0].shape == (4, 3)
        n = np.array(n, dtype=float) / np.linalg.norm(n)
        np.testing.assert_allclose((verts[0] - np.array(p)) @ n, 0.0, atol=1e-5)
    floor = static_of(path, "/world/colliders/plane_0", "Mesh3D:vertex_positions")[0]
    x = system.positions()  # the floor's quad covers the particles seen from above
    assert (floor[:, 0].min() < x[:, 0].min() and floor[:, 0].max() > x[:, 0].max()
            and floor[:, 2].min() < x[:, 2].min() and floor[:, 2].max() > x[:, 2].max())


def test_instability_leaves_a_valid_recording(tmp_path):
    sc = get_scene("hanging-cloth")
    system = sc.builder(4, 0).build()
    system.check_stability = False  # past the limit on purpose: the watchdog stops it mid-recording
    path = tmp_path / "blowup.rrd"
    with pytest.raises(pd.InstabilityError):
        with Recorder(path, body="cloth") as rec:
            rec.open(system)
            simulate(system, pd.Euler(), 0.05, 500, every=1, recorder=rec)
    assert rec.closed and rec.frame_count >= 2
    verify(path)
    points, _ = frames_of(path, "/world/cloth/particles", "Points3D:positions")
    assert sorted(points) == list(range(rec.frame_count))
    assert all(np.isfinite(x).all() for x in points.values())
    store = RrdReader(str(path)).store()
    assert "/log" in store.schema().entity_paths()


def test_positions_are_fresh_copies():
    system = get_scene("rope").builder(4, 0).build()
    a, b = system.positions(), system.positions()
    assert not np.shares_memory(a, b) and not np.shares_memory(a, system.get_state().numpy())
    a[:] = 123.0
    assert not np.any(system.positions() == 123.0)


def test_vertex_normals_of_a_flat_grid():
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1)
    system = b.build()
    n = vertex_normals(system.positions(), system.triangles.astype(np.int64))
    # plane "xz" with triangles wound (0, 2, 1): the normals point along +y or -y, all the same way
    np.testing.assert_allclose(np.abs(n[:, 1]), 1.0, rtol=1e-6)
    assert len(np.unique(np.sign(n[:, 1]))) == 1


def test_recorder_needs_a_destination():
    with pytest.raises(ValueError):
        Recorder(None)
