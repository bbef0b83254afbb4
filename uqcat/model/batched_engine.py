"""The ``batched`` low-fidelity engine: many installed catenaries on one nominal operator.

The installed catenaries of one study differ from the nominal one by a few millimetres, and
their linearised operators ``(M, C, K)`` of Eq. (3) barely differ (``docs/fast.md``). This
engine keeps the *full-order* Offline/Online method of Gregori et al., "Fast simulation of
the pantograph-catenary dynamic interaction", Finite Elements in Analysis and Design 129
(2017) (section 3 of "Stochastic Monte Carlo simulations of the pantograph-catenary dynamic
interaction to allow for uncertainties introduced during catenary installation") but shares
across a batch of trials what the exact solver redoes for every one of them:

* one nominal ``K_eff``, factorised once, its Offline unit responses and observation
  matrices (contact compliance, dropper-dropper and contact-dropper couplings), one
  contact schedule (the same mesh, the same pantograph path);
* per step, one history product and one banded back-substitution *for the whole batch*,
  with the trials as the innermost, contiguous dimension of every state array (numba
  kernels below): the factor and the history operator are read once for ``B`` trials. The
  history of the catenary's rows is ``K_eff u``, carried from the last step, and one
  product of the mass matrix (:class:`uqcat.dynamics.coupled.TiedHistory`), as in the
  exact solver's loop: 6 entries a row instead of 24. Newmark's advance runs inside the
  next step's forward sweep, and the state is carried in one array besides the solution,
  ``w = zu u - z`` with ``z = tie_mass u + a2 v`` the one vector the mass product reads:
  ``z`` lives only in a ring of the rows about the sweep's, and ``u`` and ``z`` are kept
  apart only on the rows the operator corrections read. Each step sweeps three arrays of
  the batch (the solution, ``w`` and ``K_eff u``) instead of four.

What stays per trial:

* its static state (``statics``: ``"linear"``, one product with the first-order
  sensitivities of the nominal equilibrium, :mod:`uqcat.catenary.sensitivity`;
  ``"newton"``, Newton's method on the installed equilibrium started from that linear
  state; ``"exact"``, :func:`~uqcat.catenary.installation.apply_deviations`), hence its
  contact-wire profile (the gap the pantograph meets), its static dropper tensions and the
  static outputs;
* the low-rank part of its own operator: the steady arms' 3 x 3 tangent blocks at the
  contact-wire nodes they hold (a support height error tilts the arm, ``EA sin^2``) and the
  droppers' axial stiffness ``EA / L0`` (rank one each, along the nominal direction), both
  as the difference from the nominal operator, applied as a force on the right-hand side
  (``-dK (u + beta_r v)``, stiffness and its Rayleigh damping; ``F_{n+1}`` extrapolated
  linearly from the two previous steps, which is stable while ``dK`` stays below the mass
  term ``4 M / dt^2`` of the dofs it acts on: :func:`arm_margin`; a trial beyond it,
  :data:`ARM_MARGIN_LIMIT`, is solved by the exact solver on the engine's mesh and step
  instead, as is a trial whose loop left the physical range, :func:`diverged`);
* its contact and slack-dropper problem, solved exactly with the trial's dropper stiffness
  and tensions (active set as :func:`uqcat.dynamics.lcp.solve_active_set`).

What it leaves out: the change of the wires' own tangent stiffness and of the dropper
directions and geometric stiffness. ``benchmarks/lowfi_vs_exact.py`` measures what that
costs against the exact solver.

Dropper spacing errors move the element boundaries, so a shared mesh cannot represent them:
the engine refuses them with a ``ValueError`` that names the exact solver.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from scipy.linalg import lapack
from threadpoolctl import threadpool_limits

from uqcat.catenary.bars import bar_forces
from uqcat.catenary.installation import Deviations, apply_deviations
from uqcat.catenary.sensitivity import input_vector, static_sensitivity
from uqcat.dynamics.banded import BandedCholesky, band_scatter, half_bandwidth
from uqcat.dynamics.contact import hermite_weights, locate_contact
from uqcat.dynamics.coupled import (
    build_coupled,
    contact_schedule,
    contact_vector,
    dropper_matrix,
    newmark_operators,
)
from uqcat.dynamics.kernels import envelope, mass_reach, solve_active_set
from uqcat.dynamics.lcp import solve_active_set as solve_active_set_static
from uqcat.dynamics.linearisation import free_index, linearise
from uqcat.dynamics.offline_online import offline_stage

if TYPE_CHECKING:
    from uqcat.catenary.sensitivity import StaticSensitivity
    from uqcat.catenary.spec import Catenary
    from uqcat.model.files import PantographModel

STATICS = ("linear", "newton", "exact")
#: Newton steps allowed from the linear state, and the step [m] that ends them.
NEWTON_STEPS = 4
NEWTON_TOL = 1e-8
EXACT_SOLVER = "offline-online"
#: Trials advanced together by default: per trial, the blocked solve costs 0.30 ms a step
#: with 16 trials and 0.18 ms with 64 on the benchmark's band (one thread)
DEFAULT_BATCH_SIZE = 64

#: Where the engine's unit responses are cut: below this fraction of a response's peak
#: (``uqcat.dynamics.offline_online.compute_responses``; the exact solver keeps 1e-20). A
#: response of the benchmark decays by ten decades over about 500 rows on either side of its
#: dof, and every step superposes some thirty of them for a batch (the contact force's and
#: the slack droppers'): cut at 1e-10 of its peak a response has 975 rows on 1.2 m elements
#: instead of 2,548, and the contact force moves by at most 3.6e-7 N over 1,500 steps of 64
#: trials (``docs/fast.md``).
DEFAULT_RESPONSE_RTOL = 1e-10

#: A trial whose catenary moved more than this [m] from its static state, or a steady arm
#: lifted more, has diverged: ten times the largest uplift of the benchmark's arms and
#: contact wire under the pantograph (about 0.1 m). The operator corrections are applied
#: explicitly (module docstring); on a steady arm tilted far from the nominal one (scenario
#: (c'), 5 of 5,229 trials on 1.2 m and 2 ms, ``docs/reproduction.md``) that can grow
#: without bound (:data:`ARM_MARGIN_LIMIT` says when). Such a trial is run again by the
#: exact solver on the engine's mesh and step (:meth:`BatchedEngine.run`), whose implicit
#: operator has no such limit; its outputs are NaN (a failed trial) only if that fails too.
DIVERGED_M = 1.0


#: A trial whose steady-arm correction exceeds this margin (:func:`arm_margin`) is unstable
#: in the engine's explicit treatment and is solved by the exact solver. For Newmark's average
#: acceleration with a stiffness change ``dk`` applied explicitly (``g_{n+1}`` extrapolated
#: linearly), one degree of freedom of mass ``m`` is stable while ``dk <= 4 m / dt^2``.
#: Measured on the coarse engine (1.2 m, 2 ms) in scenario (c'): the margin of the five
#: trials that diverged was 1.02 to 1.14, that of 200 others of the run at most 0.93 (0.53
#: in the median); on the engine with 1 ms steps the same five have 0.42 to 0.47.
ARM_MARGIN_LIMIT = 1.0


def arm_margin(arm_dk: np.ndarray, arm_mass: np.ndarray, dt: float) -> np.ndarray:
    """The steady-arm corrections' stability margin of each trial.

    The largest generalised eigenvalue of ``(dK_a, 4 M_a / dt^2)`` over the arms ``a``,
    ``dK_a`` the symmetric part of the arm's correction block and ``M_a`` the mass block of
    the three dofs of the contact-wire node it holds (module docstring, :data:`ARM_MARGIN_LIMIT`).

    Parameters
    ----------
    arm_dk : ndarray, shape (n_sa, k, k, B)
        Each trial's correction blocks [N/m] on the ``k`` free dofs of each arm's node.
    arm_mass : ndarray, shape (n_sa, k, k)
        The mass blocks of those dofs [kg].
    dt : float
        Time step [s].

    Returns
    -------
    ndarray, shape (B,)
        The margin (dimensionless); the trial is unstable at :data:`ARM_MARGIN_LIMIT` or more.
    """
    if arm_dk.shape[0] == 0:
        return np.zeros(arm_dk.shape[-1])
    L = np.linalg.cholesky(4.0 / dt**2 * arm_mass)  # (n_sa, k, k)
    Li = np.linalg.inv(L)
    dk = np.moveaxis(arm_dk, -1, 0)  # (B, n_sa, k, k)
    A = Li @ (0.5 * (dk + np.swapaxes(dk, -1, -2))) @ np.swapaxes(Li, -1, -2)
    return np.linalg.eigvalsh(A)[..., -1].max(axis=1)


def diverged(force: np.ndarray, arm_max: np.ndarray, state: np.ndarray) -> np.ndarray:
    """The trials of a batch whose time loop left the physical range.

    Parameters
    ----------
    force : ndarray, shape (n_steps + 1, B)
        Contact force [N].
    arm_max : ndarray, shape (n_sa, B)
        Largest uplift of each steady arm [m].
    state : ndarray, shape (n, B)
        The catenary's displacements at the last step [m] (slopes: dimensionless).

    Returns
    -------
    ndarray of bool, shape (B,)
        True where a force or displacement is not finite, or a displacement or an arm's
        uplift exceeds :data:`DIVERGED_M`.
    """
    finite = np.isfinite(force).all(axis=0) & np.isfinite(state).all(axis=0)
    in_range = ((np.abs(state) <= DIVERGED_M).all(axis=0)
                & (arm_max <= DIVERGED_M).all(axis=0))  # an arm never reached stays -inf
    return ~(finite & in_range)


def _envelope_arrays(cb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The envelope of a band factor ``cb`` (kd + 1, n) for the sweeps.

    Returns ``first`` (n,), the first row of each column inside the envelope, and ``reach``
    (n,), the farthest column of each row inside it, less the row
    (:func:`uqcat.dynamics.kernels.envelope`): the sweeps skip the factor's exact zeros
    outside (40 % of the band on the benchmark).
    """
    first, last = envelope(np.asarray(cb))
    return first, last - np.arange(len(last))


