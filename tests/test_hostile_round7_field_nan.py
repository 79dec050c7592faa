"""Hostile round 7: a user field (``pd.Field(fn)``) whose force is not finite where a particle is
(``x / |x|`` at the origin: 0/0) made the particle's state NaN at the first step, and the watchdog's
advice was "reduce dt (see system.max_stable_dt(solver)) or use a more stable solver": wrong, no dt
avoids it. The blow-up now names the field, the force it returned and where (``Field.singularity``,
probed at the particle's last good state); a blow-up the field is finite at keeps the dt advice."""

import typing

import numpy as np
import pytest
import warp as wp

import particledyn as pd


@wp.func
def unit_outward(x: typing.Any, v: typing.Any, t: typing.Any):
    return x / wp.length(x)


@wp.func
def unit_outward32(x: wp.vec3, v: wp.vec3, t: float):
    return x / wp.length(x)


def _system(fn, precision="float32"):
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=1.0)  # at the origin: 0/0
    b.add_particle((1.0, 0.0, 0.0), mass=1.0)  # elsewhere: a unit force, finite
    b.add_force(pd.Field(fn))
    return b.build(precision=precision)


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("fn", [unit_outward, unit_outward32])
@pytest.mark.parametrize("solver", ["SymplecticEuler", "RK4"])
def test_a_field_not_finite_at_a_particle_is_named_not_dt(fn, solver, precision):
    s = _system(fn, precision)
    with pytest.raises(pd.InstabilityError) as got:
        s.run(getattr(pd, solver)(), 1e-3, 10)
    message = str(got.value)
    assert got.value.particle == 0 and got.value.step == 1
    assert f"field:{fn.key} returned the force (nan, nan, nan) N at x = (0, 0, 0) m" in message
    assert "reduce dt" not in message
    assert np.array_equal(s.positions()[0], [0.0, 0.0, 0.0])  # the last good state


def test_the_reference_step_and_a_batch_name_it_too():
    s = _system(unit_outward)
    with pytest.raises(pd.InstabilityError, match="field:unit_outward returned the force"):
        pd.SymplecticEuler().step(s, 1e-3)
    b = pd.Builder()
    b.add_particle((0.0, 0.0, 0.0), mass=1.0)
    b.add_force(pd.Field(unit_outward))
    batch = pd.Batch(b, 2)
    batch.run(pd.SymplecticEuler(), 1e-3, 5)
    assert "field:unit_outward returned the force" in str(batch.failure(1))


def test_a_finite_field_still_runs_as_the_closed_form():
    b = pd.Builder()
    b.add_particle((1.0, 0.0, 0.0), mass=1.0)
    b.add_force(pd.Field(unit_outward))
    s = b.build(precision="float64")
    s.run(pd.SymplecticEuler(), 1e-3, 100)  # a unit force along +x: x = 1 + t^2 / 2 (to O(dt))
    assert s.positions()[0, 0] == pytest.approx(1.0 + 0.1**2 / 2, rel=1e-3)
