"""The MLCC search: in-process and through the ROS graph, bags, resume, bad settings."""

import json
import subprocess
import time

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from flexarm_payload.bag import check_message_order, is_finished, read_bag
from flexarm_payload.cli import config_from_sections, load_params_file, mlcc_main
from flexarm_payload.search import SearchConfig, run_search
from flexarm_payload.search_node import TrialRecorder
from flexarm_sim.graph import JOINT_STATES, STREAM, stamp
from rosgraph import BIN, NodeProcess, Probe, run_to_exit, search_in_process_and_through_the_graph

#: a short search: 1 s trials (0.8 s quintic), coarse sweep of 4 over [0, 6] kg, 0.25 kg tolerance;
#: a 20 ms heartbeat makes the plant republish samples mid-trial, which a bag must hold once
SHORT = {
    "plant": {"arm": "mlcc_table1", "mode": "lockstep", "control_period": 0.001, "substeps": 4,
              "heartbeat_period": 0.02},
    "controller": {"run_duration": 1.0, "trajectory": {"type": "quintic", "q0": [0.0, 0.0],
                                                        "qf": [0.3, 0.2], "duration": 0.8}},
    "search": {"accuracy_bound": 0.01, "payload_min": 0.0, "payload_max": 6.0, "coarse_points": 4,
               "tolerance": 0.25, "open_loop": False},
}


@pytest.fixture(scope="module")
def params_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("params") / "short.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": p} for node, p in SHORT.items()}))
    return path


@pytest.fixture(scope="module")
def short_config(params_file):
    return config_from_sections(load_params_file(params_file))


@pytest.fixture(scope="module")
def in_process(short_config, tmp_path_factory):
    out = tmp_path_factory.mktemp("inproc")
    return run_search(short_config, out, log=lambda _: None), out


def test_search_settings_are_validated():
    for bad, reason in (({"payload_min": -1.0}, "payload_min"), ({"payload_max": 0.0}, "empty payload range"),
                        ({"accuracy_bound": 0.0}, "accuracy_bound"), ({"tolerance": -0.1}, "tolerance"),
                        ({"arm": "no_such_arm"}, "no built-in arm"), ({"bogus": 1}, "unknown search settings")):
        with pytest.raises(ValueError, match=reason):
            SearchConfig.from_dict(bad)
    with pytest.raises(ValueError, match="unknown controller settings"):
        SearchConfig(controller={"gain": 3.0})


def test_cli_refuses_bad_settings_with_status_2(params_file, tmp_path, capsys):
    assert mlcc_main(["--params-file", str(params_file), "--output", str(tmp_path),
                      "--set", "search.accuracy_bound=-0.01"]) == 2
    assert "accuracy_bound" in capsys.readouterr().err


@pytest.mark.ros
def test_recorder_keeps_each_sample_once_from_t0(tmp_path):
    """A previous trial's sample and heartbeat republishes (same stamp again) stay out of the bag."""
    probe = Probe("recorder_probe")
    recorder = TrialRecorder(probe.node)
    try:
        publisher = probe.node.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, STREAM)
        probe.wait_for_subscribers(publisher)
        recorder.start(tmp_path / "bag", {}, 1_000_000)
        sent_ms = (900, 0, 0, 1, 1, 1, 2, 3)
        for t_ms in sent_ms:
            publisher.publish(JointState(header=Header(stamp=stamp(t_ms * 1_000_000)), position=[float(t_ms)]))
        probe.wait_until(lambda: recorder.counts()[JOINT_STATES.name] == 4, what="four distinct samples")
        messages = recorder.stop()
    finally:
        recorder.close()
        probe.close()
    expected = [t * 1_000_000 for t in (0, 1, 2, 3)]
    assert [t for t, _ in messages[JOINT_STATES.name]] == expected
    assert [m.t_ns for m in read_bag(tmp_path / "bag") if m.topic == "/joint_states"] == expected


