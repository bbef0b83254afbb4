"""Newmark's average acceleration method: a linear integrator and the direct reference.

``newmark_linear`` integrates ``M u'' + C u' + K u = F(t)`` for any (small) linear system;
the tests check it against the closed-form behaviour of the rule on one oscillator.

``integrate_direct`` is the reference for the coupled pantograph-catenary problem (Eq. 3):
Newmark on the full system with the constant matrix ``K_eff`` factorised once and the
contact and slack-dropper forces on the right-hand side, iterated to convergence inside each
step with full solves (a fixed-point iteration: forces -> full solve -> forces). The
iteration contracts because ``K_eff`` dominates both the penalty stiffness and each
dropper's stiffness (which ``K_eff`` contains); it is run to a tolerance near rounding.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike

from uqcat.dynamics.coupled import (
    ContactSchedule,
    CoupledModel,
    StaticStart,
    Trajectory,
    newmark_coefficients,
)


@dataclass(frozen=True)
class NewmarkResult:
    """Trajectory of ``newmark_linear``.

    Attributes
    ----------
    t : ndarray, shape (n_steps + 1,)
        Instants ``k dt`` [s].
    u, v, a : ndarray, shape (n_steps + 1, n)
        Displacement [m], velocity [m/s] and acceleration [m/s^2] at each instant.
    n_steps : int
        Steps taken.
    n_factorizations : int
        Factorisations of the effective stiffness (one).
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    n_steps: int
    n_factorizations: int


def newmark_linear(
    M: ArrayLike | sp.spmatrix,
    C: ArrayLike | sp.spmatrix,
    K: ArrayLike | sp.spmatrix,
    *,
    dt: float,
    n_steps: int,
    u0: np.ndarray,
    v0: np.ndarray | None = None,
    force: Callable[[int], np.ndarray] | np.ndarray | None = None,
    beta: float = 0.25,
    gamma: float = 0.5,
) -> NewmarkResult:
    """Integrate ``M u'' + C u' + K u = F`` (Eq. 3, linear) with Newmark's method.

    The effective stiffness ``K + a1 C + a0 M`` is factorised once; the initial
    acceleration solves the equation of motion at ``t = 0``.

    Parameters
    ----------
    M, C, K : array_like or sparse, shape (n, n)
        Mass [kg], damping [N s/m] and stiffness [N/m].
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    u0, v0 : ndarray, shape (n,)
        Initial displacement [m] and velocity [m/s] (zero if omitted).
    force : callable or ndarray, optional
        ``force(k)`` (n,) [N] at ``t = k dt``, or an array (n_steps + 1, n); zero if omitted.
    beta, gamma : float
        Newmark parameters (average acceleration by default).

    Returns
    -------
    NewmarkResult
    """
    M = sp.csc_matrix(np.atleast_2d(M) if not sp.issparse(M) else M)
    C = sp.csc_matrix(np.atleast_2d(C) if not sp.issparse(C) else C)
    K = sp.csc_matrix(np.atleast_2d(K) if not sp.issparse(K) else K)
    n = M.shape[0]
    c = newmark_coefficients(dt, beta=beta, gamma=gamma)
    if force is None:
        def F(k: int) -> np.ndarray:
            return np.zeros(n)
    elif callable(force):
        F = force
    else:
        farr = np.asarray(force, dtype=float).reshape(n_steps + 1, n)

        def F(k: int) -> np.ndarray:
            return farr[k]

    u = np.zeros((n_steps + 1, n))
    v = np.zeros((n_steps + 1, n))
    a = np.zeros((n_steps + 1, n))
    u[0] = u0
    v[0] = 0.0 if v0 is None else v0
    a[0] = spla.spsolve(M, F(0) - C @ v[0] - K @ u[0]) if n > 1 else (
        (F(0) - C @ v[0] - K @ u[0]) / M[0, 0]
    )
    solve = spla.factorized((K + c.a1 * C + c.a0 * M).tocsc())
    for k in range(n_steps):
        rhs = (
            np.asarray(F(k + 1), dtype=float)
            + M @ (c.a0 * u[k] + c.a2 * v[k] + c.a3 * a[k])
            + C @ (c.a1 * u[k] + c.a4 * v[k] + c.a5 * a[k])
        )
        u[k + 1] = solve(rhs)
        a[k + 1] = c.a0 * (u[k + 1] - u[k]) - c.a2 * v[k] - c.a3 * a[k]
        v[k + 1] = v[k] + dt * ((1.0 - gamma) * a[k] + gamma * a[k + 1])
    return NewmarkResult(
        t=dt * np.arange(n_steps + 1), u=u, v=v, a=a, n_steps=n_steps, n_factorizations=1
    )


