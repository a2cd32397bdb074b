"""The Quanser 2DSFL rig: export reader, bag round trip, the rig's chain against its own logs, ring-down fits."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy import signal

from flexarm_control.state_feedback import StateFeedbackChain, chain_config, filter_step
from flexarm_payload.realarm import convert, ringdown
from flexarm_payload.realarm.export import RecordingError, read_export
from flexarm_payload.realarm.rig import commands_from_log

FACTORY = Path(__file__).resolve().parents[2] / "shared" / "realarm" / "quanser_2dsfl" / "factory"
if not FACTORY.is_dir():
    FACTORY = Path("/work/shared/realarm/quanser_2dsfl/factory")
pytestmark = pytest.mark.skipif(not FACTORY.is_dir(), reason="the rig's recordings are not here")


@pytest.fixture(scope="module")
def runs():
    return {p: read_export(FACTORY, p) for p in ("fsf", "psf")}


def test_export_reader_si_units(runs):
    r = runs["fsf"]
    assert r.t.shape == (9719,) and r.hub_angle.shape == (9719, 2) and r.deflection.shape == (9719, 2)
    assert r.dt == pytest.approx(0.002)
    assert np.max(r.hub_reference[:, 0]) == pytest.approx(math.radians(25.0))
    assert np.max(r.hub_reference[:, 1]) == pytest.approx(math.radians(10.0))
    assert np.all(np.abs(r.currents[0].reference) <= 0.94 + 1e-9)   # the logged commands respect the limit
    assert np.all(np.abs(r.currents[1].reference) <= 1.2 + 1e-9)


def _copy(tmp_path, prefix="fsf"):
    for f in FACTORY.glob(f"data_{prefix}_*.mat"):
        shutil.copy(f, tmp_path / f.name)
    return tmp_path


@pytest.mark.parametrize("damage, reason", [
    ("missing", "missing file"),
    ("shape", "N x 3"),
    ("time", "not increasing"),
    ("nan", "NaN"),
    ("mixed", "mixed prefixes"),
    ("current_outside", "outside the run"),
])
def test_export_refuses_malformed_folders(tmp_path, damage, reason):
    folder = _copy(tmp_path)
    path = folder / "data_fsf_th21.mat"
    arr = scipy.io.loadmat(path)["data_th21"]
    if damage == "missing":
        path.unlink()
    elif damage == "shape":
        scipy.io.savemat(path, {"data_th21": arr[:, :2]})
    elif damage == "time":
        arr[100, 0] = arr[99, 0]
        scipy.io.savemat(path, {"data_th21": arr})
    elif damage == "nan":
        arr[5, 2] = np.nan
        scipy.io.savemat(path, {"data_th21": arr})
    elif damage == "mixed":
        _copy(folder, "psf")
    elif damage == "current_outside":
        cur = scipy.io.loadmat(folder / "data_fsf_Im2.mat")["data_Im2"]
        cur[:, 0] += 1.0
        scipy.io.savemat(folder / "data_fsf_Im2.mat", {"data_Im2": cur})
    with pytest.raises(RecordingError, match=reason):
        read_export(folder, None if damage == "mixed" else "fsf")


@pytest.mark.parametrize("prefix", ["fsf", "psf"])
def test_law_reproduces_the_logged_commands(runs, prefix):
    """The README's law (per stage I = sat(K1 r - K x), 40 Hz rate filter, Euler at 2 ms) on the
    logged signals gives the logged current commands (README: about 5e-4 A RMS)."""
    r = runs[prefix]
    cmd = commands_from_log(r, chain_config(k_defl_values=[1.0, 1.0], feedback=prefix))
    for j in range(2):
        err = cmd[:, j] - r.current_on_grid(j)[:-1]
        assert math.sqrt(np.mean(err**2)) < 1e-9
    # the other feedback does not: the check can fail
    other = "psf" if prefix == "fsf" else "fsf"
    wrong = commands_from_log(r, chain_config(k_defl_values=[1.0, 1.0], feedback=other))
    assert math.sqrt(np.mean((wrong[:, 0] - r.current_on_grid(0)[:-1]) ** 2)) > 1e-3


def test_chain_step_by_step_reproduces_the_logged_commands(runs):
    """StateFeedbackChain.step (the node's and the loop's path) fed with the gauge input that the
    logged deflection signal implies (the Euler low-pass inverted) gives the logged commands."""
    r = runs["fsf"]
    cfg = chain_config(k_defl_values=[2.0, 3.0], feedback="fsf")
    w, z, dt = 2 * math.pi * cfg.deflection_hz, cfg.deflection_zeta, cfg.dt
    y = r.deflection
    yd = np.diff(y, axis=0) / dt
    ydd = np.diff(yd, axis=0) / dt
    u = y[:-2] + (ydd + 2 * z * w * yd[:-1]) / (w * w)   # filter input (K_defl eps - bias) at samples 0..N-3
    chain = StateFeedbackChain(cfg)
    n = u.shape[0]
    cur = np.empty((n, 2))
    for k in range(n):
        tk = r.t[k] - r.t[0]
        strain = np.where(tk < cfg.bias_time, 0.0, u[k]) / cfg.k_defl   # zero during bias averaging: bias 0
        cur[k] = chain.step(tk, r.hub_angle[k], strain, r.hub_reference[k]).current
    for j in range(2):
        assert math.sqrt(np.mean((cur[:, j] - r.current_on_grid(j)[:n]) ** 2)) < 1e-8


def test_euler_filters_follow_the_continuous_ones():
    """The 2 Hz low-pass (and its derivative output) against scipy's continuous step response."""
    dt, w, z = 1e-4, 2 * math.pi * 2.0, 0.9
    t = np.arange(0, 1.5, dt)
    y, yd = np.zeros(1), np.zeros(1)
    out = []
    for _ in t:
        out.append((y[0], yd[0]))
        y, yd = filter_step(y, yd, np.ones(1), w, z, dt)
    out = np.array(out)
    _, ref = signal.step(([w * w], [1, 2 * z * w, w * w]), T=t)
    _, ref_d = signal.step(([w * w, 0], [1, 2 * z * w, w * w]), T=t)
    assert np.max(np.abs(out[:, 0] - ref)) < 1e-3
    assert np.max(np.abs(out[:, 1] - ref_d)) < 1e-2 * np.max(np.abs(ref_d))


