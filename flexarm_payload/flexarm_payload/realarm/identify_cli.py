"""``flexarm-identify``: fit an arm file's uncertain parameters to one recording of the rig.

``flexarm-identify --arm ARM --run RUN [--feedback fsf|psf] [--validate RUN2] --out DIR
[--params a,b,...]`` simulates RUN's closed loop (the rig's chain and LQR around the plant, the
validation's own simulation, :mod:`.validate`) for trial parameter sets, fits them by least
squares (:mod:`.identify`), writes the identified arm file and ``identify.json``, and with
``--validate`` runs the validation on RUN2 with the arm file's and the identified parameters
(``validation_documented/``, ``validation_identified/``). Exit status 2 with one line for bad input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from flexarm_sim.params import ArmParams, ParameterError, resolve_arm_file

from . import identify as ident
from .identified_arm import write_identified_arm
from .identify_report import comparison_figure, fit_summary, parameter_table, validation_table

#: residual scales "target": the issue's validation targets (hub angle 0.5 deg, current 0.05 A,
#: deflection signal 30 % of its RMS), so that a signal at its target contributes 1/2 to the cost
TARGET_SCALES = {"hub": math.radians(0.5), "current": 0.05, "deflection_fraction": 0.30}
SCALES = ("target", "rms")


class Refused(ValueError):
    """Bad command-line input (exit status 2)."""


def measured_signals(recording) -> dict:
    """The recording's fitted signals: hub angles, deflection signals, measured currents (NaN where
    a current file does not cover the run)."""
    out = {}
    for i in range(recording.hub_angle.shape[1]):
        out[f"hub{i + 1}"] = recording.hub_angle[:, i]
        out[f"deflection{i + 1}"] = recording.deflection[:, i]
        out[f"current{i + 1}"] = recording.current_on_grid(i, "measured")
    return out


def simulated_signals(run) -> dict:
    """The same signals from a :class:`~.validate.SimulatedRun` (the simulated current is the command)."""
    out = {}
    for i in range(run.hub_angle.shape[1]):
        out[f"hub{i + 1}"] = run.hub_angle[:, i]
        out[f"deflection{i + 1}"] = run.deflection[:, i]
        out[f"current{i + 1}"] = run.current[:, i]
    return out


def load_run(run, feedback=None, prefer=None):
    """(recording, feedback) of ``run`` (an export folder or a bag). ``feedback`` selects the
    recording of a folder holding several; without it the folder's only prefix, else ``prefer``."""
    from .convert import read_recording
    from .export import export_prefixes

    path = Path(run)
    if feedback is None and path.is_dir() and prefer is not None and len(export_prefixes(path)) > 1:
        feedback = prefer
    recording = read_recording(path, feedback)
    feedback = feedback or recording.prefix
    if feedback not in ("fsf", "psf"):
        raise Refused(f"{run}: prefix {recording.prefix!r} does not say fsf or psf: give the feedback")
    return recording, feedback


def signal_scales(measured: dict, kind: str) -> dict:
    """Per-signal scales: the issue's targets (``target``) or each signal's RMS (``rms``)."""
    if kind == "rms":
        return {}
    out = {}
    for name, values in measured.items():
        if name.startswith("hub"):
            out[name] = TARGET_SCALES["hub"]
        elif name.startswith("current"):
            out[name] = TARGET_SCALES["current"]
        else:
            finite = values[np.isfinite(values)]
            out[name] = TARGET_SCALES["deflection_fraction"] * float(np.sqrt(np.mean(finite ** 2)))
    return out


RINGDOWN = ("none", "frequency", "frequency,damping")
#: floor of a ring-down damping feature's scale (its spread between windows can be ~0)
DAMPING_SCALE_FLOOR = 0.005


def ringdown_features(t, references, deflection, n_links: int) -> dict:
    """The ring-down frequencies (Hz) and damping ratios of the modes the validation's targets name
    (:func:`.validate.target_modes`), as medians over the windows of constant references:
    ``ringdown_link<l>_mode<m>_hz`` / ``_damping`` -> value (NaN where no window was found)."""
    from . import ringdown
    from .validate import target_modes
    modes = target_modes(n_links)
    fits = ringdown.analyse(t, references, np.asarray(deflection)[:, sorted({l - 1 for l, _, _ in modes})])
    column = {l: k for k, l in enumerate(sorted({l for l, _, _ in modes}))}
    out = {}
    for link, mode, key in modes:
        summary = ringdown.summary(fits[column[link]], mode - 1)
        out[f"ringdown_link{link}_mode{mode}_hz"] = summary.get("frequency_hz", float("nan"))
        out[f"ringdown_link{link}_mode{mode}_damping"] = summary.get("damping", float("nan"))
        out[f"ringdown_link{link}_mode{mode}_damping_spread"] = summary.get("damping_spread", float("nan"))
    return out


