"""package.xml of each ament_python package declares every package its code imports."""

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("flexarm_sim", "flexarm_control", "flexarm_payload")
#: rosdep key of the python modules that are not ROS packages themselves
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml", "numba": "python3-numba",
               "casadi": "python3-casadi", "matplotlib": "python3-matplotlib", "mcap": "python3-mcap",
               "mcap_ros2": "python3-mcap", "rosbags": "python3-rosbags", "dask": "python3-dask",
               "distributed": "python3-distributed", "pyarrow": "python3-pyarrow",
               "threadpoolctl": "python3-threadpoolctl"}


def imported_modules(package: str) -> set:
    """Top-level modules imported anywhere in a package's code and its launch files."""
    files = [*(REPO / package / package).rglob("*.py"), *(REPO / package).glob("launch/*.py")]
    found = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                found.add(node.module.split(".")[0])
    return {m for m in found if m not in sys.stdlib_module_names and m != package}


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_a_declared_dependency(package):
    manifest = ET.parse(REPO / package / "package.xml").getroot()
    declared = {e.text for e in manifest if e.tag in ("depend", "exec_depend")}
    needed = {PYTHON_KEYS.get(module, module) for module in imported_modules(package)}
    assert needed <= declared, f"{package}/package.xml lacks {sorted(needed - declared)}"
