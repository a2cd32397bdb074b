"""Physics checks of the assumed-modes model against independent references."""

import dataclasses
import functools

import numpy as np
import pytest
from scipy.optimize import brentq

from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams, PayloadParams
from flexarm_sim.modes import clamped_free_roots
from flexarm_sim.simulator import SimulationError, Simulator

G = 9.81


def two_link(ei=1025.0, modes=2, shape="pinned_pinned", payload=(0.7, 0.02), gravity=(0.0, -G),
             joint_mass=0.8, hub=(0.05, 0.03), damping=0.0, friction=0.0):
    links = [LinkParams(1.0, 4.68, ei, modes, shape, damping), LinkParams(0.8, 3.1, ei, modes, shape, damping)]
    joints = [JointParams(66.0, 3.5, 0.0, hub[0], friction), JointParams(29.0, 3.5, joint_mass, hub[1], friction)]
    return FlexibleArm(ArmParams(links, joints, PayloadParams(*payload), gravity))


ARMS = {
    "pinned_gravity": lambda: two_link(),
    "clamped_gravity": lambda: two_link(shape="clamped_free", modes=3),
    "mixed_rigid_link": lambda: FlexibleArm(ArmParams(
        [LinkParams(1.0, 4.68, 1025.0, 0), LinkParams(1.0, 4.68, 1025.0, 2, "clamped_free")],
        [JointParams(66.0, 3.5), JointParams(29.0, 3.5, 1.0, 0.1)], PayloadParams(2.0, 0.1))),
    "mlcc_table1": lambda: FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(3.0)),
}


def random_states(arm, count, rng):
    for _ in range(count):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, arm.n_joints), rng.normal(0, 0.02, arm.n_modes)])
        yield q, rng.normal(0, 1.5, arm.n_dof)


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_symmetric_positive_definite(name):
    arm, rng = ARMS[name](), np.random.default_rng(1)
    for q, _ in random_states(arm, 50, rng):
        M = arm.mass_matrix(q)
        assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0.0
        # MLCC paper property II: the Schur complement seen by the joints is SPD too
        r, f = arm.rigid, arm.flex
        if arm.n_modes:
            S = M[r, r] - M[r, f] @ np.linalg.solve(M[f, f], M[f, r])
            assert np.linalg.eigvalsh(S).min() > 0.0


