"""3D gradient-deficient ANCF cable element (12 coordinates), vectorised over elements.

Element coordinates ``e = [r_A, r_x,A, r_B, r_x,B]`` (position and slope at both nodes), cubic
Hermite interpolation ``r(xi) = S(xi) e`` with ``xi = s / L``, ``s`` the reference arc length and
``L`` the element's reference (unstretched) length:

    N1 = 1 - 3 xi^2 + 2 xi^3,   N2 = L (xi - 2 xi^2 + xi^3),
    N3 = 3 xi^2 - 2 xi^3,       N4 = L (-xi^2 + xi^3).

Strain energy (per element)

    U = L int_0^1 [ EA/2 eps^2 + EI/2 |r_ss|^2 ] d xi,    eps = (r_s . r_s - 1) / 2,

with the Green axial strain (as Project Chrono's ``ChElementCableANCF``, after Gerstmayr and
Shabana 2006) and the bending energy of the second derivative ``r_ss``, which equals the
curvature energy for the small strains (about 1e-3) and small curvatures of a tensioned
catenary wire. The bending part is then quadratic in ``e`` and its stiffness constant, and
the tangent stiffness below is the exact Hessian of ``U``.

All kernels accept complex coordinates and lengths so that derivatives with respect to the
reference length can be taken by complex step.
"""

from __future__ import annotations

import numpy as np

# 5-point Gauss-Legendre on [0, 1]: exact for the degree-6 integrand of the axial force.
_G5, _W5 = np.polynomial.legendre.leggauss(5)
XI5, W5 = 0.5 * (_G5 + 1.0), 0.5 * _W5
_G3, _W3 = np.polynomial.legendre.leggauss(3)
XI3, W3 = 0.5 * (_G3 + 1.0), 0.5 * _W3


def _d1(xi: np.ndarray, length: np.ndarray) -> np.ndarray:
    """D S / d s coefficients of the four blocks, shape (n_el, n_gp, 4)."""
    L = length[:, None]
    return np.stack(
        [
            (-6 * xi + 6 * xi**2) / L,
            np.broadcast_to(1 - 4 * xi + 3 * xi**2, L.shape[:1] + xi.shape),
            (6 * xi - 6 * xi**2) / L,
            np.broadcast_to(-2 * xi + 3 * xi**2, L.shape[:1] + xi.shape),
        ],
        axis=-1,
    )


def _d2(xi: np.ndarray, length: np.ndarray) -> np.ndarray:
    """d^2 S / d s^2 coefficients of the four blocks, shape (n_el, n_gp, 4)."""
    L = length[:, None]
    return np.stack(
        [
            (-6 + 12 * xi) / L**2,
            (-4 + 6 * xi) / L,
            (6 - 12 * xi) / L**2,
            (-2 + 6 * xi) / L,
        ],
        axis=-1,
    )


def _blocks_to_12(k4: np.ndarray) -> np.ndarray:
    """``k4`` (n, 4, 4) times the 3 x 3 identity: (n, 12, 12), ``[a i, b j] = k4[a, b] d_ij``.

    The shape functions act on each coordinate alike, so an element matrix is a 4 x 4 block
    of scalars repeated on the three coordinates.
    """
    n = len(k4)
    k = np.zeros((n, 4, 3, 4, 3))
    for i in range(3):
        k[:, :, i, :, i] = k4
    return k.reshape(n, 12, 12)


def _bending4(length: np.ndarray, ei: np.ndarray) -> np.ndarray:
    """The 4 x 4 block of :func:`bending_stiffness`, shape (n_el, 4, 4)."""
    d2 = _d2(XI3, length)  # (n, g, 4)
    return np.matmul((d2 * W3[None, :, None]).transpose(0, 2, 1), d2) * (ei * length)[:, None,
                                                                                         None]


def bending_stiffness(length: np.ndarray, ei: np.ndarray) -> np.ndarray:
    """Constant bending stiffness ``EI L int S_ss^T S_ss d xi``, shape (n_el, 12, 12)."""
    return _blocks_to_12(_bending4(length, ei))


