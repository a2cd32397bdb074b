"""The canonical system of the indirect method, compiled (Robotica 2009 eq. 11-12).

Costates ψ̇ = −∂H/∂X (eq. 12) and the Newton Jacobian of the whole canonical system are EXACT
derivatives of the project's dynamics: :func:`flexarm_sim.symbolic.symbolic_mass_bias` is
evaluated once on CasADi symbols (M and h are affine in the payload mass, which stays a
parameter) and CasADi's algorithmic differentiation gives ∂H/∂X and ∂[Ẋ; ψ̇]/∂(X, ψ, U). The
functions are compiled to C once per arm and cached on disk (:func:`compiled`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from flexarm_sim.symbolic import symbolic_cholesky_solve, symbolic_mass_bias


def _cache_dir() -> Path:
    """Where compiled libraries are kept: ``$FLEXARM_CACHE``, else ``$XDG_CACHE_HOME/flexarm``."""
    if os.environ.get("FLEXARM_CACHE"):
        return Path(os.environ["FLEXARM_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "flexarm"


def compiled(functions, name):
    """The CasADi ``functions`` as one C library compiled with the system C compiler and cached
    by the hash of its source under ``$FLEXARM_CACHE`` (default ``~/.cache/flexarm``); the
    interpreted functions when no compiler is found or the build fails. Returns {name: Function}."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return {f.name(): f for f in functions}
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c")
        for f in functions:
            gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c")
        digest = hashlib.sha256(source.read_bytes()).hexdigest()[:16]
        library = _cache_dir() / f"{name}_{digest}.so"
        if not library.exists():
            partial = library.with_suffix(f".{os.getpid()}.tmp")
            try:
                library.parent.mkdir(parents=True, exist_ok=True)
                subprocess.run([cc, "-O1", "-shared", "-fPIC", "-o", str(partial), str(source), "-lm"],
                               check=True, capture_output=True)
                os.replace(partial, library)   # atomic: a concurrent build never sees half a file
            except (OSError, subprocess.CalledProcessError) as exc:
                if partial.exists():
                    partial.unlink()
                warnings.warn(f"compiling the canonical system failed ({exc}); using CasADi's "
                              "interpreter (slower)", RuntimeWarning)
                return {f.name(): f for f in functions}
    return {f.name(): ca.external(f.name(), str(library)) for f in functions}


class CanonicalSystem:
    """Compiled [Ẋ; ψ̇](y, U, p) of eq. 11–12 and its exact partial derivatives.

    y = [q, q̇, ψ1, ψ2] (4n), U the joint torques, p = [m_p, R, W1, W2, K2] (one compiled
    library per arm, whatever the payload and weights); H = L + ψ1ᵀq̇ + ψ2ᵀM⁻¹(BU − h),
    ψ̇ = −∂H/∂X at fixed U, plus σ ⊙ K2 on the joint rates (σ = RU + b, b = Bᵀ M⁻¹ ψ2; K2 = 0
    drops the term). Evaluated column-wise on (4n, m) arrays (one column per mesh point).
    """

    def __init__(self, km, i_p, n, nj):
        y = ca.SX.sym("y", 4 * n)
        u = ca.SX.sym("u", nj)
        p = ca.SX.sym("p", 1 + 2 * nj + 2 * n)
        m_p, R, W1, W2, K2 = ca.vertsplit(p, np.cumsum([0, 1, nj, n, n, nj]).tolist())
        q, v, lq, lv = y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:]
        M0, h0 = symbolic_mass_bias(km, 0.0, i_p, q, v)
        M1, h1 = symbolic_mass_bias(km, 1.0, i_p, q, v)
        M, h = M0 + m_p * (M1 - M0), h0 + m_p * (h1 - h0)   # exact: both are affine in m_p
        solved = symbolic_cholesky_solve(M, ca.horzcat(ca.vertcat(u, ca.SX.zeros(n - nj)) - h, lv))
        acc, b = solved[:, 0], solved[:nj, 1]
        L = 0.5 * (ca.dot(W1 * q, q) + ca.dot(W2 * v, v) + ca.dot(R * u, u))
        H = L + ca.dot(lq, v) + ca.dot(lv, acc)
        psi_dot = -ca.gradient(H, y[:2 * n])
        psi_dot[n:n + nj] += (R * u + b) * K2
        F = ca.vertcat(v, acc, psi_dot)
        self.n = n
        fns = compiled([ca.Function("canonical_b", [y, p], [b]),
                        ca.Function("canonical_F", [y, u, p], [F]),
                        ca.Function("canonical_partials", [y, u, p],
                                    [ca.jacobian(F, y), ca.jacobian(F, u), ca.jacobian(b, y)])],
                       "canonical")
        self.b, self.F, self.jac = fns["canonical_b"], fns["canonical_F"], fns["canonical_partials"]

    @staticmethod
    def parameters(m_p, R, W1, W2, K2):
        """The parameter vector p = [m_p, R, W1, W2, K2] of the compiled functions."""
        return np.concatenate([[m_p], R, W1, W2, K2])

    def partials(self, y, u, p):
        """∂F/∂y (4n, 4n, m), ∂F/∂U (4n, nj, m), ∂b/∂y (nj, 4n, m) at the columns of y."""
        m = y.shape[1]
        return tuple(np.asarray(a).reshape(a.shape[0], m, -1).transpose(0, 2, 1)
                     for a in self.jac(y, u, p))


_CANONICAL = {}


def canonical_system(km, i_p, n, nj) -> CanonicalSystem:
    """One :class:`CanonicalSystem` per arm model in this process (built on first use)."""
    digest = hashlib.sha256()
    for a in km:
        a = np.asarray(a, float)
        digest.update(repr(a.shape).encode() + np.ascontiguousarray(a).tobytes())
    key = (digest.hexdigest(), float(i_p), n, nj)
    if key not in _CANONICAL:
        _CANONICAL[key] = CanonicalSystem(km, i_p, n, nj)
    return _CANONICAL[key]
