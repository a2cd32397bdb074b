"""flexarm_payload.realarm.identify: least-squares identification of an arm file's parameters.

The synthetic problem is independent of the rig: a small two-link flexible arm with known
parameters is simulated open loop (torque pulses), white noise of known size is added to its hub
angles and base strains, the fit starts from perturbed values and must recover the true ones
within the uncertainty it reports (and that uncertainty must be far smaller than the
perturbation, so a fit that stays near its start fails).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.params import JointParams, LinkParams
from flexarm_sim.simulator import Simulator
from flexarm_payload.realarm import identify as ident
from flexarm_payload.realarm.identified_arm import write_identified_arm

DT = 0.002
STEPS = 1500  # 3 s


def _torques() -> np.ndarray:
    tau = np.zeros((STEPS, 2))
    tau[0:60, 0], tau[60:120, 0] = 1.5, -1.5
    tau[500:540, 1], tau[540:580, 1] = 0.4, -0.4
    tau[900:950, 0], tau[900:950, 1] = -1.0, 0.3
    return tau


TAUS = _torques()


def small_arm(ei=(20.0, 8.0), rho=(1.0, 0.6), zeta=(0.03, 0.05), viscous=(0.3, 0.1)) -> ArmParams:
    links = [LinkParams(0.5, rho[i], ei[i], n_modes=1, mode_shape="clamped_free", modal_damping=zeta[i],
                        thickness=0.002) for i in range(2)]
    joints = [JointParams(50.0, 10.0, mass=m, hub_inertia=0.01, viscous_friction=viscous[i])
              for i, m in enumerate((0.0, 0.5))]
    return ArmParams(links, joints, name="small")


def simulate(params: ArmParams) -> dict:
    arm = FlexibleArm(params)
    sim = Simulator(arm, DT, apply_envelope=False)
    states, _ = sim.run(TAUS)
    q = states[1:, : arm.n_dof]
    out = {"q1": q[:, 0], "q2": q[:, 1]}
    for link in range(2):
        coeff = np.array([arm.strain(np.eye(arm.n_dof)[k], link, 0.0) for k in range(arm.n_dof)]).ravel()
        out[f"strain{link + 1}"] = q @ coeff
    return out


TRUE = {"density": 1.1, "ei_factor1": 1.25, "ei_factor2": 0.8, "damping1": 0.03, "damping2": 0.05,
        "viscous1": 0.3, "viscous2": 0.1}


@pytest.fixture(scope="module")
def synthetic():
    documented = small_arm(zeta=(0.08, 0.01), viscous=(0.6, 0.02))  # what the "arm file" says
    params = ident.select(documented, list(TRUE))
    truth = ident.apply(documented, params, [TRUE[p.name] for p in params])
    clean = simulate(truth)
    rng = np.random.default_rng(7)
    noise = {name: 0.02 * float(np.sqrt(np.mean(v ** 2))) for name, v in clean.items()}
    measured = {name: v + rng.normal(0.0, noise[name], v.size) for name, v in clean.items()}
    target = ident.Target.from_signals(measured)
    result = ident.identify(documented, simulate, target, params)
    return documented, truth, result


def test_synthetic_recovery_within_reported_uncertainty(synthetic):
    documented, truth, result = synthetic
    assert result.cost_after < 0.05 * result.cost_before
    assert not result.at_bound.any()
    for p, x0, x, s in zip(result.parameters, result.initial, result.estimate, result.std_error):
        true = TRUE[p.name]
        assert np.isfinite(s) and s > 0.0, p.name
        assert abs(x - true) < 4.0 * s, (p.name, x, true, s)
        assert s < abs(x0 - true) / 5.0, (p.name, "uncertainty as large as the perturbation", s, x0, true)
    # the identified arm carries the fitted values
    assert result.arm.links[0].flexural_rigidity == pytest.approx(20.0 * result.estimate[1])


def test_synthetic_noise_level_is_the_residual(synthetic):
    # 2 % noise on every signal normalised by its RMS: the RMS error at the optimum is the noise
    _, _, result = synthetic
    for name, rms in result.rms_after.items():
        meas_rms = result.rms_before[name]
        assert rms < meas_rms
    s2 = 2.0 * result.cost_after / (result.n_residuals - len(result.parameters))
    assert np.sqrt(s2 * result.n_residuals / 4) == pytest.approx(0.02, rel=0.1)


def test_identified_arm_file_round_trip(synthetic, tmp_path):
    documented, _, result = synthetic
    src = tmp_path / "small.yaml"
    doc = {"name": "small", "links": [], "joints": []}
    for link in documented.links:
        doc["links"].append({k: {"value": v, "unit": "u", "source": "datasheet"} if isinstance(v, float) else v
                             for k, v in dataclasses.asdict(link).items()})
    for joint in documented.joints:
        doc["joints"].append({k: v for k, v in dataclasses.asdict(joint).items()})
    src.write_text("# a test arm\n" + yaml.safe_dump(doc, sort_keys=False))
    out = write_identified_arm(src, tmp_path / "out" / "small_identified.yaml", result, "synthetic", "2026-12-20")
    text = out.read_text()
    assert text.startswith("# a test arm\n")
    loaded = ArmParams.from_yaml(out)
    assert loaded.links[1].flexural_rigidity == result.arm.links[1].flexural_rigidity
    assert loaded.joints[0].viscous_friction == result.arm.joints[0].viscous_friction
    assert loaded.links[0].linear_density == result.arm.links[0].linear_density
    assert loaded.links[0].length == documented.links[0].length
    data = yaml.safe_load(text)
    rec = data["links"][0]["flexural_rigidity"]
    assert rec["source"] == "identified by flexarm-identify from synthetic on 2026-12-20"
    assert rec["unit"] == "u" and "documented: 20.0 (datasheet)" in rec["note"]
    assert "documented: 0.6" in data["joints"][0]["viscous_friction"]["note"]  # a bare value kept too


def test_table_and_selection():
    arm = small_arm()
    names = [p.name for p in ident.parameters_of(arm)]
    # no tip bodies, (before H2) no Coulomb field: those rows are not offered on this arm
    assert {"density", "ei_factor1", "ei_factor2", "viscous1", "viscous2", "damping1", "damping2"} <= set(names)
    assert not any(n.startswith("tip_inertia") for n in names)
    with pytest.raises(ident.IdentificationError, match="tip_inertia1"):
        ident.select(arm, ["ei_factor1", "tip_inertia1"])
    with pytest.raises(ident.IdentificationError, match="twice"):
        ident.select(arm, ["ei_factor1", "ei_factor1"])
    p = ident.select(arm, ["density", "viscous2"])
    moved = ident.apply(arm, p, [2.0, 0.7])
    assert moved.links[0].linear_density == 2.0 and moved.links[1].linear_density == pytest.approx(1.2)
    assert moved.joints[1].viscous_friction == 0.7 and moved.joints[0].viscous_friction == 0.3
    with pytest.raises(ident.ParameterError):
        ident.apply(arm, p, [1.0, -1.0])


def test_a_parameter_pinned_at_its_bound_is_flagged_without_an_error():
    # the data want viscous1 = -0.5, below its bound 0: the fit stops there, flags it and gives it
    # no standard error; the free parameter keeps its estimate and error
    arm = small_arm()
    params = ident.select(arm, ["viscous1", "viscous2"])
    t = np.linspace(0.0, 1.0, 50)
    noise = 1e-3 * np.sin(37.0 * t)

    def sim(p):
        return {"a": (p.joints[0].viscous_friction + 1.0) * t, "b": p.joints[1].viscous_friction * t}

    target = ident.Target.from_signals({"a": 0.5 * t + noise, "b": 0.7 * t - noise}, {"a": 0.01, "b": 0.01})
    result = ident.identify(arm, sim, target, params, start={"viscous1": 0.2, "viscous2": 0.2})
    assert result.at_bound.tolist() == [True, False]
    assert result.estimate[0] == pytest.approx(0.0, abs=1e-9) and np.isnan(result.std_error[0])
    assert result.estimate[1] == pytest.approx(0.7, abs=1e-3) and 0.0 < result.std_error[1] < np.inf
    row = result.to_dict()["parameters"][0]
    assert row["at_bound"] is True and row["std_error"] is None


def test_covariance_matches_linear_least_squares():
    # for a linear model the formula is the textbook one: compare with numpy's lstsq residual
    rng = np.random.default_rng(1)
    a = rng.normal(size=(200, 3))
    y = a @ [1.0, -2.0, 0.5] + rng.normal(0, 0.1, 200)
    x, res, *_ = np.linalg.lstsq(a, y, rcond=None)
    cov = ident.covariance(a, 0.5 * float(res[0]), np.ones(3, bool))
    expected = res[0] / (200 - 3) * np.linalg.inv(a.T @ a)
    np.testing.assert_allclose(cov, expected, rtol=1e-10)
    partial = ident.covariance(a, 0.5 * float(res[0]), np.array([True, False, True]))
    assert np.isnan(partial[1]).all() and np.isfinite(partial[0, 0])


def test_target_skips_unmeasured_samples():
    meas = {"a": np.array([1.0, np.nan, 3.0, np.nan])}
    target = ident.Target.from_signals(meas)
    assert target.scales["a"] == pytest.approx(np.sqrt(5.0))
    r = target.residual({"a": np.array([2.0, 100.0, 3.0, -5.0])})
    np.testing.assert_allclose(r, [1.0 / (np.sqrt(5.0) * np.sqrt(2)), 0.0])
    with pytest.raises(ident.IdentificationError, match="no finite"):
        ident.Target.from_signals({"b": np.array([np.nan])})
    with pytest.raises(ident.IdentificationError, match="no signal 'a'"):
        target.residual({"b": np.zeros(4)})


# ------------------------------------------------------------------------- CLI refusals
from flexarm_payload.realarm import identify_cli  # noqa: E402


def _cli(capsys, *argv):
    code = identify_cli.main(list(argv))
    return code, capsys.readouterr()


def test_cli_refuses_bad_input(capsys, tmp_path):
    run = str(tmp_path)
    code, out = _cli(capsys, "--arm", "no_such_arm", "--run", run, "--out", str(tmp_path / "o"))
    assert code == 2 and "no built-in arm 'no_such_arm'" in out.err and "Traceback" not in out.err
    code, out = _cli(capsys, "--arm", "mlcc_table1", "--run", run, "--out", str(tmp_path / "o"), "--stride", "0")
    assert code == 2 and "--stride must be >= 1" in out.err
    code, out = _cli(capsys, "--arm", "mlcc_table1", "--run", run, "--out", str(tmp_path / "o"), "--diff-step", "0")
    assert code == 2 and "--diff-step must be in (0, 1)" in out.err
    code, out = _cli(capsys, "--arm", "mlcc_table1", "--run", run, "--out", str(tmp_path / "o"),
                     "--params", "ei_factor1,bogus")
    assert code == 2 and "['bogus'] not identifiable" in out.err
    (tmp_path / "file").write_text("x")
    code, out = _cli(capsys, "--arm", "mlcc_table1", "--run", run, "--out", str(tmp_path / "file"))
    assert code == 2 and "is not a folder" in out.err
    bad = tmp_path / "bad.yaml"
    bad.write_text("links: 3\njoints: []\n")
    code, out = _cli(capsys, "--arm", str(bad), "--run", run, "--out", str(tmp_path / "o"))
    assert code == 2 and str(bad) in out.err and "links must be a list" in out.err
    with pytest.raises(SystemExit) as exc:  # argparse: a missing option
        identify_cli.main(["--arm", "mlcc_table1"])
    assert exc.value.code == 2


def test_cli_lists_parameters(capsys):
    code, out = _cli(capsys, "--arm", "mlcc_table1", "--run", "x", "--out", "y", "--params", "list")
    assert code == 0
    assert "ei_factor2" in out.out and "viscous1" in out.out and "tip_inertia" not in out.out


# ------------------------------------------------------------------------- tip body and Coulomb friction
TRUE_TIP = {"tip_inertia1": 0.012, "coulomb1": 0.15, "coulomb2": 0.04, "ei_factor1": 1.2}


def tip_arm(tip_inertia=0.006, coulomb=(0.0, 0.0)) -> ArmParams:
    from flexarm_sim.params import TipBody
    base = small_arm()
    links = (dataclasses.replace(base.links[0], mode_shape="clamped_loaded",
                                 tip_body=TipBody(mass=0.8, inertia=tip_inertia, offset=0.0)), base.links[1])
    joints = tuple(dataclasses.replace(j, coulomb_friction=c, coulomb_velocity=0.05)
                   for j, c in zip(base.joints, coulomb))
    return dataclasses.replace(base, links=links, joints=joints, name="small_tip")


def test_tip_offset_is_offered_off_by_default_and_moves_the_body():
    documented = tip_arm()
    offered = {p.name: p for p in ident.parameters_of(documented)}
    assert "tip_offset1" in offered and "tip_offset2" not in offered and not offered["tip_offset1"].default
    moved = ident.apply(documented, ident.select(documented, ["tip_offset1"]), [0.03])
    assert moved.links[0].tip_body.offset == 0.03 and moved.links[0].tip_body.mass == 0.8
    x = np.zeros(FlexibleArm(documented).n_dof)
    # the body's mass further out: the joint-1 inertia grows by m ((L + d)² − L²)
    gained = FlexibleArm(moved).mass_matrix(x)[0, 0] - FlexibleArm(documented).mass_matrix(x)[0, 0]
    assert gained == pytest.approx(0.8 * ((0.5 + 0.03) ** 2 - 0.5**2), rel=1e-9)


def test_synthetic_tip_inertia_and_coulomb_recovered():
    documented = tip_arm()
    names = [p.name for p in ident.parameters_of(documented)]
    assert "tip_inertia1" in names and "tip_inertia2" not in names and "coulomb2" in names
    params = ident.select(documented, list(TRUE_TIP))
    truth = ident.apply(documented, params, [TRUE_TIP[p.name] for p in params])
    clean = simulate(truth)
    rng = np.random.default_rng(11)
    measured = {n: v + rng.normal(0.0, 0.02 * float(np.sqrt(np.mean(v ** 2))), v.size) for n, v in clean.items()}
    result = ident.identify(documented, simulate, ident.Target.from_signals(measured), params)
    for p, x0, x, s in zip(result.parameters, result.initial, result.estimate, result.std_error):
        true = TRUE_TIP[p.name]
        assert abs(x - true) < 4.0 * s, (p.name, x, true, s)
        assert s < abs(x0 - true) / 5.0, (p.name, s, x0, true)


def _sensed(params: ArmParams) -> dict:
    """The open-loop run of ``params`` as its sensors read it (encoder angles, gauge readings)."""
    from flexarm_sim.sensors import SensorMap
    arm = FlexibleArm(params)
    states, _ = Simulator(arm, DT, apply_envelope=False).run(TAUS)
    sensors, n = SensorMap(arm), arm.n_dof
    readings = [sensors.read(x[:n], x[n:]) for x in states[1:]]
    angles, strains = np.array([r[0] for r in readings]), np.array([r[2] for r in readings])
    return {"q1": angles[:, 0], "q2": angles[:, 1], "strain1": strains[:, 0], "strain2": strains[:, 1]}


def test_synthetic_gauge_gain_recovered_and_written_to_the_arm_file(tmp_path):
    """A gauge's calibration (``gauge_gain``, off by default) is fitted with the beam it reads, and
    the identified arm file carries it in its sensors section."""
    gauges = [{"link": 1, "position": 0.0, "gain": -1.0}, {"link": 2, "position": 0.05, "gain": -1.0}]
    documented = dataclasses.replace(small_arm(), sensors={"encoders": [{"joint": 1}, {"joint": 2}],
                                                           "strain_gauges": gauges})
    assert not any(p.default for p in ident.parameters_of(documented) if p.name.startswith("gauge_gain"))
    params = ident.select(documented, ["ei_factor2", "gauge_gain2"])
    truth = ident.apply(documented, params, [0.8, 1.9])
    assert truth.sensors.strain_gauges[1].gain == pytest.approx(-1.9) and truth.sensors.strain_gauges[0].gain == -1.0
    clean = _sensed(truth)
    rng = np.random.default_rng(13)
    measured = {n: v + rng.normal(0.0, 0.02 * float(np.sqrt(np.mean(v ** 2))), v.size) for n, v in clean.items()}
    result = ident.identify(documented, _sensed, ident.Target.from_signals(measured), params)
    for p, x0, x, sd, true in zip(result.parameters, result.initial, result.estimate, result.std_error, (0.8, 1.9)):
        assert abs(x - true) < 4.0 * sd, (p.name, x, true, sd)
        assert sd < abs(x0 - true) / 5.0, (p.name, sd, x0, true)
    src = tmp_path / "sensed.yaml"
    doc = {"name": "sensed", "links": [dataclasses.asdict(link) for link in documented.links],
           "joints": [dataclasses.asdict(joint) for joint in documented.joints],
           "sensors": {"encoders": [{"joint": 1}, {"joint": 2}], "strain_gauges": gauges}}
    src.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = write_identified_arm(src, tmp_path / "sensed_identified.yaml", result, "synthetic", "2026-12-22")
    record = yaml.safe_load(out.read_text())["sensors"]["strain_gauges"][1]["gain"]
    assert record["value"] == pytest.approx(-result.estimate[1]) and "documented: -1.0" in record["note"]
    assert ArmParams.from_yaml(out).sensors.strain_gauges[1].gain == result.arm.sensors.strain_gauges[1].gain


# ------------------------------------------------------------------------- the shipped recordings
FACTORY = "/work/shared/realarm/quanser_2dsfl/factory"


def test_cli_refuses_a_folder_without_recordings(capsys, tmp_path):
    code, out = _cli(capsys, "--arm", "quanser_2dsfl", "--run", str(tmp_path), "--out", str(tmp_path / "o"))
    assert code == 2 and "no export files" in out.err and "Traceback" not in out.err
    code, out = _cli(capsys, "--arm", "quanser_2dsfl", "--run", FACTORY, "--feedback", "psf",
                     "--out", str(tmp_path / "o"), "--t-end", "100")
    assert code == 2 and "--t-end 100.0 s is not inside the run" in out.err


def test_cli_smoke_on_a_shipped_recording(capsys, tmp_path):
    # a short slice and one parameter: the pipeline end to end, validated on a slice of the other
    # recording given as a bag (the real fits are in docs/real_arm.md)
    from flexarm_payload.realarm import convert
    from flexarm_payload.realarm.export import read_export
    other = convert.write_recording_bag(read_export(FACTORY, "fsf").sliced(2.5), tmp_path / "fsf_bag")
    out = tmp_path / "id"
    code, text = _cli(capsys, "--arm", "quanser_2dsfl", "--run", FACTORY, "--feedback", "psf", "--t-end", "1.5",
                      "--max-nfev", "2", "--params", "viscous2", "--validate", str(other), "--out", str(out))
    assert code == 0, text.err
    report = yaml.safe_load((out / "identify.json").read_text())  # JSON is YAML
    assert report["feedback"] == "psf" and report["parameters"][0]["name"] == "viscous2"
    assert report["cost_after"] <= report["cost_before"]
    assert report["one_simulation_s"] > 0.0 and report["wall_s"] > 0.0
    identified = ArmParams.from_yaml(out / report["identified_arm"])
    assert identified.joints[1].viscous_friction == pytest.approx(report["parameters"][0]["estimate"])
    assert (out / "fit_psf.png").stat().st_size > 0 and (out / "summary.md").is_file()
    # validated on the other run, with the arm file's and the identified parameters
    val = report["validation"]
    assert val["feedback"] == "fsf" and (out / "validation_fsf.png").stat().st_size > 0
    for folder in ("validation_documented", "validation_identified"):
        written = yaml.safe_load((out / folder / "validation.json").read_text())
        assert written["prefix"] == "fsf" and written["stages"] == val[folder]["stages"]
    assert val["validation_identified"]["stages"] != val["validation_documented"]["stages"]
    assert "Validation on `fsf` (identified on `psf`)" in (out / "summary.md").read_text()
    # the docs' rounds table: one row per fit; the cost on the other run is the targets' scaled sum
    from flexarm_payload.realarm.identify_report import rounds_table, validation_cost
    for folder in ("validation_documented", "validation_identified"):
        targets = val[folder]["targets"]
        assert validation_cost(val[folder]) == pytest.approx(0.5 * sum((t["value"] / t["limit"]) ** 2 for t in targets))
    row = rounds_table({"smoke": report}).splitlines()[2]
    assert row.startswith("| `smoke`: psf → fsf | viscous2 | arm file | ")


# ------------------------------------------------------------------------- scalar features, start values
def test_target_features_add_one_scaled_term_each():
    target = ident.Target.from_signals({"a": np.array([1.0, 1.0])}, {"a": 1.0},
                                       features={"f_hz": (2.0, 0.1)})
    r = target.residual({"a": np.array([1.0, 1.0]), "f_hz": 2.05})
    np.testing.assert_allclose(r, [0.0, 0.0, 0.5])
    # a feature the simulation did not find counts FEATURE_MISSING scales off
    r = target.residual({"a": np.array([1.0, 1.0]), "f_hz": float("nan")})
    assert r[-1] == pytest.approx(ident.Target.FEATURE_MISSING)
    assert target.rms_errors({"a": np.array([1.0, 3.0]), "f_hz": 1.9})["f_hz"] == pytest.approx(0.1)
    with pytest.raises(ident.IdentificationError, match="no feature 'f_hz'"):
        target.residual({"a": np.zeros(2)})
    with pytest.raises(ident.IdentificationError, match="scale > 0"):
        ident.Target.from_signals({"a": np.ones(2)}, features={"f": (1.0, 0.0)})
    with pytest.raises(ident.IdentificationError, match="name of a signal"):
        ident.Target.from_signals({"a": np.ones(2)}, features={"a": (1.0, 1.0)})


def test_a_feature_pins_what_the_signals_do_not():
    # the signal depends on x0 + x1 only; the feature (x1 - x0 measured as 1) separates them
    arm = small_arm()
    params = ident.select(arm, ["viscous1", "viscous2"])
    t = np.linspace(0.0, 1.0, 50)

    def sim(p):
        v = (p.joints[0].viscous_friction, p.joints[1].viscous_friction)
        return {"y": (v[0] + v[1]) * t, "diff": v[1] - v[0]}

    truth = {"y": 1.0 * t}
    result = ident.identify(arm, sim, ident.Target.from_signals(truth, {"y": 0.01}, features={"diff": (0.4, 0.01)}),
                            params, start={"viscous1": 0.1, "viscous2": 0.1})
    np.testing.assert_allclose(result.initial, [0.1, 0.1])
    np.testing.assert_allclose(result.estimate, [0.3, 0.7], atol=1e-4)
    with pytest.raises(ident.IdentificationError, match="not fitted"):
        ident.identify(arm, sim, ident.Target.from_signals(truth), params, start={"damping1": 0.1})


def test_ringdown_features_of_a_known_two_mode_ringdown():
    # constant references with one step: after it, y = two damped sinusoids of known frequency and damping
    t = np.arange(0.0, 8.0, 0.002)
    ref = np.where(t < 1.0, 0.0, 0.3)[:, None] * np.ones((1, 2))
    tau = np.clip(t - 1.0, 0.0, None)
    modes = ((1.8, 0.02, 0.01), (5.4, 0.015, 0.004))

    def ring(k):
        f, z, a = modes[k]
        w = 2 * np.pi * f
        return np.where(t < 1.0, 0.0, a * np.exp(-z * w * tau) * np.cos(w * np.sqrt(1 - z * z) * tau))

    defl = np.column_stack([ring(0), ring(0) + ring(1)])
    feats = identify_cli.ringdown_features(t, ref, defl, 2)
    assert feats["ringdown_link1_mode1_hz"] == pytest.approx(1.8, rel=0.01)
    assert feats["ringdown_link2_mode2_hz"] == pytest.approx(5.4, rel=0.01)
    assert feats["ringdown_link2_mode2_damping"] == pytest.approx(0.015, abs=0.003)
    targets = identify_cli.feature_targets(feats, "frequency")
    assert set(targets) == {"ringdown_link1_mode1_hz", "ringdown_link2_mode2_hz"}
    assert targets["ringdown_link1_mode1_hz"][1] == pytest.approx(0.05 * feats["ringdown_link1_mode1_hz"])
    assert targets["ringdown_link2_mode2_hz"][1] == pytest.approx(0.10 * feats["ringdown_link2_mode2_hz"])
    both = identify_cli.feature_targets(feats, "frequency,damping")
    assert both["ringdown_link2_mode2_damping"][1] == identify_cli.DAMPING_SCALE_FLOOR  # one window: no spread
    assert identify_cli.feature_targets(feats, "none") == {}


def test_cli_refuses_bad_start_values(capsys, tmp_path):
    base = ("--arm", "quanser_2dsfl", "--run", FACTORY, "--feedback", "psf", "--t-end", "1.5",
            "--params", "viscous2,tip_inertia1", "--out", str(tmp_path / "o"))
    code, out = _cli(capsys, *base, "--start", "viscous1=0.3")
    assert code == 2 and "'viscous1=0.3' is not <fitted parameter>=<value>" in out.err
    code, out = _cli(capsys, *base, "--start", "viscous2=x")
    assert code == 2 and "'x' is not a number" in out.err
    code, out = _cli(capsys, *base, "--start", "tip_inertia1=9")
    assert code == 2 and "tip_inertia1=9 is outside its bounds" in out.err
