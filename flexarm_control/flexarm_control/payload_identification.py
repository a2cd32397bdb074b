"""Online payload identification from measured modal amplitudes.

The quasi-static modal trajectory of a flexible arm along a known reference depends on the
payload it carries: f̄(t; m), the deflection the payload's (and the links') inertial and
coupling loads produce (Siciliano & Book's slow model). Given f̄ precomputed on a payload
grid m_0 < … < m_{G-1} at the control samples, the payload estimate is the least-squares fit

    m̂ = argmin_m  Σ_k ‖W (y_k − f̄(t_k; m))‖²,

with f̄(t; m) linear between grid points and y_k the measured (or observed) modal
amplitudes at sample k. The sums it needs, ⟨f_g, f_g⟩, ⟨f_g, f_{g+1}⟩, ⟨y, f_g⟩ and ⟨y, y⟩,
are accumulated sample by sample (:func:`accumulate`, allocation-free, compiled), so an
estimate (:func:`estimate`) costs O(G) whenever it is asked for.

The uncertainty is the Gauss–Newton standard deviation under a white residual,
σ_m² = σ̂² / Σ_k ‖W ∂f̄/∂m‖² with σ̂² = (residual sum of squares) / (n_samples · n_modes − 1).
The residual of a real run also holds the arm's vibration about f̄, which is not white:
the figure is a scale of the fit's sharpness, not a calibrated confidence interval.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np
from numba import njit

from flexarm_sim import jit_cache

__all__ = ["PayloadTemplates", "IdentifierSums", "PayloadEstimate", "templates_on_grid", "identifier_sums",
           "accumulate", "estimate", "PayloadIdentifier"]


class PayloadTemplates(NamedTuple):
    """f̄(t_k; m_g) on a payload grid, weighted."""
    masses: np.ndarray       # (G,) payload grid (kg), strictly increasing, G >= 2
    modes: np.ndarray        # (G, N, nf) quasi-static modal amplitudes at samples k = 0..N-1, times weights
    weights: np.ndarray      # (nf,) W: the scale of each amplitude in the fit


class IdentifierSums(NamedTuple):
    """The running sums of the least-squares fit (one set per trial)."""
    gram: np.ndarray         # (G,) Σ ‖f_g‖²
    gram_next: np.ndarray    # (G-1,) Σ ⟨f_g, f_{g+1}⟩
    cross: np.ndarray        # (G,) Σ ⟨y, f_g⟩
    totals: np.ndarray       # (2,) Σ ‖y‖², number of samples


class PayloadEstimate(NamedTuple):
    mass: float              # m̂ (kg); NaN before two samples are in
    std: float               # Gauss–Newton standard deviation of m̂ (kg); inf when undetermined
    residual_rms: float      # RMS of the weighted residual per amplitude
    samples: int             # samples in the fit


def templates_on_grid(modal_trajectory: Callable[[float], np.ndarray], masses: Sequence[float],
                      weights: Sequence[float] | None = None) -> PayloadTemplates:
    """Evaluate ``modal_trajectory(m) -> (N, nf)`` (f̄ at the control samples for payload m)
    on the grid ``masses``. Default weights: 1 / the largest |f̄| of each amplitude over the
    grid, so that every amplitude counts alike."""
    masses = np.asarray(masses, dtype=float)
    if masses.ndim != 1 or masses.size < 2 or not np.all(np.diff(masses) > 0) or not np.all(np.isfinite(masses)):
        raise ValueError("payload grid: at least two finite, strictly increasing masses are required")
    modes = np.stack([np.asarray(modal_trajectory(float(m)), dtype=float) for m in masses])
    if modes.ndim != 3 or not np.all(np.isfinite(modes)):
        raise ValueError("modal trajectory: each payload must give a finite (N, n_modes) array")
    if weights is None:
        scale = np.max(np.abs(modes), axis=(0, 1))
        weights = np.where(scale > 0, 1.0 / np.where(scale > 0, scale, 1.0), 0.0)
    weights = np.asarray(weights, dtype=float)
    if weights.shape != (modes.shape[2],) or np.any(weights < 0) or not np.all(np.isfinite(weights)):
        raise ValueError(f"weights: {modes.shape[2]} finite non-negative values are required")
    return PayloadTemplates(masses, np.ascontiguousarray(modes * weights), weights)


def identifier_sums(n_grid: int) -> IdentifierSums:
    """Zeroed sums for a grid of ``n_grid`` payloads."""
    return IdentifierSums(np.zeros(n_grid), np.zeros(n_grid - 1), np.zeros(n_grid), np.zeros(2))


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def accumulate(templates, sums, k, measured):
    """Add sample k's measured amplitudes ``measured`` (nf,) to the fit. Samples beyond the
    templates' end, or with a non-finite amplitude, are left out."""
    modes, w = templates.modes, templates.weights
    if k < 0 or k >= modes.shape[1]:
        return
    nf = modes.shape[2]
    for j in range(nf):
        if not np.isfinite(measured[j]):
            return
    yy = 0.0
    for j in range(nf):
        yj = w[j] * measured[j]
        yy += yj * yj
    sums.totals[0] += yy
    sums.totals[1] += 1.0
    n_grid = modes.shape[0]
    for g in range(n_grid):
        ff = 0.0
        yf = 0.0
        fn = 0.0
        for j in range(nf):
            f = modes[g, k, j]
            ff += f * f
            yf += w[j] * measured[j] * f
            if g + 1 < n_grid:
                fn += f * modes[g + 1, k, j]
        sums.gram[g] += ff
        sums.cross[g] += yf
        if g + 1 < n_grid:
            sums.gram_next[g] += fn


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def estimate(templates, sums):
    """(m̂, σ_m, residual RMS, samples) of the fit so far: the best point of each grid interval
    (a quadratic in the interpolation fraction), the best interval overall."""
    masses = templates.masses
    nf = templates.modes.shape[2]
    yy, n = sums.totals[0], sums.totals[1]
    if n < 2.0:
        return np.nan, np.inf, np.nan, int(n)
    best_cost, best_m, best_curv = np.inf, np.nan, 0.0
    for g in range(masses.shape[0] - 1):
        a_, b_, c_ = sums.gram[g], sums.gram_next[g], sums.gram[g + 1]
        p, r = sums.cross[g], sums.cross[g + 1]
        # cost(s) = yy - 2[(1-s) p + s r] + (1-s)^2 a + 2 s (1-s) b + s^2 c,  s in [0, 1]
        curv = a_ - 2.0 * b_ + c_                      # Σ ‖f_{g+1} - f_g‖²
        slope = 2.0 * (p - r) - 2.0 * (a_ - b_)        # d cost / ds at s = 0
        s = 0.0
        if curv > 0.0:
            s = min(1.0, max(0.0, -slope / (2.0 * curv)))
        elif slope < 0.0:
            s = 1.0
        cost = yy - 2.0 * ((1 - s) * p + s * r) + (1 - s) ** 2 * a_ + 2 * s * (1 - s) * b_ + s * s * c_
        if cost < best_cost:
            dm = masses[g + 1] - masses[g]
            best_cost, best_m, best_curv = cost, masses[g] + s * dm, curv / (dm * dm)
    dof = n * nf - 1.0
    sigma2 = max(best_cost, 0.0) / dof
    std = np.sqrt(sigma2 / best_curv) if best_curv > 0.0 else np.inf
    return best_m, std, np.sqrt(max(best_cost, 0.0) / (n * nf)), int(n)


class PayloadIdentifier:
    """The estimator of one trial: :meth:`update` each sample, :meth:`estimate` when wanted,
    :meth:`reset` at a new trial."""

    def __init__(self, templates: PayloadTemplates):
        self.templates = templates
        self.sums = identifier_sums(templates.masses.size)

    def reset(self) -> None:
        for a in self.sums:
            a[:] = 0.0

    def update(self, k: int, measured) -> None:
        measured = np.asarray(measured, dtype=float)
        if measured.shape != (self.templates.modes.shape[2],):
            raise ValueError(f"measured amplitudes: {self.templates.modes.shape[2]} values expected, "
                             f"got shape {measured.shape}")
        accumulate(self.templates, self.sums, int(k), measured)

    def estimate(self) -> PayloadEstimate:
        m, std, rms, n = estimate(self.templates, self.sums)
        return PayloadEstimate(float(m), float(std), float(rms), int(n))