# --------------------------------------------------------------------------------------
# numba kernels: every state array is (n_dofs, B), C order, the trials innermost
# --------------------------------------------------------------------------------------
@numba.njit(cache=True, fastmath=True, inline="always")
def _forward_row(acc: np.ndarray, j: int, j0: int, kd: int, cols: np.ndarray,
                 first: np.ndarray, Y: np.ndarray) -> None:  # pragma: no cover
    """Row ``j`` of the forward sweep: ``Y[j] = (acc - sum_i R[i, j] Y[i]) / R[j, j]``.

    ``acc`` (B,) is the row's right-hand side; the factor's columns ``cols`` and their
    envelope ``first`` are those of :func:`_history_forward`, for the rows from ``j0``.
    """
    B = acc.shape[0]
    jj = j - j0
    i = j0 + first[jj]  # the rows above the envelope are zeros of the factor
    o = kd - j  # cols[jj, o + i] = R[i, j]
    while i + 4 <= j:
        _subtract4(acc, Y, i, cols[jj, o + i], cols[jj, o + i + 1], cols[jj, o + i + 2],
                   cols[jj, o + i + 3])
        i += 4
    for q in range(i, j):
        rij = cols[jj, o + q]
        for t in range(B):
            acc[t] -= rij * Y[q, t]
    d = 1.0 / cols[jj, kd]
    for t in range(B):
        Y[j, t] = acc[t] * d


@numba.njit(cache=True, fastmath=True, inline="always")
def _subtract4(acc: np.ndarray, Y: np.ndarray, i: int, r0: float, r1: float, r2: float,
               r3: float) -> None:  # pragma: no cover
    """``acc -= r0 Y[i] + r1 Y[i + 1] + r2 Y[i + 2] + r3 Y[i + 3]``, rows of ``Y`` (N, B).

    Four rows in one pass over ``acc``: a batch's accumulator lives in memory, and a
    sweep that updates it once a row of the factor spends its time storing it.
    """
    for t in range(acc.shape[0]):
        acc[t] -= (r0 * Y[i, t] + r1 * Y[i + 1, t]) + (r2 * Y[i + 2, t] + r3 * Y[i + 3, t])


@numba.njit(cache=True, fastmath=True, inline="always")
def _advance_row(U: np.ndarray, Z: np.ndarray, Y: np.ndarray, zy: float, zu: float, i: int
                 ) -> None:  # pragma: no cover
    """Average acceleration on row ``i``, carried as ``Z = tie_mass U + a2 V``.

    Newmark's ``V' = (2 / dt) (Y - U) - V`` and ``U' = Y`` give
    ``Z' = zy Y + zu U - Z`` with ``zy = tie_mass + a2 (2 / dt)`` and
    ``zu = tie_mass - a2 (2 / dt)`` (:meth:`BatchedEngine._z_coefficients`).
    """
    for t in range(U.shape[1]):
        y = Y[i, t]
        Z[i, t] = zy * y + zu * U[i, t] - Z[i, t]
        U[i, t] = y


@numba.njit(cache=True, fastmath=True, inline="always")
def _advance_tied_row(W: np.ndarray, ZR: np.ndarray, Y: np.ndarray, wmap: np.ndarray,
                      UW: np.ndarray, ZW: np.ndarray, zy: float, zu: float, i: int
                      ) -> None:  # pragma: no cover
    """:func:`_advance_row` on catenary row ``i``, its state carried as ``W = zu U - Z``.

    ``Z' = zy Y + zu U - Z = zy Y + W`` and ``W' = zu Y - Z'``: one state array besides the
    solution ``Y`` (N, B) [m] instead of two. ``Z'`` [N] goes to the ring ``ZR`` (R, B), row
    ``i % R``, where the mass products of the rows about ``i`` read it; on the rows the
    operator corrections read (``wmap[i] >= 0``) ``U' = Y`` and ``Z'`` are kept in ``UW``,
    ``ZW`` (n_watched, B) as well.
    """
    r = i % ZR.shape[0]
    for t in range(W.shape[1]):
        y = Y[i, t]
        z = zy * y + W[i, t]
        ZR[r, t] = z
        W[i, t] = zu * y - z
    q = wmap[i]
    if q >= 0:
        for t in range(W.shape[1]):
            UW[q, t] = Y[i, t]
            ZW[q, t] = ZR[r, t]


@numba.njit(cache=True, fastmath=True)
def _history_forward(indptr: np.ndarray, indices: np.ndarray, hu: np.ndarray, hv: np.ndarray,
                     U: np.ndarray, V: np.ndarray, F: np.ndarray, frow: np.ndarray,
                     cols: np.ndarray, first: np.ndarray, kd: int, Y: np.ndarray, j0: int,
                     j1: int) -> None:  # pragma: no cover
    """The history product fused with the forward sweep on the rows ``j0:j1``.

    ``Y = R^{-T} (Hu U + Hv V + F)`` with ``R^T R = K_eff[j0:j1, j0:j1]``. ``indptr``,
    ``indices`` are the CSR pattern of the history operators' rows ``j0:j1`` and their
    columns ``j0:j1``, both from 0, and ``hu``, ``hv`` their values on it; ``U``, ``V``
    (j1 - j0, B) the displacements [m] and velocities [m/s] of those dofs (or, as the engine
    calls it, ``Z = tie_mass U + a2 V`` [N] in place of ``V``, with ``hu``, ``hv`` those of
    ``H`` in that form, :meth:`BatchedEngine._z_coefficients`); ``cols`` holds
    the Cholesky factor's columns, ``cols[j - j0, kd + i - j] = R[i, j]`` (LAPACK's upper
    band, transposed so that a column is contiguous) and ``first[j - j0]`` the first row of
    column ``j`` inside its envelope, relative to ``j0`` (the factor is zero above it); ``F``
    holds the force rows ``frow[j] >= 0`` [N]. ``Y`` (N, B) is written on the rows
    ``j0:j1``.
    """
    B = U.shape[1]
    acc = np.empty(B, cols.dtype)  # the sums in the factor's type
    for j in range(j0, j1):
        for t in range(B):
            acc[t] = 0.0
        for p in range(indptr[j - j0], indptr[j - j0 + 1]):
            c = indices[p]
            a = hu[p]
            b = hv[p]
            for t in range(B):
                acc[t] += a * U[c, t] + b * V[c, t]
        fr = frow[j]
        if fr >= 0:
            for t in range(B):
                acc[t] += F[fr, t]
        _forward_row(acc, j, j0, kd, cols, first, Y)


@numba.njit(cache=True, fastmath=True)
def _tied_history_forward(m_ptr: np.ndarray, m_ring: np.ndarray, m_val: np.ndarray,
                          tie_keff: float, KU: np.ndarray, W: np.ndarray, ZR: np.ndarray,
                          wmap: np.ndarray, UW: np.ndarray, ZW: np.ndarray,
                          F: np.ndarray, frow: np.ndarray, cols: np.ndarray,
                          first: np.ndarray, kd: int, Y: np.ndarray, n: int,
                          zy: float, zu: float, reach: int) -> None:  # pragma: no cover
    """Newmark's advance, the history and the forward sweep on the catenary's rows ``0:n``.

    On the catenary's rows ``Hu = tie_keff K_eff + tie_mass M`` and ``Hv = a2 M``
    (:class:`uqcat.dynamics.coupled.TiedHistory`), so that the history is ``tie_keff KU
    + M Z`` with ``KU = K_eff U`` (N, B) carried from the last step and ``Z = tie_mass U +
    a2 V``: ``m_ptr``, ``m_val`` are the CSR arrays of ``M``'s catenary rows, one product
    of 6 entries a row, and ``m_ring`` their columns modulo the rows of the ring ``ZR``
    (:func:`_advance_tied_row`). On return ``KU`` holds, on the rows ``0:n``, this step's
    right-hand side ``H [U; V] + F``.

    ``Y`` holds the last step's solution on entry and ``W`` (n, B) the state of the step
    before: each row is advanced to the last step (:func:`_advance_tied_row`, ``zy``,
    ``zu``, ``wmap``, ``UW``, ``ZW``) ``reach`` rows ahead of the row whose mass product
    reads it (``reach``: the farthest column of a row of ``M`` from its diagonal), so that
    the state is swept once a step and ``Z`` never leaves the ring.
    """
    B = W.shape[1]
    acc = np.empty(B, cols.dtype)  # the sums in the factor's type
    ahead = 0
    for j in range(n):
        stop = min(j + reach + 1, n)
        while ahead < stop:
            _advance_tied_row(W, ZR, Y, wmap, UW, ZW, zy, zu, ahead)
            ahead += 1
        for t in range(B):
            acc[t] = tie_keff * KU[j, t]
        for p in range(m_ptr[j], m_ptr[j + 1]):
            c = m_ring[p]
            a = m_val[p]
            for t in range(B):
                acc[t] += a * ZR[c, t]
        fr = frow[j]
        if fr >= 0:
            for t in range(B):
                acc[t] += F[fr, t]
        for t in range(B):
            KU[j, t] = acc[t]
        _forward_row(acc, j, 0, kd, cols, first, Y)


