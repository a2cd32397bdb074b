"""Rigid forward kinematics of a planar serial arm (the desired tip of a joint reference)."""

from __future__ import annotations

import numpy as np


def planar_fk(q, lengths) -> np.ndarray:
    """Tip position of a rigid planar n-link arm with relative joint angles.

    ``q`` has shape (..., n), ``lengths`` (n,) or broadcastable to q (per-row lengths);
    returns shape (..., 2) with
    ``x = sum_i L_i cos(q_1+..+q_i)``, ``y = sum_i L_i sin(q_1+..+q_i)``
    (MLCC paper eq. 22 with the deflections set to zero).
    """
    q = np.asarray(q, dtype=float)
    L = np.asarray(lengths, dtype=float)
    L = L.reshape(-1) if L.ndim <= 1 else L
    if q.shape[-1:] != L.shape[-1:]:
        raise ValueError(
            f'need one link length per joint: q has {q.shape[-1:] or "no"} joints, '
            f'{L.size} lengths given')
    out = np.empty(q.shape[:-1] + (2,))
    x, y = out[..., 0], out[..., 1]
    phi = q[..., 0].copy()  # q_1 + .. + q_i, one joint at a time (contiguous columns: faster)
    np.multiply(L[..., 0], np.cos(phi), out=x)
    np.multiply(L[..., 0], np.sin(phi), out=y)
    for i in range(1, q.shape[-1]):
        phi += q[..., i]
        x += L[..., i] * np.cos(phi)
        y += L[..., i] * np.sin(phi)
    return out