def test_in_process_search_finds_a_bracketed_mlcc(in_process, short_config):
    summary, out = in_process
    doc = json.loads((out / "results.json").read_text())
    assert doc["status"] == "complete" and doc["config_digest"] == short_config.digest()
    mlcc = doc["mlcc_closed_loop_kg"]
    trials = {t["payload_kg"]: t for t in doc["trials"]}
    passed = [m for m, t in trials.items() if t["passed"]]
    failed = [m for m, t in trials.items() if not t["passed"]]
    assert mlcc == max(passed) and min(failed) - mlcc <= short_config.tolerance
    assert all(trials[m]["max_deviation_m"] <= 0.01 for m in passed)
    assert all(trials[m]["max_deviation_m"] > 0.01 for m in failed)
    assert doc["closed_loop"]["monotonic"]
    lines = (out / "trials.csv").read_text().splitlines()
    assert lines[0].startswith("index,payload_kg,passed") and len(lines) == len(trials) + 1


def test_interrupted_search_resumes_without_repeating_trials(short_config, in_process, tmp_path):
    calls = []

    def flaky(m, index):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(m)
        from flexarm_payload.search import in_process_trial
        return in_process_trial(short_config, m)[0], None

    with pytest.raises(KeyboardInterrupt):
        run_search(short_config, tmp_path, closed_loop_trial=flaky, log=lambda _: None)
    partial = json.loads((tmp_path / "results.json").read_text())
    assert partial["status"] == "running" and len(partial["trials"]) == 2
    summary = run_search(short_config, tmp_path, log=lambda _: None)
    doc = json.loads((tmp_path / "results.json").read_text())
    full = json.loads((in_process[1] / "results.json").read_text())
    assert summary["mlcc_closed_loop_kg"] == full["mlcc_closed_loop_kg"]
    assert len(doc["trials"]) == len(full["trials"])  # the two finished trials were not rerun
    with pytest.raises(ValueError, match="another configuration"):
        run_search(SearchConfig.from_dict(dict(short_config.to_dict(), accuracy_bound=0.02)), tmp_path)


