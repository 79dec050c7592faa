"""Self-contact's range passes against NumPy: the drift pass's box of the displacements since the build
(componentwise min and max), its largest |D|^2 and |D - c'|^2 (c' the centers' extrapolation), the spread
pass's largest |D - c|^2 about the box's center, and the velocity pass's box, for particle counts that fill
the threads' fans exactly, leave a tail, or are smaller than one fan, with the extreme element first, in the
middle, last, and in a fan's tail (each thread folds RANGE_FAN elements, the last clamped to n - 1)."""

import numpy as np
import pytest
import warp as wp

import particledyn as pd
from particledyn.forces.contact import SelfContact
from particledyn.kernels.forces import contact as kernels

DEVICES = ["cpu", pytest.param("cuda:0", marks=[pytest.mark.cuda, pytest.mark.skipif(
    not wp.is_cuda_available(), reason="no CUDA device")])]


def chain(n, device):
    """n particles 1 m apart on a line, no springs, self-contact of thickness 0.1 (no pair in contact)."""
    b = pd.Builder()
    b.add_particles(np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], axis=1), masses=np.ones(n))
    b.self_contact(0.1)
    system = b.build(device, "float64")
    return system, next(f for f in system.forces if isinstance(f, SelfContact))


def counts():
    fan = kernels.RANGE_FAN
    return sorted({1, 2, fan - 1, fan, fan + 1, 3 * fan + 2, 257, 300 * fan + 7})


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("n", counts())
def test_the_range_passes_fold_every_particle_as_numpy_does(n, device):
    rng = np.random.default_rng(n)
    system, contact = chain(n, device)
    vec3 = system.precision.vec3
    v = rng.normal(size=(n, 3))
    for where in sorted({0, n // 2, n - 1, max(n - 2, 0)}):
        v[where] = (-50.0, 60.0, -70.0)[where % 3] * np.ones(3)  # an extreme velocity at each place in turn
        x0 = system.positions()
        contact.rebuild(system, wp.array(x0, dtype=vec3, device=device), wp.array(v, dtype=vec3, device=device))
        lo, hi = (a.numpy()[0] for a in contact._ranges[-1])
        np.testing.assert_array_equal(lo, v.min(axis=0))
        np.testing.assert_array_equal(hi, v.max(axis=0))

        x_ref = contact._x_ref.numpy()
        d = 1e-3 * rng.normal(size=(n, 3))
        d[where] = 0.05 * np.array([1.0, -2.0, 3.0])  # the displacement that decides, at the same place
        x = x_ref + d
        centers = contact._centers.numpy()
        c = 2.0 * centers[0] - centers[1]
        contact.drift(system, wp.array(x, dtype=vec3, device=device))
        lo, hi = (a.numpy()[0] for a in contact._ranges[-1])
        r0, rc = (a.numpy()[0] for a in contact._radii[-1])
        dd = x - x_ref  # the kernels' own differences (the same float64 subtraction)
        np.testing.assert_array_equal(lo, dd.min(axis=0))
        np.testing.assert_array_equal(hi, dd.max(axis=0))
        np.testing.assert_allclose(r0, np.max(np.sum(dd * dd, axis=1)), rtol=1e-14)  # (a GPU's dot fuses)
        np.testing.assert_allclose(rc, np.max(np.sum((dd - c) ** 2, axis=1)), rtol=1e-14)

        contact.settle_ball(system, wp.array(x, dtype=vec3, device=device))
        center = 0.5 * (dd.min(axis=0) + dd.max(axis=0))
        np.testing.assert_allclose(contact._spreads[-1].numpy()[0], np.max(np.sum((dd - center) ** 2, axis=1)),
                                   rtol=1e-14)
