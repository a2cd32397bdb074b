"""The payload identifier (flexarm_control.payload_identification), on synthetic templates."""

import numpy as np
import pytest

from flexarm_control.payload_identification import PayloadIdentifier, templates_on_grid

T = np.linspace(0.0, 2.0, 2001)
SHAPE = np.stack([np.sin(np.pi * T / 2.0) ** 2, 0.3 * np.sin(np.pi * T)], axis=1)  # (N, 2)


def affine(m):
    """Quasi-static amplitudes exactly affine in the payload (as M and h are)."""
    return (0.02 + 0.01 * m) * SHAPE


def curved(m):
    return 0.01 * (m / (1.0 + 0.2 * m) + 0.5) * SHAPE


def feed(identifier, samples):
    for k, y in enumerate(samples):
        identifier.update(k, y)
    return identifier.estimate()


@pytest.mark.parametrize("true_mass", [0.0, 1.3, 4.0, 7.77, 10.0])
def test_noise_free_affine_amplitudes_give_the_payload_exactly(true_mass):
    ident = PayloadIdentifier(templates_on_grid(affine, np.linspace(0.0, 10.0, 6)))
    est = feed(ident, affine(true_mass))
    assert est.mass == pytest.approx(true_mass, abs=1e-9)
    # the residual comes from running sums (cancellation): zero to about sqrt(eps)
    assert est.residual_rms < 1e-6 and est.samples == T.size


def test_a_curved_dependence_is_found_within_the_grid_interpolation_error():
    grid = np.linspace(0.0, 10.0, 21)
    ident = PayloadIdentifier(templates_on_grid(curved, grid))
    for true_mass in (0.7, 3.2, 8.9):
        ident.reset()
        est = feed(ident, curved(true_mass))
        # linear interpolation between grid points 0.5 kg apart of a gently curved map
        assert est.mass == pytest.approx(true_mass, abs=0.02)
        assert ident.estimate().samples == T.size


def test_noisy_amplitudes_converge_and_the_std_describes_the_spread():
    templates = templates_on_grid(affine, np.linspace(0.0, 10.0, 11))
    true_mass, noise = 5.5, 0.005
    rng = np.random.default_rng(7)
    estimates, stds = [], []
    for _ in range(40):
        ident = PayloadIdentifier(templates)
        est = feed(ident, affine(true_mass) + rng.normal(0.0, noise, SHAPE.shape))
        estimates.append(est.mass)
        stds.append(est.std)
    spread = np.std(estimates)
    assert abs(np.mean(estimates) - true_mass) < 3 * spread / np.sqrt(len(estimates)) + 1e-3
    assert 0.6 < np.mean(stds) / spread < 1.6


def test_the_estimate_sharpens_as_samples_come_in():
    templates = templates_on_grid(affine, np.linspace(0.0, 10.0, 11))
    rng = np.random.default_rng(3)
    samples = affine(2.0) + rng.normal(0.0, 0.01, SHAPE.shape)
    ident = PayloadIdentifier(templates)
    stds = []
    for k, y in enumerate(samples):
        ident.update(k, y)
        if k in (200, 800, 2000):
            stds.append(ident.estimate().std)
    assert stds[0] > stds[1] > stds[2]
    assert ident.estimate().mass == pytest.approx(2.0, abs=4 * stds[2])


def test_before_two_samples_there_is_no_estimate_and_bad_samples_are_left_out():
    ident = PayloadIdentifier(templates_on_grid(affine, [0.0, 10.0]))
    assert np.isnan(ident.estimate().mass) and ident.estimate().std == np.inf
    ident.update(0, [np.nan, 0.0])
    ident.update(T.size + 5, [0.0, 0.0])         # beyond the templates
    assert ident.estimate().samples == 0
    with pytest.raises(ValueError, match="2 values expected"):
        ident.update(1, [0.0, 0.0, 0.0])


@pytest.mark.parametrize("grid, reason", [([1.0], "at least two"), ([0.0, 2.0, 1.0], "increasing"),
                                          ([0.0, np.nan], "finite")])
def test_bad_grids_are_refused(grid, reason):
    with pytest.raises(ValueError, match=reason):
        templates_on_grid(affine, grid)
