"""Linear addition of direction fields (cosim.analysis.fields) on synthetic fields."""
import itertools

import numpy as np
import pytest

from cosim.analysis import fields as fd

GRID = np.stack(np.meshgrid(np.linspace(0.1, 0.5, 5), np.linspace(0.1, 0.5, 5)), -1).reshape(-1, 2)
SITES = 6
PAIRS = np.array(list(itertools.combinations(range(SITES), 2)))      # the 15 pairs of C_1


def convergent_fields(seed):
    """D(s)(x) = K_s (p_s - x): convergent fields with different fixed points p_s and stiffness."""
    rng = np.random.default_rng(seed)
    fixed_points = rng.uniform(0.1, 0.5, size=(SITES, 2))
    stiffness = np.array([np.diag(rng.uniform(0.5, 2.0, 2)) for _ in range(SITES)])
    return np.einsum("sij,sgj->sgi", stiffness, fixed_points[:, None, :] - GRID[None])


def test_vector_angle_known_values_and_zero_vectors():
    u = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    v = np.array([[0.0, 2.0], [-3.0, 0.0], [1.0, 1.0], [1.0, 0.0]])
    angles = fd.vector_angle(u, v)
    np.testing.assert_allclose(angles[:3], [np.pi / 2, np.pi, 0.0], atol=1e-12)
    assert np.isnan(angles[3])


def test_fields_that_add_linearly_give_gamma_zero():
    singles = convergent_fields(0)
    pairs = singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]]
    result = fd.additivity(singles, pairs, PAIRS)
    np.testing.assert_allclose(result.gamma_deg, 0.0, atol=1e-6)
    np.testing.assert_allclose(result.magnitude_ratio, 1.0, rtol=1e-12)


def test_noisy_additive_fields_give_small_gamma_and_a_significant_bootstrap():
    rng = np.random.default_rng(1)
    singles = convergent_fields(1)
    pairs = singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]]
    pairs = pairs + rng.normal(0.0, 0.02, pairs.shape)
    boot = fd.additivity_bootstrap(singles, pairs, PAIRS, rng)
    assert boot.gamma_global_deg < 10.0
    assert boot.shuffled_deg.shape == (400,)
    assert boot.shuffled_mean_deg > 3 * boot.gamma_global_deg
    assert boot.significant and boot.p_value == 0.0


def test_unrelated_pair_fields_are_not_significant():
    rng = np.random.default_rng(2)
    singles = convergent_fields(2)
    # pair fields of the "wrong" sites: a random relabelling of the pairs
    pairs = (singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]])[rng.permutation(len(PAIRS))]
    boot = fd.additivity_bootstrap(singles, pairs, PAIRS, rng, n_iterations=400)
    assert not boot.significant
    assert boot.p_value > 0.01


def test_resting_field_is_counted_once_in_a_pair_and_can_be_removed():
    singles_active = convergent_fields(3)
    resting = np.tile([0.3, -0.2], (GRID.shape[0], 1))    # a strong uniform drift
    singles = singles_active + resting
    pairs = singles_active[PAIRS[:, 0]] + singles_active[PAIRS[:, 1]] + resting
    with_rest = fd.additivity(singles, pairs, PAIRS, resting=resting)
    removed = fd.additivity(singles, pairs, PAIRS, resting=resting, remove_resting=True)
    assert with_rest.gamma_global_deg > 1.0
    np.testing.assert_allclose(removed.gamma_deg, 0.0, atol=1e-6)


def test_supralinear_pairs_show_in_the_magnitude_ratio_only():
    singles = convergent_fields(4)
    pairs = 1.5 * (singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]])
    result = fd.additivity(singles, pairs, PAIRS)
    np.testing.assert_allclose(result.gamma_deg, 0.0, atol=1e-6)
    np.testing.assert_allclose(result.magnitude_ratio, 1.5, rtol=1e-12)


def test_known_gamma_of_a_rotated_pair_field():
    singles = convergent_fields(5)
    summed = singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]]
    turn = np.radians(12.0)
    rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    result = fd.additivity(singles, summed @ rotation.T, PAIRS)
    np.testing.assert_allclose(result.gamma_deg, 12.0, atol=1e-9)
    assert result.gamma_global_deg == pytest.approx(12.0)


def test_bootstrap_of_the_synergistic_cord_is_reproducible():
    # config 4: 12 sites and their 66 pairs on the 5 x 5 grid of notes §4
    rng = np.random.default_rng(6)
    singles = rng.normal(size=(12, 25, 2))
    sites = np.array(list(itertools.combinations(range(12), 2)))
    pairs = singles[sites[:, 0]] + singles[sites[:, 1]]
    first = fd.additivity_bootstrap(singles, pairs, sites, np.random.default_rng(7))
    second = fd.additivity_bootstrap(singles, pairs, sites, np.random.default_rng(7))
    np.testing.assert_array_equal(first.shuffled_deg, second.shuffled_deg)
    # Random isotropic fields: a drawn {c, d} shares no site with {a, b} with probability 45/66
    # (then the angle is uniform, mean 90 deg), one site with 20/66 (correlated, mean < 90) and
    # both with 1/66 (angle 0), so the shuffled mean lies between 45/66 * 90 = 61 and 90 deg.
    assert 61.0 < first.shuffled_mean_deg < 90.0
    assert first.gamma_global_deg == pytest.approx(0.0, abs=1e-6)


def test_bad_inputs_raise_descriptive_errors():
    singles = convergent_fields(7)
    pairs = singles[PAIRS[:, 0]] + singles[PAIRS[:, 1]]
    with pytest.raises(ValueError, match="different sites"):
        fd.additivity(singles, pairs, np.tile([1, 1], (len(PAIRS), 1)))
    with pytest.raises(ValueError, match="resting field"):
        fd.additivity(singles, pairs, PAIRS, remove_resting=True)
    with pytest.raises(ValueError, match="pairs must be"):
        fd.additivity(singles, pairs[:, :3], PAIRS)
