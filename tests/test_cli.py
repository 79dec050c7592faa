"""The command line, the scene registry and scene files."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import particledyn as pd
import particledyn.cli
from particledyn.cli import main
from particledyn.scenefile import load_scene
from particledyn.scenes import SCENES, available_scenes, default_dt, default_every, get_scene
from particledyn.scenes.network import knn_pairs

ROOT = Path(__file__).resolve().parents[1]
TOML_EXAMPLES = sorted((ROOT / "examples").rglob("*.toml"))
REQUIRED_SCENES = ["hanging-cloth", "cloth-drop", "rope", "bouncing-balls", "stiff-cloth", "spring-network"]
TINY = {"hanging-cloth": 3, "cloth-drop": 3, "rope": 4, "bouncing-balls": 2, "stiff-cloth": 3, "spring-network": 12}
ENV = dict(os.environ, RERUN_ANALYTICS="0")


def cli(*args, timeout=300):
    """Runs ``python -m particledyn ARGS`` in a subprocess (same Warp kernel cache)."""
    return subprocess.run([sys.executable, "-m", "particledyn", *map(str, args)], capture_output=True, text=True,
                          env=ENV, timeout=timeout, cwd=ROOT)



# --- scenes ---------------------------------------------------------------------------------------


def test_scenes_lists_every_builtin_scene(capsys):
    assert main(["scenes"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert set(REQUIRED_SCENES) <= set(names)
    assert names == list(available_scenes())
    for line, name in zip(lines, names):
        assert len(line) > len(name) + 10 and SCENES[name].description in line


@pytest.mark.parametrize("name", REQUIRED_SCENES)
def test_each_builtin_scene_runs_tiny(name, tmp_path, capsys):
    out = tmp_path / "run.rrd"
    assert main(["run", name, "--size", str(TINY[name]), "--steps", "3", "--every", "2", "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "steps            3" in summary and "state            finite" in summary
    assert "frames" in summary and out.stat().st_size > 0


@pytest.mark.parametrize("name", REQUIRED_SCENES)
def test_scene_size_option_scales_the_scene(name):
    sc = get_scene(name)
    small = sc.builder(TINY[name], 0).particle_count
    big = sc.builder(2 * TINY[name], 0).particle_count
    assert big > small


def test_default_dt_follows_the_stability_estimate():
    sc = get_scene("hanging-cloth")
    solver = pd.make_solver(sc.solver)
    dts = []
    for size in (8, 32):
        system = sc.builder(size, 0).build()
        dt = default_dt(sc, system, solver)
        assert dt <= 0.8 * system.max_stable_dt(solver) * (1 + 1e-12) and dt <= sc.dt
        dts.append(dt)
    assert dts[1] < dts[0]  # a finer cloth has higher frequencies
    assert default_every(sc, 1e-3) == 17  # about 60 frames per simulated second


def test_default_hanging_cloth_is_stable_for_its_duration():
    sc = get_scene("hanging-cloth")
    system = sc.builder(None, 0).build()
    solver = pd.make_solver(sc.solver)
    dt = default_dt(sc, system, solver)
    for _ in range(round(0.5 / dt)):
        solver.step(system, dt)
    x = system.positions()
    assert np.isfinite(x).all() and x[:, 1].min() > 0.0  # hangs, has not blown up
    assert system.nailed.sum() == 2 and np.allclose(x[system.nailed, 1], 1.5)


def test_rope_is_nailed_at_one_end_with_angle_springs():
    b = get_scene("rope").builder(10, 0)
    system = b.build()
    assert system.particle_count == 10 and np.flatnonzero(system.nailed).tolist() == [0]
    names = [f.name for f in system.forces]
    springs = system.forces[names.index("springs")]
    angles = system.forces[names.index("angle_springs")]
    assert springs.spring_count == 9 and angles.count == 8
    np.testing.assert_array_equal(angles.elems, np.stack([np.arange(8), np.arange(1, 9), np.arange(2, 10)], 1))
    np.testing.assert_allclose(angles.rest_angle, np.pi)


def test_spring_network_is_seeded_and_nailed():
    sc = get_scene("spring-network")
    a, b, c = (sc.builder(300, s).build() for s in (1, 1, 2))
    np.testing.assert_array_equal(a.positions(), b.positions())
    assert not np.array_equal(a.positions(), c.positions())
    assert 0 < a.nailed.sum() < 0.1 * a.particle_count
    top = a.positions()[a.nailed, 1].min()
    assert top >= np.quantile(a.positions()[:, 1], 0.9)  # the nailed ones are the highest


def test_knn_pairs_against_brute_force():
    x = np.random.default_rng(3).random((400, 3))
    i, j = knn_pairs(x, 6)
    assert (i < j).all() and len(np.unique(i * 400 + j)) == len(i)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.fill_diagonal(d, np.inf)
    exact = np.argsort(d, axis=1)[:, :6]
    found = set(zip(i.tolist(), j.tolist()))
    recall = np.mean([(min(a, b), max(a, b)) in found for a in range(400) for b in exact[a]])
    assert recall > 0.8
    # each point's springs join it to points close by (within the 30 nearest)
    rank = np.argsort(np.argsort(d, axis=1), axis=1)
    assert rank[i, j].max() < 30


# --- scene files ------------------------------------------------------------------------------------


def write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GRID = """
[scene]
solver = "rk4"
dt = 2e-4
steps = 7
body = "cloth"

