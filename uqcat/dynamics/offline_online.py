"""The Offline/Online method: one factorised ``K_eff``, unit responses and superposition.

The method is that of Gregori et al., "Fast simulation of the pantograph-catenary dynamic
interaction", Finite Elements in Analysis and Design 129 (2017), as used in section 3 of
"Stochastic Monte Carlo simulations of the pantograph-catenary dynamic interaction to allow
for uncertainties introduced during catenary installation".

All nonlinear forces stay on the right-hand side of Newmark's step, so the system matrix
``K_eff`` is constant and factorised once. By superposition the state after a step is

    u_{n+1} = K_eff^{-1} r_n + lambda K_eff^{-1} e_c + sum_j p_j K_eff^{-1} b_j,

with ``r_n`` the known history part, ``e_c`` the contact direction (Hermite weights on the
wire dofs under the pantograph, -1 on the head) and ``b_j`` the dropper force pairs.

Offline: the unit responses ``K_eff^{-1} e_i`` for every contact-wire dof the pantograph will
visit, for the head, and ``K_eff^{-1} b_j`` for every dropper, then the small observation
matrices: the contact-point compliance per element (4 x 4 blocks), the dropper-dropper
compliance ``b_i . K_eff^{-1} b_j`` and the contact-dropper couplings per element.

Online, per step: one banded back-substitution for ``K_eff^{-1} r_n``, the small
piecewise-linear problem for ``[lambda, p]`` solved exactly (``lcp.solve_active_set``), and
the superposition above.

Storage. ``K_eff`` is dominated by ``M / (beta dt^2)``, so a unit response decays
exponentially away from its dof (over about ``c dt / 2``, a few centimetres for the
benchmark wires at 1 ms). Each response is stored on the contiguous range of permuted dofs
where it exceeds ``response_rtol`` times its largest entry (``1e-20`` by default, far below
rounding; ``0`` keeps every entry). Memory and superposition cost then scale with that range
rather than with the number of dofs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from uqcat.dynamics.coupled import (
    ContactSchedule,
    CoupledModel,
    StaticStart,
    Trajectory,
)
from uqcat.dynamics.kernels import local_responses, online_loop
from uqcat.dynamics.lcp import solve_active_set
from uqcat.dynamics.newmark import advance_state


@dataclass(frozen=True)
class ResponseBank:
    """Unit responses stored on contiguous windows of the permuted dofs.

    Column ``c`` holds ``vals[off[c] : off[c] + hi[c] - lo[c]]`` on dofs ``lo[c] : hi[c]``
    and is zero (below ``rtol`` of its peak) elsewhere.

    Attributes
    ----------
    lo, hi : ndarray of int, shape (n_cols,)
        First and one-past-last permuted dof of each column's window.
    off : ndarray of int, shape (n_cols,)
        Start of each column in ``vals``.
    vals : ndarray, shape (sum(hi - lo),)
        The windows' entries, column after column [m/N] (response to a unit load).
    """

    lo: np.ndarray
    hi: np.ndarray
    off: np.ndarray
    vals: np.ndarray

    @property
    def nbytes(self) -> int:
        """Memory of the four arrays [bytes]."""
        return self.vals.nbytes + self.lo.nbytes + self.hi.nbytes + self.off.nbytes

    def get(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Entries ``K_eff^{-1}[rows, cols]`` (broadcast shapes); ``cols < 0`` gives 0.

        Parameters
        ----------
        cols : ndarray of int
            Response columns (``-1`` for none).
        rows : ndarray of int
            Permuted dofs, broadcast against ``cols``.

        Returns
        -------
        ndarray, the broadcast shape
            The stored entries [m/N], 0 outside a column's window.
        """
        cols, rows = np.broadcast_arrays(np.asarray(cols), np.asarray(rows))
        c = np.maximum(cols, 0)
        inside = (cols >= 0) & (rows >= self.lo[c]) & (rows < self.hi[c])
        pos = np.where(inside, self.off[c] + rows - self.lo[c], 0)
        return np.where(inside, self.vals[pos], 0.0)


