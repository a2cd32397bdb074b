"""flexarm-validate on the shipped recordings with the documented arm file (quanser_2dsfl)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from flexarm_payload.realarm import convert, validate
from flexarm_payload.realarm.export import read_export

FACTORY = Path("/work/shared/realarm/quanser_2dsfl/factory")
for _parent in Path(__file__).resolve().parents:
    if (_parent / "shared" / "realarm" / "quanser_2dsfl" / "factory").is_dir():
        FACTORY = _parent / "shared" / "realarm" / "quanser_2dsfl" / "factory"
        break
pytestmark = pytest.mark.skipif(not FACTORY.is_dir(), reason="the rig's recordings are not here")
SLICE = "4.0"   # s: two windows of constant references


def _finite(result):
    for s in result["stages"]:
        for key in ("hub_rms_error_deg", "deflection_rms_error_percent", "current_rms_error_a"):
            assert math.isfinite(s[key]), key
    for m in result["ringdown"]:   # frequency and damping, measured and simulated (issue 11 item 6)
        for side in ("measured", "simulated"):
            assert math.isfinite(m[side]["frequency_hz"]) and math.isfinite(m[side]["damping"]), (m, side)
    assert all(math.isfinite(f) and f > 0 for f in result["locked_joint_frequencies_hz"])
    assert {t["pass"] for t in result["targets"]} <= {True, False}


@pytest.mark.parametrize("feedback", ["fsf", "psf"])
def test_validation_on_the_shipped_recordings(tmp_path, feedback, capsys):
    out = tmp_path / feedback
    assert validate.main(["--arm", "quanser_2dsfl", "--run", str(FACTORY), "--feedback", feedback,
                          "--out", str(out), "--duration", SLICE]) == 0
    result = json.loads((out / "validation.json").read_text())
    assert result["feedback"] == feedback and result["prefix"] == feedback
    assert result["duration_s"] == pytest.approx(float(SLICE), abs=0.003)
    _finite(result)
    assert (out / "stage1.png").is_file() and (out / "stage2.png").is_file()
    assert "locked-joint frequencies" in capsys.readouterr().out


def test_a_bag_is_a_run(tmp_path):
    """The same validation from the export folder and from its bag."""
    rec = read_export(FACTORY, "psf").sliced(2.5)
    bag = convert.write_recording_bag(rec, tmp_path / "psf")
    assert validate.main(["--arm", "quanser_2dsfl", "--run", str(bag), "--out", str(tmp_path / "bag")]) == 0
    assert validate.main(["--arm", "quanser_2dsfl", "--run", str(FACTORY), "--feedback", "psf", "--duration", "2.5",
                          "--out", str(tmp_path / "folder")]) == 0
    from_bag, from_folder = (json.loads((tmp_path / d / "validation.json").read_text()) for d in ("bag", "folder"))
    assert from_bag["feedback"] == "psf"
    for a, b in zip(from_bag["stages"], from_folder["stages"]):   # times differ by rounding to ns only
        assert a == pytest.approx(b, rel=1e-6)
    for a, b in zip(from_bag["ringdown"], from_folder["ringdown"]):   # a weak component's fit is sensitive
        for side in ("measured", "simulated"):
            assert a[side]["frequency_hz"] == pytest.approx(b[side]["frequency_hz"], rel=1e-3)


def validate_params():
    from flexarm_sim import ArmParams
    return ArmParams.from_yaml("quanser_2dsfl")


@pytest.mark.parametrize("args, reason", [
    (["--run", "/nonexistent/run"], "no such bag"),
    (["--run", str(FACTORY)], "mixed prefixes"),
    (["--arm", "no_such_arm", "--run", str(FACTORY), "--feedback", "fsf"], "no built-in arm"),
    (["--run", str(FACTORY), "--feedback", "fsf", "--duration", "0"], "--duration"),
])
def test_bad_input_exits_2_with_a_reason(tmp_path, capsys, args, reason):
    argv = ["--arm", "quanser_2dsfl", "--out", str(tmp_path)] + args
    assert validate.main(argv) == 2
    assert reason in capsys.readouterr().err


def test_the_simulated_loop_follows_the_reference():
    """A sanity check of the rebuilt loop: the simulated hubs reach the references' plateaus."""
    rec = read_export(FACTORY, "fsf").sliced(2.5)
    run = validate.simulate_recording(validate_params(), rec, "fsf")
    k = int(round(2.4 / rec.dt))
    assert np.all(np.abs(run.hub_angle[k] - rec.hub_reference[k]) < math.radians(2.0))


