"""Tests for flexarm_control.trajectories (pure numpy library, no ROS)."""

import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', 'flexarm_control'))

from flexarm_control.trajectories import (  # noqa: E402
    CartesianQuinticTrajectory,
    JointTrajectory,
    QuinticTrajectory,
    WaypointTrajectory,
    Yao1993Trajectory,
    make_trajectory,
    planar_2link_ik,
    planar_2link_ik_acceleration,
    planar_2link_ik_velocity,
    planar_2link_jacobian,
    yao1993_trajectory,
)
from flexarm_sim.kinematics import planar_fk  # noqa: E402

L1, L2 = 0.5, 0.5


def fd_check(traj, ts, h=1e-4, tol_v=1e-7, tol_a=1e-6):
    """qd and qdd against central finite differences of q."""
    q, qd, qdd = traj.sample(ts)
    qp, _, _ = traj.sample(ts + h)
    qm, _, _ = traj.sample(ts - h)
    scale = 1.0 + np.max(np.abs(qdd))
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=tol_v * scale)
    np.testing.assert_allclose(qdd, (qp - 2 * q + qm) / h ** 2, atol=tol_a * scale)


# ---------------------------------------------------------------- kinematics

@pytest.mark.parametrize('elbow', ['up', 'down'])
@pytest.mark.parametrize('lengths', [(0.5, 0.5), (0.7, 0.4), (0.3, 0.6)])
def test_ik_fk_round_trip(elbow, lengths):
    a, b = lengths
    rng = np.random.default_rng(1)
    r = rng.uniform(abs(a - b) + 1e-3, a + b - 1e-3, 300)
    th = rng.uniform(-math.pi, math.pi, 300)
    x, y = r * np.cos(th), r * np.sin(th)
    for xi, yi in zip(x, y):
        q1, q2 = planar_2link_ik(xi, yi, a, b, elbow)
        assert -math.pi < q1 <= math.pi
        if elbow == 'down':
            assert q2 >= 0
        else:
            assert q2 <= 0
        xf, yf = planar_fk([q1, q2], lengths)
        assert abs(xf - xi) < 1e-12 and abs(yf - yi) < 1e-12
    # vectorised call gives the same
    q1v, q2v = planar_2link_ik(x, y, a, b, elbow)
    np.testing.assert_allclose(planar_fk(np.stack([q1v, q2v], -1), lengths),
                               np.stack([x, y], -1), atol=1e-12)


@pytest.mark.parametrize('n', [1, 2, 3, 5])
def test_planar_fk_is_the_sum_over_links_for_any_batch_shape_and_per_row_lengths(n):
    rng = np.random.default_rng(n)
    for shape in ((n,), (7, n), (3, 4, n)):
        q = rng.normal(size=shape) * 2.0
        for lengths in (rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, shape)):
            expected = np.empty(shape[:-1] + (2,))
            for idx in np.ndindex(shape[:-1]):
                L = lengths[idx] if lengths.ndim > 1 else lengths
                phi = np.cumsum(q[idx])
                expected[idx] = (sum(L[i] * math.cos(phi[i]) for i in range(n)),
                                 sum(L[i] * math.sin(phi[i]) for i in range(n)))
            tip = planar_fk(q, lengths)
            assert tip.shape == shape[:-1] + (2,) and tip.flags.c_contiguous
            np.testing.assert_allclose(tip, expected, rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match='one link length per joint'):
        planar_fk(np.zeros(n + 1), np.ones(n))


def test_elbow_convention_at_yao_start():
    assert planar_2link_ik(1.0, 1.0, 1.0, 1.0, 'down') == pytest.approx((0.0, math.pi / 2))
    assert planar_2link_ik(1.0, 1.0, 1.0, 1.0, 'up') == pytest.approx((math.pi / 2, -math.pi / 2))