@pytest.mark.ros
def test_graph_search_equals_in_process_and_writes_valid_bags(params_file, in_process, ros_env, tmp_path):
    """Controller and search on simulated time (use_sim_time: the plant's /clock)."""
    out = tmp_path / "graph"
    args = ["--ros-args", "--params-file", str(params_file)]
    sim_time = ["-p", "use_sim_time:=true"]
    with NodeProcess("flexarm-plant", *args, env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", *args, *sim_time, env=ros_env, log_dir=tmp_path):
        result = run_to_exit("flexarm-search", *args, *sim_time, "-p", f"output_dir:={out}", env=ros_env,
                             timeout=600)
    assert result.returncode == 0, result.stderr
    graph = json.loads((out / "results.json").read_text())
    local = json.loads((in_process[1] / "results.json").read_text())
    assert graph["mlcc_closed_loop_kg"] == local["mlcc_closed_loop_kg"], (graph["trials"], result.stderr[-4000:])
    for g, p in zip(graph["trials"], local["trials"]):  # the same trials, the same figures
        assert g["payload_kg"] == p["payload_kg"] and g["passed"] == p["passed"]
        assert g["max_deviation_m"] == pytest.approx(p["max_deviation_m"], rel=1e-9)
    # every trial's bag (its path relative to the output folder): finished, readable by an
    # independent reader with the right types and counts; log time = the simulated time of the
    # sample a message belongs to (commands: the sample they answer, k periods for the k-th)
    store = get_typestore(Stores.ROS2_JAZZY)
    n = 1000
    samples = [k * 1_000_000 for k in range(n + 1)]
    for trial in graph["trials"]:
        bag = out / trial["bag"]
        assert is_finished(bag)
        assert check_message_order(bag) == [], trial["index"]  # as `mcap doctor --strict-message-order`
        with Reader(bag) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            counts = {c.topic: c.msgcount for c in reader.connections}
            assert types["/joint_states"] == "sensor_msgs/msg/JointState"
            assert "/clock" not in types  # the log times are the clock (ros2 bag play --clock)
            assert types["/effort_controller/commands"] == "std_msgs/msg/Float64MultiArray"
            assert counts["/joint_states"] == n + 1 and counts["/effort_controller/commands"] == n, (
                trial["index"], counts)
            log_times = {}
            for conn, t_ns, raw in reader.messages():
                msg = store.deserialize_cdr(raw, conn.msgtype)
                if conn.topic == "/controller/diagnostics":
                    assert round(msg.data[0] * 1e9) == t_ns  # data[0]: the sample time
                elif conn.topic != "/effort_controller/commands":
                    stamp_ = msg.header.stamp
                    assert stamp_.sec * 10**9 + stamp_.nanosec == t_ns, conn.topic
                log_times.setdefault(conn.topic, []).append(t_ns)
        for topic, times in log_times.items():
            expected = samples if topic in ("/joint_states", "/strain_gauges", "/tip_position") \
                else samples[:n]
            assert sorted(times) == expected, (trial["index"], topic, sorted(times)[:3])
    doctor = BIN / "pymcap-cli"
    if doctor.exists():
        mcap = next((out / "trials").glob("*/*.mcap"))
        check = subprocess.run([str(doctor), "doctor", str(mcap)], capture_output=True, text=True)
        assert check.returncode == 0, check.stdout + check.stderr


@pytest.mark.ros
def test_graph_search_starts_when_the_start_up_trial_stalled_at_t0(params_file, ros_env, tmp_path):
    """A controller that answered a sample at t = 0 whose command the plant never got (at
    start-up: its command publisher had not matched the plant's subscription yet) leaves the
    plant at t = 0 for good: the heartbeat's republish of the sample is answered already. Here
    the controller answers a probe's sample at t = 0 before the plant runs. The search resets
    the two and runs its trials."""
    from flexarm_sim import FlexibleArm
    from flexarm_sim.cdr import JointStateCodec
    from flexarm_sim.graph import EFFORT_COMMANDS, STRAIN_GAUGES, publisher
    from flexarm_sim.params import ArmParams

    arm = FlexibleArm(ArmParams.from_yaml(SHORT["plant"]["arm"]))
    n = arm.n_joints
    args = ["--ros-args", "--params-file", str(params_file)]
    probe = Probe("stall_probe")
    try:
        probe.subscribe(EFFORT_COMMANDS)
        probe.subscribe(JOINT_STATES)
        joints, strain = publisher(probe.node, JOINT_STATES), publisher(probe.node, STRAIN_GAUGES)
        with NodeProcess("flexarm-controller", *args, env=ros_env, log_dir=tmp_path):
            probe.wait_for_subscribers(joints)
            probe.wait_for_subscribers(strain)
            probe.wait_until(lambda: probe.node.count_publishers(EFFORT_COMMANDS.name) > 0, what="the controller")
            time.sleep(0.5)  # let the controller's readers match the probe's publishers too
            strain.publish(JointStateCodec(arm.mode_names(), arm.n_modes).encode(0, np.zeros(arm.n_modes)))
            joints.publish(JointStateCodec(arm.joint_names(), n, n, n).encode(0, *np.zeros((3, n))))
            probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) == 1, what="the answer to sample 0")
            probe.node.destroy_publisher(joints)
            probe.node.destroy_publisher(strain)
            with NodeProcess("flexarm-plant", *args, env=ros_env, log_dir=tmp_path):
                probe.wait_until(lambda: len(probe.messages[JOINT_STATES.name]) >= 3, timeout=20, what="heartbeats")
                assert probe.count(EFFORT_COMMANDS.name) == 1  # stalled: sample 0 is answered already
                out = tmp_path / "out"
                result = run_to_exit("flexarm-search", *args, "-p", f"output_dir:={out}", "-p", "record_bags:=false",
                                     env=ros_env, timeout=600)
        assert result.returncode == 0, result.stderr[-3000:]
        assert "still at t = 0" in result.stderr
        assert json.loads((out / "results.json").read_text())["mlcc_closed_loop_kg"] is not None
    finally:
        probe.close()