[[grids]]
name = "cloth"
nx = 4
ny = 3
spacing = 0.1
origin = [0.0, 1.0, 0.0]
mass = 0.02
stiffness = 300.0
damping = 0.5
nail = "first-row"

[[forces]]
type = "gravity"
"""


def test_toml_grid_matches_the_builder(tmp_path):
    sc = load_scene(write(tmp_path, GRID))
    assert (sc.solver, sc.dt, sc.steps, sc.body, sc.sized) == ("rk4", 2e-4, 7, "cloth", False)
    system = sc.builder().build()
    b = pd.Builder()
    grid = b.add_cloth_grid(4, 3, 0.1, origin=(0.0, 1.0, 0.0), mass=0.02, stiffness=300.0, damping=0.5)
    b.nail(grid[0])
    b.add_force(pd.Gravity())
    ref = b.build()
    np.testing.assert_array_equal(system.positions(), ref.positions())
    np.testing.assert_array_equal(system.nailed, ref.nailed)
    np.testing.assert_array_equal(system.forces[0].ends, ref.forces[0].ends)
    np.testing.assert_array_equal(system.forces[0].stiffness, ref.forces[0].stiffness)
    np.testing.assert_array_equal(system.triangles, ref.triangles)
    np.testing.assert_array_equal(system.deriv_eval().numpy(), ref.deriv_eval().numpy())


def test_toml_particles_springs_nails_and_blocks(tmp_path):
    text = """
[[particles]]
name = "a"
line = { start = [0, 1, 0], end = [1, 1, 0], count = 5 }
mass = 0.5
nail = [0]
chain = { stiffness = 10.0, damping = 0.1, bend_stiffness = 0.01 }

[[particles]]
name = "b"
positions = [[0, 0, 0], [0, 0, 1]]
velocities = [[1, 0, 0], [0, 0, 0]]
masses = [1.0, 2.0]

[[springs]]
of = "b"
i = 0
j = 1
stiffness = 7.0
rest_length = 0.5

[[springs]]
i = [4]
j = [5]
stiffness = [3.0]

