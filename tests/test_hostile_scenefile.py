"""Scene files that never end: /dev/zero (or a link to it) is refused after MAX_SCENE_BYTES, never read
until the memory is full; a pipe (a shell's process substitution) still reads."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import particledyn as pd
from particledyn import scenefile

ROOT = Path(__file__).resolve().parents[1]
SCENE = "[[particles]]\nposition = [0.0, 1.0, 0.0]\n"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
@pytest.mark.parametrize("linked", [False, True])
def test_an_endless_scene_file_is_refused_by_size(tmp_path, linked):
    # before: read_bytes() read /dev/zero until MemoryError (all of the machine's memory first)
    path = "/dev/zero"
    if linked:
        path = tmp_path / "zero.toml"
        path.symlink_to("/dev/zero")
    with pytest.raises(pd.SceneError, match=r"the scene file is larger than 64 MiB"):
        scenefile.load_scene(path)


def test_the_size_limit_both_sides(tmp_path, monkeypatch):
    path = tmp_path / "s.toml"
    path.write_text(SCENE)
    monkeypatch.setattr(scenefile, "MAX_SCENE_BYTES", len(SCENE))
    assert scenefile.load_scene(path).builder(seed=0).particle_count == 1  # exactly at the limit
    monkeypatch.setattr(scenefile, "MAX_SCENE_BYTES", len(SCENE) - 1)
    with pytest.raises(pd.SceneError, match="larger than"):
        scenefile.load_scene(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_a_scene_from_a_pipe_still_reads(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    proc = subprocess.Popen([sys.executable, "-m", "particledyn", "run", str(fifo), "--steps", "1", "-q"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with open(fifo, "w") as writer:  # (blocks until the command opens it)
            writer.write(SCENE)
        out, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err


def load(tmp_path, text):
    path = tmp_path / "s.toml"
    path.write_text(text)
    return scenefile.load_scene(path).builder(seed=0)


def test_random_velocities_need_high_above_low_as_random_positions_do(tmp_path):
    # before: high < low drew velocities from the reversed box without a word
    with pytest.raises(pd.SceneError, match=r"\[\[particles\]\]\[0\].random_velocity.high must be >= low"):
        load(tmp_path, "[[particles]]\nposition = [0, 0, 0]\nrandom_velocity = {low = [1, 1, 1], high = [0, 0, 0]}\n")
    b = load(tmp_path, "[[particles]]\nposition = [0, 0, 0]\nrandom_velocity = {low = [0, 0, 0], high = [0, 0, 0]}\n")
    assert b.particle_count == 1


@pytest.mark.parametrize("table,key", [
    ("[[springs]]\ni = [[0]]\nj = [[1]]\nstiffness = 1.0\n", r"\[\[springs\]\]\[0\].i"),
    ("[[nails]]\ni = [[0, 1]]\n", r"\[\[nails\]\]\[0\].i"),
])
def test_nested_index_lists_are_refused(tmp_path, table, key):
    # before: [[0]] was flattened to [0] (an integer key takes an integer or a list of integers)
    with pytest.raises(pd.SceneError, match=key + r" must be an integer or a list of integers, got \[\["):
        load(tmp_path, "[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n" + table)
    flat = table.replace("[[0]]", "[0]").replace("[[1]]", "[1]").replace("[[0, 1]]", "[0, 1]")
    assert load(tmp_path, "[[particles]]\npositions = [[0, 0, 0], [1, 0, 0]]\n" + flat).particle_count == 2
