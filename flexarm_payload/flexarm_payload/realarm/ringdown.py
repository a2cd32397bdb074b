"""Ring-down analysis: damped sinusoids fitted to a deflection signal where the references rest.

In every window where all references are constant (after each step of the rig's square
waves), each link's deflection signal y(τ), τ the time since the window's start, is fitted by
least squares (``scipy.optimize.least_squares``) with

    y(τ) = c + Σ_m e^{−σ_m τ} (a_m cos ω_m τ + b_m sin ω_m τ),   m = 1..n_components,

started from the peak of the windowed spectrum (then of the residual for a second
component). Reported per component: natural frequency f = √(ω² + σ²)/2π (Hz), damping ratio
ζ = σ/√(ω² + σ²), amplitude √(a² + b²), each with a standard error from the Gauss–Newton
covariance s²(JᵀJ)⁻¹ (s² = residual variance). The residuals of a filtered signal are
correlated, so these errors are lower bounds.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

#: the band searched for a mode (Hz)
BAND = (0.5, 20.0)


class Component(NamedTuple):
    frequency_hz: float
    frequency_std: float
    damping: float
    damping_std: float
    amplitude: float


class WindowFit(NamedTuple):
    start: float                  # window start (s)
    end: float
    components: tuple             # one Component per mode band
    rms_residual: float           # of the fit, same unit as the signal


def constant_windows(t, references, min_duration: float = 1.0, skip: float = 0.0):
    """(start, end) times of the stretches where every reference column is constant, at least
    ``min_duration`` long after dropping ``skip`` seconds at their start."""
    refs = np.asarray(references, dtype=float).reshape(len(t), -1)
    still = np.all(np.diff(refs, axis=0) == 0.0, axis=1)  # sample k -> k+1 unchanged
    windows, k, n = [], 0, still.size
    while k < n:
        if not still[k]:
            k += 1
            continue
        j = k
        while j < n and still[j]:
            j += 1
        t0, t1 = t[k] + skip, t[j]
        if t1 - t0 >= min_duration:
            windows.append((float(t0), float(t1)))
        k = j
    return windows


def _model(p, tau, n):
    y = np.full(tau.shape, p[0])
    for m in range(n):
        s, w, a, b = p[1 + 4 * m: 5 + 4 * m]
        e = np.exp(-s * tau)
        y += e * (a * np.cos(w * tau) + b * np.sin(w * tau))
    return y


def _spectral_peak(tau, y, band=BAND) -> float:
    """ω (rad/s) of the largest peak of the Hann-windowed spectrum of y in ``band`` (Hz)."""
    dt = tau[1] - tau[0]
    z = (y - y.mean()) * np.hanning(y.size)
    nfft = 1 << int(math.ceil(math.log2(max(16 * y.size, 1024))))
    spec = np.abs(np.fft.rfft(z, nfft))
    f = np.fft.rfftfreq(nfft, dt)
    sel = (f >= band[0]) & (f <= band[1])
    return 2.0 * math.pi * float(f[sel][np.argmax(spec[sel])])


def _jac(p, tau, n):
    J = np.empty((tau.size, 1 + 4 * n))
    J[:, 0] = 1.0
    for m in range(n):
        s, w, a, b = p[1 + 4 * m: 5 + 4 * m]
        e, c, sn = np.exp(-s * tau), np.cos(w * tau), np.sin(w * tau)
        J[:, 1 + 4 * m] = -tau * e * (a * c + b * sn)
        J[:, 2 + 4 * m] = tau * e * (-a * sn + b * c)
        J[:, 3 + 4 * m] = e * c
        J[:, 4 + 4 * m] = e * sn
    return J


def _fit(tau, y, p0, n):
    """Levenberg–Marquardt (MINPACK) on all parameters, from ``p0``."""
    return least_squares(lambda p: _model(p, tau, n) - y, p0, jac=lambda p: _jac(p, tau, n),
                         method="lm", x_scale="jac")


#: the modes looked for (Hz): the 2DSFL's first and second closed-loop modes lie in these
MODE_BANDS = ((1.0, 3.5), (3.5, 10.0))
#: the start of the transient component: heavily damped, 1 Hz (the loop's settling after a step)
_TRANSIENT = (5.0, 2.0 * math.pi * 1.0)


def fit_ringdown(t, y, bands=MODE_BANDS, transient: bool = True) -> tuple[tuple, float]:
    """(one Component per band, rms residual): a fit of len(bands) damped sinusoids, each
    started at the spectral peak of its band, plus (``transient``) one heavily damped
    component for the loop's settling; component k is the mode of ``bands[k]``."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.size < 16 or not np.all(np.isfinite(y)):
        raise ValueError("a ring-down fit needs >= 16 finite samples")
    tau = t - t[0]
    amp = max(float(np.std(y)), 1e-12)
    p = [float(np.mean(y))]
    for band in bands:
        p += [1.0, _spectral_peak(tau, y, band), amp, 0.0]
    if transient:
        p += [*_TRANSIENT, amp, 0.0]
    n = len(bands) + int(transient)
    res = _fit(tau, y, np.array(p), n)
    p = res.x
    r = res.fun
    dof = max(y.size - p.size, 1)
    cov = float(r @ r) / dof * np.linalg.pinv(res.jac.T @ res.jac)
    comps = []
    for m in range(len(bands)):
        i = 1 + 4 * m
        s, w, a, b = p[i: i + 4]
        wn = math.hypot(w, s)
        # gradients of f = wn/2π and ζ = s/wn with respect to (s, w)
        gf = np.array([s, w]) / (wn * 2 * math.pi)
        gz = np.array([w * w, -s * w]) / wn**3
        c2 = cov[i:i + 2, i:i + 2]
        comps.append(Component(wn / (2 * math.pi), float(math.sqrt(max(gf @ c2 @ gf, 0.0))),
                               s / wn, float(math.sqrt(max(gz @ c2 @ gz, 0.0))), float(math.hypot(a, b))))
    return tuple(comps), float(math.sqrt(np.mean(r * r)))


