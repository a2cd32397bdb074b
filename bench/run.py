"""Run every benchmark module, print one line per figure, write bench-results.json.

    .venv/bin/python bench/run.py        (or: make bench)

Each module in MODULES exposes ``run() -> list[dict]`` with the keys ``name, value, unit,
baseline (float|None), baseline_name, higher_is_better`` (extra keys are kept in the JSON).
A module that is not there is skipped with a note; one that fails is reported and the others
still run; the exit status is 0 either way. Add a benchmark module by adding its name here.
"""

import os
import sys

# The ROS environment, before anything imports rclpy: loopback-only discovery on a domain
# of the benchmarks' own (not the demo's 42 nor the tests' 100..199).
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get("FLEXARM_BENCH_DOMAIN_ID", "201")
# set by the ros-wheels bootstrapper for this process; node processes must not inherit it
os.environ.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
os.environ["PYTHONUNBUFFERED"] = "1"

MODULES = [
    "bench.bench_plant",
    "bench.bench_closed_loop",
    "bench.bench_search",
    "bench.bench_optimal",
    "bench.bench_study",
]

import datetime  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))
RESULTS = REPO_ROOT / "bench-results.json"


def ratio(r: dict):
    value, baseline = r.get("value"), r.get("baseline")
    if value is None or baseline is None or value == 0 or baseline == 0:
        return None
    return value / baseline if r.get("higher_is_better", True) else baseline / value


def line(r: dict) -> str:
    if r.get("value") is None:
        return f"{r['name']}: FAILED ({r.get('error', 'no value')})"
    text = f"{r['name']}: {r['value']:.4g} {r['unit']}".rstrip()
    x = ratio(r)
    if x is not None:
        text += f" ({x:.1f}× vs {r['baseline_name']})"
    return text


def machine_info() -> dict:
    import numpy
    info = dict(date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
                cpu_count=os.cpu_count(), python=platform.python_version(),
                numpy=numpy.__version__, platform=platform.platform(), machine=platform.machine(),
                ros_domain_id=os.environ["ROS_DOMAIN_ID"])
    for mod in ("scipy", "numba"):
        try:
            info[mod] = importlib.import_module(mod).__version__
        except Exception:  # noqa: BLE001
            info[mod] = None
    try:
        info["loadavg_at_start"] = list(os.getloadavg())
    except OSError:
        pass
    return info


def main() -> int:
    info = machine_info()
    results, modules = [], {}
    for name in MODULES:
        start = time.perf_counter()
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                print(f"[{name}] not present: skipped", flush=True)
                modules[name] = "skipped: not present"
                continue
            traceback.print_exc()
            print(f"[{name}] FAILED to import: {exc!r}", flush=True)
            modules[name] = f"failed to import: {exc!r}"
            continue
        except Exception as exc:  # noqa: BLE001
            traceback.print_exc()
            print(f"[{name}] FAILED to import: {exc!r}", flush=True)
            modules[name] = f"failed to import: {exc!r}"
            continue
        try:
            found = list(module.run())
        except Exception as exc:  # noqa: BLE001 - report it, run the others
            traceback.print_exc()
            print(f"[{name}] FAILED: {exc!r}", flush=True)
            modules[name] = f"failed: {exc!r}"
            continue
        modules[name] = f"ok in {time.perf_counter() - start:.1f} s"
        for r in found:
            r = dict(r, module=name, ratio=ratio(r))
            results.append(r)
            print(line(r), flush=True)
    try:
        info["loadavg_at_end"] = list(os.getloadavg())
    except OSError:
        pass
    document = dict(machine=info, modules=modules, results=results)
    if RESULTS.exists():  # keep what other benchmarks wrote there (make soak: "soak")
        previous = json.loads(RESULTS.read_text())
        document.update({k: v for k, v in previous.items() if k not in document})
    RESULTS.write_text(json.dumps(document, indent=2, default=str) + "\n")
    print(f"wrote {RESULTS.relative_to(REPO_ROOT)}", flush=True)
    return 0


if __name__ == "__main__":
    try:
        main()
    except Exception:  # noqa: BLE001 - the benchmarks' status is in the output, not the exit code
        traceback.print_exc()
    sys.exit(0)