def test_ringdown_recovers_known_modes():
    rng = np.random.default_rng(1)
    t = np.arange(0, 2.0, 0.002)
    f1, z1, f2, z2 = 1.8, 0.02, 5.5, 0.01
    def mode(f, z, a):
        wn = 2 * math.pi * f
        return a * np.exp(-z * wn * t) * np.cos(wn * math.sqrt(1 - z * z) * t + 0.3)
    y = 0.01 + mode(f1, z1, 0.02) + mode(f2, z2, 0.002) + 0.03 * np.exp(-8 * t) + 1e-4 * rng.standard_normal(t.size)
    comps, rms = ringdown.fit_ringdown(t, y)
    assert comps[0].frequency_hz == pytest.approx(f1, rel=2e-3)
    assert comps[0].damping == pytest.approx(z1, abs=3e-3)
    assert comps[1].frequency_hz == pytest.approx(f2, rel=2e-3)
    assert comps[1].damping == pytest.approx(z2, abs=1e-3)
    assert rms < 2e-4


def test_ringdown_of_the_recordings(runs):
    """Issue 11: the recordings show about 1.8 Hz (link 1) and 5.5 Hz (link 2's deflection)."""
    for prefix, r in runs.items():
        fits = ringdown.analyse(r.t, r.hub_reference, r.deflection)
        assert len(fits[0]) == 8
        assert 1.7 < ringdown.summary(fits[0], 0)["frequency_hz"] < 1.9
        assert 5.3 < ringdown.summary(fits[1], 1)["frequency_hz"] < 5.6


