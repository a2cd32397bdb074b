"""Fast checks behind docs/reproduction.md (``flexarm_payload.papers``).

Only what is physically certain is asserted, with coarse tolerances; the papers'
figures themselves are *reported* by ``make reproduce``, not asserted here (our model
does not reproduce them, see the document). In particular "closed loop ≥ open loop"
is NOT asserted on the flexible arms: with a 1-mode plant our closed-loop MLCC of the
Table 1 arm is below its open-loop one (the feedback reacts to the vibration and
saturates earlier), so it is not a law. What is certain and checked:

* a subset of the constraints cannot lower the capacity (actuator only ≥ both);
* a looser accuracy bound cannot lower the closed-loop MLCC (the same trials pass);
* with rigid links and an exact nominal model the closed loop reproduces the
  inverse-dynamics motion, so its MLCC is at least the open-loop one;
* a step in acceleration from rest at most doubles the quasi-static deflection of
  an (almost linear) undamped mode, and starting in quasi-static equilibrium removes
  that transient.
"""

import numpy as np
import pytest

from flexarm_control.trajectories import yao1993_trajectory
from flexarm_payload.openloop import open_loop_mlcc
from flexarm_payload.report import compare_closed_loops
from flexarm_payload.papers import mlcc2010, mlcc2010_controllers, yao1993
from flexarm_payload.papers.common import Budget
from flexarm_payload.search import run_search
from flexarm_sim import ArmParams, FlexibleArm

QUICK = Budget.make(quick=True)


@pytest.fixture(scope="module")
def yao():
    return (ArmParams.from_yaml(yao1993.YAO["arm"]),
            yao1993_trajectory(L=yao1993.YAO["L"], a=yao1993.YAO["a"], b=yao1993.YAO["b"], duration=yao1993.YAO["T"]))


def test_yao_actuator_only_dlcc_at_least_both_constraints(yao):
    params, traj = yao
    kw = dict(m_init=yao1993.YAO["m_e"], n_points=yao1993.YAO["n_points"], dt=2e-3)
    act = open_loop_mlcc(params, traj, yao1993.YAO["r_p"], constraints=("actuator",), **kw)
    both = open_loop_mlcc(params, traj, yao1993.YAO["r_p"], **kw)
    assert act.mlcc_kg > 0
    assert act.mlcc_kg >= both.mlcc_kg
    # and with a looser bound (the accuracy constraint then binds at a positive load)
    loose = open_loop_mlcc(params, traj, 0.03, **kw)
    assert act.mlcc_kg >= loose.mlcc_kg >= both.mlcc_kg


def test_step_start_at_most_doubles_the_quasi_static_deflection(yao):
    params, traj = yao
    arm = FlexibleArm(params)
    qs0 = yao1993.quasi_static_deviation(arm, traj, [0.0])[0]
    rest = yao1993.start_state_trial(params, traj, 0.0, 1.0, ("accuracy",), "rest")
    calm = yao1993.start_state_trial(params, traj, 0.0, 1.0, ("accuracy",), "quasi_static")
    assert qs0 > 0
    assert 1.5 * qs0 < rest.max_deviation <= 2.1 * qs0       # dynamic amplification of a step ≤ 2
    assert calm.max_deviation < rest.max_deviation            # no step, no (large) transient
    assert calm.max_deviation == pytest.approx(qs0, rel=0.1)


def test_quasi_static_modes_solve_the_flexible_equations(yao):
    params, traj = yao
    arm = FlexibleArm(params.with_payload(0.3))
    q, qd, qdd = (a[0] for a in traj.sample(np.array([1.0])))
    q_f = yao1993.quasi_static_modes(arm, q, qd, qdd)
    M, N = arm.mass_bias(np.r_[q, q_f], np.r_[qd, np.zeros(arm.n_modes)])
    residual = M[2:, :2] @ qdd + N[2:]                        # eq. 2-II with q̈_f = q̇_f = 0
    assert np.max(np.abs(residual)) < 1e-10 * max(1.0, np.max(np.abs(N[2:])))


def test_smooth_start_keeps_the_path_and_ramps_the_acceleration():
    L, a, b, tr = yao1993.YAO["L"], yao1993.YAO["a"], yao1993.YAO["b"], 1.0
    smooth = yao1993.Yao1993SmoothStart(L, tr, a=a, b=b, duration=3.0)
    t = np.linspace(0.0, 3.0, 61)
    p, pd, pdd = smooth.desired_tip(t)
    np.testing.assert_allclose(pdd[0], 0.0, atol=1e-12)                  # starts without a jump
    np.testing.assert_allclose(pdd[t >= tr], [[-2 * a, 2 * b]] * int(np.sum(t >= tr)), atol=1e-12)
    np.testing.assert_allclose((p[:, 1] - L) * a, -(p[:, 0] - L) * b, atol=1e-12)   # same straight path
    np.testing.assert_allclose(np.gradient(p[:, 0], t)[1:-1], pd[1:-1, 0], atol=2e-4)


def test_looser_accuracy_bound_never_lowers_the_closed_loop_mlcc(tmp_path):
    cfg = dict(budget=QUICK, T=2.0, hold=0.5, payload_max=8.0, open_loop=False)
    tight = run_search(mlcc2010.mlcc_config("mlcc_table1", r_p=0.003, **cfg), tmp_path / "tight",
                       log=lambda _m: None)
    loose = run_search(mlcc2010.mlcc_config("mlcc_table1", r_p=0.02, **cfg), tmp_path / "loose",
                       log=lambda _m: None)
    assert tight["closed_loop"]["monotonic"] and loose["closed_loop"]["monotonic"]
    assert tight["mlcc_closed_loop_kg"] is not None          # the case is not degenerate
    assert loose["mlcc_closed_loop_kg"] >= tight["mlcc_closed_loop_kg"]


