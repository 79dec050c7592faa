"""An attractor or vortex with ``softening=0`` is singular at its center or on its axis: a particle there
(or that a step carried next to it) blows up with the field's singularity named and the softening as the
advice (was "reduce dt (see system.max_stable_dt(solver))": at the singular point the force is 0/0, which
no dt avoids). A softened field, or a blow-up with no singular field, keeps the usual advice."""

import numpy as np
import pytest

import particledyn as pd


def system(field, x):
    b = pd.Builder()
    b.add_particle(x, mass=1.0)
    b.add_particle((1.0, 1.0, 1.0), mass=1.0)
    b.add_force(field)
    return b.build()


def stepped_one_at_a_time(s, dt):
    for _ in range(3):
        pd.SymplecticEuler().step(s, dt)
        s.check_finite()


def run(s, dt):
    s.run(pd.SymplecticEuler(), dt, 3)


@pytest.mark.parametrize("advance", [stepped_one_at_a_time, run])
@pytest.mark.parametrize("field, x, said", [
    (lambda: pd.Attractor((0.5, 0.0, 0.0), 1.0, softening=0.0), (0.5, 0.0, 0.0),
     r"the particle was on the attractor's center \(0.5, 0.0, 0.0\), where its field is singular \(softening = 0: "
     r"f ~ 1/r\^2\): the force there is 0/0, which no dt avoids: give the attractor a softening > 0$"),
    (lambda: pd.Vortex((0.0, 0.0, 0.0), axis=(0.0, 2.0, 0.0), softening=0.0), (0.0, 0.7, 0.0),
     r"the particle was on the vortex's axis through \(0.0, 0.0, 0.0\), where its field is singular .*1/r\): "
     r"the force there is 0/0, which no dt avoids: give the vortex a softening > 0$"),
])
def test_a_particle_on_the_singular_point_names_the_field(field, x, said, advance):
    s = system(field(), x)
    with pytest.raises(pd.InstabilityError, match=said) as got:
        advance(s, 1e-3)
    assert "reduce dt" not in str(got.value) and got.value.particle == 0
    np.testing.assert_array_equal(s.positions()[0], np.float32(x))  # the last good state


@pytest.mark.parametrize("advance", [stepped_one_at_a_time, run])
def test_a_particle_next_to_the_center_names_its_distance(advance):
    s = system(pd.Attractor((0.0, 0.0, 0.0), 1e30, softening=0.0), (1e-3, 0.0, 0.0))  # a ~ 1e36 m/s^2
    with pytest.raises(pd.InstabilityError, match=r"the particle was 0.001 m from the attractor's center "
                                                  r"\(0.0, 0.0, 0.0\), .*give the attractor a softening > 0, or "
                                                  r"reduce dt"):
        advance(s, 1e-3)


def test_a_softened_field_keeps_the_usual_advice():
    s = system(pd.Attractor((0.0, 0.0, 0.0), 1e30, softening=1e-3), (1e-3, 0.0, 0.0))
    with pytest.raises(pd.InstabilityError) as got:
        run(s, 1e-3)
    # (the softened core's stiffness, s / eps^3, now bounds the step: refused before the first one, naming the dt)
    said = str(got.value)
    assert ("reduce dt (see system.max_stable_dt(solver))" in said or "use dt <=" in said) and "singular" not in said


def test_a_batch_world_names_the_field_too():
    b = pd.Builder()
    b.add_particle((0.5, 0.0, 0.0))
    b.add_particle((1.0, 1.0, 1.0))
    b.add_force(pd.Attractor((0.5, 0.0, 0.0), 1.0, softening=0.0))
    batch = pd.Batch(b, 2)
    batch.run("symplectic-euler", 1e-3, 3)
    assert list(batch.blown_up()) == [0, 1]
    said = str(batch.failure(1))
    assert said.startswith("world 1 blew up at step 1") and said.endswith(
        "the particle was on the attractor's center (0.5, 0.0, 0.0), where its field is singular (softening = 0: "
        "f ~ 1/r^2): the force there is 0/0, which no dt avoids: give the attractor a softening > 0")
