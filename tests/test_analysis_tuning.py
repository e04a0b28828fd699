"""PD vectors, tuning bootstrap, predicted PDs, R^2, main axis, bimodality and PD drift
(cosim.analysis.tuning) on synthetic data with known answers."""
import math
import time

import numpy as np
import pytest

from cosim.analysis import tuning as tu

N_TARGETS, N_REPS, DT, WINDOW = 8, 6, 0.01, 400   # 4 s windows at 10 ms


def unit(angles):
    angles = np.asarray(angles, dtype=float)
    return np.column_stack([np.cos(angles), np.sin(angles)])


def center_out_recording(rng, reach_rate, noise_sd=0.0, base=0.5):
    """Center (4 s) / target (4 s) alternation; ``reach_rate(k)`` -> rates of the units."""
    ids = rng.permutation(np.repeat(np.arange(N_TARGETS), N_REPS))
    n_units = reach_rate(0).size
    activity = np.full((2 * WINDOW * ids.size, n_units), base)
    onsets = WINDOW * (2 * np.arange(ids.size) + 1)
    for onset, k in zip(onsets, ids):
        activity[onset:onset + WINDOW] = reach_rate(k)
    activity += rng.normal(0.0, noise_sd, activity.shape) if noise_sd else 0.0
    return activity, onsets, ids


def cosine_population(pd_vectors, base=0.5):
    """Rate = base + r_k . d_j for target k at 0.1 m: a plane with slopes d_j (per metre)."""
    positions = tu.center_out_target_positions()
    return lambda k: base + positions[k] @ np.asarray(pd_vectors).T


# --- PDs ----------------------------------------------------------------------------------------

def test_cosine_tuned_population_gives_the_pds_it_was_built_with():
    rng = np.random.default_rng(0)
    true = unit(rng.uniform(-np.pi, np.pi, 12)) * rng.uniform(0.5, 3.0, (12, 1))
    activity, onsets, ids = center_out_recording(rng, cosine_population(true))
    means = tu.condition_means(tu.reach_means(activity, onsets), ids, N_TARGETS)
    positions = tu.center_out_target_positions()
    original = tu.preferred_directions(means, positions, "original")
    paper = tu.preferred_directions(means, positions, "paper")
    np.testing.assert_allclose(original, true, atol=1e-10)
    # the projected unit normal (a, b, -1)/|.| of the paper: same angle, length g/sqrt(1+g^2)
    g = np.linalg.norm(true, axis=1)
    np.testing.assert_allclose(np.linalg.norm(paper, axis=1), g / np.sqrt(1 + g ** 2), rtol=1e-10)
    np.testing.assert_allclose(tu.pd_angles(paper), tu.pd_angles(true), atol=1e-10)


def test_plane_fit_works_for_ten_targets_and_noisy_rates():
    rng = np.random.default_rng(1)
    positions = tu.center_out_target_positions(10, 0.1)
    true = np.array([[2.0, -1.0], [0.0, 0.5]])
    means = 0.4 + positions @ true.T + rng.normal(0, 1e-3, (10, 2))
    # slope error of a 10-point fit, sd 1e-3, on a 0.1 m circle: 1e-3/(0.1*sqrt(5)) = 0.0045
    np.testing.assert_allclose(tu.plane_fit_gradients(means, positions), true, atol=0.02)


def test_reach_windows_take_the_samples_after_each_onset():
    activity = np.arange(100.0)[:, None] * np.array([1.0, -1.0])
    windows = tu.reach_windows(activity, np.array([10, 50]), dt=0.01, duration_s=0.05,
                               start_s=0.02)
    np.testing.assert_array_equal(windows[:, :, 0], [[12, 13, 14, 15, 16], [52, 53, 54, 55, 56]])
    with pytest.raises(ValueError, match="outside"):
        tu.reach_windows(activity, np.array([90]), dt=0.01, duration_s=0.2)


def test_condition_means_average_repetitions_and_refuse_missing_targets():
    per_reach = np.array([[1.0], [3.0], [10.0]])
    np.testing.assert_allclose(tu.condition_means(per_reach, np.array([0, 0, 1]), 2),
                               [[2.0], [10.0]])
    with pytest.raises(ValueError, match="no reaches"):
        tu.condition_means(per_reach, np.array([0, 0, 1]), 3)


# --- tuning significance ------------------------------------------------------------------------