def compute_responses(
    model: CoupledModel,
    loads: list[tuple[np.ndarray, np.ndarray]],
    *,
    response_rtol: float,
) -> ResponseBank:
    """Responses ``K_eff^{-1} b`` to local loads, each solved on the range it reaches.

    ``loads`` holds ``(dofs, values)`` per load, in the permuted order (zero values are
    dropped). The responses are local (see the module docstring): the compiled
    :func:`uqcat.dynamics.kernels.local_responses` runs the forward and backward passes
    from the load outwards and stops where the response has decayed below
    ``1e-4 response_rtol`` of its peak, so the cost of a response is that of its window,
    not of the system. The stored windows equal full back-substitutions up to
    ``response_rtol`` of their peak (``tests/dynamics/test_offline_stage.py``).

    Parameters
    ----------
    model : CoupledModel
        Gives the factor of ``K_eff``.
    loads : list of (ndarray of int, ndarray)
        Per load, its permuted dofs and the load's values there (a unit load: one dof,
        value 1 N).
    response_rtol : float
        Entries below this fraction of a response's peak are not stored [-] (0 keeps every
        entry).

    Returns
    -------
    ResponseBank
        One column per load, in the order of ``loads``.
    """
    idx = [np.asarray(d, dtype=np.int64)[np.asarray(v) != 0] for d, v in loads]
    val = [np.asarray(v, dtype=float)[np.asarray(v) != 0] for _, v in loads]
    ptr = np.zeros(len(loads) + 1, dtype=np.int64)
    np.cumsum([len(i) for i in idx], out=ptr[1:])
    U = model.blocks
    lo, hi, off, vals = local_responses(
        U.start, U.lo, U.fptr, U.fwd, U.hi, U.bptr, U.bwd, U.inv, model.factor.kd, ptr,
        np.concatenate(idx) if idx else np.zeros(0, dtype=np.int64),
        np.concatenate(val) if val else np.zeros(0), float(response_rtol))
    return ResponseBank(lo=lo, hi=hi, off=off, vals=vals)


@dataclass(frozen=True)
class OfflineData:
    """Everything the Online stage needs.

    Attributes
    ----------
    bank : ResponseBank
        Unit responses: the visited wire dofs, the head, then the droppers.
    wire_cols : ndarray of int, shape (n_steps + 1, 4)
        Response column of each contact weight (-1 where the dof is fixed).
    head_col : int
        Response column of the head ``z3``.
    dropper_cols : ndarray of int, shape (n_d,)
        Response column of each dropper's force pair ``b_j``.
    compliance : ndarray, shape (n_steps + 1,)
        Contact-point compliance ``e_c . K_eff^{-1} e_c`` [m/N] at each step.
    dropper_dropper : ndarray, shape (n_d, n_d)
        ``b_i . K_eff^{-1} b_j`` [m/N].
    contact_dropper : ndarray, shape (n_visited, 4, n_d)
        ``K_eff^{-1}[wire dof, b_j]`` per visited element; ``element_slot`` maps a step to
        its row.
    element_slot : ndarray of int, shape (n_steps + 1,)
        Row of ``contact_dropper`` at each step.
    seconds, nbytes : float, int
        Offline time [s] and memory [bytes].
    n_solves : int
        Local back-substitutions spent offline, one per stored response.
    """

    bank: ResponseBank
    wire_cols: np.ndarray
    head_col: int
    dropper_cols: np.ndarray
    compliance: np.ndarray
    dropper_dropper: np.ndarray
    contact_dropper: np.ndarray
    element_slot: np.ndarray
    seconds: float
    nbytes: int
    n_solves: int


