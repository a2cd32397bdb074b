"""The declared-once parameter tables of the plant, controller and search nodes."""

import dataclasses
from pathlib import Path

import pytest

from flexarm_control.settings import SETTINGS as CONTROLLER_SETTINGS
from flexarm_control.settings import trajectory_spec, with_defaults
from flexarm_control.trajectories import TRAJECTORY_SCHEMA
from flexarm_payload.replay_node import REPLAY_SETTINGS
from flexarm_payload.search import SearchConfig
from flexarm_payload.search_settings import CONFIG_SETTINGS, SEARCH_SETTINGS, validate_search_settings
from flexarm_sim import ArmParams, ParameterError
from flexarm_sim.plant_settings import CONTROL_PERIOD, PLANT_SETTINGS, validate_plant_settings

TABLES = {"plant": PLANT_SETTINGS, "controller": CONTROLLER_SETTINGS, "search": SEARCH_SETTINGS,
          "replay": REPLAY_SETTINGS}


@pytest.mark.parametrize("table", TABLES.values(), ids=TABLES.keys())
def test_one_entry_per_parameter_with_a_description(table):
    names = [s.name for s in table]
    assert len(names) == len(set(names))
    assert all(s.description for s in table)
    assert all((s.lo is None) == (s.hi is None) for s in table)


def test_the_plant_table_holds_its_parameters_with_arm_dependent_defaults():
    params = ArmParams.from_yaml("mlcc_table1")
    values = validate_plant_settings({}, params)
    assert len(PLANT_SETTINGS) == len(values) == 16
    assert values["payload_mass"] == params.payload.mass
    assert values["ground_truth"] is False  # no sensors: section: joint_states and strain_gauges are the truth
    gauged = ArmParams.from_yaml(Path(__file__).parent / "arms" / "gauged_table1.yaml")
    assert validate_plant_settings({}, gauged)["ground_truth"] is True
    assert values["initial_joint_positions"] == [0.0, 0.0]


@pytest.mark.parametrize("values, reason", [
    ({"mode": "fast"}, "mode must be one of"),
    ({"payload_mass": -1.0}, r"payload_mass must be within \[0.0, 10000.0\]"),
    ({"initial_joint_positions": [0.1]}, "2 finite values"),
    ({"noise_seed": -1}, "noise_seed"),
    ({"bogus": 1}, "unknown plant settings"),
])
def test_a_bad_plant_value_is_refused_with_a_reason(values, reason):
    with pytest.raises(ParameterError, match=reason):
        validate_plant_settings(values, ArmParams.from_yaml("mlcc_table1"))


def test_a_bad_search_or_controller_value_is_refused_with_a_reason():
    with pytest.raises(ValueError, match="coarse_points must be within"):
        validate_search_settings({"coarse_points": 1})
    with pytest.raises(ValueError, match="unknown search settings"):
        validate_search_settings({"accuracy": 0.1})
    with pytest.raises(ValueError, match="control_mode must be one of"):
        with_defaults({"control_mode": "pid"})


def test_search_defaults_are_search_config_defaults():
    fields = {f.name: f.default for f in dataclasses.fields(SearchConfig)}
    values = validate_search_settings({})
    assert CONFIG_SETTINGS and all(values[name] == fields[name] for name in CONFIG_SETTINGS)
    assert set(values) - set(CONFIG_SETTINGS) == {"output_dir", "record_bags", "trial_timeout",
                                                      "plant_node", "controller_node"}


def test_control_period_is_one_definition():
    controller = next(s for s in CONTROLLER_SETTINGS if s.name == "control_period")
    assert CONTROL_PERIOD in PLANT_SETTINGS
    assert dataclasses.replace(controller, read_only=True) == CONTROL_PERIOD


def test_every_trajectory_key_is_a_controller_parameter():
    names = {s.name for s in CONTROLLER_SETTINGS}
    keys = {k for required, optional in TRAJECTORY_SCHEMA.values() for k in (*required, *optional)}
    assert {f"trajectory.{k}" for k in keys} | {"trajectory.type"} == {n for n in names
                                                                        if n.startswith("trajectory.")}
    for kind, (required, optional) in TRAJECTORY_SCHEMA.items():
        values = with_defaults({"trajectory.type": kind, "trajectory.file": "w.csv"})
        assert set(trajectory_spec(values)) == {"type", *required, *optional}


@pytest.fixture
def node():
    """A bare rclpy node in a context of its own (no spinning, no peers)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context)
    n = Node("table_probe", context=context)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=context)


@pytest.mark.parametrize("name", TABLES)
def test_every_table_entry_is_declared_with_its_range(node, name):
    from rclpy.parameter import Parameter

    from flexarm_sim.graph import declare_settings

    table = TABLES[name]
    builtin = set(node.list_parameters([], 0).names)  # use_sim_time, ...
    values = declare_settings(node, table, ArmParams.from_yaml("mlcc_table1"))
    assert set(values) == {s.name for s in table} == set(node.list_parameters([], 0).names) - builtin
    for s in table:
        desc = node.describe_parameter(s.name)
        assert desc.read_only == s.read_only
        assert bool(desc.floating_point_range or desc.integer_range) == (s.lo is not None)
    for s in table:
        if s.lo is not None or s.read_only:  # rcl refuses an out-of-range value, or any for read-only
            bad = type(values[s.name])(s.hi) * 2 + 1 if s.lo is not None else values[s.name]
            (result,) = node.set_parameters([Parameter(s.name, value=bad)])
            assert not result.successful and result.reason, s.name


def test_declared_choices_are_described_and_enforced(node):
    from rclpy.parameter import Parameter

    from flexarm_control.settings import SETTINGS
    from flexarm_sim.graph import declare_settings

    declare_settings(node, SETTINGS)
    assert node.describe_parameter("control_mode").additional_constraints == \
        "one of: smc, open_loop, computed_torque, tip_tracking, state_feedback"
    (refused,) = node.set_parameters([Parameter("control_mode", value="pid")])
    assert not refused.successful and "control_mode must be one of" in refused.reason
    (accepted,) = node.set_parameters([Parameter("control_mode", value="open_loop")])
    assert accepted.successful
