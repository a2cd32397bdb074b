"""Assumed-mode shape functions and the modal integrals of one link.

Two families (Yao 1993 §"Simulation conditions"; Robotica 2009 eq. 20):

* ``pinned_pinned``: φ_j(x) = sin(jπx/L). The link frame joins the joint to
  the link tip (w(0) = w(L) = 0), so the joint angle is the chord angle.
* ``clamped_free``: cantilever eigenfunctions
  φ_j = cosh βx − cos βx − σ_j (sinh βx − sin βx), 1 + cos β_jL cosh β_jL = 0,
  normalised with φ_j(L) = ±2 as usual. The link frame is tangent to the link
  at the joint, so the joint angle is the hub angle.
* ``clamped_loaded``: eigenfunctions of the same clamped beam carrying at x = L a
  rigid tip load (mass m_t, first moment S_t = m_t d, rotary inertia J_t about the
  tip; :func:`clamped_loaded_roots`); zero load gives ``clamped_free``. The joint
  angle is the hub angle.

The kinetic energy of a link needs only the moments of ζ(x) = [1, x, φ_1(x),
…, φ_m(x)], Ξ = ∫ρ ζ ζᵀ dx, and the strain energy K = EI ∫ φ'' φ''ᵀ dx. They
are integrated by Gauss–Legendre quadrature of high order (exact to rounding
for these smooth functions).
"""

from __future__ import annotations

import numpy as np

_QUADRATURE_POINTS = 96


def clamped_free_roots(n: int) -> np.ndarray:
    """β_j L, the first ``n`` roots of 1 + cos z cosh z = 0."""
    roots = []
    for j in range(1, n + 1):
        z = (2 * j - 1) * np.pi / 2
        for _ in range(50):  # Newton on f(z) = cos z + 1/cosh z, well scaled
            f = np.cos(z) + 1.0 / np.cosh(z)
            df = -np.sin(z) - np.tanh(z) / np.cosh(z)
            step = f / df
            z -= step
            if abs(step) < 1e-15:
                break
        roots.append(z)
    return np.array(roots)


def _loaded_terms(z, mu, s1, j):
    """The boundary matrix of a clamped beam with a tip load, split by growth.

    W = A(cosh βx − cos βx) + B(sinh βx − sin βx) meets the root conditions W(0) =
    W'(0) = 0. At x = L (z = βL, β⁴ = ρω²/EI) the shear and moment conditions of the
    tip load, from the variation of T − V with the load's kinetic energy
    ½ [ẇ, ẇ'] [[m_t, S_t], [S_t, J_t]] [ẇ, ẇ']ᵀ at x = L, are::

        EI W'''(L) + ω² (m_t W(L) + S_t W'(L)) = 0
        EI W''(L)  − ω² (S_t W(L) + J_t W'(L)) = 0

    In μ = m_t/(ρL), s = S_t/(ρL²), j = J_t/(ρL³) they give a 2 × 2 matrix in (A, B)
    (the 4 × 4 boundary determinant of the general solution with the two root rows
    eliminated; the "cantilever with tip mass and rotary inertia" equation of Laura,
    Pombo & Susemihl 1974, J. Sound Vib. 37(2), and Blevins, Formulas for Natural
    Frequency and Mode Shape, table 8-1, case 13, with the first moment S_t added).
    With g = e^z/2 every entry is g·P_row + Q_entry (cosh and sinh share g); returned
    as (P1, P2, Q1a, Q1b, Q2a, Q2b, g).
    """
    c, sn = np.cos(z), np.sin(z)
    d = 0.5 * np.exp(-z)
    g = 0.5 * np.exp(np.minimum(z, 700.0))
    p1 = 1.0 + z * mu + z * z * s1
    p2 = 1.0 - z * z * s1 - z ** 3 * j
    q1a = (-d - sn) + z * mu * (d - c) + z * z * s1 * (sn - d)
    q1b = (d + c) - z * mu * (d + sn) + z * z * s1 * (d - c)
    q2a = (d + c) - z * z * s1 * (d - c) + z ** 3 * j * (d - sn)
    q2b = (sn - d) + z * z * s1 * (d + sn) - z ** 3 * j * (d - c)
    return p1, p2, q1a, q1b, q2a, q2b, g