def test_rigid_arm_with_exact_model_closed_loop_at_least_open_loop(tmp_path):
    rigid = mlcc2010.arm_variant_file("mlcc_table1", tmp_path, 0)     # same arm, 0 modes: rigid links
    config = mlcc2010.mlcc_config(rigid, QUICK, controller_arm=rigid, modes_per_link=0)
    doc = run_search(config, tmp_path / "search", log=lambda _m: None)
    open_kg, closed_kg = doc["mlcc_open_loop_kg"], doc["mlcc_closed_loop_kg"]
    assert open_kg > 0 and closed_kg is not None
    assert closed_kg >= open_kg - config.tolerance
    # the closed loop tracks the rigid arm essentially exactly below the open-loop MLCC
    passed = [t for t in doc["trials"] if t["passed"]]
    assert passed and max(t["max_deviation_m"] for t in passed) < 1e-3


def test_mlcc_config_uses_the_same_arm_for_plant_and_nominal_model():
    config = mlcc2010.mlcc_config("mlcc_table2", QUICK)
    assert config.arm == "mlcc_table2" and config.controller["arm"] == "mlcc_table2"
    assert config.controller["modes_per_link"] == 1
    assert config.duration == pytest.approx(mlcc2010.MLCC_T + mlcc2010.MLCC_HOLD)


@pytest.mark.slow
def test_the_sensitivity_grid_runs_as_a_study_with_the_serial_searches_results(tmp_path):
    grid = mlcc2010.run_grid(QUICK, tmp_path / "grid")
    cells = [(a, r, t, c) for a in mlcc2010.MLCC_PAPER for r in QUICK.rp_grid for t in QUICK.t_grid
             for c in mlcc2010.CONTROLLERS if not (r == mlcc2010.MLCC_RP and t == mlcc2010.MLCC_T)]
    assert sorted(grid) == sorted(cells)
    for key in (cells[-2], cells[-1]):                        # the same cell with the SMC and with tip tracking
        arm, r_p, T, mode = key
        serial = run_search(mlcc2010.mlcc_config(arm, QUICK, r_p=r_p, T=T, payload_max=mlcc2010.GRID_PAYLOAD_MAX,
                                                 control_mode=mode, open_loop=(mode == "smc")),
                            tmp_path / f"serial_{mode}", log=lambda _m: None)
        assert grid[key]["open"] == serial["mlcc_open_loop_kg"]
        assert grid[key]["closed"] == serial["mlcc_closed_loop_kg"]
        assert grid[key]["n_trials"] == len(serial["trials"])
    assert cells[-1][3] == "tip_tracking" and grid[cells[-1]]["open"] is None     # open loop: the SMC's cell


def test_tip_tracking_settles_at_no_load_on_2_and_3_mode_plants(tmp_path):
    three = mlcc2010.arm_variant_file("mlcc_table1", tmp_path, 3)
    for plant in ("mlcc_table1", str(three)):
        config = mlcc2010.mlcc_config(plant, QUICK, controller_arm="mlcc_table1", control_mode="tip_tracking",
                                      open_loop=False, hold=mlcc2010_controllers.NO_LOAD_HOLD)
        assert config.duration == pytest.approx(mlcc2010.MLCC_T + 8.0)
        hold = mlcc2010_controllers.no_load_hold(config)
        assert hold["passed"] and hold["max_err"] < config.accuracy_bound
        assert hold["residual"] < 1e-6                         # the vibration has died out: a stable loop
        assert hold["residual"] < 1e-2 * hold["max_err"]


def test_estimate_rows_apply_their_overrides_to_the_tip_tracking_main_case(tmp_path):
    assert mlcc2010_controllers.estimate_error_rows(QUICK, tmp_path, cases=()) == []
    cases = (("as the main case", {}, {}), ("R_p 5 mm", {"accuracy_bound": 0.005}, {}))
    rows = mlcc2010_controllers.estimate_error_rows(QUICK, tmp_path, cases=cases)
    assert [(a, label) for a, label, _s in rows] == [(a, c[0]) for a in mlcc2010.MLCC_PAPER for c in cases]
    arm, _label, same = rows[0]
    main = run_search(mlcc2010.mlcc_config(arm, QUICK, control_mode="tip_tracking", open_loop=False),
                      tmp_path / "main", log=lambda _m: None)
    assert same["closed"] == main["mlcc_closed_loop_kg"] and same["closed"] > 0
    tight = rows[1][2]                                        # a tighter bound cannot carry more (monotonic search)
    assert tight["monotonic"] is False or (tight["closed"] or 0.0) <= same["closed"]


def test_smc_vs_tip_tracking_plots_at_the_same_payload(tmp_path):
    configs = {c: mlcc2010.mlcc_config("mlcc_table1", QUICK, control_mode=m, open_loop=False)
               for c, m in (("SMC", "smc"), ("tip tracking", "tip_tracking"))}
    paths = compare_closed_loops(configs, 2.0, tmp_path, "cmp")
    assert sorted(paths) == ["modes", "tip", "torques"]
    assert all(p.exists() and p.stat().st_size > 10_000 for p in paths.values())
