"""``particledyn sweep rope ...`` wrote each world's ``energy`` as ``Batch.energies()["total"]``: kinetic,
gravity and the Springs force only, so a scene's other potentials (the rope's angle springs, an attractor)
were left out, in silence: the table disagreed with the same world run alone (``run``'s summary). Now the
table adds them (the template's values at each world's positions). The oracle: each world run alone as
``batch.world_builder(w)``, its ``kinetic_energy() + potential_energy()``."""

import csv

import numpy as np
import pytest

import particledyn as pd
import particledyn.cli as cli
from particledyn.scenes import get_scene


def _solo_energy(builder, vary, w, dt, steps):
    batch = pd.Batch(builder, 2, vary=vary, device="cpu", precision="float64")
    system = batch.world_builder(w)[0].build(device="cpu", precision="float64")
    system.run(pd.make_solver("verlet"), dt, steps)
    return system.kinetic_energy() + system.potential_energy()


def test_the_ropes_bending_energy_is_in_the_table(tmp_path):
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "rope", "--size", "6", "--worlds", "2", "--vary", "drag=0:0.1", "--steps", "300",
                     "--precision", "float64", "--solver", "verlet", "--out", str(out), "-q"]) == 0
    rows = list(csv.DictReader(open(out / "worlds.csv")))
    scene = get_scene("rope")
    for w in range(2):
        solo = _solo_energy(scene.builder(6, 0), {"drag": np.array([0.0, 0.1])}, w, scene.dt, 300)
        assert float(rows[w]["energy"]) == pytest.approx(solo, rel=1e-12, abs=1e-15)


def test_an_attractors_potential_is_in_the_table(tmp_path):
    path = tmp_path / "pull.toml"
    path.write_text('[scene]\nsolver = "verlet"\ndt = 1e-3\n[[particles]]\npositions = [[1, 0, 0], [0, 1, 0]]\n'
                    '[[forces]]\ntype = "attractor"\ncenter = [0, 0, 0]\nstrength = 0.5\n'
                    '[[forces]]\ntype = "drag"\nk = 0.1\n')
    out = tmp_path / "sweep"
    assert cli.main(["sweep", str(path), "--worlds", "2", "--vary", "drag=0:0.5", "--steps", "100",
                     "--precision", "float64", "--out", str(out), "-q"]) == 0
    rows = list(csv.DictReader(open(out / "worlds.csv")))
    from particledyn.scenefile import load_scene

    for w in range(2):
        solo = _solo_energy(load_scene(path).builder(), {"drag": np.array([0.0, 0.5])}, w, 1e-3, 100)
        assert solo < -0.5  # (mostly the attractor's potential: what the table left out)
        assert float(rows[w]["energy"]) == pytest.approx(solo, rel=1e-12)


def test_batch_other_potentials_completes_the_energy():
    scene = get_scene("rope")
    vary = {"drag": np.array([0.0, 0.1])}
    batch = pd.Batch(scene.builder(6, 0), 2, vary=vary, device="cpu", precision="float64")
    batch.run("verlet", scene.dt, 300)
    whole = batch.energies()["total"] + batch.other_potentials()
    for w in range(2):
        assert whole[w] == pytest.approx(_solo_energy(scene.builder(6, 0), vary, w, scene.dt, 300), rel=1e-12)
    assert np.all(batch.other_potentials() > 0)  # the rope's bending energy (what energies() leaves out)