def test_bag_round_trip(runs, tmp_path):
    rec = runs["psf"].sliced(1.0)
    # a current file covering only part of the run
    ch = rec.currents[1]
    keep = (ch.t > 0.2) & (ch.t < 0.7)
    rec = rec.__class__(**{**rec.__dict__, "currents": (rec.currents[0], ch.__class__(
        ch.t[keep], ch.reference[keep], ch.measured[keep]))})
    bag = convert.write_recording_bag(rec, tmp_path / "psf_bag")
    back = convert.read_recording(bag)
    assert back.prefix == "psf"
    np.testing.assert_allclose(back.t, rec.t, rtol=0, atol=1e-9)
    for name in ("hub_reference", "hub_angle", "deflection"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    for a, b in zip(back.currents, rec.currents):
        np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.reference, b.reference)
        np.testing.assert_array_equal(a.measured, b.measured)
    with pytest.raises(RecordingError, match="not 'fsf'"):
        convert.read_recording(bag, "fsf")


def test_rig_to_bag_cli(tmp_path, capsys):
    assert convert.main([str(FACTORY), "--out", str(tmp_path / "b")]) == 2   # two prefixes: choose one
    assert "mixed prefixes" in capsys.readouterr().err
    assert convert.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "b")]) == 2


def test_state_feedback_control_mode_builds_from_settings(runs):
    """control_mode state_feedback from the controller's settings table: the same chain and law,
    its current out as the torque Ktg·I; refused on arms it cannot serve."""
    from flexarm_control.settings import build_controller
    with pytest.raises(ValueError, match="thickness"):
        build_controller({"control_mode": "state_feedback", "arm": "mlcc_table1"})   # no thickness: no K_defl
    with pytest.raises(ValueError, match="motor.type current"):
        build_controller({"control_mode": "state_feedback", "arm": "mlcc_table1", "state_feedback.k_defl": [1.0, 1.0]})
    ctrl = build_controller({"control_mode": "state_feedback", "arm": "quanser_2dsfl", "control_period": 0.002,
                             "state_feedback.feedback": "psf", "trajectory.type": "quintic",
                             "trajectory.q0": [0.0, 0.0], "trajectory.qf": [0.5, 0.2], "trajectory.duration": 1.0})
    np.testing.assert_allclose(ctrl.torque_per_amp, [0.75 * 0.119 * 100, 0.75 * 0.0232 * 50])
    np.testing.assert_allclose(ctrl.config.k_defl, [2 / 3 * 0.202 / 0.00127, 2 / 3 * 0.20185 / 0.000889])
    chain = StateFeedbackChain(ctrl.config)
    r = runs["psf"]
    for k in range(300):
        t = k * 0.002
        res = ctrl.step(t, r.hub_angle[k], np.zeros(2), None, gauges=np.zeros(2))
        ref = ctrl.trajectory.sample(t)[0]
        np.testing.assert_array_equal(ctrl.last_output.current, chain.step(t, r.hub_angle[k], np.zeros(2), ref).current)
        np.testing.assert_array_equal(res.tau, ctrl.torque_per_amp * ctrl.last_output.current)
    assert np.all(np.abs(ctrl.last_output.current) <= np.array([0.94, 1.2]))
    with pytest.raises(ValueError, match="4 values per joint"):
        build_controller({"control_mode": "state_feedback", "arm": "quanser_2dsfl", "state_feedback.gains": [1.0, 2.0]})


def test_gauge_readings_are_the_models_surface_strain():
    """With clamped_loaded shapes (which depend on the tip body) the sensor map reads the same strain
    as the model: gain x (-(T/2) w''(x_g))."""
    from flexarm_sim import ArmParams, FlexibleArm
    from flexarm_sim.sensors import SensorMap
    arm = FlexibleArm(ArmParams.from_yaml("quanser_2dsfl"))
    q = np.array([0.1, -0.2, 0.01, -0.002, 0.02, 0.001])
    _, _, readings = SensorMap(arm).read(q, np.zeros(6))
    model = [-1.0 * float(np.ravel(arm.strain(q, i, 0.0))[0]) for i in range(2)]   # gain -1 in the arm file
    np.testing.assert_allclose(readings, model, rtol=1e-12)


