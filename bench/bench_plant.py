"""Plant benchmarks: in-process real-time factor and accuracy, lockstep over DDS.

``run()`` returns one dict per figure (see bench/run.py):

* ``plant_rtf_in_process`` — simulated s per wall s of ``Simulator(arm, 1e-3).run(torques)`` (compiled)
  (RK4, compiled) on the MLCC Table 1 arm (two modes per link) for 3 s under
  :func:`torque`, the command held per 1 ms period (as the plant node does); baseline: one
  ``scipy.integrate.solve_ivp`` call over the 3 s, RK45, rtol 1e-6, atol 1e-9, on
  ``[q̇, arm.forward_dynamics(q, q̇, τ(t))]`` with the torque *continuous* in t.
* ``plant_accuracy_tip_mm_substeps{4,8}`` — max |tip(RK4) − tip(ref)| over the 3001 samples,
  ref = DOP853 rtol 1e-11 atol 1e-13 period by period with the same held torques.
* ``plant_lockstep_rtf_dds`` — the ``flexarm-plant`` process in lockstep driven by an echo
  controller in this process (EventsExecutor, spin_once loop, zero torque answered on
  every /joint_states sample); baseline: the same echo against ``bench/null_plant.py``.
* ``graph_lockstep_rtf_dds`` — ``flexarm-plant`` + ``flexarm-controller`` processes, trial of
  3 s started by /controller/reset then /plant/reset, timed until /clock reads 3.0 s;
  baseline: the plant_lockstep_rtf_dds (echo controller) figure.

The profile stays inside the motor envelope (checked: ``envelope_clamped_steps``), so the
RK4 simulator and the scipy integrations see the same torques.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from flexarm_sim.simulator import DEFAULT_SUBSTEPS, resolve_substeps

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", os.environ.get("FLEXARM_BENCH_DOMAIN_ID", "201"))

BENCH_DIR = Path(__file__).resolve().parent
BIN = Path(sys.executable).parent
DURATION = 3.0          # simulated seconds per measurement
PERIOD = 1e-3           # control period (s)
PERIOD_NS = 1_000_000
WARMUP = 0.5            # simulated seconds before the DDS echo measurement window
# wall-clock budgets (s) from process start to the last sample; teardown adds <= 5 s per
# process, so each DDS benchmark ends within 60 s even if a node hangs
ECHO_BUDGET = 24.0      # each of the two echo runs (plant, null plant) of plant_lockstep_rtf_dds
GRAPH_BUDGET = 48.0     # graph_lockstep_rtf_dds (two node processes)


def torque(t: float) -> np.ndarray:
    """The built-in profile (N m): slow swings plus components near modes 1 (7.5 Hz) and 2 (34 Hz)."""
    w = 2.0 * np.pi
    return np.array([8.0 * np.sin(w * t) + 3.0 * np.sin(w * 7.5 * t),
                     3.0 * np.cos(w * t) + 1.0 * np.sin(w * 34.0 * t)])


def make_arm():
    from flexarm_sim import ArmParams, FlexibleArm
    return FlexibleArm(ArmParams.from_yaml("mlcc_table1"))


def result(name, value, unit, baseline=None, baseline_name=None, higher_is_better=True, **extra):
    return dict(name=name, value=None if value is None else float(value), unit=unit,
                baseline=None if baseline is None else float(baseline), baseline_name=baseline_name,
                higher_is_better=higher_is_better, **extra)


# ------------------------------------------------------------------ in process
def _run_simulator(arm, substeps, compiled=True):
    """3 s of the RK4 simulator; returns (wall s, states (3001, 2n), clamped step count).

    ``compiled``: the whole torque sequence in one ``Simulator.run`` call; else one
    ``Simulator.step`` Python call per period (the node's path).
    """
    from flexarm_sim.simulator import Simulator
    sim = Simulator(arm, PERIOD, substeps=substeps)
    n_steps = int(round(DURATION / PERIOD))
    taus = np.array([torque(k * PERIOD) for k in range(n_steps)])
    start = time.perf_counter()
    if compiled:
        states, applied = sim.run(taus)
    else:
        states = np.empty((n_steps + 1, sim.state.size))
        states[0] = sim.state
        applied = np.empty_like(taus)
        for k in range(n_steps):
            applied[k] = sim.step(taus[k])
            states[k + 1] = sim.state
    wall = time.perf_counter() - start
    return wall, states, int(np.sum(np.any(applied != taus, axis=1)))


def _run_solve_ivp(arm):
    from scipy.integrate import solve_ivp
    n = arm.n_dof

    def rhs(t, y):
        return np.concatenate([y[n:], arm.forward_dynamics(y[:n], y[n:], torque(t))])

    start = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, DURATION), np.zeros(2 * n), method="RK45", rtol=1e-6, atol=1e-9)
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp baseline failed: {sol.message}")
    return wall, sol.nfev


def _reference(arm):
    """DOP853 (rtol 1e-11, atol 1e-13) period by period, torque held: states (3001, 2n)."""
    from scipy.integrate import solve_ivp
    n = arm.n_dof
    n_steps = int(round(DURATION / PERIOD))
    states = np.empty((n_steps + 1, 2 * n))
    states[0] = 0.0
    y = states[0].copy()
    for k in range(n_steps):
        tau = torque(k * PERIOD)

        def rhs(_t, y, tau=tau):
            return np.concatenate([y[n:], arm.forward_dynamics(y[:n], y[n:], tau)])

        sol = solve_ivp(rhs, (0.0, PERIOD), y, method="DOP853", rtol=1e-11, atol=1e-13)
        y = sol.y[:, -1]
        states[k + 1] = y
    return states


def _max_tip_error_mm(arm, states, ref):
    n = arm.n_dof
    return 1e3 * max(float(np.hypot(*(arm.tip_position(a[:n]) - arm.tip_position(b[:n]))))
                     for a, b in zip(states, ref))


def bench_in_process(repeats: int = 3) -> list[dict]:
    arm = make_arm()
    _run_simulator(arm, DEFAULT_SUBSTEPS)  # load the compiled kernels
    _run_simulator(arm, DEFAULT_SUBSTEPS, compiled=False)
    arm.forward_dynamics(np.zeros(arm.n_dof), np.zeros(arm.n_dof), np.zeros(arm.n_joints))
    sim_walls, step_walls, ivp_walls = [], [], []
    for _ in range(repeats):
        wall, states, clamped = _run_simulator(arm, DEFAULT_SUBSTEPS)
        sim_walls.append(wall)
        step_walls.append(_run_simulator(arm, DEFAULT_SUBSTEPS, compiled=False)[0])
        ivp_wall, nfev = _run_solve_ivp(arm)
        ivp_walls.append(ivp_wall)
    baseline = DURATION / min(ivp_walls)
    out = [result("plant_rtf_in_process", DURATION / min(sim_walls), "x realtime", baseline,
                  "solve_ivp RK45 (rtol 1e-6, continuous torque)", substeps=DEFAULT_SUBSTEPS,
                  envelope_clamped_steps=clamped, baseline_nfev=nfev,
                  wall_s=min(sim_walls), baseline_wall_s=min(ivp_walls)),
           result("plant_rtf_step_api", DURATION / min(step_walls), "x realtime", baseline,
                  "solve_ivp RK45 (rtol 1e-6, continuous torque)", substeps=DEFAULT_SUBSTEPS,
                  note="one Simulator.step Python call per period, as the plant node does")]
    start = time.perf_counter()
    ref = _reference(arm)
    ref_wall = time.perf_counter() - start
    chosen = resolve_substeps(DEFAULT_SUBSTEPS, arm, PERIOD)  # the plant's own count (auto: 4 here)
    for substeps in (chosen, 2 * chosen):
        states = _run_simulator(arm, substeps)[1]
        q_err = float(np.max(np.abs(states[:, :arm.n_dof] - ref[:, :arm.n_dof])))
        out.append(result(f"plant_accuracy_tip_mm_substeps{substeps}", _max_tip_error_mm(arm, states, ref),
                          "mm", higher_is_better=False,
                          note=f"max tip-position difference over 3 s, RK4 substeps {substeps} vs DOP853 "
                               "rtol 1e-11 atol 1e-13 (torque held per period)",
                          max_abs_q_error=q_err, reference_wall_s=ref_wall))
    return out


# ------------------------------------------------------------------ over DDS
class BenchTimeout(RuntimeError):
    pass


class Deadline:
    def __init__(self, seconds: float):
        self.end = time.monotonic() + seconds

    def left(self) -> float:
        return self.end - time.monotonic()

    def check(self, what: str) -> None:
        if self.left() <= 0:
            raise BenchTimeout(f"timed out waiting for {what}")


def ros_env() -> dict:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = os.environ["ROS_DOMAIN_ID"]
    env["PYTHONUNBUFFERED"] = "1"
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


class Proc:
    """A node process with its log in a temp dir; SIGINT (then kill) on exit."""

    def __init__(self, cmd: list[str], log_dir: str, ready: str, deadline: Deadline):
        self.cmd, self.ready, self.deadline = cmd, ready, deadline
        self.log_path = Path(log_dir) / f"{Path(cmd[0]).name}-{time.monotonic_ns()}.log"
        self.proc = None

    def __enter__(self):
        self._log = open(self.log_path, "w")
        # own process group, so that the teardown reaches anything the node started
        self.proc = subprocess.Popen(self.cmd, env=ros_env(), stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        return self

    def wait_ready(self):
        while self.ready not in self.log_path.read_text():
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.cmd} exited with {self.proc.returncode}:\n{self.log_path.read_text()}")
            self.deadline.check(f"{self.ready!r} from {self.cmd[0]}")
            time.sleep(0.05)

    def __exit__(self, *exc):
        stop(self.proc)
        self._log.close()


def stop(proc, timeout: float = 5.0):
    """SIGINT to the process group of ``proc`` (started with start_new_session), then SIGKILL."""
    if proc is None:
        return

    def signal_group(sig):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass

    if proc.poll() is None:
        signal_group(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pass
    signal_group(signal.SIGKILL)  # whatever is left of the group (the node itself if it hung)
    proc.wait()


class RosClient:
    """A private rclpy context, node and EventsExecutor in the benchmark process."""

    def __init__(self, name: str, services: tuple[str, ...], setup):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from std_srvs.srv import Trigger
        self.rclpy, self.Trigger = rclpy, Trigger
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node(name, context=self.context)
        setup(self.node)
        self.clients = {s: self.node.create_client(Trigger, s) for s in services}
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, deadline: Deadline, what: str) -> None:
        while not predicate():
            deadline.check(what)
            self.executor.spin_once(timeout_sec=0.05)

    #: a Trigger call is sent again after this long (s) without an answer: a service's answer to a
    #: client whose reply reader it has not matched yet is lost (service_is_ready sees requests only)
    RETRY_S = 2.0

    def trigger(self, service: str, deadline: Deadline):
        client = self.clients[service]
        self.spin_until(lambda: client.service_is_ready(), deadline, f"service {service}")
        while True:
            future = client.call_async(self.Trigger.Request())
            retry = Deadline(min(self.RETRY_S, max(deadline.left(), 0.0)))
            self.spin_until(lambda: future.done() or retry.left() <= 0, deadline, f"an answer from {service}")
            if future.done():
                break
            client.remove_pending_request(future)
        if not future.result().success:
            raise RuntimeError(f"{service} refused: {future.result().message}")

    def close(self):
        try:
            self.executor.shutdown()
        except Exception:  # noqa: BLE001 - best effort
            pass
        self.node.destroy_node()
        self.context.try_shutdown()


def _stamp_ns(msg_stamp) -> int:
    return msg_stamp.sec * 1_000_000_000 + msg_stamp.nanosec


def echo_rtf(cmd: list[str], reset_service: str, ready: str, repeats: int = 2,
             budget: float = ECHO_BUDGET) -> tuple[float, list[float]]:
    """Simulated s / wall s of the lockstep loop process ↔ echo controller, best of ``repeats``."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from flexarm_sim.graph import EFFORT_COMMANDS, JOINT_STATES, RELIABLE

    deadline = Deadline(budget)
    warm_ns, end_ns = int(WARMUP * 1e9), int((WARMUP + DURATION) * 1e9)
    state = dict(armed=False, expected=0, t0=None, t1=None)
    rates = []

    def setup(node):
        command = Float64MultiArray(data=[0.0, 0.0])
        pub = node.create_publisher(Float64MultiArray, EFFORT_COMMANDS.name, RELIABLE)

        def on_joints(msg):
            t_ns = _stamp_ns(msg.header.stamp)
            if not state["armed"] or t_ns != state["expected"]:
                return  # a heartbeat republish or a stale sample: never answer twice
            if t_ns == warm_ns:
                state["t0"] = time.perf_counter()
            if t_ns >= end_ns:
                state["t1"] = time.perf_counter()
                state["armed"] = False
                return
            pub.publish(command)
            state["expected"] += PERIOD_NS

        sub = node.create_subscription(JointState, JOINT_STATES.name, on_joints, RELIABLE)
        state["pub"], state["sub"] = pub, sub

    with tempfile.TemporaryDirectory(prefix="flexarm-bench-") as logs, \
            Proc(cmd, logs, ready, deadline) as proc:
        ros = RosClient("bench_echo", (reset_service,), setup)
        try:
            proc.wait_ready()
            ros.spin_until(lambda: state["pub"].get_subscription_count() > 0
                           and state["sub"].get_publisher_count() > 0, deadline, "DDS matching")
            for _ in range(repeats):
                # armed after the reset: a sample 0 sent before it (a heartbeat republish) would be
                # answered with a command that the plant, reset, passes over as sent before its reset;
                # the reset's own sample 0, if it came first, is republished within a heartbeat
                ros.trigger(reset_service, deadline)
                state.update(armed=True, expected=0, t0=None, t1=None)
                ros.spin_until(lambda: state["t1"] is not None, deadline, "the end of the echo run")
                rates.append(DURATION / (state["t1"] - state["t0"]))
                if deadline.left() < 1.5 * DURATION / rates[-1] + 2.0:
                    break
        finally:
            state["armed"] = False
            ros.close()
    return max(rates), rates


def graph_rtf(repeats: int = 2, budget: float = GRAPH_BUDGET, probe: str = "clock") -> tuple[float, list[float]]:
    """3.0 / wall s of a trial of flexarm-plant + flexarm-controller, best of ``repeats``.

    ``probe="clock"``: the end is the plant's /clock at 3.0 s. A subscriber on a plant topic
    makes every plant step dearer (a matched publish costs ~5x an unmatched one), so
    ``probe="diagnostics"`` watches the controller's /controller/diagnostics instead (published
    after its command, off the plant's critical path): the end is the answer to t = 2.999 s.
    """
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from flexarm_sim.graph import CLOCK, CONTROLLER_DIAGNOSTICS, CONTROLLER_RESET, PLANT_RESET, STREAM

    deadline = Deadline(budget)
    end_ns = int(DURATION * 1e9)
    if probe == "diagnostics":
        end_ns -= PERIOD_NS  # the last sample the controller answers
    state = dict(started=False, t1=None, seen_end=False, last_sample=time.monotonic())
    rates = []

    def setup(node):
        def on_sample(t_ns):
            state["last_sample"] = time.monotonic()
            if t_ns >= end_ns:
                state["seen_end"] = True
                if state["started"] and state["t1"] is None:
                    state["t1"] = time.perf_counter()
            elif state["t1"] is None and state["t0"] is not None:
                state["started"] = True  # a sample of this trial (not a heartbeat of the last one)

        if probe == "clock":
            state["sub"] = node.create_subscription(
                Clock, CLOCK.name, lambda msg: on_sample(_stamp_ns(msg.clock)), STREAM)
        else:
            state["sub"] = node.create_subscription(
                Float64MultiArray, CONTROLLER_DIAGNOSTICS.name,
                lambda msg: on_sample(int(round(msg.data[0] * 1e9))), STREAM)

    state["t0"] = None
    with tempfile.TemporaryDirectory(prefix="flexarm-bench-") as logs, \
            Proc([str(BIN / "flexarm-plant"), "--ros-args", "-p", "arm:=mlcc_table1"], logs,
                 "plant ready", deadline) as plant, \
            Proc([str(BIN / "flexarm-controller"), "--ros-args", "-p", f"run_duration:={DURATION}"],
                 logs, "controller ready", deadline) as controller:
        ros = RosClient("bench_graph", (CONTROLLER_RESET, PLANT_RESET), setup)
        try:
            plant.wait_ready()
            controller.wait_ready()
            # the controller answers the plant's heartbeat on its own: let that first trial
            # (the warm-up) end before resetting, so that only one command chain runs; the
            # diagnostics go quiet at the end (/clock has the plant's heartbeat)
            since = time.monotonic()
            try:
                ros.spin_until(lambda: state["seen_end"] or (
                    time.monotonic() - max(state["last_sample"], since + 2.0) > 1.0),
                    Deadline(min(30.0, deadline.left() - 10.0)), "the start-up trial")
            except BenchTimeout:
                pass
            for _ in range(repeats):
                state.update(started=False, t1=None, t0=None)
                ros.trigger(CONTROLLER_RESET, deadline)
                state["t0"] = time.perf_counter()
                ros.trigger(PLANT_RESET, deadline)
                ros.spin_until(lambda: state["t1"] is not None, deadline, "the end of the trial")
                rates.append(DURATION / (state["t1"] - state["t0"]))
                if deadline.left() < 1.5 * DURATION / rates[-1] + 2.0:
                    break
        finally:
            ros.close()
    return max(rates), rates


def bench_dds() -> list[dict]:
    from flexarm_sim.graph import PLANT_RESET, RESET, service_name

    out = []
    plant_cmd = [str(BIN / "flexarm-plant"), "--ros-args", "-p", "arm:=mlcc_table1"]
    null_cmd = [sys.executable, str(BENCH_DIR / "null_plant.py")]
    echo = null = None
    errors = []
    try:
        echo, echo_all = echo_rtf(plant_cmd, PLANT_RESET, "plant ready")
    except Exception as exc:  # noqa: BLE001
        errors.append(f"plant: {exc!r}")
    try:
        null, null_all = echo_rtf(null_cmd, service_name("null_plant", RESET), "null plant ready")
    except Exception as exc:  # noqa: BLE001
        errors.append(f"null plant: {exc!r}")
    out.append(result("plant_lockstep_rtf_dds", echo, "x realtime", null,
                      "null plant (DDS echo round trip only)",
                      repeats=echo_all if echo is not None else None,
                      baseline_repeats=null_all if null is not None else None,
                      **({"error": "; ".join(errors)} if errors else {})))
    try:
        graph, graph_all = graph_rtf()
        out.append(result("graph_lockstep_rtf_dds", graph, "x realtime", echo,
                          "plant + echo controller (plant_lockstep_rtf_dds)", repeats=graph_all))
    except Exception as exc:  # noqa: BLE001
        out.append(result("graph_lockstep_rtf_dds", None, "x realtime", echo,
                          "plant + echo controller (plant_lockstep_rtf_dds)", error=repr(exc)))
    return out


def run() -> list[dict]:
    out = []
    for part in (bench_in_process, bench_dds):
        try:
            out.extend(part())
        except Exception as exc:  # noqa: BLE001 - report and go on
            traceback.print_exc()
            out.append(result(f"{part.__name__}", None, "", error=repr(exc)))
    return out


if __name__ == "__main__":
    for r in run():
        print(r)
