"""The coupled catenary-pantograph system shared by both integrators.

The linear parts of the catenary (``LinearSystem``) and of the pantograph are uncoupled;
they interact only through the contact force and are disturbed only by the slack-dropper
corrections, both of which stay on the right-hand side (section 3). The full system has
``N = n + 3`` degrees of freedom: the catenary's free dofs in reverse Cuthill-McKee order,
then ``z1, z2, z3`` of the pantograph. Every index in this module refers to that order.

Newmark's average acceleration rule (beta = 1/4, gamma = 1/2) turns each step into
``K_eff u_{n+1} = F_{n+1} + M (a0 u_n + a2 v_n + a3 a_n) + C (a1 u_n + a4 v_n + a5 a_n)``
with the constant matrix ``K_eff = K + gamma/(beta dt) C + 1/(beta dt^2) M``. Because
Newmark satisfies the equation of motion at every step, ``M a_n = F_n - C v_n - K u_n``, and
with ``a3 = a4 = 1, a5 = 0`` the history part becomes

    r_n = (K_eff - 2 K) u_n + (4 / dt) M v_n + F_n,

which needs neither the acceleration nor a damping product: one sparse product
``H [u_n; v_n]`` per step, plus the (few) forces of the previous step ``F_n``. The velocity
follows from ``v_{n+1} = (2 / dt) (u_{n+1} - u_n) - v_n``. Both integrators use this form.

With Rayleigh damping on the catenary, ``K_eff`` ties ``K`` to ``M`` there, so that
``H`` is ``K_eff`` and ``M`` on those rows (:class:`TiedHistory`); ``K_eff u_n`` is the
previous step's right-hand side, and the compiled loop's product is the mass matrix's alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from uqcat.dynamics.banded import BandedCholesky, half_bandwidth, rcm_permutation
from uqcat.dynamics.contact import dropper_vectors, locate_contact
from uqcat.dynamics.kernels import BlockFactor, csr_arrays, mass_reach
from uqcat.dynamics.lcp import solve_active_set
from uqcat.dynamics.pantograph import Pantograph
from uqcat.dynamics.system import LinearSystem


@dataclass(frozen=True)
class NewmarkCoefficients:
    """Coefficients of Newmark's method in displacement form (Bathe's ``a0 ... a5``).

    Attributes
    ----------
    dt : float
        Time step [s].
    beta, gamma : float
        Newmark parameters [-].
    a0, a1, a2 : float
        ``1 / (beta dt^2)`` [1/s^2], ``gamma / (beta dt)`` [1/s] and ``1 / (beta dt)`` [1/s].
    a3, a4 : float
        ``1 / (2 beta) - 1`` and ``gamma / beta - 1`` [-].
    a5 : float
        ``dt / 2 (gamma / beta - 2)`` [s].
    """

    dt: float
    beta: float
    gamma: float
    a0: float
    a1: float
    a2: float
    a3: float
    a4: float
    a5: float


def newmark_coefficients(
    dt: float, *, beta: float = 0.25, gamma: float = 0.5
) -> NewmarkCoefficients:
    """Newmark coefficients for the time step ``dt``.

    Parameters
    ----------
    dt : float
        Time step [s], positive.
    beta, gamma : float
        Newmark parameters [-] (average acceleration by default).

    Returns
    -------
    NewmarkCoefficients

    Raises
    ------
    ValueError
        If ``dt`` is not positive.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    return NewmarkCoefficients(
        dt=dt,
        beta=beta,
        gamma=gamma,
        a0=1.0 / (beta * dt * dt),
        a1=gamma / (beta * dt),
        a2=1.0 / (beta * dt),
        a3=1.0 / (2.0 * beta) - 1.0,
        a4=gamma / beta - 1.0,
        a5=0.5 * dt * (gamma / beta - 2.0),
    )


