"""Reference trajectories for a planar serial arm with revolute joints.

Pure library (numpy; scipy and PyYAML are imported lazily only by the
waypoint trajectory and its YAML loader).  No ROS dependency.  Modules:
:mod:`.base` (the interface), :mod:`.quintic` (joint space), :mod:`.planar_ik`
(2-link IK), :mod:`.tip_paths` (tip paths through IK), :mod:`.waypoints`
(tables and files), :mod:`.factory` (the schema and :func:`make_trajectory`).

Conventions
-----------
* Joint angles are *relative* (each measured from the previous link), so the
  rigid-arm forward kinematics is ``x = sum_i L_i cos(q_1 + ... + q_i)``,
  ``y = sum_i L_i sin(q_1 + ... + q_i)``.
* Elbow branch of the 2-link inverse kinematics:
    - ``elbow='down'``  ->  ``q2 >= 0`` (``sin q2 >= 0``; counter-clockwise
      elbow; for a tip in the upper half plane the elbow lies *below* the
      base-tip line),
    - ``elbow='up'``    ->  ``q2 <= 0``.
  ``q2`` lies in ``[-pi, pi]`` and the returned ``q1`` in ``(-pi, pi]``.
  Example: tip (L, L) with L1 = L2 = L gives ``(0, +pi/2)`` for 'down' (the
  initial condition of Yao et al. 1993) and ``(pi/2, -pi/2)`` for 'up'.
* Every trajectory implements :class:`JointTrajectory`: ``sample(t)`` returns
  ``(q, qd, qdd)``; outside ``[0, duration]`` it holds the start state (t < 0)
  or the end state (t > duration) with zero velocity and acceleration.

References
----------
B. Yao, M. H. Korayem, A. Basu (1993), sliding-mode control of flexible-link
manipulators; eq. (28): tip reference ``x_d(t) = L - a t^2``,
``y_d(t) = L + b t^2`` for two links of length L, with q1(0) = 0,
q2(0) = 90 deg.
"""

from .base import JointTrajectory, quintic_time_scaling
from .factory import TRAJECTORY_SCHEMA, TrajectoryKeys, make_trajectory
from .planar_ik import (SINGULARITY_TOL, planar_2link_ik, planar_2link_ik_acceleration,
                        planar_2link_ik_velocity, planar_2link_jacobian, planar_2link_jacobian_dot)
from .quintic import QuinticTrajectory
from .tip_paths import CartesianQuinticTrajectory, TipPathTrajectory, Yao1993Trajectory, yao1993_trajectory
from .waypoints import WaypointTrajectory

__all__ = [
    'SINGULARITY_TOL',
    'TRAJECTORY_SCHEMA',
    'JointTrajectory',
    'TipPathTrajectory',
    'TrajectoryKeys',
    'Yao1993Trajectory',
    'QuinticTrajectory',
    'CartesianQuinticTrajectory',
    'WaypointTrajectory',
    'planar_2link_ik',
    'planar_2link_jacobian',
    'planar_2link_jacobian_dot',
    'planar_2link_ik_velocity',
    'planar_2link_ik_acceleration',
    'quintic_time_scaling',
    'yao1993_trajectory',
    'make_trajectory',
]
