"""Sliding-mode controller + observer (flexarm_control.controllers, .law, .observer,
.nominal) on the MLCC Table 1 arm.

Plant: two pinned–pinned modes per link; controller/observer: one mode per
link; default trajectory defaults.DEFAULT_TRAJECTORY (3 s). Measured values are
printed (pytest -s) and asserted with margin.
"""

import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.motor import clamp_torque, torque_envelope
from flexarm_sim import kernels
from flexarm_sim.prescribed import prescribed_motion
from flexarm_control import controllers, defaults, law, observer
from flexarm_control.nominal import NominalModel, geometric_mean_spd
from flexarm_control.closed_loop import run_closed_loop
from flexarm_control.trajectories import make_trajectory

DT = 1e-3
T = defaults.DEFAULT_DURATION
TIP_BOUND = 0.010          # m; measured 1.7 mm nominal, ≤ 4.3 mm with ±50 % payload error


@pytest.fixture(scope="module")
def P():
    return ArmParams.from_yaml("mlcc_table1")


@pytest.fixture(scope="module")
def plant(P):
    return FlexibleArm(P)


@pytest.fixture(scope="module")
def ctrl_arm(P):
    return FlexibleArm(P.with_modes(1))


@pytest.fixture(scope="module")
def traj():
    return make_trajectory(defaults.DEFAULT_TRAJECTORY)


def run(plant, ctrl_arm, traj, q0=None, **kw):
    c = controllers.ClosedLoopController(ctrl_arm, traj, control_period=DT, duration=T, **kw)
    return run_closed_loop(plant, c, T, DT, substeps=8, q0=q0)


@pytest.fixture(scope="module")
def nominal(plant, ctrl_arm, traj):
    return run(plant, ctrl_arm, traj)


def tv(tau):
    return np.abs(np.diff(tau, axis=0)).sum(axis=0)


def test_mode_selection():
    assert law.mode_selection((2, 2), (1, 1)).tolist() == [0, 2]
    assert law.mode_selection((3, 2), (2, 0)).tolist() == [0, 1]
    np.testing.assert_array_equal(law.select_modes([1., 2., 3., 4.], (2, 2), (1, 1)), [1., 3.])
    with pytest.raises(ValueError):
        law.mode_selection((1, 1), (2, 1))
    lp = law.lambda_prime_matrix(0.3, (1, 2))
    np.testing.assert_array_equal(lp, [[0.3, 0, 0], [0, 0.3, 0.3]])


def test_schur_and_observer_model_match_eq4_eq33(ctrl_arm):
    rng = np.random.default_rng(0)
    q, qd, u = rng.normal(size=4) * 0.3, rng.normal(size=4), rng.normal(size=2) * 5
    M, N = ctrl_arm.mass_bias(q, qd)
    r, f = slice(0, 2), slice(2, 4)
    Mbar = M[r, r] - M[r, f] @ np.linalg.solve(M[f, f], M[f, r])
    Nbar = N[r] - M[r, f] @ np.linalg.solve(M[f, f], N[f])
    Mhat, Nhat, _, _ = NominalModel(ctrl_arm).evaluate(q, qd)
    np.testing.assert_allclose(Mhat, Mbar, rtol=1e-12)
    np.testing.assert_allclose(Nhat, Nbar, rtol=1e-12)
    # eq. 33: [M_ff − M_fr M_rr⁻¹ M_rf]⁻¹[−N_f + M_fr M_rr⁻¹ N_r − M_fr M_rr⁻¹ u]
    A = M[f, f] - M[f, r] @ np.linalg.solve(M[r, r], M[r, f])
    fhat = np.linalg.solve(A, -N[f] + M[f, r] @ np.linalg.solve(M[r, r], N[r] - u))
    obs = observer.SlidingModeObserver(ctrl_arm, DT)
    obs.reset(qd_f=qd[2:])
    np.testing.assert_allclose(obs.f_hat(q[:2], qd[:2], q[2:], u), fhat, rtol=1e-10)


def test_geometric_mean():
    A = np.array([[2.0, 0.3], [0.3, 1.0]])
    B = np.array([[5.0, -0.4], [-0.4, 3.0]])
    G = geometric_mean_spd(A, B)
    np.testing.assert_allclose(G, G.T)
    np.testing.assert_allclose(G @ np.linalg.solve(A, G), B, rtol=1e-10)   # G A⁻¹ G = B
    np.testing.assert_allclose(geometric_mean_spd(np.diag([1., 4.]), np.diag([9., 1.])),
                               np.diag([3., 2.]))


