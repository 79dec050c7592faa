"""Independent NumPy oracles: the notes' force laws written directly, no Warp."""

import numpy as np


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