def test_tuned_units_are_significant_and_shuffled_tuning_is_not():
    rng = np.random.default_rng(2)
    positions = tu.center_out_target_positions()
    true = unit(rng.uniform(-np.pi, np.pi, 12)) * 0.5       # 0.05 rate modulation over 0.1 m
    activity, onsets, ids = center_out_recording(rng, cosine_population(true), noise_sd=0.05)
    per_reach = tu.reach_means(activity, onsets)
    tuned = tu.tuning_significance(per_reach, ids, positions, rng)
    assert tuned.n_tuned == 12
    assert np.all(tuned.pd_length > tuned.threshold)
    # Same recordings with the target of each reach shuffled: no relation left. At 99.9 % the
    # expected number of false positives over 5 x 12 units is 0.06.
    false_positives = sum(
        tu.tuning_significance(per_reach, rng.permutation(ids), positions, rng).n_tuned
        for _ in range(5))
    assert false_positives <= 1


def test_untuned_units_are_not_significant():
    rng = np.random.default_rng(3)
    activity, onsets, ids = center_out_recording(rng, lambda k: np.full(12, 0.5), noise_sd=0.05)
    result = tu.tuning_significance(tu.reach_means(activity, onsets), ids,
                                    tu.center_out_target_positions(), rng)
    assert result.n_tuned == 0


def test_shuffle_bootstrap_and_uniform_bootstrap_are_fast_and_reproducible():
    rng = np.random.default_rng(4)
    per_reach = rng.normal(size=(48, 12))
    ids = np.repeat(np.arange(8), 6)
    positions = tu.center_out_target_positions()
    start = time.perf_counter()
    first = tu.tuning_significance(per_reach, ids, positions, np.random.default_rng(9))
    tu.bimodality_test(unit(rng.uniform(0, 6, 12)), rng, n_samples=100_000)
    assert time.perf_counter() - start < 2.0      # measured ~0.1 s for both
    second = tu.tuning_significance(per_reach, ids, positions, np.random.default_rng(9))
    np.testing.assert_array_equal(first.threshold, second.threshold)


# --- predicted PDs ------------------------------------------------------------------------------

# notes §1.2: insertion points in the reference pose (q1 = 0, q2 = pi/2); segment 0 = trunk
# (fixed), 1 = upper arm, 2 = forearm. Used only to check required_contraction's definition.
MUSCLES = [((-0.01, 0.04), 0, (0.29, 0.03), 2), ((0.00, 0.05), 0, (0.10, 0.04), 1),
           ((0.01, -0.05), 0, (0.11, -0.04), 1), ((0.00, -0.04), 0, (0.30, -0.03), 2),
           ((0.20, 0.02), 1, (0.29, 0.03), 2), ((0.20, -0.02), 1, (0.30, -0.03), 2)]


def rotation(angle):
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


def muscle_lengths(q1, q2):
    elbow_ref = np.array([0.3, 0.0])
    elbow = rotation(q1) @ elbow_ref

    def place(point, segment):
        point = np.asarray(point)
        if segment == 0:
            return point
        if segment == 1:
            return rotation(q1) @ point
        return elbow + rotation(q1 + q2 - math.pi / 2) @ (point - elbow_ref)

    return np.array([np.linalg.norm(place(p, sp) - place(d, sd)) for p, sp, d, sd in MUSCLES])


def inverse_kinematics(x, y, l1=0.3, l2=0.3):
    r2 = x * x + y * y
    q2 = math.pi - math.acos((l1 ** 2 + l2 ** 2 - r2) / (2 * l1 * l2))
    return math.atan2(y, x) - math.asin(l2 / math.sqrt(r2) * math.sin(q2)), q2


def test_required_contraction_reproduces_the_notes_matrix_from_the_geometry():
    rest = muscle_lengths(0.0, math.pi / 2)
    np.testing.assert_allclose(rest, [0.30017, 0.10050, 0.10050, 0.30017, 0.09055, 0.10050],
                               atol=1e-5)
    targets = np.array([0.3, 0.3]) + tu.center_out_target_positions()
    lengths = np.column_stack([muscle_lengths(*inverse_kinematics(*t)) for t in targets])
    # the notes print 4 decimals
    np.testing.assert_allclose(tu.required_contraction(rest, lengths),
                               tu.NOTES_REQUIRED_CONTRACTION, atol=6e-5)


