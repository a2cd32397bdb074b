"""Indirect optimal control / maximum payload (Robotica 2009) on the project's arm model."""

import warnings

import numpy as np
import pytest

from flexarm_sim.model import FlexibleArm
from flexarm_sim.params import ArmParams
from flexarm_sim.symbolic import mass_bias_np
from flexarm_payload.planner.boundary import boundary_configs
from flexarm_payload.planner.canonical import compiled
from flexarm_payload.planner.max_payload import direct_max_payload, max_payload
from flexarm_payload.planner.problem import OptimalProblem, Weights
from flexarm_payload.planner.solve import BVPNotConverged, SolveSettings, solve_optimal
from flexarm_payload.planner.verify import verify
from flexarm_payload.planner.vibration import minimum_vibration, power_spectrum
from flexarm_payload.planner.waypoints import write_trajectory

Q0 = np.radians([60.0, -120.0])   # p0 = (0.5, 0), elbow up
QF = np.radians([90.0, -90.0])    # pf = (0.5, 0.5), elbow up


@pytest.fixture(scope="module")
def rigid():
    return FlexibleArm(ArmParams.from_yaml("robotica2009_rigid"))


@pytest.fixture(scope="module")
def sol1(rigid):
    a = rigid.with_payload(1.0)
    return a, solve_optimal(a, Q0, QF, 1.0)


@pytest.fixture(scope="module")
def search(rigid):
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    return max_payload(rigid, Q0, QF, 1.0, m_min=5.6, step=0.2, e=0.15,
                       settings=SolveSettings(max_nodes=1500))


@pytest.mark.parametrize("name", ["robotica2009_rigid", "robotica2009_ei5", "mlcc_table1", "yao1993"])
def test_numpy_dynamics_equal_numba_kernel(name):
    arm = FlexibleArm(ArmParams.from_yaml(name)).with_payload(1.7, 0.02)
    n = arm.n_dof
    rng = np.random.default_rng(3)
    q, qd = rng.normal(size=(n, 5)), rng.normal(size=(n, 5))
    M, h = mass_bias_np(arm.kernel_model, arm.payload_mass, arm.payload_inertia, q, qd)
    for k in range(5):
        Mk, hk = arm.mass_bias(q[:, k], qd[:, k])
        np.testing.assert_allclose(M[k], Mk, rtol=0, atol=1e-12 * max(1, np.abs(Mk).max()))
        np.testing.assert_allclose(h[k], hk, rtol=0, atol=1e-12 * max(1, np.abs(hk).max()))


@pytest.fixture(scope="module")
def flexible():
    """The EI = 50 arm with one mode per link (a small compiled canonical system)."""
    return FlexibleArm(ArmParams.from_yaml("robotica2009_ei50").with_modes(1)).with_payload(1.0)


def test_costate_equation_is_exact_gradient_of_hamiltonian(flexible):
    """ψ̇ = −∂H/∂X (CasADi AD of the model) against central differences of H, flexible arm."""
    arm = flexible
    n = arm.n_dof
    prob = OptimalProblem(arm, Q0, QF, 1.0, Weights.robotica(n, 3.0))
    prob.K1 = prob.K1 * 1e3          # unsaturated: U from ∂H/∂U = 0
    y = np.random.default_rng(1).normal(size=(4 * n, 2)) * 0.3

    def H(yy):
        u = prob.control_of(yy)[0]
        f = prob.rhs(0, yy)[:2 * n]
        L = 0.5 * (np.sum(prob.W2[:, None] * yy[n:2 * n] ** 2, 0) + np.sum(prob.R[:, None] * u ** 2, 0))
        return L + np.sum(yy[2 * n:] * f, 0)

    g = np.zeros((2 * n, 2))
    for k in range(2 * n):
        e = 1e-6 * max(1.0, abs(y[k]).max())
        yp, ym = y.copy(), y.copy()
        yp[k] += e
        ym[k] -= e
        g[k] = (H(yp) - H(ym)) / (2 * e)
    np.testing.assert_allclose(prob.rhs(0, y)[2 * n:], -g, rtol=1e-5, atol=1e-6 * np.abs(g).max())


@pytest.mark.parametrize("delta", [0.1, 0.0])
def test_newton_jacobian_equals_finite_differences(flexible, delta):
    """solve_bvp's fun_jac (exact partials + the control law's dU/dy) against central differences,
    with the barrier control (δ > 0) and with the exact clip (δ = 0, saturated and free points)."""
    n = flexible.n_dof
    prob = OptimalProblem(flexible, Q0, QF, 1.0, Weights.robotica(n, 3.0))
    prob.delta = delta
    y = prob.initial_guess(np.linspace(0.0, 1.0, 9))
    y += np.random.default_rng(2).normal(size=y.shape) * 0.05
    u, sigma, lo, hi = prob.control_of(y)
    if delta == 0.0:
        assert np.any((u == lo) | (u == hi)) and np.any((u > lo) & (u < hi))
    h = 1e-6
    fd = np.stack([(prob.rhs(0, y + h * e[:, None]) - prob.rhs(0, y - h * e[:, None])) / (2 * h)
                   for e in np.eye(4 * n)], axis=1)
    J = prob.rhs_jac(0, y)
    assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(fd))


