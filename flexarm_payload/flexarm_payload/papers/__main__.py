"""``make reproduce``: every published figure of the seed papers, recomputed, in ``docs/reproduction.md``.

``python -m flexarm_payload.papers [--quick] [--no-ros] [--out DIR]`` runs, through the public
entry points of the library and the ``flexarm-plant`` / ``flexarm-controller`` /
``flexarm-search`` executables, the studies

1. **Yao 1993** (:mod:`.yao1993`): the DLCC under the actuator constraint alone and under both;
2. **MLCC paper, Tables 1 and 2** (:mod:`.mlcc2010`): open- and closed-loop MLCC, sensitivity grid;
   2b. both controllers, SMC and tip tracking (:mod:`.mlcc2010_controllers`): grid, robustness,
   no-load hold, SMC vs tip tracking plots;
3. **observer and unmodelled modes** (MLCC Figs. 6-7);
4. **the ROS graph** (plant + controller + search processes, one parameters file, ROS_DOMAIN_ID 57,
   localhost only): the Table 1 search, compared trial by trial with the in-process search;
5. **the planned trajectory in the closed loop** (:mod:`.robotica2009`): the rigid arm's
   maximum-payload optimal trajectory tracked by the SMC, with and without its torques as
   feed-forward, vs a quintic; 5b. the same planned on the EI = 50 model (not with ``--quick``);

and writes ``docs/reproduction.md`` plus plots under ``docs/reproduction/``, and the Robotica 2009
study (Tables II-V, elbow branches, minimum vibration) in ``docs/reproduction_robotica2009.md``.
Scratch output (search folders, parameter files, node logs) goes to ``out/reproduce/`` and is
replaced on every run. ``--quick`` is a coarse version (wider tolerances, a smaller grid, fewer
variants) for a smoke run; the committed documents come from the full run.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from . import mlcc2010, mlcc2010_controllers, robotica2009, yao1993
from .common import REPO, Budget, log, provenance


def _header(budget: Budget, seconds: float, scratch: Path) -> list:
    cmd = "make reproduce  (python -m flexarm_payload.papers" + (" --quick)" if budget.quick else ")")
    return ["# Reproduction of the seed papers' figures", "",
            provenance(cmd, budget.quick, seconds) + " Scratch output (search folders, parameter files, node logs) "
            f"is in `{scratch.relative_to(REPO)}/`.", "",
            "Reading guide: *ours* is this code base, *paper* the published figure, *rel.* = (ours − paper)/paper. "
            "Statements marked **most likely explanation** are our interpretation of the evidence, not facts "
            "from the papers.", ""]


def main(argv=None) -> int:
    """Run every study and write the documents; exit status 1 if the ROS-graph run failed."""
    parser = argparse.ArgumentParser(prog="python -m flexarm_payload.papers", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse version (smoke run)")
    parser.add_argument("--no-ros", action="store_true", help="skip case 4 (the ROS graph)")
    parser.add_argument("--out", default=None,
                        help="document path (default docs/reproduction.md; plots next to it in "
                             "<stem>/; scratch in out/reproduce)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    budget = Budget.make(args.quick)
    doc_path = Path(args.out) if args.out else REPO / "docs" / "reproduction.md"
    plots = doc_path.parent / doc_path.stem
    scratch = REPO / "out" / ("reproduce_quick" if args.quick else "reproduce")
    for d in (plots, scratch):
        if d.exists():
            shutil.rmtree(d)
        d.mkdir(parents=True)
    yao = yao1993.run(budget, plots)
    tables = mlcc2010.run_tables(budget, scratch, plots)
    ctrl = mlcc2010_controllers.run_controllers(budget, tables, scratch, plots)
    obs = mlcc2010.run_observer(budget, tables, scratch)
    ros = None if args.no_ros else mlcc2010.run_ros(budget, scratch)
    ff = [robotica2009.run_feedforward(budget, scratch)]
    if not args.quick:  # the same motion planned on the flexible arm itself (Table V's search)
        ff.append(robotica2009.run_feedforward(budget, scratch, planner=robotica2009.OPT["plant"],
                                               plants=((robotica2009.OPT["plant"], 1),),
                                               plan_kw=dict(m_min=5.0, step=0.5)))
    robotica = doc_path.with_name(f"{doc_path.stem}_robotica2009.md")
    log("Robotica 2009: optimal control (Tables II-V, elbow branches, minimum vibration) ...")
    study = robotica2009.run(plots / "robotica2009", flexible=not args.quick, table4=not args.quick, progress=log)
    robotica.write_text(robotica2009.document(study, f"{plots.name}/robotica2009") + "\n")
    seconds = time.perf_counter() - t0
    lines = (_header(budget, seconds, scratch) + yao1993.section(yao, doc_path)
             + mlcc2010.tables_section(tables, budget, doc_path)
             + mlcc2010_controllers.controllers_section(tables, ctrl, budget, doc_path) + mlcc2010.observer_section(obs)
             + mlcc2010.ros_section(ros, budget))
    for number, res in zip(("5", "5b"), ff):
        lines += robotica2009.feedforward_section(res, number)
    lines += ["", "## Robotica 2009", "", f"Optimal maximum-payload trajectories: [{robotica.name}]({robotica.name}) "
              "(Tables II–V, elbow branches and minimum vibration; `--quick` skips the flexible Table V searches and "
              "Table IV)."]
    doc_path.parent.mkdir(parents=True, exist_ok=True)
    doc_path.write_text("\n".join(lines) + "\n")
    log(f"wrote {doc_path} and {len(list(plots.glob('*.png')))} plots in {plots} ({seconds / 60:.1f} min)")
    return 0 if (ros is None or "error" not in ros) else 1


if __name__ == "__main__":
    raise SystemExit(main())
