"""jPCA (cosim.analysis.jpca) on synthetic populations with known rotational structure."""
import numpy as np
import pytest

from cosim.analysis import jpca as jp

J, T, N, DT = 8, 50, 12, 0.01        # 8 conditions, 0.5 s at 10 ms, 12 M units


def rotating_population(seed, frequency_hz=1.5, decay_amplitude=0.15, offset=0.3):
    """A rotation in the plane of Q[:, :2], phase 2 pi j / J for condition j, plus decaying
    (non-rotational) components of condition-dependent size in the other 10 dimensions."""
    rng = np.random.default_rng(seed)
    basis = np.linalg.qr(rng.normal(size=(N, N)))[0]
    t = np.arange(T) * DT
    omega = 2 * np.pi * frequency_hz
    phases = 2 * np.pi * np.arange(J) / J
    sizes = rng.normal(0.0, decay_amplitude, size=(J, N - 2))
    taus = rng.uniform(0.1, 0.5, size=N - 2)
    traces = np.empty((J, T, N))
    for j in range(J):
        rotation = (np.outer(np.cos(omega * t + phases[j]), basis[:, 0])
                    + np.outer(np.sin(omega * t + phases[j]), basis[:, 1]))
        traces[j] = rotation + (sizes[j] * np.exp(-t[:, None] / taus)) @ basis[:, 2:].T
    return traces + offset, basis


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pure_rotation_fills_the_first_plane(seed):
    traces, basis = rotating_population(seed)
    result = jp.jpca_analysis(traces, DT)
    # rotation variance 1 per sample against ~0.05-0.1 for the decays
    assert result.variance_fraction > 0.9
    assert result.rotation_frequency_hz == pytest.approx(1.5, rel=0.01)
    # the plane is the rotation's: cosines of the principal angles near 1
    assert np.linalg.svd(result.plane.T @ basis[:, :2], compute_uv=False).min() > 0.99
    np.testing.assert_allclose(result.plane.T @ result.plane, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(result.m_skew, -result.m_skew.T)
    assert result.r2_skew > 0.95


def test_random_walks_put_much_less_variance_in_the_first_plane():
    rotation = jp.jpca_analysis(rotating_population(0)[0], DT).variance_fraction
    for seed in range(5):
        walks = np.cumsum(np.random.default_rng(seed).normal(size=(J, T, N)), axis=1)
        result = jp.jpca_analysis(walks, DT)
        assert result.variance_fraction < 0.3 < rotation
        assert result.r2_skew < 0.2          # white increments: no linear dynamics to fit


def test_projected_trajectories_turn_counterclockwise_whatever_the_direction():
    traces, _ = rotating_population(3)
    for data in (traces, traces[:, ::-1]):       # time reversal reverses the rotation
        projections = jp.jpca_analysis(data, DT).projections
        assert projections.shape == (J, T, 2)
        turned = np.unwrap(np.arctan2(projections[..., 1], projections[..., 0]), axis=1)
        # 1.5 Hz over 0.49 s is 4.62 rad in every condition
        np.testing.assert_allclose(turned[:, -1] - turned[:, 0], 2 * np.pi * 1.5 * 0.49, rtol=0.02)


def test_skew_fit_recovers_a_known_skew_matrix():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(5, 5))
    skew = a - a.T
    states = rng.normal(size=(200, 5))
    np.testing.assert_allclose(jp.fit_skew_symmetric(states, states @ skew), skew, atol=1e-10)


def vectorised_skew_lstsq(states, derivatives):
    """Churchland et al.'s vectorised form, solved by lstsq (minimum norm): the reference."""
    n = states.shape[1]
    rows, cols = np.triu_indices(n, k=1)
    design = np.zeros(states.shape + (rows.size,))
    design[:, cols, np.arange(rows.size)] = states[:, rows]
    design[:, rows, np.arange(rows.size)] = -states[:, cols]
    k = np.linalg.lstsq(design.reshape(-1, rows.size), derivatives.reshape(-1), rcond=None)[0]
    m = np.zeros((n, n))
    m[rows, cols], m[cols, rows] = k, -k
    return m


@pytest.mark.parametrize("rank", [2, 5, 12])
def test_skew_fit_equals_the_vectorised_minimum_norm_solution(rank):
    rng = np.random.default_rng(rank)
    states = rng.normal(size=(300, rank)) @ rng.normal(size=(rank, N))
    derivatives = rng.normal(size=(300, N))
    np.testing.assert_allclose(jp.fit_skew_symmetric(states, derivatives),
                               vectorised_skew_lstsq(states, derivatives), atol=1e-12)


def test_original_eigenvalue_share_of_a_pure_rotation_is_2_1_over_2():
    # One pair +-i omega and ten zero eigenvalues: |lambda_0| / (2 |lambda_0| / 2.1) = 1.05.
    traces, _ = rotating_population(5, decay_amplitude=0.0)
    result = jp.jpca_analysis(traces, DT)
    assert result.eigenvalue_share_original == pytest.approx(1.05, abs=1e-9)
    assert result.variance_fraction == pytest.approx(1.0, abs=1e-9)


def test_condition_order_matters_only_to_the_original_variant():
    # The original differentiates across condition boundaries (notes §4.1 item 3).
    traces, _ = rotating_population(6)
    order = np.random.default_rng(6).permutation(J)
    first, shuffled = jp.jpca_analysis(traces, DT), jp.jpca_analysis(traces[order], DT)
    assert shuffled.variance_fraction == pytest.approx(first.variance_fraction, abs=1e-9)
    assert abs(shuffled.eigenvalue_share_original - first.eigenvalue_share_original) > 1e-3


def test_condition_average_traces_window_and_average():
    n_units = 2
    activity = np.zeros((1000, n_units))
    onsets = np.array([100, 300, 500, 700])
    ids = np.array([0, 1, 0, 1])
    for onset, value in zip(onsets, [1.0, 10.0, 3.0, 20.0]):
        activity[onset:onset + 100] = value
    traces = jp.condition_average_traces(activity, onsets, ids, 2, dt=0.01,
                                         start_s=0.05, duration_s=0.5)
    assert traces.shape == (2, 50, n_units)
    np.testing.assert_allclose(traces[:, :, 0], [[2.0] * 50, [15.0] * 50])


def test_traces_without_differences_between_conditions_are_refused():
    with pytest.raises(ValueError, match="do not differ"):
        jp.jpca_analysis(np.ones((J, T, N)), DT)
