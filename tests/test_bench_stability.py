"""``particledyn bench stability``: the amplitude's growth per step measured against the closed forms
of each method on the cloth's true top frequency (NumPy eigenvalues), and rows whose measured dt and
prediction disagree say why."""

import math

import numpy as np
import pytest

from particledyn import bench
from particledyn.bench.common import cloth_scene
from particledyn.bench.stability import RATIO_HIGH, implied_omega, measured_growth, predicted_growth
from particledyn.solvers import make_solver

SIZE, K = 4, 100.0


def true_omega_max(system) -> float:
    """sqrt of the largest eigenvalue of M^-1/2 K M^-1/2 over the free coordinates, K the springs'
    stiffness at rest (sum of k u u^T blocks): the cloth's highest angular frequency [rad/s]."""
    springs = next(f for f in system.forces if hasattr(f, "spring_count"))
    x = system.positions().astype(np.float64)
    n = len(x)
    kmat = np.zeros((3 * n, 3 * n))
    for (i, j), k in zip(np.asarray(springs.ends).reshape(-1, 2), np.asarray(springs.stiffness)):
        u = x[j] - x[i]
        block = k * np.outer(u, u) / (u @ u)
        for a, b_, sign in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            kmat[3 * a:3 * a + 3, 3 * b_:3 * b_ + 3] += sign * block
    free = np.repeat(~np.asarray(system.nailed, dtype=bool), 3)
    m = np.repeat(np.asarray(system.masses, dtype=np.float64), 3)[free]
    sub = kmat[np.ix_(free, free)] / np.sqrt(np.outer(m, m))
    return float(np.sqrt(np.linalg.eigvalsh(sub).max()))


@pytest.fixture(scope="module")
def scene():
    b = cloth_scene(SIZE, stiffness=K, damping=0.0)
    system = b.build(precision="float64")
    return b, system, true_omega_max(system), system.omega_max()


@pytest.mark.parametrize("name, wh, steps, closed_form", [
    ("euler", 0.3, 200, lambda y: math.sqrt(1.0 + y**2)),
    ("midpoint", 0.8, 200, lambda y: math.sqrt(1.0 + y**4 / 4.0)),
    ("verlet", 2.05, 24, lambda y: (y * y - 2.0) / 2.0 + math.sqrt(((y * y - 2.0) / 2.0) ** 2 - 1.0)),
])
def test_the_measured_growth_per_step_is_the_closed_form_at_the_true_top_frequency(scene, name, wh, steps,
                                                                                    closed_form):
    b, _, w, gershgorin = scene
    assert w <= gershgorin  # the bound is an upper bound
    h = wh / w
    g = measured_growth(b, name, h, steps, w)
    exact = closed_form(wh)
    assert abs(math.log(g) - math.log(exact)) < 0.2 * math.log(exact), (g, exact)
    # the model at the true omega is the closed form; at the Gershgorin bound it predicts more
    assert predicted_growth(make_solver(name), h, w) == pytest.approx(exact, rel=1e-9)
    assert predicted_growth(make_solver(name), h, gershgorin) >= exact
    # and the measured growth gives the true omega back
    assert implied_omega(make_solver(name), h, g, gershgorin) == pytest.approx(w, rel=0.1)


def test_within_the_limit_there_is_no_growth(scene):
    b, _, w, _ = scene
    for name, wh in (("verlet", 1.5), ("symplectic-euler", 1.5), ("rk4", 2.0)):
        assert abs(measured_growth(b, name, wh / w, 200, w) - 1.0) < 2e-3, name


@pytest.mark.slow
def test_every_row_whose_measurement_and_prediction_disagree_says_why(scene):
    _, _, w, _ = scene
    a = bench.build_parser().parse_args(["stability"])
    for key, value in dict(size=SIZE, stiffnesses=[K], solvers=["euler", "midpoint", "verlet"], bisections=6,
                           max_steps=200, duration=0.2, precision="float32", max_run_seconds=10.0).items():
        setattr(a, key, value)
    rows = {r["solver"]: r for r in bench.stability_limits(a, log=lambda m: None)}
    euler, midpoint, verlet = rows["euler"], rows["midpoint"], rows["verlet"]
    # explicit Euler: no dt is stable, and the row says so with the growth it measured
    assert euler["predicted_dt"] == 0.0 and euler["note"].startswith("no dt is stable")
    assert euler["growth_measured"] > 1.0 + 1e-3
    # the growth implies the true top frequency (within the cloth's stretch under gravity over the
    # run), well below the Gershgorin bound the prediction uses
    assert euler["omega_implied"] == pytest.approx(w, rel=0.25) and euler["omega_implied"] < 0.8 * euler["omega_max"]
    # midpoint: the prediction is the rounding floor, the bisection's dt far beyond it: explained
    assert midpoint["ratio"] > RATIO_HIGH and "too slow to blow up" in midpoint["note"]
    assert abs(midpoint["growth_at_predicted"] - 1.0) < 1e-4 < midpoint["growth_measured"] - 1.0
    # Verlet: the bound is safe and close, nothing to explain
    assert 1.0 <= verlet["ratio"] <= RATIO_HIGH and verlet["note"] == ""
    for r in rows.values():
        disagree = r["predicted_dt"] == 0.0 or not 1.0 <= r["ratio"] <= RATIO_HIGH
        assert bool(r["note"]) == disagree, r
