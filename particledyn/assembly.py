"""The implicit step's system matrix, assembled: A = km M + kx df/dx + kv df/dv as 3x3 blocks in a
``warp.sparse`` BSR matrix (kernels/assembly.py), with the nails' filter.

A multigrid preconditioner needs the matrix itself, not only its products: its coarse levels are
Galerkin products P^T A P. The system provides it through :meth:`ParticleSystem.system_matrix`
(Baraff & Witkin's extension of the solver interface, one more call), so a solver still never sees
the force objects. The pattern is fixed per topology: the diagonal block of every particle and one
block per pair of particles that a force couples (``Force.jacobian_couplings``), built once with
NumPy; each call refills the values in place:

1. ``assemble_rows``: A_ii = D_i + km m_i I, where D_i are the forces' diagonal blocks
   (``system.jacobian_diagonal``, the block-Jacobi preconditioner's own sums), the rest of the row 0;
2. each force's ``add_jacobian_offdiagonal`` (springs: A_ij -= J_s, kernels/assembly.py);
3. ``filter_rows``: the nails' filter S A S + (I - S) t I (a nailed particle's row and column keep
   only a multiple of the identity on the diagonal), so the matrix is definite on the whole space and
   the nailed unknowns decouple; the PCG's filtered product equals S A p on the free rows.

One thread per block row writes only that row, walking the row's elements in a fixed order: no float
atomics. With the CG's tolerance the matrix-free product and this matrix agree to rounding
(tests/test_assembly.py holds them equal on random vectors in float64).
"""

from __future__ import annotations

import weakref

import numpy as np
import warp as wp
import warp.sparse as sparse

from .kernels import assembly as kernels
from .kernels.modules import typed_launch
from .sorting import unique

__all__ = ["SystemMatrix", "system_matrix"]


class SystemMatrix:
    """The fixed-pattern BSR system matrix of a system's forces.

    Args:
        system: A built ParticleSystem whose forces with Jacobians all have couplings
            (:meth:`SystemMatrix.couplings` is not None).

    Attributes:
        matrix: The ``warp.sparse`` BsrMatrix, [particle_count x particle_count] blocks of
            ``precision.mat33``; its values are those of the last :meth:`fill`.
        diagonal: Index of each row's diagonal block in ``matrix.values``, shape [particle_count] int32.
        pairs: Every pair of particles coupled by a force, shape [k, 2] (NumPy), with duplicates.
    """

    def __init__(self, system):
        n, p, dev = system.particle_count, system.precision, system.device
        self.particle_count = n
        couplings = self.couplings(system)
        if couplings is None:
            raise ValueError("a force with a Jacobian does not provide its couplings")
        pairs = np.concatenate([np.asarray(c, dtype=np.int64).reshape(-1, 2) for c in couplings] or
                               [np.zeros((0, 2), dtype=np.int64)])
        self.pairs = pairs
        rows = np.concatenate([np.arange(n), pairs[:, 0], pairs[:, 1]])
        cols = np.concatenate([np.arange(n), pairs[:, 1], pairs[:, 0]])
        keys = unique(rows * n + cols)
        self._keys = keys
        rows, cols = keys // n, keys % n
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(rows, minlength=n), out=offsets[1:])
        self.matrix = sparse.bsr_from_triplets(
            n, n, wp.array(rows.astype(np.int32), dtype=wp.int32, device=dev),
            wp.array(cols.astype(np.int32), dtype=wp.int32, device=dev),
            wp.zeros(len(keys), dtype=p.mat33, device=dev), prune_numerical_zeros=False)
        got_offsets = self.matrix.offsets.numpy()[: n + 1]
        got_cols = self.matrix.columns.numpy()[: len(keys)]
        if not (np.array_equal(got_offsets, offsets) and np.array_equal(got_cols, cols)):
            raise RuntimeError("warp.sparse ordered the system matrix's blocks unexpectedly")
        self.offsets = self.matrix.offsets
        self.columns = self.matrix.columns
        self.diagonal = wp.array(self.block_index(np.arange(n), np.arange(n)), dtype=wp.int32, device=dev)
        self._d = wp.zeros(n, dtype=p.mat33, device=dev)
        self.nnz = len(keys)

    @staticmethod
    def couplings(system) -> list | None:
        """Each force's coupled particle pairs (``force.jacobian_couplings``), or None if a force with a
        Jacobian does not say."""
        out = []
        for force in system.forces:
            if force.has_jacobian:
                got = force.jacobian_couplings(system)
                if got is None:
                    return None
                out.append(got)
        return out

    def block_index(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Positions in ``matrix.values`` of the blocks (rows[k], cols[k]) (all in the pattern), int32."""
        keys = np.asarray(rows, dtype=np.int64) * self.particle_count + np.asarray(cols, dtype=np.int64)
        at = np.searchsorted(self._keys, keys)
        if keys.size and not np.array_equal(self._keys[np.minimum(at, len(self._keys) - 1)], keys):
            raise ValueError("a block outside the system matrix's pattern")
        return at.astype(np.int32)

    def fill(self, system, state: wp.array, kx: float, kv: float, km: float = 1.0):
        """Refills the values: A = km M + kx df/dx + kv df/dv at the phase-space ``state`` (the layout of
        ``get_state``), filtered by the nails; returns ``matrix``."""
        x, v = system.views(state)
        dev = system.device
        self._d.zero_()
        system.jacobian_diagonal(state, kx, kv, self._d)
        values = self.matrix.values
        typed_launch(kernels.assemble_rows, dim=self.particle_count,
                  inputs=[system.mass, self.offsets, self.diagonal, self._d, system.scalar(km)], outputs=[values],
                  device=dev)
        for force in system.forces:
            if force.has_jacobian:
                force.add_jacobian_offdiagonal(system, x, v, kx, kv, self)
        typed_launch(kernels.filter_rows, dim=self.particle_count,
                  inputs=[system.free, self.offsets, self.columns, self.diagonal], outputs=[values], device=dev)
        return self.matrix

    def to_scipy(self):
        """The matrix on the host as a ``scipy.sparse.bsr_matrix`` of 3x3 blocks, in float64."""
        import scipy.sparse

        n, k = self.particle_count, self.nnz
        return scipy.sparse.bsr_matrix(
            (self.matrix.values.numpy()[:k].astype(np.float64), self.columns.numpy()[:k], self.offsets.numpy()[: n + 1]),
            shape=(3 * n, 3 * n))


#: system -> its SystemMatrix (held while the system lives; the system's own state stays the system's).
_matrices: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def system_matrix(system, state: wp.array, kx: float, kv: float, km: float = 1.0):
    """The system's :class:`SystemMatrix` (made once per system), filled at ``state``; None if a force
    with a Jacobian has no couplings (the matrix cannot be assembled)."""
    got = _matrices.get(system)
    if got is None:
        if SystemMatrix.couplings(system) is None:
            return None
        got = _matrices[system] = SystemMatrix(system)
    got.fill(system, state, kx, kv, km)
    return got
