"""Parameters files: flexarm-mlcc reads what the nodes take from the same file (rclpy's parser, wildcards)."""

import pytest
import yaml
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from flexarm_payload.cli import config_from_sections, load_params_file
from flexarm_sim.graph import _matches
from rosgraph import NodeProcess, Probe

FILE = {
    "/**": {"ros__parameters": {"control_period": 0.002, "use_sim_time": False, "run_duration": 0.5}},
    "/plant": {"ros__parameters": {"substeps": 3}},
    "controller": {"ros__parameters": {"lam": 7.0, "trajectory": {"type": "quintic", "duration": 0.4}}},
    "/**/search": {"ros__parameters": {"accuracy_bound": 0.02}},
    "/other_arm/plant": {"ros__parameters": {"substeps": 9}},
}


@pytest.mark.parametrize("key, node, matches", [
    ("plant", "/plant", True), ("/plant", "/plant", True), ("/**", "/plant", True), ("/**", "/a/b/plant", True),
    ("/**/plant", "/plant", True), ("/**/plant", "/arm/plant", True), ("/*/plant", "/arm/plant", True),
    ("/*/plant", "/plant", False), ("/plant", "/arm/plant", False), ("/other/plant", "/plant", False),
    ("/plan", "/plant", False), ("/pl.nt", "/plant", False),
])
def test_section_keys_match_nodes_as_rcl_does(key, node, matches):
    assert _matches(key, node) is matches


def test_wildcard_sections_give_declared_parameters_and_own_sections_override(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(FILE))
    sections = load_params_file(path)
    assert sections["plant"] == {"control_period": 0.002, "substeps": 3}
    assert sections["controller"] == {"control_period": 0.002, "run_duration": 0.5, "lam": 7.0,
                                      "trajectory.type": "quintic", "trajectory.duration": 0.4}
    assert sections["search"] == {"accuracy_bound": 0.02}
    config = config_from_sections(sections)
    assert config.control_period == 0.002 and config.substeps == 3 and config.accuracy_bound == 0.02


def test_a_file_that_is_not_a_parameters_file_is_refused(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({"plant": {"substeps": 3}}))
    with pytest.raises(ValueError, match="not a valid ROS parameter file"):
        load_params_file(path)


@pytest.mark.ros
def test_the_nodes_take_what_flexarm_mlcc_reads(tmp_path, ros_env):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(FILE))
    sections = load_params_file(path)
    probe = Probe("params_probe")
    try:
        with NodeProcess("flexarm-plant", "--ros-args", "--params-file", str(path), env=ros_env, log_dir=tmp_path), \
                NodeProcess("flexarm-controller", "--ros-args", "--params-file", str(path), env=ros_env,
                            log_dir=tmp_path):
            for node in ("plant", "controller"):
                client = AsyncParameterClient(probe.node, node)
                assert client.wait_for_services(timeout_sec=10.0)
                future = client.get_parameters(list(sections[node]))
                probe.wait_until(future.done, what=f"{node}'s parameters")
                got = [parameter_value_to_python(v) for v in future.result().values]
                assert dict(zip(sections[node], got)) == sections[node]
    finally:
        probe.close()
