"""clamped_loaded mode shapes and the locked-joint frequencies against independent references:
the classical tip-mass/inertia frequency equation and a Hermite finite-element beam (fe_beam)."""

import numpy as np
import pytest
from scipy.optimize import brentq

from fe_beam import converged_frequencies
from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams
from flexarm_sim.modes import clamped_free_roots, clamped_loaded_roots, mode_shapes
from flexarm_sim.params import MotorParams, TipBody

L, RHO, EI = 0.9, 2.7, 310.0

# The Quanser 2DSFL with its documented geometry (config_2dslf.m: L1, X1, T1, L2, X2, T2, Me,
# M12, J12, J2fix, Kg2, Jm2, M22, a22, b22), plate density 7850 kg/m³ (assumption), J12
# read as the inertia about the shoulder axis of the elbow body at link 1's tip. With the joints
# locked the elbow's rotor turns with link 1's tip frame: the FE load is J2fix + Jm2 (not Kg2² Jm2).
_IN = 0.0254
Q_L = (0.202, 0.20185)
Q_RHO = (7850.0 * 3.0 * _IN * 0.050 * _IN, 7850.0 * 1.5 * _IN * 0.035 * _IN)
Q_EI = (2.068427e11 * 3.0 * _IN * (0.050 * _IN) ** 3 / 12, 2.068427e11 * 1.5 * _IN * (0.035 * _IN) ** 3 / 12)
Q_BODY1 = TipBody(1.578, 0.18028257 - 1.578 * 0.079**2 - 1.578 * 0.202**2, 0.0)
Q_BODY2 = TipBody(0.157, 0.157 * (44.5e-3**2 + 22.4e-3**2) / 12, 0.0)
Q_J2FIX, Q_KG2, Q_JM2 = 0.00044455, 50.0, 1.03e-6
Q_MOTOR2 = MotorParams("current", gear_ratio=Q_KG2, torque_constant=0.0232, back_emf_constant=0.0232,
                       efficiency=0.75, current_limit=1.2, voltage_limit=28.0, resistance=5.0, rotor_inertia=Q_JM2)


def one_link(shape, modes, body):
    return FlexibleArm(ArmParams([LinkParams(L, RHO, EI, modes, shape, tip_body=body)], [JointParams(1.0, 1.0)]))


def quanser(shape, modes):
    links = [LinkParams(Q_L[0], Q_RHO[0], Q_EI[0], modes, shape, tip_body=Q_BODY1),
             LinkParams(Q_L[1], Q_RHO[1], Q_EI[1], modes, shape, tip_body=Q_BODY2)]
    return FlexibleArm(ArmParams(links, [JointParams(1.0, 1.0), JointParams(hub_inertia=Q_J2FIX, motor=Q_MOTOR2)]))


def quanser_fe(count):
    bodies = {0: [(Q_BODY1.mass, Q_BODY1.offset, Q_BODY1.inertia), (0.0, 0.0, Q_J2FIX + Q_JM2)],
              1: [(Q_BODY2.mass, Q_BODY2.offset, Q_BODY2.inertia)]}
    return converged_frequencies(list(zip(Q_L, Q_RHO, Q_EI)), bodies, count)


def test_zero_load_gives_clamped_free_to_rounding():
    x = np.linspace(0.0, L, 41)
    free = mode_shapes("clamped_free", 20, L, x)
    loaded = mode_shapes("clamped_loaded", 20, L, x, (0.0, 0.0, 0.0), RHO)
    for a, b in zip(free, loaded):
        assert np.max(np.abs(a - b) / np.max(np.abs(a), axis=1, keepdims=True)) < 1e-12
    assert np.allclose(clamped_loaded_roots(20, 0.0, 0.0, 0.0), clamped_free_roots(20), rtol=1e-14)


def _classical(z, mu, j):
    """1 + cos cosh + μz(cos sinh − sin cosh) − jz³(cosh sin + sinh cos) + μjz⁴(1 − cos cosh)
    (cantilever with tip mass and rotary inertia; Laura, Pombo & Susemihl 1974), over cosh z."""
    c, s, t, sech = np.cos(z), np.sin(z), np.tanh(z), 1.0 / np.cosh(z)
    return (sech + c + mu * z * (c * t - s) - j * z**3 * (s + t * c) + mu * j * z**4 * (sech - c))


@pytest.mark.parametrize("mu, j", [(1.0, 0.0), (0.2, 0.0), (50.0, 0.0), (0.0, 0.1), (2.0, 0.5), (1e3, 1e2)])
def test_roots_solve_the_classical_tip_mass_and_inertia_equation(mu, j):
    roots = clamped_loaded_roots(6, mu, 0.0, j)
    assert np.all(np.diff(roots) > 0.1) and roots[0] > 0.0
    for z in roots:
        bracket = brentq(_classical, z - 1e-3, z + 1e-3, args=(mu, j), xtol=1e-15)
        assert z == pytest.approx(bracket, rel=1e-11)
    if (mu, j) == (1.0, 0.0):
        assert roots[0] == pytest.approx(1.24792, abs=1e-5)  # Blevins, table 8-1: M/(ρL) = 1