[[nails]]
of = "b"
i = 1
"""
    system = load_scene(write(tmp_path, text)).builder().build()
    x = system.positions()
    np.testing.assert_allclose(x[:5, 0], np.linspace(0, 1, 5))
    np.testing.assert_array_equal(x[5:], [[0, 0, 0], [0, 0, 1]])
    np.testing.assert_array_equal(system.velocities()[5], [1, 0, 0])
    np.testing.assert_array_equal(system.masses, [0.5] * 5 + [1.0, 2.0])
    assert np.flatnonzero(system.nailed).tolist() == [0, 6]
    springs = system.forces[0]
    np.testing.assert_array_equal(springs.ends, [[0, 1], [1, 2], [2, 3], [3, 4], [5, 6], [4, 5]])
    np.testing.assert_allclose(springs.stiffness, [10, 10, 10, 10, 7, 3])
    assert springs.rest_length[4] == 0.5
    assert system.forces[1].name == "angle_springs" and system.forces[1].count == 3


def test_toml_random_particles_follow_the_seed(tmp_path):
    text = "[scene]\nseed = 4\n[[particles]]\nrandom = { count = 20, low = [0, 0, 0], high = [1, 2, 3] }\n"
    sc = load_scene(write(tmp_path, text))
    a, b, c = sc.builder(seed=4).build(), sc.builder(seed=4).build(), sc.builder(seed=5).build()
    np.testing.assert_array_equal(a.positions(), b.positions())
    assert not np.array_equal(a.positions(), c.positions())
    x = a.positions()
    assert (x >= 0).all() and (x <= [1, 2, 3]).all()


def test_toml_forces_and_planes(tmp_path):
    text = """
