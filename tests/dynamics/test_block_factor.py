"""Back-substitution by blocks of six columns (:class:`uqcat.dynamics.kernels.BlockFactor`)."""

import numpy as np
import pytest
from scipy.linalg import cho_solve_banded
from scipy.linalg.lapack import dpbtrf

from uqcat.dynamics.kernels import BLOCK, BlockFactor, block_solve, envelope


def band_factor(A: np.ndarray, kd: int) -> np.ndarray:
    """LAPACK's upper band Cholesky factor of a dense SPD matrix of half bandwidth kd."""
    n = len(A)
    ab = np.zeros((kd + 1, n))
    for d in range(kd + 1):
        ab[kd - d, d:] = np.diagonal(A, d)
    c, info = dpbtrf(ab)
    assert info == 0
    return c


def random_envelope_matrix(n: int, kd: int, rng: np.random.Generator) -> np.ndarray:
    """SPD, each row reaching back a random distance of at most kd."""
    A = np.zeros((n, n))
    for i in range(n):
        w = min(int(rng.integers(0, kd + 1)), i)
        A[i, i - w:i] = rng.standard_normal(w)
    A = A + A.T
    return A + np.diag(np.abs(A).sum(axis=1) + 1.0)


@pytest.mark.parametrize(("n", "kd"),
                         [(1, 1), (5, 0), (7, 2), (50, 3), (101, 9), (97, 30), (600, 24)])
def test_solves_like_lapack(n, kd):
    rng = np.random.default_rng(n + kd)
    ab = band_factor(random_envelope_matrix(n, kd, rng), kd)
    b = rng.standard_normal((n, 3))
    F = BlockFactor.from_band(ab)
    for k in range(3):
        x = b[:, k].copy()
        block_solve(F, x)
        ref = cho_solve_banded((ab, False), b[:, k])
        assert np.max(np.abs(x - ref)) <= 1e-13 * np.max(np.abs(ref))


def test_blocks_follow_nodes_and_store_the_envelope():
    # a chain of six-coordinate nodes, each coupled with the node before: every block is a
    # node, and the forward rectangles hold exactly the envelope's numbers above the blocks
    rng = np.random.default_rng(3)
    nodes, B = 40, BLOCK
    n = nodes * B
    A = np.zeros((n, n))
    for k in range(nodes):
        lo = max(k - 1, 0) * B
        A[k * B:(k + 1) * B, lo:(k + 1) * B] = rng.standard_normal((B, (k + 1) * B - lo))
    A = A + A.T
    A += np.diag(np.abs(A).sum(axis=1) + 1.0)
    ab = band_factor(A, 2 * B - 1)
    F = BlockFactor.from_band(ab)
    assert np.array_equal(F.start, np.arange(0, n + 1, B))
    first, _ = envelope(ab)
    above_diagonal = int(np.sum(np.arange(n) - first))
    in_triangles = nodes * B * (B - 1) // 2
    assert F.fwd.size == above_diagonal - in_triangles
    assert F.bwd.size == F.fwd.size


def test_a_block_of_fewer_rows_where_the_envelope_changes():
    # columns whose envelopes start at different rows are not put in one block
    rng = np.random.default_rng(5)
    n = 13
    A = np.eye(n) * 10.0
    A[5, 0] = A[0, 5] = rng.standard_normal()
    A[9, 2] = A[2, 9] = rng.standard_normal()
    ab = band_factor(A, 7)
    F = BlockFactor.from_band(ab)
    sizes = np.diff(F.start)
    assert sizes.max() <= BLOCK and sizes.min() >= 1 and F.start[-1] == n
    first, _ = envelope(ab)
    for j0, j1 in zip(F.start[:-1], F.start[1:], strict=True):
        assert len(set(first[j0:j1])) == 1
    x = np.arange(n, dtype=float)
    block_solve(F, x)
    assert np.allclose(A @ x, np.arange(n), rtol=0, atol=1e-12)