@pytest.mark.parametrize('point', [(1.2, 0.0), (0.8, 0.8), (0.05, 0.0)])
def test_ik_out_of_reach(point):
    with pytest.raises(ValueError, match='out of reach'):
        planar_2link_ik(point[0], point[1], 0.6, 0.4)


def test_ik_bad_arguments():
    with pytest.raises(ValueError, match='elbow'):
        planar_2link_ik(0.5, 0.5, 0.5, 0.5, elbow='left')
    with pytest.raises(ValueError, match='link lengths'):
        planar_2link_ik(0.5, 0.5, -1.0, 0.5)


def test_full_extension_reachable():
    q1, q2 = planar_2link_ik(1.0, 0.0, 0.5, 0.5)
    assert (q1, q2) == pytest.approx((0.0, 0.0), abs=1e-7)


def test_differential_kinematics_and_singularity():
    rng = np.random.default_rng(2)
    q = rng.uniform([-3, 0.2], [3, 2.9], (50, 2))
    qd = rng.normal(size=(50, 2))
    qdd = rng.normal(size=(50, 2))
    J = planar_2link_jacobian(q[:, 0], q[:, 1], 0.7, 0.4)
    pd = np.einsum('kij,kj->ki', J, qd)
    np.testing.assert_allclose(planar_2link_ik_velocity(q, pd, 0.7, 0.4), qd, atol=1e-10)
    # tip acceleration by finite differences of FK along q + qd t + qdd t^2/2
    h = 1e-4

    def p(s):
        return planar_fk(q + qd * s + 0.5 * qdd * s * s, (0.7, 0.4))
    pdd = (p(h) - 2 * p(0) + p(-h)) / h ** 2
    np.testing.assert_allclose(planar_2link_ik_acceleration(q, qd, pdd, 0.7, 0.4), qdd,
                               atol=1e-5)
    for q2 in (0.0, math.pi, 1e-12):
        with pytest.raises(ValueError, match='singular'):
            planar_2link_ik_velocity([0.3, q2], [0.1, 0.0], 0.5, 0.5)
        with pytest.raises(ValueError, match='singular'):
            planar_2link_ik_acceleration([0.3, q2], [0, 0], [0.1, 0.0], 0.5, 0.5)


# ---------------------------------------------------------------- Yao 1993

@pytest.mark.parametrize('L', [0.5, 1.0])
def test_yao_tip_path_exact(L):
    a, b = 0.1, 0.01
    traj = yao1993_trajectory(L, a=a, b=b, duration=3.0, elbow='down')
    assert isinstance(traj, JointTrajectory) and traj.n_joints == 2
    assert traj.duration == 3.0
    ts = np.linspace(0.0, 3.0, 301)
    p = traj.tip_path(ts, (L, L))
    np.testing.assert_allclose(p[:, 0], L - a * ts ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p[:, 1], L + b * ts ** 2, rtol=0, atol=1e-12)
    # scalar version
    np.testing.assert_allclose(traj.tip_path(1.3, (L, L)), [L - a * 1.69, L + b * 1.69],
                               atol=1e-12)
    pe, pde, pdde = traj.desired_tip(ts)
    np.testing.assert_allclose(pde, np.stack([-2 * a * ts, 2 * b * ts], -1), atol=1e-15)
    np.testing.assert_allclose(pdde[5], [-2 * a, 2 * b])


def test_yao_initial_condition_and_shapes():
    traj = yao1993_trajectory(0.5, elbow='down')
    q, qd, qdd = traj.sample(0.0)
    assert q.shape == qd.shape == qdd.shape == (2,)
    np.testing.assert_allclose(q, [0.0, math.pi / 2], atol=1e-14)
    np.testing.assert_allclose(qd, [0.0, 0.0], atol=1e-14)
    q, qd, qdd = traj.sample(np.linspace(0, 3, 7))
    assert q.shape == (7, 2)
    up = yao1993_trajectory(0.5, elbow='up')
    np.testing.assert_allclose(up.sample(0.0)[0], [math.pi / 2, -math.pi / 2], atol=1e-14)
    assert np.all(up.sample(np.linspace(0, 3, 50))[0][:, 1] < 0)