def test_optimality_conditions_on_solution(sol1):
    arm, s = sol1
    assert s.converged and s.bc_error_eq17 < 1e-3
    assert s.max_speed == pytest.approx(1.2, abs=0.1)          # paper Fig. 10 case 1: ~1.2 rad/s
    inside = (s.u > s.lo + 1e-3) & (s.u < s.hi - 1e-3)
    assert inside.any()
    assert np.max(np.abs(s.sigma[inside])) < 1e-8              # ∂H/∂U = 0 where unsaturated
    assert np.all(s.u >= s.lo - 1e-9) and np.all(s.u <= s.hi + 1e-9)
    # state + costate equations: derivative of the collocation polynomial vs the canonical RHS
    t = np.linspace(0.0, 1.0, 157)
    dy = s.sol.sol.derivative()(t)
    f = s.problem.rhs(t, s.sol.sol(t))
    assert np.max(np.abs(dy - f)) < 1e-3 * max(1.0, np.abs(f).max())
    ver = verify(arm, s)
    assert ver["passed"] and ver["final_pos_error"] < 1e-6


def test_branches_and_waypoint_file(rigid, sol1, tmp_path):
    cfg = boundary_configs((0.5, 0.0), (0.5, 0.5), 0.5, 0.5)
    np.testing.assert_allclose(np.degrees(cfg[("up", "up")][0]), [60, -120], atol=1e-9)
    np.testing.assert_allclose(np.degrees(cfg[("up", "up")][1]), [90, -90], atol=1e-9)
    np.testing.assert_allclose(np.degrees(cfg[("down", "down")][1]), [0, 90], atol=1e-9)
    from flexarm_control.trajectories import WaypointTrajectory
    path = tmp_path / "plan.csv"
    write_trajectory(sol1[1], path)
    assert path.read_text().splitlines()[0] == "t,q1,q2,tau1,tau2"
    wt = WaypointTrajectory.from_file(path)
    np.testing.assert_allclose(wt.q_start, Q0, atol=1e-9)
    np.testing.assert_allclose(wt.q_end, QF, atol=1e-6)
    assert wt.feedforward(0.0) is not None


def test_rigid_max_payload_matches_direct_reference(rigid, search):
    m_ref, ok = direct_max_payload(rigid, Q0, QF, 1.0, N=15, m_guess=5.0)
    assert ok
    assert search.best is not None and search.best.verification["passed"]
    # indirect search (resolution e = 0.15) vs coarse trapezoidal collocation (N = 15)
    assert search.m_max == pytest.approx(m_ref, rel=0.04)
    assert 5.5 <= search.m_max <= 6.0                       # paper Table III/V: 5.85 kg


def test_verification_rejects_infeasible_payload(rigid, search):
    heavy = rigid.with_payload(3.0 * search.m_max)
    ver = verify(heavy, search.best)
    assert not ver["passed"] and ver["final_pos_error"] > 1e-2
    with pytest.raises(BVPNotConverged, match="solve_bvp failed|eq. 17"):
        solve_optimal(heavy, Q0, QF, 1.0, settings=SolveSettings(max_nodes=1000, deltas=(1.0,)),
                      raise_on_failure=True)


def test_minimum_vibration_weight_lowers_modal_rates(flexible):
    """Paper Section 5.5: a weight on the modal rates (no torque bounds) lowers ∫q̇_f² and the
    power of the modal rates' spectrum, at a slightly higher torque; both paths reach the goal."""
    sols = minimum_vibration(flexible, Q0, QF, 1.0, w_modes=(0.0, 500.0))
    n, nj = flexible.n_dof, flexible.n_joints
    t = np.linspace(0.0, 1.0, 2001)
    energy = {w: np.trapezoid(np.sum(s.sol.sol(t)[n + nj:2 * n] ** 2, 0), t) for w, s in sols.items()}
    assert all(s.converged and s.verification["passed"] for s in sols.values())
    assert energy[500.0] < 0.2 * energy[0.0]
    freq, power = power_spectrum(sols[0.0])
    _, damped = power_spectrum(sols[500.0])
    assert set(power) == {"q11", "q21", "dq11", "dq21"} and freq[1] == pytest.approx(1.0)
    assert damped["dq11"].sum() < 0.2 * power["dq11"].sum()
    assert np.abs(sols[500.0].u).max() >= np.abs(sols[0.0].u).max()


def test_compiled_functions_are_cached_and_fall_back_to_the_interpreter(tmp_path, monkeypatch):
    import casadi as ca
    x = ca.SX.sym("x", 2)
    f = ca.Function("cache_probe", [x], [ca.sin(x[0]) * x[1]])
    monkeypatch.setenv("FLEXARM_CACHE", str(tmp_path / "cache"))
    fast = compiled([f], "probe")["cache_probe"]
    assert len(list((tmp_path / "cache").glob("probe_*.so"))) == 1
    assert float(fast([0.3, 2.0])) == pytest.approx(np.sin(0.3) * 2.0, rel=1e-15)
    (tmp_path / "ro").write_text("a file, not a folder")
    monkeypatch.setenv("FLEXARM_CACHE", str(tmp_path / "ro" / "cache"))
    with pytest.warns(RuntimeWarning, match="interpreter"):
        slow = compiled([f], "probe")["cache_probe"]
    assert float(slow([0.3, 2.0])) == float(fast([0.3, 2.0]))
