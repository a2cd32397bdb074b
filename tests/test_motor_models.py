"""Motor models per joint, the limit at every RK4 stage, Coulomb friction, current commands."""

import dataclasses

import numpy as np
import pytest
import yaml

from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams, ParameterError
from flexarm_sim import kernels
from flexarm_sim.motor import clamp_torque, coulomb_friction, torque_envelope
from flexarm_sim.params import MotorParams, resolve_arm_file
from flexarm_sim.simulator import Simulator
from flexarm_sim.symbolic import mass_bias_np
from tests.reference_rk4 import rk4_reference

#: the Quanser 2DSFL shoulder (config_2dslf.m); the resistance is an assumption (not in the file)
QUANSER = dict(type="current", gear_ratio=100.0, torque_constant=0.119, back_emf_constant=0.119,
               efficiency=0.75, current_limit=0.94, voltage_limit=28.0, resistance=3.0)


def _current_arm(command="current", **joint):
    link = LinkParams(0.5, 1.0, 20.0, 1, "clamped_free")
    return FlexibleArm(ArmParams([link], [JointParams(motor=MotorParams(**dict(QUANSER, command=command)),
                                                      **joint)]))


def test_current_envelope_is_the_amplifier_current_and_voltage_limit():
    m = MotorParams(**QUANSER)
    ktg = 0.75 * 0.119 * 100.0
    assert m.output_torque_constant == pytest.approx(ktg, rel=1e-15)
    lim = ArmParams([LinkParams(0.5, 1.0, 20.0)], [JointParams(motor=m)]).motor_limits()
    qd = np.linspace(-4.0, 4.0, 81)
    lo, hi = torque_envelope(qd[:, None], lim)
    # independently: the largest current the amplifier drives, |I| <= I_max and V_max >= R I + Kb Kg q̇
    emf = 0.119 * 100.0 * qd
    i_hi = np.minimum(0.94, (28.0 - emf) / 3.0)
    i_lo = np.maximum(-0.94, (-28.0 - emf) / 3.0)
    np.testing.assert_allclose(hi[:, 0], ktg * i_hi, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lo[:, 0], ktg * i_lo, rtol=1e-12, atol=1e-12)
    assert lim.no_load_speed[0] == pytest.approx(28.0 / (0.119 * 100.0))   # W1_MAX of config_2dslf.m


def test_torque_speed_joints_keep_the_papers_line():
    params = ArmParams.from_yaml("mlcc_table1")
    lim = params.motor_limits()
    np.testing.assert_array_equal(lim.k1, [66.0, 29.0])
    np.testing.assert_array_equal(lim.k2, np.array([66.0, 29.0]) / 3.5)
    assert np.all(np.isinf(lim.torque_limit)) and np.all(lim.command_gain == 1.0)
    explicit = ArmParams(params.links, [JointParams(motor=MotorParams("torque_speed", stall_torque=66.0,
                                                                       no_load_speed=3.5)),
                                        JointParams(motor=dict(type="torque_speed", stall_torque=29.0,
                                                               no_load_speed=3.5))])
    for a, b in zip(explicit.motor_limits(), lim):
        np.testing.assert_array_equal(a, b)
    assert params.command_unit == "N m"


@pytest.mark.parametrize("joint, said", [
    (dict(motor=dict(type="current", gear_ratio=100)), "a current motor needs"),
    (dict(motor=dict(type="stepper")), "type must be one of"),
    (dict(motor=dict(QUANSER, efficiency=1.5)), "efficiency must be in"),
    (dict(motor=dict(QUANSER, stall_torque=3.0)), "a current motor takes no"),
    (dict(motor=dict(type="torque_speed", stall_torque=1.0, no_load_speed=2.0, command="current")),
     "command: current needs a motor of type current"),
    (dict(stall_torque=1.0, no_load_speed=2.0, motor=dict(QUANSER)), "either stall_torque"),
    (dict(stall_torque=1.0), "needs stall_torque and no_load_speed, or motor"),
    (dict(stall_torque=1.0, no_load_speed=2.0, coulomb_velocity=0.0), "coulomb_velocity must be"),
    (dict(stall_torque=1.0, no_load_speed=2.0, coulomb_friction=-0.1), "coulomb_friction must be"),
])
def test_bad_motor_and_friction_fields_are_refused_naming_the_field(joint, said):
    link = dict(length=1.0, linear_density=1.0, flexural_rigidity=1.0)
    with pytest.raises(ParameterError, match="joints\\[0\\]: .*" + said.replace("[", "\\[")):
        ArmParams.from_dict(dict(links=[link], joints=[joint]))


