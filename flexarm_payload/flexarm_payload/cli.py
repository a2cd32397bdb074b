"""``flexarm-mlcc``: the MLCC search in-process (no ROS graph), same settings and outputs.

Settings come from a ROS 2 parameters file with sections ``plant`` (arm,
control_period, substeps), ``controller`` (flexarm_control.settings) and
``search`` (SearchConfig fields) — the same file the nodes take with
``--params-file`` — and ``--set section.name=value`` overrides.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from flexarm_sim import ArmParams
from flexarm_control.settings import SETTINGS as CONTROLLER_SETTINGS
from flexarm_sim.graph import CONTROLLER_NODE, NODE_BUILTIN_PARAMETERS, PLANT_NODE, SEARCH_NODE, read_params_file
from flexarm_sim.plant_settings import DEFAULT_ARM, PLANT_SETTINGS, validate_plant_settings

from .search import SearchConfig, run_search
from .search_settings import CONFIG_SETTINGS, PLANT_CONFIG_SETTINGS, SEARCH_SETTINGS, validate_search_settings


def load_params_file(path) -> dict:
    """{section: parameters} of a ROS 2 parameters file for the plant, controller and search
    nodes: what each node started with ``--params-file`` takes (wildcard sections included)."""
    declared = {PLANT_NODE: {s.name for s in PLANT_SETTINGS}, CONTROLLER_NODE: {s.name for s in CONTROLLER_SETTINGS},
                SEARCH_NODE: {s.name for s in SEARCH_SETTINGS}}
    sections = read_params_file(path, declared)
    for values in sections.values():
        for name in NODE_BUILTIN_PARAMETERS:
            values.pop(name, None)  # simulated time: the in-process search has no clock of its own
    return sections


def config_from_sections(sections: dict) -> SearchConfig:
    """SearchConfig from the plant/controller/search parameter sections, each validated by
    its node's parameter table (flexarm_sim.plant_settings, flexarm_control.settings,
    flexarm_payload.search_settings)."""
    plant = dict(sections.get("plant", {}))
    arm = plant.get("arm", DEFAULT_ARM)
    plant = validate_plant_settings(plant, ArmParams.from_yaml(arm))
    search = validate_search_settings(sections.get("search", {}))
    values = {name: plant[name] for name in PLANT_CONFIG_SETTINGS}
    values.update({name: search[name] for name in CONFIG_SETTINGS})
    values["controller"] = {k: v for k, v in sections.get("controller", {}).items() if k != "control_period"}
    return SearchConfig.from_dict(values)


def _apply_overrides(sections: dict, overrides) -> None:
    for item in overrides or []:
        key, sep, raw = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot:
            raise ValueError(f"--set needs section.name=value, got {item!r}")
        sections.setdefault(section, {})[name] = yaml.safe_load(raw)


def mlcc_main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="flexarm-mlcc", description=__doc__.splitlines()[0])
    parser.add_argument("--params-file", help="ROS 2 parameters file (plant/controller/search)")
    parser.add_argument("--output", default="out/mlcc", help="output folder (default: out/mlcc)")
    parser.add_argument("--set", action="append", metavar="SECTION.NAME=VALUE",
                        help="override one setting, e.g. search.accuracy_bound=0.005")
    args = parser.parse_args(argv)
    try:
        sections = load_params_file(args.params_file) if args.params_file else {}
        _apply_overrides(sections, args.set)
        config = config_from_sections(sections)
        summary = run_search(config, args.output)
    except ValueError as exc:
        print(f"flexarm-mlcc: {exc}", file=sys.stderr)
        return 2
    print(f"open-loop MLCC:   {summary.get('mlcc_open_loop_kg')} kg "
          f"(binding: {summary.get('binding_constraint_open_loop')})")
    print(f"closed-loop MLCC: {summary.get('mlcc_closed_loop_kg')} kg "
          f"(binding: {summary.get('binding_constraint_closed_loop')})")
    print(f"results: {Path(args.output) / 'results.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(mlcc_main())