@pytest.mark.parametrize('elbow', ['up', 'down'])
def test_yao_rates_match_finite_differences(elbow):
    traj = yao1993_trajectory(0.5, a=0.1, b=0.01, duration=3.0, elbow=elbow)
    fd_check(traj, np.linspace(0.01, 2.99, 60))


def test_yao_holds_outside_interval():
    traj = yao1993_trajectory(0.5)
    q0 = traj.sample(0.0)[0]
    qT = traj.sample(3.0)[0]
    q, qd, qdd = traj.sample(np.array([-1.0, 3.5, 100.0]))
    np.testing.assert_allclose(q, [q0, qT, qT])
    assert np.all(qd == 0) and np.all(qdd == 0)


def test_yao_infeasible_raises():
    with pytest.raises(ValueError, match='not feasible'):
        yao1993_trajectory(0.2)  # x(3) = -0.7: beyond reach of 0.4
    with pytest.raises(ValueError, match='elbow'):
        yao1993_trajectory(0.5, elbow='sideways')


def test_yao_other_link_lengths_keep_path():
    traj = Yao1993Trajectory(0.5, lengths=(0.6, 0.45))
    ts = np.linspace(0, 3, 31)
    p = traj.tip_path(ts)
    np.testing.assert_allclose(p, np.stack([0.5 - 0.1 * ts ** 2, 0.5 + 0.01 * ts ** 2], -1),
                               atol=1e-12)


# ---------------------------------------------------------------- quintic

def test_quintic_boundaries_and_fd():
    q0, qf = [0.1, -0.4, 1.0], [1.2, 0.3, -0.5]
    traj = QuinticTrajectory(q0, qf, 2.0)
    assert traj.n_joints == 3 and traj.duration == 2.0
    q, qd, qdd = traj.sample(0.0)
    np.testing.assert_allclose(q, q0)
    np.testing.assert_allclose(qd, 0, atol=1e-15)
    np.testing.assert_allclose(qdd, 0, atol=1e-15)
    q, qd, qdd = traj.sample(2.0)
    np.testing.assert_allclose(q, qf, atol=1e-15)
    np.testing.assert_allclose(qd, 0, atol=1e-15)
    np.testing.assert_allclose(qdd, 0, atol=1e-12)
    np.testing.assert_allclose(traj.sample(1.0)[0], 0.5 * (np.array(q0) + qf))
    fd_check(traj, np.linspace(-0.503, 2.503, 61))  # incl. hold regions, off the ends


def test_quintic_from_tip_points():
    traj = QuinticTrajectory.from_tip_points([0.7, 0.2], [0.1, 0.8], 1.5, L1, L2, 'up')
    np.testing.assert_allclose(traj.tip_path(0.0, (L1, L2)), [0.7, 0.2], atol=1e-12)
    np.testing.assert_allclose(traj.tip_path(1.5, (L1, L2)), [0.1, 0.8], atol=1e-12)
    assert np.all(traj.sample(np.linspace(0, 1.5, 20))[0][:, 1] <= 0)
    with pytest.raises(ValueError, match='out of reach'):
        QuinticTrajectory.from_tip_points([0.7, 0.2], [2.0, 0.0], 1.5, L1, L2)


def test_quintic_bad_args():
    with pytest.raises(ValueError, match='qf must have 2'):
        QuinticTrajectory([0, 0], [1, 2, 3], 1.0)
    with pytest.raises(ValueError, match='duration'):
        QuinticTrajectory([0, 0], [1, 2], 0.0)
    with pytest.raises(ValueError, match='finite'):
        QuinticTrajectory([0, float('nan')], [1, 2], 1.0)