def feature_targets(measured: dict, kind: str) -> dict:
    """(value, scale) per fitted feature: a frequency's scale is its target's tolerance
    (validate.TARGETS) times the measured value; a damping ratio's the spread of the measured one
    between windows (at least DAMPING_SCALE_FLOOR). Features the recording lacks are left out."""
    from .validate import TARGETS
    out = {}
    if kind == "none":
        return out
    for name, value in measured.items():
        if not math.isfinite(value) or name.endswith("_spread"):
            continue
        if name.endswith("_hz"):
            key = "mode1_frequency_rel" if "_mode1_" in name else "mode2_frequency_rel"
            out[name] = (value, TARGETS[key] * value)
        elif name.endswith("_damping") and "damping" in kind:
            spread = measured.get(name + "_spread", float("nan"))
            out[name] = (value, max(spread if math.isfinite(spread) else 0.0, DAMPING_SCALE_FLOOR))
    return out


def parse_start(text, parameters) -> dict:
    """``--start name=value,...`` -> {name: value}, each a fitted parameter inside its bounds."""
    out = {}
    if not text:
        return out
    known = {p.name: p for p in parameters}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in known:
            raise Refused(f"--start: {item!r} is not <fitted parameter>=<value> (fitted: {sorted(known)})")
        try:
            x = float(value)
        except ValueError:
            raise Refused(f"--start: {item!r}: {value!r} is not a number") from None
        p = known[name]
        if not (p.lower <= x <= p.upper):
            raise Refused(f"--start: {name}={x:g} is outside its bounds [{p.lower:g}, {p.upper:g}]")
        out[name] = x
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexarm-identify", description=__doc__.splitlines()[0])
    p.add_argument("--arm", required=True, help="arm file (path or built-in name), e.g. quanser_2dsfl")
    p.add_argument("--run", required=True, help="recording to fit: a bag or a folder in the rig's export layout")
    p.add_argument("--feedback", choices=("fsf", "psf"), help="the run's controller (and export prefix)")
    p.add_argument("--validate", metavar="RUN2", help="recording to validate the identified arm on")
    p.add_argument("--validate-feedback", choices=("fsf", "psf"),
                   help="RUN2's controller (default: RUN2's only prefix, else the other one than --feedback)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--params", help="comma-separated parameters to fit (default: the table's defaults); "
                                    "'list' prints the identifiable parameters of the arm")
    p.add_argument("--scales", choices=SCALES, default="target", help="residual scale per signal (default target)")
    p.add_argument("--stride", type=int, default=1, help="fit every n-th sample of the residual (default 1)")
    p.add_argument("--t-end", type=float, help="fit the first T seconds of the run only")
    p.add_argument("--diff-step", type=float, default=1e-2,
                   help="relative finite-difference step of the Jacobian (default 1e-2: a step in EI "
                        "must move the hub angles by more than the encoders' resolution)")
    p.add_argument("--ringdown", choices=RINGDOWN, default="frequency",
                   help="ring-down features added to the residual (default frequency: the frequencies of "
                        "the modes the validation's targets name, each scaled by its target's tolerance)")
    p.add_argument("--start", help="start values of fitted parameters, name=value,... (default: the arm file's)")
    p.add_argument("--max-nfev", type=int, default=10,
                   help="most iterations of the fit (default 10); each also simulates once per fitted "
                        "parameter for the finite-difference Jacobian")
    return p


