"""Sensors (issue 11 item 3): the arm file's sensors: section, what the sensors read, and the
controller's conversion of the readings into its model's coordinates (no ROS)."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from flexarm_control import measurements
from flexarm_control.closed_loop import run_closed_loop
from flexarm_control.settings import build_controller
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.params import ParameterError
from flexarm_sim.refusals import Refused
from flexarm_sim.sensors import SensorMap

GAUGED = Path(__file__).parent / "arms" / "gauged_table1.yaml"


def _arm(shape="pinned_pinned", modes=2, encoders=None, gauges=(), thickness=0.01, length=1.0):
    link = {"length": length, "linear_density": 4.68, "flexural_rigidity": 1025.0, "n_modes": modes,
            "mode_shape": shape, "thickness": thickness}
    sensors = {"encoders": encoders if encoders is not None else [{"joint": 1}, {"joint": 2}],
               "strain_gauges": list(gauges)}
    return ArmParams.from_dict({"links": [link, dict(link)],
                                "joints": [{"stall_torque": 66.0, "no_load_speed": 3.5},
                                           {"stall_torque": 29.0, "no_load_speed": 3.5}],
                                "sensors": sensors})


def _convert(conv, pos, vel, strain, nj, nf):
    out = (np.empty(nj), np.empty(nj), np.empty(nf))
    measurements.convert(conv, np.asarray(pos, float), np.asarray(vel, float), np.asarray(strain, float), *out)
    return out


# ------------------------------------------------------------------ readings
def test_encoder_of_pinned_pinned_link_reads_the_hub_angle():
    """Chord frame: θ_hub = q + w'(0) = q + Σ (jπ/L) q_j (hand calculation), rate likewise."""
    arm = FlexibleArm(_arm(length=0.8))
    q = np.array([0.3, -0.2, 0.01, -0.002, 0.004, 0.003])
    qd = np.array([1.0, 2.0, 0.1, 0.2, -0.3, 0.4])
    pos, vel, _ = SensorMap(arm).read(q, qd)
    k = np.pi / 0.8
    assert pos == pytest.approx([0.3 + k * 0.01 + 2 * k * -0.002, -0.2 + k * 0.004 + 2 * k * 0.003], abs=1e-15)
    assert vel == pytest.approx([1.0 + k * 0.1 + 2 * k * 0.2, 2.0 - k * 0.3 + 2 * k * 0.4], abs=1e-14)


def test_encoder_of_clamped_free_link_is_the_joint_coordinate_and_is_quantised():
    arm = FlexibleArm(_arm("clamped_free", encoders=[{"joint": 1, "resolution": 0.01}, {"joint": 2}]))
    q = np.array([0.123, -0.2, 0.01, 0.02, 0.03, 0.04])
    pos, vel, _ = SensorMap(arm).read(q, np.arange(6.0))
    assert pos[0] == pytest.approx(0.12, abs=1e-15) and pos[1] == -0.2  # 0: not quantised
    assert SensorMap(arm).read(np.r_[0.126, q[1:]], np.zeros(6))[0][0] == pytest.approx(0.13, abs=1e-15)
    assert SensorMap(arm).read(np.r_[-0.126, q[1:]], np.zeros(6))[0][0] == pytest.approx(-0.13, abs=1e-15)
    assert vel.tolist() == [0.0, 1.0]  # hub rates, not quantised


def test_strain_of_a_pinned_mode_and_gain_and_bias():
    """w = a sin(πx/L): ε(x) = −(T/2) w'' = (T/2)(π/L)² a sin(πx/L); reading = gain ε + bias."""
    gauges = [{"link": 1, "position": 0.25}, {"link": 2, "position": 0.5, "gain": 3.0, "bias": 1e-4}]
    arm = FlexibleArm(_arm(gauges=gauges, thickness=0.02))
    a1, a2 = 0.01, -0.004
    q = np.array([0.0, 0.0, a1, 0.0, a2, 0.0])
    _, _, strain = SensorMap(arm).read(q, np.zeros(6))
    eps = lambda a, x: 0.01 * np.pi**2 * a * np.sin(np.pi * x)  # noqa: E731
    assert strain == pytest.approx([eps(a1, 0.25), 3.0 * eps(a2, 0.5) + 1e-4], rel=1e-13)
    assert SensorMap(arm).strain_names == ["link1_gauge1", "link2_gauge1"]


@pytest.mark.parametrize("x", [0.0, 0.3, 0.7])
def test_strain_of_a_static_tip_load_converges_to_the_beam_solution(x):
    """Cantilever, tip force P: the assumed-modes static deflection K q = P φ(L) read by a gauge
    converges to the Euler–Bernoulli strain −(T/2) P (L − x)/EI."""
    p_tip, ei, thick = 10.0, 1025.0, 0.01
    errors = []
    for m in (2, 4, 8, 16):
        arm = FlexibleArm(_arm("clamped_free", modes=m, gauges=[{"link": 1, "position": x}]))
        link = arm.links[0]
        qf1 = np.linalg.solve(link.stiffness, p_tip * link.tip_value)
        q = np.zeros(arm.n_dof)
        q[2:2 + m] = qf1
        strain = SensorMap(arm).read(q, np.zeros(arm.n_dof))[2][0]
        exact = -0.5 * thick * p_tip * (1.0 - x) / ei
        errors.append(abs(strain / exact - 1.0))
    assert errors[-1] < 0.01 and errors[-1] < errors[0], errors


