"""Hostile round 7: a float32 free particle far from the origin, x = 1e7 m (where float32 numbers are
1 m apart), moving at 1 m/s with dt = 1e-3 s: x + v dt rounded back to x at every step, so it never
moved (the closed form: x0 + v t, 1 m after 1 s), in silence. The build's resolution check covers
springs only (spacing at the furthest particle <= 1e-3 of the shortest rest length); the step's
displacement is now a length checked the same way before the first step (``system.preflight``:
``validate.step_resolution``): SceneError naming the particle, the axis, the resolution and the step.
``check_stability = False`` (``--no-stability-check``) runs anyway."""

import numpy as np
import pytest

import particledyn as pd
from particledyn import cli


def _particle(x, v, *more):
    b = pd.Builder()
    b.add_particle(x, velocity=v, mass=1.0)
    for x2 in more:
        b.add_particle(x2, mass=1.0)
    return b


@pytest.mark.parametrize("solver", ["SymplecticEuler", "Verlet", "RK4", "RK45"])
def test_a_far_particle_whose_step_rounds_away_is_refused_by_name(solver):
    s = _particle((1e7, 0.0, 0.0), (1.0, 0.0, 0.0)).build(precision="float32")
    with pytest.raises(pd.SceneError, match=r"^particle 0 is at x = 1e\+07 m, where float32 resolves only 1 m, more "
                                            r"than a step moves it along x \(0.001 m: v_x = 1 m/s, dt = 0.001 s\)"):
        s.run(getattr(pd, solver)(), 1e-3, 1000)
    assert s.step_count == 0


def test_float64_a_larger_dt_or_the_opt_out_run_it():
    x0, v, t = 1e7, 1.0, 1.0
    s = _particle((x0, 0.0, 0.0), (v, 0.0, 0.0)).build(precision="float64")
    s.run(pd.SymplecticEuler(), 1e-3, 1000)
    assert s.positions()[0, 0] - x0 == pytest.approx(v * t, rel=1e-6)  # the closed form
    s = _particle((x0, 0.0, 0.0), (v, 0.0, 0.0)).build(precision="float32")
    s.run(pd.SymplecticEuler(), 1.0, 1)  # a step of 1 m: resolved (float32's spacing there is 1 m)
    assert s.positions()[0, 0] - x0 == v * 1.0
    s = _particle((x0, 0.0, 0.0), (v, 0.0, 0.0)).build(precision="float32")
    s.check_stability = False
    s.run(pd.SymplecticEuler(), 1e-3, 10)  # (asked for: it runs, and does not move)
    assert s.positions()[0, 0] == x0


def test_a_step_moved_by_a_whole_spacing_is_refused_too():
    # 0.7 m a step where numbers are 1 m apart: it moved 1 m a step, 43 % too fast
    s = _particle((1e7, 0.0, 0.0), (700.0, 0.0, 0.0)).build(precision="float32")
    with pytest.raises(pd.SceneError, match="particle 0 is at x = 1e\\+07 m"):
        s.run(pd.SymplecticEuler(), 1e-3, 10)


def test_what_the_precision_resolves_runs():
    # near the origin (the same speed), fast enough far away, far along x moving along y, at rest
    for x, v in (((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)), ((1e7, 0.0, 0.0), (1000.0, 0.0, 0.0)),
                 ((1e7, 0.0, 0.0), (0.0, 1.0, 0.0)), ((1e7, 0.0, 0.0), (0.0, 0.0, 0.0))):
        s = _particle(x, v).build(precision="float32")
        s.run(pd.SymplecticEuler(), 1e-3, 1000)
        assert np.allclose(s.positions()[0], np.add(x, v), rtol=0, atol=1e-4 + np.spacing(np.float32(x[0])))


def test_a_settled_scene_with_rounding_noise_runs():
    # a cloth whose velocities are below what float32 resolves at its own size (1 m): not the origin's fault
    b = pd.Builder()
    grid = b.add_cloth_grid(8, 8, 0.125, origin=(0.0, 1.0, 0.0), stiffness=100.0)
    s = b.build(precision="float32")
    rng = np.random.default_rng(0)
    y = s.get_state().numpy().reshape(2, -1, 3)
    y[1] = rng.normal(scale=1e-9, size=y[1].shape)
    s.set_state(y.reshape(-1))
    s.run(pd.SymplecticEuler(), 1e-3, 10)
    assert grid.size == 64 and s.step_count == 10


def test_the_command_line_says_it_in_one_line(tmp_path, capsys):
    path = tmp_path / "far.toml"
    path.write_text("[[particles]]\npositions = [[1e7, 0.0, 0.0]]\nvelocities = [[1.0, 0.0, 0.0]]\n")
    assert cli.main(["run", str(path), "--solver", "verlet", "--dt", "1e-3", "--steps", "10", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "particle 0 is at x = 1e+07 m" in err[0] and "--no-stability-check" in err[0]
    assert cli.main(["run", str(path), "--solver", "verlet", "--dt", "1e-3", "--steps", "10", "--quiet",
                     "--no-stability-check"]) == 0


def test_a_particle_near_the_origin_does_not_hide_a_far_one():
    # (the scene's bounding box spans 1e7 m: the far particle's motion is lost all the same)
    s = _particle((1e7, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)).build(precision="float32")
    with pytest.raises(pd.SceneError, match="particle 0 is at x = 1e\\+07 m"):
        s.run(pd.SymplecticEuler(), 1e-3, 10)
