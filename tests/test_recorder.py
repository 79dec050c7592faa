"""Rerun recordings: read back with rerun.chunk.RrdReader and compared with independent runs and
NumPy oracles (positions, strain, speed, normals, colours), plus the recorder's promises: frames
are snapshots taken at log(), the queue is bounded, close() drains it, write failures are raised
in the caller's thread naming the file and the cause, and nothing Rerun prints leaks."""

import os
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import particledyn as pd
from particledyn.loop import simulate
from particledyn.colliders import PlaneOutline
from particledyn.forces import Force
from particledyn.scenes import get_scene

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from particledyn.recorder import Recorder, RecordingError, drawn_segments, vertex_normals  # noqa: E402
from particledyn.recorder.drawing import (COLOR_FLOOR, _COOLWARM, _LIGHT, _NAILED_COLOR, _SURFACE_COLOR,  # noqa: E402
                                          _VIRIDIS, _colormap)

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
        for f, row in zip(rb.column("frame").to_pylist(), rb.column(component)):
            if not row.is_valid:
                continue  # a row of another archetype on the same entity, merged into this chunk
            value = np.array(row.as_py())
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


def rgb(packed):
    """Rerun colours (uint32 0xRRGGBBAA) as [count, 4] uint8."""
    c = np.asarray(packed, dtype=np.uint64)
    return np.stack([(c >> s) & 255 for s in (24, 16, 8, 0)], axis=1).astype(np.uint8)


def temporal_components(path, prefix="/world/"):
    """{entity: set of components logged per frame} under ``prefix``."""
    out = {}
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if chunk.is_static or not chunk.entity_path.startswith(prefix):
            continue
        names = {n for n in chunk.to_record_batch().schema.names if ":" in n}
        out.setdefault(chunk.entity_path, set()).update(names)
    return out


def verify(path):
    r = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                       text=True, env=ENV, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


# --- scenes and reference runs ----------------------------------------------------------------------


def _system(scene="hanging-cloth", size=4, precision="float32", device="cpu"):
    return get_scene(scene).builder(size, 0).build(device=device, precision=precision)


def _record(tmp_path, scene="hanging-cloth", size=4, solver="verlet", dt=1e-3, steps=10, every=3,
            precision="float32", device="cpu", **recorder_options):
    sc = get_scene(scene)
    system = _system(scene, size, precision, device)
    path = tmp_path / f"{scene}.rrd"  # one name per scene: a test that records twice replaces it
    with Recorder(path, body=sc.body, overwrite=True, **recorder_options) as rec:
        rec.open(system)
        simulate(system, pd.make_solver(solver), dt, steps, every=every, recorder=rec)
    return path, system, sc


def _reference_states(scene, size, solver, dt, steps, every, precision="float32", device="cpu"):
    """Positions, velocities and energies after 0, every, 2 every, ... and `steps` steps, from an
    independent run (solver.step one at a time)."""
    system = _system(scene, size, precision, device)
    s = pd.make_solver(solver)
    xs, vs = [system.positions()], [system.velocities()]
    energies = [(system.kinetic_energy(), system.potential_energy())]
    for k in range(1, steps + 1):
        s.step(system, dt)
        if k % every == 0 or k == steps:
            xs.append(system.positions())
            vs.append(system.velocities())
            energies.append((system.kinetic_energy(), system.potential_energy()))
    return system, xs, vs, energies


# --- the API ------------------------------------------------------------------------------------------


