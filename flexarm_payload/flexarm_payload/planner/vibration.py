"""Minimum-vibration motion and modal power spectra (Robotica 2009 Section 5.5, Fig. 22)."""

from __future__ import annotations

import numpy as np

from .problem import Weights
from .solve import OptimalSolution, SolveSettings, solve_optimal


def minimum_vibration(arm, q0, qf, tf=1.0, w_modes=(0.0, 50.0, 500.0), r=1.0):
    """Paper Section 5.5: R = diag(r), W1 = 0, W2 = diag(0, …, w, …) on the modal rates, no
    torque bounds; solved in order of ``w_modes``, each warm-started from the previous one.
    Returns {w: OptimalSolution}."""
    n, nj = arm.n_dof, arm.n_joints
    out, guess = {}, None
    for w in w_modes:
        w2 = np.zeros(n)
        w2[nj:] = w
        guess = solve_optimal(arm, q0, qf, tf, Weights(r=(r,) * nj, w1=np.zeros(n), w2=w2),
                              guess=guess, torque_limits=False,
                              settings=SolveSettings(tol=1e-4))
        out[w] = guess
    return out


def power_spectrum(sol: OptimalSolution, n_fft: int = 500):
    """Paper Fig. 22: |DFT|² / n_fft of each modal amplitude q_ij and rate dq_ij from an
    ``n_fft``-point FFT of the motion (uniform samples on [0, t_f]; Parseval: the sum over
    the full spectrum is Σ x²). Returns (frequencies in Hz, {name: power})."""
    n, nj = sol.x.shape[0] // 2, sol.u.shape[0]
    t = np.linspace(0.0, sol.tf, n_fft, endpoint=False)
    y = sol.sol.sol(t)
    freq = np.fft.rfftfreq(n_fft, d=t[1] - t[0])
    names = [f"{i + 1}{j + 1}" for i, m in enumerate(sol.problem.arm.modes_per_link) for j in range(m)]
    power = {}
    for k, ij in zip(range(nj, n), names):   # q_ij: link i, mode j (the paper's notation)
        power[f"q{ij}"] = np.abs(np.fft.rfft(y[k])) ** 2 / n_fft
        power[f"dq{ij}"] = np.abs(np.fft.rfft(y[n + k])) ** 2 / n_fft
    return freq, power