@dataclass(frozen=True, eq=False)
class TiedHistory:
    """The history operator of the catenary's rows as ``K_eff`` and one mass product.

    On the catenary ``C = alpha_r M + beta_r K``, so ``K_eff = g K + c M`` with
    ``g = 1 + a1 beta_r`` and ``c = a0 + a1 alpha_r``, and the rows of ``Hu = K_eff - 2 K``
    are ``keff K_eff + mass M`` with ``keff = 1 - 2 / g`` and ``mass = 2 c / g``. A step's
    history is then ``keff (K_eff u_n) + M (mass u_n + a2 v_n)``, where ``K_eff u_n`` is the
    previous step's right-hand side: one product of ``M`` (6 entries a row on the
    benchmark) instead of ``H``'s 24. The pantograph's rows keep their own.

    Attributes
    ----------
    m_csr : tuple of ndarray
        CSR arrays (:func:`~uqcat.dynamics.kernels.csr_arrays`) of ``M``'s catenary rows,
        shape (n, N).
    tail_csr : tuple of ndarray
        CSR arrays of ``H``'s pantograph rows, shape (3, 2 N).
    keff, mass : float
        The coefficients of ``K_eff`` and ``M`` in ``Hu``'s catenary rows [-], [1/s^2].
    reach : int
        The farthest column of a row of ``M`` from its diagonal.
    """

    m_csr: tuple[np.ndarray, np.ndarray, np.ndarray]
    tail_csr: tuple[np.ndarray, np.ndarray, np.ndarray]
    keff: float
    mass: float
    reach: int


