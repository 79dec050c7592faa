"""Independent NumPy oracles: the notes' force laws written directly, no Warp; and the small scenes that
several test files share (built through the public builder)."""

import numpy as np

import particledyn as pd


def spring_forces(x, v, ends, ks, kd, rest):
    """Per-particle force [N] of damped springs (Witkin's law; rest 0: f_a = -ks l - kd ldot)."""
    a, b = ends[:, 0], ends[:, 1]
    l = x[a] - x[b]
    ldot = v[a] - v[b]
    length = np.linalg.norm(l, axis=1)
    lh = l / np.where(length > 0, length, 1.0)[:, None]
    mag = ks * (length - rest) + kd * np.einsum("ij,ij->i", ldot, lh)
    fa = -mag[:, None] * lh
    zero_rest = rest == 0
    fa[zero_rest] = -ks[zero_rest, None] * l[zero_rest] - kd[zero_rest, None] * ldot[zero_rest]
    f = np.zeros_like(x)
    np.add.at(f, a, fa)
    np.add.at(f, b, -fa)
    return f


def deriv(x, v, m, nailed, f):
    """[v, f/m] with zero rows for nailed particles, flattened like get_state()."""
    xdot = np.where(nailed[:, None], 0.0, v)
    vdot = np.where(nailed[:, None], 0.0, f / np.where(nailed, 1.0, m)[:, None])
    return np.concatenate([xdot, vdot]).reshape(-1)


def angle_energy(x, elems, k, theta0):
    u = x[elems[:, 0]] - x[elems[:, 1]]
    w = x[elems[:, 2]] - x[elems[:, 1]]
    theta = np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))
    return float(np.sum(0.5 * k * (theta - theta0) ** 2))


def harmonic(x0, v0, w, t):
    """Undamped oscillator: x(t) = x0 cos(wt) + v0/w sin(wt), and v(t)."""
    return x0 * np.cos(w * t) + v0 / w * np.sin(w * t), -x0 * w * np.sin(w * t) + v0 * np.cos(w * t)


def projectile_with_drag(x0, v0, g, b, t):
    """Gravity with linear drag b = k/m: v = vinf + (v0 - vinf) e^(-bt), x = x0 + vinf t + (v0 - vinf)(1 - e^(-bt))/b."""
    vinf = g / b
    e = np.exp(-b * t)
    return x0 + vinf * t + (v0 - vinf) * (1 - e) / b, vinf + (v0 - vinf) * e


# --- scenes shared by several test files -------------------------------------------------------------


def oscillator(k=4.0, m=1.0, x0=(0.3, 0.0, 0.0), v0=(0.0, 0.2, 0.0), precision="float64", device="cpu", kd=0.0):
    """One particle on a zero-rest spring to a nailed anchor at the origin: x'' = -(k/m) x."""
    b = pd.Builder()
    anchor = b.add_particle((0, 0, 0), mass=1.0)
    p = b.add_particle(x0, v0, mass=m)
    b.nail(anchor)
    b.add_spring(anchor, p, k, kd, rest_length=0.0)
    return b.build(device=device, precision=precision)


def spring_network(rng, n=40, m=120, nail_count=5):
    """A random spring network with nails: (x, v, mass, ends, ks, kd, rest, nailed), NumPy arrays."""
    x = rng.uniform(-1, 1, (n, 3))
    v = rng.normal(0, 1, (n, 3))
    mass = rng.uniform(0.5, 2.0, n)
    a = rng.integers(0, n, m)
    b = (a + rng.integers(1, n, m)) % n  # never a == b
    ends = np.stack([a, b], 1)
    ks = rng.uniform(10, 100, m)
    kd = rng.uniform(0, 1, m)
    rest = rng.uniform(0.1, 1.0, m)
    rest[:10] = 0.0  # zero-rest springs take the smooth law
    nailed = np.zeros(n, bool)
    nailed[rng.choice(n, nail_count, replace=False)] = True
    return x, v, mass, ends, ks, kd, rest, nailed


