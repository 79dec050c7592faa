"""A vectorized NumPy right-hand side of a particle system: SciPy's peer input and a test oracle.

``NumpyRHS(system)(t, y)`` is ``system.deriv_eval`` written again in NumPy from the notes' force
laws (gravity, viscous drag, damped springs), with no Warp: it serves ``scipy.integrate`` in the
accuracy benchmark and, in the tests, checks ``deriv_eval``. ``y`` is one state [dim] or a batch
of states [dim, k] (SciPy's ``vectorized=True``, used by its finite-difference Jacobians).
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from ..forces import Drag, Gravity, Springs

__all__ = ["NumpyRHS"]


class NumpyRHS:
    """f(t, y) = [v, f/m] of ``system``'s particles in NumPy (float64), nailed rows zero.

    Supports systems whose forces are Gravity, Drag and Springs, without colliders; others raise
    SceneError naming the force.

    Attributes:
        calls: Number of right-hand sides evaluated (a batch of k states counts k).
    """

    def __init__(self, system):
        n = system.particle_count
        if system.colliders:
            raise SceneError("NumpyRHS: colliders are not supported")
        self.n = n
        self.dim = 6 * n
        free = ~system.nailed
        self._free = free[:, None, None].astype(np.float64)   # [n, 1, 1]
        masses = np.where(free, system.masses, 1.0)
        self._inv_m = (free / masses)[:, None, None]          # [n, 1, 1]
        self._g = np.zeros(3)
        self._drag = 0.0
        ends, ks, kd, rest = [], [], [], []
        for force in system.forces:
            if isinstance(force, Gravity):
                self._g = self._g + force.g
            elif isinstance(force, Drag):
                self._drag += force.k
            elif isinstance(force, Springs):
                ends.append(force.ends)
                ks.append(force.stiffness)
                kd.append(force.damping)
                rest.append(force.rest_length)
            else:
                raise SceneError(f"NumpyRHS: force {force.name!r} is not supported (gravity, drag, springs)")
        ends = np.concatenate(ends) if ends else np.zeros((0, 2), dtype=np.int64)
        self.ends = ends.astype(np.int64)
        self._a, self._b = self.ends[:, 0], self.ends[:, 1]
        self._ks = (np.concatenate(ks) if ks else np.zeros(0))[:, None, None]
        self._kd = (np.concatenate(kd) if kd else np.zeros(0))[:, None, None]
        self._rest = (np.concatenate(rest) if rest else np.zeros(0))[:, None, None]
        self._zero_rest = self._rest[:, 0, 0] == 0.0
        self._m_g = (system.masses * free)[:, None] * self._g  # gravity force on free particles [n, 3]
        self._index = np.concatenate([self._a, self._b])
        self._scatter = {}  # k -> the flat bincount index of the springs' force contributions
        self.calls = 0

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """[v, f/m] at state(s) ``y`` [dim] or [dim, k]; same shape out."""
        y = np.asarray(y, dtype=np.float64)
        batch = y.reshape(2, self.n, 3, -1)  # [x | v, particle, xyz, state]
        k = batch.shape[-1]
        self.calls += k
        x, v = batch[0], batch[1]
        f = self._m_g[:, :, None] - self._drag * v
        if len(self._a):
            f = f + self._spring_forces(x, v, k)
        out = np.empty_like(batch)
        out[0] = v * self._free
        out[1] = f * self._inv_m
        return out.reshape(y.shape)

    def _spring_forces(self, x, v, k):
        # Witkin: f_a = -[ks (|l| - r) + kd (ldot . lh)] lh, f_b = -f_a; rest 0: f_a = -ks l - kd ldot
        l = x[self._a] - x[self._b]        # [m, 3, k]
        ldot = v[self._a] - v[self._b]
        length = np.sqrt(np.einsum("mik,mik->mk", l, l))[:, None, :]
        lh = l / np.where(length > 1e-9, length, 1.0)
        fa = -(self._ks * (length - self._rest) + self._kd * np.einsum("mik,mik->mk", ldot, lh)[:, None, :]) * lh
        if self._zero_rest.any():
            z = self._zero_rest
            fa[z] = -self._ks[z] * l[z] - self._kd[z] * ldot[z]
        cols = 3 * k
        idx = self._scatter.get(k)
        if idx is None:
            idx = self._scatter[k] = (self._index[:, None] * cols + np.arange(cols)).reshape(-1)
        contributions = np.concatenate([fa, -fa]).reshape(-1)
        return np.bincount(idx, weights=contributions, minlength=self.n * cols).reshape(self.n, 3, k)

    def jac_sparsity(self):
        """The sparsity pattern of df/dy [dim, dim] as a SciPy CSR matrix (imports SciPy).

        dx_i/dt = v_i; dv_i/dt depends on x_j and v_j for j = i and i's spring neighbours (a full
        3 x 3 block each), and on v_i through drag.
        """
        from scipy import sparse

        n = self.n
        i = np.concatenate([np.arange(n), self._a, self._b])
        j = np.concatenate([np.arange(n), self._b, self._a])
        blocks = sparse.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
        blocks.data[:] = 1.0
        block3 = sparse.kron(blocks, np.ones((3, 3)), format="csr")
        free = sparse.diags(np.repeat(self._free[:, 0, 0], 3))  # nailed rows are zero
        dv = free @ block3
        eye = sparse.identity(3 * n, format="csr")
        pattern = sparse.bmat([[None, free @ eye], [dv, dv]], format="csr")
        pattern.data[:] = 1.0
        return pattern