@pytest.mark.ros
def test_graph_search_of_tip_tracking_equals_in_process_bit_for_bit(ros_env, tmp_path):
    """control_mode tip_tracking with payload identification (prior = 0.5 × the trial payload):
    the same MLCC and trials through the graph; one trial's commands, joint states and payload
    estimates (controller/payload_estimate, in the bag) equal the in-process trial's records bit
    for bit."""
    from flexarm_payload.search import in_process_trial
    sections = {node: dict(p) for node, p in SHORT.items()}
    sections["controller"] = dict(SHORT["controller"], control_mode="tip_tracking",
                                  identification={"enabled": True})
    sections["search"] = dict(SHORT["search"], controller_follows_payload=True, payload_estimate_scale=0.5)
    config, local, graph = search_in_process_and_through_the_graph(sections, tmp_path, ros_env, "tip_tracking")
    out = tmp_path / "graph"
    for g, p in zip(graph["trials"], local["trials"]):
        assert g["max_deviation_m"] == pytest.approx(p["max_deviation_m"], rel=1e-12)
    trial = max(graph["trials"], key=lambda t: t["max_torque_ratio"])  # the envelope's clamp at work
    _, rec = in_process_trial(config, trial["payload_kg"])
    n = 1000
    commands, positions, estimates = [], [], []
    assert check_message_order(out / trial["bag"]) == []
    with Reader(out / trial["bag"]) as reader:
        store = get_typestore(Stores.ROS2_JAZZY)
        for conn, t_ns, raw in reader.messages():
            if conn.topic == "/effort_controller/commands":
                commands.append(store.deserialize_cdr(raw, conn.msgtype).data)
            elif conn.topic == "/joint_states":
                positions.append(store.deserialize_cdr(raw, conn.msgtype).position)
            elif conn.topic == "/controller/payload_estimate":
                data = store.deserialize_cdr(raw, conn.msgtype).data
                assert round(data[0] * 1e9) == t_ns == len(estimates) * 1_000_000  # data[0]: the sample time
                estimates.append(data[1:4])
    assert np.array_equal(np.array(commands), rec["tau"][:n])
    assert np.array_equal(np.array(positions), rec["q"][:n + 1, :2])
    assert len(estimates) == n and np.array_equal(np.array(estimates), rec["payload_estimate"][:n], equal_nan=True)
    assert abs(rec["payload_estimate"][n - 1, 0] - trial["payload_kg"]) < 0.05 * trial["payload_kg"] + 0.05


@pytest.mark.ros
def test_search_node_refuses_invalid_parameters(ros_env):
    result = run_to_exit("flexarm-search", "--ros-args", "-p", "accuracy_bound:=-1.0", env=ros_env)
    assert result.returncode == 2 and "accuracy_bound" in result.stderr


def test_a_diverging_trial_counts_as_failed(short_config, tmp_path, monkeypatch):
    from flexarm_control import closed_loop
    from flexarm_payload import search
    from flexarm_sim.simulator import SimulationError
    real = closed_loop.run_closed_loop

    def blow_up_above_3kg(plant, *args, **kwargs):
        if plant.payload_mass > 3.0:
            raise SimulationError("non-finite state after step 17")
        return real(plant, *args, **kwargs)

    monkeypatch.setattr(closed_loop, "run_closed_loop", blow_up_above_3kg)
    verdict, rec = search.in_process_trial(short_config, 4.0)
    assert not verdict.passed and rec is None and "non-finite" in verdict.extra["diverged"]
    doc = run_search(short_config, tmp_path, log=lambda _: None)
    assert doc["status"] == "complete" and doc["mlcc_closed_loop_kg"] <= 3.0
    assert any(t["diverged"] for t in doc["trials"])
    json.loads((tmp_path / "results.json").read_text())  # strict JSON: no NaN/Infinity
    assert "Infinity" not in (tmp_path / "results.json").read_text()
