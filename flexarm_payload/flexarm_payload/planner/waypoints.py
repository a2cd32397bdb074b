"""A planned trajectory as a waypoints table (t, q, feed-forward τ) for the controller."""

from __future__ import annotations

import numpy as np

from flexarm_control.trajectories import WaypointTrajectory

from .solve import OptimalSolution


def to_waypoints(sol: OptimalSolution, n_rows: int = 201):
    """The optimal joint trajectory and feed-forward torques as a WaypointTrajectory."""
    nj = sol.u.shape[0]
    t = np.linspace(0.0, sol.tf, n_rows)
    if sol.sol is not None and sol.problem is not None:
        y = sol.sol.sol(t)
        u = sol.problem.control_of(y)[0]
        q = y[:nj]
    else:
        q = np.stack([np.interp(t, sol.t, sol.x[j]) for j in range(nj)])
        u = np.stack([np.interp(t, sol.t, sol.u[j]) for j in range(nj)])
    return WaypointTrajectory(t, q.T, feedforward=u.T)


def write_trajectory(sol: OptimalSolution, path, n_rows: int = 201):
    """Write t, q1, q2, tau1, tau2 (CSV or YAML by extension) for ``trajectory.type: waypoints``."""
    to_waypoints(sol, n_rows).to_file(path)
    return path
