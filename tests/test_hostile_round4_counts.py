"""Particle and spring counts beyond what Warp's int32 array shapes and the kernels' int32 indices hold
(6 state scalars a particle, 2 end slots a spring, below 2^31): a SceneError naming the count before
anything is allocated, on a machine whose memory would hold them (was Warp's "Array shapes must not
exceed ... 32-bit" at build: an internal error on the command line).

The machine's memory is faked as a petabyte and the limits are lowered to a few hundred, so that the
count, not the memory estimate, refuses a scene, and no test allocates gigabytes even if the check
regressed; the real limits are checked against Warp's own rule."""

import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

import particledyn as pd
from particledyn import validate
from particledyn.scenefile import load_scene

INT32_LIMIT = 2**31  # Warp: every dimension of an array's shape below this


@pytest.fixture
def small_limits(monkeypatch):
    monkeypatch.setattr(validate, "physical_memory", lambda: 10**15)
    monkeypatch.setattr(validate, "MAX_PARTICLES", 100)
    monkeypatch.setattr(validate, "MAX_SPRINGS", 400)


def refused(fn):
    tracemalloc.start()
    try:
        with pytest.raises(pd.SceneError) as got:
            fn()
        return str(got.value), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_limits_are_the_largest_counts_whose_arrays_warp_takes():
    assert 6 * validate.MAX_PARTICLES < INT32_LIMIT <= 6 * (validate.MAX_PARTICLES + 1)
    assert 2 * validate.MAX_SPRINGS < INT32_LIMIT <= 2 * (validate.MAX_SPRINGS + 1)
    assert validate.MAX_PARTICLES == 357_913_941  # the ~358 M particles that passed the memory check


def test_a_cloth_beyond_the_particle_limit_is_refused(small_limits):
    message, peak = refused(lambda: pd.Builder().add_cloth_grid(11, 10, 0.1, shear=False, bend=False))
    assert message.startswith("cloth grid 11 x 10: 110 particles, more than the 100 a system holds")
    assert peak < 1_000_000
    b = pd.Builder()
    b.add_cloth_grid(10, 10, 0.1, shear=False, bend=False)  # at the limit
    assert b.build().particle_count == 100


def test_a_cloth_beyond_the_spring_limit_is_refused(small_limits):
    message, _ = refused(lambda: pd.Builder().add_cloth_grid(10, 10, 0.1))  # 342 structural + shear + bend
    assert message.startswith("cloth grid 10 x 10: ") and "springs, more than the 400 a system holds" in message


def test_a_scene_file_count_beyond_the_limit_is_refused(small_limits, tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("[[particles]]\nrandom = { count = 101, low = [0, 0, 0], high = [1, 1, 1] }\n")
    message, _ = refused(lambda: load_scene(path))
    assert "random.count = 101: 101 particles, more than the 100" in message


def test_both_sides_of_the_limits(small_limits):
    b = pd.Builder()
    b.add_particles(np.zeros((100, 3)) + np.arange(100)[:, None])  # at the limit: taken
    with pytest.raises(pd.SceneError, match=r"add_particles: 1 particles: 101 particles, more than the 100"):
        b.add_particles(np.zeros((1, 3)))
    assert b.particle_count == 100
    b.add_springs(np.arange(400) % 99, np.arange(400) % 99 + 1, 10.0)
    with pytest.raises(pd.SceneError, match=r"add_springs: 1 springs: 401 springs, more than the 400 a system holds"):
        b.add_springs([2], [3], 10.0)
    assert b.spring_count == 400
    b.build()


def test_the_cli_gives_one_line_and_exit_2():
    code = ("import sys, particledyn.validate as v; v.physical_memory = lambda: 10**15; v.MAX_PARTICLES = 100\n"
            "from particledyn.cli import main; sys.exit(main(['run', 'hanging-cloth', '--size', '11', '--steps', '1']))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "121 particles, more than the 100 a system holds" in lines[0], out.stderr