def test_predicted_pds_of_one_to_one_and_mixed_connectivity():
    positions = tu.center_out_target_positions()
    v = tu.contraction_directions(tu.NOTES_REQUIRED_CONTRACTION, positions)
    # muscle 1 (anterior deltoid) contracts most towards 90 deg, muscle 2 towards 270 deg (Fig. 2B)
    assert math.degrees(tu.pd_angles(v)[1]) == pytest.approx(90, abs=15)
    assert math.degrees(tu.pd_angles(v)[2]) == pytest.approx(-90, abs=15)
    one_to_one = tu.predicted_pds(v, np.eye(12))
    np.testing.assert_allclose(one_to_one[:6], v)
    np.testing.assert_allclose(one_to_one[6:], -v)          # the duals point the other way
    mixing = np.linalg.qr(np.random.default_rng(5).normal(size=(6, 6)))[0]
    block = np.block([[mixing, -mixing], [-mixing, mixing]])  # the paper's [[R, -R], [-R, R]]
    np.testing.assert_allclose(tu.predicted_pds(v, block)[:6], 2 * mixing @ v)


def test_vector_sum_of_a_single_wedge_points_at_its_target():
    positions = tu.center_out_target_positions()
    means = np.zeros((8, 1))
    means[3] = 2.0
    np.testing.assert_allclose(tu.vector_sum_directions(means, positions),
                               2 * unit([3 * np.pi / 4]))


def test_center_out_population_built_from_the_predictions_has_r2_one():
    rng = np.random.default_rng(6)
    positions = tu.center_out_target_positions()
    predicted = tu.predicted_pds(tu.contraction_directions(tu.NOTES_REQUIRED_CONTRACTION,
                                                           positions), np.eye(12))
    activity, onsets, ids = center_out_recording(rng, cosine_population(predicted))
    result = tu.center_out_tuning(activity, onsets, ids, positions, tu.NOTES_REQUIRED_CONTRACTION,
                                  np.eye(12), rng, n_shuffles=2000, n_uniform=20_000)
    assert result.r2_paper == pytest.approx(1.0, abs=1e-12)
    assert result.r2_original == pytest.approx(1.0, abs=1e-12)
    assert result.n_tuned == 12
    # Each unit and its dual are 180 deg apart, but the six muscle directions (163, 89, -91, -24,
    # -135, 45 deg) spread the doubled angles around the circle: the paper's test over all 12 PDs
    # finds no bimodality, the original's over the 8 long PDs does (notes §4.1 item 5).
    assert not result.bimodality_paper.bimodal
    assert result.bimodality_original.bimodal and result.bimodality_original.n_angles == 8
    # the original PDs are the predictions themselves; the paper's have compressed lengths
    assert result.main_axis_original_deg == pytest.approx(tu.main_axis_deg(predicted, "original"))
    assert result.main_axis_paper_deg == pytest.approx(result.main_axis_original_deg, abs=1.0)


# --- R^2, angles, main axis ---------------------------------------------------------------------

def test_smallest_rotation_wraps_and_the_original_difference_does_not():
    assert tu.smallest_rotation(3.0, -3.0) == pytest.approx(6.0 - 2 * math.pi)
    assert tu.smallest_rotation(-3.0, 3.0) == pytest.approx(2 * math.pi - 6.0)
    # notes §4.1 item 1: min(pi - big - lil, big - lil) when the angles straddle 0
    assert tu.angle_difference_original(3.0, -3.0) == pytest.approx(math.pi)
    assert tu.angle_difference_original(2.0, -2.5) == pytest.approx(math.pi + 0.5)
    assert tu.angle_difference_original(0.5, -0.5) == pytest.approx(1.0)   # correct here
    assert tu.angle_difference_original(-1.0, -2.5) == pytest.approx(1.5)  # and when no straddle


def test_r2_paper_and_original_known_values():
    theta = np.radians([10.0, 50.0, 100.0, 170.0])
    true = unit(theta) * 0.5
    predicted = unit(theta + np.radians([5.0, -5.0, 5.0, -5.0]))
    ss_res = 4 * (0.5 * math.radians(5.0)) ** 2
    ss_tot = float(np.sum((theta - theta.mean()) ** 2))
    assert tu.r_squared(true, predicted, "paper") == pytest.approx(1 - ss_res / ss_tot)
    # the original also scales the total sum of squares by |PD|
    assert tu.r_squared(true, predicted, "original") == pytest.approx(1 - ss_res / (0.25 * ss_tot))
    # a residual across +-180 deg: the paper's rotation is 4 deg, the original's is ~ pi - 0
    across = np.radians([178.0, -60.0, 20.0])
    r2_paper = tu.r_squared(unit(across), unit(across * [-1, 1, 1]), "paper")
    r2_original = tu.r_squared(unit(across), unit(across * [-1, 1, 1]), "original")
    assert r2_paper > 0.99 > r2_original