def analyse(t, references, signals, *, bands=MODE_BANDS, min_duration: float = 1.0,
            skip: float = 0.2, max_duration: float = 2.0) -> list[list[WindowFit]]:
    """Fits per signal column (``signals`` (N, k)), per window of constant references: a list
    of k lists of :class:`WindowFit`. A window is cut to ``max_duration`` seconds."""
    t = np.asarray(t, dtype=float)
    signals = np.asarray(signals, dtype=float).reshape(len(t), -1)
    out = [[] for _ in range(signals.shape[1])]
    for t0, t1 in constant_windows(t, references, min_duration, skip):
        sel = (t >= t0) & (t <= min(t1, t0 + max_duration))
        for j in range(signals.shape[1]):
            comps, rms = fit_ringdown(t[sel], signals[sel, j], bands)
            out[j].append(WindowFit(t0, t1, comps, rms))
    return out


def summary(fits: list, mode: int = 0) -> dict:
    """Mode ``mode`` over the windows: median frequency and damping, their spread (standard
    deviation over windows), the median standard error of one fit, the median amplitude."""
    if not fits:
        return {"windows": 0}
    c = [w.components[mode] for w in fits]
    f = np.array([x.frequency_hz for x in c])
    z = np.array([x.damping for x in c])
    return {"windows": len(fits), "frequency_hz": float(np.median(f)),
            "frequency_spread_hz": float(np.std(f)), "frequency_std_hz": float(np.median([x.frequency_std for x in c])),
            "damping": float(np.median(z)), "damping_spread": float(np.std(z)),
            "damping_std": float(np.median([x.damping_std for x in c])),
            "amplitude": float(np.median([x.amplitude for x in c]))}
