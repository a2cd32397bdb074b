"""Rigid tip bodies on the links' tip frames (issue 11 item 1): physics checks and refusals."""

import dataclasses

import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams, PayloadParams
from flexarm_sim.params import ParameterError, TipBody
from flexarm_sim.simulator import Simulator
from flexarm_sim.symbolic import mass_bias_np

G = 9.81
BODY1 = TipBody(1.2, 0.04, 0.15)   # mass, inertia about its centre, offset along the tip frame's x
BODY2 = TipBody(0.3, 0.002, 0.05)


def arm_with_bodies(shape="clamped_loaded", modes=2, ei=(60.0, 25.0), gravity=(0.0, -G), body1=BODY1,
                    body2=BODY2, payload=(0.2, 0.001)):
    links = [LinkParams(0.6, 1.5, ei[0], modes, shape, tip_body=body1),
             LinkParams(0.5, 0.8, ei[1], modes, shape, tip_body=body2)]
    joints = [JointParams(20.0, 3.0, 0.0, 0.01), JointParams(8.0, 4.0, 0.3, 0.004)]
    return FlexibleArm(ArmParams(links, joints, PayloadParams(*payload), gravity))


def random_states(arm, count, rng):
    for _ in range(count):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, arm.n_joints), rng.normal(0, 0.02, arm.n_modes)])
        yield q, rng.normal(0, 1.5, arm.n_dof)


@pytest.mark.parametrize("shape", ["clamped_loaded", "clamped_free", "pinned_pinned"])
def test_mass_matrix_spd_and_symbolic_twin_equal_to_kernel(shape):
    arm, rng = arm_with_bodies(shape), np.random.default_rng(5)
    for q, qd in random_states(arm, 20, rng):
        M, h = arm.mass_bias(q, qd)
        assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0.0
        M_np, h_np = mass_bias_np(arm.kernel_model, arm.payload_mass, arm.payload_inertia, q, qd)
        assert np.allclose(M_np, M, rtol=1e-12, atol=1e-12 * np.abs(M).max())
        assert np.allclose(h_np, h, rtol=1e-12, atol=1e-11 * np.abs(h).max())


def _energy_drift(arm, substeps, duration=1.0):
    sim = Simulator(arm, 1e-3, substeps=substeps, apply_envelope=False)
    q0 = np.zeros(arm.n_dof)
    q0[: arm.n_joints] = [0.3, -0.8]
    q0[arm.n_joints:] = 0.005
    qd0 = np.zeros(arm.n_dof)
    qd0[: arm.n_joints] = [1.0, -2.0]
    sim.reset(q0, qd0)
    e0 = arm.energy(sim.q, sim.qd)
    states, _ = sim.run(np.zeros((int(duration / sim.control_period), arm.n_joints)))
    n = arm.n_dof
    energies = np.array([arm.energy(s[:n], s[n:]) for s in states[::10]])
    return np.max(np.abs(energies - e0)) / (abs(e0) + arm.kinetic_energy(q0, qd0))


def test_energy_is_conserved_with_tip_bodies(record_property):
    """Free undamped motion under gravity: the drift is RK4's (falls ≥ 12× when the step halves)."""
    arm = arm_with_bodies()
    coarse, fine = _energy_drift(arm, 16), _energy_drift(arm, 32)
    record_property("relative_energy_drift", fine)
    assert coarse / fine > 12
    assert fine < 1e-6


def rigid_reference_mass(q2, L1, L2, rod1, rod2, hub1, hub2, m_joint2, body1, body2, payload):
    """M_rr of a rigid two-link arm (uniform rods; body1 rigid on link 1 at L1 + d1, body2 and
    the payload rigid on link 2), by the parallel-axis theorem, written independently of the model."""
    c2 = np.cos(q2)
    m_p, i_p = payload
    # link 2's bodies: (mass, position along link 2, inertia about the centre)
    outer = [(rod2, L2 / 2, rod2 * L2**2 / 12), (body2.mass, L2 + body2.offset, body2.inertia), (m_p, L2, i_p)]
    a = hub2 + sum(j + m * x * x for m, x, j in outer)          # about joint 2
    mass2 = sum(m for m, _, _ in outer) + m_joint2
    first2 = sum(m * x for m, x, _ in outer)
    b = first2 * L1
    inner = hub1 + rod1 * L1**2 / 3 + body1.inertia + body1.mass * (L1 + body1.offset) ** 2
    m11 = inner + mass2 * L1**2 + a + 2 * b * c2
    return np.array([[m11, a + b * c2], [a + b * c2, a]])


def test_rigid_limit_mass_matrix_is_the_rigid_arm_with_bodies():
    """At q_f = 0 the joint block M_rr is the rigid arm's for any EI and basis: link 1 carries
    its body (point mass at L1 + d plus J_c, the parallel-axis theorem), link 2 its own."""
    for shape, modes in (("clamped_loaded", 2), ("clamped_free", 3), ("pinned_pinned", 2), ("clamped_free", 0)):
        arm = arm_with_bodies(shape, modes)
        for q2 in (-2.0, -0.4, 0.0, 0.7, 2.9):
            q = np.zeros(arm.n_dof)
            q[:2] = 0.3, q2
            M = arm.mass_matrix(q)[:2, :2]
            ref = rigid_reference_mass(q2, 0.6, 0.5, 0.9, 0.4, 0.01, 0.004, 0.3, BODY1, BODY2, (0.2, 0.001))
            assert np.allclose(M, ref, rtol=1e-12, atol=1e-13)