@pytest.mark.parametrize('elbow', ['up', 'down'])
def test_cartesian_quintic_straight_line(elbow):
    p0, pf = np.array([0.8, -0.3]), np.array([-0.4, 0.6])
    traj = CartesianQuinticTrajectory(p0, pf, 2.0, L1, L2, elbow)
    ts = np.linspace(0, 2.0, 201)
    p = traj.tip_path(ts)
    d = (pf - p0) / np.linalg.norm(pf - p0)
    rel = p - p0
    cross = rel[:, 0] * d[1] - rel[:, 1] * d[0]
    np.testing.assert_allclose(cross, 0, atol=1e-12)
    along = rel @ d
    assert np.all(np.diff(along) >= -1e-15)  # monotonic progress
    np.testing.assert_allclose(p[0], p0, atol=1e-12)
    np.testing.assert_allclose(p[-1], pf, atol=1e-12)
    q, qd, qdd = traj.sample(np.array([0.0, 2.0]))
    np.testing.assert_allclose(qd, 0, atol=1e-14)
    np.testing.assert_allclose(qdd, 0, atol=1e-12)
    fd_check(traj, np.linspace(0.01, 1.99, 50))
    # q1 continuous although the path crosses the positive x axis / wraps
    q = traj.sample(ts)[0]
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.1


def test_cartesian_quintic_wraps_negative_x_axis_continuously():
    traj = CartesianQuinticTrajectory([-0.6, 0.3], [-0.6, -0.3], 1.0, L1, L2, 'down')
    q = traj.sample(np.linspace(0, 1, 201))[0]
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.1
    assert -math.pi < traj.q_start[0] <= math.pi


def test_cartesian_quintic_infeasible():
    # the segment passes through the base where L1 == L2 (singular / r = 0)
    with pytest.raises(ValueError, match='not feasible'):
        CartesianQuinticTrajectory([0.5, 0.0], [-0.5, 0.0], 1.0, L1, L2)
    # the segment leaves the annulus in the middle for unequal links
    with pytest.raises(ValueError, match='not feasible'):
        CartesianQuinticTrajectory([0.5, 0.05], [-0.5, 0.05], 1.0, 0.6, 0.4)


# ---------------------------------------------------------------- waypoints

TIMES = [0.0, 0.5, 1.2, 2.0, 3.0]
QTAB = [[0.0, 1.5], [0.3, 1.2], [0.1, 0.9], [-0.2, 1.1], [0.0, 1.4]]


def test_waypoints_interpolate_and_c2():
    traj = WaypointTrajectory(TIMES, QTAB)
    assert traj.n_joints == 2 and traj.duration == 3.0
    q, qd, _ = traj.sample(np.array(TIMES))
    np.testing.assert_allclose(q, QTAB, atol=1e-14)
    np.testing.assert_allclose(qd[[0, -1]], 0, atol=1e-12)  # clamped ends
    eps = 1e-9
    for tk in TIMES[1:-1]:
        _, qd_m, qdd_m = traj.sample(tk - eps)
        _, qd_p, qdd_p = traj.sample(tk + eps)
        np.testing.assert_allclose(qdd_m, qdd_p, atol=1e-6)
        np.testing.assert_allclose(qd_m, qd_p, atol=1e-6)
    fd_check(traj, np.linspace(0.013, 2.987, 40))
    assert traj.feedforward(1.0) is None


def test_waypoints_time_offset_and_two_rows():
    traj = WaypointTrajectory([1.0, 3.0], [[0.0], [1.0]])
    assert traj.duration == 2.0 and traj.t0 == 1.0
    np.testing.assert_allclose(traj.sample(0.0)[0], [0.0])
    np.testing.assert_allclose(traj.sample(2.0)[0], [1.0])
    np.testing.assert_allclose(traj.sample(1.0)[0], [0.5])


