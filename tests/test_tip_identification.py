"""Tip tracking with online payload identification (issue 12, item 2 wired in).

The feed-forward interpolated on the payload grid against the slow reference computed directly
(at grid payloads exactly, between them within the interpolation error); the identifier in the
closed loop converging to the plant's payload from a wrong prior, noise-free (compiled runner)
and with noise on the measured modal amplitudes (stepwise loop); the compiled runner against
the stepwise per-sample loop (the ROS graph's path) bit for bit.
"""
import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_control import closed_loop, quasi_static
from flexarm_control.settings import build_controller, with_defaults
from flexarm_control.tip_tracking import TipReference, interpolate_row, payload_in_use
from stepwise_loop import simulate_closed_loop

DT = 1e-3
ID = {"control_mode": "tip_tracking", "identification.enabled": True}


def plant(m, modes=2):
    return FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(modes).with_payload(m))


def _row(nj):
    return TipReference(np.zeros((1, nj)), np.zeros((1, nj)), np.zeros((1, nj)), np.zeros((1, nj, nj)))


def test_settings_of_identification():
    values = with_defaults(ID)
    assert values["identification.points"] >= 2 and values["identification.modes"] == "all"
    with pytest.raises(ValueError, match="tip_tracking"):
        build_controller({"identification.enabled": True})  # the SMC has no identification
    with pytest.raises(ValueError, match="empty payload grid"):
        build_controller(dict(ID, **{"identification.payload_min": 5.0, "identification.payload_max": 5.0}))
    c = build_controller(dict(ID, payload_estimate=2.0, **{"identification.modes": "link1"}))
    assert c.identification.law.sel.tolist() == [0] and c.payload_estimate == (0.0, 0.0, 0.0, 0.0)
    assert build_controller({"control_mode": "tip_tracking"}).identification is None


def test_interpolated_feed_forward_is_the_slow_reference_at_grid_payloads_and_close_between():
    c = build_controller(dict(ID, payload_estimate=3.0, **{"identification.points": 13}))
    idn = c.identification
    masses, tables = idn.law.templates.masses, idn.tables
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1))
    rows = tables.q.shape[1]
    row = _row(2)
    for g in (0, 5, 12):
        direct = quasi_static.slow_reference(arm, c.trajectory, DT, rows, payload=masses[g])
        for k in (0, 700, 1500, rows - 1):
            interpolate_row(masses, tables, masses[g], k, row)
            for name in ("q", "qd", "tau_ff", "Mrr"):
                assert np.array_equal(getattr(row, name)[0], getattr(direct, name)[k]), (g, k, name)
    # between grid payloads (1 kg apart): the linear interpolation against the direct computation
    worst = {"q": 0.0, "tau_ff": 0.0}
    for m in (0.5, 3.3, 7.5, 11.5):
        direct = quasi_static.slow_reference(arm, c.trajectory, DT, rows, payload=m)
        for k in range(0, rows, 50):
            interpolate_row(masses, tables, m, k, row)
            worst["q"] = max(worst["q"], np.abs(row.q[0] - direct.q[k]).max())
            worst["tau_ff"] = max(worst["tau_ff"], np.abs(row.tau_ff[0] - direct.tau_ff[k]).max())
    stall = arm.params.motor_limits().k1
    assert worst["q"] < 1e-5 and worst["tau_ff"] < 1e-3 * stall.min(), worst


def test_payload_in_use_blends_from_the_prior_by_the_estimates_std():
    idn = build_controller(dict(ID, payload_estimate=2.0, **{"identification.prior_std": 1.0,
                                                             "identification.start": 0.5})).identification.law
    assert payload_in_use(idn, 6.0, 0.1, 100) == 2.0                     # before the start
    assert payload_in_use(idn, 6.0, np.inf, 900) == 2.0                  # no estimate yet
    assert payload_in_use(idn, 6.0, 1.0, 900) == pytest.approx(4.0)      # σ_m = σ_0: halfway
    assert payload_in_use(idn, 6.0, 1e-3, 900) == pytest.approx(6.0, abs=1e-5)
    assert payload_in_use(idn, 40.0, 1e-3, 900) == 12.0                  # clipped to the grid


@pytest.mark.parametrize("m, scale", [(4.0, 0.5), (4.0, 1.5), (1.0, 3.0)])
def test_identification_converges_in_the_closed_loop(m, scale):
    """From a prior wrong by the factor ``scale``, on the 2-mode plant with the 1-mode controller:
    the estimate ends within 2 % of the plant's payload and the feed-forward follows it."""
    c = build_controller(dict(ID, payload_estimate=m * scale))
    rec = closed_loop.run_closed_loop(plant(m), c, 3.0, DT)
    est = rec["payload_estimate"]
    assert np.all(np.isnan(est[:1, 0]))                                 # one sample: no fit yet
    assert est[-1, 0] == pytest.approx(m, rel=0.02) and est[-1, 2] == pytest.approx(m, rel=0.02), est[-1]
    assert est[1000, 1] > est[-1, 1] > 0.0                              # the estimate sharpens
    assert c.payload_estimate[:3] == tuple(est[-1])
    assert rec["tip_error"].max() < 6e-3


def test_identification_converges_with_noisy_modal_amplitudes():
    """White noise on the measured amplitudes (σ = 1e-4 m, about 7 % of link 1's peak f̄): the
    estimate still ends within 5 %; the switch-over waits for its larger std, so the tip error
    grows (5.2 mm noise-free here) but stays inside R_p = 10 mm."""
    m = 5.0
    rng = np.random.default_rng(11)
    noise = rng.normal(0.0, 1e-4, (2001, 2))
    c = build_controller(dict(ID, payload_estimate=m * 0.5))
    rec = simulate_closed_loop(plant(m), c, 2.0, DT, strain_noise=lambda k: noise[k])
    est = rec["payload_estimate"]
    assert est[-1, 0] == pytest.approx(m, rel=0.05), est[-1]
    assert est[500, 1] > 0.1 and est[-1, 2] == pytest.approx(m, rel=0.05)
    assert rec["tip_error"].max() < 1e-2


@pytest.mark.parametrize("m, estimate, modes", [(0.0, 0.0, 2), (6.5, 3.0, 2), (4.0, 6.0, 3)])
def test_compiled_runner_with_identification_equals_the_stepwise_loop(m, estimate, modes):
    """Bit for bit, estimates included (6.5 kg saturates the envelope; a 3-mode plant)."""
    c = build_controller(dict(ID, payload_estimate=estimate))
    ref = simulate_closed_loop(plant(m, modes), c, 1.5, DT)
    ref_state = [a.copy() for a in (*c.state, *c.identification.state.sums, c.identification.state.out)]
    got = closed_loop.run_closed_loop(plant(m, modes), c, 1.5, DT)
    assert closed_loop.is_compiled(c) and set(got) == set(ref)
    for key in ref:
        assert ref[key].dtype == got[key].dtype and np.array_equal(ref[key], got[key], equal_nan=True), key
    for a, b in zip(ref_state, (*c.state, *c.identification.state.sums, c.identification.state.out)):
        assert np.array_equal(a, b, equal_nan=True)