def _swing_difference(ei_scale, dt=1e-4, duration=0.6):
    """Max joint-angle difference of the flexible arm from the rigid one (0 modes), free swing."""
    rigid = arm_with_bodies("clamped_free", 0)
    flex = arm_with_bodies("clamped_loaded", 2, ei=(60.0 * ei_scale, 25.0 * ei_scale))
    q0 = [-1.2, 0.6]
    worst = 0.0
    sims = [Simulator(a, dt, substeps=max(1, int(np.sqrt(ei_scale))), apply_envelope=False)
            for a in (rigid, flex)]
    for sim in sims:
        sim.reset(q0)
    steps = np.zeros((int(duration / dt), 2))
    (s_r, _), (s_f, _) = (sim.run(steps) for sim in sims)
    worst = np.max(np.abs(s_r[:, :2] - s_f[:, :2]))
    return worst


def test_stiff_links_converge_to_the_rigid_arm_with_bodies(record_property):
    errors = [_swing_difference(s) for s in (10.0, 100.0, 1000.0)]
    record_property("rigid_limit_errors_rad", errors)
    assert errors[0] > errors[1] > errors[2]
    assert errors[1] / errors[2] > 5  # ∝ 1/EI
    assert errors[2] < 1e-3


def test_body_at_the_last_tip_equals_the_payload():
    """A tip body with offset 0 on the last link is the payload (same point, same rotation),
    and a massless-inertia body at offset 0 on link 1 is joint 2's lumped mass."""
    base = dict(shape="clamped_loaded", modes=2, payload=(0.0, 0.0))
    with_body = arm_with_bodies(body1=None, body2=TipBody(0.7, 0.03, 0.0), **base)
    with_payload = arm_with_bodies(body1=None, body2=None, **dict(base, payload=(0.7, 0.03)))
    a = arm_with_bodies(body1=TipBody(0.9, 0.0, 0.0), body2=None, **base)
    params = a.params
    b = FlexibleArm(dataclasses.replace(params, links=(dataclasses.replace(params.links[0], tip_body=None),
                                                       params.links[1]),
                                        joints=(params.joints[0],
                                                dataclasses.replace(params.joints[1], mass=1.2))))
    rng = np.random.default_rng(9)
    for q, qd in random_states(with_body, 10, rng):
        for x, y in ((with_body, with_payload), (a, b)):
            Mx, hx = x.mass_bias(q, qd)
            My, hy = y.mass_bias(q, qd)
            assert np.allclose(Mx, My, rtol=1e-12, atol=1e-12)
            assert np.allclose(hx, hy, rtol=1e-12, atol=1e-10)


def test_tip_body_moves_with_the_tip_slope():
    """Deflecting link 1 (joints at 0) moves the body's centre by φ(L) q + d φ'(L) q: the
    body's share of the modal mass is m (φ(L) + d φ'(L))² + J_c φ'(L)²."""
    arm = arm_with_bodies(body2=None, gravity=(0.0, 0.0))
    link = arm.links[0]
    f = arm.flex
    delta = arm.mass_matrix(np.zeros(arm.n_dof))[f, f] - _same_basis_without_body(arm).mass_matrix(
        np.zeros(arm.n_dof))[f, f]
    phi, dphi = link.tip_value, link.tip_slope
    m, j, d = BODY1.mass, BODY1.inertia, BODY1.offset
    expected = m * np.outer(phi + d * dphi, phi + d * dphi) + j * np.outer(dphi, dphi)
    assert np.allclose(delta[:2, :2], expected, rtol=1e-12, atol=1e-14)
    assert np.allclose(delta[2:, :], 0.0, atol=1e-14) and np.allclose(delta[:, 2:], 0.0, atol=1e-14)


def _same_basis_without_body(arm):
    """The arm without link 1's body but with the same mode shapes (the shapes' tip load kept)."""
    twin = FlexibleArm(arm.params)
    params = dataclasses.replace(arm.params, links=(dataclasses.replace(arm.params.links[0], tip_body=None),
                                                    arm.params.links[1]))
    twin.params = params
    twin._km = twin._build_kernel_model()
    return twin


@pytest.mark.parametrize("body, message", [
    ({"mass": -1.0}, "links[0]: tip_body: mass must be a finite number >= 0"),
    ({"mass": 1.0, "inertia": float("nan")}, "links[0]: tip_body: inertia must be a finite number >= 0"),
    ({"mass": 1.0, "offset": float("inf")}, "links[0]: tip_body: offset must be a finite number"),
    ({"mass": 1.0, "offset": "far"}, "links[0]: tip_body: offset must be a number"),
    ({"mass": 1.0, "colour": "red"}, "links[0]: tip_body: unknown key 'colour'"),
    ([1.0, 0.1], "links[0]: tip_body must be a mapping"),
    ({"mass": {"value": 1.0, "unit": "kg"}, "inertia": {"value": True}}, "inertia must be a number"),
])
def test_bad_tip_bodies_are_refused_naming_the_field(body, message):
    data = {"links": [{"length": 1.0, "linear_density": 1.0, "flexural_rigidity": 10.0, "tip_body": body}],
            "joints": [{"stall_torque": 1.0, "no_load_speed": 1.0}]}
    with pytest.raises(ParameterError) as info:
        ArmParams.from_dict(data)
    assert message in str(info.value)


def test_arm_file_tip_body_with_units_is_read():
    data = {"links": [{"length": 1.0, "linear_density": 1.0, "flexural_rigidity": 10.0, "mode_shape": "clamped_loaded",
                       "tip_body": {"mass": {"value": 1.5, "unit": "kg", "source": "x"}, "inertia": 0.1,
                                    "offset": {"value": 0.02, "unit": "m"}}}],
            "joints": [{"stall_torque": 1.0, "no_load_speed": 1.0}]}
    arm = ArmParams.from_dict(data)
    assert arm.links[0].tip_body == TipBody(1.5, 0.1, 0.02)
    assert arm.links[0].mode_shape == "clamped_loaded"
