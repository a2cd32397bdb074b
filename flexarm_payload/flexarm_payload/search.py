"""The MLCC search: configuration, trials, results on disk (no ROS).

One search = the open-loop MLCC (MLCC paper steps 1–11, prescribed joint
motion, :func:`flexarm_payload.openloop.open_loop_mlcc`) and the closed-loop
MLCC (MLCC paper Fig. 3: the controlled plant with torques clamped to the
DC-motor envelope; a trial passes when the tip stays within R_p over the
whole trial), found by a coarse sweep plus bisection
(:func:`flexarm_payload.sweep.search_max_payload`). The closed-loop trials run
either in-process (:func:`in_process_trial`) or through the ROS graph (the
search node supplies its own trial function); both judge the trial from the
same signals (:func:`trial_verdict`), so they give the same MLCC.

Results are written after every trial (:mod:`flexarm_payload.results`). Re-running a
search with the same configuration (and the same arm, trajectory files) in the same
folder resumes it: finished trials are reused.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional


from flexarm_control.settings import build_controller, build_trajectory, with_defaults
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.params import resolve_arm_file
from flexarm_sim.plant_settings import CONTROL_PERIOD, DEFAULT_ARM
from flexarm_sim.kinematics import planar_fk
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, SimulationError

from .openloop import open_loop_mlcc
from .results import ResultsStore
from .sweep import search_max_payload
from .verdict import TrialVerdict, evaluate_trial



@dataclass(frozen=True)
class SearchConfig:
    """Everything that defines a search (plant, controller, bounds, tolerances)."""

    arm: str = DEFAULT_ARM
    accuracy_bound: float = 0.01
    payload_min: float = 0.0
    payload_max: float = 10.0
    coarse_points: int = 6
    tolerance: float = 0.01
    controller_follows_payload: bool = True
    payload_estimate_scale: float = 1.0
    open_loop: bool = True
    open_loop_initial_payload: float = 1.0
    control_period: float = CONTROL_PERIOD.default
    substeps: int = DEFAULT_SUBSTEPS
    controller: dict = field(default_factory=dict)

    def __post_init__(self):
        checks = [
            (self.accuracy_bound > 0 and math.isfinite(self.accuracy_bound),
             f"accuracy_bound (R_p) must be > 0, got {self.accuracy_bound}"),
            (self.payload_min >= 0 and math.isfinite(self.payload_min),
             f"payload_min must be >= 0, got {self.payload_min}"),
            (self.payload_max > self.payload_min and math.isfinite(self.payload_max),
             f"empty payload range [{self.payload_min}, {self.payload_max}]"),
            (self.tolerance > 0, f"tolerance must be > 0, got {self.tolerance}"),
            (self.payload_estimate_scale > 0 and math.isfinite(self.payload_estimate_scale),
             f"payload_estimate_scale must be > 0, got {self.payload_estimate_scale}"),
            (int(self.coarse_points) == self.coarse_points and self.coarse_points >= 2,
             f"coarse_points must be an integer >= 2, got {self.coarse_points}"),
            (self.open_loop_initial_payload > 0,
             f"open_loop_initial_payload must be > 0, got {self.open_loop_initial_payload}"),
            (self.control_period > 0, f"control_period must be > 0, got {self.control_period}"),
            (int(self.substeps) == self.substeps and self.substeps >= 0,
             f"substeps must be an integer >= 0 (0: auto), got {self.substeps}"),
        ]
        for ok, reason in checks:
            if not ok:
                raise ValueError(reason)
        settings = dict(self.controller)
        settings["control_period"] = self.control_period
        settings.setdefault("arm", self.arm)  # the nominal model is the plant's arm unless given
        if self.controller_follows_payload:  # set per trial: the configured value is irrelevant
            settings["payload_estimate"] = 0.0
        object.__setattr__(self, "controller", with_defaults(settings))
        params = ArmParams.from_yaml(self.arm)  # refuse an unknown or invalid arm now
        object.__setattr__(self, "_arm_params", params)  # parsed once per search
        # and invalid controller settings (a missing trajectory file, feed-forward without
        # torques, ...) now, not as failed trials
        build_controller(self.controller_settings(self.payload_min), tuple(link.n_modes for link in params.links))

    @classmethod
    def from_dict(cls, values: dict) -> "SearchConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise ValueError(f"unknown search settings {sorted(unknown)}; known: {sorted(names)}")
        return cls(**values)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Hash of the configuration and of the files it names: the plant's arm file, the
        controller's arm file and a waypoints trajectory file (an edited arm or a re-planned
        trajectory in the same place is another search, never resumed)."""
        h = hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode())
        for path in self.input_files():
            h.update(path.read_bytes())
        return h.hexdigest()[:16]

    def input_files(self) -> list:
        """The files whose content defines the search besides the settings themselves."""
        files = [resolve_arm_file(self.arm), resolve_arm_file(self.controller["arm"])]
        if self.controller["trajectory.type"] == "waypoints":
            files.append(Path(self.controller["trajectory.file"]))
        return files

    @property
    def duration(self) -> float:
        return float(self.controller["run_duration"])

    def plant_params(self, payload: float = 0.0) -> ArmParams:
        """The plant's arm (parsed once, when the configuration was made) carrying ``payload``."""
        return self._arm_params.with_payload(payload)

    def controller_settings(self, payload: float) -> dict:
        settings = dict(self.controller)
        if self.controller_follows_payload:
            settings["payload_estimate"] = float(payload) * self.payload_estimate_scale
        return settings

    def trajectory(self):
        return build_trajectory(self.controller, self.plant_params())


