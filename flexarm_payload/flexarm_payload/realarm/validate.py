"""Validation of an arm model against a rig recording: the rig's closed loop rebuilt around the plant.

Per 2 ms sample k (the rig's step): the plant's sensors at its state (encoder hub angles,
base-gauge readings) -> the rig's chain and LQR law
(:class:`~flexarm_control.state_feedback.StateFeedbackChain`, the run's feedback ``fsf`` /
``psf``) with the logged references -> the current command, held over the period by the
plant (:class:`~flexarm_sim.simulator.Simulator`, the arm file's current-driven motors).
Initial state at rest at the recording's first hub angles.

:func:`simulate_recording` returns the simulated signals, :func:`compare` the metrics
(RMS errors, ring-down frequency and damping measured vs simulated, the model's locked-joint
frequencies, the issue's targets pass/fail); :func:`validate` does both and writes
``validation.json`` and plots; :func:`main` is ``flexarm-validate``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from flexarm_control.state_feedback import FEEDBACKS

from . import ringdown
from .convert import read_recording
from .export import Recording, RecordingError

#: issue 11's targets
TARGETS = {"mode1_frequency_rel": 0.05, "mode2_frequency_rel": 0.10, "hub_rms_deg": 0.5,
           "deflection_rms_percent": 30.0, "current_rms_a": 0.05}


class SimulatedRun(NamedTuple):
    """The simulated counterparts of a recording's signals, on its time grid ``t``."""

    t: np.ndarray
    hub_angle: np.ndarray      # (N, n) rad, what the encoders read
    deflection: np.ndarray     # (N, n) rad, the chain's deflection signals
    current: np.ndarray        # (N, n) A, the commanded (= delivered) currents
    tip_deflection: np.ndarray  # (N, n) rad, the plant's true w_i(L_i)/L_i


def _plant(arm_params, dt, substeps):
    from flexarm_sim import FlexibleArm
    from flexarm_sim.simulator import Simulator
    arm = FlexibleArm(arm_params)
    kwargs = {} if substeps is None else {"substeps": int(substeps)}
    return arm, Simulator(arm, dt, **kwargs)


def _tip_angles(arm) -> np.ndarray:
    """(n_joints, n_dof): w_i(L_i)/L_i per unit q (the tip deflection angles are linear in q)."""
    out = np.zeros((arm.n_joints, arm.n_dof))
    for k in range(arm.n_joints, arm.n_dof):
        e = np.zeros(arm.n_dof)
        e[k] = 1.0
        for i, link in enumerate(arm.params.links):
            out[i, k] = float(np.ravel(arm.deflection(e, i, link.length))[0]) / link.length
    return out


def rig_controller(arm, recording: Recording, feedback: str = "fsf", **settings):
    """The ``state_feedback`` controller of the rig for ``arm`` (a FlexibleArm), following the
    recording's logged references (a waypoint table through them); ``settings``: further
    ``state_feedback.*`` controller settings (dots as ``__``)."""
    from flexarm_control.settings import state_feedback_controller, with_defaults
    values = with_defaults({"control_mode": "state_feedback", "control_period": recording.dt,
                            "state_feedback.feedback": feedback,
                            **{k.replace("__", "."): v for k, v in settings.items()}})
    from flexarm_control.trajectories.waypoints import WaypointTrajectory
    traj = WaypointTrajectory(recording.t - recording.t[0], recording.hub_reference)
    return state_feedback_controller(values, arm, traj, traj.duration)


def simulate_recording(arm_params, recording: Recording, feedback: str = "fsf", *,
                       substeps=None, torque_per_amp=None, **settings) -> SimulatedRun:
    """The rig's closed loop around ``arm_params`` driven by ``recording``'s references.

    ``torque_per_amp`` (one per joint): for an arm whose motors take torque commands, the
    plant is sent ``torque_per_amp * current``; None: the current itself (``command: current``).
    ``settings``: ``state_feedback.*`` controller settings (see :func:`rig_controller`).
    """
    from flexarm_control.state_feedback import stage_gauges
    from flexarm_sim.sensors import SensorMap
    arm, sim = _plant(arm_params, recording.dt, substeps)
    if arm_params.sensors is None:
        raise ValueError(f"arm {arm_params.name!r} has no sensors: section (encoders and a base gauge per link)")
    controller = rig_controller(arm, recording, feedback, **settings)
    sensors, rows = SensorMap(arm), stage_gauges(arm_params)
    n, N = arm.n_joints, recording.t.size
    sim.reset(recording.hub_angle[0])
    hub = np.empty((N, n))
    defl, cur, tip = np.empty_like(hub), np.empty_like(hub), np.empty_like(hub)
    tip_map = _tip_angles(arm)
    t0 = recording.t[0]
    for k in range(N):
        q = sim.q
        hub[k], _, readings = sensors.read(q, sim.qd)
        tip[k] = tip_map @ q
        controller.step(recording.t[k] - t0, hub[k], None, None, gauges=readings[rows])
        out = controller.last_output
        defl[k], cur[k] = out.x[:, 1], out.current
        if k + 1 < N:
            sim.step(out.current if torque_per_amp is None else np.asarray(torque_per_amp) * out.current)
    return SimulatedRun(recording.t.copy(), hub, defl, cur, tip)


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(math.sqrt(np.mean(a * a))) if a.size else float("nan")