def advance_state(model: CoupledModel, S: np.ndarray, u_new: np.ndarray) -> None:
    """Replace ``S = [u; v]`` by the state at the next step given ``u_new`` (in place).

    Average acceleration: ``v' = (2 / dt) (u' - u) - v``.

    Parameters
    ----------
    model : CoupledModel
        Gives ``N`` and ``dt``.
    S : ndarray, shape (2 N,)
        Displacements [m] then velocities [m/s], modified.
    u_new : ndarray, shape (N,)
        Displacements at the next step [m].
    """
    N = model.N
    u, v = S[:N], S[N:]
    dv = u_new - u
    dv *= 2.0 / model.coef.dt
    dv -= v
    v[:] = dv
    u[:] = u_new


def integrate_direct(
    model: CoupledModel,
    schedule: ContactSchedule,
    start: StaticStart,
    *,
    rtol: float = 1e-13,
    max_iter: int = 1000,
) -> Trajectory:
    """Direct Newmark integration of the coupled problem with per-step force iteration.

    Each step: ``r = H [u_n; v_n] + F_n + F_up e_1`` (``F_n`` the previous step's contact
    and dropper forces, see :mod:`uqcat.dynamics.coupled`); then repeat
    ``u = K_eff^{-1} (r + E f)`` and ``f = law(y(u))`` (contact ``k_h max(0, penetration)``,
    dropper corrections ``max(0, -N_lin)``) until the largest change of ``f`` is below
    ``rtol`` times the force scale ``max(F_up, max N0, 1 N)``. The forces recorded at a
    step are those of its last solve.

    Parameters
    ----------
    model : CoupledModel
    schedule : ContactSchedule
        Contact points of the ``n_steps + 1`` instants.
    start : StaticStart
        State and forces at the first instant.
    rtol : float
        Tolerance of the force iteration, relative to the force scale [-].
    max_iter : int
        Full solves allowed in one step.

    Returns
    -------
    Trajectory
        With ``n_iterations`` the total full solves inside the iterations and
        ``n_unconverged`` the steps that hit ``max_iter``.
    """
    n_steps = len(schedule.gap) - 1
    traj = Trajectory.empty(model, n_steps)
    N = model.N
    S = np.zeros(2 * N)
    S[:N] = start.u
    f = start.forces.copy()
    traj.record(model, 0, start.u, f)
    _, kappa, sigma = model.law()
    scale = max(abs(model.uplift), float(np.max(np.abs(model.dropper_n0), initial=0.0)), 1.0)
    tol = rtol * scale
    H, solve = model.H, model.factor.solve
    f_const = model.f_const
    f_const2 = None if f_const is None else 2.0 * f_const  # in F_{n+1} and F_n
    n_it = 0
    n_bad = 0
    for k in range(1, n_steps + 1):
        widx, w, gap = schedule.widx[k], schedule.w[k], schedule.gap[k]
        r = H @ S
        r[model.i_up] += 2.0 * model.uplift  # F_up in both F_{n+1} and F_n
        if f_const is not None:
            r += f_const2
        model.add_forces(r, f, schedule.widx[k - 1], schedule.w[k - 1])  # F_n
        for _ in range(max_iter):
            rhs = r.copy()
            model.add_forces(rhs, f, widx, w)
            u = solve(rhs)
            n_it += 1
            y = model.observe(u, widx, w, gap)
            f_new = kappa * np.maximum(0.0, sigma * y)
            change = np.max(np.abs(f_new - f))
            f_used = f
            f = f_new
            if change <= tol:
                break
        else:
            n_bad += 1
        advance_state(model, S, u)
        traj.record(model, k, u, f_used)
        f = f_used
    traj.u_final = S[:N].copy()
    traj.n_iterations = n_it
    traj.n_solves = n_it
    traj.n_unconverged = n_bad
    return traj