# ---------------------------------------------------------------- trials
def trial_verdict(config: SearchConfig, payload: float, t, tip, q_ref, tau, qd_joints) -> TrialVerdict:
    """Closed-loop verdict from the samples k = 0..N−1 of a trial.

    ``tip`` (N, 2) true tip; ``q_ref`` (N, n) joint references (the desired
    tip is their rigid forward kinematics, the path the reference encodes);
    ``tau`` (N, n) torque applied over [t_k, t_k+1); ``qd_joints`` (N, n).
    """
    params = config.plant_params(payload)
    tip_ref = planar_fk(q_ref, [link.length for link in params.links])
    return evaluate_trial(t, tip, tip_ref, tau, qd_joints, params.motor_limits(),
                          config.accuracy_bound, mode="closed_loop",
                          payload=float(payload))


def in_process_trial(config: SearchConfig, payload: float):
    """One closed-loop trial without ROS: (verdict, the trial's recorded arrays)."""
    from flexarm_control import closed_loop  # the trial runner
    plant = FlexibleArm(config.plant_params(payload))
    controller = build_controller(config.controller_settings(payload), plant.modes_per_link)
    try:
        rec = closed_loop.run_closed_loop(plant, controller, config.duration, config.control_period,
                                          config.substeps)
    except SimulationError as exc:  # the loop blew up: the tip certainly left the bound
        return diverged_verdict(config, payload, str(exc)), None
    n, nj = int(round(config.duration / config.control_period)), plant.n_joints
    q_ref = controller.trajectory.sample(rec["t"][:n])[0]
    verdict = trial_verdict(config, payload, rec["t"][:n], rec["tip"][:n], q_ref,
                            rec["tau"][:n], rec["qd"][:n, :nj])
    return verdict, rec


def diverged_verdict(config: SearchConfig, payload: float, reason: str) -> TrialVerdict:
    """A failed verdict for a trial whose simulation diverged (non-finite state)."""
    n = config.plant_params().n_joints
    return TrialVerdict(passed=False, binding_constraint="accuracy", mode="closed_loop",
                        max_deviation=math.inf, max_torque_ratio=math.nan, saturation_time=math.nan,
                        first_violation_time=None, violated=("accuracy",),
                        accuracy_bound=config.accuracy_bound, accuracy_utilisation=math.inf,
                        time_of_max_deviation=math.nan, first_accuracy_violation=None,
                        first_actuator_violation=None, joint_max_torque_ratio=(math.nan,) * n,
                        joint_saturation_time=(math.nan,) * n, joint_time_of_max_ratio=(math.nan,) * n,
                        payload=float(payload), extra={"diverged": reason})


# ---------------------------------------------------------------- search
class _Row:
    """A finished trial as the bisection sees it (``.passed``)."""

    def __init__(self, row: dict):
        self.passed = bool(row["passed"])
        self.row = row


