"""``flexarm-study``: MLCC over a grid of arms, motions, bounds and controllers, on Dask."""

from __future__ import annotations

import argparse
import os
import sys

from .report import write_study_report
from .run import run_study
from .spec import load_study


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="flexarm-study", description=__doc__.splitlines()[0])
    parser.add_argument("study", help="study file (YAML: base, axes, exclude)")
    parser.add_argument("--out", required=True, help="study folder (results, cells, report)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler "
                        "(default: a LocalCluster on this machine)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="worker processes of the LocalCluster (default: the CPU count)")
    parser.add_argument("--x", dest="x_axis", help="report: heatmap x axis (default: the first axis)")
    parser.add_argument("--y", dest="y_axis", help="report: heatmap y axis (default: the second axis)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    try:
        study = load_study(args.study)
    except ValueError as exc:
        print(f"flexarm-study: {exc}", file=sys.stderr)
        return 2
    rows = run_study(study, args.out, scheduler=args.scheduler, workers=args.workers,
                     log=lambda msg: print(msg, flush=True))
    report = write_study_report(args.out, args.x_axis, args.y_axis)
    failed = sum(r is not None and r["status"] != "complete" for r in rows)
    print(f"{len(rows)} cells, {failed} failed; results: {args.out}/results.parquet, report: {report}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