@pytest.mark.parametrize("mu, s, j", [(1e-9, 0.0, 1e-9), (1e5, 0.0, 0.0), (1e4, 1e3, 1e4), (3.0, -0.5, 0.2)])
def test_roots_are_robust_for_light_and_heavy_loads(mu, s, j):
    roots = clamped_loaded_roots(12, mu, s, j)
    assert roots.shape == (12,) and np.all(np.isfinite(roots)) and np.all(np.diff(roots) > 0.05)
    phi, dphi, ddphi = mode_shapes("clamped_loaded", 12, L, np.linspace(0, L, 9), (mu * RHO * L, s * RHO * L**2,
                                                                                  j * RHO * L**3), RHO)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(ddphi))
    scale = np.max(np.abs(phi), axis=1)
    assert np.all(np.abs(phi[:, 0]) < 1e-10 * scale) and np.all(np.abs(dphi[:, 0]) < 1e-9 * scale / L)


def test_derivatives_are_exact():
    """φ' and φ'' against central differences of φ (and φ'), heavy tip load with an offset."""
    x, h = np.linspace(0.05, L - 0.05, 17), 1e-5
    load = (2.0, 0.3, 0.25)
    phi = lambda y: mode_shapes("clamped_loaded", 5, L, y, load, RHO)  # noqa: E731
    _, dphi, ddphi = phi(x)
    assert np.allclose((phi(x + h)[0] - phi(x - h)[0]) / (2 * h), dphi, rtol=1e-6, atol=1e-6)
    assert np.allclose((phi(x + h)[1] - phi(x - h)[1]) / (2 * h), ddphi, rtol=1e-6, atol=1e-5)


def test_strain_follows_the_loaded_curvature():
    arm = FlexibleArm(ArmParams([LinkParams(L, RHO, EI, 3, "clamped_loaded", thickness=0.002,
                                            tip_body=TipBody(1.0, 0.02, 0.05))], [JointParams(1.0, 1.0)]))
    q = np.array([0.1, 0.003, -0.001, 0.0005])
    x = np.array([0.0, 0.3, L])
    curvature = q[1:] @ arm.links[0].shapes(x)[2]
    assert np.allclose(arm.strain(q, 0, x), -0.001 * curvature, rtol=1e-14)


def _relative_errors(model_frequencies, reference):
    k = min(len(model_frequencies), len(reference))
    return model_frequencies[:k] / reference[:k] - 1.0


@pytest.mark.parametrize("body", [TipBody(1.5, 0.05, 0.1), TipBody(1.5, 0.0, 0.0), TipBody(0.2, 0.01, -0.05)])
def test_one_link_converges_from_above_to_the_fe_beam(body, record_property):
    fe, fe_error = converged_frequencies([(L, RHO, EI)], {0: [(body.mass, body.offset, body.inertia)]}, 4)
    assert fe_error < 1e-6
    table = {}
    for shape in ("clamped_free", "clamped_loaded"):
        first = [_relative_errors(one_link(shape, m, body).natural_frequencies(), fe) for m in (1, 2, 3, 5)]
        table[shape] = [e[0] for e in first]
        assert all(np.all(e > -1e-8) for e in first)      # Rayleigh–Ritz: from above (FE to 1e-8)
    record_property("first_frequency_errors", table)
    free = table["clamped_free"]
    assert free[0] > free[1] > free[2] > free[3] > 0.0
    assert max(abs(e) for e in table["clamped_loaded"]) < 1e-8  # the loaded link's own eigenfunction


def test_quanser_locked_arm_against_the_fe_beam(record_property):
    """Two links in line, joints locked: clamped_loaded converges in 1–2 modes per link,
    clamped_free from above and slowly (the heavy elbow body)."""
    fe, fe_error = quanser_fe(3)
    assert fe_error < 1e-6
    errors = {shape: [_relative_errors(quanser(shape, m).natural_frequencies(), fe) for m in (1, 2, 3)]
              for shape in ("clamped_free", "clamped_loaded")}
    record_property("quanser_fe_hz", (fe / 2 / np.pi).tolist())
    record_property("quanser_errors", {k: [e.tolist() for e in v] for k, v in errors.items()})
    for shape in errors:
        for e in errors[shape]:
            assert np.all(e > -1e-8)
    free, loaded = errors["clamped_free"], errors["clamped_loaded"]
    assert free[0][0] > free[1][0] > free[2][0] > 0.01          # 3 clamped-free modes: still > 1 % high
    assert loaded[0][0] < 1e-5 and np.max(loaded[1]) < 1e-4      # 1 mode: first frequency; 2 modes: first three
    assert np.max(loaded[2]) < np.max(loaded[1])
