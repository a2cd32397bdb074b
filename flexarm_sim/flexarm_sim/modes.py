"""Assumed-mode shape functions and the modal integrals of one link.

Two families (Yao 1993 §"Simulation conditions"; Robotica 2009 eq. 20):

* ``pinned_pinned``: φ_j(x) = sin(jπx/L). The link frame joins the joint to
  the link tip (w(0) = w(L) = 0), so the joint angle is the chord angle.
* ``clamped_free``: cantilever eigenfunctions
  φ_j = cosh βx − cos βx − σ_j (sinh βx − sin βx), 1 + cos β_jL cosh β_jL = 0,
  normalised with φ_j(L) = ±2 as usual. The link frame is tangent to the link
  at the joint, so the joint angle is the hub angle.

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


def mode_shapes(kind: str, n: int, length: float, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """φ, φ', φ'' of the first ``n`` modes at points ``x``; each of shape (n, len(x))."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    if n == 0:
        empty = np.zeros((0, x.size))
        return empty, empty, empty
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

    def __init__(self, kind: str, n_modes: int, length: float, density: float, ei: float):
        self.kind, self.n_modes, self.length = kind, n_modes, length
        self.density, self.ei = density, ei
        nodes, weights = np.polynomial.legendre.leggauss(_QUADRATURE_POINTS)
        x = 0.5 * length * (nodes + 1.0)
        w = 0.5 * length * weights
        phi, _, ddphi = mode_shapes(kind, n_modes, length, x)
        zeta = np.vstack([np.ones_like(x), x, phi])
        #: Ξ = ∫ρ ζ ζᵀ dx over ζ = [1, x, φ_1..φ_m]; Ξ[0,0] is the link mass.
        self.moments = density * (zeta * w) @ zeta.T
        #: modal stiffness EI ∫ φ''_j φ''_k dx (Robotica 2009 eq. 23)
        self.stiffness = ei * (ddphi * w) @ ddphi.T
        tip_phi, tip_dphi, _ = mode_shapes(kind, n_modes, length, [length])
        #: φ_j(L) and φ'_j(L): tip deflection and slope per unit modal amplitude
        self.tip_value, self.tip_slope = tip_phi[:, 0], tip_dphi[:, 0]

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
