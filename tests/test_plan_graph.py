"""The planned trajectory drives the ROS graph: flexarm-plan → best.csv → plant + controller.

``flexarm-plan`` solves the Robotica 2009 optimal-control problem on the rigid arm (1 kg,
p0 = (0.5, 0) → pf = (0.5, 0.5), elbow up, t_f = 1 s) and writes ``best.csv`` (t, q1, q2,
tau1, tau2). The plant (flexible EI = 50 arm, 2 modes/link, 1 kg, lockstep) and the
controller (SMC on the EI = 50 arm with 1 mode/link, ``trajectory.type: waypoints``,
``trajectory.file``, ``feedforward: true``) run as processes over real DDS. Checked: the
trial equals the in-process loop bit for bit; the joints follow the planned q(t) and end at
the goal; the applied torques are the planned ones plus a small correction; both nodes use
the Robotica arms' own motors (8 N m stall, 3.5 rad/s), inside whose envelope the plan lies.
"""

import time

import numpy as np
import pytest
import rclpy

from flexarm_control.settings import build_controller
from stepwise_loop import simulate_closed_loop
from flexarm_control.trajectories import WaypointTrajectory
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.motor import clamp_torque
from flexarm_sim.graph import EFFORT_COMMANDS, JOINT_STATES, stamp_ns
from rosgraph import NodeProcess, Probe, run_lockstep_trial, run_to_exit

pytestmark = pytest.mark.ros
PLANNER, PLANT = "robotica2009_rigid", "robotica2009_ei50"
PAYLOAD = 1.0        # kg, planned and carried
RUN = 1.5            # s: the 1 s motion and 0.5 s at the goal
DT = 1e-3
# tolerances (measured in-process: 0.97 mrad, 0.28 mrad at the end, RMS 0.08 N m, max 0.74 N m)
JOINT_TOL, GOAL_TOL = 3e-3, 1e-3                  # rad
TAU_RMS_TOL, TAU_MAX_TOL = 0.3, 1.5               # N m (stall torque 8 N m)


@pytest.fixture(scope="module")
def plan(ros_env_factory, tmp_path_factory):
    out = tmp_path_factory.mktemp("plan")
    t0 = time.perf_counter()
    res = run_to_exit("flexarm-plan", "--arm", PLANNER, "--payload", str(PAYLOAD), "--tf", "1",
                      "--elbows", "up:up", "--out", str(out), "--quiet", env=ros_env_factory(), timeout=120)
    assert res.returncode == 0, res.stderr
    print(f"flexarm-plan: {time.perf_counter() - t0:.1f} s")
    path = out / "best.csv"
    assert path.read_text().splitlines()[0] == "t,q1,q2,tau1,tau2"
    return path, WaypointTrajectory.from_file(path)


def controller_settings(path):
    return {"arm": PLANT, "payload_estimate": PAYLOAD, "run_duration": RUN,
            "trajectory.type": "waypoints", "trajectory.file": str(path), "feedforward": True}


@pytest.fixture(scope="module")
def probe():
    p = Probe("plan_graph_probe")
    for topic in (JOINT_STATES, EFFORT_COMMANDS):
        p.subscribe(topic)
    yield p
    p.close()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def graph(plan, ros_env_factory, tmp_path_factory, probe):
    path, traj = plan
    logs = tmp_path_factory.mktemp("plan_graph")
    env = ros_env_factory()
    q0 = ",".join(repr(float(v)) for v in traj.q_start)
    with NodeProcess("flexarm-plant", "--ros-args", "-p", f"arm:={PLANT}", "-p", "mode:=lockstep",
                     "-p", f"payload_mass:={PAYLOAD}", "-p", f"initial_joint_positions:=[{q0}]",
                     env=env, log_dir=logs) as plant, \
            NodeProcess("flexarm-controller", "--ros-args", "-p", f"arm:={PLANT}",
                        "-p", f"payload_estimate:={PAYLOAD}", "-p", f"run_duration:={RUN}",
                        "-p", "trajectory.type:=waypoints", "-p", f"trajectory.file:={path}",
                        "-p", "feedforward:=true", env=env, log_dir=logs) as controller:
        end = int(round(RUN * 1e9))   # the nodes' own first trial: let it end and drain
        probe.wait_until(lambda: any(stamp_ns(m.header.stamp) == end for m in probe.messages[JOINT_STATES.name]),
                         timeout=60, what="the end of the first trial")
        time.sleep(0.2)
        yield plant, controller