[[particles]]
position = [0, 1, 0]
velocity = [0, 0, 0.5]
[[forces]]
type = "gravity"
g = [0, -2, 0]
[[forces]]
type = "drag"
k = 0.1
[[forces]]
type = "wind"
velocity = [1, 0, 0]
coefficient = 0.3
[[forces]]
type = "attractor"
center = [0, 0, 0]
strength = 0.0
[[forces]]
type = "vortex"
center = [0, 0, 0]
strength = 0.0
[[planes]]
normal = [0, 1, 0]
restitution = 0.3
"""
    system = load_scene(write(tmp_path, text)).builder().build()
    assert [f.name for f in system.forces] == ["gravity", "drag", "wind", "attractor", "vortex"]
    acc = system.deriv_eval().numpy()[3:]
    # a = g - k v / m + c (w - v) / m with m = 1
    np.testing.assert_allclose(acc, [0.3, -2.0, -0.05 - 0.15], rtol=1e-6)
    assert len(system.colliders) == 1


@pytest.mark.parametrize("text, message", [
    ("[[particles]]\nposition = [0, 0, 0]\n[[particles]]\nposition = [1, 0, 0]\n"
     "[[springs]]\ni = 0\nj = 1\nstiffness = 1\n[[springs]]\ni = 0\nj = 1\nstiffness = 1\n"
     "[[springs]]\ni = 0\nj = 1\nstiffness = -5\n", "cloth.toml: [[springs]][2].stiffness must be >= 0"),
    ("[[particles]]\nposition = [0, 0, 0]\nmass = -1\n", "cloth.toml: [[particles]][0].mass must be > 0"),
    ("[[grids]]\nnx = 2.5\nny = 3\nspacing = 0.1\n", "cloth.toml: [[grids]][0].nx must be an integer"),
    ("[[grids]]\nnx = 3\nny = 3\n", "cloth.toml: [[grids]][0].spacing is required"),
    ("[[particles]]\nposition = [0, 0]\n", "cloth.toml: [[particles]][0].position must be a 3-vector"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[forces]]\ntype = \"wind\"\nvelocty = [1, 0, 0]\n",
     "cloth.toml: [[forces]][0].velocty is not a known key (did you mean 'velocity'?)"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[forces]]\ntype = \"magnet\"\n", "cloth.toml: [[forces]][0].type must be one of"),
    ("[[particles]]\nposition = [0, 0, 0]\n[[springs]]\ni = 0\nj = 3\nstiffness = 1\n",
     "cloth.toml: [[springs]][0].j particle 3 does not exist (the scene has 1 particles)"),
    ("[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n[[springs]]\nof = \"x\"\ni = 0\nj = 1\nstiffness = 1\n",
     "cloth.toml: [[springs]][0].of names no particle block"),
    ("[scene]\nsolver = \"leapfrog\"\n[[particles]]\nposition = [0, 0, 0]\n", "cloth.toml: [scene].solver names no solver"),
    ("[scene]\ndt = 0\n[[particles]]\nposition = [0, 0, 0]\n", "cloth.toml: [scene].dt must be > 0"),
    ("[[planes]]\nnormal = [0, 0, 0]\n[[particles]]\nposition = [0, 0, 0]\n", "cloth.toml: [[planes]][0].normal must be non-zero"),
    ("[scene]\nsolver = 3\n", "cloth.toml: [scene].solver must be a string"),
    ("[scene]\n", "cloth.toml: the scene has no particles"),
    ("springs = 3\n[[particles]]\nposition = [0, 0, 0]\n", "cloth.toml: springs must be an array of tables"),
    ("[scene\nname = 1\n", "cloth.toml: invalid TOML"),
    ("[[grids]]\nnx = 3\nny = 3\nspacing = 0.1\nnail = [[5, 0]]\n", "cloth.toml: [[grids]][0].nail [row, column] [5, 0] is outside"),
])
def test_toml_errors_name_the_file_and_the_key(tmp_path, text, message):
    with pytest.raises(pd.SceneError) as e:
        load_scene(write(tmp_path, text, "cloth.toml"))
    assert str(e.value).startswith(message), str(e.value)


def test_missing_scene_file(tmp_path):
    with pytest.raises(pd.SceneError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")


@pytest.mark.parametrize("path", TOML_EXAMPLES, ids=lambda p: p.name)
def test_every_example_toml_runs(path, tmp_path, capsys):
    out = tmp_path / "ex.rrd"
    assert main(["run", str(path), "--steps", "5", "--every", "2", "--out", str(out)]) == 0
    assert "steps            5" in capsys.readouterr().out
    from rerun.chunk import RrdReader

    store = RrdReader(str(out)).store()
    body = load_scene(path).body
    frames = set()
    for chunk in store.stream().filter(content=f"/world/{body}/particles", components="Points3D:positions").to_chunks():
        if not chunk.is_static:
            frames.update(chunk.to_record_batch().column("frame").to_pylist())
    assert frames == {0, 1, 2, 3}  # initial, after 2, 4 and the last (5) steps


def test_example_tomls_exist():
    assert len(TOML_EXAMPLES) >= 3


# --- the command line -------------------------------------------------------------------------------


def test_run_summary_and_recording(tmp_path):
    out = tmp_path / "cloth.rrd"
    r = cli("run", "hanging-cloth", "--size", "4", "--steps", "20", "--every", "5", "--out", out)
    assert r.returncode == 0, r.stderr
    # no progress bar when stderr is not a terminal, no Warp chatter: only the scene and its choice
    assert [line.split(":")[0] for line in r.stderr.splitlines()] == ["particledyn run"] * 2, r.stderr
    text = r.stdout
    for key in ("steps            20", "simulated time", "wall time", "steps/s", "particle-steps/s", "energy",
                "build            ", "state            finite", "logging", "5 frames"):
        assert key in text, text
    v = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(out)], capture_output=True, env=ENV)
    assert v.returncode == 0


def test_run_options_reach_the_simulation(capsys):
    assert main(["run", "rope", "--size", "5", "--solver", "rk4", "--dt", "2e-4", "--duration", "0.002",
                 "--precision", "float64", "--device", "cpu"]) == 0  # (--seed: rope has no randomness, refused)
    out = capsys.readouterr().out
    assert "rk4, dt = 0.0002 s, cpu, float64" in out and "steps            10" in out


def test_quiet_prints_nothing(capsys):
    assert main(["run", "rope", "--size", "4", "--steps", "2", "--quiet"]) == 0
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("args, message", [
    (["run", "no-such-scene"], "unknown scene 'no-such-scene'"),
    (["run", "{bad}"], "invalid TOML"),
    (["run", "{neg}"], "[[particles]][0].mass must be > 0"),
    (["run", "hanging-cloth", "--size", "3", "--solver", "leapfrog"], "unknown solver 'leapfrog'"),
    (["run", "hanging-cloth", "--size", "4", "--solver", "euler", "--dt", "0.05", "--steps", "400"],
     "refused before the first step"),
    (["run", "hanging-cloth", "--dt", "-1"], "argument --dt"),
    (["run", "hanging-cloth", "--steps", "3", "--duration", "1"], "not allowed with argument"),
    (["run", "hanging-cloth", "--precision", "float16"], "unknown precision"),
    (["run", "{good}", "--size", "3"], "--size applies to built-in scenes"),
    (["bench", "speed"], "invalid choice"),
    (["bench"], "arguments are required: kind"),
])
def test_errors_are_one_line_and_exit_2(tmp_path, cli_here, args, message):
    (tmp_path / "bad.toml").write_text("[[particles]\nposition = [0, 0, 0]\n")
    (tmp_path / "neg.toml").write_text("[[particles]]\nposition = [0, 0, 0]\nmass = -1.0\n")
    (tmp_path / "good.toml").write_text("[[particles]]\nposition = [0, 0, 0]\n")
    args = [a.format(bad=tmp_path / "bad.toml", neg=tmp_path / "neg.toml", good=tmp_path / "good.toml") for a in args]
    r = cli_here(*args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("particledyn: error: ") and message in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr


def test_a_run_refused_before_the_first_step_writes_no_file(tmp_path):
    out = tmp_path / "refused.rrd"
    r = cli("run", "hanging-cloth", "--size", "4", "--solver", "euler", "--dt", "0.05", "--steps", "400", "--out", out)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "refused before the first step" in r.stderr and "(or --no-stability-check to run anyway)" in r.stderr
    assert "system.check_stability" not in r.stderr and not out.exists()


def test_blow_up_with_recording_keeps_a_valid_file(tmp_path):
    out = tmp_path / "blow.rrd"
    # the scene's own solver (Verlet), whose kernels the other runs of the hanging cloth compile too
    r = cli("run", "hanging-cloth", "--size", "4", "--dt", "0.05", "--steps", "400",
            "--every", "1", "--out", out, "--no-stability-check")
    errors = [line for line in r.stderr.splitlines() if not line.startswith("particledyn run: ")]  # the choice
    assert r.returncode == 2 and len(errors) == 1, r.stderr
    assert "simulation blew up at step" in r.stderr
    assert str(out) in r.stderr and "frames before it" in r.stderr
    v = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(out)], capture_output=True, env=ENV)
    assert v.returncode == 0


def test_console_script():
    exe = shutil.which("particledyn")
    if exe is None:
        pytest.skip("the particledyn console script is not installed")
    r = subprocess.run([exe, "scenes"], capture_output=True, text=True, env=ENV, timeout=120)
    assert r.returncode == 0 and "hanging-cloth" in r.stdout


def test_python_m_particledyn():
    r = cli("scenes")
    assert r.returncode == 0 and r.stdout.splitlines()[0].startswith(next(iter(available_scenes())))


# --- no argument ends in a traceback-----------------------------

HAS_CUDA = __import__("warp").is_cuda_available()
HUGE = str(10**21)


@pytest.mark.parametrize("args, message", [
    (["run", "rope", "--dt", "5e-324"], "--dt 4.94e-324 s is below the smallest normal float32 number"),
    (["run", "rope", "--dt", "1e-320", "--precision", "float64"], "below the smallest normal float64 number"),
    (["run", "rope", "--dt", "1e300"], "is beyond the float32 range"),
    (["run", "rope", "--dt", "0"], "argument --dt: must be finite and > 0, got 0"),
    (["run", "rope", "--dt", "nan"], "argument --dt: must be finite and > 0, got nan"),
    (["run", "rope", "--dt", "inf"], "argument --dt: must be finite and > 0, got inf"),
    (["run", "rope", "--dt", "1e-30"], "would take 3e+30 steps; at most 2^52"),
    (["run", "rope", "--duration", "1e308"], "would take inf steps; at most 2^52"),
    (["run", "rope", "--steps", "-1"], "argument --steps: must be >= 1, got -1"),
    (["run", "rope", "--steps", "10**30"], "argument --steps: '10**30' is not an integer"),
    (["run", "rope", "--steps", str(10**30)], "at most 2^52"),
    (["run", "rope", "--every", "0"], "argument --every: must be >= 1, got 0"),
    (["run", "rope", "--seed", "-3"], "argument --seed: must be >= 0"),
    (["run", "rope", "--size", "1"], "--size 1 is too small for rope: the smallest is --size 3"),
    (["run", "hanging-cloth", "--size", "1"], "--size 1 is too small for hanging-cloth: the smallest is --size 2"),
    (["run", "hanging-cloth", "--size", HUGE], f"hanging-cloth at --size {HUGE}"),
    (["run", "hanging-cloth", "--size", str(10**7)], f"hanging-cloth at --size {10**7}"),
    pytest.param(["run", "rope", "--device", "cuda"], "--device cuda: no CUDA device is available",
                 marks=pytest.mark.skipif(HAS_CUDA, reason="this machine has a GPU")),
    (["run", "rope", "--device", "cuda:99"], "--device cuda:99: no"),
    (["run", "rope", "--device", "gpu"], "--device 'gpu' is not a device"),
    (["run", "rope", "--rtol", "1e-3"], "--rtol applies to the adaptive solvers (rk45, dop853); verlet takes fixed steps"),
    (["run", "rope", "--solver", "rk4", "--atol", "1e-6"], "--atol applies to the adaptive solvers"),
    (["run", "rope", "--solver", "rk45", "--rtol", "nan"], "argument --rtol: must be finite and >= 0"),
    (["run", "rope", "--solver", "rk45", "--rtol", "0", "--atol", "0"], "rk45: rtol and atol"),
    (["run", "hangin-cloth"], "unknown scene 'hangin-cloth' (did you mean 'hanging-cloth'"),
    (["run", "rope", "--solver", "RK-4"], "unknown solver 'RK-4' (did you mean 'rk4'?"),
    (["bench", "throughput", "--sizes", "1"], "bench --sizes must be >= 2, got 1"),
    (["bench", "throughput", "--repeats", "0"], "bench --repeats must be >= 1, got 0"),
    (["bench", "accuracy", "--levels", "0"], "bench --levels must be >= 1, got 0"),
    (["bench", "stability", "--bisections", "-1"], "bench --bisections must be >= 0, got -1"),
    (["bench", "accuracy", "--duration", "nan"], "bench --duration must be finite and > 0"),
    (["bench", "throughput", "--device", "gpu"], "--device 'gpu' is not a device"),
])
def test_no_argument_ends_in_a_traceback(cli_here, args, message):
    _assert_one_line_refusal(cli_here(*args), message)


@pytest.mark.parametrize("args, message", [
    (["run", "rope", "--dt", "nan"], "argument --dt: must be finite and > 0, got nan"),
    (["run", "rope", "--device", "cuda:99"], "--device cuda:99: no"),
    (["run", "hangin-cloth"], "unknown scene 'hangin-cloth' (did you mean 'hanging-cloth'"),
    (["bench"], "arguments are required: kind"),
])
def test_a_refusal_in_a_fresh_process_is_one_line(args, message):
    """The same refusals as ``python -m particledyn`` prints them from a fresh process."""
    _assert_one_line_refusal(cli(*args), message)


def _assert_one_line_refusal(r, message):
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stdout + r.stderr, r.stderr  # no Warp error lines either
    assert lines[0].startswith("particledyn: error: ") and message in lines[0], lines[0]
    assert r.stdout == ""


@pytest.mark.parametrize("name", ["rope", "hanging-cloth"])
def test_the_smallest_size_named_is_the_smallest_that_runs(name, capsys):
    """The minimum in the refusal (the scenes' documented ones are in the table above) runs; one below is refused."""
    assert main(["run", name, "--size", "1", "--steps", "1", "-q"]) == 2
    smallest = int(re.search(r"the smallest is --size (\d+)", capsys.readouterr().err).group(1))
    assert main(["run", name, "--size", str(smallest), "--steps", "1", "-q"]) == 0
    assert main(["run", name, "--size", str(smallest - 1), "--steps", "1", "-q"]) == 2


def test_scene_names_ignore_case_and_underscores(capsys):
    assert main(["run", "Hanging_Cloth", "--size", "3", "--steps", "2"]) == 0
    assert capsys.readouterr().out.startswith("scene            hanging-cloth (9 particles")


def test_rtol_and_atol_reach_the_adaptive_solver(monkeypatch, capsys):
    from particledyn.solvers.rk45 import RK45

    seen = set()
    step = RK45.step

    def spy(self, system, dt, **options):
        seen.add((self.rtol, self.atol))
        return step(self, system, dt, **options)

    monkeypatch.setattr(RK45, "step", spy)
    assert main(["run", "rope", "--size", "4", "--steps", "3", "--solver", "rk45", "--rtol", "2.5e-3",
                 "--atol", "7e-5", "-q"]) == 0
    assert seen == {(2.5e-3, 7e-5)}


def test_every_command_steps_through_system_run(monkeypatch, tmp_path, capsys):
    """Frames are logged between ``system.run`` calls, which take all the steps; no step outside it."""
    calls, inside = [], [False]
    run, step = pd.ParticleSystem.run, pd.Verlet.step

    def run_spy(self, solver, dt, steps):
        calls.append(steps)
        inside[0] = True
        try:
            return run(self, solver, dt, steps)
        finally:
            inside[0] = False

    def step_spy(self, system, dt):
        assert inside[0], "a step outside system.run"
        return step(self, system, dt)

    monkeypatch.setattr(pd.ParticleSystem, "run", run_spy)
    monkeypatch.setattr(pd.Verlet, "step", step_spy)
    out = tmp_path / "run.rrd"
    assert main(["run", "rope", "--size", "4", "--steps", "23", "--every", "5", "--out", str(out)]) == 0
    assert calls == [1, 4, 5, 5, 5, 3]  # the first step alone, then one call per frame
    assert "(6 frames ->" in capsys.readouterr().out  # frame 0, after 5, 10, 15, 20 and 23 steps
    calls.clear()  # (the command line refuses --every without a recording: the library's loop groups the steps)
    from particledyn.loop import simulate
    system = get_scene("rope").builder(4).build(device="cpu")
    simulate(system, pd.Verlet(), 1e-4, 400, every=5)
    ends = np.cumsum(calls)
    assert ends[-1] == 400 and all(e % 5 == 0 for e in ends[1:-1])  # whole frames per call without a recorder


def test_spawn_without_a_display_fails_before_any_work():
    env = {k: v for k, v in ENV.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "particledyn", "run", "rope", "--spawn", "--verbose"],
                       capture_output=True, text=True, env=env, timeout=120, cwd=ROOT)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("particledyn: error: --spawn needs a display")
    assert r.stdout == ""  # with --verbose, Warp's banner would be here had anything started