def offline_stage(
    model: CoupledModel, schedule: ContactSchedule, *, response_rtol: float = 1e-20
) -> OfflineData:
    """Precompute unit responses and observation matrices for a pantograph path.

    Parameters
    ----------
    model : CoupledModel
    schedule : ContactSchedule
        The contact points of the run; only the wire dofs it visits get a response.
    response_rtol : float
        Storage threshold of a response, relative to its peak [-] (module docstring).

    Returns
    -------
    OfflineData
    """
    t0 = time.perf_counter()
    visited = schedule.dofs[schedule.dofs >= 0]
    wire_dofs = np.unique(visited)
    dofs = np.concatenate([wire_dofs, [model.i_head]])
    nd = model.n_droppers
    unit = np.ones(1)
    loads = [(np.array([d]), unit) for d in dofs.tolist()]
    loads += [(model.b_index[j], model.b_coef[j]) for j in range(nd)]
    bank = compute_responses(model, loads, response_rtol=response_rtol)
    n_solves = len(loads)
    nw = len(dofs)
    col_of = np.full(model.N, -1, dtype=np.int64)
    col_of[dofs] = np.arange(nw)
    wire_cols = np.where(schedule.dofs >= 0, col_of[schedule.widx], -1)
    head_col = nw - 1
    dropper_cols = nw + np.arange(nd)
    w, widx = schedule.w, schedule.widx
    # e_c . K^{-1} e_c = w^T G_ww w + G_hh (wire and pantograph blocks are uncoupled)
    Gww = bank.get(wire_cols[:, None, :], widx[:, :, None])  # [k, a, b] = K^{-1}[widx_a, col_b]
    Gww = 0.5 * (Gww + Gww.transpose(0, 2, 1))
    compliance = np.einsum("ka,kab,kb->k", w, Gww, w) + bank.get(head_col, model.i_head)
    # dropper-dropper compliance b_i . K^{-1} b_j
    Dg = bank.get(dropper_cols[None, None, :], model.b_index[:, :, None])  # [i, k, j]
    D = np.einsum("ik,ikj->ij", model.b_coef, Dg)
    D = 0.5 * (D + D.T)
    # contact-dropper coupling per visited element
    elems, slot = np.unique(schedule.element, return_inverse=True)
    first_step = np.zeros(len(elems), dtype=np.int64)
    first_step[slot[::-1]] = np.arange(len(slot))[::-1]
    widx_e = widx[first_step]
    Rc = bank.get(dropper_cols[None, None, :], widx_e[:, :, None])  # [e, a, j]
    seconds = time.perf_counter() - t0
    nbytes = bank.nbytes + compliance.nbytes + D.nbytes + Rc.nbytes + wire_cols.nbytes
    return OfflineData(
        n_solves=n_solves,
        bank=bank,
        wire_cols=wire_cols,
        head_col=head_col,
        dropper_cols=dropper_cols,
        compliance=compliance,
        dropper_dropper=D,
        contact_dropper=Rc,
        element_slot=slot,
        seconds=seconds,
        nbytes=int(nbytes),
    )


def integrate_online(
    model: CoupledModel, schedule: ContactSchedule, start: StaticStart, offline: OfflineData
) -> Trajectory:
    """The Online stage: one back-substitution, the small exact solve, superposition.

    The steps run in one compiled loop (:func:`uqcat.dynamics.kernels.online_loop`): the
    history product fused with the forward substitution, the backward substitution, the
    active-set solve and the superposition, without allocation. Equal to
    :func:`integrate_online_reference` to rounding.

    Parameters
    ----------
    model : CoupledModel
    schedule : ContactSchedule
        Contact points of the ``n_steps + 1`` instants, the one ``offline`` was made for.
    start : StaticStart
        State and forces at the first instant.
    offline : OfflineData

    Returns
    -------
    Trajectory
        With ``n_iterations`` the active-set iterations and ``n_solves`` the steps (one
        back-substitution each), and the Offline counters.

    Raises
    ------
    RuntimeError
        If a step's active-set iteration finds no consistent set of forces.
    """
    n_steps = len(schedule.gap) - 1
    traj = Trajectory.empty(model, n_steps)
    N = model.N
    nd = model.n_droppers
    state = np.zeros(2 * N)
    state[:N] = start.u
    f = start.forces.astype(float, copy=True)
    traj.record(model, 0, start.u, f)
    s_, kappa, sigma = model.law()
    act = np.zeros(1 + nd, dtype=bool)
    act[np.asarray(start.active, dtype=np.int64)] = True
    GT = np.empty((1 + nd, 1 + nd))  # the compliance, transposed (kernels.solve_active_set)
    GT[1:, 1:] = offline.dropper_dropper.T
    base = np.zeros(N)
    base[model.i_up] = 2.0 * model.uplift  # F_up in both F_{n+1} and F_n
    if model.f_const is not None:
        base += 2.0 * model.f_const
    U = model.blocks
    bank = offline.bank
    tied = model.tied_history
    r = model.keff_product(start.u)
    n_it, failed = online_loop(
        *tied.m_csr, *tied.tail_csr, tied.keff, tied.mass, tied.reach,
        U.start, U.lo, U.fptr, U.fwd, U.hi, U.bptr, U.bwd, U.inv, base,
        model.i_head, model.n, model.coef.dt,
        np.ascontiguousarray(schedule.widx, dtype=np.int64), np.ascontiguousarray(schedule.w),
        schedule.gap, offline.compliance, GT, offline.contact_dropper,
        offline.element_slot.astype(np.int64), model.b_index.astype(np.int64), model.b_coef,
        model.dropper_k, model.dropper_n0, s_, kappa * sigma, sigma,
        bank.lo, bank.hi, bank.off, bank.vals, offline.wire_cols.astype(np.int64),
        int(offline.head_col), offline.dropper_cols.astype(np.int64),
        model.sa_index.astype(np.int64), model.sa_mask,
        state, r, f, act,
        traj.contact_force, traj.pantograph_z, traj.steady_arm_uplift, traj.dropper_slack,
    )
    if failed:
        raise RuntimeError(f"active set not found in 500 iterations (step {failed})")
    traj.u_final = state[:N].copy()
    traj.n_iterations = int(n_it)
    traj.n_solves = n_steps
    traj.offline_s = offline.seconds
    traj.offline_bytes = offline.nbytes
    traj.n_responses = len(bank.lo)
    traj.n_offline_solves = offline.n_solves
    return traj