def test_waypoint_feedforward():
    tau = [[0.0, 0.0], [1.0, -1.0], [2.0, 0.5], [0.0, 0.0], [3.0, 3.0]]
    traj = WaypointTrajectory(TIMES, QTAB, feedforward=tau)
    np.testing.assert_allclose(traj.feedforward(0.25), [0.5, -0.5])
    np.testing.assert_allclose(traj.feedforward(np.array([-1.0, 10.0])), [tau[0], tau[-1]])
    with pytest.raises(ValueError, match='feedforward'):
        WaypointTrajectory(TIMES, QTAB, feedforward=[[0, 0]] * 4)


def test_waypoint_rates_hermite():
    # positions and rates of q = sin(t): the Hermite interpolant matches both at every
    # waypoint and is O(h^4) close in between (the clamped spline would force qd = 0 at the ends)
    t = np.linspace(0.0, 3.0, 31)
    Q = np.stack([np.sin(t), 0.5 * np.cos(t)], axis=1)
    QD = np.stack([np.cos(t), -0.5 * np.sin(t)], axis=1)
    traj = WaypointTrajectory(t, Q, velocities=QD)
    q, qd, _ = traj.sample(t)
    np.testing.assert_allclose(q, Q, atol=1e-14)
    np.testing.assert_allclose(qd, QD, atol=1e-14)
    tm = 0.5 * (t[1:] + t[:-1])
    q, qd, _ = traj.sample(tm)
    np.testing.assert_allclose(q[:, 0], np.sin(tm), atol=1e-6)
    np.testing.assert_allclose(qd[:, 0], np.cos(tm), atol=1e-4)
    fd_check(traj, np.linspace(0.013, 2.987, 40))
    with pytest.raises(ValueError, match='velocities'):
        WaypointTrajectory(t, Q, velocities=QD[:-1])
    with pytest.raises(ValueError, match='NaN'):
        WaypointTrajectory(t, Q, velocities=np.where(t[:, None] > 1, np.nan, QD))


def test_waypoints_bad_tables():
    with pytest.raises(ValueError, match='at least 2'):
        WaypointTrajectory([0.0], [[0.0, 0.0]])
    with pytest.raises(ValueError, match='strictly increasing'):
        WaypointTrajectory([0.0, 1.0, 1.0], [[0, 0], [1, 1], [2, 2]])
    with pytest.raises(ValueError, match='NaN'):
        WaypointTrajectory([0.0, 1.0], [[0, 0], [1, float('nan')]])


@pytest.mark.parametrize('ext', ['.csv', '.yaml'])
@pytest.mark.parametrize('with_tau', [False, True])
@pytest.mark.parametrize('with_qd', [False, True])
def test_waypoint_file_round_trip(tmp_path, ext, with_tau, with_qd):
    tau = np.arange(10.0).reshape(5, 2) if with_tau else None
    qd = np.linspace(-1.0, 1.0, 10).reshape(5, 2) if with_qd else None
    traj = WaypointTrajectory(TIMES, QTAB, feedforward=tau, joint_names=['shoulder', 'elbow'],
                              velocities=qd)
    path = tmp_path / ('wp' + ext)
    traj.to_file(path)
    back = WaypointTrajectory.from_file(path)
    np.testing.assert_array_equal(back.times, traj.times)
    np.testing.assert_array_equal(back.positions, traj.positions)
    assert back.joint_names == ('shoulder', 'elbow')
    if with_qd:
        np.testing.assert_array_equal(back.velocities_table, qd)
    else:
        assert back.velocities_table is None
    ts = np.linspace(-0.5, 3.5, 33)
    for a, b in zip(back.sample(ts), traj.sample(ts)):
        np.testing.assert_array_equal(a, b)
    if with_tau:
        np.testing.assert_array_equal(back.feedforward(ts), traj.feedforward(ts))
    else:
        assert back.feedforward(1.0) is None


