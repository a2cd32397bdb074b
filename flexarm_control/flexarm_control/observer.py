"""Sliding-mode observer of the modal rates (MLCC paper eq. 32–41).

From eq. 2-I, q̈_r = M_rr⁻¹ (u − M_rf q̈_f − N_r); into eq. 2-II::

    [M_ff − M_fr M_rr⁻¹ M_rf] q̈_f = −N_f + M_fr M_rr⁻¹ N_r − M_fr M_rr⁻¹ u     (eq. 33, checked)

so f̂ (eq. 34–35) is the flexible block of the forward dynamics M⁻¹([u; 0] − N)
(the same number, computed here by one Cholesky solve of the full M) at
(q_r, q̇_r, measured q_f, x̂_2) with the applied (clamped) torque. The observer::

    x̂̇1 = x̂2 + k11 x̃1 + k12 sign(x̃1),  x̂̇2 = f̂ + k21 x̃1 + k22 sign(x̃1),  x̃1 = q_f − x̂1

Discretisation: explicit Euler of k12 sign(·) with k12 dt = 100 chatters and
diverges. We use the implicit (backward-Euler) discretisation of the set-valued
sign (Acary & Brogliato 2010): x̂1⁺ = x̂1 + dt (x̂2 + k11 e⁺ + k12 σ⁺),
e⁺ = y⁺ − x̂1⁺ with σ⁺ ∈ Sign(e⁺), i.e. with z = y⁺ − x̂1 − dt x̂2::

    (1 + dt k11) e⁺ + dt k12 σ = z
    |z| ≤ dt k12  →  e⁺ = 0, σ = z/(dt k12)          (on the sliding surface)
    otherwise     →  σ = sign z, e⁺ = (z − dt k12 σ)/(1 + dt k11)
    x̂1⁺ = y⁺ − e⁺,  x̂2⁺ = x̂2 + dt (f̂ + k21 e⁺ + k22 σ)

which is stable for any gain and reaches e = 0 in finite steps. Consequence:
on the surface, σ = z/(dt k12) ≈ x̃2/k12 (the Filippov equivalent injection),
so x̃̇2 ≈ f̃ − (k22/k12) x̃2: the velocity error decays at rate k22/k12, i.e.
1 s⁻¹ with the paper's gains k12 = k22 = 1e5 — the same as in continuous time;
the k21 term vanishes on the surface. With the paper's gains the estimate error
along the default trajectory stays as large as q̇_f itself, and with a nominal
payload heavier than the plant's the model bias f̃ makes x̂2 drift, feed back
through the Coriolis terms of f̂ and N̂, and the loop diverges.
DEFAULT_OBSERVER_GAINS therefore keeps k11, k21, k22 of the paper and lowers
k12 to 1e3 (rate k22/k12 = 100 s⁻¹; sliding needs |x̃2| < k12, amply true), and
the mismatch cases track (tests/test_smc.py). PAPER_OBSERVER_GAINS holds the paper's set.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels

from .defaults import DEFAULT_OBSERVER_GAINS
from .nominal import NominalModel


class ObserverGains(NamedTuple):
    """Gains of eq. 35 and the sample period of its discretisation."""
    k11: float
    k12: float
    k21: float
    k22: float
    dt: float


@njit(cache=True, nogil=True, inline='always')
def flex_accel(M, h, u, out, ws, km):
    """f̂ of eq. 34: the flexible block of M⁻¹([u; 0] − h) (equal to the Schur form of eq. 33);
    the sizes from the model's kernel model ``km``, known at compile time.

    M is overwritten by its Cholesky factor (lower triangle)."""
    n = len(km.dims)
    nj = len(km.joint_dims)
    b, x = ws.b_n, ws.x_n
    for i in range(n):
        b[i] = -h[i]
    for i in range(nj):
        b[i] += u[i]
    kernels.cholesky_factor_n(M, n)
    kernels.cholesky_solve_n(M, b, x, n)
    for i in range(n - nj):
        out[i] = x[nj + i]


@njit(cache=True, nogil=True, inline='always')
def observer_update(y, xh1, xh2, fhat, gains):
    """One implicit (backward-Euler) step of eq. 35 with the measurement y⁺; updates xh1, xh2."""
    dt, k11, k12, k21, k22 = gains.dt, gains.k11, gains.k12, gains.k21, gains.k22
    for i in range(y.shape[0]):
        z = y[i] - xh1[i] - dt * xh2[i]
        thr = dt * k12
        if abs(z) <= thr:
            e = 0.0
            sig = z / thr if thr > 0.0 else 0.0
        else:
            sig = 1.0 if z > 0.0 else -1.0
            e = (z - thr * sig) / (1.0 + dt * k11)
        xh1[i] = y[i] - e
        xh2[i] = xh2[i] + dt * (fhat[i] + k21 * e + k22 * sig)


class SlidingModeObserver:
    """MLCC eq. 35 with the implicit discretisation of sign (see the module doc).

    The estimates x1 (q̂_f), x2 (q̂̇_f) and the stored f̂ are arrays updated in place."""

    def __init__(self, arm: FlexibleArm, control_period, *, k11=DEFAULT_OBSERVER_GAINS["k11"],
                 k12=DEFAULT_OBSERVER_GAINS["k12"], k21=DEFAULT_OBSERVER_GAINS["k21"],
                 k22=DEFAULT_OBSERVER_GAINS["k22"], payload=None):
        self.model = NominalModel(arm, payload)
        self.dt = float(control_period)
        self.gains = ObserverGains(float(k11), float(k12), float(k21), float(k22), self.dt)
        if min(self.gains[:4]) < 0.0:
            raise ValueError("observer gains must be >= 0")
        nf = self.model.nf
        self.x1, self.x2, self.fhat = np.zeros(nf), np.zeros(nf), np.zeros(nf)
        self._ws = self.model.workspace()

    def reset(self, q_f=None, qd_f=None):
        """Estimates back to q_f, qd_f (default 0) and f̂ = 0."""
        self.x1[:] = 0.0 if q_f is None else q_f
        self.x2[:] = 0.0 if qd_f is None else qd_f
        self.fhat[:] = 0.0

    def f_hat(self, q_r, qd_r, q_f, u):
        """f̂(x_r, x_1, x̂_2) of eq. 35 at the current estimate x̂_2."""
        ws = self._ws
        _, _, M, h = self.model.evaluate(np.concatenate([q_r, q_f]), np.concatenate([qd_r, self.x2]), ws)
        out = np.empty(self.model.nf)
        flex_accel(M, h, np.ascontiguousarray(u, float), out, ws, self.model.data.km)
        return out

    def update(self, q_f_meas):
        """Advance one period with the new measurement y⁺ and the stored f̂."""
        observer_update(np.ascontiguousarray(q_f_meas, float), self.x1, self.x2, self.fhat,
                        self.gains)
        return self.x1, self.x2

    def set_input(self, q_r, qd_r, q_f_meas, u):
        """Store f̂ at the current state for the applied torque u held over the next period."""
        self.fhat[:] = self.f_hat(q_r, qd_r, q_f_meas, u)


jit_cache.refresh_on_change(__name__, depends_on=(kernels,))
