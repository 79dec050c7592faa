"""Stability limits of explicit solvers on the scene's oscillation and damping bounds.

The system reports bounds on its spectrum (``system.omega_max()``, ``system.damping_rate_max()``
and ``system.damping_floor()``); a solver turns them into its largest stable step with the
functions here. The model is the damped oscillator of each mode, x'' = -omega^2 x - c(omega) x',
with the modal damping of a Rayleigh-damped network, c(omega) = c + r omega^2 (c: viscous damping
per mass, drag and wind; r = kd/ks, the springs' damping per stiffness), and its eigenvalues
lambda = -c(omega)/2 +- sqrt(c(omega)^2/4 - omega^2) (the roots of lambda^2 + c(omega) lambda + omega^2 = 0).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InstabilityError

__all__ = ["rk_max_stable_dt", "symplectic_max_stable_dt", "refusal"]


def _mode_eigenvalues(omega_max: float, c: float, r: float) -> np.ndarray:
    """Eigenvalues of the modes omega in (0, omega_max] (a dense grid, denser near the top)."""
    omega = omega_max * np.concatenate([np.geomspace(1e-4, 1.0, 400), np.linspace(0.9, 1.0, 101)])
    a = 0.5 * (c + r * omega**2)
    root = np.sqrt((a**2 - omega**2).astype(complex))
    return np.concatenate([-a + root, -a - root])


def rk_max_stable_dt(coefficients, omega_max: float, damping_floor: tuple[float, float], damping_max: float) -> float:
    """The largest h with |R(h lambda)| <= 1 for every mode, for the stability polynomial
    R(z) = sum_k coefficients[k] z^k of an explicit Runge-Kutta method.

    Oscillating modes are checked with the least damping the scene guarantees (``damping_floor``:
    (c, r)); the fastest purely damped mode with ``damping_max`` (a Gershgorin bound on c(omega)).
    Returns 0 when no step is stable (an undamped spring under explicit Euler), or only steps
    below 1e-6 / |lambda|max, which resolve nothing (and where |R| - 1 drowns in rounding).
    """
    c, r = damping_floor
    lam = [np.array([-damping_max], dtype=complex)] if damping_max > 0.0 else []
    if omega_max > 0.0:
        lam.append(_mode_eigenvalues(omega_max, c, r))
    if not lam:
        return math.inf
    lam = np.concatenate(lam)
    poly = np.asarray(coefficients, dtype=float)[::-1]

    def stable(h: float) -> bool:
        return bool(np.all(np.abs(np.polyval(poly, h * lam)) <= 1.0 + 1e-15))

    scale = float(np.max(np.abs(lam)))
    hi = 8.0 / scale  # beyond every explicit Runge-Kutta method's region
    lo = hi
    while not stable(lo):
        lo *= 0.5
        if lo * scale < 1e-6:
            return 0.0
    for _ in range(60):  # the largest stable h, to ~1e-15 relative
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def symplectic_max_stable_dt(theta: float, omega_max: float, damping_max: float, damping_limit: float) -> float:
    """Symplectic Euler and Verlet: omega h < theta (2) undamped; with damping c on the top mode,
    (omega h / theta)^2 + c h / damping_limit < 1, i.e. omega h < theta (sqrt(1 + z^2) - z) with
    z = theta c / (2 damping_limit omega) (the damped oscillator's step map, its eigenvalues in the
    unit disc): symplectic Euler's h^2 omega^2 + 2 h c < 4 (z = zeta = c / (2 omega)); Verlet's
    h^2 omega^2 + 4 h c < 4 (z = 2 zeta: its acceleration at the predicted velocity halves its
    damping limit); and c h < damping_limit on a purely damped mode."""
    limits = [damping_limit / damping_max if damping_max > 0.0 else math.inf]
    if omega_max > 0.0:
        zeta = theta * damping_max / (2.0 * damping_limit * omega_max)
        limits.append(theta * (math.sqrt(1.0 + zeta * zeta) - zeta) / omega_max)
    return min(limits)


def refusal(name: str, dt: float, limit: float, omega_max: float, damping_max: float, able: list[str], *,
            step: int, time: float) -> InstabilityError:
    """The pre-flight check's refusal of a step ``dt`` [s] beyond solver ``name``'s estimated stability
    limit ``limit`` [s] (0: no dt is stable; ``able`` then names the solvers that can run the scene),
    on a scene with bounds ``omega_max`` [rad/s] and ``damping_max`` [1/s], at ``step`` and ``time`` [s]."""
    if limit == 0.0:
        why = (f"{name} is unstable at every dt on this scene (omega_max = {omega_max:.4g} rad/s with too "
               f"little damping); solvers that can run it: {', '.join(able)}")
    else:
        why = (f"dt = {dt:.4g} s is beyond {name}'s stability limit on this scene: omega_max = "
               f"{omega_max:.4g} rad/s, damping rate up to {damping_max:.4g} 1/s, largest stable dt "
               f"{limit:.4g} s; use dt <= {limit:.4g} s or a more stable solver")
    return InstabilityError(f"refused before the first step: {why} (or set system.check_stability = False "
                            f"to run anyway)", step=step, time=time, particle=-1)