def _config_m() -> dict:
    """The assignments of config_2dslf.m and config_2dslf_sensors.m, evaluated (MATLAB ^ as **;
    the expressions, not their comments)."""
    import re
    ns = {"pi": math.pi, "sqrt": math.sqrt}
    for name in ("config_2dslf.m", "config_2dslf_sensors.m"):
        for line in (FACTORY.parent / name).read_text().splitlines():
            m = re.match(r"^([A-Za-z_]\w*)\s*=\s*(.+?);?$", line.split("%", 1)[0].strip())
            if m:
                ns[m.group(1)] = eval(m.group(2).replace("^", "**"), ns)  # noqa: S307 (the rig's own file)
    return ns


def test_arm_file_values_follow_config_2dslf():
    """Issue 11 item 4: every value of quanser_2dsfl.yaml has a source, and those taken from the
    rig's .m files are their expressions' values (evaluated here from the files themselves)."""
    import yaml
    from flexarm_sim import ArmParams
    from flexarm_sim.params import resolve_arm_file

    def sourced(node, where):
        if isinstance(node, dict):
            if "value" in node:
                assert str(node.get("source", "")).strip(), f"{where} has no source"
            for k, v in node.items():
                sourced(v, f"{where}.{k}")
        elif isinstance(node, list):
            for k, v in enumerate(node):
                sourced(v, f"{where}[{k}]")

    sourced(yaml.safe_load(resolve_arm_file("quanser_2dsfl").read_text()), "quanser_2dsfl")
    c, arm = _config_m(), ArmParams.from_yaml("quanser_2dsfl")
    rel = dict(rel=1e-6)   # the arm file writes 7 significant digits
    for i, (L, X, T) in enumerate(((c["L1"], c["X1"], c["T1"]), (c["L2"], c["X2"], c["T2"]))):
        link = arm.links[i]
        assert link.length == pytest.approx(L, **rel) and link.thickness == pytest.approx(T, **rel)
        assert link.flexural_rigidity == pytest.approx(c["Me"] * X * T**3 / 12, **rel)
        assert link.linear_density == pytest.approx(7850.0 * X * T, **rel)    # density: the file's assumption
    assert arm.links[0].tip_body.mass == c["M12"] and arm.links[1].tip_body.mass == c["M22"]
    assert arm.links[0].tip_body.inertia == pytest.approx(c["J12"], **rel)
    assert arm.links[1].tip_body.inertia == pytest.approx(c["J22_meas"] - c["M22"] * c["L22"] ** 2, **rel)
    assert arm.links[1].modal_damping == pytest.approx(c["B22"] / (2 * math.sqrt(c["Ks2_th"] * c["J22"])), rel=1e-3)
    assert arm.links[0].modal_damping == c["B12"]
    for j, s in enumerate("12"):
        joint, motor = arm.joints[j], arm.joints[j].motor
        # J11, J21 = Kg² Jm + Jfix: the rotor turns relative to its stator, the fixture with the link
        assert joint.hub_inertia == pytest.approx(c[f"J{s}fix"], **rel)
        assert motor.rotor_inertia == c[f"Jm{s}"]
        assert joint.hub_inertia + motor.gear_ratio**2 * motor.rotor_inertia == pytest.approx(c[f"J{s}1"], **rel)
        assert joint.viscous_friction == c[f"B{s}1"]
        assert motor.gear_ratio == c[f"Kg{s}"] and motor.torque_constant == c[f"Kt{s}"]
        assert motor.back_emf_constant == c[f"Km{s}"] and motor.voltage_limit == c["V_MAX"]
        assert motor.output_torque_constant == pytest.approx(c[f"Ktg{s}"], rel=1e-12)
        assert arm.sensors.encoders[j].resolution == pytest.approx(c[f"KE_D{s}"], **rel)