def _numeric_jacobian(fun, q, eps=1e-6):
    cols = []
    for k in range(q.size):
        dq = np.zeros_like(q)
        dq[k] = eps
        cols.append((fun(q + dq) - fun(q - dq)) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("name", ARMS)
def test_bias_matches_lagrange_equations_of_the_mass_matrix(name):
    """Coriolis/centrifugal terms = Ṁq̇ − ½∂(q̇ᵀMq̇)/∂q, gravity+elastic = ∂V/∂q (finite differences)."""
    arm, rng = ARMS[name](), np.random.default_rng(2)
    zero = np.zeros(arm.n_dof)
    for q, qd in random_states(arm, 10, rng):
        dM = _numeric_jacobian(arm.mass_matrix, q)  # dM[i, j, k] = ∂M_ij/∂q_k
        velocity_terms = np.einsum("ijk,k,j->i", dM, qd, qd) - 0.5 * np.einsum("jik,j,k->i", dM.transpose(0, 2, 1), qd, qd)
        potential_terms = _numeric_jacobian(lambda x: np.array([arm.potential_energy(x)]), q)[0]
        expected = velocity_terms + potential_terms
        got = arm.bias(q, qd)
        assert np.allclose(got, expected, rtol=1e-6, atol=1e-6 * np.abs(expected).max())
        assert np.allclose(arm.bias(q, zero), potential_terms, rtol=1e-6, atol=1e-7 * np.abs(expected).max())


def _energy_drift(arm, substeps, duration=2.0):
    sim = Simulator(arm, 1e-3, substeps=substeps, apply_envelope=False)
    q0 = np.zeros(arm.n_dof)
    q0[: arm.n_joints] = [0.3, -0.8]
    q0[arm.n_joints:] = 0.01
    qd0 = np.zeros(arm.n_dof)
    qd0[: arm.n_joints] = [1.0, -2.0]
    sim.reset(q0, qd0)
    e0 = arm.energy(sim.q, sim.qd)
    energies = []
    for _ in range(int(duration / sim.control_period)):
        sim.step(np.zeros(arm.n_joints))
        energies.append(arm.energy(sim.q, sim.qd))
    return np.max(np.abs(np.array(energies) - e0)) / (abs(e0) + arm.kinetic_energy(q0, qd0))


@pytest.mark.parametrize("name", ["pinned_gravity", "clamped_gravity", "mlcc_table1"])
def test_energy_is_conserved_in_free_undamped_motion(name, record_property):
    """Energy drift is integration error only: it vanishes at RK4's order as the step shrinks."""
    arm = ARMS[name]()
    coarse, fine = _energy_drift(arm, 16), _energy_drift(arm, 32)
    record_property("relative_energy_drift", fine)
    print(f"{name}: relative energy drift over 2 s, h = 62.5/31.25 us: {coarse:.2e} / {fine:.2e}")
    assert coarse / fine > 12  # ≥ 4th-order convergence: the model itself conserves energy
    assert fine < 2e-6


def test_power_balance_with_torque_damping_and_friction():
    """E(T) − E(0) = ∫ (q̇_rᵀτ − q̇ᵀDq̇) dt: torques and dissipation enter with the right sign."""
    arm = two_link(damping=0.02, friction=0.3)
    sim = Simulator(arm, 1e-4, substeps=1, apply_envelope=False)
    sim.reset([0.2, 0.4], [0.5, 0.0])
    tau = np.array([4.0, -1.5])
    D = arm.kernel_model.damping
    e0, work, dissipated = arm.energy(sim.q, sim.qd), 0.0, 0.0
    power_prev = (sim.qd[:2] @ tau, sim.qd @ D @ sim.qd)
    for _ in range(5000):
        sim.step(tau)
        power = (sim.qd[:2] @ tau, sim.qd @ D @ sim.qd)
        work += 0.5 * (power[0] + power_prev[0]) * sim.control_period
        dissipated += 0.5 * (power[1] + power_prev[1]) * sim.control_period
        power_prev = power
    change = arm.energy(sim.q, sim.qd) - e0
    assert dissipated > 0.01
    assert change == pytest.approx(work - dissipated, rel=1e-4, abs=1e-6)


# ------------------------------------------------------------ rigid limit
def rigid_two_link_reference(m1, m2, L1, L2, m_joint2, m_p, I_p, J1, J2, g):
    """Textbook rigid two-link arm (uniform rods), written independently of the model."""
    def dynamics(q, qd, tau):
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        a = m2 * L2**2 / 3 + m_p * L2**2 + J2 + I_p
        b = (m2 * L2 / 2 + m_p * L2) * L1
        M = np.array([[m1 * L1**2 / 3 + (m2 + m_p + m_joint2) * L1**2 + a + 2 * b * c2 + J1, a + b * c2],
                      [a + b * c2, a]])
        h = np.array([-b * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2), b * s2 * qd[0] ** 2])
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        grav = np.array([g * ((m1 / 2 + m2 + m_joint2 + m_p) * L1 * c1 + (m2 / 2 + m_p) * L2 * c12),
                         g * (m2 / 2 + m_p) * L2 * c12])
        return np.linalg.solve(M, tau - h - grav), M, h + grav
    return dynamics


#: the textbook rigid arm of the rigid-limit tests
RIGID_REFERENCE = dict(m1=4.68, m2=3.1 * 0.8, L1=1.0, L2=0.8, m_joint2=0.8, m_p=0.7, I_p=0.02, J1=0.05, J2=0.03, g=G)