def test_without_sensors_section_the_readings_are_the_coordinates():
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    smap = SensorMap(arm)
    q, qd = np.linspace(-1, 1, 6), np.linspace(2, 3, 6)
    pos, vel, strain = smap.read(q, qd)
    assert smap.ideal and smap.strain_names == arm.mode_names()
    assert np.array_equal(pos, q[:2]) and np.array_equal(vel, qd[:2]) and np.array_equal(strain, q[2:])
    assert not measurements.conversion(arm, 1e-3).active


# ------------------------------------------------------------------ the arm file
@pytest.mark.parametrize("change, reason", [
    (lambda s: s["strain_gauges"].append({"link": 1, "position": 1.5}),
     r"strain_gauges\[0\].position 1.5 m is outside link 1"),
    (lambda s: s["strain_gauges"].append({"link": 3, "position": 0.1}), r"strain_gauges\[0\].link: unknown link 3"),
    (lambda s: s["encoders"].__setitem__(1, {"joint": 7}), r"encoders\[1\].joint: unknown joint 7"),
    (lambda s: s["encoders"].pop(), r"joint 2 has 0 encoders"),
    (lambda s: s["encoders"].append({"joint": 1}), r"joint 1 has 2 encoders"),
    (lambda s: s["encoders"].__setitem__(0, {"joint": 1, "resolution": -1.0}), r"resolution must be >= 0"),
    (lambda s: s["strain_gauges"].append({"link": 1, "position": 0.1, "gain": 0.0}), r"gain must not be 0"),
    (lambda s: s["strain_gauges"].append({"link": 1, "position": 0.1, "offset": 0.0}), r"unknown key"),
    (lambda s: s.__setitem__("filters", {}), r"sensors: unknown key"),
])
def test_bad_sensors_sections_are_refused_naming_file_and_field(tmp_path, change, reason):
    data = yaml.safe_load(GAUGED.read_text())
    data["sensors"]["strain_gauges"] = []
    change(data["sensors"])
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ParameterError, match=reason) as info:
        ArmParams.from_yaml(path)
    assert str(path) in str(info.value)


def test_a_gauge_on_a_link_without_thickness_is_refused():
    with pytest.raises(ParameterError, match=r"link 2 has no thickness \(links\[1\].thickness\)"):
        ArmParams.from_dict({"links": [{"length": 1.0, "linear_density": 1.0, "flexural_rigidity": 1.0,
                                        "thickness": 0.01},
                                       {"length": 1.0, "linear_density": 1.0, "flexural_rigidity": 1.0}],
                             "joints": [{"stall_torque": 1.0, "no_load_speed": 1.0}] * 2,
                             "sensors": {"encoders": [{"joint": 1}, {"joint": 2}],
                                         "strain_gauges": [{"link": 2, "position": 0.5}]}})


# ------------------------------------------------------------------ conversion
def test_least_squares_recovers_the_modes_exactly_with_as_many_gauges():
    gauges = [{"link": i, "position": x, "gain": g, "bias": b}
              for i in (1, 2) for x, g, b in ((0.1, 2.0, 1e-4), (0.35, 0.5, -3e-5))]
    arm = FlexibleArm(_arm("clamped_free", gauges=gauges))
    q = np.array([0.4, -0.3, 0.012, -0.003, -0.007, 0.002])
    pos, vel, strain = SensorMap(arm).read(q, np.zeros(6))
    q_r, qd_r, q_f = _convert(measurements.conversion(arm, 1e-3), pos, vel, strain, 2, 4)
    assert np.array_equal(q_r, q[:2]) and np.array_equal(qd_r, np.zeros(2))
    assert q_f == pytest.approx(q[2:], rel=1e-12, abs=1e-17)


def test_least_squares_with_more_gauges_than_modes():
    """Three gauges per link, one model mode: the least-squares amplitude (np.linalg.lstsq of
    the readings, independent), exact for a deflection in the model's own mode."""
    gauges = [{"link": i, "position": x} for i in (1, 2) for x in (0.0, 0.2, 0.5)]
    plant = FlexibleArm(_arm("clamped_free", modes=2, gauges=gauges))
    model = FlexibleArm(_arm("clamped_free", modes=1, gauges=gauges))
    conv = measurements.conversion(model, 1e-3)
    q = np.array([0.0, 0.0, 0.01, 0.001, -0.02, 0.0005])  # second modes unmodelled
    _, _, strain = SensorMap(plant).read(q, np.zeros(6))
    _, _, q_f = _convert(conv, [0, 0], [0, 0], strain, 2, 2)
    curv = SensorMap(model).data.strain[:, 2:]  # strain per unit amplitude of the model's mode
    for link in (0, 1):
        rows = slice(3 * link, 3 * link + 3)
        expected = np.linalg.lstsq(curv[rows, link:link + 1], strain[rows], rcond=None)[0][0]
        assert q_f[link] == pytest.approx(expected, rel=1e-12)
    q1 = np.array([0.0, 0.0, 0.01, 0.0, -0.02, 0.0])
    _, _, q_f = _convert(conv, [0, 0], [0, 0], SensorMap(plant).read(q1, np.zeros(6))[2], 2, 2)
    assert q_f == pytest.approx([0.01, -0.02], rel=1e-12)


