"""Compiled per-step kernels of the Offline/Online loop (numba).

The Online stage is a long sequence of small, memory-bound steps: a history product, one
banded back-substitution, a small piecewise-linear solve and a superposition of stored unit
responses. Written as numpy calls each step pays a Python round trip per operation and a
temporary per result; compiled, the whole loop runs without allocation and the history
product is fused with the forward substitution, block by block of rows. The history
operator itself is read as the mass matrix alone on the catenary's rows: with Rayleigh
damping its stiffness part is ``K_eff`` and ``M``
(:class:`uqcat.dynamics.coupled.TiedHistory`), and ``K_eff u_n`` is the previous step's
right-hand side with its forces, carried from step to step.

The kernels follow the arithmetic of the numpy version they replace (the same formulas and
the same active-set iteration), but not its summation order: the outputs agree with it to
rounding (a regression test pins them at 1e-10), and a run repeated gives the same bits.
No kernel uses ``fastmath``: the results do not depend on how the compiler vectorises.

The factor ``U`` of ``K_eff = U^T U`` comes from LAPACK's banded Cholesky (``dpbtrf``)
and is read by blocks of up to six columns (:class:`BlockFactor`: one ANCF node's
coordinates, each block's rectangle of the envelope and the inverse of its diagonal
triangle), in the Online loop and in the Offline responses. Hot loops index with unsigned
integers where they can: numba tests every signed index for wraparound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit


def envelope(ab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the columns and rows of a band Cholesky factor ``U`` hold their nonzeros.

    Column ``j`` of a Cholesky factor is zero above the first nonzero of the matrix's
    column ``j`` (no fill-in outside the envelope), and LAPACK's ``dpbtrf`` leaves exact
    zeros there.

    Parameters
    ----------
    ab : ndarray, shape (kd + 1, n)
        LAPACK's upper band storage of ``U``.

    Returns
    -------
    first : ndarray of int, shape (n,)
        The first row of column ``j`` inside the envelope.
    last : ndarray of int, shape (n,)
        The last column whose envelope reaches row ``i`` (``i`` itself at least).
    """
    kd1, n = ab.shape
    kd = kd1 - 1
    if kd == 0:  # a diagonal factor
        return np.arange(n, dtype=np.int64), np.arange(n, dtype=np.int64)
    nonzero = ab[:kd] != 0.0
    top = np.where(nonzero.any(axis=0), np.argmax(nonzero, axis=0), kd)
    first = np.maximum(np.arange(n) - (kd - top), 0).astype(np.int64)
    reach = np.full(n, -1, dtype=np.int64)
    np.maximum.at(reach, first, np.arange(n))
    last = np.maximum(np.maximum.accumulate(reach), np.arange(n))
    return first, last


BLOCK = 6
"""Rows of a whole block of :class:`BlockFactor`: the six coordinates of an ANCF cable node."""