def _loaded_determinant(z, mu, s1, j):
    """The boundary determinant divided by e^z/2 (its e^{2z} terms cancel exactly)."""
    p1, p2, q1a, q1b, q2a, q2b, g = _loaded_terms(z, mu, s1, j)
    return p1 * (q2b - q2a) + p2 * (q1a - q1b) + (q1a * q2b - q1b * q2a) / g


def clamped_loaded_roots(n: int, mu: float, s1: float, j: float) -> np.ndarray:
    """β_j L, the first ``n`` positive roots of the clamped-loaded boundary determinant
    (:func:`_loaded_terms`; dimensionless load μ, s, j), by a sign scan and Brent's method.

    The roots interlace with the clamped-free and clamped-clamped ones, one in each
    interval of width about π; the scan step (π/64, geometric below 1 for heavy loads,
    whose first root tends to 0) is far below that spacing.
    """
    from scipy.optimize import brentq
    roots, lo, top = [], 1e-6, (n + 2) * np.pi
    while len(roots) < n:
        grid = np.arange(lo, top, np.pi / 64)
        if lo < 1.0:
            grid = np.concatenate([np.geomspace(lo, 1.0, 400)[:-1], np.arange(1.0, top, np.pi / 64)])
        f = _loaded_determinant(grid, mu, s1, j)
        for a, b, fa, fb in zip(grid[:-1], grid[1:], f[:-1], f[1:]):
            if fa == 0.0:
                roots.append(a)
            elif fa * fb < 0.0:
                roots.append(brentq(_loaded_determinant, a, b, args=(mu, s1, j), xtol=1e-14, rtol=1e-15))
            if len(roots) == n:
                break
        lo, top = grid[-1], grid[-1] + n * np.pi
    return np.array(roots)


def _clamped_loaded(n, length, x, tip_load, density):
    """φ, φ', φ'' of :func:`clamped_loaded_roots`' modes, normalised to ∫φ² dx = L (the
    clamped-free normalisation) with the cosh βx − cos βx coefficient positive."""
    m_t, s_t, j_t = tip_load
    mu, s1, j = m_t / (density * length), s_t / (density * length ** 2), j_t / (density * length ** 3)
    z_roots = clamped_loaded_roots(n, mu, s1, j)
    p1, p2, q1a, q1b, q2a, q2b, g = _loaded_terms(z_roots, mu, s1, j)
    # null vector (A, B) of the larger row, divided by g: A = P + Q_b/g, B = −(P + Q_a/g);
    # g (A + B) = Q_b − Q_a is bounded (the growing part without cancellation)
    row1 = np.abs(p1) >= np.abs(p2)
    a = np.where(row1, p1 + q1b / g, p2 + q2b / g)
    b = -np.where(row1, p1 + q1a / g, p2 + q2a / g)
    grow_l = np.where(row1, q1b - q1a, q2b - q2a)
    sign = np.where(a < 0.0, -1.0, 1.0)
    a, b, grow_l = sign * a, sign * b, sign * grow_l
    beta = (z_roots / length)[:, None]

    def fields(xs):
        zx = beta * np.asarray(xs, dtype=float)
        grow = grow_l[:, None] * np.exp(zx - beta * length)  # (A + B) e^{βx}/2
        decay = 0.5 * (a - b)[:, None] * np.exp(-zx)         # (A − B) e^{−βx}/2
        c, s = np.cos(zx), np.sin(zx)
        aa, bb = a[:, None], b[:, None]
        return (grow + decay - aa * c - bb * s,
                beta * (grow - decay + aa * s - bb * c),
                beta ** 2 * (grow + decay + aa * c + bb * s))

    nodes, weights = np.polynomial.legendre.leggauss(_QUADRATURE_POINTS)
    phi_q = fields(0.5 * length * (nodes + 1.0))[0]
    scale = np.sqrt(length / ((phi_q ** 2) @ (0.5 * length * weights)))[:, None]
    return tuple(scale * f for f in fields(x))