def _rel(sim, meas) -> float:
    return float(abs(sim - meas) / abs(meas)) if meas else float("nan")


def compare(arm_params, recording: Recording, run: SimulatedRun) -> dict:
    """The metrics of a simulated run against its recording (see the module docstring)."""
    from flexarm_sim import FlexibleArm
    n = run.hub_angle.shape[1]
    stages = []
    for i in range(n):
        meas_cur = recording.current_on_grid(i, "measured")
        cmd_cur = recording.current_on_grid(i, "reference")
        rms_defl = _rms(recording.deflection[:, i])
        stages.append({
            "stage": i + 1,
            "hub_rms_error_deg": math.degrees(_rms(run.hub_angle[:, i] - recording.hub_angle[:, i])),
            # NaN where the measured signal is zero throughout (e.g. a slice inside the bias-removal time)
            "deflection_rms_error_percent": (100.0 * _rms(run.deflection[:, i] - recording.deflection[:, i]) / rms_defl
                                             if rms_defl > 0.0 else float("nan")),
            "deflection_rms_measured_deg": math.degrees(rms_defl),
            "current_rms_error_a": _rms(run.current[:, i] - meas_cur),
            "current_rms_error_vs_command_a": _rms(run.current[:, i] - cmd_cur),
        })
    fits_m = ringdown.analyse(recording.t, recording.hub_reference, recording.deflection)
    fits_s = ringdown.analyse(run.t, recording.hub_reference, run.deflection)
    modes = []
    for link in range(n):
        for mode in range(len(ringdown.MODE_BANDS)):
            m, s = ringdown.summary(fits_m[link], mode), ringdown.summary(fits_s[link], mode)
            modes.append({"link": link + 1, "mode": mode + 1, "measured": m, "simulated": s,
                          "frequency_rel_error": _rel(s.get("frequency_hz", float("nan")),
                                                      m.get("frequency_hz", 0.0))})
    locked = FlexibleArm(arm_params).natural_frequencies() / (2 * math.pi)
    targets = _targets(stages, modes)
    return {"arm": arm_params.name, "run": recording.source, "prefix": recording.prefix,
            "duration_s": float(recording.t[-1] - recording.t[0]), "stages": stages, "ringdown": modes,
            "locked_joint_frequencies_hz": [float(f) for f in np.sort(locked)], "targets": targets,
            "all_targets_met": all(t["pass"] for t in targets)}


def _mode(modes, link, mode):
    return next(m for m in modes if m["link"] == link and m["mode"] == mode)


def target_modes(n_links: int) -> tuple:
    """The (link, mode, TARGETS key) of the ring-down targets: mode 1 from link 1's deflection,
    mode 2 from the last (at most the second) link's."""
    return ((1, 1, "mode1_frequency_rel"), (min(2, n_links), 2, "mode2_frequency_rel"))


def _targets(stages, modes) -> list:
    """The issue's targets (ring-down modes of :func:`target_modes`, RMS errors per stage)."""
    out = []
    for link, mode, key in target_modes(len(stages)):
        name = f"mode {mode} ring-down frequency"
        err = _mode(modes, link, mode)["frequency_rel_error"]
        out.append({"target": f"{name} (link {link}) within {100 * TARGETS[key]:.0f} %", "value": err,
                    "limit": TARGETS[key], "pass": bool(err <= TARGETS[key])})
    for s in stages:
        for label, key, tkey in (("RMS hub-angle error (deg)", "hub_rms_error_deg", "hub_rms_deg"),
                                 ("RMS deflection-signal error (% of its RMS)", "deflection_rms_error_percent",
                                  "deflection_rms_percent"),
                                 ("RMS current error vs measured (A)", "current_rms_error_a", "current_rms_a")):
            v = s[key]
            out.append({"target": f"stage {s['stage']}: {label} <= {TARGETS[tkey]}", "value": v,
                        "limit": TARGETS[tkey], "pass": bool(v <= TARGETS[tkey])})
    return out