def test_warp_is_quiet_unless_verbose():
    quiet = cli("run", "rope", "--size", "4", "--steps", "2", "-q")
    loud = cli("run", "rope", "--size", "4", "--steps", "2", "-q", "--verbose")
    assert quiet.returncode == loud.returncode == 0
    assert quiet.stdout == quiet.stderr == ""
    assert "Warp" in loud.stdout  # the banner: what --verbose adds and the default keeps off


# --- the summary's energy line----------------------------------------------------------

CONSERVATIVE = """
[scene]
solver = "verlet"
dt = 1e-3
steps = 300
[[particles]]
positions = [[0, 1, 0], [0.3, 1, 0]]
velocities = [[0, 0, 0], [0, 0, 0.5]]
[[springs]]
i = 0
j = 1
stiffness = 50.0
rest_length = 0.2
[[forces]]
type = "gravity"
"""


def energy_line(text):
    return [line for line in text.splitlines() if line.startswith("energy")][0]


def test_a_conservative_scene_reports_drift_against_a_meaningful_scale(tmp_path, capsys):
    """No damping, drag, friction or bounces: the change is the integrator's drift, given relative to
    max(|E0|, |E1|, K + |P|), recomputed here through the API (same scene, solver, dt: same bits)."""
    path = tmp_path / "c.toml"
    path.write_text(CONSERVATIVE)
    assert main(["run", str(path)]) == 0
    out = capsys.readouterr().out
    line = energy_line(out)
    assert "(drift " in line and "includes" not in out, out
    scale = float(re.search(r"of ([\d.e+-]+) J\)", line).group(1))
    system = load_scene(path).builder().build()
    k0, p0 = system.kinetic_energy(), system.potential_energy()
    system.run(pd.Verlet(), 1e-3, 300)
    k1, p1 = system.kinetic_energy(), system.potential_energy()
    expect = max(abs(k0 + p0), abs(k1 + p1), k0 + abs(p0), k1 + abs(p1))
    assert scale == pytest.approx(expect, rel=1e-3)
    drift = float(re.search(r"drift ([\d.e+-]+) J", line).group(1))
    assert drift == pytest.approx((k1 + p1) - (k0 + p0), rel=1e-2, abs=1e-9)