def test_rigid_arm_equals_textbook_two_link_model():
    arm = two_link(modes=0)
    ref = rigid_two_link_reference(**RIGID_REFERENCE)
    rng = np.random.default_rng(3)
    for q, qd in random_states(arm, 20, rng):
        _, M_ref, h_ref = ref(q, qd, np.zeros(2))
        M, h = arm.mass_bias(q, qd)
        assert np.allclose(M, M_ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(h, h_ref, rtol=1e-11, atol=1e-11)


@functools.lru_cache(maxsize=None)
def _rigid_swing(duration: float, dt: float) -> np.ndarray:
    """θ1, θ2 of the rigid reference after each RK4 step of the free swing from (−1.5, −0.5) rad;
    the same steps for every arm compared with it at this dt, so computed once (read-only)."""
    dynamics = rigid_two_link_reference(**RIGID_REFERENCE)
    x = np.array([-1.5, -0.5, 0.0, 0.0])
    f = lambda y: np.concatenate([y[2:], dynamics(y[:2], y[2:], np.zeros(2))[0]])
    out = np.empty((int(duration / dt), 2))
    for k in range(out.shape[0]):
        k1 = f(x); k2 = f(x + dt / 2 * k1); k3 = f(x + dt / 2 * k2); k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = x[:2]
    out.flags.writeable = False
    return out


def _swing(arm, duration=1.0, dt=2e-5):
    """Free swing under gravity from θ1 = −1.5, θ2 = −0.5 rad (Robotica 2009 model check): the
    largest joint-angle difference from the rigid reference (RK4 at the same dt)."""
    sim = Simulator(arm, dt, substeps=1, apply_envelope=False)
    sim.reset([-1.5, -0.5])
    err = 0.0
    for x in _rigid_swing(duration, dt):
        sim.step(np.zeros(2))
        err = max(err, np.max(np.abs(sim.q[:2] - x)))
    return err


@pytest.mark.parametrize("shape", ["pinned_pinned", "clamped_free"])
def test_flexible_arm_converges_to_rigid_arm_as_EI_grows(shape, record_property):
    errors = [_swing(two_link(ei=ei, modes=2, shape=shape), dt=5e-5 if ei < 1e5 else 2e-5)
              for ei in (1e3, 1e4, 1e5)]
    record_property("rigid_limit_errors_rad", errors)
    print(f"{shape}: max joint-angle difference vs rigid over 1 s, EI=1e3/1e4/1e5: {errors}")
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3
    # the error scales like 1/EI (static deflection ∝ load/EI)
    assert errors[1] / errors[2] > 5


# ------------------------------------------------------ natural frequencies
def one_link(shape, modes, tip_mass=0.0, length=0.9, rho=2.7, ei=310.0):
    return FlexibleArm(ArmParams([LinkParams(length, rho, ei, modes, shape)], [JointParams(1.0, 1.0)],
                                 PayloadParams(tip_mass)))


def test_locked_joint_frequencies_match_euler_bernoulli():
    L, rho, ei = 0.9, 2.7, 310.0
    c = np.sqrt(ei / (rho * L**4))
    cantilever = one_link("clamped_free", 5).natural_frequencies()
    expected = clamped_free_roots(5) ** 2 * c
    assert np.allclose(cantilever, expected, rtol=1e-9)
    pinned = one_link("pinned_pinned", 5).natural_frequencies()
    assert np.allclose(pinned, (np.arange(1, 6) * np.pi) ** 2 * c, rtol=1e-9)


def test_cantilever_with_tip_mass_converges_to_exact_frequency(record_property):
    """Rayleigh–Ritz on cantilever modes vs the exact tip-mass frequency equation."""
    L, rho, ei, m_tip = 0.9, 2.7, 310.0, 1.5
    ratio = m_tip / (rho * L)

    def char(b):  # 1 + cos cosh + (m/ρL)·βL·(cos sinh − sin cosh) = 0
        return 1 + np.cos(b) * np.cosh(b) + ratio * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b))

    beta1 = brentq(char, 0.5, 1.875)
    exact = beta1**2 * np.sqrt(ei / (rho * L**4))
    # 1, 3, 5 modes: 2, 4, 6 coordinates, sizes the two-link arms compile anyway (the kernels
    # specialise on the coordinate count, a new count costs a numba compile on a cold cache)
    errors = [one_link("clamped_free", m, m_tip).natural_frequencies()[0] / exact - 1 for m in (1, 3, 5)]
    record_property("tip_mass_frequency_errors", errors)
    assert all(e >= -1e-12 for e in errors)  # Rayleigh–Ritz is an upper bound
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3


