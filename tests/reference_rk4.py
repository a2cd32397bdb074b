"""An independent classical RK4 in numpy, the reference the compiled integrator is tested against."""

import numpy as np


def rk4_reference(f, x, dt, substeps):
    """x advanced by dt with ``substeps`` classical RK4 steps of ẋ = f(x) (f: numpy, any form)."""
    z, hs = np.array(x, dtype=float), dt / substeps
    for _ in range(substeps):
        k1 = f(z)
        k2 = f(z + 0.5 * hs * k1)
        k3 = f(z + 0.5 * hs * k2)
        k4 = f(z + hs * k3)
        z = z + hs / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return z
