"""``pd.Batch(vary={"gravity": (N,)})`` and ``sweep --vary gravity=LO:HI``, documented as "the y part" (component):
the x and z of the template's gravity were set to 0 in every world, in silence (a tilted gravity (3, -9.81, 1) ran
as (0, g_w, 0)). Now only y varies; x and z stay the template's."""

import csv

import numpy as np
import pytest

import particledyn as pd
from particledyn import cli


def one_particle(g):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0))
    b.add_force(pd.Gravity(g))
    return b


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_y_part_varies_and_x_z_stay_the_templates(precision):
    batch = pd.Batch(one_particle((3.0, -9.81, 1.0)), 2, vary={"gravity": [-5.0, -10.0]}, precision=precision)
    batch.run("symplectic-euler", 0.5, 2)
    for w, gy in enumerate((-5.0, -10.0)):  # closed form: v = g t after t = 1 s
        np.testing.assert_allclose(batch.velocities(w)[0], [3.0, gy, 1.0], rtol=1e-6)
    batch.set("gravity", [-1.0, -2.0])  # (replaced in place, the same reading)
    batch.reset([0, 1])
    batch.run("symplectic-euler", 0.5, 2)
    np.testing.assert_allclose(batch.velocities(1)[0], [3.0, -2.0, 1.0], rtol=1e-6)


def test_a_world_alone_gives_its_bits():
    batch = pd.Batch(one_particle((3.0, -9.81, 1.0)), 2, vary={"gravity": [-5.0, -10.0]})
    batch.run("verlet", 1e-2, 5)
    builder, _ = batch.world_builder(1)
    solo = builder.build()
    solo.run(pd.Verlet(), 1e-2, 5)
    assert np.array_equal(solo.positions(), batch.positions(1)) and np.array_equal(solo.velocities(),
                                                                                   batch.velocities(1))


def test_full_vectors_are_taken_as_given():
    batch = pd.Batch(one_particle((3.0, -9.81, 1.0)), 2, vary={"gravity": [[0.0, -1.0, 0.0], [1.0, 2.0, 3.0]]},
                     precision="float64")
    batch.run("symplectic-euler", 1.0, 1)
    assert batch.velocities(0)[0].tolist() == [0.0, -1.0, 0.0] and batch.velocities(1)[0].tolist() == [1.0, 2.0, 3.0]


def test_a_sweep_of_gravity_keeps_a_tilted_gravitys_x(tmp_path):
    (tmp_path / "tilt.toml").write_text('[scene]\nsolver = "symplectic-euler"\ndt = 0.5\n'
                                        '[[particles]]\nposition = [0, 0, 0]\n'
                                        '[[forces]]\ntype = "gravity"\ng = [4.0, -9.81, 0.0]\n')
    argv = ["sweep", str(tmp_path / "tilt.toml"), "--worlds", "2", "--vary", "gravity=-3:-6", "--steps", "2",
            "--precision", "float64", "--out", str(tmp_path / "o"), "--quiet"]
    assert cli.main(argv) == 0
    with open(tmp_path / "o" / "worlds.csv") as fh:
        kinetic = [float(r["kinetic_energy"]) for r in csv.DictReader(fh)]
    np.testing.assert_allclose(kinetic, [0.5 * (16.0 + 9.0), 0.5 * (16.0 + 36.0)], rtol=1e-12)  # 1/2 m |g t|^2, t = 1
