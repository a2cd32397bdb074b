"""``flexarm-plan`` (``python -m flexarm_payload.planner.cli``): optimal rest-to-rest trajectory / maximum payload
(Robotica 2009, indirect method) for the project's arm models, written as waypoint files.

Example::

    flexarm-plan --arm robotica2009_rigid --p0 0.5 0 --pf 0.5 0.5 \
        --tf 1 --payload 1 [--max-payload] --out out/plan

Writes ``<out>/<up|down>_<up|down>.csv`` (t, q1, q2, tau1, tau2; ``trajectory.type:
waypoints``, ``trajectory.file``) for every elbow-branch combination that converged, the best
as ``<out>/best.csv``, and ``<out>/summary.json``. Exit status 2 when nothing converged (the
reason is printed; no file is written for a failed solve).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from flexarm_sim.model import FlexibleArm
from flexarm_sim.params import ArmParams, ParameterError

from .boundary import boundary_configs, link_lengths
from .max_payload import max_payload
from .problem import Weights
from .solve import solve_optimal, solve_settings
from .verify import verify
from .waypoints import write_trajectory


def _parser():
    p = argparse.ArgumentParser(prog="flexarm-plan", description=__doc__.split("\n\n")[0])
    p.add_argument("--arm", default="robotica2009_rigid", help="arm config name or YAML path")
    p.add_argument("--p0", nargs=2, type=float, default=(0.5, 0.0), metavar=("X", "Y"))
    p.add_argument("--pf", nargs=2, type=float, default=(0.5, 0.5), metavar=("X", "Y"))
    p.add_argument("--tf", type=float, default=1.0, help="motion time (s)")
    p.add_argument("--payload", type=float, default=1.0, help="payload mass (kg), or start of the search")
    p.add_argument("--w2", type=float, default=0.0, help="joint-speed weight w2 (W2 = (w2, w2, 0, ...))")
    p.add_argument("--r", type=float, default=1 / 8, help="torque weight (R = diag(r))")
    p.add_argument("--eps", type=float, default=1e-3, help="eq. 17 boundary accuracy ε")
    p.add_argument("--tol", type=float, default=None, help="solve_bvp tolerance (default 1e-5 rigid, 1e-3 flexible)")
    p.add_argument("--max-payload", action="store_true", help="search the maximum payload (paper Fig. 2)")
    p.add_argument("--step", type=float, default=1.0, help="initial payload step (kg)")
    p.add_argument("--e", type=float, default=0.05, help="payload accuracy e (kg)")
    p.add_argument("--elbows", nargs="*", default=None,
                   help="branch combinations like up:up down:up (default: all four)")
    p.add_argument("--out", default="out/plan", help="output directory")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv=None) -> int:
    """Plan every requested elbow branch; exit status 0, 1 (bad arguments) or 2 (none converged)."""
    args = _parser().parse_args(argv)
    say = (lambda s: None) if args.quiet else (lambda s: print(s, flush=True))
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    try:
        arm = FlexibleArm(ArmParams.from_yaml(args.arm))
    except (ParameterError, OSError, ValueError) as exc:
        print(f"flexarm-plan: cannot load arm {args.arm!r}: {exc}", file=sys.stderr)
        return 1
    if arm.n_joints != 2:
        print("flexarm-plan: only 2-joint arms are supported (planar 2-link IK)", file=sys.stderr)
        return 1
    if not args.tf > 0:
        print("flexarm-plan: --tf must be > 0", file=sys.stderr)
        return 1
    L1, L2 = link_lengths(arm)
    try:
        configs = boundary_configs(args.p0, args.pf, L1, L2)
    except ValueError as exc:
        print(f"flexarm-plan: {exc}", file=sys.stderr)
        return 1
    if args.elbows:
        wanted = {tuple(s.split(":")) for s in args.elbows}
        configs = {k: v for k, v in configs.items() if k in wanted}
        if not configs:
            print(f"flexarm-plan: no valid --elbows among {args.elbows}", file=sys.stderr)
            return 1
    w = Weights.robotica(arm.n_dof, args.w2)
    w.r = (args.r, args.r)
    settings = dataclasses.replace(solve_settings(arm), eps=args.eps)
    if args.tol is not None:
        settings = dataclasses.replace(settings, tol=args.tol)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"arm": args.arm, "p0": list(args.p0), "pf": list(args.pf), "tf": args.tf,
               "w2": args.w2, "r": args.r, "eps": args.eps, "results": []}
    best = None
    for (e0, ef), (q0, qf) in configs.items():
        tag = f"{e0}_{ef}"
        say(f"[{tag}] q0 = {np.degrees(q0).round(2).tolist()} deg, qf = {np.degrees(qf).round(2).tolist()} deg")
        entry = {"elbows": [e0, ef], "q0_deg": np.degrees(q0).tolist(), "qf_deg": np.degrees(qf).tolist()}
        if args.max_payload:
            res = max_payload(arm, q0, qf, args.tf, w, m_min=args.payload, step=args.step, e=args.e,
                              settings=settings, progress=say, elbows=(e0, ef), arm_name=args.arm)
            sol = res.best
            entry.update(m_max=None if sol is None else res.m_max, search_time_s=res.wall_time,
                         trials=[{"payload": m, "converged": c, "accepted": g,
                                  "eq17": (None if not np.isfinite(er) else er), "note": nt}
                                 for m, c, g, er, nt in res.trials])
            if sol is None:
                entry["error"] = f"no converged, verified solution even at m_p = {args.payload} kg"
                say(f"[{tag}] FAILED: {entry['error']}")
        else:
            a = arm.with_payload(args.payload)
            sol = solve_optimal(a, q0, qf, args.tf, w, settings=settings, progress=say,
                                elbows=(e0, ef), arm_name=args.arm)
            if sol.converged:
                sol.verification = verify(a, sol)
                if not sol.verification["passed"]:
                    entry["error"] = ("plant verification failed: final error "
                                      f"{sol.verification['final_pos_error']:.2e} rad")
                    sol = None
            else:
                entry["error"] = f"TPBVP did not converge: {sol.message}"
                sol = None
            if sol is None:
                say(f"[{tag}] FAILED: {entry['error']}")
        if sol is not None:
            path = out / f"{tag}.csv"
            write_trajectory(sol, path)
            entry.update(file=str(path), payload=sol.payload, cost=sol.cost, eq17=sol.bc_error_eq17,
                         max_speed=sol.max_speed, solve_time_s=sol.solve_time,
                         verification={k: v for k, v in sol.verification.items() if k != "t_final_state"})
            say(f"[{tag}] ok: payload {sol.payload:.4g} kg, cost {sol.cost:.4g}, eq.17 {sol.bc_error_eq17:.2e}, "
                f"max |q̇| {sol.max_speed:.3f} rad/s -> {path}")
            key = (-sol.payload, sol.cost) if args.max_payload else (sol.cost,)
            if best is None or key < best[0]:
                best = (key, tag, sol)
        summary["results"].append(entry)
    if best is None:
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        print("flexarm-plan: no elbow-branch combination converged to the boundary accuracy; "
              "no trajectory written (see summary.json)", file=sys.stderr)
        return 2
    write_trajectory(best[2], out / "best.csv")
    summary["best"] = best[1]
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    say(f"best: {best[1]} -> {out / 'best.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
