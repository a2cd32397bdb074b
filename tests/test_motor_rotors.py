"""Geared motors' rotors (MotorParams.rotor_inertia): a rotor turns at K_g q̇_j relative to its
stator, which rides on the frame joint j is mounted on, so its kinetic energy is
½ J_m (K_g q̇_j + ω_stator)², not that of a hub inertia K_g² J_m turning with link j."""

import dataclasses

import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams, ParameterError
from flexarm_sim.model import tip_loads
from flexarm_sim.params import MotorParams
from flexarm_sim.simulator import Simulator
from flexarm_sim.symbolic import mass_bias_np

KG, JM = (100.0, 50.0), (6.28e-6, 1.03e-6)   # the Quanser 2DSFL's drives (config_2dslf.m)


def _motor(kg, jm):
    return MotorParams("current", gear_ratio=kg, torque_constant=0.1, back_emf_constant=0.1, efficiency=0.75,
                       current_limit=1.0, voltage_limit=28.0, resistance=3.0, rotor_inertia=jm)


def geared_arm(modes=2, rotors=JM, hubs=(0.0007, 0.0004)) -> FlexibleArm:
    links = [LinkParams(0.2, 0.76, 2.7, modes, "clamped_free", thickness=0.00127),
             LinkParams(0.2, 0.27, 0.46, modes, "clamped_free", thickness=0.0009)]
    joints = [JointParams(mass=m, hub_inertia=h, motor=_motor(kg, jm))
              for m, h, kg, jm in zip((0.0, 1.5), hubs, KG, rotors)]
    return FlexibleArm(ArmParams(links, joints))


def test_rigid_arm_rotor_energy_is_that_of_a_rotor_on_its_stator():
    """Rigid links: the rotors add ½ J_m1 (K_g1 θ̇1)² + ½ J_m2 (θ̇1 + K_g2 θ̇2)² to the kinetic
    energy, i.e. J_m1 K_g1² to M11 and J_m2 [[1, K_g2], [K_g2, K_g2²]] to M_rr (written out here)."""
    with_rotors, without = geared_arm(0), geared_arm(0, rotors=(0.0, 0.0))
    for q2 in (-1.0, 0.0, 0.8):
        q = np.array([0.3, q2])
        added = with_rotors.mass_matrix(q) - without.mass_matrix(q)
        expected = JM[0] * KG[0] ** 2 * np.diag([1.0, 0.0]) + JM[1] * np.array([[1.0, KG[1]], [KG[1], KG[1] ** 2]])
        np.testing.assert_allclose(added, expected, rtol=1e-10, atol=1e-15)


def test_the_shoulders_rotor_is_a_hub_inertia_the_elbows_is_not():
    """On the fixed base the stator does not move: J_m K_g² as joint 1's hub inertia is the same
    arm. On the elbow the same swap changes M: a hub inertia turns with link 2's absolute angle."""
    arm = geared_arm(2)
    q = np.array([0.2, -0.5, 0.004, -0.001, 0.003, 0.0005])
    shoulder_as_hub = geared_arm(2, rotors=(0.0, JM[1]), hubs=(0.0007 + KG[0] ** 2 * JM[0], 0.0004))
    np.testing.assert_allclose(shoulder_as_hub.mass_matrix(q), arm.mass_matrix(q), rtol=1e-12, atol=1e-15)
    elbow_as_hub = geared_arm(2, rotors=(JM[0], 0.0), hubs=(0.0007, 0.0004 + KG[1] ** 2 * JM[1]))
    difference = elbow_as_hub.mass_matrix(q) - arm.mass_matrix(q)
    # the hub's row is link 2's absolute angle ω = θ̇1 + α̇1 + θ̇2; the rotor's ω_stator + K_g θ̇2
    stator = arm.kernel_model.angle[1] - np.eye(arm.n_dof)[1]
    hub, rotor = stator + np.eye(arm.n_dof)[1], stator + KG[1] * np.eye(arm.n_dof)[1]
    expected = KG[1] ** 2 * JM[1] * np.outer(hub, hub) - JM[1] * np.outer(rotor, rotor)
    np.testing.assert_allclose(difference, expected, rtol=1e-10, atol=1e-16)
    assert abs(difference[0, 0]) > 1e-3   # 2.6e-3 kg m² that link 1's rotation does not carry


def test_rotors_keep_the_mass_matrix_spd_the_symbolic_twin_equal_and_energy_conserved():
    arm, rng = geared_arm(2), np.random.default_rng(3)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.normal(0, 0.003, 4)])
        qd = rng.normal(0, 1.0, arm.n_dof)
        M, h = arm.mass_bias(q, qd)
        assert np.allclose(M, M.T, rtol=0, atol=1e-14) and np.linalg.eigvalsh(M).min() > 0.0
        M_np, h_np = mass_bias_np(arm.kernel_model, 0.0, 0.0, q, qd)
        np.testing.assert_allclose(M_np, M, rtol=1e-12, atol=1e-15)

    def drift(substeps):
        sim = Simulator(arm, 1e-3, substeps=substeps, apply_envelope=False)
        q0 = np.array([0.2, -0.6, 0.002, 0.0, -0.002, 0.0])
        sim.reset(q0, np.array([1.0, -3.0, 0.0, 0.0, 0.0, 0.0]))
        e0 = arm.energy(sim.q, sim.qd)
        states, _ = sim.run(np.zeros((300, 2)))
        energies = [arm.energy(s[:6], s[6:]) for s in states[::10]]
        return np.max(np.abs(np.array(energies) - e0)) / e0

    coarse, fine = drift(20), drift(40)
    assert coarse / fine > 12 and fine < 1e-6   # RK4's drift, nothing the rotors add


def test_a_locked_elbow_carries_its_rotor_as_a_rigid_body():
    """The clamped-loaded load of link 1 (joints locked) has the elbow's J_m, not J_m K_g²."""
    params = geared_arm(2).params
    (_, _, j_with), _ = tip_loads(params)
    bare = dataclasses.replace(params, joints=(params.joints[0], dataclasses.replace(
        params.joints[1], motor=dataclasses.replace(params.joints[1].motor, rotor_inertia=0.0))))
    (_, _, j_without), _ = tip_loads(bare)
    assert j_with - j_without == pytest.approx(JM[1], rel=1e-9)


@pytest.mark.parametrize("motor, said", [
    (dict(type="torque_speed", stall_torque=1.0, no_load_speed=2.0, rotor_inertia=1e-6), "takes no \\['rotor_inertia'\\]"),
    (dict(type="current", gear_ratio=50.0, torque_constant=0.1, back_emf_constant=0.1, current_limit=1.0,
          voltage_limit=28.0, resistance=3.0, rotor_inertia=-1e-6), "rotor_inertia must be"),
])
def test_bad_rotor_inertia_is_refused_naming_the_field(motor, said):
    link = dict(length=1.0, linear_density=1.0, flexural_rigidity=1.0)
    with pytest.raises(ParameterError, match="joints\\[0\\]: .*" + said):
        ArmParams.from_dict(dict(links=[link], joints=[dict(motor=motor)]))