def test_main_axis_reflects_the_lower_half_plane():
    pds = unit(np.radians([50.0, -130.0, 70.0, -110.0]))
    assert tu.main_axis_deg(pds, "paper") == pytest.approx(60.0)
    assert tu.main_axis_deg(pds, "original") == pytest.approx(60.0)
    # lengths weight the mean: 2 x 40 deg and 1 x 100 deg -> atan2(2 sin40 + sin100, ...)
    weighted = np.vstack([2 * unit([math.radians(-140.0)]), unit([math.radians(100.0)])])
    s40, c40 = math.sin(math.radians(40)), math.cos(math.radians(40))
    expected = math.degrees(math.atan2(2 * s40 + math.sin(math.radians(100)),
                                       2 * c40 + math.cos(math.radians(100))))
    assert tu.main_axis_deg(weighted) == pytest.approx(expected)
    # an angle of exactly 0 is reflected by the original only (theta <= 0)
    assert tu.main_axis_deg(unit([0.0]), "paper") == pytest.approx(0.0)
    assert tu.main_axis_deg(unit([0.0]), "original") == pytest.approx(180.0)


# --- bimodality ---------------------------------------------------------------------------------

def test_two_modes_180_degrees_apart_are_bimodal_and_uniform_angles_are_not():
    rng = np.random.default_rng(7)
    modes = np.concatenate([np.full(6, 0.9), np.full(6, 0.9 - np.pi)]) + rng.normal(0, 0.15, 12)
    result = tu.bimodality_test(unit(modes), rng)
    assert result.bimodal and result.p_value < 0.001
    # 20 sets of 12 uniform angles: at p < 0.001 more than one false positive has probability 2e-4
    positives = sum(tu.bimodality_test(unit(rng.uniform(-np.pi, np.pi, 12)), rng, 20_000).bimodal
                    for _ in range(20))
    assert positives <= 1


def test_bimodality_bootstrap_threshold_matches_the_exact_distribution():
    # For 2 angles r = 1 + cos(2 (phi1 - phi2)) with 2 (phi1 - phi2) uniform on the circle, so the
    # 90th percentile is 1 + cos(0.1 pi) = 1.95106.
    result = tu.bimodality_test(unit([0.0, 1.0]), np.random.default_rng(8), percentile=90)
    assert result.threshold == pytest.approx(1 + math.cos(0.1 * math.pi), abs=0.004)


def test_original_bimodality_uses_long_pds_and_a_lax_threshold():
    assert tu.ORIGINAL_BIMODALITY_THRESHOLD == pytest.approx(3.0349, abs=1e-4)
    rng = np.random.default_rng(9)
    hits = 0
    for _ in range(4000):
        hits += tu.bimodality_original(unit(rng.uniform(-np.pi, np.pi, 12))
                                       * rng.uniform(0.1, 1.0, (12, 1))).bimodal
    # 2 |sum e^{2 i phi}|^2 / N ~ 2 Exp(1) under uniformity: P(> 3.035) = e^-1.517 = 0.22
    assert 0.19 < hits / 4000 < 0.27
    long_and_short = np.vstack([unit([0.3, 0.3 + np.pi]) * 2.0, unit([1.8, 2.4, -0.5])])
    assert tu.bimodality_original(long_and_short).n_angles == 2


# --- PD drift -----------------------------------------------------------------------------------

def test_pd_drift_is_the_unsigned_change_of_angle():
    before = unit(np.radians([0.0, 179.0, -90.0])) * [[1.0], [2.0], [0.3]]
    after = unit(np.radians([3.5, -178.0, -95.0])) * [[5.0], [0.1], [1.0]]
    np.testing.assert_allclose(tu.pd_drift_deg(before, after), [3.5, 3.0, 5.0], atol=1e-10)


def test_bad_inputs_raise_descriptive_errors():
    with pytest.raises(ValueError, match="variant"):
        tu.preferred_directions(np.zeros((8, 2)), tu.center_out_target_positions(), "other")
    with pytest.raises(ValueError, match="collinear"):
        tu.plane_fit_gradients(np.zeros((3, 1)), [[0, 0], [1, 1], [2, 2]])
    with pytest.raises(ValueError, match="spa_to_m_weights"):
        tu.predicted_pds(np.zeros((6, 2)), np.eye(6))
    with pytest.raises(ValueError, match="SS_tot"):
        tu.r_squared(unit([1.0, 1.0]), unit([1.0, 1.2]))