def test_jitted_clamp_equals_motor_clamp(P):
    rng = np.random.default_rng(1)
    lim = P.motor_limits()
    for _ in range(50):
        tau, qd = rng.normal(size=2) * 80, rng.normal(size=2) * 4
        out, sat = np.empty(2), np.empty(2, bool)
        kernels.clamp_torques(tau, qd, lim, out, sat)
        ref = clamp_torque(tau, qd, lim)
        np.testing.assert_array_equal(out, ref)
        np.testing.assert_array_equal(sat, ref != tau)


def test_tip_tracking_and_sliding_layer(nominal):
    e = nominal["tip_error"]
    print(f"\ntip error max {e.max()*1e3:.2f} mm, RMS {np.sqrt(np.mean(e**2))*1e3:.2f} mm, "
          f"hold max {e[2000:].max()*1e3:.2f} mm; max|s| {np.abs(nominal['s']).max(0)}")
    assert e.max() < TIP_BOUND / 2
    assert np.all(np.abs(nominal["s"]) <= defaults.DEFAULT_PHI)   # starts on s = 0, never leaves


def test_reaching_from_offset(plant, ctrl_arm, traj):
    # s0 = 1.5 Φ. NB: larger/other offsets (0.012, 0.02 rad) saturate the motors, excite
    # link 1's first mode (~2 mm, undamped plant, λ' = 0 adds no damping) and the elastic
    # term of N̄ then keeps |s| out of the layer for ~1.5 s (0.012 rad: 0.27 m tip error).
    r = run(plant, ctrl_arm, traj, q0=[0.015, -0.015])
    inside = np.all(np.abs(r["s"]) <= defaults.DEFAULT_PHI, axis=1)
    out = np.flatnonzero(~inside)
    t_reach = (out.max() + 1) * DT if out.size else 0.0
    print(f"\nreaching time from s0 = {np.abs(r['s'][0])}: {t_reach*1e3:.0f} ms; "
          f"tip error after 0.5 s {r['tip_error'][500:].max()*1e3:.2f} mm")
    assert out.size and t_reach < 0.2
    assert r["tip_error"][500:].max() < TIP_BOUND


def test_torque_inside_envelope(nominal, P):
    lim = P.motor_limits()
    stall = lim.k1
    lo, hi = torque_envelope(nominal["qd"][:, :2], lim)
    tau = nominal["tau"]
    assert np.all(tau >= lo - 1e-12) and np.all(tau <= hi + 1e-12)
    np.testing.assert_array_equal(tau[:-1], clamp_torque(nominal["tau_raw"][:-1],
                                                         nominal["qd"][:-1, :2], lim))
    peak = np.abs(tau).max(0) / np.array(stall)
    print(f"\npeak |tau|/stall {peak}")
    assert not nominal["saturated"].any() and np.all(peak > 0.2)


def test_observer_convergence(plant, ctrl_arm, traj):
    from flexarm_sim.simulator import Simulator
    res = {}
    for name, gains in (("default", defaults.DEFAULT_OBSERVER_GAINS), ("paper", defaults.PAPER_OBSERVER_GAINS)):
        c = controllers.ClosedLoopController(ctrl_arm, traj, control_period=DT, duration=T,
                                     observer_gains=gains)
        if name == "paper":  # made ready before its first step, as the controller node does
            assert c.prepare() is c
        sim = Simulator(plant, DT, substeps=8)
        sim.reset(np.zeros(2))
        c.reset(qd_f_hat=np.full(2, 0.05))     # 0.05 m/s initial estimate error
        err = []
        for k in range(int(T / DT) + 1):
            q, qd = sim.q, sim.qd
            r = c.step(k * DT, q[:2], qd[:2], q[[2, 4]])
            err.append(r.qd_f_hat - qd[[2, 4]])
            sim.step(r.tau)
        res[name] = np.abs(np.array(err))
    d, p = res["default"], res["paper"]
    sig_last = np.sqrt(np.mean(plant_qdf_last(plant, ctrl_arm, traj) ** 2))
    rms = lambda e, a, b: np.sqrt(np.mean(e[a:b] ** 2))
    print(f"\nobserver |x̃2| (0.05 at t=0): default k12=1e3: {d[10].max():.4f} @10 ms, "
          f"{d[100].max():.5f} @0.1 s, RMS last 1 s {rms(d, 2000, 3001):.2e} "
          f"(q̇_f RMS {sig_last:.2e}); paper k12=1e5: {p[1000].max():.4f} @1 s, "
          f"{p[3000].max():.4f} @3 s")
    assert d[100].max() < 0.05 * 0.05                   # ~e^{-100 t}
    assert rms(d, 2000, 3001) < 0.1 * rms(d, 0, 100)
    assert rms(d, 2000, 3001) < 0.5 * sig_last
    assert 0.2 * 0.05 < p[1000].max() < 0.8 * 0.05      # paper gains: rate k22/k12 ≈ 1/s


