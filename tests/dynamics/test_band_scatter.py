"""The band of a submatrix gathered from its pattern (``uqcat.dynamics.banded.band_scatter``)."""

import numpy as np
import pytest
import scipy.sparse as sp

from uqcat.dynamics.banded import band_scatter


def _band_by_diagonals(a: sp.csr_matrix, keep: np.ndarray, kd: int) -> np.ndarray:
    sub = a[keep][:, keep]
    ab = np.zeros((kd + 1, len(keep)))
    for d in range(kd + 1):
        ab[kd - d, d:] = sub.diagonal(d)
    return ab


def test_the_gathered_band_is_the_submatrix_band_exactly():
    rng = np.random.default_rng(7)
    n, reach = 60, 5
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    pattern = (np.abs(i - j) <= reach) & (rng.random((n, n)) < 0.6)
    dense = np.where(pattern | pattern.T, rng.standard_normal((n, n)), 0.0)
    a = sp.csr_matrix(dense + dense.T)
    keep = np.flatnonzero(rng.random(n) < 0.8)  # some rows and columns fixed
    kd = reach
    src, dst = band_scatter(a, keep, kd)
    ab = np.zeros((kd + 1, len(keep)))
    ab.ravel()[dst] = a.data[src]
    np.testing.assert_array_equal(ab, _band_by_diagonals(a, keep, kd))
    # new values on the same pattern go through the same maps
    b = a.copy()
    b.data = rng.standard_normal(b.nnz)
    ab.ravel()[dst] = b.data[src]
    np.testing.assert_array_equal(ab, _band_by_diagonals(b, keep, kd))
    with pytest.raises(ValueError, match="wider than the half bandwidth 2"):
        band_scatter(a, keep, 2)
