"""Benchmarks of the Robotica 2009 indirect optimal control (flexarm_payload.planner).

``run()`` returns dicts (name, value, unit, baseline, baseline_name, higher_is_better):

* ``optimal_max_payload_search_rigid_s`` — wall time of the rigid maximum-payload search
  (paper Fig. 2 two-loop algorithm, m_min = 5 kg, step 0.4 kg, e = 0.1 kg, each accepted payload
  verified by plant simulation); baseline: the independent trapezoidal direct collocation
  (N = 30, SLSQP) maximum payload on the same problem.
* ``optimal_max_payload_rigid_kg`` — the payload found (baseline: the direct reference).
* ``optimal_solve_flexible_ei50_s`` — ONE flexible TPBVP solve (EI = 50, 2 modes/link, 1 kg,
  solve_bvp tol 1e-3) with the exact (CasADi) Newton Jacobian; baseline: the same solve with
  solve_bvp's finite-difference Jacobian (``SolveSettings.exact_jacobian=False``). A full flexible
  maximum-payload search takes several minutes on 2 cores; set FLEXARM_BENCH_FLEX_SEARCH=1 to
  time it (``optimal_max_payload_search_ei50_s``).

The compiled canonical systems are cached (``~/.cache/flexarm``); a first run also compiles them.
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings

import numpy as np


def run() -> list[dict]:
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    from flexarm_sim.model import FlexibleArm
    from flexarm_sim.params import ArmParams
    from flexarm_payload.planner.max_payload import direct_max_payload, max_payload
    from flexarm_payload.planner.problem import OptimalProblem
    from flexarm_payload.planner.solve import solve_optimal, solve_settings

    q0, qf = np.radians([60.0, -120.0]), np.radians([90.0, -90.0])
    rigid = FlexibleArm(ArmParams.from_yaml("robotica2009_rigid"))
    t = time.perf_counter()
    m_ref, _ = direct_max_payload(rigid, q0, qf, 1.0, N=30, m_guess=5.0)
    t_ref = time.perf_counter() - t
    r = max_payload(rigid, q0, qf, 1.0, m_min=5.0, step=0.4, e=0.1)
    out = [
        dict(name="optimal_max_payload_search_rigid_s", value=r.wall_time, unit="s", baseline=t_ref,
             baseline_name="direct collocation N=30 (SLSQP)", higher_is_better=False),
        dict(name="optimal_max_payload_rigid_kg", value=r.m_max, unit="kg", baseline=m_ref,
             baseline_name="direct collocation N=30 (SLSQP)", higher_is_better=True),
    ]
    flex = FlexibleArm(ArmParams.from_yaml("robotica2009_ei50"))
    settings = solve_settings(flex)    # tol 1e-3, deltas (0.1, 0.01), 300 → 4000 nodes
    OptimalProblem(flex, q0, qf, 1.0)  # builds (first run: compiles) its canonical system
    exact, fd = (solve_optimal(flex.with_payload(1.0), q0, qf, 1.0,
                               settings=dataclasses.replace(settings, exact_jacobian=e))
                 for e in (True, False))
    out.append(dict(name="optimal_solve_flexible_ei50_s",
                    value=exact.solve_time if exact.converged else float("nan"), unit="s",
                    baseline=fd.solve_time if fd.converged else float("nan"),
                    baseline_name="same solve, finite-difference Jacobian", higher_is_better=False))
    if os.environ.get("FLEXARM_BENCH_FLEX_SEARCH") == "1":
        rf = max_payload(flex, q0, qf, 1.0, m_min=5.0, step=0.5, e=0.1, settings=settings)
        out.append(dict(name="optimal_max_payload_search_ei50_s", value=rf.wall_time, unit="s",
                        baseline=r.wall_time, baseline_name="rigid search", higher_is_better=False))
    return out


if __name__ == "__main__":
    for row in run():
        print(row)
