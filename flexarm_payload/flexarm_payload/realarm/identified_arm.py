"""Writing an identified arm file: the input arm file with the identified values replaced.

Same layout as the input (keys in their order, each value ``{value, unit, source}``, the input's
leading comment lines kept); a replaced value gets ``source: "identified by flexarm-identify from
<run> on <date>"`` and a ``note`` keeping the documented value and its source.
"""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

from flexarm_sim.params import ArmParams, ParameterError

from .identify import Identification, IdentificationError, _steps, get_field


class _ArmDumper(yaml.SafeDumper):
    """Block style, except a ``{value, unit, source}`` record, which stays on one line."""


def _represent_dict(dumper, data):
    flow = "value" in data and not any(isinstance(v, (dict, list)) and k != "value" for k, v in data.items())
    return dumper.represent_mapping("tag:yaml.org,2002:map", data.items(), flow_style=flow)


_ArmDumper.add_representer(dict, _represent_dict)


def _locate(document: dict, path: str):
    """(container, key) of ``path`` in the arm-file mapping; the leaf key may be absent."""
    steps = list(_steps(path))
    node = document
    for n, (name, index) in enumerate(steps):
        last = n == len(steps) - 1
        if last and index is None:
            if not isinstance(node, dict):
                break
            return node, name
        if not isinstance(node, dict) or name not in node:
            break
        node = node[name]
        if index is not None:
            if not isinstance(node, list) or index >= len(node):
                break
            if last:
                return node, index
            node = node[index]
    raise IdentificationError(f"the arm file has no entry {path!r}")


def identified_document(document: dict, result: Identification, run: str, date: str) -> dict:
    """A copy of the arm-file mapping ``document`` with the identified values of ``result``."""
    out = copy.deepcopy(document)
    source = f"identified by flexarm-identify from {run} on {date}"
    for p, estimate, std in zip(result.parameters, result.estimate, result.std_error):
        spread = f" +- {std:.3g}" if std == std else " (at a bound: no standard error)"
        what = "factor" if p.kind == "scale" else "value"
        for path in p.fields:
            container, key = _locate(out, path)
            old = container[key] if (isinstance(container, list) or key in container) else None
            value = float(get_field(result.arm, path))
            record = dict(old) if isinstance(old, dict) and "value" in old else {"value": old}
            documented = record.get("value")
            note = f"documented: {documented}"
            if record.get("source"):
                note += f" ({record['source']})"
            if old is None:
                note = "documented: absent (default)"
            record.update(value=value, source=source,
                          note=f"{note}; {p.name} {what} {estimate:.6g}{spread}")
            container[key] = record
    if isinstance(out.get("name"), str):
        out["name"] = f"{out['name']}_identified"
    return out


def write_identified_arm(arm_file, out_path, result: Identification, run: str, date: str) -> Path:
    """Write the identified arm file and check that it loads to ``result.arm``'s values."""
    arm_file, out_path = Path(arm_file), Path(out_path)
    text = arm_file.read_text()
    document = yaml.safe_load(text)
    header = [line for line in text.splitlines() if line.startswith("#")]
    header = header[: next((i for i, line in enumerate(text.splitlines()) if not line.startswith("#")),
                           len(header))]
    body = yaml.dump(identified_document(document, result, run, date), Dumper=_ArmDumper, sort_keys=False,
                     allow_unicode=True, width=1000)
    lines = header + [f"# identified by flexarm-identify from {run} on {date} (values marked in 'source')"]
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text("\n".join(lines) + "\n" + body)
    try:
        loaded = ArmParams.from_yaml(out_path)
    except ParameterError as exc:
        raise IdentificationError(f"the identified arm file does not load: {exc}") from None
    for p in result.parameters:
        for path in p.fields:
            if abs(get_field(loaded, path) - get_field(result.arm, path)) > 1e-12 * (1 + abs(get_field(loaded, path))):
                raise IdentificationError(f"the identified arm file lost {path}")
    return out_path
