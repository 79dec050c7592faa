"""A shape collider moving too fast for its contact: a sphere spinning at 1e30 rad/s blew up at the first step
(|w|^2 overflows float32: the turn is NaN) and the watchdog said "reduce dt"; at 1e18 rad/s (float32) the particle
was thrown off at 2.7e8 m/s in silence (its velocity relative to the surface, 5e17 m/s, rounds to 6e10 m/s).
Now a spin whose |w|^2 overflows, or a surface speed whose rounding in the precision is coarser than the shape's
contact_speed, is refused when the system is built, naming the shape; a blow-up next to a shape whose surface
moves more than its size in the step names the shape's motion as the cause."""

import pytest

import particledyn as pd


def on_top(kind, spin, precision="float32", friction=1.0, restitution=0.5):
    b = pd.Builder()
    b.add_particle((0.3, 0.52, 0.1), mass=1.0)
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    if kind == "sphere":
        b.add_sphere((0, 0, 0), 0.5, friction=friction, restitution=restitution, angular_velocity=(0, 0, spin))
    else:
        b.add_box((0, 0, 0), (0.5, 0.5, 0.5), friction=friction, restitution=restitution,
                  angular_velocity=(0, 0, spin))
    return b.build(precision=precision)


@pytest.mark.parametrize("kind", ["sphere", "box"])
def test_a_spin_whose_square_overflows_is_refused_by_name(kind):
    with pytest.raises(pd.SceneError, match=rf"{kind} 0: angular_velocity \(0, 0, 1e\+30\) rad/s is beyond what "
                                            r"float32 turns \(\|w\|\^2 overflows: at most 1.84e\+19 rad/s\)"):
        on_top(kind, 1e30)


@pytest.mark.parametrize("spin,precision", [(1e5, "float32"), (1e18, "float64"), (1e30, "float64")])
def test_a_surface_too_fast_for_the_precision_is_refused_by_name(spin, precision):
    with pytest.raises(pd.SceneError, match=r"sphere 0: its surface moves at up to .* m/s \(angular_velocity .*\), "
                                            rf"where {precision} resolves a velocity only to .* coarser than its "
                                            r"contact_speed \(0.001 m/s\)"):
        on_top("sphere", spin, precision)


def test_a_surface_within_the_precision_runs():
    s = on_top("sphere", 1e3)
    s.run(pd.SymplecticEuler(), 1e-3, 100)
    assert abs(s.velocities()[0]).max() < 2.0 * 9.81 * 0.1


@pytest.mark.parametrize("path", ["run", "step"])
def test_a_blow_up_by_a_shape_faster_than_its_contact_names_the_motion(path):
    s = on_top("box", 1e4, "float64", restitution=1.0)  # (its corners turn 10 rad a step)
    s.blowup_limit = 1e4
    with pytest.raises(pd.InstabilityError, match=r"the cause is box 0's motion \(angular_velocity \(0, 0, 10000\) "
                                                  r"rad/s, velocity \(0, 0, 0\) m/s\): its surface by the particle "
                                                  r"moves .* m in the step \(dt = 0.001 s\), more than its size") as e:
        if path == "run":
            s.run(pd.SymplecticEuler(), 1e-3, 200)
        else:
            for _ in range(200):
                pd.SymplecticEuler().step(s, 1e-3)
    assert "reduce dt" not in str(e.value)