@numba.njit(cache=True)
def _carry_loads(KU: np.ndarray, k: int, f: np.ndarray, widx: np.ndarray, w: np.ndarray,
                 wire_cols: np.ndarray, i_head: int, b_index: np.ndarray,
                 b_coef: np.ndarray) -> None:  # pragma: no cover
    """Add the loads of step ``k``'s forces to ``KU`` (N, B), which stays ``K_eff u``.

    The forces ``f`` (m, B) [N] are those whose responses :func:`_contact_step` superposed.
    """
    B = KU.shape[1]
    for a in range(4):
        if wire_cols[k, a] < 0 or w[k, a] == 0.0:
            continue
        i = widx[k, a]
        for t in range(B):
            KU[i, t] += f[0, t] * w[k, a]
    for t in range(B):
        KU[i_head, t] -= f[0, t]
    for d in range(b_index.shape[0]):
        for c in range(6):
            i = b_index[d, c]
            bc = b_coef[d, c]
            for t in range(B):
                KU[i, t] += f[1 + d, t] * bc


@numba.njit(cache=True, fastmath=True)
def _backward(rows: np.ndarray, reach: np.ndarray, Y: np.ndarray, j0: int, j1: int
              ) -> None:  # pragma: no cover
    """``Y[j0:j1] = R^{-1} Y[j0:j1]`` in place; ``rows[i - j0, d] = R[i, i + d]``.

    ``reach[i - j0]`` is the farthest ``d`` of row ``i`` inside the envelope (the factor is
    zero beyond it).
    """
    B = Y.shape[1]
    acc = np.empty(B, rows.dtype)  # the sums in the factor's type
    for i in range(j1 - 1, j0 - 1, -1):
        ii = i - j0
        for t in range(B):
            acc[t] = Y[i, t]
        dmax = j1 - 1 - i
        if dmax > reach[ii]:
            dmax = reach[ii]
        d = 1
        while d + 3 <= dmax:
            _subtract4(acc, Y, i + d, rows[ii, d], rows[ii, d + 1], rows[ii, d + 2],
                       rows[ii, d + 3])
            d += 4
        for e in range(d, dmax + 1):
            r = rows[ii, e]
            for t in range(B):
                acc[t] -= r * Y[i + e, t]
        inv = 1.0 / rows[ii, 0]
        for t in range(B):
            Y[i, t] = acc[t] * inv


@numba.njit(cache=True, fastmath=True)
def _advance(U: np.ndarray, Z: np.ndarray, Y: np.ndarray, zy: float, zu: float, j0: int,
             j1: int) -> None:  # pragma: no cover
    """:func:`_advance_row` on the rows ``j0:j1`` of ``U``, ``Y`` [m] and ``Z`` [N] (N, B)."""
    for i in range(j0, j1):
        _advance_row(U, Z, Y, zy, zu, i)


@numba.njit(cache=True)
def _contact_step(k: int, Y: np.ndarray, i_head: int, widx: np.ndarray, w: np.ndarray,
                  gap: np.ndarray, b_index: np.ndarray, b_coef: np.ndarray, n0: np.ndarray,
                  kd_t: np.ndarray, comp: np.ndarray, Rc: np.ndarray, slot: np.ndarray,
                  kh: float, act: np.ndarray, f: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  off: np.ndarray, vals: np.ndarray, wire_cols: np.ndarray, head_col: int,
                  dropper_cols: np.ndarray, yh: np.ndarray, GT: np.ndarray,
                  YH: np.ndarray, s: np.ndarray, ks: np.ndarray, sigma: np.ndarray,
                  ybuf: np.ndarray, idx: np.ndarray, A: np.ndarray, rhs: np.ndarray,
                  coef: np.ndarray, CF: np.ndarray, fb: np.ndarray, slack_t: np.ndarray
                  ) -> int:  # pragma: no cover
    """Observe, solve every trial's contact and slack problem, superpose the responses.

    ``Y`` (N, B) holds the history part ``K_eff^{-1} r_n`` [m] and returns the state of step
    ``k``. The schedule (``widx``, ``w``), the Offline data (``comp``, ``Rc``, ``slot``, the
    bank ``lo``, ``hi``, ``off``, ``vals`` and its columns) and the dropper vectors are the
    nominal ones; the gap ``gap`` (n_steps + 1, B) [m] and the tensions ``n0`` (n_d, B) [N]
    are each trial's, ``kd_t`` (n_d, B) is the dropper stiffness of the law [N/m] and ``kh``
    the contact stiffness [N/m]. ``GT`` holds the transpose of the dropper-dropper
    compliance in ``[1:, 1:]``; row and column 0 are filled here. ``f`` (m, B) returns the
    forces ``[lambda, p_1 ... p_nd]`` [N] of step ``k``; ``act`` (B, m) carries each trial's
    active set from step to step; the others are work arrays (``YH`` (m, B), ``coef`` (B,),
    ``CF`` (5, B), ``slack_t`` (B,) of int). Returns the active-set iterations used, or -1.
    """
    B = Y.shape[1]
    nd = b_index.shape[0]
    m = 1 + nd
    # the step's compliance (shared by the batch; only the dropper scale differs)
    GT[0, 0] = comp[k]
    e = slot[k]
    for d in range(nd):
        acc = 0.0
        for a in range(4):
            acc += w[k, a] * Rc[e, a, d]
        GT[0, 1 + d] = acc
        GT[1 + d, 0] = acc
    # every trial's observations without the forces, the trials innermost
    for t in range(B):
        YH[0, t] = Y[i_head, t] - gap[k, t]
    for a in range(4):
        wa = w[k, a]
        r = widx[k, a]
        for t in range(B):
            YH[0, t] -= wa * Y[r, t]
    for d in range(nd):
        for t in range(B):
            coef[t] = 0.0  # the dropper's elongation
        for c in range(6):
            bc = b_coef[d, c]
            r = b_index[d, c]
            for t in range(B):
                coef[t] += bc * Y[r, t]
        for t in range(B):
            YH[1 + d, t] = n0[d, t] - kd_t[d, t] * coef[t]
    s[0] = 1.0
    ks[0] = kh
    sigma[0] = 1.0
    for d in range(nd):
        ks[1 + d] = -1.0
        sigma[1 + d] = -1.0
    n_it = 0
    for t in range(B):
        for i in range(m):
            yh[i] = YH[i, t]
        for d in range(nd):
            s[1 + d] = kd_t[d, t]
        it = solve_active_set(yh, GT, s, ks, sigma, act[t], fb, ybuf, idx, A, rhs, 20, 500)
        if it < 0:
            return -1
        n_it += it
        for i in range(m):
            f[i, t] = fb[i]
    # superposition: lambda (sum_a w_a K^-1 e_a - K^-1 e_head) + sum_j p_j K^-1 b_j, the
    # contact force's responses in one pass over their rows
    na = 0
    rlo = Y.shape[0]
    rhi = 0
    for a in range(5):
        if a < 4:
            col = wire_cols[k, a]
            wa = w[k, a]
            if col < 0 or wa == 0.0:
                continue
        else:
            col = head_col
            wa = -1.0
        anyf = False
        for t in range(B):
            CF[na, t] = f[0, t] * wa
            if CF[na, t] != 0.0:
                anyf = True
        if not anyf:
            continue
        idx[na] = col
        rlo = min(rlo, lo[col])
        rhi = max(rhi, hi[col])
        na += 1
    for r in range(rlo, rhi):
        for q in range(na):
            col = idx[q]
            if r < lo[col] or r >= hi[col]:
                continue
            v = vals[off[col] + r - lo[col]]
            for t in range(B):
                Y[r, t] += CF[q, t] * v
    # the slack droppers' responses, each for the trials where it is slack (a few of the
    # batch at a time), else for all
    for d in range(nd):
        nt = 0
        for t in range(B):
            coef[t] = f[1 + d, t]
            if coef[t] != 0.0:
                slack_t[nt] = t
                nt += 1
        if nt == 0:
            continue
        col = dropper_cols[d]
        r0 = lo[col]
        o = off[col]
        if 4 * nt < B:
            for r in range(r0, hi[col]):
                v = vals[o + r - r0]
                for q in range(nt):
                    t = slack_t[q]
                    Y[r, t] += coef[t] * v
        else:
            for r in range(r0, hi[col]):
                v = vals[o + r - r0]
                for t in range(B):
                    Y[r, t] += coef[t] * v
    return n_it


