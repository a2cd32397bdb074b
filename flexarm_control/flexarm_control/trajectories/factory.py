"""The trajectory schema (one table of the keys each trajectory type takes) and the factory."""

from __future__ import annotations

import os
from typing import NamedTuple

from .base import JointTrajectory, finite_vector
from .quintic import QuinticTrajectory
from .tip_paths import CartesianQuinticTrajectory, Yao1993Trajectory
from .waypoints import WaypointTrajectory


class TrajectoryKeys(NamedTuple):
    """The keys of one trajectory type: required ones, and optional ones with their defaults."""

    required: tuple
    optional: dict


#: the one trajectory schema, used by :func:`make_trajectory` and by the controller's
#: ``trajectory.*`` parameters (flexarm_control.settings)
TRAJECTORY_SCHEMA = {
    'quintic': TrajectoryKeys(('q0', 'qf', 'duration'), {}),
    'quintic_tip': TrajectoryKeys(('p0', 'pf', 'duration'), {'elbow': 'down'}),
    'cartesian_quintic': TrajectoryKeys(('p0', 'pf', 'duration'), {'elbow': 'down'}),
    'yao1993': TrajectoryKeys((), {'a': 0.1, 'b': 0.01, 'duration': 3.0, 'elbow': 'down'}),
    'waypoints': TrajectoryKeys(('file',), {}),
}
_NEEDS_LENGTHS = ('yao1993', 'quintic_tip', 'cartesian_quintic')


def make_trajectory(spec: dict, lengths=None, base_dir=None) -> JointTrajectory:
    """Build a trajectory from a parameter dict (keys: :data:`TRAJECTORY_SCHEMA`).

    ``spec['type']`` is one of:

    * ``'yao1993'``: optional ``a``, ``b``, ``duration``, ``elbow`` -- Yao 1993 eq. 28 with
      ``L = lengths[0]``;
    * ``'quintic'``: ``q0``, ``qf``, ``duration`` (joint space);
    * ``'quintic_tip'``: ``p0``, ``pf``, ``duration``, optional ``elbow``
      (joint-space quintic between IK solutions);
    * ``'cartesian_quintic'``: ``p0``, ``pf``, ``duration``, optional
      ``elbow`` (straight tip line);
    * ``'waypoints'``: ``file`` (CSV/YAML; relative paths resolve against
      ``base_dir`` when given).

    ``lengths`` (L1, L2) are required by the IK-based types; when given, the
    joint count of the result must match ``len(lengths)``.  Unknown types,
    unknown or missing keys raise ValueError.
    """
    if not isinstance(spec, dict):
        raise ValueError(f'trajectory spec must be a dict, got {type(spec).__name__}')
    if 'type' not in spec:
        raise ValueError(f"trajectory spec is missing 'type' (one of {sorted(TRAJECTORY_SCHEMA)})")
    typ = spec['type']
    if typ not in TRAJECTORY_SCHEMA:
        raise ValueError(
            f'unknown trajectory type {typ!r}; expected one of {sorted(TRAJECTORY_SCHEMA)}')
    required, optional = TRAJECTORY_SCHEMA[typ]
    missing = [k for k in required if k not in spec]
    if missing:
        raise ValueError(f'trajectory type {typ!r} is missing key(s) {missing}')
    unknown = sorted(set(spec) - set(required) - set(optional) - {'type'})
    if unknown:
        raise ValueError(
            f'trajectory type {typ!r} got unknown key(s) {unknown}; allowed: '
            f'{list(required) + list(optional)}')
    values = {**optional, **spec}

    L = None
    if lengths is not None:
        L = finite_vector(lengths, 'lengths')
    if typ in _NEEDS_LENGTHS and (L is None or L.size != 2):
        raise ValueError(
            f'trajectory type {typ!r} needs the two link lengths (L1, L2), got {lengths!r}')

    if typ == 'yao1993':
        traj = Yao1993Trajectory(L[0], a=values['a'], b=values['b'], duration=values['duration'],
                                 elbow=values['elbow'], lengths=tuple(L))
    elif typ == 'quintic':
        traj = QuinticTrajectory(values['q0'], values['qf'], values['duration'])
    elif typ == 'quintic_tip':
        traj = QuinticTrajectory.from_tip_points(values['p0'], values['pf'], values['duration'],
                                                 L[0], L[1], values['elbow'])
    elif typ == 'cartesian_quintic':
        traj = CartesianQuinticTrajectory(values['p0'], values['pf'], values['duration'],
                                          L[0], L[1], values['elbow'])
    else:  # waypoints
        traj = WaypointTrajectory.from_file(_waypoint_file(values['file'], base_dir))

    if L is not None and traj.n_joints != L.size:
        raise ValueError(
            f'trajectory type {typ!r} has {traj.n_joints} joints but the arm has '
            f'{L.size} links')
    return traj


def _waypoint_file(f, base_dir) -> str:
    """The waypoint file's path (a relative one against ``base_dir`` when given); it must exist."""
    if not isinstance(f, (str, os.PathLike)) or not str(f):
        raise ValueError(f"waypoints 'file' must be a path, got {f!r}")
    f = os.fspath(f)
    if base_dir is not None and not os.path.isabs(f):
        f = os.path.join(os.fspath(base_dir), f)
    if not os.path.isfile(f):
        raise ValueError(f'waypoints file not found: {f}')
    return f
