"""A time step the precision cannot hold, given to the library rather than the command line: ``system.run`` and
``solver.step`` with ``dt = 1e-300`` in float32 stepped by zero (the state unmoved while the clock, kept in float64,
advanced), ``1e39`` was an infinite step ("blew up ... reduce dt"); ``pd.Batch(vary={"dt": [1e-300, ...]})`` stepped
its world by zero and ``1e300`` was NumPy's overflow warning and a blown-up world. Each is now the SceneError the
command line gives for ``--dt``; float64 takes them where they fit."""

import numpy as np
import pytest

import particledyn as pd


def free_particle():
    b = pd.Builder()
    b.add_particle((0.0, 1.0, 0.0), (1.0, 0.0, 0.0))
    b.add_force(pd.Gravity((0.0, -9.81, 0.0)))
    return b


@pytest.mark.parametrize("dt,says", [(1e-300, r"1e-300 s is below the smallest normal float32 number \(1.18e-38\): "
                                              r"the step would be lost to rounding"),
                                     (1e39, r"1e\+39 s is beyond the float32 range \(3.4e\+38\)")])
@pytest.mark.parametrize("path", ["run", "step"])
def test_system_run_and_solver_step_refuse_a_step_float32_cannot_hold(dt, says, path):
    system = free_particle().build(precision="float32")
    before = system.get_state().numpy().copy()
    with pytest.raises(pd.SceneError, match=rf"time step dt {says}"):
        system.run(pd.SymplecticEuler(), dt, 2) if path == "run" else pd.SymplecticEuler().step(system, dt)
    assert np.array_equal(system.get_state().numpy(), before) and system.time == 0.0


def test_float64_takes_what_it_holds():
    system = free_particle().build(precision="float64")
    system.check_stability = False
    system.run(pd.SymplecticEuler(), 1e-300, 1)
    assert system.time == 1e-300


@pytest.mark.parametrize("dts,says", [([1e-3, 1e-300], r"vary 'dt': world 1: 1e-300 s is below the smallest normal "
                                                       r"float32 number"),
                                      ([1e300, 1e-3], r"vary 'dt': world 0: 1e\+300 s is beyond the float32 range")])
def test_a_batch_refuses_a_varied_step_float32_cannot_hold(dts, says):
    with pytest.raises(pd.SceneError, match=says):
        pd.Batch(free_particle(), 2, vary={"dt": dts}, precision="float32")


def test_a_batch_run_refuses_such_a_step():
    batch = pd.Batch(free_particle(), 2, precision="float32")
    with pytest.raises(pd.SceneError, match=r"time step dt 1e-300 s is below the smallest normal float32 number"):
        batch.run("symplectic-euler", 1e-300, 2)
    assert batch.times().tolist() == [0.0, 0.0]


def test_the_stiff_cloth_example_refuses_such_a_step_in_one_line(capsys):
    # (its frames stepped by zero: "t = 0.000 s" after every frame)
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "stiff_cloth.py"
    spec = importlib.util.spec_from_file_location("stiff_cloth_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--size", "4", "--num-frames", "1", "--dt", "1e-320"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: time step dt 1e-320 s is below the smallest normal float32 number (1.18e-38): the step "
                   "would be lost to rounding"], err