@dataclass(eq=False)
class CoupledModel:
    """Permuted full matrices, the factorised ``K_eff`` and the nonlinear-force data.

    Attributes
    ----------
    n, N : int
        Catenary free dofs and full dofs (``n + 3``).
    perm : ndarray of int, shape (n,)
        ``perm[i]`` is the catenary dof stored at position ``i``; ``inv`` is its inverse.
    M, C, K : csr_matrix, shape (N, N)
        Full matrices in the permuted order.
    factor : BandedCholesky
        ``K_eff`` factorised once.
    H : csr_matrix, shape (N, 2N)
        History operator ``[K_eff - 2 K, (4 / dt) M]``: ``H @ [u; v] + F_n`` is the known
        part of the step's right-hand side.
    i_up, i_head : int
        Full indices of ``z1`` (where ``F_up`` acts) and ``z3`` (the head).
    b_index, b_coef : ndarray, shape (n_d, 6)
        Dropper direction vectors in the permuted order (see ``contact.dropper_vectors``).
    dropper_k, dropper_n0 : ndarray, shape (n_d,)
        Dropper axial stiffness [N/m] and static tension of the linear law [N] (negative
        for a dropper slack in the static state).
    sa_index : ndarray of int, shape (n_sa,); sa_mask : bool ndarray, shape (n_sa,)
        Permuted vertical dof of each steady arm's contact-wire node (0 where that dof is
        fixed) and which of them are free.
    contact_stiffness, uplift : float
        Penalty stiffness of the contact ``k_h`` [N/m] and static uplift force ``F_up`` [N].
    coef : NewmarkCoefficients
    f_const : ndarray, shape (N,) or None
        Constant generalised force of the droppers already slack in the static state: their
        linear force ``N0 < 0`` is not part of the static balance (their real force there is
        zero), so the compensating force ``-min(0, N0 + k dl)`` is offset by ``min(0, N0)``,
        which makes the total dropper force increment ``max(0, N0 + k dl) - max(0, N0)``.
        ``None`` when every dropper is taut.
    """

    system: LinearSystem
    pantograph: Pantograph
    n: int
    N: int
    perm: np.ndarray
    inv: np.ndarray
    M: sp.csr_matrix
    C: sp.csr_matrix
    K: sp.csr_matrix
    factor: BandedCholesky
    H: sp.csr_matrix
    i_up: int
    i_head: int
    b_index: np.ndarray
    b_coef: np.ndarray
    dropper_k: np.ndarray
    dropper_n0: np.ndarray
    sa_index: np.ndarray
    sa_mask: np.ndarray
    contact_stiffness: float
    uplift: float
    coef: NewmarkCoefficients
    f_const: np.ndarray | None = None

    @property
    def n_droppers(self) -> int:
        """Number of droppers ``n_d``."""
        return len(self.dropper_k)

    @cached_property
    def blocks(self) -> BlockFactor:
        """``K_eff``'s factor by blocks of six columns, for the compiled kernels."""
        return BlockFactor.from_band(self.factor.ab)

    @cached_property
    def tied_history(self) -> TiedHistory:
        """``H`` as ``K_eff`` and one mass product (:class:`TiedHistory`).

        Raises
        ------
        ValueError
            If ``H``'s catenary rows are not ``keff K_eff + mass M`` to rounding (damping
            that is not Rayleigh's on the catenary).
        """
        coef, sysm, n, N = self.coef, self.system, self.n, self.N
        g = 1.0 + coef.a1 * sysm.beta_r
        c = coef.a0 + coef.a1 * sysm.alpha_r
        tie_keff, tie_mass = 1.0 - 2.0 / g, 2.0 * c / g
        Hu = self.H[:n, :N]
        misfit = Hu - (tie_keff * (Hu + 2.0 * self.K[:n]) + tie_mass * self.M[:n])
        scale = abs(Hu).max()
        if misfit.nnz and abs(misfit).max() > 1e-12 * scale:
            raise ValueError(
                "the catenary's damping is not C = alpha_r M + beta_r K: the history "
                f"operator differs from its Rayleigh form by {abs(misfit).max() / scale:.1e}")
        m_csr = csr_arrays(self.M[:n])
        return TiedHistory(m_csr, csr_arrays(self.H[n:]), tie_keff, tie_mass,
                           mass_reach(*m_csr[:2]))

    def keff_product(self, u: np.ndarray) -> np.ndarray:
        """``K_eff u`` (N,) from ``H``'s first half and ``K``."""
        return self.H[:, : self.N] @ u + 2.0 * (self.K @ u)

    def map_dofs(self, dofs: np.ndarray) -> np.ndarray:
        """Catenary dof indices (``-1`` = fixed) to permuted indices (``-1`` kept).

        Parameters
        ----------
        dofs : ndarray of int, any shape
            Free-dof indices of the catenary in its own order, ``-1`` where fixed.

        Returns
        -------
        ndarray of int, same shape
        """
        dofs = np.asarray(dofs, dtype=np.int64)
        return np.where(dofs >= 0, self.inv[np.maximum(dofs, 0)], -1)

    def law(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s, kappa, sigma)`` of the forces ``[contact, dropper_1, ..., dropper_nd]``.

        Each force is ``f_i = kappa_i max(0, sigma_i y_i)`` of its observation ``y_i``
        (:meth:`observe`), and ``y = y_h - s (E^T u_f)`` for the displacement ``u_f`` that
        the forces themselves cause: the penalty contact ``lambda = k_h max(0, penetration)``
        and the slack-dropper correction ``p_j = max(0, -N_lin,j)``.

        Returns
        -------
        s : ndarray, shape (1 + n_d,)
            ``[1, k_1, ..., k_nd]``: 1 for the penetration [m], the dropper stiffness [N/m]
            for the dropper forces.
        kappa : ndarray, shape (1 + n_d,)
            ``[k_h, 1, ..., 1]`` ([N/m], then [-]).
        sigma : ndarray, shape (1 + n_d,)
            ``[1, -1, ..., -1]``: contact acts on positive penetration, a correction on
            negative (compressive) linear dropper force.
        """
        nd = self.n_droppers
        s = np.concatenate([[1.0], self.dropper_k])
        kappa = np.concatenate([[self.contact_stiffness], np.ones(nd)])
        sigma = np.concatenate([[1.0], -np.ones(nd)])
        return s, kappa, sigma

    def observe(self, u: np.ndarray, widx: np.ndarray, w: np.ndarray, gap: float
                ) -> np.ndarray:
        """Penetration [m] and dropper linear forces [N], shape (1 + n_d,), at state ``u``.

        Parameters
        ----------
        u : ndarray, shape (N,)
            Displacements in the permuted order [m].
        widx : ndarray of int, shape (4,)
            Permuted wire dofs under the pantograph (a step of :class:`ContactSchedule`).
        w : ndarray, shape (4,)
            Their Hermite weights (0 on fixed dofs).
        gap : float
            Static wire height minus reference height at the contact point [m].

        Returns
        -------
        ndarray, shape (1 + n_d,)
            ``[z3 - gap - w . u_wire, N0_j - k_j b_j . u]``.
        """
        y = np.empty(1 + self.n_droppers)
        y[0] = u[self.i_head] - gap - w @ u[widx]
        y[1:] = self.dropper_n0 - self.dropper_k * np.einsum(
            "ij,ij->i", self.b_coef, u[self.b_index]
        )
        return y

    def add_forces(self, rhs: np.ndarray, f: np.ndarray, widx: np.ndarray, w: np.ndarray
                   ) -> None:
        """Add the generalised forces of ``f = [lambda, p_1, ..., p_nd]`` to ``rhs`` in place.

        ``lambda w`` on the wire dofs and ``-lambda`` on the head (``z3``), ``p_j b_j`` for
        every nonzero dropper force.

        Parameters
        ----------
        rhs : ndarray, shape (N,)
            Right-hand side [N], modified.
        f : ndarray, shape (1 + n_d,)
            Contact force and dropper corrections [N].
        widx : ndarray of int, shape (4,)
            Permuted wire dofs under the pantograph.
        w : ndarray, shape (4,)
            Their Hermite weights.
        """
        lam = f[0]
        if lam != 0.0:
            for i, wk in zip(widx.tolist(), w.tolist(), strict=True):
                rhs[i] += lam * wk
            rhs[self.i_head] -= lam
        act = np.flatnonzero(f[1:])
        if act.size:
            np.add.at(rhs, self.b_index[act].ravel(), (f[1 + act, None] * self.b_coef[act]).ravel())


def newmark_operators(M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, coef: NewmarkCoefficients
                      ) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """The average-acceleration operators of ``M a + C v + K u = F`` (Eq. 3).

    Parameters
    ----------
    M, C, K : sparse matrix, shape (N, N)
        Mass [kg], damping [N s/m] and stiffness [N/m].
    coef : NewmarkCoefficients
        Of the average acceleration rule (``a0 = 4 / dt^2``, ``a1 = 2 / dt``,
        ``a2 = 4 / dt``).

    Returns
    -------
    keff, Hu, Hv : csr_matrix, shape (N, N)
        ``K_eff = K + (2 / dt) C + (4 / dt^2) M`` (symmetrised) and the history operators
        ``Hu = K_eff - 2 K`` and ``Hv = (4 / dt) M``, so that ``K_eff u_{n+1} = Hu u_n +
        Hv v_n + F_{n+1} + F_n``.
    """
    keff = (K + coef.a1 * C + coef.a0 * M).tocsr()
    keff = ((keff + keff.T) * 0.5).tocsr()
    return keff, (keff - 2.0 * K).tocsr(), (coef.a2 * M).tocsr()


def build_coupled(
    system: LinearSystem,
    pantograph: Pantograph,
    *,
    dt: float,
    uplift: float,
    contact_stiffness: float,
) -> CoupledModel:
    """Assemble the permuted full system and factorise ``K_eff`` once (average acceleration).

    The catenary keeps its own dof order or takes reverse Cuthill-McKee's, whichever has the
    narrower band; the pantograph's three dofs follow. Damping is Rayleigh's,
    ``C = alpha_r M + beta_r K`` on the catenary (section 3), the pantograph's own ``C``.

    Parameters
    ----------
    system : LinearSystem
        The catenary linearised about its static state.
    pantograph : Pantograph
        The lumped-mass pantograph.
    dt : float
        Time step [s].
    uplift : float
        Static uplift force ``F_up`` on ``z1`` [N].
    contact_stiffness : float
        Penalty stiffness ``k_h`` of the contact [N/m], positive.

    Returns
    -------
    CoupledModel

    Raises
    ------
    ValueError
        If ``contact_stiffness`` or ``dt`` is not positive.
    """
    if not contact_stiffness > 0:
        raise ValueError(f"contact_stiffness must be positive, got {contact_stiffness!r}")
    coef = newmark_coefficients(dt)
    n = system.n_dofs
    N = n + 3
    Mc = sp.csr_matrix(system.M)
    Kc = sp.csr_matrix(system.K)
    # the narrower of the given order and reverse Cuthill-McKee: the catenary mesh numbers its
    # coordinates column by column, which on the benchmark gives a half bandwidth of 23
    # against RCM's 38 (a back-substitution 1.0 ms against 1.7 ms at 23,040 dofs)
    pattern = abs(Mc) + abs(Kc)
    perm = rcm_permutation(pattern)
    if half_bandwidth(pattern) <= half_bandwidth(pattern[perm][:, perm]):
        perm = np.arange(n)
    inv = np.empty(n, dtype=np.int64)
    inv[perm] = np.arange(n)

    def full(cat: sp.spmatrix, pan: np.ndarray) -> sp.csr_matrix:
        return sp.block_diag([sp.csr_matrix(cat)[perm][:, perm], sp.csr_matrix(pan)]).tocsr()

    Cc = system.alpha_r * Mc + system.beta_r * Kc
    M = full(Mc, pantograph.M)
    C = full(Cc, pantograph.C)
    K = full(Kc, pantograph.K)
    keff, Hu, Hv = newmark_operators(M, C, K, coef)
    factor = BandedCholesky(keff)
    H = sp.hstack([Hu, Hv]).tocsr()
    b_index, b_coef = dropper_vectors(system)
    b_index = np.where(np.asarray(system.dropper_dofs).reshape(-1, 6) >= 0, inv[b_index], 0)
    sa = np.asarray(system.steady_arm_dofs, dtype=np.int64)
    return CoupledModel(
        system=system,
        pantograph=pantograph,
        n=n,
        N=N,
        perm=perm,
        inv=inv,
        M=M,
        C=C,
        K=K,
        factor=factor,
        H=H,
        i_up=n,
        i_head=n + 2,
        b_index=b_index,
        b_coef=b_coef,
        dropper_k=np.asarray(system.dropper_k, dtype=float),
        dropper_n0=np.asarray(system.dropper_n0, dtype=float),
        sa_index=np.where(sa >= 0, inv[np.maximum(sa, 0)], 0),
        sa_mask=sa >= 0,
        contact_stiffness=float(contact_stiffness),
        uplift=float(uplift),
        coef=coef,
        f_const=_slack_offset(N, b_index, b_coef, np.asarray(system.dropper_n0, dtype=float)),
    )


def _slack_offset(N: int, b_index: np.ndarray, b_coef: np.ndarray, n0: np.ndarray
                  ) -> np.ndarray | None:
    """The constant force of statically slack droppers (see ``CoupledModel.f_const``).

    Parameters
    ----------
    N : int
        Full dofs.
    b_index, b_coef : ndarray, shape (n_d, 6)
        Dropper direction vectors in the permuted order.
    n0 : ndarray, shape (n_d,)
        Static dropper tensions of the linear law [N].

    Returns
    -------
    ndarray, shape (N,), or None
        ``sum_j min(0, N0_j) b_j`` [N]; ``None`` if no ``N0_j`` is negative.
    """
    slack = n0 < 0
    if not np.any(slack):
        return None
    f = np.zeros(N)
    np.add.at(f, b_index[slack].ravel(), (n0[slack, None] * b_coef[slack]).ravel())
    return f


@dataclass(frozen=True)
class ContactSchedule:
    """Contact points of every step in the permuted order.

    Attributes
    ----------
    element : ndarray of int, shape (n_steps + 1,)
        Contact-wire element under the pantograph.
    widx : ndarray of int, shape (n_steps + 1, 4)
        Permuted wire dofs ``[z_A, z_x,A, z_B, z_x,B]`` (fixed dofs replaced by 0, their
        weight is 0).
    w : ndarray, shape (n_steps + 1, 4)
        Hermite weights of those dofs (``[-]`` on heights, [m] on slopes).
    gap : ndarray, shape (n_steps + 1,)
        Static wire height minus reference height [m].
    dofs : ndarray of int, shape (n_steps + 1, 4)
        The permuted wire dofs with ``-1`` where fixed.
    """

    element: np.ndarray
    widx: np.ndarray
    w: np.ndarray
    gap: np.ndarray
    dofs: np.ndarray


def contact_schedule(model: CoupledModel, x: np.ndarray) -> ContactSchedule:
    """Locate the pantograph positions ``x`` on the contact wire.

    Parameters
    ----------
    model : CoupledModel
    x : ndarray, shape (n_steps + 1,)
        Pantograph positions along the track [m].

    Returns
    -------
    ContactSchedule

    Raises
    ------
    ValueError
        If a position lies outside the contact wire.
    """
    pts = locate_contact(model.system, x)
    dofs = model.map_dofs(pts.dofs)
    return ContactSchedule(
        element=pts.element,
        widx=np.where(dofs >= 0, dofs, 0),
        w=pts.weights,
        gap=pts.static_gap,
        dofs=dofs,
    )


def contact_vector(model: CoupledModel, widx: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Dense direction (N,) of the contact force: ``w`` on the wire, ``-1`` on the head.

    Parameters
    ----------
    model : CoupledModel
    widx : ndarray of int, shape (4,)
        Permuted wire dofs under the pantograph.
    w : ndarray, shape (4,)
        Their Hermite weights.

    Returns
    -------
    ndarray, shape (N,)
        ``e_c``, so that ``lambda e_c`` is the generalised contact force [N] of ``lambda``.
    """
    e = np.zeros(model.N)
    np.add.at(e, widx, w)
    e[model.i_head] = -1.0
    return e