def _check_args(args) -> None:
    if args.stride < 1:
        raise Refused(f"--stride must be >= 1, got {args.stride}")
    if not (math.isfinite(args.diff_step) and 0.0 < args.diff_step < 1.0):
        raise Refused(f"--diff-step must be in (0, 1), got {args.diff_step}")
    if args.max_nfev < 1:
        raise Refused(f"--max-nfev must be >= 1, got {args.max_nfev}")
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0.0):
        raise Refused(f"--t-end must be a number > 0, got {args.t_end}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise Refused(f"--out {out} exists and is not a folder")


def _other(feedback):
    return {"fsf": "psf", "psf": "fsf"}.get(feedback)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except (Refused, ParameterError, ident.IdentificationError) as exc:
        print(f"flexarm-identify: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # RecordingError and the validation's refusals are ValueErrors
        print(f"flexarm-identify: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    _check_args(args)
    arm_file = resolve_arm_file(args.arm)
    arm = ArmParams.from_yaml(arm_file)
    if args.params == "list":
        for p in ident.parameters_of(arm):
            print(f"{p.name:14s} {'on ' if p.default else 'off'} [{p.lower:g}, {p.upper:g}]  {p.description}")
        return 0
    names = None if args.params is None else [n.strip() for n in args.params.split(",") if n.strip()]
    parameters = ident.select(arm, names)
    from . import validate as rigval  # the rig's closed loop (imports the controller's chain)

    recording, feedback = load_run(args.run, args.feedback)
    validation_run = None
    if args.validate:
        validation_run = load_run(args.validate, args.validate_feedback, prefer=_other(feedback))
    for rec, where in ((recording, args.run), (validation_run[0] if validation_run else None, args.validate)):
        if rec is not None and rec.hub_angle.shape[1] != arm.n_joints:
            raise Refused(f"{where}: {rec.hub_angle.shape[1]} stages, the arm has {arm.n_joints} joints")
    if args.t_end is not None:
        if args.t_end >= recording.t[-1] - recording.t[0]:
            raise Refused(f"--t-end {args.t_end} s is not inside the run "
                          f"({recording.t[-1] - recording.t[0]:.3f} s long)")
        recording = recording.sliced(recording.t[0] + args.t_end)
    start_values = parse_start(args.start, parameters)
    measured = measured_signals(recording)
    features = feature_targets(ringdown_features(recording.t, recording.hub_reference, recording.deflection,
                                                 arm.n_joints), args.ringdown)
    target = ident.Target.from_signals(measured, signal_scales(measured, args.scales), args.stride, features)

    def simulate(params: ArmParams) -> dict:
        run = rigval.simulate_recording(params, recording, feedback)
        out = simulated_signals(run)
        if features:
            out.update(ringdown_features(run.t, recording.hub_reference, run.deflection, arm.n_joints))
        return out

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    simulate(arm)
    one_sim = time.perf_counter() - start
    print(f"flexarm-identify: one simulation of {recording.t[-1]:.1f} s takes {one_sim:.2f} s; fitting "
          f"{[p.name for p in parameters]} on {args.run} ({feedback})", flush=True)
    result = ident.identify(arm, simulate, target, parameters, max_nfev=args.max_nfev,
                            diff_step=args.diff_step, verbose=2, start=start_values)
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")
    run_label = f"{Path(args.run).name} ({feedback})"
    arm_out = write_identified_arm(arm_file, out / f"{arm_file.stem}_identified_{feedback}.yaml", result,
                                   run_label, date)
    report = {"arm": str(arm_file), "run": str(args.run), "feedback": feedback, "date": date,
              "identified_arm": arm_out.name, "scales": dict(target.scales), "scale_kind": args.scales,
              "stride": args.stride, "t_end": args.t_end, "diff_step": args.diff_step,
              "ringdown": args.ringdown, "features": {k: list(v) for k, v in target.features.items()},
              "start": start_values,
              "first_simulation_s": one_sim, **result.to_dict()}
    comparison_figure(recording.t, measured, {"arm file": simulate(arm), "identified": simulate(result.arm)},
                      f"fit on {run_label}", out / f"fit_{feedback}.png")
    if validation_run is not None:
        rec2, fb2 = validation_run
        report["validation"] = {"run": str(args.validate), "feedback": fb2}
        sims = {}
        for label, params in (("arm file", arm), ("identified", result.arm)):
            folder = out / f"validation_{label.replace('arm file', 'documented')}"
            summary = rigval.validate(params, rec2, fb2, folder)
            report["validation"][folder.name] = summary
            print(rigval.table(summary), flush=True)
            sims[label] = simulated_signals(rigval.simulate_recording(params, rec2, fb2))
        comparison_figure(rec2.t, measured_signals(rec2), sims,
                          f"validation on {Path(args.validate).name} ({fb2}), identified on {run_label}",
                          out / f"validation_{fb2}.png")
    (out / "identify.json").write_text(json.dumps(report, indent=2, default=_jsonable) + "\n")
    lines = [f"# {arm.name} identified on {run_label}", "", fit_summary(report), "", parameter_table(report)]
    if validation_run is not None:
        lines += ["", validation_table(report)]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    _print_summary(result, out)
    return 0


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _print_summary(result: ident.Identification, out: Path) -> None:
    for p, x, s, b in zip(result.parameters, result.estimate, result.std_error, result.at_bound):
        flag = "  AT BOUND" if b else ""
        print(f"  {p.name:14s} {x:.5g} +- {s:.2g}{flag}")
    print(f"cost {result.cost_before:.4g} -> {result.cost_after:.4g} in {result.nfev} simulations, "
          f"{result.wall_s:.0f} s; results: {out / 'identify.json'}")


if __name__ == "__main__":
    raise SystemExit(main())