def test_the_rig_controllers_reference_is_the_waypoint_spline():
    # the rig's controller samples its reference once on the control grid (SampledReference): the
    # spline's values at the samples (the recording's times are k dt to 2e-14 s), the spline itself
    # between them
    from flexarm_control.trajectories.waypoints import WaypointTrajectory
    from flexarm_sim import ArmParams, FlexibleArm
    rec = convert.read_recording(FACTORY, "psf")
    rec = rec.sliced(rec.t[0] + 3.0)
    times = rec.t - rec.t[0]
    spline = WaypointTrajectory(times, rec.hub_reference)
    controller = validate.rig_controller(FlexibleArm(ArmParams.from_yaml("quanser_2dsfl")), rec, "psf")
    for t in (times[0], times[1], times[700], times[-1]):
        for a, b in zip(controller.reference(float(t)), spline.sample(float(t))):
            np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-12)
    for t in (0.5 * (times[3] + times[4]), times[-1] + 1.0):
        for a, b in zip(controller.reference(float(t)), spline.sample(float(t))):
            np.testing.assert_array_equal(a, b)
    assert controller.reference.index(float(times[700])) == 700


def test_a_slice_with_a_zero_deflection_signal_and_a_diverged_loop(tmp_path, capsys, monkeypatch):
    # psf's first second: stage 1's measured deflection signal is still 0 (the rig's bias removal),
    # so its relative error is undefined: NaN, and that target fails (no ZeroDivisionError)
    assert validate.main(["--arm", "quanser_2dsfl", "--run", str(FACTORY), "--feedback", "psf",
                          "--duration", "1.0", "--out", str(tmp_path / "zero")]) == 0
    result = json.loads((tmp_path / "zero" / "validation.json").read_text())
    assert math.isnan(result["stages"][0]["deflection_rms_error_percent"])
    assert math.isfinite(result["stages"][1]["deflection_rms_error_percent"])
    stage1 = next(t for t in result["targets"] if t["target"].startswith("stage 1: RMS deflection"))
    assert stage1["pass"] is False
    # a loop that diverges is reported in one line, exit status 2
    real = validate.simulate_recording

    def diverged(*args, **kwargs):
        run = real(*args, **kwargs)
        return run._replace(hub_angle=np.full_like(run.hub_angle, np.nan))

    monkeypatch.setattr(validate, "simulate_recording", diverged)
    capsys.readouterr()
    assert validate.main(["--arm", "quanser_2dsfl", "--run", str(FACTORY), "--feedback", "psf",
                          "--duration", "0.5", "--out", str(tmp_path / "nan")]) == 2
    err = capsys.readouterr().err
    assert "diverged" in err and "Traceback" not in err


DOCS = Path(__file__).resolve().parents[1] / "docs" / "real_arm"
#: docs/real_arm.md's validation of the shipped identified arm files on the other whole recording:
#: per stage (hub-angle deg, deflection-signal % of its RMS, current A), the targeted ring-downs (Hz)
#: and which of the eight targets pass (validate's order: mode 1, mode 2, then per stage hub, deflection, current)
SHIPPED = {
    "fsf": ("psf", [(0.1244, 40.52, 0.04718), (0.1527, 51.06, 0.04327)], (1.7879, 4.8535),
            [True, False, True, False, True, True, False, True]),
    "psf": ("fsf", [(0.2312, 31.91, 0.04905), (0.4424, 35.24, 0.09356)], (1.8417, 5.1810),
            [True, True, True, False, True, True, False, False]),
}


@pytest.mark.parametrize("identified_on", sorted(SHIPPED))
def test_the_shipped_identified_arms_give_the_notes_validation(identified_on):
    """The identified arm files in docs/real_arm/ load as arm files and, validated on the other
    whole recording, reproduce the note's table (so the note cannot drift from the code)."""
    from flexarm_sim import ArmParams
    other, stages, ringdowns, passes = SHIPPED[identified_on]
    params = ArmParams.from_yaml(DOCS / f"quanser_2dsfl_identified_{identified_on}.yaml")
    rec = read_export(FACTORY, other)
    result = validate.compare(params, rec, validate.simulate_recording(params, rec, other))
    for got, want in zip(result["stages"], stages):
        assert (got["hub_rms_error_deg"], got["deflection_rms_error_percent"], got["current_rms_error_a"]) == \
            pytest.approx(want, rel=2e-3)
    modes = {(m["link"], m["mode"]): m["simulated"]["frequency_hz"] for m in result["ringdown"]}
    assert (modes[(1, 1)], modes[(2, 2)]) == pytest.approx(ringdowns, rel=2e-3)
    assert [t["pass"] for t in result["targets"]] == passes
