"""Joint trajectories through a table of waypoints, read from and written to CSV or YAML files."""

from __future__ import annotations

import csv
import math
import os

import numpy as np

from .base import JointTrajectory, readonly


class WaypointTrajectory(JointTrajectory):
    """Joint trajectory through a table of waypoints.

    Interpolation: per joint, a C2 cubic spline
    (``scipy.interpolate.CubicSpline``, ``bc_type='clamped'``): it passes
    through every waypoint, velocity and acceleration are continuous, and the
    velocity is zero at the first and last waypoint (the end accelerations
    are generally not zero; the spline may overshoot between waypoints).
    With joint rates (``velocities``, one per joint and row) it is the
    piecewise-cubic Hermite interpolant (``scipy.interpolate.CubicHermiteSpline``)
    through the positions and rates of every waypoint: C1, the acceleration
    is linear between waypoints and may jump at them.

    Time is measured from the first row: ``duration = t[-1] - t[0]`` and
    ``sample(t)`` evaluates the table at ``t + t[0]`` (``t0`` attribute).

    Optional feed-forward torques (one per joint and row) are interpolated
    linearly and held at the first/last value outside [0, duration];
    :meth:`feedforward` returns None when the table has none.
    """

    def __init__(self, times, positions, feedforward=None, joint_names=None, velocities=None):
        t = np.array(times, dtype=float).reshape(-1)
        Q = np.array(positions, dtype=float)
        if Q.ndim == 1:
            Q = Q[:, None]
        if Q.ndim != 2:
            raise ValueError(f'positions must be a (rows, joints) table, got shape {Q.shape}')
        if t.size < 2:
            raise ValueError(f'need at least 2 waypoints, got {t.size}')
        if Q.shape[0] != t.size:
            raise ValueError(f'{t.size} times but {Q.shape[0]} position rows')
        if Q.shape[1] < 1:
            raise ValueError('need at least one joint column')
        if not np.all(np.isfinite(t)):
            raise ValueError(f'time column contains NaN/inf at row {_first_bad(t)}')
        if not np.all(np.isfinite(Q)):
            raise ValueError(f'joint positions contain NaN/inf at row {_first_bad(Q)}')
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f'time must be strictly increasing: row {i + 1} has t={t[i + 1]:g} '
                f'after t={t[i]:g} in row {i}')
        n = Q.shape[1]
        tau = _joint_table(feedforward, Q.shape, 'feedforward', 'torque')
        QD = _joint_table(velocities, Q.shape, 'velocities', 'joint rate')
        if joint_names is not None:
            joint_names = tuple(str(s) for s in joint_names)
            if len(joint_names) != n:
                raise ValueError(f'{len(joint_names)} joint names for {n} joint columns')
        from scipy.interpolate import CubicHermiteSpline, CubicSpline  # lazy: keep import light

        self.t0 = float(t[0])
        self.times = readonly(t - t[0])
        self.positions = readonly(Q)
        self.feedforward_table = None if tau is None else readonly(tau)
        self.velocities_table = None if QD is None else readonly(QD)
        self.joint_names = joint_names
        self._n = n
        self._duration = float(self.times[-1])
        if QD is None:
            self._spline = CubicSpline(self.times, Q, axis=0, bc_type='clamped')
        else:
            self._spline = CubicHermiteSpline(self.times, Q, QD, axis=0)
        self._finish()

    def _eval(self, t):
        return self._spline(t), self._spline(t, 1), self._spline(t, 2)

    def feedforward(self, t):
        """Feed-forward torques at time(s) t (shape (n,) or (k, n)), or None."""
        if self.feedforward_table is None:
            return None
        ta, tt = self._times(t)
        tc = np.clip(tt, 0.0, self._duration)
        out = np.stack([np.interp(tc, self.times, self.feedforward_table[:, j])
                        for j in range(self._n)], axis=-1)
        return out.reshape(ta.shape + (self._n,))

    # ---------------- loaders / writers ----------------

    @classmethod
    def from_file(cls, path):
        """Load a waypoint table from ``.csv`` or ``.yaml``/``.yml``.

        CSV: optional header row; first column is time, then one column per
        joint; header columns whose name starts with ``qd`` (e.g. ``qd1, qd2``)
        are joint rates (rad/s), those starting with ``tau`` (e.g.
        ``tau1, tau2``) feed-forward torques (N m), one per joint each, both
        optional.  Without a header all columns after time are joints.  ``#``
        comment lines and blank lines are ignored.  Example::

            t,q1,q2,qd1,qd2,tau1,tau2
            0.0,0.0,1.5708,0.0,0.0,0.0,0.0
            1.0,0.2,1.2,0.0,0.0,0.1,-0.05

        YAML schema::

            joint_names: [q1, q2]        # optional; fixes the joint count
            points:                      # rows [t, q1, ..., qn]
              - [0.0, 0.0, 1.5708]
              - [1.0, 0.2, 1.2]
            qd:                          # optional; rows [qd1, ..., qdn]
              - [0.0, 0.0]
              - [0.0, 0.0]
            tau:                         # optional; rows [tau1, ..., taun]
              - [0.0, 0.0]
              - [0.1, -0.05]
            description: free text       # optional, ignored
        """
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext == '.csv':
            return cls._from_csv(path)
        if ext in ('.yaml', '.yml'):
            return cls._from_yaml(path)
        raise ValueError(
            f'{path}: unknown waypoint file type {ext!r} (use .csv, .yaml or .yml)')

    @classmethod
    def _from_csv(cls, path):
        rows = []
        with open(path, newline='') as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                cells = [c.strip() for c in row]
                if not cells or all(c == '' for c in cells) or cells[0].startswith('#'):
                    continue
                rows.append((lineno, cells))
        if not rows:
            raise ValueError(f'{path}: no data rows')
        header = None
        lineno0, first = rows[0]
        if not all(_is_number(c) for c in first):
            header = first
            rows = rows[1:]
        ncol = len(header) if header is not None else len(rows[0][1]) if rows else 0
        if ncol < 2:
            raise ValueError(
                f'{path}: need a time column and at least one joint column, got {ncol} column(s)')
        data = []
        for lineno, cells in rows:
            if len(cells) != ncol:
                raise ValueError(
                    f'{path}: line {lineno}: expected {ncol} columns, got {len(cells)}')
            vals = []
            for c in cells:
                try:
                    v = float(c)
                except ValueError:
                    raise ValueError(f'{path}: line {lineno}: {c!r} is not a number') from None
                if not math.isfinite(v):
                    raise ValueError(f'{path}: line {lineno}: NaN/inf value {c!r}')
                vals.append(v)
            data.append(vals)
        if len(data) < 2:
            raise ValueError(f'{path}: need at least 2 waypoint rows, got {len(data)}')
        A = np.array(data)
        if header is None:
            q_idx, qd_idx, tau_idx, names = list(range(1, ncol)), [], [], None
        else:
            names_all = header[1:]
            if len(set(header)) != len(header):
                raise ValueError(f'{path}: duplicate column names in header {header}')
            kind = ['tau' if h.lower().startswith('tau') else 'qd' if h.lower().startswith('qd')
                    else 'q' for h in names_all]
            q_idx, qd_idx, tau_idx = ([i + 1 for i, k in enumerate(kind) if k == want]
                                      for want in ('q', 'qd', 'tau'))
            if not q_idx:
                raise ValueError(f'{path}: no joint columns in header {header}')
            for idx, what in ((tau_idx, 'torque (tau*)'), (qd_idx, 'joint-rate (qd*)')):
                if idx and len(idx) != len(q_idx):
                    raise ValueError(
                        f'{path}: {len(idx)} {what} columns for {len(q_idx)} joint columns')
            names = [header[i] for i in q_idx]
        try:
            return cls(A[:, 0], A[:, q_idx], A[:, tau_idx] if tau_idx else None, names,
                       velocities=A[:, qd_idx] if qd_idx else None)
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None

    _YAML_KEYS = ('joint_names', 'points', 'qd', 'tau', 'description')

    @classmethod
    def _from_yaml(cls, path):
        import yaml  # lazy

        with open(path) as fh:
            try:
                doc = yaml.safe_load(fh)
            except yaml.YAMLError as exc:
                raise ValueError(f'{path}: invalid YAML: {exc}') from None
        if not isinstance(doc, dict):
            raise ValueError(f'{path}: top level must be a mapping with a "points" key')
        unknown = sorted(set(map(str, doc)) - set(cls._YAML_KEYS))
        if unknown:
            raise ValueError(f'{path}: unknown key(s) {unknown}; allowed: {list(cls._YAML_KEYS)}')
        if 'points' not in doc:
            raise ValueError(f'{path}: missing "points" (list of [t, q1, ..., qn] rows)')
        points = doc['points']
        if not isinstance(points, list) or not points:
            raise ValueError(f'{path}: "points" must be a non-empty list of rows')
        names = doc.get('joint_names')
        if names is not None:
            if not isinstance(names, list) or not names:
                raise ValueError(f'{path}: "joint_names" must be a non-empty list')
            n = len(names)
        else:
            n = len(points[0]) - 1 if isinstance(points[0], list) else 0
            if n < 1:
                raise ValueError(f'{path}: points row 0 must be [t, q1, ..., qn]')
        P = _yaml_table(path, 'points', points, n + 1)
        tables = {}
        for key in ('qd', 'tau'):
            rows = doc.get(key)
            tables[key] = None
            if rows is not None:
                if not isinstance(rows, list) or len(rows) != len(points):
                    raise ValueError(
                        f'{path}: "{key}" must be a list with one row per point ({len(points)})')
                tables[key] = _yaml_table(path, key, rows, n)
        try:
            return cls(P[:, 0], P[:, 1:], tables['tau'], names, velocities=tables['qd'])
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None

    def to_file(self, path) -> None:
        """Write the table (original times, with t0) as CSV or YAML, by extension."""
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        t = self.times + self.t0
        names = list(self.joint_names) if self.joint_names else [
            f'q{i + 1}' for i in range(self._n)]
        if ext == '.csv':
            header = ['t'] + names
            cols = [t[:, None], self.positions]
            if self.velocities_table is not None:
                header += [f'qd{i + 1}' for i in range(self._n)]
                cols.append(self.velocities_table)
            if self.feedforward_table is not None:
                header += [f'tau{i + 1}' for i in range(self._n)]
                cols.append(self.feedforward_table)
            A = np.hstack(cols)
            with open(path, 'w', newline='') as fh:
                fh.write(','.join(header) + '\n')
                for row in A:
                    fh.write(','.join(repr(float(v)) for v in row) + '\n')
        elif ext in ('.yaml', '.yml'):
            import yaml

            doc = {'joint_names': names,
                   'points': np.hstack([t[:, None], self.positions]).tolist()}
            if self.velocities_table is not None:
                doc['qd'] = self.velocities_table.tolist()
            if self.feedforward_table is not None:
                doc['tau'] = self.feedforward_table.tolist()
            with open(path, 'w') as fh:
                yaml.safe_dump(doc, fh, default_flow_style=None, sort_keys=False)
        else:
            raise ValueError(f'{path}: unknown waypoint file type {ext!r} (use .csv, .yaml or .yml)')


def _joint_table(values, shape, name, what):
    """A (rows, joints) table of ``shape`` (a 1-joint table may be 1-D), finite; None stays None."""
    if values is None:
        return None
    A = np.array(values, dtype=float)
    if A.ndim == 1 and shape[1] == 1:
        A = A[:, None]
    if A.shape != shape:
        raise ValueError(f'{name} table must have shape {shape} (one {what} per joint and row), '
                         f'got {A.shape}')
    if not np.all(np.isfinite(A)):
        raise ValueError(f'{name} ({what}s) contain NaN/inf at row {_first_bad(A)}')
    return A


def _first_bad(a) -> int:
    a = np.asarray(a).reshape(len(a), -1)
    return int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _yaml_table(path, key, rows, width) -> np.ndarray:
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple)) or len(row) != width:
            got = len(row) if isinstance(row, (list, tuple)) else type(row).__name__
            raise ValueError(f'{path}: {key} row {i}: expected {width} values, got {got}')
        vals = []
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f'{path}: {key} row {i}: {v!r} is not a number')
            if not math.isfinite(float(v)):
                raise ValueError(f'{path}: {key} row {i}: NaN/inf value')
            vals.append(float(v))
        out.append(vals)
    return np.array(out)

