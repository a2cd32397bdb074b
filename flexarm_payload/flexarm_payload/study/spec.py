"""Study description files: a base search configuration and the axes that vary it.

A study file (YAML)::

    name: rp_by_motion_time            # optional, for the report
    base:                              # the sections of a parameters file (ros__parameters optional)
      plant: {arm: mlcc_table1}
      controller: {modes_per_link: 1, run_duration: 3.0,
                   trajectory: {type: quintic, q0: [0, 0], qf: [1, 0.5], duration: 2.0}}
      search: {payload_max: 10.0, tolerance: 0.01}
    axes:
      - parameter: search.accuracy_bound          # one parameter, a list of values
        values: [0.005, 0.01, 0.02]
      - parameter: plant.arm
        values: [mlcc_table1, mlcc_table2]
      - name: motion_time                         # linked parameters change together
        parameters:
          controller.trajectory.duration: [1.0, 2.0, 3.0]
          controller.run_duration: [2.0, 3.0, 4.0]
      - parameter: controller.K
        range: {start: 10.0, stop: 40.0, num: 4}  # or {start, stop, step}
    exclude:                                      # optional: drop the cells matching every key
      - {plant.arm: mlcc_table2, search.accuracy_bound: 0.005}

The cells are the product of the axes, less the excluded ones. Every cell is turned into a
:class:`~flexarm_payload.search.SearchConfig` when the file is loaded, so an unknown
parameter, an empty axis or a value of the wrong type is refused before any task runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Tuple

import numpy as np
import yaml

from ..cli import config_from_sections
from ..search import SearchConfig
from ..search_settings import NODE_SETTINGS, PLANT_CONFIG_SETTINGS

__all__ = ["Axis", "Cell", "Study", "load_study", "study_from_configs", "study_from_dict"]

SECTIONS = ("plant", "controller", "search")
#: search settings a study may not vary: where the results go is the study's business
_NOT_STUDY_SETTINGS = tuple(f"search.{name}" for name in NODE_SETTINGS)


@dataclass(frozen=True)
class Axis:
    """One axis: a name and, per value index, the parameters it sets."""

    name: str
    parameters: Tuple[str, ...]
    values: Tuple[tuple, ...]          # values[k][j]: parameter j's k-th value

    def label(self, k: int):
        """The value shown in tables and plots for the axis's k-th value."""
        return self.values[k][0]


@dataclass(frozen=True)
class Cell:
    """One search of the study: its axis values and its configuration."""

    coordinates: Dict[str, object]     # axis name -> value label
    config: SearchConfig

    @property
    def digest(self) -> str:
        """Names the cell: the search configuration's digest (files' content included)."""
        return self.config.digest()


@dataclass(frozen=True)
class Study:
    name: str
    axes: Tuple[Axis, ...]
    cells: Tuple[Cell, ...]

    @property
    def digest(self) -> str:
        return hashlib.sha256(json.dumps([c.digest for c in self.cells]).encode()).hexdigest()[:16]


