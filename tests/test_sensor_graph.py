"""The controller drives a gauged arm from its sensor topics through the ROS graph (issue 11 item 3):
plant publishes encoder and strain-gauge readings, the controller converts them to its model's
coordinates, the search records the ground truth; the same trials as in process, bit for bit."""

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from flexarm_payload.bag import check_message_order
from flexarm_payload.replay_node import lockstep_samples
from flexarm_payload.search import in_process_trial
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.graph import PLANT_TOPIC_ORDER
from flexarm_sim.motor import clamp_torque
from flexarm_sim.sensors import SensorMap
from rosgraph import search_in_process_and_through_the_graph

GAUGED = str(Path(__file__).parent / "arms" / "gauged_table1_pinned.yaml")
#: 2 pinned-pinned modes per link in plant and controller (2 gauges per link recover them; the encoders
#: read the hub angle, which the controller converts to the chord angle)
SECTIONS = {
    "plant": {"arm": GAUGED, "mode": "lockstep", "control_period": 0.001, "substeps": 4, "heartbeat_period": 0.02},
    "controller": {"arm": GAUGED, "modes_per_link": 2, "run_duration": 1.0,
                   "trajectory": {"type": "quintic", "q0": [0.0, 0.0], "qf": [0.3, 0.2], "duration": 0.8}},
    "search": {"accuracy_bound": 0.01, "payload_min": 0.0, "payload_max": 1.0, "coarse_points": 3,
               "tolerance": 0.3, "open_loop": False, "controller_follows_payload": True},
}


@pytest.mark.ros
def test_graph_search_on_sensor_readings_equals_in_process_bit_for_bit(ros_env, tmp_path):
    config, local, graph = search_in_process_and_through_the_graph(SECTIONS, tmp_path, ros_env, "gauged")
    out = tmp_path / "graph"
    for g, p in zip(graph["trials"], local["trials"]):
        assert g["max_deviation_m"] == p["max_deviation_m"] and g["max_torque_ratio"] == p["max_torque_ratio"]
    trial = max(graph["trials"], key=lambda t: t["max_torque_ratio"])
    _, rec = in_process_trial(config, trial["payload_kg"])
    n = 1000
    got = {"/effort_controller/commands": [], "/joint_states": [], "/strain_gauges": [], "/plant/ground_truth": []}
    names = {}
    assert check_message_order(out / trial["bag"]) == []
    with Reader(out / trial["bag"]) as reader:
        store = get_typestore(Stores.ROS2_JAZZY)
        for conn, _t_ns, raw in reader.messages():
            if conn.topic in got:
                msg = store.deserialize_cdr(raw, conn.msgtype)
                got[conn.topic].append(msg.data if conn.topic.endswith("commands") else (msg.position, msg.velocity))
                names.setdefault(conn.topic, list(getattr(msg, "name", [])))
    assert names["/strain_gauges"] == ["link1_gauge1", "link1_gauge2", "link2_gauge1", "link2_gauge2"]
    assert names["/plant/ground_truth"] == ["joint1", "joint2"] + [f"link{i}_mode{j}" for i in (1, 2) for j in (1, 2)]
    # the plant applied exactly the in-process torques; the commands are the controller's, clamped at
    # its converted joint rates (hub rate less the modal-difference term), which the plant clamps
    # again at the true rates
    efforts = _efforts(out / trial["bag"])
    assert np.array_equal(efforts[1:], rec["tau"][:n])
    commands = np.array(got["/effort_controller/commands"])
    reclamped = np.array([clamp_torque(u, qd[:2], ArmParams.from_yaml(GAUGED).motor_limits())
                          for u, qd in zip(commands, rec["qd"][:n])])
    assert np.array_equal(reclamped, rec["tau"][:n])
    truth = np.array([p for p, _ in got["/plant/ground_truth"]])
    assert np.array_equal(truth, rec["q"][:n + 1])  # the ground truth is the plant's state
    # the sensor topics carry the readings of that state (quantised encoders, gauges), not the state
    smap = SensorMap(FlexibleArm(ArmParams.from_yaml(GAUGED)))
    readings = [smap.read(q, qd) for q, qd in zip(rec["q"][:n + 1], rec["qd"][:n + 1])]
    assert np.array_equal(np.array([p for p, _ in got["/joint_states"]]), np.array([r[0] for r in readings]))
    assert np.array_equal(np.array([p for p, _ in got["/strain_gauges"]]), np.array([r[2] for r in readings]))
    assert not np.array_equal(np.array([r[0] for r in readings]), rec["q"][:n + 1, :2])  # quantised
    # a lockstep replay takes the recorded ground truth with each sample (graph.PLANT_TOPIC_ORDER)
    samples = lockstep_samples(out / trial["bag"], [t.in_namespace() for t in PLANT_TOPIC_ORDER])
    assert len(samples) == n + 1 and all("/plant/ground_truth" in sample for _, sample in samples)


def _efforts(bag) -> np.ndarray:
    """joint_states effort (the torque applied over the last period) of every sample in ``bag``."""
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        return np.array([store.deserialize_cdr(raw, conn.msgtype).effort for conn, _, raw in reader.messages()
                         if conn.topic == "/joint_states"])