def run_trial(probe):
    """The trial's samples and commands."""
    samples = run_lockstep_trial(probe, RUN)
    n = int(round(RUN / DT))
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) >= n, timeout=10,
                     what="the trial's commands")
    return samples, np.array([m.data for m in probe.messages[EFFORT_COMMANDS.name]])


def test_planned_trajectory_drives_plant_and_controller(graph, plan, probe):
    path, traj = plan
    samples, commands = run_trial(probe)
    n = int(round(RUN / DT))
    assert sorted(samples) == [k * 1_000_000 for k in range(n + 1)] and commands.shape == (n, 2)
    q = np.array([samples[k * 1_000_000].position for k in range(n + 1)])
    effort = np.array([samples[k * 1_000_000].effort for k in range(1, n + 1)])  # applied over [t_k-1, t_k)
    t = np.arange(n + 1) * DT

    # the same trial as the in-process loop (same file, settings, payload, start), to the last bit
    plant = FlexibleArm(ArmParams.from_yaml(PLANT).with_payload(PAYLOAD))
    rec = simulate_closed_loop(plant, build_controller(controller_settings(path)), RUN, DT)
    assert np.array_equal(q, rec["q"][:, :2])
    np.testing.assert_array_equal(commands, rec["tau"][:n])

    # follows the planned q(t) and ends at the goal
    err = np.abs(q - traj.sample(t)[0]).max(axis=0)
    goal = np.abs(q[-1] - traj.q_end)
    # applied torques = planned ones + a small correction, over the motion
    m = int(round(traj.duration / DT))
    planned = traj.feedforward(t[:m])
    diff = effort[:m] - planned
    rms, peak = np.sqrt(np.mean(diff ** 2)), np.abs(diff).max()
    print(f"\nplanned trajectory over DDS: joint error max {err} rad, at the end {goal} rad; "
          f"torque − planned: RMS {rms:.3f}, max {peak:.3f} N m (planned peak {np.abs(planned).max():.2f})")
    assert err.max() < JOINT_TOL and goal.max() < GOAL_TOL
    assert rms < TAU_RMS_TOL and peak < TAU_MAX_TOL
    np.testing.assert_array_equal(effort, commands)        # the plant applied the commands unclamped


def test_plant_and_controller_use_the_robotica_motors(graph, plan, probe):
    path, traj = plan
    plant_params = ArmParams.from_yaml(PLANT)
    lim = plant_params.motor_limits()
    stall = list(lim.k1)
    assert stall == list(ArmParams.from_yaml(PLANNER).motor_limits().k1) == [8.0, 8.0]   # Robotica 2009 Table I
    assert list(lim.no_load_speed) == [3.5, 3.5]
    controller = build_controller(controller_settings(path))
    assert list(controller.arm.params.motor_limits().k1) == stall                      # clamp = the plant's motor
    # the plan lies inside that envelope along its own rates, and uses a good part of it
    t = np.linspace(0.0, traj.duration, 401)
    tau, qd = traj.feedforward(t), traj.sample(t)[1]
    np.testing.assert_array_equal(clamp_torque(tau, qd, lim), tau)
    assert np.abs(tau).max() > 0.5 * max(stall)
    # and the running nodes agree: every command inside the plant's envelope at the joint rate
    samples, commands = run_trial(probe)
    qd_k = np.array([samples[k * 1_000_000].velocity for k in range(commands.shape[0])])
    np.testing.assert_array_equal(clamp_torque(commands, qd_k, lim), commands)