_PACK = np.array([BLOCK * q - q * (q - 1) // 2 for q in range(BLOCK)], dtype=np.int64)


@dataclass(frozen=True)
class BlockFactor:
    """The Cholesky factor ``U`` of ``A = U^T U`` by blocks of columns, for the kernels.

    A back-substitution by blocks sums, for the rows of a block at once, the products with
    the part of the solution already known (a rectangle of ``U``: six independent sums, no
    chain of additions through a row) and then applies the inverse of the block's diagonal
    triangle (a small product instead of six dependent divisions). The blocks follow the
    envelope: a block is a run of up to six consecutive columns whose nonzeros start at the
    same row, which on a mesh of ANCF cable nodes are a node's six coordinates; its
    rectangles then hold the envelope's numbers and no zeros.

    Attributes
    ----------
    start : ndarray of int, shape (n_blocks + 1,)
        Block ``b`` holds the columns (and rows) ``J = start[b] .. start[b + 1] - 1``, six of
        them or fewer.
    lo : ndarray of int, shape (n_blocks,)
        Forward rectangle of block ``b``: rows ``lo[b] .. start[b] - 1`` of ``U[:, J]``.
    fptr : ndarray of int, shape (n_blocks + 1,)
    fwd : ndarray, shape (fptr[-1], 6)
        ``fwd[fptr[b] + k, t] = U[lo[b] + k, start[b] + t]`` (zero for ``t`` past the block).
    hi : ndarray of int, shape (n_blocks,)
        Backward rectangle of block ``b``: columns ``start[b + 1] .. hi[b] - 1`` of
        ``U[J, :]``.
    bptr : ndarray of int, shape (n_blocks + 1,)
    bwd : ndarray, shape (bptr[-1], 6)
        ``bwd[bptr[b] + k, t] = U[start[b] + t, start[b + 1] + k]``.
    inv : ndarray, shape (n_blocks, 21)
        ``U[J, J]^{-1}`` (upper triangular, padded to 6 x 6 with zeros), its upper triangle
        packed by rows: ``(q, t)``, ``q <= t``, at ``_PACK[q] + t - q``.
    """

    start: np.ndarray
    lo: np.ndarray
    fptr: np.ndarray
    fwd: np.ndarray
    hi: np.ndarray
    bptr: np.ndarray
    bwd: np.ndarray
    inv: np.ndarray

    @classmethod
    def from_band(cls, ab: np.ndarray) -> BlockFactor:
        """From LAPACK's upper band storage ``ab`` (kd + 1, n) of ``U``."""
        kd1, n = ab.shape
        kd = kd1 - 1
        B = BLOCK
        first, last = envelope(ab)
        # runs of columns with the same first nonzero, cut into blocks of six or fewer
        run = np.cumsum(np.r_[True, first[1:] != first[:-1]]) - 1
        run_start = np.searchsorted(run, np.arange(run[-1] + 1))
        rank = np.arange(n) - run_start[run]
        new = (rank % B) == 0
        start = np.r_[np.nonzero(new)[0], n].astype(np.int64)
        nb = len(start) - 1
        j0, j1 = start[:-1], start[1:]
        lo = np.minimum(np.minimum.reduceat(first, j0), j0)
        hi = np.maximum(np.maximum.reduceat(last, j0) + 1, j1)

        def entries(rows: np.ndarray, cols: np.ndarray, size: np.ndarray) -> np.ndarray:
            # U[rows, cols]; zero outside the band, below the diagonal and past a block
            rows, cols = np.broadcast_arrays(rows, cols)
            ok = (cols >= rows) & (cols - rows <= kd) & size
            out = np.zeros(rows.shape)
            out[ok] = ab[kd + rows[ok] - cols[ok], cols[ok]]
            return out

        def rectangle(begin: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray]:
            # each block's rows (or columns) begin .. stop - 1, stacked: their pointers,
            # their block and their index
            counts = stop - begin
            ptr = np.zeros(nb + 1, dtype=np.int64)
            np.cumsum(counts, out=ptr[1:])
            which = np.repeat(np.arange(nb), counts)
            other = np.repeat(begin - ptr[:-1], counts) + np.arange(ptr[-1])
            return ptr, which, other

        t = np.arange(B)
        fptr, which, rows = rectangle(lo, j0)
        inside = t < (j1 - j0)[which][:, None]
        fwd = entries(rows[:, None], j0[which][:, None] + t, inside)
        bptr, which, cols = rectangle(j1, hi)
        inside = t < (j1 - j0)[which][:, None]
        bwd = entries(j0[which][:, None] + t, cols[:, None], inside)
        # the diagonal triangles, padded with the identity, and their inverses
        idx = j0[:, None] + t
        inside = t < (j1 - j0)[:, None]
        tri = entries(idx[:, :, None], idx[:, None, :], inside[:, :, None] & inside[:, None, :])
        bi, si = np.nonzero(~inside)
        tri[bi, si, si] = 1.0
        inv = np.linalg.inv(tri)
        inv[~(inside[:, :, None] & inside[:, None, :])] = 0.0
        q, r = np.triu_indices(B)
        return cls(start, lo, fptr, fwd, hi, bptr, bwd, np.ascontiguousarray(inv[:, q, r]))

    @property
    def nbytes(self) -> int:
        """Memory of the stored arrays [bytes]."""
        return sum(a.nbytes for a in (self.start, self.lo, self.fptr, self.fwd, self.hi,
                                      self.bptr, self.bwd, self.inv))


@njit(cache=True, nogil=True, inline="always")
def _reduced_rhs(rect: np.ndarray, p0: int, first: int, stop: int, v: np.ndarray, j0: int
                 ) -> tuple[float, float, float, float, float, float]:
    """``v[J] - a`` for a block of six rows ``J = j0 ..``, ``a = sum_k rect[p0 + k] v[first + k]``.

    The block's rectangle (rows ``p0 ..`` of ``rect``, six numbers each) against the
    solution's rows ``first .. stop - 1``, in six independent sums.
    """
    # unsigned indices: numba tests a signed one for wraparound at every load
    p = np.uint64(p0)
    a0 = a1 = a2 = a3 = a4 = a5 = 0.0
    for i in range(np.uint64(first), np.uint64(stop)):
        vi = v[i]
        a0 += rect[p, 0] * vi
        a1 += rect[p, 1] * vi
        a2 += rect[p, 2] * vi
        a3 += rect[p, 3] * vi
        a4 += rect[p, 4] * vi
        a5 += rect[p, 5] * vi
        p += np.uint64(1)
    return (v[j0] - a0, v[j0 + 1] - a1, v[j0 + 2] - a2, v[j0 + 3] - a3, v[j0 + 4] - a4,
            v[j0 + 5] - a5)


@njit(cache=True, nogil=True, inline="always")
def _forward_block(start: np.ndarray, lo: np.ndarray, fptr: np.ndarray, fwd: np.ndarray,
                   inv: np.ndarray, y: np.ndarray, b: int) -> None:
    """Rows ``J`` of a block ``b`` of six of ``U^T y = c``, in place.

    ``y[J]`` holds ``c[J]`` on entry, ``y`` before ``J`` the solution's rows.
    """
    j0 = start[b]
    c0, c1, c2, c3, c4, c5 = _reduced_rhs(fwd, fptr[b], lo[b], j0, y, j0)
    # y[J] = U[J, J]^{-T} (c[J] - a), the inverse packed by rows (see BlockFactor.inv)
    y[j0] = inv[b, 0] * c0
    y[j0 + 1] = inv[b, 1] * c0 + inv[b, 6] * c1
    y[j0 + 2] = inv[b, 2] * c0 + inv[b, 7] * c1 + inv[b, 11] * c2
    y[j0 + 3] = inv[b, 3] * c0 + inv[b, 8] * c1 + inv[b, 12] * c2 + inv[b, 15] * c3
    y[j0 + 4] = (inv[b, 4] * c0 + inv[b, 9] * c1 + inv[b, 13] * c2 + inv[b, 16] * c3
                 + inv[b, 18] * c4)
    y[j0 + 5] = (inv[b, 5] * c0 + inv[b, 10] * c1 + inv[b, 14] * c2 + inv[b, 17] * c3
                 + inv[b, 19] * c4 + inv[b, 20] * c5)


@njit(cache=True, nogil=True)
def _forward_small(start: np.ndarray, lo: np.ndarray, fptr: np.ndarray, fwd: np.ndarray,
                   inv: np.ndarray, y: np.ndarray, b: int) -> None:
    """:func:`_forward_block` for a block of fewer than six rows."""
    j0 = start[b]
    m = start[b + 1] - j0
    for t in range(m):
        s = 0.0
        for k in range(j0 - lo[b]):
            s += fwd[fptr[b] + k, t] * y[lo[b] + k]
        y[j0 + t] -= s
    for t in range(m - 1, -1, -1):
        s = 0.0
        for q in range(t + 1):
            s += inv[b, _PACK[q] + t - q] * y[j0 + q]
        y[j0 + t] = s


@njit(cache=True, nogil=True, inline="always")
def _backward_block(start: np.ndarray, hi: np.ndarray, bptr: np.ndarray, bwd: np.ndarray,
                    inv: np.ndarray, x: np.ndarray, b: int) -> None:
    """Rows ``J`` of a block ``b`` of six of ``U x = c``, in place.

    ``x[J]`` holds ``c[J]`` on entry, ``x`` after ``J`` the solution's rows.
    """
    j0 = start[b]
    c0, c1, c2, c3, c4, c5 = _reduced_rhs(bwd, bptr[b], j0 + BLOCK, hi[b], x, j0)
    # x[J] = U[J, J]^{-1} (c[J] - a)
    x[j0] = (inv[b, 5] * c5 + inv[b, 4] * c4 + inv[b, 3] * c3 + inv[b, 2] * c2
             + inv[b, 1] * c1 + inv[b, 0] * c0)
    x[j0 + 1] = (inv[b, 10] * c5 + inv[b, 9] * c4 + inv[b, 8] * c3 + inv[b, 7] * c2
                 + inv[b, 6] * c1)
    x[j0 + 2] = inv[b, 14] * c5 + inv[b, 13] * c4 + inv[b, 12] * c3 + inv[b, 11] * c2
    x[j0 + 3] = inv[b, 17] * c5 + inv[b, 16] * c4 + inv[b, 15] * c3
    x[j0 + 4] = inv[b, 19] * c5 + inv[b, 18] * c4
    x[j0 + 5] = inv[b, 20] * c5


@njit(cache=True, nogil=True)
def _backward_small(start: np.ndarray, hi: np.ndarray, bptr: np.ndarray, bwd: np.ndarray,
                    inv: np.ndarray, x: np.ndarray, b: int) -> None:
    """:func:`_backward_block` for a block of fewer than six rows."""
    j0 = start[b]
    j1 = start[b + 1]
    m = j1 - j0
    for t in range(m):
        s = 0.0
        for k in range(hi[b] - j1):
            s += bwd[bptr[b] + k, t] * x[j1 + k]
        x[j0 + t] -= s
    for t in range(m):
        s = 0.0
        for q in range(m - 1, t - 1, -1):
            s += inv[b, _PACK[t] + q - t] * x[j0 + q]
        x[j0 + t] = s


@njit(cache=True, nogil=True)
def block_forward(start: np.ndarray, lo: np.ndarray, fptr: np.ndarray, fwd: np.ndarray,
                  inv: np.ndarray, b: np.ndarray) -> None:
    """Solve ``U^T y = b`` in place (``b`` becomes ``y``), block by block."""
    for k in range(lo.shape[0]):
        # (the dispatch here, not inside the inlined block: measured twice as fast)
        if start[k + 1] - start[k] == BLOCK:
            _forward_block(start, lo, fptr, fwd, inv, b, k)
        else:
            _forward_small(start, lo, fptr, fwd, inv, b, k)


@njit(cache=True, nogil=True)
def block_backward(start: np.ndarray, hi: np.ndarray, bptr: np.ndarray, bwd: np.ndarray,
                   inv: np.ndarray, y: np.ndarray) -> None:
    """Solve ``U x = y`` in place (``y`` becomes ``x``), block by block from the last."""
    for k in range(hi.shape[0] - 1, -1, -1):
        if start[k + 1] - start[k] == BLOCK:
            _backward_block(start, hi, bptr, bwd, inv, y, k)
        else:
            _backward_small(start, hi, bptr, bwd, inv, y, k)


def block_solve(factor: BlockFactor, b: np.ndarray) -> None:
    """Solve ``U^T U x = b`` in place."""
    block_forward(factor.start, factor.lo, factor.fptr, factor.fwd, factor.inv, b)
    block_backward(factor.start, factor.hi, factor.bptr, factor.bwd, factor.inv, b)


@njit(cache=True, nogil=True)
def local_responses(
    start: np.ndarray,
    lo: np.ndarray,
    fptr: np.ndarray,
    fwd: np.ndarray,
    hi: np.ndarray,
    bptr: np.ndarray,
    bwd: np.ndarray,
    inv: np.ndarray,
    kd: int,
    load_ptr: np.ndarray,
    load_idx: np.ndarray,
    load_val: np.ndarray,
    rtol: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Responses ``x_c = (U^T U)^{-1} b_c`` to local loads, each solved where it reaches.

    ``start .. inv`` are the arrays of ``U``'s :class:`BlockFactor`, ``kd`` its half
    bandwidth. Load ``c`` has the entries ``load_val[p]`` at ``load_idx[p]`` for
    ``load_ptr[c] <= p < load_ptr[c + 1]``. The forward pass starts at the block of its
    first entry (``U^T`` is lower triangular: nothing before it moves) and stops after the
    block in which ``2 kd + 2`` rows past its last entry are below ``1e-4 rtol`` of the
    peak; the backward pass starts there and stops in the same way below the first entry.
    What the truncation leaves out is below ``1e-4 rtol`` of the peak and decays beyond;
    ``rtol = 0`` solves over the whole range. Of each response the contiguous window of
    entries above ``rtol`` times its peak is kept.

    Returns
    -------
    lo, hi, off : ndarray of int, shape (n_loads,)
        Response ``c`` is ``vals[off[c] : off[c] + hi[c] - lo[c]]`` on rows ``lo[c] :
        hi[c]``.
    vals : ndarray
    """
    n = start[-1]
    nb = start.shape[0] - 1
    block_of = np.empty(n, dtype=np.int64)
    for k in range(nb):
        for j in range(start[k], start[k + 1]):
            block_of[j] = k
    n_loads = load_ptr.shape[0] - 1
    quiet_rows = 2 * kd + 2
    tau = 1e-4 * rtol
    work = np.zeros(n)
    r_lo = np.zeros(n_loads, dtype=np.int64)
    r_hi = np.zeros(n_loads, dtype=np.int64)
    off = np.zeros(n_loads, dtype=np.int64)
    vals = np.empty(max(16, 256 * n_loads))
    used = 0
    for c in range(n_loads):
        a = n
        b = -1
        for p in range(load_ptr[c], load_ptr[c + 1]):
            i = load_idx[p]
            work[i] += load_val[p]
            a = min(a, i)
            b = max(b, i)
        if b < 0:
            off[c] = used
            continue
        # forward: U^T y = b from the block of row a
        peak = 0.0
        quiet = 0
        k = block_of[a]
        while k < nb:
            if start[k + 1] - start[k] == BLOCK:
                _forward_block(start, lo, fptr, fwd, inv, work, k)
            else:
                _forward_small(start, lo, fptr, fwd, inv, work, k)
            for j in range(start[k], start[k + 1]):
                v = abs(work[j])
                peak = max(peak, v)
                quiet = quiet + 1 if (j > b and v <= tau * peak) else 0
            k += 1
            if tau > 0.0 and quiet >= quiet_rows:
                break
        end = start[k]
        # backward: U x = y from the last block solved (rows at or past end are zero)
        peak = 0.0
        quiet = 0
        first = end
        for kk in range(k - 1, -1, -1):
            if start[kk + 1] - start[kk] == BLOCK:
                _backward_block(start, hi, bptr, bwd, inv, work, kk)
            else:
                _backward_small(start, hi, bptr, bwd, inv, work, kk)
            for i in range(start[kk + 1] - 1, start[kk] - 1, -1):
                v = abs(work[i])
                peak = max(peak, v)
                quiet = quiet + 1 if (i < a and v <= tau * peak) else 0
            first = start[kk]
            if tau > 0.0 and quiet >= quiet_rows:
                break
        # keep the window above rtol of the peak, then clear the work vector
        w0 = end
        w1 = first
        limit = rtol * peak
        for i in range(first, end):
            if abs(work[i]) > limit:
                w0 = min(w0, i)
                w1 = i + 1
        if w1 < w0:
            w0 = w1 = first
        m = w1 - w0
        if used + m > vals.shape[0]:
            grown = np.empty(max(2 * vals.shape[0], used + m))
            grown[:used] = vals[:used]
            vals = grown
        for i in range(w0, w1):
            vals[used + i - w0] = work[i]
        r_lo[c] = w0
        r_hi[c] = w1
        off[c] = used
        used += m
        for i in range(first, end):
            work[i] = 0.0
    return r_lo, r_hi, off, vals[:used].copy()


def csr_arrays(A: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(indptr, indices, data)`` of a sparse matrix, with 32-bit column indices.

    Fewer bytes to read per product than scipy's 64-bit indices on large patterns.
    """
    A = sp.csr_matrix(A)
    A.sort_indices()
    return A.indptr.astype(np.int64), A.indices.astype(np.int32), A.data


@njit(cache=True, nogil=True, inline="always")
def _advance(u_old: np.ndarray, v_old: np.ndarray, u: np.ndarray, two_dt: float, q: int
             ) -> None:
    """Newmark's advance of dof ``q``: ``v = (2 / dt) (u' - u) - v``, then ``u = u'``."""
    k = np.uint64(q)
    v_old[k] = (u[k] - u_old[k]) * two_dt - v_old[k]
    u_old[k] = u[k]


@njit(cache=True, nogil=True)
def history_forward(
    m_ptr: np.ndarray,
    m_ind: np.ndarray,
    m_val: np.ndarray,
    t_ptr: np.ndarray,
    t_ind: np.ndarray,
    t_val: np.ndarray,
    tie_keff: float,
    tie_mass: float,
    dt: float,
    reach: int,
    advance: bool,
    state: np.ndarray,
    r: np.ndarray,
    extra: np.ndarray,
    start: np.ndarray,
    lo: np.ndarray,
    fptr: np.ndarray,
    fwd: np.ndarray,
    inv: np.ndarray,
    u: np.ndarray,
) -> None:
    """One step's history with one mass product, fused with the forward pass.

    On entry ``u`` holds the displacements the last step ended with and ``state = [u; v]``
    those of the step before; with ``advance``, Newmark's advance to the last step is done
    here, ``reach`` rows ahead of the history row that needs it (``reach``: the farthest
    column of a row of ``M`` from its diagonal), so that no separate pass over the vectors
    is needed; without it ``state`` is already the last step's. On return ``state`` is the
    last step's, ``u`` holds ``y = U^{-T} (H [u; v] + extra)`` and ``r`` this step's
    right-hand side ``H [u; v] + extra``.

    On the catenary's rows (Rayleigh damping) the history operator is
    ``H = [tie_keff K_eff + tie_mass M, (4 / dt) M]``
    (:class:`~uqcat.dynamics.coupled.TiedHistory`), and ``K_eff u`` is ``r`` on entry (the
    last step's right-hand side with its forces), so a row costs the ``M`` row (6 entries on
    the benchmark) instead of the 24 of ``H``; the pantograph's rows (from ``n_cat`` on)
    are ``H``'s own, CSR ``t_*``. ``m_*`` are the CSR arrays of ``M``'s catenary rows.
    ``start, lo, fptr, fwd, inv`` are the forward arrays of ``K_eff``'s :class:`BlockFactor`:
    the right-hand side of a block's rows is formed, then the block is solved.
    """
    N = u.shape[0]
    n_cat = m_ptr.shape[0] - 1
    two_dt = 2.0 / dt
    a2 = 2.0 * two_dt
    # the state as two views, indexed below with unsigned integers: numba tests a signed
    # index for wraparound at every load
    u_old = state[:N]
    v_old = state[N:]
    ahead = 0 if advance else N
    for b in range(lo.shape[0]):
        j0 = start[b]
        j1 = start[b + 1]
        # the pantograph's rows read any dof: the advance is done before them
        stop = N if j1 > n_cat else min(j1 + reach, N)
        while ahead < stop:
            _advance(u_old, v_old, u, two_dt, ahead)
            ahead += 1
        for j in range(j0, j1):
            if j < n_cat:
                su = 0.0
                sv = 0.0
                for p in range(np.uint64(m_ptr[j]), np.uint64(m_ptr[j + 1])):
                    q = np.uint64(m_ind[p])
                    su += m_val[p] * u_old[q]
                    sv += m_val[p] * v_old[q]
                rj = tie_keff * r[j] + tie_mass * su + a2 * sv + extra[j]
            else:
                rj = 0.0
                for p in range(t_ptr[j - n_cat], t_ptr[j - n_cat + 1]):
                    rj += t_val[p] * state[t_ind[p]]
                rj += extra[j]
            r[j] = rj
            u[j] = rj
        if j1 - j0 == BLOCK:
            _forward_block(start, lo, fptr, fwd, inv, u, b)
        else:
            _forward_small(start, lo, fptr, fwd, inv, u, b)
    while ahead < N:
        _advance(u_old, v_old, u, two_dt, ahead)
        ahead += 1


def mass_reach(m_ptr: np.ndarray, m_ind: np.ndarray) -> int:
    """The farthest column of a row of CSR ``M`` from its diagonal (:func:`history_forward`)."""
    rows = np.repeat(np.arange(len(m_ptr) - 1), np.diff(m_ptr))
    return int(np.max(np.abs(m_ind - rows), initial=0))


@njit(cache=True, nogil=True)
def small_solve(A: np.ndarray, b: np.ndarray, n: int) -> None:
    """Solve ``A[:n, :n] x = b[:n]`` in place, ``x`` into ``b``.

    Gaussian elimination with partial pivoting; ``A`` is overwritten. No allocation: the
    active-set solves of the Online loops call it at every step.
    """
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        for i in range(k + 1, n):
            m = A[i, k] / A[k, k]
            if m != 0.0:
                for j in range(k, n):
                    A[i, j] -= m * A[k, j]
                b[i] -= m * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= A[k, j] * b[j]
        b[k] = acc / A[k, k]


@njit(cache=True, nogil=True)
def solve_active_set(
    y_h: np.ndarray,
    GT: np.ndarray,
    s: np.ndarray,
    ks: np.ndarray,
    sigma: np.ndarray,
    act: np.ndarray,
    f: np.ndarray,
    y: np.ndarray,
    idx: np.ndarray,
    A: np.ndarray,
    rhs: np.ndarray,
    max_block_iter: int,
    max_iter: int,
) -> int:
    """Compiled twin of :func:`uqcat.dynamics.lcp.solve_active_set`, without allocation.

    Solves ``f = kappa max(0, sigma (y_h - s G f))`` exactly for the forces ``f`` (m,) [N].
    ``GT`` (m, m) is the transpose of the compliance ``G`` (the response to force ``i`` is
    row ``i``, read contiguously), ``s``, ``sigma`` (m,) the law of
    :meth:`uqcat.dynamics.coupled.CoupledModel.law` and ``ks = kappa * sigma``. ``act``
    (bool, m) holds the initial guess and, on return, the active set; ``f`` and ``y`` (m,)
    receive the forces and the observations; ``idx`` (int, m), ``A`` (m, m) and ``rhs`` (m,)
    are work arrays. Whole-set updates for the first ``max_block_iter`` iterations, then one
    change at a time. Returns the number of linear solves, or ``-1`` when no consistent
    active set was found in ``max_iter``.
    """
    m = y_h.shape[0]
    for n_iter in range(1, max_iter + 1):
        na = 0
        for i in range(m):
            f[i] = 0.0
            if act[i]:
                idx[na] = i
                na += 1
        if na == 1:
            i = idx[0]
            f[i] = ks[i] * y_h[i] / (1.0 + ks[i] * s[i] * GT[i, i])
            fi = f[i]
            for r in range(m):
                y[r] = y_h[r] - s[r] * (GT[i, r] * fi)
        elif na > 1:
            for a in range(na):
                ia = idx[a]
                for b in range(na):
                    A[a, b] = ks[ia] * s[ia] * GT[idx[b], ia]
                A[a, a] += 1.0
                rhs[a] = ks[ia] * y_h[ia]
            small_solve(A, rhs, na)
            for a in range(na):
                f[idx[a]] = rhs[a]
            for r in range(m):
                y[r] = 0.0
            for a in range(na):
                ia = idx[a]
                ra = rhs[a]
                for r in range(m):
                    y[r] += GT[ia, r] * ra
            for r in range(m):
                y[r] = y_h[r] - s[r] * y[r]
        else:
            for r in range(m):
                y[r] = y_h[r]
        first_wrong = -1
        n_wrong = 0
        for i in range(m):
            new = sigma[i] * y[i] > 0.0
            if new != act[i]:
                if first_wrong < 0:
                    first_wrong = i
                n_wrong += 1
        if n_wrong == 0:
            return n_iter
        if n_iter <= max_block_iter:
            for i in range(m):
                act[i] = sigma[i] * y[i] > 0.0
        else:
            act[first_wrong] = not act[first_wrong]
    return -1


@njit(cache=True, nogil=True)
def online_loop(
    m_ptr: np.ndarray,
    m_ind: np.ndarray,
    m_val: np.ndarray,
    t_ptr: np.ndarray,
    t_ind: np.ndarray,
    t_val: np.ndarray,
    tie_keff: float,
    tie_mass: float,
    reach: int,
    u_start: np.ndarray,
    u_lo: np.ndarray,
    u_fptr: np.ndarray,
    u_fwd: np.ndarray,
    u_hi: np.ndarray,
    u_bptr: np.ndarray,
    u_bwd: np.ndarray,
    u_inv: np.ndarray,
    base: np.ndarray,
    i_head: int,
    n_cat: int,
    dt: float,
    widx: np.ndarray,
    w: np.ndarray,
    gap: np.ndarray,
    compliance: np.ndarray,
    GT: np.ndarray,
    contact_dropper: np.ndarray,
    slot: np.ndarray,
    b_index: np.ndarray,
    b_coef: np.ndarray,
    dropper_k: np.ndarray,
    dropper_n0: np.ndarray,
    s: np.ndarray,
    ks: np.ndarray,
    sigma: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    off: np.ndarray,
    vals: np.ndarray,
    wire_cols: np.ndarray,
    head_col: int,
    dropper_cols: np.ndarray,
    sa_index: np.ndarray,
    sa_mask: np.ndarray,
    state: np.ndarray,
    r: np.ndarray,
    f: np.ndarray,
    act: np.ndarray,
    out_force: np.ndarray,
    out_z: np.ndarray,
    out_sa: np.ndarray,
    out_slack: np.ndarray,
) -> tuple[int, int]:
    """Steps ``1 .. n_steps`` of the Online stage (see :mod:`uqcat.dynamics.offline_online`).

    Parameters
    ----------
    m_ptr, m_ind, m_val, t_ptr, t_ind, t_val, tie_keff, tie_mass, reach : ndarray, float, int
        The history operator ``H = [K_eff - 2 K, (4 / dt) M]`` (N, 2N) as one mass product
        on the catenary's rows and ``H``'s own pantograph rows (:func:`history_forward`,
        :class:`~uqcat.dynamics.coupled.TiedHistory`).
    u_start, u_lo, u_fptr, u_fwd, u_hi, u_bptr, u_bwd, u_inv : ndarray
        ``K_eff``'s Cholesky factor (the arrays of a :class:`BlockFactor`).
    base : ndarray, shape (N,)
        The constant part of ``F_{n+1} + F_n``: ``2 F_up`` on ``z1`` and the slack offset.
    i_head, n_cat : int
        Index of the head and number of catenary dofs (``z1, z2, z3`` follow).
    dt : float
        Time step [s].
    widx, w, gap : ndarray, shapes (n_steps + 1, 4), (n_steps + 1, 4), (n_steps + 1,)
        Contact schedule.
    compliance : ndarray, shape (n_steps + 1,)
    GT : ndarray, shape (1 + n_d, 1 + n_d)
        Compliance of the force directions, transposed (:func:`solve_active_set`); the
        dropper block is set, the contact row and column are written at each step.
    contact_dropper, slot : ndarray, shapes (n_visited, 4, n_d) and (n_steps + 1,)
    b_index, b_coef : ndarray, shape (n_d, 6)
    dropper_k, dropper_n0 : ndarray, shape (n_d,)
    s, ks, sigma : ndarray, shape (1 + n_d,)
        Force laws (``ks = kappa * sigma``).
    lo, hi, off, vals : ndarray
        The response bank.
    wire_cols : ndarray of int, shape (n_steps + 1, 4)
    head_col : int
    dropper_cols : ndarray of int, shape (n_d,)
    sa_index : ndarray of int; sa_mask : ndarray of bool, shape (n_sa,)
    state : ndarray, shape (2 N,)
        ``[u; v]`` at step 0 on entry, at the last step on return.
    r : ndarray, shape (N,)
        ``K_eff u`` at step 0 on entry, at the last step on return.
    f : ndarray, shape (1 + n_d,)
        Forces of step 0 on entry, of the last step on return.
    act : ndarray of bool, shape (1 + n_d,)
        Active set of step 0 on entry.
    out_force, out_z, out_sa, out_slack : ndarray
        Recorded per step (row 0 is left as it is).

    Returns
    -------
    n_iterations : int
        Active-set solves.
    failed_step : int
        ``0``, or the step whose active-set iteration did not converge.
    """
    N = base.shape[0]
    n_steps = gap.shape[0] - 1
    nd = dropper_k.shape[0]
    m = 1 + nd
    extra = base.copy()
    u = state[:N].copy()
    y_h = np.empty(m)
    y = np.empty(m)
    idx = np.empty(m, dtype=np.int64)  # the active-set solve's work arrays
    A = np.empty((m, m))
    rhs = np.empty(m)
    touched = np.empty(5 + 6 * nd, dtype=np.int64)
    h_lo, h_hi, h_off = lo[head_col], hi[head_col], off[head_col]
    two_dt = 2.0 / dt
    n_it = 0
    for k in range(1, n_steps + 1):
        # F_n: the previous step's contact and dropper forces join the constant part
        nt = 0
        lam = f[0]
        if lam != 0.0:
            for a in range(4):
                i = widx[k - 1, a]
                extra[i] += lam * w[k - 1, a]
                touched[nt] = i
                nt += 1
            extra[i_head] -= lam
            touched[nt] = i_head
            nt += 1
        for j in range(nd):
            fj = f[1 + j]
            if fj != 0.0:
                for c in range(6):
                    i = b_index[j, c]
                    extra[i] += fj * b_coef[j, c]
                    touched[nt] = i
                    nt += 1
        # the history part K_eff^{-1} (H [u_n; v_n] + F_{n+1} + F_n)
        history_forward(m_ptr, m_ind, m_val, t_ptr, t_ind, t_val, tie_keff, tie_mass, dt,
                        reach, k > 1, state, r, extra, u_start, u_lo, u_fptr, u_fwd,
                        u_inv, u)
        block_backward(u_start, u_hi, u_bptr, u_bwd, u_inv, u)
        for t in range(nt):
            extra[touched[t]] = base[touched[t]]
        # observe: penetration and the droppers' linear forces
        acc = 0.0
        for a in range(4):
            acc += w[k, a] * u[widx[k, a]]
        y_h[0] = u[i_head] - gap[k] - acc
        for j in range(nd):
            acc = 0.0
            for c in range(6):
                acc += b_coef[j, c] * u[b_index[j, c]]
            y_h[1 + j] = dropper_n0[j] - dropper_k[j] * acc
        GT[0, 0] = compliance[k]
        e = slot[k]
        for j in range(nd):
            acc = 0.0
            for a in range(4):
                acc += w[k, a] * contact_dropper[e, a, j]
            GT[0, 1 + j] = acc
            GT[1 + j, 0] = acc
        it = solve_active_set(y_h, GT, s, ks, sigma, act, f, y, idx, A, rhs, 20, 500)
        if it < 0:
            return n_it, k
        n_it += it
        # superposition of the unit responses
        lam = f[0]
        if lam != 0.0:
            for a in range(4):
                c = wire_cols[k, a]
                wk = w[k, a]
                if c >= 0 and wk != 0.0:
                    scale = lam * wk
                    o = off[c] - lo[c]
                    for i in range(lo[c], hi[c]):
                        u[i] += scale * vals[o + i]
                    r[widx[k, a]] += scale
            o = h_off - h_lo
            for i in range(h_lo, h_hi):
                u[i] -= lam * vals[o + i]
            r[i_head] -= lam
        n_slack = 0
        for j in range(nd):
            if f[1 + j] != 0.0:
                n_slack += 1
            if act[1 + j]:
                fj = f[1 + j]
                c = dropper_cols[j]
                o = off[c] - lo[c]
                for i in range(lo[c], hi[c]):
                    u[i] += fj * vals[o + i]
                for q in range(6):
                    r[b_index[j, q]] += fj * b_coef[j, q]
        # (Newmark's advance is fused with the next step's history)
        out_force[k] = lam
        for a in range(3):
            out_z[k, a] = u[n_cat + a]
        for a in range(sa_index.shape[0]):
            out_sa[k, a] = u[sa_index[a]] if sa_mask[a] else 0.0
        out_slack[k] = n_slack
    if n_steps > 0:
        u_old, v_old = state[:N], state[N:]
        for i in range(N):
            _advance(u_old, v_old, u, two_dt, i)
    return n_it, 0