@numba.njit(cache=True)
def _correction_forces(Y: np.ndarray, UW: np.ndarray, ZW: np.ndarray,  # pragma: no cover
                       wmap: np.ndarray, c2dt: float, beta: float, tie_mass: float,
                       inv_a2: float, arm_idx: np.ndarray, arm_dk: np.ndarray,
                       b_index: np.ndarray, b_coef: np.ndarray, dk: np.ndarray,
                       g: np.ndarray) -> None:
    """Operator correction ``g = -dK (u + beta v)`` at the new state ``Y``.

    ``u = Y`` [m] and ``v = c2dt (Y - U) - V`` [m/s] the velocity it implies, before the
    advance (``c2dt = 2 / dt`` [1/s], ``beta`` the Rayleigh ``beta_r`` [s]), with the last
    displacements ``U`` and velocities ``V = (Z - tie_mass U) inv_a2`` (``inv_a2 = dt /
    4``) read from ``UW``, ``ZW`` (n_watched, B), row ``wmap[r]`` for the dof ``r``. ``dK``
    is the steady-arm blocks ``arm_dk`` (n_sa, 3, 3, B) [N/m] on the rows ``arm_idx`` and
    the droppers' rank-one terms ``dk b_j b_j^T`` (``dk`` (n_d, B) [N/m]). ``g``
    (n_watched, B) [N] is written on the watched rows as ``UW``.
    """
    B = Y.shape[1]
    n_sa = arm_idx.shape[0]
    nd = b_index.shape[0]
    g[:] = 0.0
    uu = np.empty((3, B))  # u + beta v on an arm's rows
    for a in range(n_sa):
        for j in range(3):
            rj = arm_idx[a, j]
            if rj < 0:
                continue
            q = wmap[rj]
            for t in range(B):
                vv = (ZW[q, t] - tie_mass * UW[q, t]) * inv_a2
                uu[j, t] = Y[rj, t] + beta * (c2dt * (Y[rj, t] - UW[q, t]) - vv)
        for i in range(3):
            ri = arm_idx[a, i]
            if ri < 0:
                continue
            for j in range(3):
                if arm_idx[a, j] < 0:
                    continue
                qi = wmap[ri]
                for t in range(B):
                    g[qi, t] -= arm_dk[a, i, j, t] * uu[j, t]
    acc = np.empty(B)  # b_j^T (u + beta v), then times the dropper's dk
    for d in range(nd):
        anyk = False
        for t in range(B):
            if dk[d, t] != 0.0:
                anyk = True
        if not anyk:
            continue
        for t in range(B):
            acc[t] = 0.0
        for c in range(6):
            r = b_index[d, c]
            q = wmap[r]
            bc = b_coef[d, c]
            for t in range(B):
                vv = (ZW[q, t] - tie_mass * UW[q, t]) * inv_a2
                acc[t] += bc * (Y[r, t] + beta * (c2dt * (Y[r, t] - UW[q, t]) - vv))
        for t in range(B):
            acc[t] *= dk[d, t]
        for c in range(6):
            q = wmap[b_index[d, c]]
            bc = b_coef[d, c]
            for t in range(B):
                g[q, t] -= acc[t] * bc  # acc is 0 where the trial's dk is 0


@numba.njit(cache=True)
def _step_forces(F: np.ndarray, frow: np.ndarray, FC: np.ndarray, i_up: int, uplift: float,
                 k: int, widx: np.ndarray, w: np.ndarray, i_head: int, b_index: np.ndarray,
                 b_coef: np.ndarray, f: np.ndarray, corr_rows: np.ndarray, g1: np.ndarray,
                 g2: np.ndarray) -> None:  # pragma: no cover
    """The known forces of a step, ``F_n + F_{n+1}`` (force rows only).

    ``2 F_up`` on the pantograph (``uplift`` [N]), ``2 f_const`` (statically slack
    droppers, ``FC``), the previous step's contact and dropper forces (``F_n``, ``f`` at
    ``k - 1``) and the operator correction ``g_n + (2 g_n - g_{n-1})`` (``g1 = g_n``,
    ``g2 = g_{n-1}``, (n_watched, B), on the rows ``corr_rows``). ``F`` (n_force_rows, B) [N] is
    overwritten; ``frow`` maps a dof to its force row.
    """
    nf, B = F.shape
    for i in range(nf):
        for t in range(B):
            F[i, t] = FC[i, t]
    ru = frow[i_up]
    for t in range(B):
        F[ru, t] += 2.0 * uplift
    rh = frow[i_head]
    for t in range(B):
        lam = f[0, t]
        if lam != 0.0:
            for a in range(4):
                F[frow[widx[k - 1, a]], t] += lam * w[k - 1, a]
            F[rh, t] -= lam
    nd = b_index.shape[0]
    for d in range(nd):
        for t in range(B):
            p = f[1 + d, t]
            if p != 0.0:
                for c in range(6):
                    F[frow[b_index[d, c]], t] += p * b_coef[d, c]
    for q in range(corr_rows.shape[0]):
        r = corr_rows[q]
        fr = frow[r]
        for t in range(B):
            F[fr, t] += 3.0 * g1[q, t] - g2[q, t]


@numba.njit(cache=True)
def _record(k: int, Y: np.ndarray, f: np.ndarray, sa_index: np.ndarray,  # pragma: no cover
            sa_mask: np.ndarray, force: np.ndarray, arm_max: np.ndarray, slack: np.ndarray
            ) -> None:
    """Store step ``k``: the contact force, each steady arm's running maximum, slack steps.

    ``force[k]`` takes ``f[0]`` [N]; ``arm_max`` (n_sa, B) the largest displacement [m] of
    each steady arm's contact-wire node so far (0 for a fixed one); ``slack`` (B,) counts
    the steps with at least one slack dropper.
    """
    nsa = sa_index.shape[0]
    m, B = f.shape
    for t in range(B):
        force[k, t] = f[0, t]
        n = 0
        for i in range(1, m):
            if f[i, t] != 0.0:
                n += 1
        if n > 0:
            slack[t] += 1
        for a in range(nsa):
            if sa_mask[a]:
                z = Y[sa_index[a], t]
                if z > arm_max[a, t]:
                    arm_max[a, t] = z
            elif 0.0 > arm_max[a, t]:
                arm_max[a, t] = 0.0


# --------------------------------------------------------------------------------------
# the engine
# --------------------------------------------------------------------------------------
@dataclass
class BatchedRun:
    """Counters and timings of the last :meth:`BatchedEngine.run`.

    Attributes
    ----------
    n_trials, n_batches, n_steps : int
        Trials run, batches they were advanced in, time steps of each.
    n_lcp_iterations : int
        Active-set iterations over every trial, static starts included.
    n_static_fallbacks : int
        Trials whose Newton static state did not converge and were solved exactly.
    n_diverged : int
        Trials whose time loop diverged (:func:`diverged`).
    n_unstable : int
        Trials whose steady-arm corrections were unstable (:func:`arm_margin` at least
        :data:`ARM_MARGIN_LIMIT`).
    n_exact : int
        Of those (diverged or unstable), the trials the exact solver then ran on the engine's
        mesh and step; the rest failed too, their outputs NaN.
    statics_s, dynamics_s, metrics_s, exact_s, setup_s : float
        Time [s] spent on the static states, the time loops, the outputs, the exact
        solver's runs and the engine's set-up.
    n_contact_loss_steps : ndarray of int, shape (n_trials,)
        Steps after the first with a contact force of zero.
    n_dropper_slack_steps : ndarray of int, shape (n_trials,)
        Steps after the first with at least one slack dropper.
    """

    n_trials: int = 0
    n_batches: int = 0
    n_steps: int = 0
    n_lcp_iterations: int = 0
    n_static_fallbacks: int = 0
    n_diverged: int = 0
    n_unstable: int = 0
    n_exact: int = 0
    statics_s: float = 0.0
    dynamics_s: float = 0.0
    metrics_s: float = 0.0
    exact_s: float = 0.0
    setup_s: float = 0.0
    n_contact_loss_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    n_dropper_slack_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, int))


@dataclass(frozen=True)
class TrialStatics:
    """What the batched loop needs of each trial's static state (one column per trial).

    Attributes
    ----------
    gap : ndarray, shape (n_steps + 1, B)
        Static contact-wire height under the pantograph minus its reference [m].
    n0 : ndarray, shape (n_d, B)
        Static dropper tensions of the linear law (negative if slack) [N].
    k : ndarray, shape (n_d, B)
        Dropper axial stiffness ``EA / L0`` [N/m].
    arm_dk : ndarray, shape (n_sa, 3, 3, B)
        Steady-arm tangent blocks minus the nominal ones at the contact-wire node [N/m].
    arm_z : ndarray, shape (n_sa, B)
        Static contact-wire heights at the steady arms [m].
    cw_droppers : ndarray, shape (n_d, B)
        Static contact-wire heights at the droppers [m].
    """

    gap: np.ndarray
    n0: np.ndarray
    k: np.ndarray
    arm_dk: np.ndarray
    arm_z: np.ndarray
    cw_droppers: np.ndarray


def _compliance_columns(E: np.ndarray, ke: Callable[[int], np.ndarray]
                        ) -> Callable[[np.ndarray], np.ndarray]:
    """The static compliance of the force directions by columns, on demand and kept.

    The ``G`` of :func:`uqcat.dynamics.lcp.solve_active_set`: ``G[:, j] = E^T ke(j)``.
    ``E`` (N, 1 + n_d) are the force directions and ``ke(j)`` the static response (N,) [m/N]
    to direction ``j``; only the columns of the active sets visited are formed.
    """
    kept: dict[int, np.ndarray] = {}

    def columns(idx: np.ndarray) -> np.ndarray:
        for j in idx.tolist():
            if j not in kept:
                kept[j] = E.T @ ke(j)
        return np.column_stack([kept[j] for j in idx.tolist()])

    return columns


