"""The planned trajectory in the closed-loop MLCC search (docs/reproduction.md section 5), on a short case.

A coarse Robotica 2009 maximum-payload plan on the rigid arm (payload steps of 1 kg from 4 kg),
its waypoints file with torques, and the three closed-loop searches of
``papers.robotica2009.run_feedforward`` on the rigid plant with its exact model. Asserted: what holds
for an exact model — along the planned trajectory the closed loop carries the planned payload
with a tiny deviation, with and without the planned torques as feed-forward — and that the
searches and the document section are built from the same configurations.
"""

import numpy as np
import pytest

from flexarm_control.trajectories import WaypointTrajectory
from flexarm_payload.papers import robotica2009 as rb
from flexarm_payload.papers.common import Budget
from flexarm_payload.search import SearchConfig

QUICK = Budget.make(quick=True)
RIGID = rb.OPT["planner"]


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    return rb.plan_max_payload(tmp_path_factory.mktemp("plan"), m_min=4.0, step=1.0, e=1.0)


def test_plan_file_is_a_waypoints_table_with_torques(plan):
    traj = WaypointTrajectory.from_file(plan["file"])
    assert plan["m_plan"] >= 4.0 and traj.feedforward_table is not None
    assert traj.duration == pytest.approx(plan["tf"])
    np.testing.assert_allclose(traj.q_start, plan["q0"], atol=1e-9)
    np.testing.assert_allclose(traj.q_end, plan["qf"], atol=2e-3)     # eq. 17 accuracy of the plan
    configs = rb.feedforward_configs(plan, QUICK, plant=RIGID, modes_per_link=0)
    assert list(configs) == list(rb.OPT_CASES)
    assert len({(c.arm, c.accuracy_bound, c.duration, c.payload_max) for c in configs.values()}) == 1
    ff, opt, qu = (configs[c].controller for c in rb.OPT_CASES)
    assert ff["feedforward"] and not opt["feedforward"] and not qu["feedforward"]
    assert ff["trajectory.file"] == opt["trajectory.file"] == str(plan["file"])
    assert qu["trajectory.q0"] == plan["q0"] and qu["trajectory.qf"] == plan["qf"]
    assert qu["trajectory.duration"] == plan["tf"]


def test_planned_trajectory_carries_the_planned_payload_closed_loop(plan, tmp_path):
    res = rb.run_feedforward(QUICK, tmp_path, plan=plan, plants=((RIGID, 0),))
    rows = {label: res["rows"][RIGID, label] for label in rb.OPT_CASES}
    for label in rb.OPT_CASES[:2]:             # exact rigid model: near-exact tracking of the plan
        assert rows[label]["planned_passed"], label
        assert rows[label]["planned_dev"] < 1e-3, label
    assert rows["optimal"]["closed"] is not None
    assert rows["optimal"]["closed"] >= plan["m_plan"] - QUICK.tolerance
    for s in rows.values():
        assert s["n_trials"] >= QUICK.coarse_points and len(s["sweep"]) == QUICK.coarse_points
    text = "\n".join(rb.feedforward_section(res))
    assert f"**{plan['m_plan']:.3f} kg**" in text
    assert sum(line.startswith(f"| `{RIGID}` (0) |") for line in text.splitlines()) == 3


def test_search_config_checks_the_trajectory_file_and_hashes_it(tmp_path):
    path = tmp_path / "plan.csv"
    path.write_text("t,q1,q2\n0,0,0\n1,0.5,0.2\n")
    settings = {"trajectory.type": "waypoints", "trajectory.file": str(path), "run_duration": 1.0}
    with pytest.raises(ValueError, match="feed-forward torques"):
        SearchConfig(arm=RIGID, controller={**settings, "feedforward": True, "modes_per_link": 0})
    config = SearchConfig(arm=RIGID, controller={**settings, "modes_per_link": 0})
    before = config.digest()
    path.write_text("t,q1,q2\n0,0,0\n1,0.6,0.2\n")              # re-planned in the same place
    assert config.digest() != before
