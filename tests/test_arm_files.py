"""Arm files: a bad file or field is refused with one line naming the file and the field (issue 10, defect 6)."""

import pytest
import yaml

from flexarm_payload.cli import mlcc_main
from flexarm_sim import ArmParams, ParameterError
from flexarm_sim.params import MAX_MODES_PER_LINK, config_dir
from rosgraph import run_to_exit

BASE = yaml.safe_load((config_dir() / "mlcc_table1.yaml").read_text())


def edited(change):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    change(data)
    return data


def set_link(key, value):
    def change(data):
        data["links"][0][key] = value
    return change


CASES = {
    "links_null": (lambda d: d.update(links=None), r"links must be a list of mappings, got None"),
    "links_int": (lambda d: d.update(links=5), r"links must be a list of mappings, got 5"),
    "links_missing": (lambda d: d.pop("links"), r"lacks 'links'"),
    "link_not_mapping": (lambda d: d.update(links=[1.0, 2.0]), r"links\[0\] must be a mapping"),
    "length_string": (set_link("length", "1.0"), r"links\[0\]: length must be a number, got '1.0'"),
    "length_bool": (set_link("length", True), r"links\[0\]: length must be a number, got True"),
    "length_missing": (lambda d: d["links"][0].pop("length"), r"links\[0\] lacks \['length'\]"),
    "n_modes_huge": (set_link("n_modes", 100000), rf"links\[0\]: n_modes must be an integer in \[0, {MAX_MODES_PER_LINK}\]"),
    "n_modes_float": (set_link("n_modes", 1.5), r"n_modes must be an integer"),
    "name_list": (lambda d: d.update(name=[1, 2]), r"name must be a string, got \[1, 2\]"),
    "one_joint_missing": (lambda d: d["joints"].pop(), r"joints: one joint per link, got 2 links and 1 joints"),
    "gravity_string": (lambda d: d.update(gravity="down"), r"gravity must be two finite numbers"),
    "joint_torque_string": (lambda d: d["joints"][0].update(stall_torque="66"),
                            r"joints\[0\]: stall_torque must be a number"),
}


@pytest.mark.parametrize("name", CASES)
def test_a_bad_arm_file_is_refused_naming_file_and_field(name, tmp_path):
    change, reason = CASES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(edited(change)))
    with pytest.raises(ParameterError, match=reason) as info:
        ArmParams.from_yaml(path)
    assert str(path) in str(info.value)


def test_values_are_stored_with_their_checked_types():
    arm = ArmParams.from_dict(edited(set_link("length", 1)))
    assert type(arm.links[0].length) is float and type(arm.links[0].n_modes) is int
    assert all(type(g) is float for g in arm.gravity)


def test_flexarm_mlcc_exits_2_with_the_reason(tmp_path, capsys):
    arm = tmp_path / "bad.yaml"
    arm.write_text(yaml.safe_dump(edited(set_link("length", "1.0"))))
    assert mlcc_main(["--set", f"plant.arm={arm}", "--output", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "length must be a number" in err and str(arm) in err


@pytest.mark.ros
def test_the_plant_node_refuses_a_bad_arm_file_with_status_2(tmp_path, ros_env):
    arm = tmp_path / "bad.yaml"
    arm.write_text(yaml.safe_dump(edited(lambda d: d.update(links=None))))
    proc = run_to_exit("flexarm-plant", "--ros-args", "-p", f"arm:={arm}", env=ros_env)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "links must be a list of mappings" in proc.stderr and "Traceback" not in proc.stderr