def test_pinned_hub_angle_is_converted_back_and_the_rate_uses_the_modal_difference():
    gauges = [{"link": i, "position": x} for i in (1, 2) for x in (0.3, 0.6)]
    arm = FlexibleArm(_arm("pinned_pinned", gauges=gauges))
    conv = measurements.conversion(arm, 1e-3)
    smap = SensorMap(arm)
    q0 = np.array([0.3, -0.2, 0.01, -0.002, 0.004, 0.003])
    qd = np.array([1.0, 2.0, 0.1, 0.2, -0.3, 0.4])
    q_r, qd_r, q_f = _convert(conv, *smap.read(q0, qd), 2, 4)
    assert q_r == pytest.approx(q0[:2], abs=1e-15) and q_f == pytest.approx(q0[2:], rel=1e-12)
    # first sample: no modal rate known, the hub rate less nothing
    assert qd_r == pytest.approx(smap.read(q0, qd)[1], abs=1e-15)
    q1 = q0 + 1e-3 * qd  # one period later along the rates
    q_r, qd_r, _ = _convert(conv, *smap.read(q1, qd), 2, 4)
    assert q_r == pytest.approx(q1[:2], abs=1e-14) and qd_r == pytest.approx(qd[:2], abs=1e-9)
    measurements.restart(conv)
    assert _convert(conv, *smap.read(q1, qd), 2, 4)[1] == pytest.approx(smap.read(q1, qd)[1], abs=1e-15)


def test_conversion_refuses_too_few_gauges_and_gauges_at_a_node():
    one = [{"link": i, "position": 0.3} for i in (1, 2)]
    with pytest.raises(Refused, match="link 1 has 1 strain gauge"):
        measurements.conversion(FlexibleArm(_arm("clamped_free", modes=2, gauges=one)), 1e-3)
    at_root = [{"link": 1, "position": 0.3}, {"link": 2, "position": 0.0}]  # sin(πx/L)'' = 0 at x = 0
    with pytest.raises(Refused, match="link 2: the modes' curvatures at the gauges"):
        measurements.conversion(FlexibleArm(_arm("pinned_pinned", modes=1, gauges=at_root)), 1e-3)
    same = [{"link": i, "position": 0.3} for i in (1, 1, 2, 2)]
    with pytest.raises(Refused, match="linearly dependent"):
        measurements.conversion(FlexibleArm(_arm("clamped_free", modes=2, gauges=same)), 1e-3)
    build_controller({"arm": str(GAUGED), "modes_per_link": 2, "run_duration": 0.1})  # 2 gauges, 2 modes
    with pytest.raises(ValueError, match="link 1 has 2 strain gauge.*fewer than the controller model's 3"):
        build_controller({"arm": str(GAUGED), "modes_per_link": 3, "run_duration": 0.1})


# ------------------------------------------------------------------ closed loop
def test_closed_loop_on_sensor_readings_equals_the_ideal_loop_when_they_carry_the_same_information(tmp_path):
    """Plant and model with one clamped–free mode per link, encoders unquantised, two gauges per
    link: the conversion gives the coordinates back (to rounding), so the trial is the ideal one's."""
    data = yaml.safe_load(GAUGED.read_text())
    for link in data["links"]:
        link["n_modes"] = 1
    for enc in data["sensors"]["encoders"]:
        enc["resolution"] = 0.0
    files = {"ideal": {k: v for k, v in data.items() if k != "sensors"}, "sensed": data}
    records = {}
    for name, content in files.items():
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(content))
        controller = build_controller({"arm": str(path), "run_duration": 1.0, "payload_estimate": 1.0,
                                       "trajectory.qf": [0.3, 0.2], "trajectory.duration": 0.8})
        records[name] = run_closed_loop(FlexibleArm(ArmParams.from_yaml(path).with_payload(1.0)), controller, 1.0)
    ideal, sensed = records["ideal"], records["sensed"]
    assert np.max(np.abs(ideal["tip_error"] - sensed["tip_error"])) < 1e-9
    assert np.max(np.abs(ideal["tau"] - sensed["tau"])) < 1e-6
    assert not np.array_equal(ideal["tau"], sensed["tau"])  # the sensor path ran (rounding differs)


def test_closed_loop_refuses_a_plant_whose_sensors_the_controller_does_not_know():
    controller = build_controller({"arm": "mlcc_table1", "run_duration": 0.1})
    with pytest.raises(ValueError, match="sensors"):
        run_closed_loop(FlexibleArm(ArmParams.from_yaml(GAUGED)), controller, 0.1)