def plot(recording: Recording, run: SimulatedRun, out_dir: Path) -> list:
    """One figure per stage (hub angle, deflection signal, current: measured vs simulated)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    paths = []
    for i in range(run.hub_angle.shape[1]):
        fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
        ax[0].plot(recording.t, np.degrees(recording.hub_reference[:, i]), "k-.", lw=0.8, label="reference")
        ax[0].plot(recording.t, np.degrees(recording.hub_angle[:, i]), "r-", lw=1, label="measured")
        ax[0].plot(run.t, np.degrees(run.hub_angle[:, i]), "b-", lw=1, label="simulated")
        ax[0].set_ylabel(f"θ{i + 1}1 (deg)")
        ax[1].plot(recording.t, np.degrees(recording.deflection[:, i]), "r-", lw=1, label="measured")
        ax[1].plot(run.t, np.degrees(run.deflection[:, i]), "b-", lw=1, label="simulated")
        ax[1].set_ylabel(f"θ{i + 1}2 (deg)")
        ch = recording.currents[i]
        ax[2].plot(ch.t, ch.measured, "r-", lw=0.8, label="measured")
        ax[2].plot(run.t, run.current[:, i], "b-", lw=1, label="simulated command")
        ax[2].set_ylabel(f"I_m{i + 1} (A)")
        ax[2].set_xlabel("time (s)")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(loc="upper right", fontsize=7)
        fig.suptitle(f"{recording.prefix or 'run'}: stage {i + 1}, measured vs simulated")
        fig.tight_layout()
        path = out_dir / f"stage{i + 1}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path.name)
    return paths


def validate(arm_params, recording: Recording, feedback: str, out_dir, *, substeps=None) -> dict:
    """Simulate, compare, write ``validation.json`` and the plots into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    run = simulate_recording(arm_params, recording, feedback, substeps=substeps)
    if not np.all(np.isfinite(run.hub_angle)):
        raise RuntimeError("the simulated loop diverged (non-finite hub angles)")
    result = {"feedback": feedback, **compare(arm_params, recording, run)}
    result["plots"] = plot(recording, run, out_dir)
    (out_dir / "validation.json").write_text(json.dumps(result, indent=2, allow_nan=True))
    return result


def table(result: dict) -> str:
    """The result as a short text table (what the CLI prints)."""
    lines = [f"{result['arm']} on {result['prefix']} ({result['feedback']}, {result['duration_s']:.2f} s)"]
    for s in result["stages"]:
        lines.append(f"  stage {s['stage']}: hub {s['hub_rms_error_deg']:.3f} deg, deflection "
                     f"{s['deflection_rms_error_percent']:.1f} %, current {s['current_rms_error_a']:.4f} A "
                     f"(vs command {s['current_rms_error_vs_command_a']:.4f} A)")
    for m in result["ringdown"]:
        me, si = m["measured"], m["simulated"]
        lines.append(f"  link {m['link']} mode {m['mode']}: measured {me.get('frequency_hz', float('nan')):.3f} Hz "
                     f"ζ {me.get('damping', float('nan')):.3f}, simulated {si.get('frequency_hz', float('nan')):.3f} "
                     f"Hz ζ {si.get('damping', float('nan')):.3f}")
    lines.append("  locked-joint frequencies (Hz): " + ", ".join(f"{f:.3f}" for f in
                                                               result["locked_joint_frequencies_hz"]))
    for t in result["targets"]:
        lines.append(f"  [{'pass' if t['pass'] else 'FAIL'}] {t['target']}: {t['value']:.4g}")
    return "\n".join(lines)


def main(argv=None) -> int:
    """``flexarm-validate --arm ARM --run RUN [--feedback fsf|psf] --out DIR [--duration S]``."""
    from flexarm_sim import ArmParams
    from flexarm_sim.params import ParameterError
    ap = argparse.ArgumentParser(prog="flexarm-validate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--arm", required=True, help="arm file or built-in arm name (e.g. quanser_2dsfl)")
    ap.add_argument("--run", required=True, help="a bag (flexarm-rig-to-bag) or an export folder")
    ap.add_argument("--feedback", choices=FEEDBACKS, default=None,
                    help="the rig's controller of the run (default: the run's prefix); selects the "
                         "recording of an export folder holding both")
    ap.add_argument("--out", required=True, help="output folder (validation.json, stage*.png)")
    ap.add_argument("--duration", type=float, default=None, help="validate only the first S seconds")
    ap.add_argument("--substeps", type=int, default=None, help="RK4 steps per 2 ms (default: the plant's)")
    args = ap.parse_args(argv)
    try:
        params = ArmParams.from_yaml(args.arm)
        rec = read_recording(args.run, args.feedback)
        feedback = args.feedback or (rec.prefix if rec.prefix in FEEDBACKS else None)
        if feedback is None:
            raise RecordingError(args.run, f"prefix {rec.prefix!r} does not say fsf or psf: give --feedback")
        if args.duration is not None:
            if not args.duration > 0.1:
                raise RecordingError(args.run, f"--duration must be > 0.1 s, got {args.duration}")
            rec = rec.sliced(rec.t[0] + args.duration)
        if rec.hub_angle.shape[1] != params.n_joints:
            raise RecordingError(args.run, f"{rec.hub_angle.shape[1]} stages, the arm has {params.n_joints} joints")
        result = validate(params, rec, feedback, args.out, substeps=args.substeps)
    except (RecordingError, ParameterError, ValueError, RuntimeError) as exc:   # RuntimeError: diverged
        print(f"flexarm-validate: {exc}", file=sys.stderr)
        return 2
    print(table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
