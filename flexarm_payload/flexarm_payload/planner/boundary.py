"""Rest-to-rest boundary configurations of a planar 2-link task: every elbow branch (eq. 16)."""

from __future__ import annotations

import numpy as np

from flexarm_control.trajectories import planar_2link_ik


def _wrap(a):
    """Angle wrapped into [−π, π)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def boundary_configs(p0, pf, L1, L2):
    """Joint angles for every elbow-branch combination {('up'|'down') at p0, at pf}.

    Uses :func:`flexarm_control.trajectories.planar_2link_ik` ('down' → q2 ≥ 0, 'up' → q2 ≤ 0);
    q1 at the goal is unwrapped to the shortest rotation from the start; q2 stays in
    (−π, π] (a change of branch moves the elbow through the straight arm, never folds link 2
    through link 1). Returns {(elbow0, elbowf): (q0, qf)}.
    """
    out = {}
    for e0 in ("up", "down"):
        a = np.array(planar_2link_ik(p0[0], p0[1], L1, L2, e0))
        for ef in ("up", "down"):
            b = np.array(planar_2link_ik(pf[0], pf[1], L1, L2, ef))
            b[0] = a[0] + _wrap(b[0] - a[0])
            out[(e0, ef)] = (a, b)
    return out


def link_lengths(arm):
    """The arm's link lengths (m), base to tip."""
    return [lp.length for lp in arm.params.links]
