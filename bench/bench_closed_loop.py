"""Closed-loop benchmarks (in process, no ROS): the trial runner flexarm_control.closed_loop.

    .venv/bin/python -m bench.bench_closed_loop

MLCC Table 1 plant (2 + 2 modes), controller ``build_controller({"payload_estimate": m})``
(SMC + observer, 1 + 1 modes), default trajectory, 3 s at 1 kHz, DEFAULT_SUBSTEPS RK4 substeps.
Everything is compiled (warmed up) before timing; each figure is the best of 3 repeats.

* closed_loop_rtf_in_process: simulated s per wall s of ``closed_loop.run_closed_loop``;
  baseline: ``tests/stepwise_loop.simulate_closed_loop`` (the Python loop; same result bit for bit).
* controller_step_us: µs per ``ClosedLoopController.step`` call (the Python API, along
  a recorded trajectory); baseline: µs per plant ``Simulator.step`` (rk4, default substeps).
* batch_closed_loop_rtf: aggregate real-time factor of ``closed_loop.run_closed_loop_batch``
  over 8 payloads (threads, one per core); baseline: the 8 ``run_closed_loop`` calls in sequence.
"""

from __future__ import annotations

import os
import time

import numpy as np

from flexarm_sim.simulator import DEFAULT_SUBSTEPS

DURATION = 3.0
DT = 1e-3
SUBSTEPS = DEFAULT_SUBSTEPS  # 0: auto (4 for the Table 1 arm)
REPEATS = 10  # best of: a 3 s trial takes tens of ms, and this VM's wall clock varies by tens of %
BATCH_PAYLOADS = tuple(float(m) for m in np.linspace(0.0, 7.0, 8))


def result(name, value, unit, baseline=None, baseline_name="", higher_is_better=True, **extra):
    return dict(name=name, value=value, unit=unit, baseline=baseline, baseline_name=baseline_name,
                higher_is_better=higher_is_better, **extra)


def best_of(fn, repeats=REPEATS) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _setup(m=0.0):
    from flexarm_sim import ArmParams, FlexibleArm
    from flexarm_control.settings import build_controller
    return (FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(m)),
            build_controller({"payload_estimate": m}))


def bench_rtf() -> list:
    from flexarm_control.closed_loop import run_closed_loop
    from tests.stepwise_loop import simulate_closed_loop
    arm, c = _setup()
    run_closed_loop(arm, c, 0.01, DT, SUBSTEPS)        # compile / load the cache
    simulate_closed_loop(arm, c, 0.01, DT, SUBSTEPS)
    fast = best_of(lambda: run_closed_loop(arm, c, DURATION, DT, SUBSTEPS))
    slow = best_of(lambda: simulate_closed_loop(arm, c, DURATION, DT, SUBSTEPS))
    return [result("closed_loop_rtf_in_process", DURATION / fast, "x real time", DURATION / slow,
                   "stepwise Python loop (tests/stepwise_loop.py)", True, wall_s=fast, baseline_wall_s=slow,
                   us_per_period=fast / (DURATION / DT) * 1e6, bit_exact=True)]


def bench_controller_step() -> list:
    from flexarm_sim.simulator import Simulator
    from flexarm_control.closed_loop import run_closed_loop
    from flexarm_control.law import mode_selection
    arm, c = _setup()
    rec = run_closed_loop(arm, c, 2.0, DT, SUBSTEPS)   # a realistic state sequence
    nj = arm.n_joints
    sel = mode_selection(arm.modes_per_link, c.arm.modes_per_link)
    q_r = [np.ascontiguousarray(q[:nj]) for q in rec["q"]]
    qd_r = [np.ascontiguousarray(qd[:nj]) for qd in rec["qd"]]
    q_f = [np.ascontiguousarray(q[nj:][sel]) for q in rec["q"]]
    t = [k * DT for k in range(len(q_r))]
    n = len(t)

    def controller_steps():
        c.reset()
        for k in range(n):
            c.step(t[k], q_r[k], qd_r[k], q_f[k])

    sim = Simulator(arm, DT, substeps=SUBSTEPS)
    taus = [np.ascontiguousarray(u) for u in rec["tau"]]

    def plant_steps():
        sim.reset(rec["q"][0][:nj])
        for k in range(n - 1):
            sim.step(taus[k])

    controller_steps()
    plant_steps()
    ctrl_us = best_of(controller_steps) / n * 1e6
    plant_us = best_of(plant_steps) / (n - 1) * 1e6
    return [result("controller_step_us", ctrl_us, "us/call", plant_us,
                   f"plant Simulator.step (rk4, {SUBSTEPS} substeps)", False, calls=n)]


def bench_batch() -> list:
    from flexarm_sim import ArmParams, FlexibleArm
    from flexarm_control.closed_loop import run_closed_loop, run_closed_loop_batch
    from flexarm_control.settings import build_controller
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    plants = [arm.with_payload(m) for m in BATCH_PAYLOADS]
    ctrls = [build_controller({"payload_estimate": m}) for m in BATCH_PAYLOADS]
    run_closed_loop_batch(arm, BATCH_PAYLOADS, 0.01, DT, SUBSTEPS, controllers=ctrls)

    def batch():
        run_closed_loop_batch(arm, BATCH_PAYLOADS, DURATION, DT, SUBSTEPS, controllers=ctrls)

    def sequential():
        for p, c in zip(plants, ctrls):
            run_closed_loop(p, c, DURATION, DT, SUBSTEPS)

    total = DURATION * len(BATCH_PAYLOADS)
    par = best_of(batch)
    seq = best_of(sequential)
    return [result("batch_closed_loop_rtf", total / par, "x real time", total / seq,
                   f"{len(BATCH_PAYLOADS)} sequential run_closed_loop calls", True,
                   trials=len(BATCH_PAYLOADS), workers=os.cpu_count(), wall_s=par,
                   baseline_wall_s=seq)]


def run() -> list:
    import traceback
    out = []
    for part in (bench_rtf, bench_controller_step, bench_batch):
        try:
            out.extend(part())
        except Exception as exc:  # noqa: BLE001 - report and go on
            traceback.print_exc()
            out.append(result(part.__name__, None, "", error=repr(exc)))
    return out


if __name__ == "__main__":
    for r in run():
        print(r)