def plant_qdf_last(plant, ctrl_arm, traj, _cache={}):
    if "v" not in _cache:
        r = run(plant, ctrl_arm, traj)
        _cache["v"] = r["qd"][2000:, [2, 4]]
    return _cache["v"]


def test_boundary_layer_reduces_chattering(plant, ctrl_arm, traj, nominal):
    sign = run(plant, ctrl_arm, traj, switching="sign")
    ratio = tv(sign["tau"]).sum() / tv(nominal["tau"]).sum()
    print(f"\ntorque total variation: sat {tv(nominal['tau'])}, sign {tv(sign['tau'])}, "
          f"ratio {ratio:.0f}; sign tip max {sign['tip_error'].max()*1e3:.0f} mm")
    assert ratio > 20


@pytest.mark.parametrize("nominal_payload", [1.0, 3.0, (1.0, 3.0)])
def test_payload_mismatch(plant, ctrl_arm, traj, nominal_payload):
    r = run(plant.with_payload(2.0), ctrl_arm, traj, payload=nominal_payload)
    e = r["tip_error"]
    print(f"\nplant 2 kg, nominal {nominal_payload}: tip max {e.max()*1e3:.2f} mm, "
          f"peak tau {np.abs(r['tau']).max(0)}")
    assert np.all(np.isfinite(e)) and e.max() < TIP_BOUND


def test_rigid_exact_model_is_computed_torque_limit(P, traj):
    rigid = FlexibleArm(P.with_modes(0))
    r = run(rigid, rigid, traj, lambda_prime=0.0)
    print(f"\nrigid exact model: tip max {r['tip_error'].max():.2e} m")
    assert r["tip_error"].max() < 1e-5
    assert np.abs(r["s"]).max() < 1e-3


def test_open_loop_prescribed_motion(ctrl_arm, plant, traj):
    ol = controllers.OpenLoopController(ctrl_arm, traj, control_period=DT, duration=T)
    m = ol.motion
    k = 700
    M, N = ctrl_arm.mass_bias(m["q"][k], m["qd"][k])
    np.testing.assert_allclose(M @ m["qdd"][k] + N, np.r_[m["tau"][k], 0, 0], atol=1e-9)
    r = run_closed_loop(ctrl_arm, ol, T, DT)        # matched plant follows it
    assert np.abs(r["q"] - m["q"]).max() < 2e-3
    r = run_closed_loop(plant, ol, T, DT)
    print(f"\nopen loop on the 2-mode plant: tip max {r['tip_error'].max()*1e3:.2f} mm")
    assert r["tip_error"].max() < 0.02


def test_computed_torque_baseline(plant, ctrl_arm, traj):
    ct = controllers.ComputedTorqueController(ctrl_arm, traj, control_period=DT, duration=T)
    r = run_closed_loop(plant, ct, T, DT)
    print(f"\ncomputed torque: tip max {r['tip_error'].max()*1e3:.2f} mm")
    assert r["tip_error"].max() < TIP_BOUND


def test_varying_boundary_layer_runs(plant, ctrl_arm, traj):
    r = run(plant, ctrl_arm, traj, varying_phi=True, k_phi=0.01)
    assert r["tip_error"].max() < TIP_BOUND


# ------------------------------------------------------------ feed-forward (planned torques)
def inverse_dynamics_table(arm, traj_fn, t):
    """WaypointTrajectory on the knots t with τ_ff = the inverse-dynamics torque of its own spline.

    Rigid arm: τ = M q̈ + N at the reference; flexible arm: the torque of the prescribed
    joint motion with the modes from eq. 2-II (flexarm_sim.prescribed.prescribed_motion), modes at rest at t = 0.
    """
    from flexarm_control.trajectories import WaypointTrajectory
    bare = WaypointTrajectory(t, traj_fn(t))
    if arm.n_modes == 0:
        q, qd, qdd = bare.sample(t)
        tau = np.array([arm.mass_bias(q[k], qd[k])[0] @ qdd[k] + arm.mass_bias(q[k], qd[k])[1]
                        for k in range(t.size)])
    else:
        tau = prescribed_motion(arm, bare, DT, duration=bare.duration)["tau"]
    return WaypointTrajectory(t, bare.positions, feedforward=tau)