def run_search(config: SearchConfig, out_dir, closed_loop_trial: Optional[Callable] = None,
               bag_ok: Callable[[str], bool] = lambda bag: True,
               log: Callable[[str], None] = print) -> dict:
    """Open- and closed-loop MLCC; writes results after every trial; returns results.json's content.

    ``closed_loop_trial(payload, index) -> (verdict, bag_path or None)``;
    default: :func:`in_process_trial` without bags.
    """
    progress = _Progress(config.coarse_points + max(1, math.ceil(math.log2(
        (config.payload_max - config.payload_min) / (config.coarse_points - 1) / config.tolerance))))
    store = ResultsStore(out_dir, config)
    if closed_loop_trial is None:
        closed_loop_trial = lambda m, _i: (in_process_trial(config, m)[0], None)  # noqa: E731
    summary = {}
    if config.open_loop:
        log("open loop: load-coefficient iteration (MLCC paper steps 1-11) ...")
        ol = open_loop_mlcc(config.plant_params(), config.trajectory(), config.accuracy_bound,
                            m_init=config.open_loop_initial_payload,
                            dt=config.control_period)
        summary.update(mlcc_open_loop_kg=ol.mlcc_kg, binding_constraint_open_loop=ol.binding_constraint,
                       open_loop={"converged": ol.converged, "stop_reason": ol.stop_reason,
                                  "iterations": [dict(zip(("payload_kg", "C_a", "C_p", "C"), it))
                                                 for it in ol.iterations],
                                  "max_deviation_m": ol.final.max_deviation,
                                  "max_torque_ratio": ol.final.max_torque_ratio})
        log(f"open loop: MLCC {ol.mlcc_kg:.4f} kg, binding {ol.binding_constraint}, "
            f"{len(ol.iterations)} iterations")
        store.write(status="running", **summary)

    done = {m: _Row(row) for m, row in store.finished(bag_ok).items()}
    if done:
        log(f"resuming: {len(done)} finished closed-loop trials reused")

    def trial(m: float):
        index = len(store.rows)
        log(f"closed loop: {progress.line(index)}, payload {m:.4f} kg ...")
        started = time.monotonic()
        verdict, bag = closed_loop_trial(m, index)
        progress.ran(time.monotonic() - started)
        row = store.add_trial(verdict, bag)
        log(f"  {verdict.summary()}")
        return _Row(row)

    result = search_max_payload(trial, config.payload_min, config.payload_max,
                                coarse_points=config.coarse_points, tol=config.tolerance, done=done)
    binding = _closed_loop_binding(result)
    summary.update(mlcc_closed_loop_kg=result.mlcc_kg, binding_constraint_closed_loop=binding,
                   closed_loop={"status": result.status, "monotonic": result.monotonic,
                                "pattern": result.pattern, "sweep_payloads_kg": result.sweep_payloads,
                                "bracket_kg": list(result.bracket), "n_trials": len(store.rows),
                                "saturated_at_mlcc": _saturated_at(store.rows, result.mlcc_kg)})
    if not result.monotonic:
        log("WARNING: pass/fail is not monotonic in the payload: " +
            ", ".join(f"{m:.3f}:{'pass' if r.passed else 'fail'}" for m, r in sorted(result.trials)))
    store.write(status="complete", **summary)
    log(f"closed loop: MLCC {result.mlcc_kg} kg ({result.status}), {len(store.rows)} trials")
    return store.document


class _Progress:
    """"trial N of ~M, elapsed …, ETA …": M is the sweep's points plus the bisection steps its
    bracket needs (fewer when the sweep ends the search; never fewer than N); elapsed counts
    from the search's start; the ETA is the mean wall time of the trials run so far in this
    process times the trials left."""

    def __init__(self, expected: int):
        self.expected, self.start = expected, time.monotonic()
        self.runs, self.trial_time = 0, 0.0

    def ran(self, seconds: float) -> None:
        self.runs += 1
        self.trial_time += seconds

    def line(self, index: int) -> str:
        total = max(self.expected, index + 1)
        elapsed = time.monotonic() - self.start
        eta = _clock(self.trial_time / self.runs * (total - index)) if self.runs else "unknown"
        return f"trial {index + 1} of ~{total}, elapsed {_clock(elapsed)}, ETA {eta}"


def _clock(seconds: float) -> str:
    """``h:mm:ss`` of a duration in seconds."""
    minutes, sec = divmod(int(round(seconds)), 60)
    return f"{minutes // 60}:{minutes % 60:02d}:{sec:02d}"


def _closed_loop_binding(result) -> Optional[str]:
    """What stops the closed loop: the first failing trial above the MLCC fails the accuracy
    bound; it is 'actuator' when its torques saturated (the controller ran out of motor),
    'accuracy' when the tip left the bound with torque to spare, None if nothing failed."""
    fails = sorted((m, r) for m, r in result.trials if not r.passed)
    if result.mlcc_kg is None or not fails:
        return None
    return "actuator" if (fails[0][1].row["saturation_time_s"] or 0.0) > 0 else "accuracy"


def _saturated_at(rows, mlcc):
    match = [r for r in rows if mlcc is not None and abs(r["payload_kg"] - mlcc) < 1e-12]
    return bool((match[0]["saturation_time_s"] or 0.0) > 0) if match else None
