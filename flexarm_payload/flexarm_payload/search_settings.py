"""Search settings: every parameter of the search node in one table, validated with or without ROS.

The defaults of the search itself are :class:`~flexarm_payload.search.SearchConfig`'s
fields (one source); the node adds where it writes (read once: a running search cannot move
its output), whether it keeps bags, its per-trial time limit and the names of the plant and
controller nodes it drives (relative to its own namespace, e.g. ``other_ns/controller``).
"""

from __future__ import annotations

import dataclasses

from flexarm_sim.parameter_table import Setting, validate

from .search import SearchConfig

_CONFIG_DEFAULTS = {f.name: f.default for f in dataclasses.fields(SearchConfig)}

SEARCH_SETTINGS = (
    Setting("output_dir", "out/search", "Folder for results.json, trials.csv and bags (read-only: a running "
            "search cannot move its output).", read_only=True),
    Setting("accuracy_bound", _CONFIG_DEFAULTS["accuracy_bound"], "End-effector accuracy bound R_p (m).",
            1e-9, 10.0),
    Setting("payload_min", _CONFIG_DEFAULTS["payload_min"], "Smallest payload tried (kg).", 0.0, 1e4),
    Setting("payload_max", _CONFIG_DEFAULTS["payload_max"], "Largest payload of the coarse sweep (kg).", 0.0, 1e4),
    Setting("coarse_points", _CONFIG_DEFAULTS["coarse_points"], "Payloads of the coarse sweep.", 2, 1000),
    Setting("tolerance", _CONFIG_DEFAULTS["tolerance"], "Bisection tolerance (kg).", 1e-9, 1e3),
    Setting("controller_follows_payload", _CONFIG_DEFAULTS["controller_follows_payload"],
            "Set the controller's payload_estimate to each trial payload (times payload_estimate_scale)."),
    Setting("payload_estimate_scale", _CONFIG_DEFAULTS["payload_estimate_scale"],
            "With controller_follows_payload: payload_estimate = this × the trial payload (1: the true "
            "payload; e.g. 0.5 / 1.5 for a wrong estimate).", 1e-6, 1e3),
    Setting("open_loop", _CONFIG_DEFAULTS["open_loop"], "Also compute the open-loop MLCC (prescribed motion)."),
    Setting("open_loop_initial_payload", _CONFIG_DEFAULTS["open_loop_initial_payload"],
            "Initial load m_e of the open-loop iteration (kg).", 1e-9, 1e4),
    Setting("record_bags", True, "Record every trial to a bag."),
    Setting("trial_timeout", 120.0, "Wall-clock limit of one trial (s).", 1.0, 1e5),
    # the defaults are flexarm_sim.graph's PLANT_NODE and CONTROLLER_NODE (this table imports no rclpy;
    # tests/test_namespaces.py checks that they agree)
    Setting("plant_node", "plant", "The plant node to drive, relative to the search's namespace.",
            read_only=True),
    Setting("controller_node", "controller", "The controller node to drive, relative to the search's "
            "namespace.", read_only=True),
)
#: the search settings that are SearchConfig fields (the others only concern the node)
CONFIG_SETTINGS = tuple(s.name for s in SEARCH_SETTINGS if s.name in _CONFIG_DEFAULTS)
#: the search settings that only concern the node (not part of a search's configuration)
NODE_SETTINGS = tuple(s.name for s in SEARCH_SETTINGS if s.name not in _CONFIG_DEFAULTS)
#: the plant settings a search takes (flexarm_sim.plant_settings; the others concern only the plant)
PLANT_CONFIG_SETTINGS = ("arm", "control_period", "substeps")


def validate_search_settings(values: dict) -> dict:
    """The search's full settings (defaults completed); ValueError with the reason when a
    value is refused."""
    return validate(SEARCH_SETTINGS, values, "search")