class BatchedEngine:
    """Installed catenaries of one nominal design advanced together on the nominal operator.

    Build with :meth:`build`; :meth:`run` returns every output of ``error_space.OUTPUTS``
    per trial. See the module docstring.

    Parameters
    ----------
    catenary : Catenary
        The nominal design.
    pantograph_model : PantographModel
        The pantograph, its contact stiffness and reference offset.
    speed_kmh : float
        Train speed [km/h].
    uplift_n : float
        Static uplift force [N].
    dt : float
        Time step [s].
    statics : {"linear", "newton", "exact"}
        How each trial's static state is found (module docstring).
    corrections : bool
        Apply the steady-arm and dropper operator corrections (``False``: the nominal
        operator with the trial's static gap and tensions only).
    batch_size : int
        Trials advanced together. Measured on 6,000 rows of the benchmark (the computed
        window of ``docs/fast.md``, half bandwidth 23, one core): the history product, both
        sweeps and the advance cost 0.85, 0.60, 0.36, 0.26 and 0.26 ms a trial and step for
        8, 16, 32, 64 and 128 trials (under load; ``dpbtrs`` took 0.85 ms a column on 9,219
        rows then).
    response_rtol : float
        The unit responses are kept where they exceed this fraction of their peak
        (:data:`DEFAULT_RESPONSE_RTOL`; 1e-20, the exact solver's, reproduces it to
        rounding on a nominal batch of one).
    state_dtype : {numpy.float64, numpy.float32}
        The type of the three arrays of the batch's state the loop streams every step (the
        solution, ``K_eff u`` and the mass product's ``W``); the kernels sum in float64
        (``sum_dtype``). float32 moves half the bytes and the outputs by far less than the
        engine's own error (``docs/fast.md``, "The state in float32"); float64, the
        default, is the engine every cost and correlation of the docs was measured on.
    sum_dtype : {numpy.float64, numpy.float32}
        The type the catenary's sweeps, mass product and advance sum in. float32 (with a
        float32 state only) has them read the factor and the mass in float32 as well: twice
        the trials a vector instruction; the pantograph's rows, the contact problem and the
        statics stay in float64. Measured in ``docs/fast.md`` ("The sums in float32"): on
        1.2 m elements and a 2 ms step 0.75 of the float32 state's time, nu moved by 5.5e-5
        at most; on 0.6 m and 1 ms it moves nu by up to 1.7e-4 and dz_max's correlation
        with float64 falls to 0.9988, too much for the fine engine.

    Attributes
    ----------
    last_run : BatchedRun
        Counters and timings of the last :meth:`run`.
    setup_s : float
        Time of the shared set-up [s].

    Raises
    ------
    ValueError
        For an unknown ``statics``, a ``batch_size`` that is not a positive integer or a
        ``response_rtol`` outside [0, 1).
    """

    def __init__(self, catenary: Catenary, pantograph_model: PantographModel, *,
                 speed_kmh: float, uplift_n: float,
                 dt: float = 1e-3, statics: str = "newton", corrections: bool = True,
                 batch_size: int = DEFAULT_BATCH_SIZE,
                 response_rtol: float = DEFAULT_RESPONSE_RTOL,
                 state_dtype: Any = np.float64, sum_dtype: Any = np.float64) -> None:
        if statics not in STATICS:
            raise ValueError(f"statics: expected one of {', '.join(STATICS)}, got {statics!r}")
        if not (isinstance(batch_size, int) and batch_size >= 1):
            raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
        self.catenary = catenary
        self.pantograph_model = pantograph_model
        self.speed_kmh = float(speed_kmh)
        self.uplift_n = float(uplift_n)
        self.dt = float(dt)
        self.statics = statics
        self.corrections = bool(corrections)
        self.batch_size = batch_size
        if not 0.0 <= response_rtol < 1.0:
            raise ValueError(f"response_rtol: expected a number in [0, 1), got "
                             f"{response_rtol!r}")
        self.response_rtol = float(response_rtol)
        self.state_dtype = np.dtype(state_dtype)
        if self.state_dtype not in (np.float64, np.float32):
            raise ValueError(f"state_dtype: expected float64 or float32, got {state_dtype!r}")
        self.sum_dtype = np.dtype(sum_dtype)
        if self.sum_dtype not in (np.float64, np.float32) or (
                self.sum_dtype == np.float32 and self.state_dtype != np.float32):
            raise ValueError(f"sum_dtype: expected float64, or float32 with a float32 state, "
                             f"got {sum_dtype!r} with state_dtype {self.state_dtype}")
        self.last_run = BatchedRun()
        self._sens = None
        self._build()

    @classmethod
    def build(cls, catenary: Catenary, pantograph_model: PantographModel, **kwargs: Any
              ) -> BatchedEngine:
        """The engine with its shared Offline stage (see the class parameters)."""
        return cls(catenary, pantograph_model, **kwargs)

    # --- set-up ---------------------------------------------------------------------------
    def _build(self) -> None:
        from uqcat.model.simulation import Operation, nominal_state, run_length

        t0 = time.perf_counter()
        cat, pm = self.catenary, self.pantograph_model
        self.operation = Operation(speed_kmh=self.speed_kmh, uplift_n=self.uplift_n)
        nom = nominal_state(cat)
        self.nominal = nom
        fem = nom.model
        system = linearise(nom)
        self.system = system
        shifted = dataclasses.replace(
            system, reference_height=system.reference_height + pm.reference_offset(self.uplift_n))
        self.reference_height = shifted.reference_height
        speed = self.operation.speed
        n_steps = int(np.floor(run_length(cat) / speed / self.dt + 1e-9))
        self.x = speed * self.dt * np.arange(n_steps + 1)
        with threadpool_limits(limits=1, user_api="blas"):
            model = build_coupled(shifted, pm.pantograph, dt=self.dt, uplift=self.uplift_n,
                                  contact_stiffness=pm.contact_stiffness)
            sched = contact_schedule(model, self.x)
            offline = offline_stage(model, sched, response_rtol=self.response_rtol)
            kstat = BandedCholesky(((model.K + model.K.T) * 0.5).tocsr())
            E = np.column_stack([contact_vector(model, sched.widx[0], sched.w[0]),
                                 dropper_matrix(model)])
            KE = kstat.solve(np.asfortranarray(E))
        self.model, self.schedule, self.offline, self.kstat = model, sched, offline, kstat
        self.E, self.KE = E, KE
        ks = ((model.K + model.K.T) * 0.5).tocsr()
        kd0 = model.factor.kd
        kband = np.zeros((kd0 + 1, model.N))
        for d in range(kd0 + 1):
            kband[kd0 - d, d:] = ks.diagonal(d)
        self._kstat_band = kband
        self.G0 = 0.5 * (E.T @ KE + (E.T @ KE).T)
        # the contact points on the nominal mesh, for each trial's gap
        pts = locate_contact(shifted, self.x)
        self._gap_el = pts.element
        self._gap_w = hermite_weights(pts.xi, np.asarray(shifted.contact_length)[pts.element])
        n_el = fem.mesh.n_elements
        self._cdofs = fem.wire_dofs[n_el:][:, [2, 5, 8, 11]]
        self._free_global = np.flatnonzero(free_index(nom) >= 0)
        _, k_nom = fem.residual(nom.q, nom.p)
        kf = k_nom[self._free_global][:, self._free_global]
        self._kd_static = half_bandwidth(kf)
        # every tangent is assembled on the nominal one's pattern: Newton's band of the free
        # coordinates is gathered from its entries directly
        self._tangent_pattern = (k_nom.indptr.copy(), k_nom.indices.copy())
        self._tangent_band = band_scatter(k_nom, self._free_global, self._kd_static)
        # the pantograph's rows keep their history operators, on one pattern, and read the
        # pantograph's own state: the state carried as U and Z = tie_mass U + a2 V, so
        # that H's rows read Z with the factors Hu - (tie_mass / a2) Hv and Hv / a2
        N, n = model.N, model.n
        Hu, Hv = model.H[n:, :N].tocsr(), model.H[n:, N:].tocsr()
        P = (abs(Hu) + abs(Hv)).tocsr()
        P.sort_indices()
        if P.nnz and P.indices.min() < n:  # pragma: no cover - the contact force couples them
            raise ValueError("the pantograph's history reads the catenary's state")
        rows = np.repeat(np.arange(N - n), np.diff(P.indptr))
        self._indptr = P.indptr.astype(np.int64)
        self._indices = (P.indices - n).astype(np.int64)
        tied = model.tied_history
        self._tie_mass, self._a2 = tied.mass, 4.0 / self.dt
        hu = np.asarray(Hu[rows, P.indices]).ravel()
        hv = np.asarray(Hv[rows, P.indices]).ravel()
        self._hu = hu - (self._tie_mass / self._a2) * hv
        self._hv = hv / self._a2
        # the catenary's rows as K_eff u and one mass product (TiedHistory), the mass
        # product reading Z from a ring of the rows about its own (_advance_tied_row)
        m_ptr, m_ind, m_val = tied.m_csr
        if np.any(m_ind >= n):  # pragma: no cover - M has no catenary-pantograph terms
            raise ValueError("the catenary's mass rows reach the pantograph's dofs")
        self._m_ptr, self._m_val = m_ptr, m_val
        self._tie_keff = tied.keff
        self._reach = mass_reach(m_ptr, m_ind.astype(np.int64))
        self._ring = 2 * self._reach + 1
        self._m_ring = (m_ind % self._ring).astype(np.int64)
        # the factor in both sweeps' layouts: its columns for the forward sweep, its rows
        # for the backward one, each contiguous
        cb = np.asarray(model.factor.ab)
        kd = model.factor.kd
        self._cols = np.ascontiguousarray(cb.T)  # cols[j, kd + i - j] = R[i, j]
        rows_b = np.zeros((N, kd + 1))
        for d in range(kd + 1):
            # R[i, i + d] = cb[kd - d, i + d]
            rows_b[: N - d, d] = cb[kd - d, d:]
        self._rows = rows_b
        self._env = _envelope_arrays(cb)
        self._kd = kd
        keff = newmark_operators(model.M, model.C, model.K, model.coef)[0]
        self._keff = keff  # for the first step's K_eff u
        band = np.zeros((kd + 1, N))
        for d in range(kd + 1):
            band[kd - d, d:] = keff.diagonal(d)
        n = model.n
        pab = band[:, n:].copy(order="F")
        for d in range(1, kd + 1):
            pab[kd - d, : min(d, N - n)] = 0.0
        pcb, _ = lapack.dpbtrf(pab, lower=0)
        prow = np.zeros((N - n, kd + 1))
        for d in range(kd + 1):
            if d < N - n:
                prow[: N - n - d, d] = pcb[kd - d, d:]
        self._pant_factor = (np.ascontiguousarray(pcb.T), prow, *_envelope_arrays(pcb))
        # dofs
        free = free_index(nom)
        self._free = free
        inv = model.inv

        def perm_of(g: np.ndarray) -> np.ndarray:
            f = free[g]
            return np.where(f >= 0, inv[np.maximum(f, 0)], -1)

        self._arm_idx = perm_of(fem.arm_dofs[:, 3:]).astype(np.int64)
        # the free dofs of the arms' nodes (the same three, or fewer, at every arm) and their
        # mass blocks, for the stability margin (arm_margin)
        free_arm = self._arm_idx >= 0
        if np.any(free_arm != free_arm[:1]):  # pragma: no cover
            raise ValueError("the steady arms' nodes have different free dofs")
        self._arm_free = np.flatnonzero(free_arm[0]) if len(free_arm) else np.zeros(0, int)
        mass = model.M.tocsr()
        self._arm_mass = np.array([mass[r][:, r].toarray()
                                   for r in self._arm_idx[:, self._arm_free]])
        self._arm_k0 = self._arm_blocks(nom.q, nom.p)
        self._dropper_k0 = np.asarray(model.dropper_k, dtype=float)
        # force rows: uplift, head, every visited wire dof, droppers, arms
        touched = np.concatenate([[model.i_up, model.i_head], sched.widx.ravel(),
                                  model.b_index.ravel(),
                                  self._arm_idx[self._arm_idx >= 0].ravel()])
        frows = np.unique(touched)
        frow = np.full(N, -1, dtype=np.int64)
        frow[frows] = np.arange(len(frows))
        self._frows, self._frow = frows, frow
        corr = np.concatenate([model.b_index.ravel(), self._arm_idx[self._arm_idx >= 0].ravel()])
        self._corr_rows = np.unique(corr).astype(np.int64)
        # the rows whose u and z the operator corrections read (_advance_tied_row)
        self._wmap = np.full(N, -1, dtype=np.int64)
        self._wmap[self._corr_rows] = np.arange(len(self._corr_rows))
        if np.any(self._corr_rows >= model.n):  # pragma: no cover - arms and droppers
            raise ValueError("the operator corrections reach the pantograph's dofs")
        self.setup_s = time.perf_counter() - t0

    def _z_coefficients(self) -> tuple[float, float]:
        """``(zy, zu)`` of Newmark's advance on ``Z = tie_mass U + a2 V`` (:func:`_advance_row`).

        ``zy = tie_mass + a2 (2 / dt)`` and ``zu = tie_mass - a2 (2 / dt)`` [N/m], with
        ``tie_mass`` of :class:`uqcat.dynamics.coupled.TiedHistory` and ``a2 = 4 / dt``.
        """
        c2 = 2.0 / self.dt
        return self._tie_mass + self._a2 * c2, self._tie_mass - self._a2 * c2

    def _arm_blocks(self, q: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Steady-arm tangent blocks at the contact-wire node, shape (n_sa, 3, 3)."""
        fem = self.nominal.model
        ad = fem.arm_dofs
        _, k, _, _ = bar_forces(q[ad[:, :3]], q[ad[:, 3:]], p[fem.params.arms], fem.arm_ea)
        return k[:, 3:, 3:]

    def prepare(self) -> None:
        """Set up what the first :meth:`run` would: the static sensitivities.

        Only for ``statics`` ``"linear"`` or ``"newton"``; the Offline stage is built with the
        engine.
        """
        if self.statics != "exact":
            self._sensitivity()

    def _sensitivity(self) -> StaticSensitivity:
        """First-order sensitivities of the nominal equilibrium, computed once."""
        if self._sens is None:
            nom = self.nominal
            with threadpool_limits(limits=1, user_api="blas"):
                self._sens = static_sensitivity(nom, np.arange(nom.model.n_dofs))
        return self._sens

    # --- statics --------------------------------------------------------------------------
    def static_states(self, deviations: list[Deviations]) -> tuple[TrialStatics, int]:
        """Each trial's static quantities, and how many needed the exact fallback.

        Parameters
        ----------
        deviations : list of Deviations
            One installation per trial (no dropper spacing error: see :meth:`run`).

        Returns
        -------
        statics : TrialStatics
            One column per trial, in the order of ``deviations``.
        n_fallbacks : int
            Trials whose Newton iteration (``statics="newton"``) did not converge and were
            solved by :func:`~uqcat.catenary.installation.apply_deviations`.

        Notes
        -----
        One BLAS thread, as in the time loop: the banded factorisations are small, and on
        busy cores a threaded one took seconds instead of milliseconds.
        """
        with threadpool_limits(limits=1, user_api="blas"):
            return self._static_states(deviations)

    def _static_states(self, deviations: list[Deviations]) -> tuple[TrialStatics, int]:
        nom = self.nominal
        fem = nom.model
        n_fb = 0
        cols = {"gap": [], "n0": [], "k": [], "arm_dk": [], "arm_z": [], "cw": []}
        if self.statics in ("linear", "newton"):
            S = self._sensitivity()
            X = np.column_stack([input_vector(d) for d in deviations])
            Q = nom.q[:, None] + S.dq @ X
        for j, d in enumerate(deviations):
            if self.statics == "exact":
                st = apply_deviations(nom, d)
                q, p = st.q, st.p
            else:
                q = Q[:, j]
                p = nom.p.copy()
                p[fem.params.droppers] += d.dropper_length
                if self.statics == "newton":
                    q, ok = self._newton(q, p)
                    if not ok:
                        st = apply_deviations(nom, d)
                        q, p = st.q, st.p
                        n_fb += 1
            cols["gap"].append(self._gap(q))
            cols["n0"].append(fem.dropper_tension(q, p, bilateral=True))
            cols["k"].append(fem.dropper_ea / p[fem.params.droppers])
            cols["arm_dk"].append(self._arm_blocks(q, p) - self._arm_k0)
            cols["arm_z"].append(q[fem.arm_dofs[:, 5]])
            cols["cw"].append(fem.contact_height_at(q, fem.mesh.dropper_cols))
        ts = TrialStatics(
            gap=np.column_stack(cols["gap"]),
            n0=np.column_stack(cols["n0"]),
            k=np.column_stack(cols["k"]),
            arm_dk=np.stack(cols["arm_dk"], axis=-1),
            arm_z=np.column_stack(cols["arm_z"]),
            cw_droppers=np.column_stack(cols["cw"]),
        )
        return ts, n_fb

    def _newton(self, q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, bool]:
        """Newton's method on the installed equilibrium (Eq. 1) from the linear state.

        The linear state is within about 0.1 mm of the equilibrium, so Newton converges
        in one or two steps; the tangent is factorised as a band (the free coordinates are
        numbered along the track). Stops when no coordinate moves more than
        :data:`NEWTON_TOL`; ``ok`` is False after :data:`NEWTON_STEPS` steps without it.
        """
        fem = self.nominal.model
        free = self._free_global
        q = q.copy()
        for _ in range(NEWTON_STEPS):
            r, k = fem.residual(q, p)
            cb, info = lapack.dpbtrf(self._free_band(k), lower=0)
            if info != 0:
                return q, False
            step, _ = lapack.dpbtrs(cb, r[free], lower=0)
            q[free] -= step
            if not np.all(np.isfinite(step)):
                return q, False
            if np.max(np.abs(step)) <= NEWTON_TOL:
                return q, True
        return q, False

    def _free_band(self, k: Any) -> np.ndarray:
        """The upper band ``(kd + 1, n_free)`` of a tangent's free coordinates."""
        free, kd = self._free_global, self._kd_static
        band = np.zeros((kd + 1, len(free)))
        indptr, indices = self._tangent_pattern
        if np.array_equal(k.indptr, indptr) and np.array_equal(k.indices, indices):
            src, dst = self._tangent_band
            band.ravel()[dst] = k.data[src]
        else:  # pragma: no cover - the assembly keeps one pattern
            kf = k[free][:, free]
            for d in range(kd + 1):
                band[kd - d, d:] = kf.diagonal(d)
        return band

    def _gap(self, q: np.ndarray) -> np.ndarray:
        """Static wire height minus the reference under each pantograph position [m]."""
        zs = q[self._cdofs[self._gap_el]].copy()
        zs[:, [0, 2]] -= self.reference_height
        return np.einsum("ij,ij->i", self._gap_w, zs)

    # --- dynamics -------------------------------------------------------------------------
    def run(self, deviations: list[Deviations], *, batch_size: int | None = None
            ) -> dict[str, np.ndarray]:
        """Every output of ``error_space.OUTPUTS`` for each trial, shape (n_trials,) each.

        The trials are advanced ``batch_size`` at a time; :attr:`last_run` holds the
        counters and timings afterwards. A trial the engine cannot carry (its steady-arm
        corrections unstable, :func:`arm_margin`, or its loop diverged, :func:`diverged`)
        is run by the exact solver on the engine's mesh and step instead; its outputs are
        NaN, a failed trial, only if that fails too.

        Parameters
        ----------
        deviations : list of Deviations
            One installation per trial, checked against the catenary.
        batch_size : int, optional
            Trials advanced together (the engine's ``batch_size`` if omitted).

        Returns
        -------
        dict of str to ndarray, shape (n_trials,)
            The outputs, keyed by name, in the units of ``error_space.OUTPUT_UNITS``.

        Raises
        ------
        ValueError
            For a dropper spacing error (the shared mesh cannot move droppers), naming the
            exact solver.
        """
        from uqcat.model.error_space import OUTPUTS
        from uqcat.model.simulation import outputs, static_geometry

        deviations = list(deviations)
        for d in deviations:
            d.check(self.catenary)
            if np.any(np.asarray(d.dropper_spacing) != 0):
                raise ValueError(
                    "dropper_spacing: the batched engine shares the nominal mesh and cannot "
                    f"move droppers; use solver = '{EXACT_SOLVER}' (the exact solver) for "
                    "dropper spacing errors")
        bsize = batch_size or self.batch_size
        n = len(deviations)
        out = {name: np.full(n, np.nan) for name in OUTPUTS}
        info = BatchedRun(n_trials=n, n_steps=len(self.x) - 1, setup_s=self.setup_s,
                          n_contact_loss_steps=np.zeros(n, int),
                          n_dropper_slack_steps=np.zeros(n, int))
        nom = self.nominal
        for a in range(0, n, bsize):
            b = min(n, a + bsize)
            t0 = time.perf_counter()
            ts, n_fb = self.static_states(deviations[a:b])
            info.statics_s += time.perf_counter() - t0
            info.n_static_fallbacks += n_fb
            unstable = (self.margins(ts) >= ARM_MARGIN_LIMIT if self.corrections
                        else np.zeros(b - a, dtype=bool))
            t0 = time.perf_counter()
            traj = self.integrate(ts)
            info.dynamics_s += time.perf_counter() - t0
            info.n_lcp_iterations += traj.n_iterations
            info.n_batches += 1
            t0 = time.perf_counter()
            exact_s = info.exact_s
            for j in range(b - a):
                i = a + j
                if traj.diverged[j] or unstable[j]:
                    info.n_diverged += int(traj.diverged[j])
                    info.n_unstable += int(unstable[j])
                    t1 = time.perf_counter()
                    exact = self._exact_trial(deviations[i])
                    info.exact_s += time.perf_counter() - t1
                    if exact is None:  # its outputs stay NaN: a failed trial
                        continue
                    info.n_exact += 1
                    m, force, slack = exact
                    for name in OUTPUTS:
                        out[name][i] = m[name]
                    info.n_contact_loss_steps[i] = np.count_nonzero(force[1:] <= 0.0)
                    info.n_dropper_slack_steps[i] = np.count_nonzero(slack[1:])
                    continue
                tr = SimpleNamespace(x=self.x, contact_force=traj.force[:, j],
                                     steady_arm_uplift=traj.arm_max[None, :, j])
                sysm = SimpleNamespace(steady_arm_zstatic=ts.arm_z[:, j])
                m = outputs(tr, sysm, self.catenary, self.operation, self.dt)
                inst = SimpleNamespace(contact_height_droppers=ts.cw_droppers[:, j],
                                       model=nom.model)
                m.update(static_geometry(inst, nom))
                for name in OUTPUTS:
                    out[name][i] = m[name]
                info.n_contact_loss_steps[i] = np.count_nonzero(traj.force[1:, j] <= 0.0)
                info.n_dropper_slack_steps[i] = traj.slack[j]
            # the outputs' time, the exact solver's runs of this batch left out
            info.metrics_s += time.perf_counter() - t0 - (info.exact_s - exact_s)
        self.last_run = info
        return out

    def _exact_trial(self, deviation: Deviations
                     ) -> tuple[dict[str, float], np.ndarray, np.ndarray] | None:
        """One trial by the exact solver on the engine's mesh and step, or None if it fails.

        For a trial the engine's explicit operator corrections cannot carry (an unstable
        steady arm, a diverged loop): the exact solver's operator is the trial's own, solved
        implicitly. Returns the outputs, the contact force [N] and the slack droppers of
        each step, or None if that run raises or its outputs are not finite.
        """
        from uqcat.model.simulation import simulate

        try:
            res = simulate(self.catenary, self.pantograph_model, speed_kmh=self.speed_kmh,
                           uplift_n=self.uplift_n, solver=EXACT_SOLVER, dt=self.dt,
                           deviations=deviation)
        except (ArithmeticError, RuntimeError, ValueError, np.linalg.LinAlgError):
            return None
        m = dict(res.metrics)
        if not all(np.isfinite(v) for v in m.values()):
            return None
        return m, res.trajectory.contact_force, res.trajectory.dropper_slack

    def margins(self, ts: TrialStatics) -> np.ndarray:
        """Each trial's steady-arm stability margin (:func:`arm_margin`), shape (B,)."""
        f = self._arm_free
        return arm_margin(ts.arm_dk[:, f][:, :, f], self._arm_mass, self.dt)

    def integrate(self, ts: TrialStatics) -> SimpleNamespace:
        """The batched time loop from each trial's static start.

        Parameters
        ----------
        ts : TrialStatics
            The static states of the ``B`` trials of the batch.

        Returns
        -------
        SimpleNamespace
            ``force`` (n_steps + 1, B) [N], ``arm_max`` (n_sa, B) [m] (largest uplift of
            each steady arm), ``slack`` (B,) (steps with a slack dropper),
            ``n_iterations`` (active-set iterations, static starts included),
            ``diverged`` (B,) (:func:`diverged`).

        Raises
        ------
        RuntimeError
            If a step's active-set iteration finds no consistent set of forces.
        """
        with threadpool_limits(limits=1, user_api="blas"):
            return self._integrate(ts)

    def _start(self, ts: TrialStatics, dk_arm: np.ndarray, dk: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Each trial's static start, ``(K + dK) u = F_up e_1 + f_const + E f``.

        With the exact contact and slack laws (Eq. 3 at rest, as ``coupled.static_start``).
        ``K + dK`` is factorised per trial (its band is the nominal one); the compliance
        columns ``E^T (K + dK)^{-1} e_j`` are computed only for the forces the active-set
        iteration needs.

        Returns
        -------
        U : ndarray, shape (N, B)
            Static displacements [m].
        forces : ndarray, shape (1 + n_d, B)
            ``[lambda, p_1 ... p_nd]`` [N].
        act : ndarray of bool, shape (B, 1 + n_d)
            The active sets.
        FC : ndarray, shape (N, B)
            ``f_const`` of each trial, from its statically slack droppers [N].
        g : ndarray, shape (n_watched, B)
            The operator correction ``-dK u`` at rest [N].
        n_iterations : int
            Active-set iterations over the batch.
        """
        model, sched = self.model, self.schedule
        N, B = model.N, ts.n0.shape[1]
        nd = model.n_droppers
        FC = np.zeros((N, B))
        slack = ts.n0 < 0
        for d in np.flatnonzero(slack.any(axis=1)):
            for c in range(6):
                FC[model.b_index[d, c]] += np.where(slack[d], ts.n0[d], 0.0) * model.b_coef[d, c]
        U = np.zeros((N, B))
        forces = np.zeros((1 + nd, B))
        act = np.zeros((B, 1 + nd), dtype=np.bool_)
        n_it = 0
        widx, w = sched.widx[0], sched.w[0]
        kappa = np.concatenate([[model.contact_stiffness], np.ones(nd)])
        sigma = np.concatenate([[1.0], -np.ones(nd)])
        E = self.E
        for t in range(B):
            if self.corrections and (np.any(dk_arm[..., t]) or np.any(dk[:, t])):
                cb = self._trial_static_factor(dk_arm[..., t], dk[:, t])

                def solve(b: np.ndarray, cb: np.ndarray = cb) -> np.ndarray:
                    x, _ = lapack.dpbtrs(cb, b, lower=0)
                    return x

                cols: dict[int, np.ndarray] = {}

                def ke(j: int, solve: Callable[[np.ndarray], np.ndarray] = solve,
                       cols: dict[int, np.ndarray] = cols) -> np.ndarray:
                    if j not in cols:
                        cols[j] = solve(E[:, j])
                    return cols[j]
            else:
                solve = self.kstat.solve

                def ke(j: int) -> np.ndarray:
                    return self.KE[:, j]
            F0 = FC[:, t].copy()
            F0[model.i_up] += self.uplift_n
            uF = solve(F0)
            yh = np.empty(1 + nd)
            yh[0] = uF[model.i_head] - ts.gap[0, t] - w @ uF[widx]
            yh[1:] = ts.n0[:, t] - ts.k[:, t] * np.einsum("ij,ij->i", model.b_coef,
                                                          uF[model.b_index])
            s = np.concatenate([[1.0], ts.k[:, t]])
            f, active, it = solve_active_set_static(yh, _compliance_columns(E, ke), s, kappa,
                                                    sigma, np.flatnonzero(sigma * yh > 0.0))
            n_it += it
            forces[:, t] = f
            act[t, active] = True
            U[:, t] = uF
            for j in active:
                U[:, t] += f[j] * ke(j)
        watched = self._corr_rows
        g = np.zeros((len(watched), B))
        # at rest: u = U, no velocity term (beta = 0)
        _correction_forces(U, U[watched], np.zeros((len(watched), B)), self._wmap, 0.0, 0.0,
                           0.0, 1.0, self._arm_idx, dk_arm, model.b_index, model.b_coef, dk, g)
        return U, forces, act, FC, g, n_it

    def _trial_static_factor(self, dk_arm: np.ndarray, dk: np.ndarray) -> np.ndarray:
        """Banded Cholesky factor of ``K + dK`` (steady-arm blocks, dropper rank ones)."""
        kd = self._kd
        band = self._kstat_band.copy(order="F")

        def add(i: int, j: int, v: float) -> None:
            if i > j:
                i, j = j, i
            band[kd + i - j, j] += v

        for a in range(len(self._arm_idx)):
            r = self._arm_idx[a]
            for p in range(3):
                for q in range(p, 3):
                    if r[p] >= 0 and r[q] >= 0:
                        add(r[p], r[q], dk_arm[a, p, q])
        bi, bc = self.model.b_index, self.model.b_coef
        for d in np.flatnonzero(dk):
            for p in range(6):
                for q in range(p, 6):
                    if bc[d, p] != 0.0 and bc[d, q] != 0.0:
                        v = dk[d] * bc[d, p] * bc[d, q]
                        if bi[d, p] == bi[d, q] and p != q:
                            v *= 2.0
                        add(bi[d, p], bi[d, q], v)
        cb, info = lapack.dpbtrf(band, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError("the trial's static stiffness is not positive definite")
        return cb

    def _integrate(self, ts: TrialStatics) -> SimpleNamespace:
        """:meth:`integrate` without the BLAS thread limit."""
        model, sched, off = self.model, self.schedule, self.offline
        N, n = model.N, model.n
        B = ts.n0.shape[1]
        nd = model.n_droppers
        m = 1 + nd
        n_steps = len(self.x) - 1
        if self.corrections:
            dk_arm = np.ascontiguousarray(ts.arm_dk)
            dk_all = np.ascontiguousarray(ts.k - self._dropper_k0[:, None])
        else:
            dk_arm = np.zeros_like(ts.arm_dk)
            dk_all = np.zeros_like(ts.k)
        kd_law = np.ascontiguousarray(ts.k if self.corrections
                                      else np.repeat(self._dropper_k0[:, None], B, axis=1))
        ts_law = dataclasses.replace(ts, k=kd_law)
        U, f, act, FCfull, g, n_it = self._start(ts_law, dk_arm, dk_all)
        tm, a2 = self._tie_mass, self._a2
        zy, zu = self._z_coefficients()
        dtype = self.state_dtype
        KU = (self._keff @ U).astype(dtype, copy=False)  # K_eff u, carried from step to step
        Y = U.astype(dtype)  # the last step's solution
        # the catenary's state as W = zu U - Z; at rest Z = tie_mass U, and the first step's
        # advance from Y = U then starts from it: Z = zy U + W
        W = ((tm - zy) * U[:n]).astype(dtype, copy=False)
        ZR = np.zeros((self._ring, B), dtype=dtype)  # Z on the rows about the forward sweep's
        watched = self._corr_rows
        UW, ZW = U[watched], tm * U[watched]  # U and Z on the rows the corrections read
        Up = U[n:].copy()  # the pantograph's U and Z
        Zp = tm * Up
        FC = np.ascontiguousarray(2.0 * FCfull[self._frows])
        F = np.zeros((len(self._frows), B))
        g1 = g.copy()
        g2 = g.copy()
        gap = np.ascontiguousarray(ts.gap)
        n0 = np.ascontiguousarray(ts.n0)
        force = np.zeros((n_steps + 1, B))
        nsa = len(model.sa_index)
        arm_max = np.full((nsa, B), -np.inf)
        slack = np.zeros(B, dtype=np.int64)
        sa_index = np.asarray(model.sa_index, dtype=np.int64)
        sa_mask = np.asarray(model.sa_mask, dtype=np.bool_)
        _record(0, U, f, sa_index, sa_mask, force, arm_max, slack)
        slack[:] = 0
        GT = np.zeros((m, m))  # the compliance, transposed: its columns read as rows
        GT[1:, 1:] = off.dropper_dropper.T
        YH, CF = np.zeros((m, B)), np.zeros((5, B))
        yh, s, ks, sig, ybuf, rhs, coef = (np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m),
                                           np.zeros(m), np.zeros(m), np.zeros(B))
        idx = np.zeros(m, dtype=np.int64)
        slack_t = np.zeros(B, dtype=np.int64)
        A = np.zeros((m, m))
        fb = np.zeros(m)
        bank = off.bank
        lo, hi, offs, vals = (bank.lo.astype(np.int64), bank.hi.astype(np.int64),
                              bank.off.astype(np.int64), bank.vals)
        wire_cols = np.ascontiguousarray(off.wire_cols.astype(np.int64))
        dcols = off.dropper_cols.astype(np.int64)
        widx = np.ascontiguousarray(sched.widx.astype(np.int64))
        w = np.ascontiguousarray(sched.w)
        b_index = np.ascontiguousarray(model.b_index.astype(np.int64))
        b_coef = np.ascontiguousarray(model.b_coef)
        Rc = np.ascontiguousarray(off.contact_dropper)
        slot = off.element_slot.astype(np.int64)
        c2 = 2.0 / self.dt
        beta = float(self.system.beta_r)
        kh = float(model.contact_stiffness)
        kd = self._kd
        pcols, prows, pfirst, preach = self._pant_factor
        cols, rows = self._cols[:n], self._rows[:n]
        m_val, tie_keff, zy_c, zu_c = self._m_val, self._tie_keff, zy, zu
        if self.sum_dtype == np.float32:
            # the catenary's sweeps, mass product and advance in single precision too: the
            # kernels sum in the factor's type, and 8 trials fill a vector register where 4
            # did (the pantograph's rows stay in float64)
            cols, rows, m_val = (a.astype(np.float32) for a in (cols, rows, m_val))
            tie_keff, zy_c, zu_c = (np.float32(v) for v in (tie_keff, zy, zu))
        first, reach = self._env[0][:n], self._env[1][:n]
        # Newmark's advance of a step is done in the next step's forward sweep (the
        # pantograph's after it)
        pending = False
        for k in range(1, n_steps + 1):
            _step_forces(F, self._frow, FC, model.i_up, self.uplift_n, k, widx, w,
                         model.i_head, b_index, b_coef, f, self._corr_rows, g1, g2)
            _tied_history_forward(self._m_ptr, self._m_ring, m_val, tie_keff, KU, W, ZR,
                                  self._wmap, UW, ZW, F, self._frow, cols, first, kd, Y, n,
                                  zy_c, zu_c, self._reach)
            if pending:
                _advance(Up, Zp, Y[n:], zy, zu, 0, N - n)
            _history_forward(self._indptr, self._indices, self._hu, self._hv, Up, Zp, F,
                             self._frow, pcols, pfirst, kd, Y, n, N)
            _backward(rows, reach, Y, 0, n)
            _backward(prows, preach, Y, n, N)
            it = _contact_step(k, Y, model.i_head, widx, w, gap, b_index, b_coef, n0, kd_law,
                               off.compliance, Rc, slot, kh, act, f, lo, hi, offs, vals,
                               wire_cols, off.head_col, dcols, yh, GT, YH, s, ks, sig, ybuf,
                               idx, A, rhs, coef, CF, fb, slack_t)
            if it < 0:
                raise RuntimeError(f"step {k}: active set not found")
            n_it += it
            _carry_loads(KU, k, f, widx, w, wire_cols, model.i_head, b_index, b_coef)
            if self.corrections:
                g1, g2 = g2, g1
                _correction_forces(Y, UW, ZW, self._wmap, c2, beta, tm, 1.0 / a2,
                                   self._arm_idx, dk_arm, b_index, b_coef, dk_all, g1)
            pending = True  # the state <- Y in the next step's forward sweep
            _record(k, Y, f, sa_index, sa_mask, force, arm_max, slack)
        return SimpleNamespace(force=force, arm_max=arm_max, slack=slack, n_iterations=n_it,
                               diverged=diverged(force, arm_max, Y[:n]))