def internal_force(
    e: np.ndarray, length: np.ndarray, ea: np.ndarray, ei: np.ndarray, *, tangent: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Elastic generalised force ``dU/de`` and its Hessian.

    Parameters
    ----------
    e : ndarray, shape (n_el, 12)
        Element coordinates [m, -].
    length : ndarray, shape (n_el,)
        Reference lengths [m].
    ea, ei : ndarray, shape (n_el,)
        Axial [N] and bending [N m^2] stiffness.
    tangent : bool
        Also return the tangent stiffness.

    Returns
    -------
    f : ndarray, shape (n_el, 12)
        Internal force [N, N m] (the gradient of the strain energy).
    k : ndarray, shape (n_el, 12, 12) or None
        Tangent stiffness (its Hessian).

    Notes
    -----
    Written with batched ``matmul`` on the 4 x 4 blocks of scalars rather than ``einsum``
    over the 12 coordinates (the statics evaluate it at every Newton step: about three times
    faster on the benchmark's 3,843 elements).
    """
    n = len(length)
    blocks = e.reshape(n, 4, 3)
    d1 = _d1(XI5, length)  # (n, g, 4)
    d1t = d1.transpose(0, 2, 1)  # (n, 4, g)
    rs = np.matmul(d1, blocks)  # r_s at Gauss points (n, g, 3)
    eps = 0.5 * (np.sum(rs * rs, axis=2) - 1.0)
    wl = W5[None, :] * (ea * length)[:, None]  # (n, g)
    d1t_eps = d1t * (wl * eps)[:, None, :]  # (n, 4, g)
    kb4 = _bending4(length, ei)
    # L EA int eps S_s^T r_s + EI L int S_ss^T S_ss e
    f = (np.matmul(d1t_eps, rs) + np.matmul(kb4, blocks)).reshape(n, 12)
    if not tangent:
        return f, None
    # d2U/de2 = L EA int [ (S_s^T r_s)(S_s^T r_s)^T + eps S_s^T S_s ] + bending
    g = (d1[:, :, :, None] * rs[:, :, None, :]).reshape(n, len(XI5), 12)
    k = np.matmul(g.transpose(0, 2, 1) * wl[:, None, :], g)
    k += _blocks_to_12(np.matmul(d1t_eps, d1) + kb4)
    return f, k


def axial_force(e: np.ndarray, length: np.ndarray, ea: np.ndarray, xi: float = 0.5) -> np.ndarray:
    """Magnitude of the axial force ``EA eps |r_s|`` at ``xi`` [N], shape (n_el,)."""
    n = len(length)
    d1 = _d1(np.array([xi]), length)[:, 0, :]  # (n, 4)
    rs = np.einsum("na,nai->ni", d1, e.reshape(n, 4, 3))
    rr = np.einsum("ni,ni->n", rs, rs)
    return ea * 0.5 * (rr - 1.0) * np.sqrt(rr)


def mean_axial_force(e: np.ndarray, length: np.ndarray, ea: np.ndarray) -> np.ndarray:
    """Axial force ``EA eps |r_s|`` averaged over each element (5-point Gauss) [N], (n_el,)."""
    n = len(length)
    rs = np.matmul(_d1(XI5, length), e.reshape(n, 4, 3))  # (n, g, 3)
    rr = np.sum(rs * rs, axis=2)
    return (0.5 * (rr - 1.0) * np.sqrt(rr)) @ W5 * ea


def mass_matrix(length: np.ndarray, mass_per_length: np.ndarray) -> np.ndarray:
    """Consistent mass matrix ``rho A L int S^T S d xi``, shape (n_el, 12, 12) [kg, kg m]."""
    L = length[:, None, None]
    m4 = np.empty((len(length), 4, 4))
    m4[:, 0, 0] = m4[:, 2, 2] = 13 / 35
    m4[:, 0, 1] = m4[:, 1, 0] = 11 / 210 * L[:, 0, 0]
    m4[:, 0, 2] = m4[:, 2, 0] = 9 / 70
    m4[:, 0, 3] = m4[:, 3, 0] = -13 / 420 * L[:, 0, 0]
    m4[:, 1, 1] = m4[:, 3, 3] = L[:, 0, 0] ** 2 / 105
    m4[:, 1, 2] = m4[:, 2, 1] = 13 / 420 * L[:, 0, 0]
    m4[:, 1, 3] = m4[:, 3, 1] = -L[:, 0, 0] ** 2 / 140
    m4[:, 2, 3] = m4[:, 3, 2] = -11 / 210 * L[:, 0, 0]
    m4 *= (mass_per_length * length)[:, None, None]
    return _blocks_to_12(m4)


def gravity_force(length: np.ndarray, mass_per_length: np.ndarray, g: float) -> np.ndarray:
    """Generalised weight ``rho A g L [1/2, L/12, 1/2, -L/12]`` on z, shape (n_el, 12) [N].

    Downwards: the z entries are negative.
    """
    n = len(length)
    w = mass_per_length * g * length
    f = np.zeros((n, 4, 3), dtype=np.result_type(w, float))
    f[:, 0, 2] = -w / 2
    f[:, 1, 2] = -w * length / 12
    f[:, 2, 2] = -w / 2
    f[:, 3, 2] = w * length / 12
    return f.reshape(n, 12)