def mode_shapes(kind: str, n: int, length: float, x, tip_load=(0.0, 0.0, 0.0),
                density: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ, φ', φ'' of the first ``n`` modes at points ``x``; each of shape (n, len(x)).

    ``tip_load`` = (m_t, S_t, J_t) and the link's ``density`` (kg/m) are read only by
    ``clamped_loaded``.
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if n == 0:
        empty = np.zeros((0, x.size))
        return empty, empty, empty
    if kind == "clamped_loaded":
        return _clamped_loaded(n, length, x, tip_load, density)
    if kind == "pinned_pinned":
        k = (np.arange(1, n + 1) * np.pi / length)[:, None]
        s, c = np.sin(k * x), np.cos(k * x)
        return s, k * c, -k**2 * s
    if kind == "clamped_free":
        beta = (clamped_free_roots(n) / length)[:, None]
        bl = beta * length
        sigma = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
        # (1 − σ) e^{βL} without cancellation or overflow
        e = np.exp(-bl)
        scaled = (np.sin(bl) - np.cos(bl) - e) / (0.5 * (1.0 - e * e) + np.sin(bl) * e)
        z = beta * x
        grow, decay = 0.5 * scaled * np.exp(z - bl), 0.5 * (1.0 + sigma) * np.exp(-z)
        ch_m_sh = grow + decay  # cosh z − σ sinh z
        sh_m_ch = grow - decay  # sinh z − σ cosh z
        trig = np.cos(z) - sigma * np.sin(z)
        trig_d = np.sin(z) + sigma * np.cos(z)
        phi = ch_m_sh - trig
        dphi = beta * (sh_m_ch + trig_d)
        ddphi = beta**2 * (ch_m_sh + trig)
        return phi, dphi, ddphi
    raise ValueError(f"unknown mode shape {kind!r}")


class LinkModes:
    """Modal data of one link: the moments Ξ, stiffness K and tip values."""

    def __init__(self, kind: str, n_modes: int, length: float, density: float, ei: float,
                 tip_load=(0.0, 0.0, 0.0)):
        self.kind, self.n_modes, self.length = kind, n_modes, length
        self.density, self.ei = density, ei
        #: (m_t, S_t, J_t) the clamped_loaded shapes are built for (ignored by the others)
        self.tip_load = tuple(float(v) for v in tip_load)
        nodes, weights = np.polynomial.legendre.leggauss(_QUADRATURE_POINTS)
        x = 0.5 * length * (nodes + 1.0)
        w = 0.5 * length * weights
        phi, _, ddphi = self.shapes(x)
        zeta = np.vstack([np.ones_like(x), x, phi])
        #: Ξ = ∫ρ ζ ζᵀ dx over ζ = [1, x, φ_1..φ_m]; Ξ[0,0] is the link mass.
        self.moments = density * (zeta * w) @ zeta.T
        #: modal stiffness EI ∫ φ''_j φ''_k dx (Robotica 2009 eq. 23)
        self.stiffness = ei * (ddphi * w) @ ddphi.T
        tip_phi, tip_dphi, _ = self.shapes([length])
        #: φ_j(L) and φ'_j(L): tip deflection and slope per unit modal amplitude
        self.tip_value, self.tip_slope = tip_phi[:, 0], tip_dphi[:, 0]

    def shapes(self, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """φ, φ', φ'' of this link's modes at ``x`` (:func:`mode_shapes`)."""
        return mode_shapes(self.kind, self.n_modes, self.length, x, self.tip_load, self.density)

    @property
    def modal_mass(self) -> np.ndarray:
        """∫ρ φ_j φ_k dx, the mass matrix of the modes in the link frame."""
        return self.moments[2:, 2:]

    def frequencies(self) -> np.ndarray:
        """Natural frequencies (rad/s) of the link with its frame held fixed."""
        if self.n_modes == 0:
            return np.zeros(0)
        from scipy.linalg import eigh
        return np.sqrt(eigh(self.stiffness, self.modal_mass, eigvals_only=True))