def test_regularised_coulomb_law_tends_to_the_sign():
    qd = np.array([-1.0, -0.1, -1e-3, 1e-3, 0.1, 1.0])
    errors = [np.max(np.abs(coulomb_friction(qd, 0.2, v) - 0.2 * np.sign(qd))) for v in (1e-2, 1e-3, 1e-4)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-6 * 0.2 + 0.2 * np.tanh(-10.0) + 0.2
    assert abs(coulomb_friction(1e-3, 0.2, 1e-5) - 0.2) < 1e-12
    assert coulomb_friction(0.0, 0.2, 1e-3) == 0.0


def _friction_arm(tau_c, v_c=0.01):
    p = ArmParams.from_yaml("mlcc_table1")
    joints = [dataclasses.replace(j, coulomb_friction=tau_c, coulomb_velocity=v_c) for j in p.joints]
    return FlexibleArm(dataclasses.replace(p, joints=tuple(joints)))


def test_coulomb_friction_dissipates_energy_monotonically():
    arm = _friction_arm(3.0)
    sim = Simulator(arm, 1e-3, substeps=8)
    sim.reset([0.0, 0.0], [1.5, -2.0])
    energy, power = [arm.energy(sim.q, sim.qd)], []
    for _ in range(800):
        power.append(-float(np.sum(coulomb_friction(sim.qd[:2], 3.0, 0.01) * sim.qd[:2])))
        sim.step([0.0, 0.0])
        energy.append(arm.energy(sim.q, sim.qd))
    power.append(-float(np.sum(coulomb_friction(sim.qd[:2], 3.0, 0.01) * sim.qd[:2])))
    energy, power = np.array(energy), np.array(power)
    assert np.all(np.diff(energy) < 0.0) and np.all(power < 0.0)   # strictly decreasing while moving
    # the loss is the friction's work ∫ τ_c tanh(q̇/v_c) q̇ dt (trapezoid over the periods)
    work = np.sum(0.5 * (power[1:] + power[:-1])) * 1e-3
    assert energy[-1] - energy[0] == pytest.approx(work, rel=1e-3)
    free = Simulator(_friction_arm(0.0), 1e-3, substeps=8)     # without it the energy is conserved
    free.reset([0.0, 0.0], [1.5, -2.0])
    free.run(np.zeros((800, 2)))
    assert abs(arm.energy(free.q, free.qd) - energy[0]) < 1e-6 * energy[0]
    assert energy[0] - energy[-1] > 0.1 * energy[0]


def test_zero_coulomb_friction_is_bit_identical_to_none():
    plain, zero = FlexibleArm(ArmParams.from_yaml("mlcc_table1")), _friction_arm(0.0, 0.05)
    assert zero.kernel_model.with_coulomb[0] == 0
    taus = np.random.default_rng(2).normal(0.0, 40.0, (300, 2))
    a, b = Simulator(plain, 1e-3), Simulator(zero, 1e-3)
    for sim in (a, b):
        sim.reset([0.1, -0.2])
    sa, ta = a.run(taus)
    sb, tb = b.run(taus)
    assert np.array_equal(sa, sb) and np.array_equal(ta, tb)


def test_symbolic_dynamics_carry_the_coulomb_friction():
    arm = _friction_arm(2.5, 0.05).with_payload(1.0, 0.01)
    n, km = arm.n_dof, arm.kernel_model
    rng = np.random.default_rng(4)
    q, qd = rng.normal(size=(n, 4)), rng.normal(scale=0.05, size=(n, 4))
    M, h = mass_bias_np(km, 1.0, 0.01, q, qd)
    _, h0 = mass_bias_np(FlexibleArm(ArmParams.from_yaml("mlcc_table1")).kernel_model, 1.0, 0.01, q, qd)
    for k in range(4):
        _, hk = arm.mass_bias(q[:, k], qd[:, k])
        np.testing.assert_allclose(h[k], hk, rtol=0, atol=1e-12 * max(1, np.abs(hk).max()))
        np.testing.assert_allclose(h[k, :2] - h0[k, :2], 2.5 * np.tanh(qd[:2, k] / 0.05), rtol=1e-10)
    import casadi as ca
    x, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    from flexarm_sim.symbolic import symbolic_mass_bias
    _, hs = symbolic_mass_bias(km, 1.0, 0.01, x, v)
    f = ca.Function("h", [x, v], [hs])
    np.testing.assert_allclose(np.asarray(f(q[:, 0], qd[:, 0])).ravel(), h[0], rtol=1e-12, atol=1e-12)


def _stagewise_rk4(arm, x, command, dt, substeps):
    """Independent RK4 with the envelope applied at each stage's joint speed (numpy, the
    public forward dynamics and motor.clamp_torque)."""
    n, nj, lim = arm.n_dof, arm.n_joints, arm.params.motor_limits()

    def f(s):
        tau = clamp_torque(lim.command_gain * command, s[n:n + nj], lim)
        return np.concatenate([s[n:], arm.forward_dynamics(s[:n], s[n:], tau)])

    return rk4_reference(f, x, dt, substeps)


@pytest.mark.parametrize("which", ["mlcc_table1", "current"])
def test_the_limit_holds_at_every_rk4_stage(which):
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1")) if which == "mlcc_table1" else _current_arm()
    sim = Simulator(arm, 2e-3, substeps=4)
    rng = np.random.default_rng(7)
    big = 500.0 if which == "mlcc_table1" else 5.0           # far outside the envelope
    sim.reset(rng.normal(size=arm.n_joints), rng.normal(size=arm.n_joints) * 2.0)
    for _ in range(40):
        command = rng.choice([-big, big], arm.n_joints)
        x = sim.state.copy()
        applied = sim.step(command)
        np.testing.assert_allclose(sim.state, _stagewise_rk4(arm, x, command, 2e-3, 4), rtol=1e-10, atol=1e-12)
        lim = arm.params.motor_limits()
        np.testing.assert_array_equal(applied, clamp_torque(lim.command_gain * command, x[arm.n_dof:][:arm.n_joints],
                                                            lim))
    # the compiled rollout is the same path
    again = Simulator(arm, 2e-3, substeps=4)
    again.reset(sim.q, sim.qd)
    commands = rng.choice([-big, big], (30, arm.n_joints))
    states, _ = again.run(commands)
    for k in range(30):
        sim.step(commands[k])
        assert np.array_equal(sim.state, states[k + 1])


def test_apply_envelope_false_still_means_no_clamp():
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    sim = Simulator(arm, 1e-3, apply_envelope=False)
    sim.reset()
    tau = np.array([500.0, -300.0])
    assert np.array_equal(sim.step(tau), tau)
    y = np.zeros(2 * arm.n_dof)
    kernels.rk4_step(y, tau, 1e-3, 4, arm.kernel_model._replace(clamp=np.zeros(1, dtype=np.int64)), 0.0, 0.0)
    assert np.array_equal(sim.state, y)


def test_a_current_command_drives_the_torque_constant_times_the_current():
    arm = _current_arm()
    ktg = arm.params.motor_limits().command_gain[0]
    assert arm.params.command_unit == "A" and ktg == pytest.approx(0.75 * 0.119 * 100.0)
    sim = Simulator(arm, 1e-3)
    sim.reset()
    assert sim.step([0.5]) == pytest.approx([ktg * 0.5], rel=1e-15)      # at rest: inside the limits
    sim.reset()
    assert sim.step([3.0]) == pytest.approx([ktg * 0.94], rel=1e-15)     # the current limit
    torque_arm = _current_arm(command="torque")
    ref = Simulator(torque_arm, 1e-3)
    ref.reset()
    sim.reset()
    for _ in range(50):
        sim.step([0.5])
        ref.step([ktg * 0.5])
    np.testing.assert_allclose(sim.state, ref.state, rtol=1e-12, atol=1e-15)


QUANSER_YAML_JOINT = {"motor": dict(QUANSER, command="current"), "viscous_friction": 0.0}


@pytest.mark.ros
def test_plant_node_takes_currents_where_the_arm_file_says_so(ros_env_factory, tmp_path):
    import rclpy
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger
    from flexarm_sim.graph import EFFORT_COMMANDS, JOINT_STATES, PLANT_RESET, RELIABLE, STRAIN_GAUGES, stamp_ns
    from rosgraph import NodeProcess, Probe

    data = yaml.safe_load(resolve_arm_file("mlcc_table1").read_text())
    data["name"] = "mlcc_table1_current"
    data["joints"] = [dict(QUANSER_YAML_JOINT), dict(QUANSER_YAML_JOINT)]
    path = tmp_path / "current_arm.yaml"
    path.write_text(yaml.safe_dump(data))
    (tmp_path / "plant").mkdir()
    arm = FlexibleArm(ArmParams.from_yaml(path))
    probe = Probe("motor_probe")
    try:
        for topic in (JOINT_STATES, STRAIN_GAUGES):
            probe.subscribe(topic)
        probe.commands = probe.node.create_publisher(EFFORT_COMMANDS.msg_type, EFFORT_COMMANDS.name, RELIABLE)
        with NodeProcess("flexarm-plant", "--ros-args", "-p", f"arm:={path}", env=ros_env_factory(),
                         log_dir=tmp_path / "plant"):
            probe.wait_for_subscribers(probe.commands)
            assert probe.call(Trigger, PLANT_RESET, Trigger.Request()).success
            probe.wait_until(lambda: probe.messages[JOINT_STATES.name], what="sample 0")
            currents = [[0.3, -0.2]] * 20 + [[2.0, -2.0]] * 20
            efforts, sim = [], Simulator(arm, 1e-3)
            sim.reset()
            for current in currents:
                before = stamp_ns(probe.latest(JOINT_STATES.name).header.stamp)
                probe.commands.publish(Float64MultiArray(data=current))
                probe.wait_until(lambda: stamp_ns(probe.messages[JOINT_STATES.name][-1].header.stamp) > before,
                                 timeout=5, what="the next sample")
                msg = probe.latest(JOINT_STATES.name)
                efforts.append(np.array(msg.effort))
                expected = sim.step(current)
                np.testing.assert_array_equal(np.array(msg.position), sim.q[:2])
                np.testing.assert_array_equal(efforts[-1], expected)
            ktg = arm.params.motor_limits().command_gain
            np.testing.assert_allclose(efforts[0], ktg * np.array([0.3, -0.2]), rtol=1e-15)   # N m, not A
            assert np.all(np.abs(efforts[-1]) <= ktg * 0.94 + 1e-12)
    finally:
        probe.close()
        rclpy.try_shutdown()


def _mlcc_with_motor(command):
    p = ArmParams.from_yaml("mlcc_table1")
    motor = MotorParams(**dict(QUANSER, current_limit=8.0, resistance=0.4, command=command))
    return FlexibleArm(dataclasses.replace(p, joints=tuple(JointParams(motor=motor) for _ in p.joints)))


def test_in_process_closed_loop_sends_currents_as_the_controller_node_does():
    from flexarm_control.closed_loop import run_closed_loop
    from flexarm_control.controllers import OpenLoopController
    from flexarm_control.trajectories import make_trajectory
    traj = make_trajectory({"type": "quintic", "q0": [0.0, 0.0], "qf": [0.6, 0.3], "duration": 0.5})
    records = []
    for command in ("current", "torque"):
        arm = _mlcc_with_motor(command)
        records.append(run_closed_loop(arm, OpenLoopController(FlexibleArm(arm.params.with_modes(1)), traj, duration=0.6), 0.6))
    current, torque = records
    assert np.any(current["saturated"])                       # the cap Ktg·I_max binds on the way
    # τ → I = τ/Ktg → Ktg·I: the same torques up to rounding (which the clamped loop then carries on)
    np.testing.assert_allclose(current["tau"][:50], torque["tau"][:50], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(current["tau"], torque["tau"], rtol=0, atol=1e-3 * np.abs(torque["tau"]).max())
    np.testing.assert_allclose(current["q"], torque["q"], rtol=0, atol=1e-5)