def integrate_online_reference(
    model: CoupledModel, schedule: ContactSchedule, start: StaticStart, offline: OfflineData
) -> Trajectory:
    """The Online stage written with numpy calls, step by step.

    The plain version of :func:`integrate_online`, kept as the reference that the compiled
    loop is tested against (same formulas, numpy's summation order, LAPACK's ``dpbtrs``).

    Parameters
    ----------
    model, schedule, start, offline
        As for :func:`integrate_online`.

    Returns
    -------
    Trajectory
        As :func:`integrate_online`'s.
    """
    n_steps = len(schedule.gap) - 1
    traj = Trajectory.empty(model, n_steps)
    N = model.N
    nd = model.n_droppers
    S = np.zeros(2 * N)
    S[:N] = start.u
    f = start.forces.copy()
    active = start.active
    traj.record(model, 0, start.u, f)
    s_, kappa, sigma = model.law()
    G = np.empty((1 + nd, 1 + nd))
    G[1:, 1:] = offline.dropper_dropper
    bank = offline.bank
    lo, hi, off = bank.lo.tolist(), bank.hi.tolist(), bank.off.tolist()
    vals = bank.vals
    wire_cols = offline.wire_cols.tolist()
    w_list = schedule.w.tolist()
    hc = offline.head_col
    h_lo, h_hi, h_off = lo[hc], hi[hc], off[hc]
    h_vals = vals[h_off : h_off + h_hi - h_lo]
    d_cols = offline.dropper_cols.tolist()
    Rc, slot = offline.contact_dropper, offline.element_slot
    H, solve = model.H, model.factor.solve
    f_const = model.f_const
    f_const2 = None if f_const is None else 2.0 * f_const  # in F_{n+1} and F_n
    i_up = model.i_up
    uplift = model.uplift
    n_it = 0
    for k in range(1, n_steps + 1):
        widx, w, gap = schedule.widx[k], schedule.w[k], schedule.gap[k]
        r = H @ S
        r[i_up] += 2.0 * uplift  # F_up in both F_{n+1} and F_n
        if f_const is not None:
            r += f_const2
        model.add_forces(r, f, schedule.widx[k - 1], schedule.w[k - 1])  # F_n
        u = solve(r)  # the history part K_eff^{-1} r_n
        y_h = model.observe(u, widx, w, gap)
        G[0, 0] = offline.compliance[k]
        if nd:
            cd = w @ Rc[slot[k]]
            G[0, 1:] = cd
            G[1:, 0] = cd
        f, active, it = solve_active_set(y_h, G, s_, kappa, sigma, active)
        n_it += it
        lam = f[0]
        if lam != 0.0:
            for c, wk in zip(wire_cols[k], w_list[k], strict=True):
                if c >= 0 and wk != 0.0:
                    a, b, o = lo[c], hi[c], off[c]
                    u[a:b] += (lam * wk) * vals[o : o + b - a]
            u[h_lo:h_hi] -= lam * h_vals
        for i in active.tolist():
            if i:
                c = d_cols[i - 1]
                a, b, o = lo[c], hi[c], off[c]
                u[a:b] += f[i] * vals[o : o + b - a]
        advance_state(model, S, u)
        traj.record(model, k, u, f)
    traj.u_final = S[:N].copy()
    traj.n_iterations = n_it
    traj.n_solves = n_steps
    traj.offline_s = offline.seconds
    traj.offline_bytes = offline.nbytes
    traj.n_responses = len(bank.lo)
    traj.n_offline_solves = offline.n_solves
    return traj