def load_study(path) -> Study:
    """Read and validate a study file (ValueError with the reason if anything is wrong)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read study file {path}: {exc}") from None
    try:
        return study_from_dict(data, default_name=Path(path).stem)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def study_from_dict(data, default_name: str = "study") -> Study:
    """The study a parsed study file describes; see the module docstring for the format."""
    if not isinstance(data, dict):
        raise ValueError("a study file is a mapping with 'base' and 'axes'")
    unknown = set(data) - {"name", "base", "axes", "exclude"}
    if unknown:
        raise ValueError(f"unknown study keys {sorted(unknown)}; known: base, axes, exclude, name")
    base = _base_sections(data.get("base") or {})
    axes = tuple(_axis(i, a) for i, a in enumerate(_list(data.get("axes"), "axes")))
    if not axes:
        raise ValueError("a study needs at least one axis")
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        raise ValueError(f"axis names repeat: {names}")
    params = [p for a in axes for p in a.parameters]
    if len(set(params)) != len(params):
        raise ValueError(f"a parameter is on two axes: {params}")
    exclude = [_exclusion(e, params) for e in _list(data.get("exclude") or [], "exclude")]
    cells = []
    for index in itertools.product(*(range(len(a.values)) for a in axes)):
        assignment = {p: a.values[k][j] for a, k in zip(axes, index) for j, p in enumerate(a.parameters)}
        if any(all(_same(assignment[p], v) for p, v in e.items()) for e in exclude):
            continue
        coords = {a.name: a.label(k) for a, k in zip(axes, index)}
        cells.append(_cell(base, assignment, coords))
    if not cells:
        raise ValueError("every cell is excluded")
    return Study(str(data.get("name") or default_name), axes, tuple(cells))


def study_from_configs(name: str, axis_names, configs: dict) -> Study:
    """A study of given search configurations: ``configs`` maps each cell's axis values
    (a tuple, in the order of ``axis_names``) to its :class:`SearchConfig`."""
    names = tuple(str(a) for a in axis_names)
    levels = [list(dict.fromkeys(key[j] for key in configs)) for j in range(len(names))]
    axes = tuple(Axis(n, (n,), tuple((v,) for v in lv)) for n, lv in zip(names, levels))
    cells = tuple(Cell(dict(zip(names, key)), config) for key, config in configs.items())
    if not cells:
        raise ValueError("a study needs at least one cell")
    return Study(str(name), axes, cells)


def _list(value, what) -> list:
    if not isinstance(value, list):
        raise ValueError(f"{what} must be a list, got {value!r}")
    return value


def _flatten(params: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in params.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _base_sections(base) -> dict:
    if not isinstance(base, dict):
        raise ValueError(f"base must be a mapping of sections {SECTIONS}, got {base!r}")
    unknown = set(base) - set(SECTIONS)
    if unknown:
        raise ValueError(f"unknown base sections {sorted(unknown)}; known: {list(SECTIONS)}")
    sections = {}
    for name in SECTIONS:
        body = base.get(name) or {}
        if not isinstance(body, dict):
            raise ValueError(f"base.{name} must be a mapping, got {body!r}")
        sections[name] = _flatten(body.get("ros__parameters", body))
    return sections


def _axis(i: int, spec) -> Axis:
    where = f"axes[{i}]"
    if not isinstance(spec, dict):
        raise ValueError(f"{where} must be a mapping, got {spec!r}")
    unknown = set(spec) - {"name", "parameter", "values", "range", "parameters"}
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}")
    if "parameters" in spec:
        if "parameter" in spec or "values" in spec or "range" in spec:
            raise ValueError(f"{where}: give either 'parameters' or 'parameter' with 'values'/'range'")
        linked = spec["parameters"]
        if not isinstance(linked, dict) or not linked:
            raise ValueError(f"{where}: 'parameters' maps each parameter to its list of values")
        columns = {p: _values(f"{where}.{p}", v) for p, v in linked.items()}
        lengths = {len(v) for v in columns.values()}
        if len(lengths) != 1:
            raise ValueError(f"{where}: linked parameters need value lists of one length, got "
                             f"{ {p: len(v) for p, v in columns.items()} }")
        params = tuple(_parameter(f"{where}", p) for p in columns)
        values = tuple(zip(*columns.values()))
        name = str(spec.get("name") or params[0])
    else:
        if "parameter" not in spec:
            raise ValueError(f"{where}: needs 'parameter' (with 'values' or 'range') or 'parameters'")
        params = (_parameter(where, spec["parameter"]),)
        if ("values" in spec) == ("range" in spec):
            raise ValueError(f"{where}: give exactly one of 'values' and 'range'")
        raw = spec["values"] if "values" in spec else _range(where, spec["range"])
        values = tuple((v,) for v in _values(where, raw))
        name = str(spec.get("name") or params[0])
    return Axis(name, params, values)


def _parameter(where: str, name) -> str:
    if not isinstance(name, str) or "." not in name:
        raise ValueError(f"{where}: a parameter is 'section.name' with section in {SECTIONS}, got {name!r}")
    section, _, key = name.partition(".")
    if section not in SECTIONS:
        raise ValueError(f"{where}: unknown section {section!r} in {name!r}; known: {list(SECTIONS)}")
    if section == "plant" and key not in PLANT_CONFIG_SETTINGS:
        raise ValueError(f"{where}: {name!r} is not used by an in-process search; plant parameters: "
                         f"{sorted(PLANT_CONFIG_SETTINGS)}")
    if name in _NOT_STUDY_SETTINGS:
        raise ValueError(f"{where}: {name!r} is set by the study itself")
    return name


def _values(where: str, values) -> list:
    if not isinstance(values, list) or not values:
        raise ValueError(f"{where}: the axis has no values (need a non-empty list), got {values!r}")
    return values


def _range(where: str, spec) -> list:
    if not isinstance(spec, dict) or "start" not in spec or "stop" not in spec:
        raise ValueError(f"{where}: range needs start, stop and num or step")
    try:
        start, stop = float(spec["start"]), float(spec["stop"])
        if "num" in spec and "step" not in spec:
            num = int(spec["num"])
            if num < 1 or num != spec["num"]:
                raise ValueError
            return [float(v) for v in np.linspace(start, stop, num)]
        step = float(spec["step"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{where}: range needs numbers start, stop and an integer num >= 1 or "
                         f"a step > 0, got {spec!r}") from None
    if not (step > 0 and math.isfinite(step)) or stop < start:
        raise ValueError(f"{where}: range needs step > 0 and stop >= start, got {spec!r}")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return [start + k * step for k in range(n)]


def _exclusion(entry, params) -> dict:
    if not isinstance(entry, dict) or not entry:
        raise ValueError(f"an exclude entry maps axis parameters to values, got {entry!r}")
    bad = [p for p in entry if p not in params]
    if bad:
        raise ValueError(f"exclude names {bad}, which no axis varies")
    return entry


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)
    return a == b


def _cell(base: dict, assignment: dict, coords: dict) -> Cell:
    sections = {name: dict(body) for name, body in base.items()}
    for param, value in assignment.items():
        section, _, key = param.partition(".")
        sections[section][key] = value
    try:
        config = config_from_sections(sections)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"cell {coords}: {exc}") from None
    return Cell(coords, config)