def build_network(rng, device, precision, gravity=(0, -9.81, 0), drag=0.3):
    """The spring network with gravity and drag as a system, and its derivative by the NumPy oracle."""
    x, v, mass, ends, ks, kd, rest, nailed = spring_network(rng)
    b = pd.Builder()
    b.add_particles(x, v, mass)
    b.add_springs(ends[:, 0], ends[:, 1], ks, kd, rest)
    b.nail(np.flatnonzero(nailed))
    b.add_force(pd.Gravity(gravity))
    b.add_force(pd.Drag(drag))
    system = b.build(device=device, precision=precision)
    v = np.where(nailed[:, None], 0.0, v)
    f = spring_forces(x, v, ends, ks, kd, rest) + mass[:, None] * np.asarray(gravity) - drag * v
    return system, deriv(x, v, mass, nailed, f)


def tight(precision):
    """A linear solve's tolerance near the precision's rounding."""
    return 1e-12 if precision == "float64" else 1e-6


def random_network(seed=3, n=9, springs=22):
    """A small spring network, compressed and stretched, one zero-rest spring, two nails: NumPy arrays
    (x, v, ends, ks, kd, rest, m, nailed)."""
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3))
    v = rng.normal(0.0, 0.5, (n, 3))
    pairs = np.array([(i, j) for i in range(n) for j in range(i + 1, n)])
    ends = pairs[rng.choice(len(pairs), springs, replace=False)]
    length = np.linalg.norm(x[ends[:, 0]] - x[ends[:, 1]], axis=1)
    rest = length * rng.uniform(0.5, 1.5, springs)  # some compressed (the clamp acts), some stretched
    rest[0] = 0.0                                     # and one zero-rest spring
    ks = rng.uniform(50.0, 200.0, springs)
    kd = rng.uniform(0.0, 2.0, springs)
    m = rng.uniform(0.5, 2.0, n)
    nailed = np.zeros(n, dtype=bool)
    nailed[[2, 5]] = True
    return x, v, ends, ks, kd, rest, m, nailed


def dense_backward_euler(x, v, ends, ks, kd, rest, m, nailed, k_drag, g, h):
    """v1 from (M - h D - h^2 K) dv = h (f0 + h K v0), assembled densely (Baraff and Witkin's linearized implicit Euler)."""
    n = len(x)
    v = np.where(nailed[:, None], 0.0, v)  # nailed particles do not move
    a, b = ends[:, 0], ends[:, 1]
    l = x[a] - x[b]
    length = np.linalg.norm(l, axis=1)
    lh = l / length[:, None]
    outer = np.einsum("si,sj->sij", lh, lh)
    eye = np.eye(3)[None]
    c = np.clip(1.0 - rest / length, 0.0, None)
    Ks = -ks[:, None, None] * (outer + c[:, None, None] * (eye - outer))
    Ds = -kd[:, None, None] * outer
    zero = rest == 0.0
    Ks[zero] = -ks[zero, None, None] * eye
    Ds[zero] = -kd[zero, None, None] * eye
    K = np.zeros((n, 3, n, 3))
    D = np.zeros((n, 3, n, 3))
    for blocks, out in ((Ks, K), (Ds, D)):
        for (p, q), sign in (((a, a), 1), ((b, b), 1), ((a, b), -1), ((b, a), -1)):
            np.add.at(out, (p, slice(None), q), sign * blocks)
    K, D = K.reshape(3 * n, 3 * n), D.reshape(3 * n, 3 * n) - k_drag * np.eye(3 * n)
    f0 = spring_forces(x, v, ends, ks, kd, rest) + m[:, None] * g - k_drag * v
    A = np.diag(np.repeat(m, 3)) - h * D - h * h * K
    rhs = h * (f0.reshape(-1) + h * K @ v.reshape(-1))
    free = np.repeat(~nailed, 3)
    dv = np.zeros(3 * n)
    dv[free] = np.linalg.solve(A[np.ix_(free, free)], rhs[free])
    v1 = v + dv.reshape(n, 3)
    return x + h * v1, v1