def test_a_total_near_zero_gives_no_runaway_percentage(tmp_path, capsys):
    """E0 = 0 (at rest at y = 0): the old summary divided by |E0|; the scale now is K + |P|."""
    path = tmp_path / "z.toml"
    path.write_text(CONSERVATIVE.replace("[[0, 1, 0], [0.3, 1, 0]]", "[[0, 0, 0], [0.2, 0, 0]]")
                    .replace("[0, 0, 0.5]]", "[0, 0, 0]]"))
    assert main(["run", str(path)]) == 0
    line = energy_line(capsys.readouterr().out)
    assert line.startswith("energy           0 J ->"), line
    percent = float(re.search(r", ([+-][\d.e+-]+)% of", line).group(1))
    assert abs(percent) < 1.0, line


@pytest.mark.parametrize("extra, words", [
    ("[[forces]]\ntype = \"drag\"\nk = 0.1\n", "drag"),
    ("[[planes]]\nnormal = [0, 1, 0]\nrestitution = 0.5\n", "inelastic bounces"),
    ("[[planes]]\nnormal = [0, 1, 0]\nrestitution = 1.0\nfriction = 0.5\n", "friction"),
    ("[[forces]]\ntype = \"vortex\"\ncenter = [0, 0, 0]\nstrength = 1.0\n", "work by vortex"),
])
def test_a_change_with_dissipation_is_not_called_drift(tmp_path, capsys, extra, words):
    path = tmp_path / "d.toml"
    path.write_text(CONSERVATIVE + extra)
    assert main(["run", str(path)]) == 0
    out = capsys.readouterr().out
    assert "(change " in energy_line(out) and "drift)" in out and "(drift" not in out
    assert f"the change includes {words}" in out, out