def test_import_particledyn_does_not_import_rerun():
    code = ("import sys, particledyn, particledyn.cli, particledyn.scenes, particledyn.scenefile, "
            "particledyn.recorder; assert 'rerun' not in sys.modules, 'rerun imported'; "
            "assert particledyn.Recorder is particledyn.recorder.Recorder; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_readme_example_works_as_written(tmp_path, monkeypatch):
    """The README's "Recording from Python" example, run verbatim."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Recording from Python", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    assert "pd.Recorder(" in code and "rec.log()" in code
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    system, rec = scope["system"], scope["rec"]
    path = tmp_path / "run.rrd"
    verify(path)
    points, _ = frames_of(path, "/world/body/particles", "Points3D:positions")
    assert sorted(points) == list(range(101))  # frame 0 (the initial state) and one per log()
    assert rec.closed and rec.frame_count == 101 and system.step_count == 1000
    np.testing.assert_array_equal(points[100], system.positions().astype(np.float32))


@pytest.mark.parametrize("how", ["record", "run"])
def test_record_and_run_log_every_k_steps(tmp_path, how):
    steps, every, dt = 10, 4, 1e-3
    system = _system("rope", 5)
    path = tmp_path / "rope.rrd"
    if how == "record":
        rec = pd.record(system, pd.Verlet(), dt, steps, path, every=every, body="rope")
    else:
        with pd.Recorder(path, system, body="rope") as rec:
            rec.run(pd.Verlet(), dt, steps, every=every)
    assert rec.closed and rec.frame_count == 4
    verify(path)
    _, ref, _, _ = _reference_states("rope", 5, "verlet", dt, steps, every)
    points, _ = frames_of(path, "/world/rope/particles", "Points3D:positions")
    assert sorted(points) == [0, 1, 2, 3]  # after 0, 4, 8 and the last (10) steps
    for k, x in enumerate(ref):
        np.testing.assert_array_equal(points[k], x.astype(np.float32), err_msg=f"frame {k}")


def test_bad_arguments():
    system = _system("rope", 4)
    with pytest.raises(ValueError, match="needs a path"):
        Recorder(None)
    with pytest.raises(ValueError, match="path is empty"):
        Recorder("")
    with pytest.raises(ValueError, match="color_by"):
        Recorder("x.rrd", color_by="temperature")
    with pytest.raises(ValueError, match="shading"):
        Recorder("x.rrd", shading="phong")
    with pytest.raises(ValueError, match="color_range"):
        Recorder("x.rrd", color_range=(1.0, 1.0))
    b = pd.Builder()
    b.add_particles(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="needs springs"):
        Recorder(os.devnull, b.build(), color_by="strain")
    with pd.Recorder(os.devnull, system) as rec:
        with pytest.raises(ValueError, match="every"):
            rec.run(pd.Verlet(), 1e-3, 3, every=0)


def test_missing_folder_is_a_recording_error_naming_the_file(tmp_path):
    path = tmp_path / "nope" / "run.rrd"
    with pytest.raises(RecordingError, match="No such file or directory") as e:
        Recorder(path, _system("rope", 4))
    assert str(path) in str(e.value) and e.value.path == str(path)
    assert isinstance(e.value, RuntimeError)


# --- frames: what is stored, and that it is the state at log() -------------------------------------------


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_frames_equal_states_of_an_independent_run(tmp_path, precision, device):
    steps, every = 10, 3
    path, system, sc = _record(tmp_path, steps=steps, every=every, precision=precision, device=device)
    verify(path)
    _, ref, _, _ = _reference_states("hanging-cloth", 4, "verlet", 1e-3, steps, every, precision, device)
    assert len(ref) == 5  # frames 0 (initial), after 3, 6, 9 steps, and the last after 10

    points, _ = frames_of(path, "/world/cloth/particles", "Points3D:positions")
    assert sorted(points) == list(range(len(ref)))
    for k, x in enumerate(ref):
        np.testing.assert_array_equal(points[k], x.astype(np.float32), err_msg=f"frame {k}")
    # the frames really differ: no frame aliases a live buffer that kept changing
    assert not np.array_equal(points[1], points[4])


def test_positions_are_stored_once_per_frame(tmp_path):
    path, system, _ = _record(tmp_path)
    per_frame = temporal_components(path)
    # the cloth's frames hold its positions once (the mesh draws from them) and 4-byte vertex colours
    assert per_frame == {"/world/cloth/particles": {"Points3D:positions", "Mesh3D:vertex_colors"}}
    path2, _, _ = _record(tmp_path, scene="rope", size=5, shading="normals")
    assert temporal_components(path2) == {"/world/rope/particles": {"Points3D:positions"},
                                          "/world/rope/springs": {"LineStrips3D:strips"}}


def test_surface_mesh_takes_its_vertices_from_the_points(tmp_path):
    """The blueprint maps the mesh's vertex positions onto the points' positions (one copy)."""
    path, _, _ = _record(tmp_path)
    reader = RrdReader(str(path))
    store = reader.store(store=reader.blueprints()[0])
    mappings = []
    for chunk in store.stream().to_chunks():
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name.endswith("component_map") or "VisualizerComponentMapping" in name or "mapping" in name.lower():
                mappings += [m for row in rb.column(name).to_pylist() if row for m in row]
    targets = {(m["target"], m["source_component"]) for m in mappings if isinstance(m, dict)}
    assert ("Mesh3D:vertex_positions", "Points3D:positions") in targets, mappings


def test_static_topology_logged_once(tmp_path):
    path, system, _ = _record(tmp_path)
    tris = static_of(path, "/world/cloth/particles", "Mesh3D:triangle_indices")
    assert len(tris) == 1
    np.testing.assert_array_equal(tris[0], system.triangles)
    _, temporal_tris = frames_of(path, "/world/cloth/particles", "Mesh3D:triangle_indices")
    assert temporal_tris == 1  # only the static row; none per frame
    colors = static_of(path, "/world/cloth/particles", "Points3D:colors")
    assert len(colors) == 1 and len(colors[0]) == system.particle_count
    np.testing.assert_array_equal(rgb(colors[0])[system.nailed][:, :3], np.tile(_NAILED_COLOR[:3], (2, 1)))
    # a cloth is drawn as its surface: no per-spring segments by default
    assert "/world/cloth/springs" not in RrdReader(str(path)).store().schema().entity_paths()


def test_springs_as_segments(tmp_path):
    steps, every = 8, 4
    path, system, _ = _record(tmp_path, scene="rope", size=6, steps=steps, every=every)
    _, ref, _, _ = _reference_states("rope", 6, "verlet", 1e-3, steps, every)
    ends = system.forces[0].ends  # the rope's springs; its angle springs' arms are the same pairs
    strips, _ = frames_of(path, "/world/rope/springs", "LineStrips3D:strips")
    assert sorted(strips) == [0, 1, 2]
    for k, x in enumerate(ref):
        seg = strips[k].reshape(len(ends), 2, 3)
        np.testing.assert_array_equal(seg[:, 0], x[ends[:, 0]].astype(np.float32))
        np.testing.assert_array_equal(seg[:, 1], x[ends[:, 1]].astype(np.float32))


def test_frames_are_snapshots_taken_at_log_and_the_queue_is_bounded(tmp_path, device):
    """With the logging thread held up, log() returns at once up to queue_size waiting frames and
    then waits; frames written late still hold the state at their log() (not a later one)."""
    system = _system("rope", 5, device=device)
    solver, dt = pd.Verlet(), 1e-3
    path = tmp_path / "held.rrd"
    rec = Recorder(path, body="rope", queue_size=2)
    gate = threading.Event()
    write = rec._write_frame
    rec._write_frame = lambda frame: (gate.wait(30), write(frame))
    rec.open(system)  # frame 0: taken by the logging thread, which now waits at the gate
    states = [system.positions()]

    def log_in_thread():
        t = threading.Thread(target=rec.log, daemon=True)
        t.start()
        return t

    for _ in range(2):  # two frames fit the queue: log() returns although nothing is written
        system.run(solver, dt, 3)
        t = log_in_thread()
        t.join(10)
        assert not t.is_alive(), "log() waited with room in the queue"
        states.append(system.positions())
    system.run(solver, dt, 3)
    blocked = log_in_thread()
    blocked.join(0.5)
    assert blocked.is_alive(), "log() did not wait for a full queue"
    states.append(system.positions())
    gate.set()
    blocked.join(30)
    assert not blocked.is_alive()
    system.run(solver, dt, 3)  # steps after the last log() must not reach its frame
    rec.close()
    verify(path)
    points, _ = frames_of(path, "/world/rope/particles", "Points3D:positions")
    assert sorted(points) == [0, 1, 2, 3]
    for k, x in enumerate(states):
        np.testing.assert_array_equal(points[k], x.astype(np.float32), err_msg=f"frame {k}")


def test_close_drains_the_queue(tmp_path):
    system = _system("rope", 5)
    path = tmp_path / "drain.rrd"
    rec = Recorder(path, system, body="rope", queue_size=64)
    for _ in range(40):
        system.run(pd.Verlet(), 1e-3, 1)
        rec.log()
    rec.close()
    verify(path)
    points, _ = frames_of(path, "/world/rope/particles", "Points3D:positions")
    assert sorted(points) == list(range(41))
    np.testing.assert_array_equal(points[40], system.positions().astype(np.float32))
    assert list(scalars_of(path, "/metrics/energy/total")) == list(range(41))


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


def test_blueprint_present(tmp_path):
    path, _, _ = _record(tmp_path, color_by="strain")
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
    assert views == {"/world": "3D", "/metrics": "TimeSeries", "/timing": "TimeSeries", "/coloring": "TimeSeries"}


def test_energy_and_timing_series(tmp_path):
    steps, every = 12, 4
    path, _, _ = _record(tmp_path, steps=steps, every=every)
    _, _, _, energies = _reference_states("hanging-cloth", 4, "verlet", 1e-3, steps, every)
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


def test_instability_leaves_a_valid_recording(tmp_path):
    system = _system("hanging-cloth", 4)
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
    assert "/log" in RrdReader(str(path)).store().schema().entity_paths()


def test_positions_are_fresh_copies():
    system = _system("rope", 4)
    a, b = system.positions(), system.positions()
    assert not np.shares_memory(a, b) and not np.shares_memory(a, system.get_state().numpy())
    a[:] = 123.0
    assert not np.any(system.positions() == 123.0)


# --- drawing: shading, strain and speed against NumPy oracles ---------------------------------------------


def _lut_colors(values, lo, hi, lut):
    k = np.clip((np.asarray(values, dtype=np.float64) - lo) * (255.0 / (hi - lo)), 0, 255).astype(int)
    return lut[k].astype(np.float64)


def _assert_colors_close(got, want, what, tol=4):
    """Colours agree within ``tol`` per channel (float32 kernels vs float64 NumPy may fall into
    neighbouring colour-map bins), and all but one in ten (at least one allowed) agree exactly."""
    got, want = np.asarray(got, dtype=np.int64), np.asarray(want, dtype=np.int64)
    assert got.shape == want.shape, what
    assert np.abs(got - want).max() <= tol, f"{what}: max difference {np.abs(got - want).max()}"
    differ = np.count_nonzero(~np.all(got == want, axis=1))
    assert differ <= max(1, len(got) // 10), f"{what}: {differ} of {len(got)} colours differ"


def test_vertex_normals_of_a_flat_grid():
    b = pd.Builder()
    b.add_cloth_grid(3, 3, 0.1)
    system = b.build()
    n = vertex_normals(system.positions(), system.triangles.astype(np.int64))
    # plane "xz" with triangles wound (0, 2, 1): the normals point along +y or -y, all the same way
    np.testing.assert_allclose(np.abs(n[:, 1]), 1.0, rtol=1e-6)
    assert len(np.unique(np.sign(n[:, 1]))) == 1


def test_normals_and_baked_shading_match_numpy(tmp_path, device):
    steps, every = 30, 15
    path, system, _ = _record(tmp_path, size=6, steps=steps, every=every, shading="normals", device=device)
    _, ref, _, _ = _reference_states("hanging-cloth", 6, "verlet", 1e-3, steps, every, device=device)
    tris = system.triangles.astype(np.int64)
    normals, _ = frames_of(path, "/world/cloth/particles", "Mesh3D:vertex_normals")
    assert sorted(normals) == [0, 1, 2]
    for k, x in enumerate(ref):
        np.testing.assert_allclose(normals[k], vertex_normals(x, tris), atol=2e-5, err_msg=f"frame {k}")

    path, _, _ = _record(tmp_path, size=6, steps=steps, every=every, device=device)  # shading="baked"
    colors, _ = frames_of(path, "/world/cloth/particles", "Mesh3D:vertex_colors")
    for k, x in enumerate(ref):
        shade = 0.35 + 0.65 * np.abs(vertex_normals(x, tris) @ _LIGHT)
        want = np.clip(np.array(_SURFACE_COLOR[:3])[None, :] * shade[:, None], 0, 255).astype(np.uint8)
        _assert_colors_close(rgb(colors[k])[:, :3], want, f"frame {k}", tol=1)
        assert np.all(rgb(colors[k])[:, 3] == 255)
    assert not np.array_equal(colors[0], colors[2])  # the cloth bent: its shading changed


def test_strain_colours_of_a_cloth_match_numpy(tmp_path, device):
    steps, every = 40, 10
    path, system, _ = _record(tmp_path, size=6, steps=steps, every=every, color_by="strain", shading=None,
                              device=device)
    _, ref, _, _ = _reference_states("hanging-cloth", 6, "verlet", 1e-3, steps, every, device=device)
    springs = system.forces[0]
    assert isinstance(springs, pd.Springs)
    ends, rest, n = springs.ends, springs.rest_length, system.particle_count
    lut = _colormap(_COOLWARM)
    colors, _ = frames_of(path, "/world/cloth/particles", "Mesh3D:vertex_colors")
    largest = scalars_of(path, "/coloring/max_strain")
    assert sorted(colors) == list(largest) == list(range(len(ref)))
    scale = 0.0
    for k, x in enumerate(ref):
        strain = (np.linalg.norm(x[ends[:, 0]] - x[ends[:, 1]], axis=1) - rest) / rest  # the oracle
        np.testing.assert_allclose(springs.strain(x), strain, rtol=1e-12)
        assert largest[k] == pytest.approx(np.abs(strain).max(), rel=1e-4, abs=1e-7)
        mean = (np.bincount(ends[:, 0], strain, n) + np.bincount(ends[:, 1], strain, n)) / np.bincount(
            ends.reshape(-1), minlength=n)
        scale = max(scale, np.abs(mean).max(), COLOR_FLOOR["strain"])  # the colour scale only grows
        want = _lut_colors(mean, -scale, scale, lut)
        _assert_colors_close(rgb(colors[k])[:, :3], want, f"frame {k}")
    # the most stretched vertex (at a nail) is the reddest
    last = rgb(colors[len(ref) - 1])[:, :3].astype(int)
    redness = last[:, 0] - last[:, 2]
    assert redness[np.argmax(mean)] == redness.max() > 0


def test_speed_colours_of_a_rope_match_numpy(tmp_path):
    steps, every = 30, 10
    path, system, _ = _record(tmp_path, scene="rope", size=6, steps=steps, every=every, color_by="speed")
    _, _, vs, _ = _reference_states("rope", 6, "verlet", 1e-3, steps, every)
    lut = _colormap(_VIRIDIS)
    points, _ = frames_of(path, "/world/rope/particles", "Points3D:colors")
    lines, _ = frames_of(path, "/world/rope/springs", "LineStrips3D:colors")
    largest = scalars_of(path, "/coloring/max_speed")
    pairs = drawn_segments(system)
    nailed = system.nailed
    scale = 0.0
    for k, v in enumerate(vs):
        speed = np.linalg.norm(v, axis=1)
        assert largest[k] == pytest.approx(speed.max(), rel=1e-5, abs=1e-9)
        scale = max(scale, speed.max(), COLOR_FLOOR["speed"])
        want = _lut_colors(speed, 0.0, scale, lut)
        want[nailed] = _NAILED_COLOR[:3]
        _assert_colors_close(rgb(points[k])[:, :3], want, f"points, frame {k}")
        want = _lut_colors(0.5 * (speed[pairs[:, 0]] + speed[pairs[:, 1]]), 0.0, scale, lut)
        _assert_colors_close(rgb(lines[k])[:, :3], want, f"lines, frame {k}")


def test_fixed_color_range(tmp_path):
    path, system, _ = _record(tmp_path, scene="rope", size=6, steps=20, every=10, color_by="speed",
                              color_range=(0.0, 1e-6))
    points, _ = frames_of(path, "/world/rope/particles", "Points3D:colors")
    lut = _colormap(_VIRIDIS)
    moving = ~system.nailed
    assert np.all(rgb(points[2])[moving, :3] == lut[255])  # every moving particle beyond 1 um/s: the top colour
    assert np.all(rgb(points[0])[moving, :3] == lut[0])  # at rest


# --- the drawing protocol -------------------------------------------------------------------------------


def test_drawing_protocol_of_the_built_in_forces_and_colliders():
    assert pd.Collider().outline() == []  # a collider draws nothing unless it says what
    b = pd.Builder()
    idx = b.add_particles(np.array([[0.0, 1, 0], [1, 1, 0], [2, 1, 0]]))
    b.add_springs(idx[:-1], idx[1:], 10.0)
    b.add_angle_springs(idx[:1], idx[1:2], idx[2:], 1.0, rest_angle=np.pi)
    b.add_plane((0, 0, 0), (0, 2, 0))
    system = b.build()
    springs, angles = (f for f in system.forces if isinstance(f, (pd.Springs, pd.AngleSprings)))
    np.testing.assert_array_equal(springs.segments(), [[0, 1], [1, 2]])
    np.testing.assert_array_equal(angles.segments(), [[0, 1], [1, 2]])
    np.testing.assert_array_equal(drawn_segments(system), [[0, 1], [1, 2]])  # each line once
    (outline,) = system.colliders[0].outline()
    assert isinstance(outline, PlaneOutline)
    np.testing.assert_array_equal(outline.points, [[0, 0, 0]])
    np.testing.assert_array_equal(outline.normals, [[0, 1, 0]])


class _Tether(Force):
    """A force of this test's own: no spring, but it asks to be drawn (the protocol, not a name)."""

    name = "springs"  # a misleading name must not matter

    def apply(self, system, x, v, t, f_out):
        pass

    def segments(self):
        return np.array([[0, 2]])


class _Wall(pd.Collider):
    """A collider of this test's own that only draws (no physics)."""

    def respond(self, system, x0, v0, a0, dt):
        pass

    def outline(self):
        return [PlaneOutline(np.array([[2.0, 0.0, 0.0]]), np.array([[-1.0, 0.0, 0.0]]))]


def test_a_new_force_and_collider_are_drawn_through_the_protocol(tmp_path):
    b = pd.Builder()
    b.add_particles(np.array([[0.0, 1, 0], [1, 1, 0], [0, 1, 1]]))
    b.add_force(_Tether())
    b.add_collider(_Wall())
    system = b.build()
    path = tmp_path / "custom.rrd"
    with Recorder(path, system, body="thing"):
        pass
    verify(path)
    strips, _ = frames_of(path, "/world/thing/springs", "LineStrips3D:strips")
    np.testing.assert_array_equal(strips[0].reshape(1, 2, 3), [[[0, 1, 0], [0, 1, 1]]])
    verts = static_of(path, "/world/colliders/plane_0", "Mesh3D:vertex_positions")
    assert len(verts) == 1
    np.testing.assert_allclose(verts[0][:, 0], 2.0, atol=1e-6)  # the quad lies in the plane x = 2


def test_planes_drawn_on_their_planes(tmp_path):
    b = pd.Builder()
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


# --- failures: raised in the caller's thread, naming the file and the cause; nothing leaks -----------------


def test_full_disk_is_raised_promptly_naming_the_file_and_the_cause():
    system = _system("rope", 5)
    made = []
    deadline = time.monotonic() + 20
    with pytest.raises(RecordingError) as e:  # the first write fails: the start or a log() raises, not close()
        made.append(Recorder("/dev/full", system, body="rope"))
        while time.monotonic() < deadline:
            system.run(pd.Verlet(), 1e-3, 1)
            made[0].log()
            time.sleep(0.02)
    assert "/dev/full" in str(e.value) and "No space left on device" in str(e.value)
    assert e.value.path == "/dev/full" and e.value.cause.errno == 28
    for rec in made:
        rec.close()  # closes, and does not raise the same failure twice
        assert rec.closed
        rec.check()


_SCRIPT = """
import resource, signal, sys
import numpy as np
import particledyn as pd
from particledyn.scenes import get_scene
{setup}
system = get_scene("hanging-cloth").builder(12, 0).build()
rec = pd.Recorder(sys.argv[1], system, body="cloth")
try:
    for _ in range(400):
        system.run(pd.Verlet(), 1e-4, 1)
        rec.log()
    {finish}
except pd.RecordingError as e:
    print("RecordingError:", e)
    print("frames", rec.frame_count)
    sys.exit(3)
"""


def _run_script(tmp_path, setup="", finish="rec.close()"):
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(_SCRIPT).format(setup=setup, finish=finish))
    out = tmp_path / "out.rrd"
    env = dict(ENV, PYTHONWARNINGS="ignore")
    env.pop("RUST_LOG", None)
    return subprocess.run([sys.executable, str(script), str(out)], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path), out