def test_csv_handwritten(tmp_path):
    p = tmp_path / 'a.csv'
    p.write_text('# planner output\ntime, j1, j2, tau1, tau2\n'
                 '0, 0, 1.5, 0.1, 0.2\n\n1, 0.5, 1.0, 0.3, 0.4\n2, 1.0, 0.5, 0.5, 0.6\n')
    traj = WaypointTrajectory.from_file(p)
    assert traj.joint_names == ('j1', 'j2')
    np.testing.assert_allclose(traj.feedforward(0.5), [0.2, 0.3])
    p2 = tmp_path / 'b.csv'
    p2.write_text('0,0,1\n1,1,2\n')  # no header: all columns after t are joints
    traj2 = WaypointTrajectory.from_file(p2)
    assert traj2.n_joints == 2 and traj2.joint_names is None
    p3 = tmp_path / 'c.csv'   # rates in any column order, recognised by their qd* names
    p3.write_text('t,q1,q2,tau1,tau2,qd1,qd2\n0,0,1.5,0.1,0.2,0,0\n1,0.5,1.0,0.3,0.4,0.6,-0.5\n'
                  '2,1.0,0.5,0.5,0.6,0,0\n')
    traj3 = WaypointTrajectory.from_file(p3)
    assert traj3.n_joints == 2
    np.testing.assert_allclose(traj3.sample(1.0)[1], [0.6, -0.5])
    np.testing.assert_allclose(traj3.feedforward(0.5), [0.2, 0.3])
    p3.write_text('t,q1,q2,qd1\n0,0,1.5,0\n1,0.5,1.0,0\n')
    with pytest.raises(ValueError, match=r'1 joint-rate \(qd\*\) columns for 2'):
        WaypointTrajectory.from_file(p3)


def test_yaml_handwritten(tmp_path):
    p = tmp_path / 'a.yaml'
    p.write_text('description: test\njoint_names: [a, b]\n'
                 'points:\n  - [0.0, 0.0, 1.5]\n  - [2.0, 1.0, 0.5]\n'
                 'tau:\n  - [0.0, 1.0]\n  - [2.0, 3.0]\n')
    traj = WaypointTrajectory.from_file(p)
    np.testing.assert_allclose(traj.feedforward(1.0), [1.0, 2.0])
    np.testing.assert_allclose(traj.sample(2.0)[0], [1.0, 0.5])


@pytest.mark.parametrize('text, match', [
    ('t,q1,q2\n0,0,0\n0,1,1\n', 'strictly increasing'),
    ('t,q1,q2\n0,0,0\n1,1\n', 'line 3: expected 3 columns, got 2'),
    ('t,q1,q2\n0,0,0\n1,nan,1\n', 'NaN'),
    ('t,q1,q2\n0,0,0\n1,abc,1\n', 'not a number'),
    ('t,q1,q2\n0,0,0\n', 'at least 2'),
    ('t,q1,q2,tau1\n0,0,0,0\n1,1,1,1\n', 'torque'),
    ('t\n0\n1\n', 'at least one joint'),
    ('', 'no data rows'),
])
def test_malformed_csv(tmp_path, text, match):
    p = tmp_path / 'bad.csv'
    p.write_text(text)
    with pytest.raises(ValueError, match=match) as ei:
        WaypointTrajectory.from_file(p)
    assert 'bad.csv' in str(ei.value)


@pytest.mark.parametrize('text, match', [
    ('points:\n  - [0, 0, 0]\n  - [1, 1]\n', 'points row 1: expected 3 values, got 2'),
    ('points:\n  - [0, 0, 0]\n  - [0, 1, 1]\n', 'strictly increasing'),
    ('points:\n  - [0, 0, 0]\n  - [1, .nan, 1]\n', 'NaN'),
    ('joint_names: [a, b, c]\npoints:\n  - [0, 0, 0]\n  - [1, 1, 1]\n', 'expected 4 values'),
    ('points:\n  - [0, 0, 0]\n  - [1, 1, 1]\ntau:\n  - [0, 0]\n', 'one row per point'),
    ('points:\n  - [0, 0, 0]\n  - [1, 1, 1]\ntau:\n  - [0, 0]\n  - [0]\n',
     'tau row 1: expected 2'),
    ('pts: []\n', 'unknown key'),
    ('joint_names: [a]\n', 'missing "points"'),
    ('- 1\n- 2\n', 'mapping'),
    ('points: [[0, 0], [1, x]]\n', 'not a number'),
    ('points: [\n', 'invalid YAML'),
])
def test_malformed_yaml(tmp_path, text, match):
    p = tmp_path / 'bad.yaml'
    p.write_text(text)
    with pytest.raises(ValueError, match=match):
        WaypointTrajectory.from_file(p)