def dropper_matrix(model: CoupledModel) -> np.ndarray:
    """Dense dropper directions ``[b_1 ... b_nd]``, shape (N, n_d).

    Parameters
    ----------
    model : CoupledModel

    Returns
    -------
    ndarray, shape (N, n_d)
        Column ``j`` is ``b_j``: ``-dir_j`` on the messenger clamp, ``+dir_j`` on the
        contact clamp [-].
    """
    B = np.zeros((model.N, model.n_droppers))
    cols = np.repeat(np.arange(model.n_droppers), 6)
    np.add.at(B, (model.b_index.ravel(), cols), model.b_coef.ravel())
    return B


@dataclass(frozen=True)
class StaticStart:
    """Static state of the coupled system at the first position.

    Attributes
    ----------
    u : ndarray, shape (N,)
        Displacements from the catenary's static state, in the permuted order [m].
    forces : ndarray, shape (1 + n_d,)
        ``[lambda, p_1 ... p_nd]`` [N].
    active : ndarray of int
        Indices of the nonzero entries of ``forces``.
    n_iterations : int
        Active-set iterations.
    """

    u: np.ndarray
    forces: np.ndarray
    active: np.ndarray
    n_iterations: int


def static_start(model: CoupledModel, widx: np.ndarray, w: np.ndarray, gap: float
                 ) -> StaticStart:
    """Linear static equilibrium ``K u = F_up e_1 + lambda e_c + sum p_j b_j`` (Eq. 3, static).

    The pantograph stands under ``F_up`` at the first contact point; contact and slack
    droppers are solved exactly by the same piecewise-linear solver as a time step, here
    with the static compliance ``K^{-1}`` (one more factorisation). The compliance is
    formed only for the force directions the active-set iteration visits (the contact and
    the droppers that the static contact force slackens, usually none): one
    back-substitution each, where the whole ``(1 + n_d)``-square compliance would take
    ``1 + n_d`` of them and a dense product.

    Parameters
    ----------
    model : CoupledModel
    widx : ndarray of int, shape (4,)
        Permuted wire dofs under the pantograph at the first position.
    w : ndarray, shape (4,)
        Their Hermite weights.
    gap : float
        Static wire height minus reference height there [m].

    Returns
    -------
    StaticStart
    """
    Kfac = BandedCholesky(((model.K + model.K.T) * 0.5).tocsr())
    F = np.zeros(model.N)
    F[model.i_up] = model.uplift
    if model.f_const is not None:
        F += model.f_const
    uF = Kfac.solve(F)
    responses: dict[int, np.ndarray] = {}

    def direction(j: int) -> np.ndarray:
        """Force direction ``j`` (N,): ``e_c`` for 0, ``b_j`` otherwise."""
        e = np.zeros(model.N)
        if j == 0:
            np.add.at(e, widx, w)
            e[model.i_head] = -1.0
        else:
            np.add.at(e, model.b_index[j - 1], model.b_coef[j - 1])
        return e

    def observe_direction(x: np.ndarray) -> np.ndarray:
        """``E^T x``: the contact and dropper components of a displacement (1 + n_d,)."""
        y = np.empty(1 + model.n_droppers)
        y[0] = w @ x[widx] - x[model.i_head]
        y[1:] = np.einsum("ij,ij->i", model.b_coef, x[model.b_index])
        return y

    def columns(idx: np.ndarray) -> np.ndarray:
        """Compliance columns ``E^T K^{-1} e_j``, shape (1 + n_d, len(idx))."""
        for j in idx.tolist():
            if j not in responses:
                responses[j] = Kfac.solve(direction(j))
        return np.column_stack([observe_direction(responses[j]) for j in idx.tolist()])

    s, kappa, sigma = model.law()
    y_h = model.observe(uF, widx, w, gap)
    f, active, n_it = solve_active_set(y_h, columns, s, kappa, sigma,
                                       np.flatnonzero(sigma * y_h > 0))
    u = uF.copy()
    for j in active.tolist():
        u += f[j] * responses[j]
    return StaticStart(u=u, forces=f, active=active, n_iterations=n_it)