# A file that cannot grow (RLIMIT_FSIZE) in mid-run: tests/test_hostile_round4_recorder_growth.py (logged until
# the failure comes: a fixed 400 frames raced Rerun's writer threads under CPU load).


def test_an_unclosed_recording_is_complete_at_exit_and_rerun_stays_quiet(tmp_path):
    r, out = _run_script(tmp_path, finish="pass  # no close(): the recorder closes at exit")
    assert r.returncode == 0, r.stdout + r.stderr
    verify(out)
    points, _ = frames_of(out, "/world/cloth/particles", "Points3D:positions")
    assert sorted(points) == list(range(401))
    assert "WARN" not in r.stderr and "ERROR" not in r.stderr, r.stderr


def test_unreachable_viewer_is_a_recording_error():
    with pytest.raises(RecordingError, match="no Rerun viewer or server listens"):
        Recorder(None, connect="rerun+http://127.0.0.1:9/proxy")


def test_spawn_without_a_display_fails_at_once(monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.monotonic()
    with pytest.raises(RecordingError, match="no display"):
        Recorder(None, spawn=True)
    assert time.monotonic() - t0 < 5  # fails before starting a viewer that could not show a window


def test_a_recording_that_cannot_start_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    path = tmp_path / "never.rrd"
    with pytest.raises(RecordingError, match="no display"):
        Recorder(path, spawn=True)
    assert not path.exists()