def test_energy_sources_name_what_the_scenes_hold():
    def sources(name, solver=None):
        sc = get_scene(name)
        return pd.cli.energy_sources(sc.builder(TINY[name], 0).build(), pd.make_solver(solver or sc.solver))

    assert {"spring damping", "drag"} <= set(sources("hanging-cloth"))
    assert "inelastic bounces" in sources("bouncing-balls")
    assert "implicit Euler's numerical damping" in sources("stiff-cloth")
    assert "implicit Euler's numerical damping" not in sources("stiff-cloth", "rk4")


def test_an_internal_error_is_one_line_and_the_traceback_only_with_verbose(monkeypatch, capsys):
    def broken(args):
        raise TypeError("a bug")

    monkeypatch.setattr(particledyn.cli.run, "resolve_scene", broken)
    assert main(["run", "rope"]) == 1
    err = capsys.readouterr().err
    assert err == "particledyn: internal error: TypeError: a bug (a bug; --verbose shows the traceback)\n"
    assert main(["run", "rope", "--verbose"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and err.splitlines()[-1].startswith("particledyn: internal error: TypeError")


def test_the_summary_says_why_the_scene_chose_its_solver_and_step(monkeypatch, capsys):
    """What ``scenes.choose`` decides is what runs, and its reason is printed."""
    import types

    import particledyn.scenes as scenes

    asked = []

    def choose(scene, system, solver=None, dt=None, **options):
        asked.append((solver, dt))
        return types.SimpleNamespace(solver=pd.SymplecticEuler(), dt=2.5e-4, reason="a test's reason")

    monkeypatch.setattr(scenes, "choose", choose, raising=False)
    assert main(["run", "rope", "--size", "4", "--steps", "3"]) == 0
    out = capsys.readouterr().out
    assert "symplectic-euler, dt = 0.00025 s" in out and "choice           a test's reason" in out
    assert asked == [(None, None)]  # nothing asked for: the scene chooses
    assert main(["run", "rope", "--size", "4", "--steps", "3", "--solver", "rk4", "--dt", "1e-4"]) == 0
    assert isinstance(asked[-1][0], pd.RK4) and asked[-1][1] == 1e-4  # asked for: kept
