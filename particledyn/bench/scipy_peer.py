"""SciPy's ``solve_ivp`` methods as peers of the accuracy benchmark, on the NumPy right-hand side.

SciPy is optional (``pip install particledyn[compare]``): :func:`available` says whether it is
installed. A run steps SciPy's ``OdeSolver`` as ``solve_ivp`` does with ``t_eval`` (dense output at
the saved times), with a wall-time limit checked after every step.
"""

from __future__ import annotations

import time

import numpy as np

from .numpy_rhs import NumpyRHS

__all__ = ["available", "scipy_version", "run_peer", "PEER_METHODS"]

#: SciPy methods run on every problem, and on stiff ones only.
PEER_METHODS = {"all": ["RK45", "DOP853"], "stiff": ["Radau", "BDF"]}


def available() -> bool:
    """Whether SciPy can be imported."""
    try:
        import scipy.integrate  # noqa: F401
    except ImportError:
        return False
    return True


def scipy_version() -> str | None:
    try:
        import scipy
    except ImportError:
        return None
    return scipy.__version__


def run_peer(method: str, system, y0: np.ndarray, save_times: np.ndarray, *, rtol: float, atol: float,
             max_seconds: float) -> dict:
    """Integrates ``system`` (a float64 ParticleSystem) from y0 with SciPy's ``method``.

    Returns:
        dict with ``positions`` [saves, n, 3] at ``save_times``, ``wall_s``, ``cpu_s`` (process CPU
        time), ``evals`` (right-hand
        sides, a batch of k counts k, Jacobians by finite differences included), ``steps``,
        ``jac_evals``, ``lu`` and ``status`` ("ok", "timeout" or "failed: <message>").
    """
    from scipy import integrate

    rhs = NumpyRHS(system)
    options = dict(rtol=rtol, atol=atol)
    if method in PEER_METHODS["stiff"]:
        options.update(vectorized=True, jac_sparsity=rhs.jac_sparsity())
    n = system.particle_count
    out = np.full((len(save_times), n, 3), np.nan)
    t_end = float(save_times[-1])
    cpu = time.process_time()
    start = time.perf_counter()
    solver = getattr(integrate, method)(rhs, 0.0, np.asarray(y0, dtype=np.float64), t_end, **options)
    k, steps, status = 0, 0, "ok"
    while k < len(save_times):
        message = solver.step()
        steps += 1
        if solver.status == "failed":
            status = f"failed: {message}"
            break
        hit = save_times[k:][save_times[k:] <= solver.t + 1e-12 * t_end]
        if hit.size:  # as solve_ivp with t_eval: the dense output between steps, the state at a step's end
            if hit.size == 1 and abs(hit[0] - solver.t) <= 1e-12 * t_end:
                y = solver.y[:, None]
            else:
                y = solver.dense_output()(hit).reshape(-1, hit.size)
            out[k:k + hit.size] = y.T.reshape(hit.size, 2, n, 3)[:, 0]
            k += hit.size
        if time.perf_counter() - start > max_seconds and k < len(save_times):
            status = "timeout"
            break
    wall = time.perf_counter() - start
    return dict(positions=out, wall_s=wall, cpu_s=time.process_time() - cpu, evals=rhs.calls, steps=steps,
                jac_evals=getattr(solver, "njev", 0), lu=getattr(solver, "nlu", 0), status=status)