def test_unknown_extension(tmp_path):
    p = tmp_path / 'x.txt'
    p.write_text('0,0\n1,1\n')
    with pytest.raises(ValueError, match='unknown waypoint file type'):
        WaypointTrajectory.from_file(p)


# ---------------------------------------------------------------- factory

def test_factory_builds_all(tmp_path):
    lengths = (L1, L2)
    t = make_trajectory({'type': 'yao1993', 'a': 0.1, 'b': 0.01, 'duration': 3.0,
                         'elbow': 'down'}, lengths)
    assert isinstance(t, Yao1993Trajectory) and t.L == L1
    np.testing.assert_allclose(t.sample(0.0)[0], [0.0, math.pi / 2], atol=1e-14)
    t = make_trajectory({'type': 'quintic', 'q0': [0, 1], 'qf': [1, 0], 'duration': 2.0},
                        lengths)
    assert isinstance(t, QuinticTrajectory)
    t = make_trajectory({'type': 'quintic_tip', 'p0': [0.7, 0.2], 'pf': [0.1, 0.8],
                         'duration': 2.0, 'elbow': 'up'}, lengths)
    assert isinstance(t, QuinticTrajectory)
    t = make_trajectory({'type': 'cartesian_quintic', 'p0': [0.7, 0.2], 'pf': [0.1, 0.8],
                         'duration': 2.0}, lengths)
    assert isinstance(t, CartesianQuinticTrajectory)
    WaypointTrajectory(TIMES, QTAB).to_file(tmp_path / 'w.csv')
    t = make_trajectory({'type': 'waypoints', 'file': str(tmp_path / 'w.csv')}, lengths)
    assert isinstance(t, WaypointTrajectory)
    t = make_trajectory({'type': 'waypoints', 'file': 'w.csv'}, lengths, base_dir=tmp_path)
    assert isinstance(t, WaypointTrajectory)
    # joint-space types work without lengths and for any n
    t = make_trajectory({'type': 'quintic', 'q0': [0, 1, 2], 'qf': [1, 0, 2], 'duration': 1})
    assert t.n_joints == 3


@pytest.mark.parametrize('spec, match', [
    ({'type': 'spline'}, "unknown trajectory type 'spline'"),
    ({'a': 0.1}, "missing 'type'"),
    ({'type': 'quintic', 'q0': [0, 0], 'duration': 1.0}, r"missing key\(s\) \['qf'\]"),
    ({'type': 'cartesian_quintic', 'p0': [0.7, 0.2], 'duration': 1.0}, "'pf'"),
    ({'type': 'waypoints'}, "'file'"),
    ({'type': 'yao1993', 'alpha': 0.1}, r"unknown key\(s\) \['alpha'\]"),
    ({'type': 'yao1993', 'elbow': 'left'}, 'elbow'),
    ({'type': 'quintic', 'q0': [0, 0, 0], 'qf': [1, 1, 1], 'duration': 1.0}, '3 joints'),
    ({'type': 'waypoints', 'file': '/nonexistent/wp.csv'}, 'not found'),
])
def test_factory_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        make_trajectory(spec, (L1, L2))


def test_factory_needs_lengths_for_ik_types():
    with pytest.raises(ValueError, match='link lengths'):
        make_trajectory({'type': 'yao1993'})
    with pytest.raises(ValueError, match='must be a dict'):
        make_trajectory(['yao1993'], (L1, L2))