def test_feedforward_law_is_eq27_with_planned_model_terms(ctrl_arm):
    rng = np.random.default_rng(3)
    c = controllers.SlidingModeController(ctrl_arm, lambda_prime=0.05)
    for _ in range(20):
        q_r, qd_r = rng.normal(size=2) * 0.5, rng.normal(size=2)
        q_f, qd_f = rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-2
        q_ref, qd_ref, qdd_ref = q_r + rng.normal(size=2) * 1e-2, qd_r + rng.normal(size=2) * 0.1, rng.normal(size=2)
        u_plain, s_plain = c.control(q_r, qd_r, q_f, qd_f, q_ref, qd_ref, qdd_ref)
        Mhat, Nhat, _, _ = c.model.evaluate(np.r_[q_r, q_f], np.r_[qd_r, qd_f])
        u_ff, s_ff = c.control(q_r, qd_r, q_f, qd_f, q_ref, qd_ref, qdd_ref, tau_ff=Mhat @ qdd_ref + Nhat)
        np.testing.assert_allclose(u_ff, u_plain, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(s_ff, s_plain)
    # on the reference (e = 0, modes at rest): s = 0 and u is exactly the planned torque
    c0 = controllers.SlidingModeController(ctrl_arm)
    tau_ff = np.array([3.25, -1.5])
    z = np.zeros(2)
    u, s = c0.control(q_r, qd_r, z, z, q_r, qd_r, rng.normal(size=2), tau_ff=tau_ff)
    np.testing.assert_array_equal(s, 0.0)
    np.testing.assert_array_equal(u, tau_ff)


@pytest.mark.parametrize("modes", [0, 1])
def test_feedforward_of_the_exact_inverse_dynamics_tracks_from_t0(P, traj, modes):
    arm = FlexibleArm(P.with_modes(modes).with_payload(1.0))      # plant = nominal model
    t = np.arange(0, int(round(traj.duration / DT)) + 1) * DT
    table = inverse_dynamics_table(arm, lambda tt: traj.sample(tt)[0], t)
    dur = traj.duration + 0.5
    runs = {}
    for name, tr in (("planned", table), ("zero", type(table)(t, table.positions, feedforward=0 * table.feedforward_table))):
        c = controllers.ClosedLoopController(arm, tr, control_period=DT, duration=dur, payload=1.0,
                                     feedforward=True)
        runs[name] = run_closed_loop(arm, c, dur, DT, substeps=8)
    r, z = runs["planned"], runs["zero"]
    q_ref = table.sample(r["t"])[0]
    err = np.abs(r["q"][:, :2] - q_ref).max(axis=1)
    n = t.size
    tau_ff = table.feedforward(r["t"][:n])
    du = np.abs(r["tau"][:n - 1] - tau_ff[:n - 1]).max()
    err_zero = np.abs(z["q"][:, :2] - q_ref).max()
    print(f"\n{modes} mode(s): joint error max {err.max():.2e} rad (first 50 ms {err[:50].max():.2e}), "
          f"|tau - tau_ff| max {du:.2e} N m of {np.abs(tau_ff).max():.1f}; zero feed-forward: {err_zero:.2e} rad")
    # measured: rigid 4.9e-7 (first 50 ms) / 1.1e-6 rad, 1 mode 6.6e-6 / 6.4e-5 rad
    assert err[:50].max() < 2e-5 and err.max() < 2e-4                # tiny from t = 0
    # the loop adds almost nothing: what it adds makes up for the zero-order hold (the torque
    # of t_k held over [t_k, t_k+1) lags the continuous one by ≈ τ̇·dt/2, 0.07 N m here)
    assert du < 5e-3 * np.abs(tau_ff).max()
    assert err_zero > 100 * err.max()                                # the feed-forward is used
    assert not r["saturated"].any()


def test_feedforward_refused_without_torques(tmp_path):
    from flexarm_control.settings import build_controller
    with pytest.raises(ValueError, match="feed-forward torques"):
        build_controller({"feedforward": True})                      # the default quintic has none
    path = tmp_path / "q_only.csv"
    path.write_text("t,q1,q2\n0,0,0\n1,0.5,0.2\n")
    with pytest.raises(ValueError, match="feed-forward torques"):
        build_controller({"feedforward": True, "trajectory.type": "waypoints", "trajectory.file": str(path)})
    build_controller({"feedforward": False, "trajectory.type": "waypoints", "trajectory.file": str(path)})
    path.write_text("t,q1,q2,tau1,tau2\n0,0,0,1,2\n1,0.5,0.2,3,4\n")
    c = build_controller({"feedforward": True, "trajectory.type": "waypoints", "trajectory.file": str(path)})
    assert c.feedforward and c.reference.feedforward(0.5)[1]
    assert not c.reference.feedforward(1.5)[1]                       # after the table: eq. 27
    with pytest.raises(ValueError, match="control_mode smc"):
        build_controller({"feedforward": True, "control_mode": "open_loop",
                          "trajectory.type": "waypoints", "trajectory.file": str(path)})