def test_pinned_pinned_tip_slope_rotates_the_next_link():
    """End-effector deflection includes L2·φ1 (Yao 1993 App. 1) although sin modes vanish at the tip."""
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    q = np.zeros(arm.n_dof)
    q[2] = 0.01  # first mode of link 1
    tip = arm.tip_position(q)
    slope = np.pi * np.cos(np.pi) * 0.01  # φ1'(L) = (π/L) cos π
    assert tip[0] == pytest.approx(1.0 + np.cos(slope), abs=1e-12)
    assert tip[1] == pytest.approx(np.sin(slope), abs=1e-12)
    assert np.allclose(arm.rigid_tip_position(q[:2]), [2.0, 0.0])
    assert arm.deflection(q, 0, [0.0, 1.0]) == pytest.approx([0.0, 0.0], abs=1e-14)
    assert arm.deflection(q, 0, 0.5)[0] == pytest.approx(0.01)


def test_strain_needs_thickness_and_follows_curvature():
    params = ArmParams.from_yaml("mlcc_table1")
    thick = dataclasses.replace(params, links=tuple(dataclasses.replace(l, thickness=0.01) for l in params.links))
    arm = FlexibleArm(thick)
    q = np.zeros(arm.n_dof)
    q[2] = 0.002
    # w = 0.002 sin(πx): w''(½) = −0.002 π², strain = −(t/2) w''
    assert arm.strain(q, 0, 0.5)[0] == pytest.approx(0.005 * 0.002 * np.pi**2)
    with pytest.raises(ValueError, match="thickness"):
        FlexibleArm(params).strain(q, 0, 0.5)


def test_a_step_to_a_non_finite_state_leaves_the_simulator_as_it_was():
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    sim = Simulator(arm, 1e-3, apply_envelope=False)
    sim.step([1.0, -1.0])
    state, tip = sim.state.copy(), sim.tip_position
    with pytest.raises(SimulationError):
        sim.step([1e308, 1e308])  # finite, but the state it drives to is not (no motor limit)
    assert np.array_equal(sim.state, state) and np.array_equal(sim.tip_position, tip) and sim.step_count == 1
    sim.step([1.0, -1.0])  # and it goes on from there
    assert sim.step_count == 2 and np.all(np.isfinite(sim.state))


def test_compiled_run_equals_stepping_and_clamps_like_the_motor():
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(2.0))
    taus = np.random.default_rng(5).uniform(-90, 90, size=(300, 2))
    stepped = Simulator(arm, 1e-3)
    states = [stepped.state.copy()]
    applied = []
    for tau in taus:
        applied.append(stepped.step(tau))
        states.append(stepped.state.copy())
        assert np.array_equal(stepped.tip_position, arm.tip_position(stepped.q))  # the tip of each new state
    run = Simulator(arm, 1e-3)
    run_states, run_applied = run.run(taus)
    assert np.array_equal(run_states, np.array(states)) and np.array_equal(run_applied, np.array(applied))
    prepared = Simulator(arm, 1e-3)
    assert prepared.prepare() is prepared  # made ready before its first step (as the plant node does)
    assert [prepared.step(tau).tolist() for tau in taus] == np.array(applied).tolist()
    assert np.array_equal(prepared.state, stepped.state)
    assert run.step_count == 300 and np.array_equal(run.state, stepped.state)
    assert np.array_equal(run.tip_position, stepped.tip_position)
    assert np.any(run_applied != taus)  # the envelope was active
    with pytest.raises(ValueError, match="finite"):
        run.run(np.full((2, 2), np.nan))