@dataclass
class Trajectory:
    """What an integrator records at each of ``n_steps + 1`` instants, plus its counters.

    Attributes
    ----------
    contact_force : ndarray, shape (n_steps + 1,)
        Contact force ``lambda`` [N].
    pantograph_z : ndarray, shape (n_steps + 1, 3)
        ``z1, z2, z3`` of the pantograph [m].
    steady_arm_uplift : ndarray, shape (n_steps + 1, n_sa)
        Vertical displacement of each steady arm's contact-wire node from the static state
        [m] (0 where that dof is fixed).
    dropper_slack : ndarray of int, shape (n_steps + 1,)
        Droppers with a nonzero correction force (slack).
    u_final : ndarray, shape (N,)
        Displacements after the last step, permuted order [m].
    n_iterations, n_solves, n_unconverged : int
        Iterations of the force problem (full solves of the direct integration,
        active-set iterations of the Online stage), solves with ``K_eff`` and steps whose
        iteration did not converge (direct integration only).
    offline_s, offline_bytes, n_responses, n_offline_solves : float, int, int, int
        Offline stage time [s], memory [bytes], stored unit responses and the local
        back-substitutions that made them (Offline/Online only).
    """

    contact_force: np.ndarray
    pantograph_z: np.ndarray
    steady_arm_uplift: np.ndarray
    dropper_slack: np.ndarray
    u_final: np.ndarray
    n_iterations: int = 0
    n_solves: int = 0
    n_unconverged: int = 0
    offline_s: float = 0.0
    offline_bytes: int = 0
    n_responses: int = 0
    n_offline_solves: int = 0

    @classmethod
    def empty(cls, model: CoupledModel, n_steps: int) -> Trajectory:
        """A zeroed record of ``n_steps + 1`` instants for ``model``."""
        return cls(
            contact_force=np.zeros(n_steps + 1),
            pantograph_z=np.zeros((n_steps + 1, 3)),
            steady_arm_uplift=np.zeros((n_steps + 1, len(model.sa_index))),
            dropper_slack=np.zeros(n_steps + 1, dtype=np.int64),
            u_final=np.zeros(model.N),
        )

    def record(self, model: CoupledModel, k: int, u: np.ndarray, f: np.ndarray) -> None:
        """Store instant ``k`` from the state ``u`` (N,) [m] and forces ``f`` (1 + n_d,) [N]."""
        self.contact_force[k] = f[0]
        self.pantograph_z[k] = u[model.n :]
        self.steady_arm_uplift[k] = np.where(model.sa_mask, u[model.sa_index], 0.0)
        self.dropper_slack[k] = np.count_nonzero(f[1:])
