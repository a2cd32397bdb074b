"""An independent Euler–Bernoulli finite-element beam (test reference, no flexarm imports).

Hermite cubic elements with the consistent mass matrix (Przemieniecki, Theory of Matrix
Structural Analysis, §11; Cook et al., Concepts and Applications of FEA, eq. 11.3-5), two
degrees of freedom per node (transverse deflection w, slope w'), clamped at node 0. A
straight chain of segments with piecewise properties models a link, or an arm whose joints
are locked with the links in line (q = 0: link i+1 continues link i's tip tangent). A rigid
body attached at a node enters as the nodal mass matrix [[m, m d], [m d, J_c + m d²]] on
(w, w'): its centre of mass at distance d along the beam axis, J_c about that centre.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh


def element_matrices(length, density, ei):
    """Stiffness and consistent mass of one Hermite element on (w1, w1', w2, w2')."""
    l = length
    k = ei / l**3 * np.array([[12, 6 * l, -12, 6 * l],
                              [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                              [-12, -6 * l, 12, -6 * l],
                              [6 * l, 2 * l * l, -6 * l, 4 * l * l]])
    m = density * l / 420.0 * np.array([[156, 22 * l, 54, -13 * l],
                                        [22 * l, 4 * l * l, 13 * l, -3 * l * l],
                                        [54, 13 * l, 156, -22 * l],
                                        [-13 * l, -3 * l * l, -22 * l, 4 * l * l]])
    return k, m


def beam_frequencies(segments, bodies, elements_per_segment):
    """Natural frequencies (rad/s) of a clamped chain of segments.

    ``segments``: [(length, linear density, EI), ...] from the clamped root outward;
    ``bodies``: {segment end index (0 = end of the first segment): [(mass, offset, inertia
    about the centre of mass), ...]}.
    """
    n_el = elements_per_segment * len(segments)
    n = 2 * (n_el + 1)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    e = 0
    for length, density, ei in segments:
        k, m = element_matrices(length / elements_per_segment, density, ei)
        for _ in range(elements_per_segment):
            sl = slice(2 * e, 2 * e + 4)
            K[sl, sl] += k
            M[sl, sl] += m
            e += 1
    for seg, items in bodies.items():
        node = (seg + 1) * elements_per_segment
        for mass, offset, inertia in items:
            sl = slice(2 * node, 2 * node + 2)
            M[sl, sl] += np.array([[mass, mass * offset], [mass * offset, inertia + mass * offset**2]])
    free = slice(2, n)  # clamped root: w(0) = w'(0) = 0
    # M x = (1/ω²) K x: the low modes are the largest eigenvalues, accurate relative to the
    # largest (K's condition number grows as n⁴ and spoils K x = ω² M x's lowest ones)
    inverse = eigh(M[free, free], K[free, free], eigvals_only=True)[::-1]
    return 1.0 / np.sqrt(inverse)


def converged_frequencies(segments, bodies, count, elements=64):
    """The first ``count`` frequencies from ``elements`` and ``elements/2`` elements per
    segment, Richardson-extrapolated (the error of cubic elements falls as h⁴), and the
    extrapolation's size (relative), an estimate of the error left before it."""
    coarse = beam_frequencies(segments, bodies, elements // 2)[:count]
    fine = beam_frequencies(segments, bodies, elements)[:count]
    extrapolated = fine + (fine - coarse) / 15.0
    return extrapolated, np.max(np.abs(fine / extrapolated - 1.0))
