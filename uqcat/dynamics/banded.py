"""Banded Cholesky factorisation of a sparse symmetric positive definite matrix.

The catenary's matrices are banded once the degrees of freedom are put in reverse
Cuthill-McKee order (the structure is long and thin). LAPACK's banded Cholesky
(``dpbtrf`` / ``dpbtrs``) then factorises in ``O(n kd^2)`` and back-substitutes in
``O(n kd)`` with almost no per-call overhead.

Measured (``benchmarks/dynamics_toy.py`` system: a 20-span two-wire catenary, 10,645 free
dofs, RCM half bandwidth 18, one BLAS thread): one back-substitution takes 0.19 ms with
``dpbtrs`` against 0.72 ms with ``scipy.sparse.linalg.splu`` (COLAMD) and 0.68 ms with
``splu`` on the RCM order (``permc_spec="NATURAL"``); the factorisation 4 ms against 7 ms.
The banded Cholesky is kept. With a multi-threaded OpenBLAS on busy cores both calls become
many times slower (a factorisation took seconds): run with ``OPENBLAS_NUM_THREADS=1``, as
parallel Monte Carlo workers should anyway.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.sparse.csgraph import reverse_cuthill_mckee


def rcm_permutation(pattern: sp.spmatrix) -> np.ndarray:
    """Reverse Cuthill-McKee order of a structurally symmetric sparse matrix.

    Returns ``perm`` (n,) such that ``A[perm][:, perm]`` has a small bandwidth.
    """
    return np.asarray(reverse_cuthill_mckee(sp.csr_matrix(pattern), symmetric_mode=True))


def half_bandwidth(A: sp.spmatrix) -> int:
    """Largest ``|i - j|`` over the stored nonzeros of ``A``."""
    coo = sp.coo_matrix(A)
    if coo.nnz == 0:
        return 0
    return int(np.max(np.abs(coo.row - coo.col)))


def band_scatter(A: sp.csr_matrix, keep: np.ndarray, kd: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the stored entries of ``A`` go in the upper band storage of ``A[keep][:, keep]``.

    For a matrix assembled again and again on one sparsity pattern (a tangent stiffness in
    Newton's method), the band of its submatrix is then one gather and one scatter,
    ``ab.ravel()[dst] = A.data[src]``, instead of a slice and ``kd + 1`` diagonals.

    Parameters
    ----------
    A : csr_matrix, shape (n, n)
        In canonical format (one stored entry per position); only its pattern is read.
    keep : ndarray of int, shape (m,)
        The rows and columns of the submatrix, increasing.
    kd : int
        The submatrix's half bandwidth.

    Returns
    -------
    src : ndarray of int
        Positions in ``A.data`` of the entries of the submatrix's upper triangle.
    dst : ndarray of int
        Their flat positions in the band, shape ``(kd + 1, m)`` (LAPACK's upper storage:
        entry ``(i, j)``, ``j >= i``, at ``[kd + i - j, j]``).

    Raises
    ------
    ValueError
        If ``A`` is not canonical or the submatrix is wider than ``kd``.
    """
    if not A.has_canonical_format:
        raise ValueError("band_scatter needs a canonical CSR matrix")
    local = np.full(A.shape[0], -1)
    local[keep] = np.arange(len(keep))
    i = local[np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))]
    j = local[A.indices]
    upper = (i >= 0) & (j >= i)
    if np.any(j[upper] - i[upper] > kd):
        raise ValueError(f"the submatrix is wider than the half bandwidth {kd}")
    src = np.flatnonzero(upper)
    return src, (kd + i[upper] - j[upper]) * len(keep) + j[upper]


class BandedCholesky:
    """Cholesky factor ``A = U^T U`` of an SPD matrix stored as LAPACK upper band.

    Parameters
    ----------
    A : sparse matrix, shape (n, n)
        Symmetric positive definite, already in a band-friendly order.

    Attributes
    ----------
    n, kd : int
        Order and half bandwidth.
    ab : ndarray, shape (kd + 1, n)
        The factor ``U`` in LAPACK's upper band storage, column-major
        (``ab[kd + i - j, j] = U[i, j]``), for the compiled kernels.
    dinv : ndarray, shape (n,)
        ``1 / diag(U)``.
    nbytes : int
        Memory of the stored factor.
    """

    def __init__(self, A: sp.spmatrix) -> None:
        A = sp.csr_matrix(A)
        n = A.shape[0]
        kd = half_bandwidth(A)
        ab = np.zeros((kd + 1, n), order="F")
        for d in range(kd + 1):
            # upper storage: ab[kd + i - j, j] = A[i, j] for i <= j
            ab[kd - d, d:] = A.diagonal(d)
        cb, info = lapack.dpbtrf(ab, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"matrix not positive definite (dpbtrf info={info})")
        self._cb = cb
        self._trs = lapack.dpbtrs
        self.n = n
        self.kd = kd
        self.ab = cb
        self.dinv = 1.0 / cb[kd]
        self.nbytes = cb.nbytes

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``A x = b`` for one right-hand side (n,) or several (n, k)."""
        x, info = self._trs(self._cb, b, lower=0)
        if info != 0:  # pragma: no cover - only for malformed input
            raise np.linalg.LinAlgError(f"dpbtrs info={info}")
        return x
