"""Two arms side by side, each in its own namespace with its own search (ROS conventions)."""

import json

import pytest
import yaml
from rosbags.rosbag2 import Reader

from flexarm_payload.cli import config_from_sections, load_params_file
from flexarm_payload.search import run_search
from flexarm_payload.search_settings import SEARCH_SETTINGS
from flexarm_sim.graph import CONTROLLER_NODE, PLANT_NODE, PLANT_OPTIONAL_TOPICS, TRIAL_TOPICS
from rosgraph import NodeProcess
from test_search import SHORT

#: arm B: another accuracy bound and payload range (a mix-up with arm A would show), and its
#: plant under another node name (the search's plant_node parameter)
ARMS = {
    "arm_a": {"plant_name": PLANT_NODE, "search": {}},
    "arm_b": {"plant_name": "sim_b", "search": {"accuracy_bound": 0.02, "payload_max": 8.0, "coarse_points": 3,
                                                 "tolerance": 0.5, "plant_node": "sim_b"}},
}


def test_the_default_node_names_are_the_graph_names():
    defaults = {s.name: s.default for s in SEARCH_SETTINGS}
    assert (defaults["plant_node"], defaults["controller_node"]) == (PLANT_NODE, CONTROLLER_NODE)


def _sections(arm: str) -> dict:
    return {"plant": SHORT["plant"], "controller": SHORT["controller"],
            "search": dict(SHORT["search"], **ARMS[arm]["search"])}


@pytest.mark.ros
def test_two_namespaced_arms_run_side_by_side_with_one_search_each(ros_env, tmp_path):
    files, expected = {}, {}
    for arm, spec in ARMS.items():
        sections = _sections(arm)
        names = {"plant": spec["plant_name"], "controller": CONTROLLER_NODE, "search": "search"}
        files[arm] = tmp_path / f"{arm}.yaml"
        files[arm].write_text(yaml.safe_dump({f"/{arm}/{names[s]}": {"ros__parameters": p}
                                              for s, p in sections.items()}))
        plain = tmp_path / f"{arm}_plain.yaml"  # the same settings for the in-process search
        plain.write_text(yaml.safe_dump({s: {"ros__parameters": p} for s, p in sections.items()}))
        expected[arm] = run_search(config_from_sections(load_params_file(plain)), tmp_path / f"{arm}_local",
                                   log=lambda _: None)
    assert expected["arm_a"]["mlcc_closed_loop_kg"] != expected["arm_b"]["mlcc_closed_loop_kg"]

    def args(arm, *extra):
        return ["--ros-args", "-r", f"__ns:=/{arm}", *extra, "--params-file", str(files[arm])]

    with NodeProcess("flexarm-plant", *args("arm_a"), env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", *args("arm_a"), env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-plant", *args("arm_b", "-r", "__node:=sim_b"), env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", *args("arm_b"), env=ros_env, log_dir=tmp_path):
        searches = {arm: NodeProcess("flexarm-search", *args(arm, "-p", f"output_dir:={tmp_path / arm}"),
                                     env=ros_env, log_dir=tmp_path, ready=None) for arm in ARMS}
        for search in searches.values():
            search.__enter__()  # both at the same time
        try:
            for arm, search in searches.items():
                assert search.proc.wait(timeout=600) == 0, search.log()[-4000:]
        finally:
            for search in searches.values():
                search.__exit__(None, None, None)
    n = 1000
    for arm in ARMS:
        graph = json.loads((tmp_path / arm / "results.json").read_text())
        local = expected[arm]
        assert graph["mlcc_closed_loop_kg"] == local["mlcc_closed_loop_kg"], arm
        assert [t["payload_kg"] for t in graph["trials"]] == [t["payload_kg"] for t in local["trials"]], arm
        for trial in graph["trials"]:
            with Reader(tmp_path / arm / trial["bag"]) as reader:
                counts = {c.topic: c.msgcount for c in reader.connections}
            # every trial topic but the plant's optional ones it does not publish (ground truth: off here)
            assert set(counts) == {topic.in_namespace(f"/{arm}") for topic in TRIAL_TOPICS
                                   if topic not in PLANT_OPTIONAL_TOPICS}, (arm, counts)
            assert counts[f"/{arm}/joint_states"] == n + 1 and counts[f"/{arm}/effort_controller/commands"] == n
