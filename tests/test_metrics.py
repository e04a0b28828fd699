"""cosim.core.metrics on constructed runs whose answers are known (written through RunWriter)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.core.metrics import presentation_errors, reach_profiles, summarize
from cosim.core.record import RunWriter, load_run

ROWS_PER_S = 100  # 10 ms rows; times are k / 100 so presentation boundaries fall exactly on rows
# float32 storage of positions ~0.6 m: resolution ~4e-8 m, so 1e-6 m is a safe equality tolerance
TOL_M = 1e-6


def orbit(target, distance):
    """Hand circling ``target`` at ``distance`` (scalar or function of time since onset)."""
    def hand(t_rel):
        d = distance(t_rel) if callable(distance) else np.full_like(t_rel, distance)
        angle = 2 * math.pi * t_rel / 3.0
        return np.asarray(target) + d[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    return hand


def build_run(path, segments):
    """segments: (phase, duration_s, target_xy, target_id, hand(t_rel) -> (n, 2)) in order."""
    names = ["hand_x", "hand_y", "q_shoulder", "q_elbow"]
    with RunWriter(path, meta={"config": "test"}, unit_names=["S_P0", "M0"], weight_names=["w"],
                   plant_signal_names=names, block_dt=1 / ROWS_PER_S, chunk_rows=128) as writer:
        k0 = 0
        for index, (phase, duration, target, target_id, hand_fn) in enumerate(segments):
            n = round(duration * ROWS_PER_S)
            hand = hand_fn(np.arange(n) / ROWS_PER_S)
            for j in range(n):
                writer.append_block((k0 + j) / ROWS_PER_S, [0.5, 0.2], [0.1],
                                    [hand[j, 0], hand[j, 1], 0.0, 1.5], target, np.zeros(6))
            writer.add_presentation(index=index, phase=phase, t_start=k0 / ROWS_PER_S,
                                    t_end=(k0 + n) / ROWS_PER_S, target_xy=target,
                                    target_id=target_id)
            k0 += n
    return load_run(path)


def training(distances, duration=1.0):
    targets = [(0.2 + 0.02 * i, 0.35 - 0.01 * i) for i in range(len(distances))]
    return [("train", duration, tgt, -1, orbit(tgt, d)) for tgt, d in zip(targets, distances)]


def test_presentation_errors_are_the_constant_distances(tmp_path):
    # A row at t == t_end belongs to the next presentation ([t_start, t_end)); counting it in
    # the earlier one would shift that mean by (d_next - d)/100 >= 4e-4 m, far above TOL_M.
    distances = [0.30, 0.20, 0.12, 0.08, 0.05, 0.06, 0.07, 0.09]
    run = build_run(tmp_path / "run.h5", training(distances))
    np.testing.assert_allclose(presentation_errors(run), distances, atol=TOL_M)
    s = summarize(run)
    assert s["error_last4_m"] == pytest.approx(np.mean(distances[-4:]), abs=TOL_M)
    assert s["learned"] is True
    assert s["first_success"] == 3 and s["failed_reaches"] == 3
    assert s["n_training_presentations"] == 8 and s["last4_count"] == 4
    assert s["simulated_s"] == pytest.approx(8.0, abs=1e-9)
    assert s["center_out_error_cm"] is None and s["n_reaches"] == 0
    json.dumps(s, allow_nan=False)  # summary.json must be strict JSON


@pytest.mark.parametrize("last4, learned", [((0.0995,) * 4, True), ((0.1005,) * 4, False),
                                            ((0.05, 0.05, 0.05, 0.2495), True),
                                            ((0.05, 0.05, 0.05, 0.2505), False)])
def test_learned_is_the_last_four_mean_below_10_cm(tmp_path, last4, learned):
    # Earlier presentations (far off, then under 10 cm) must not enter the criterion.
    run = build_run(tmp_path / "run.h5", training([0.4, 0.01] + list(last4)))
    s = summarize(run)
    assert s["error_last4_m"] == pytest.approx(np.mean(last4), abs=TOL_M)
    assert s["learned"] is learned


def test_failed_reaches_edge_cases(tmp_path):
    first = summarize(build_run(tmp_path / "a.h5", training([0.09, 0.3, 0.3, 0.3, 0.3])))
    assert (first["first_success"], first["failed_reaches"], first["learned"]) == (0, 0, False)

    never = summarize(build_run(tmp_path / "b.h5", training([0.3, 0.2, 0.15, 0.11, 0.1001])))
    assert never["first_success"] is None and never["failed_reaches"] == 5

    short = summarize(build_run(tmp_path / "c.h5", training([0.2, 0.04])))
    assert short["last4_count"] == 2
    assert short["error_last4_m"] == pytest.approx(0.12, abs=TOL_M)
    assert short["failed_reaches"] == 1


def test_center_out_errors_are_row_weighted_means(tmp_path):
    center, t1, t2 = (0.3, 0.3), (0.4, 0.3), (0.3, 0.4)
    late_drop = lambda t: np.where(t < 2.0, 0.05, 0.01)  # noqa: E731
    segments = training([0.05, 0.05]) + [
        ("center", 1.0, center, -2, orbit(center, 0.01)),
        ("target", 3.0, t1, 0, orbit(t1, 0.03)),
        ("center", 1.0, center, -2, orbit(center, 0.01)),
        ("target", 3.0, t2, 2, orbit(t2, late_drop)),
    ]
    s = summarize(build_run(tmp_path / "run.h5", segments))
    # rows: 100 × 1 cm, 300 × 3 cm, 100 × 1 cm, 200 × 5 cm + 100 × 1 cm (mean of the 4
    # presentation means would be 2.17 cm instead of 2.75 cm)
    assert s["center_out_error_cm"] == pytest.approx(100 * 22 / 800, abs=1e-4)
    assert s["center_out_target_phase_error_cm"] == pytest.approx(100 * 0.02 / 0.6, abs=1e-4)
    assert s["center_out_center_phase_error_cm"] == pytest.approx(1.0, abs=1e-4)
    assert s["center_out_target_final_1s_error_cm"] == pytest.approx(2.0, abs=1e-4)
    assert s["n_reaches"] == 2 and s["n_training_presentations"] == 2
    assert s["training_errors_m"] == pytest.approx([0.05, 0.05], abs=TOL_M)


def test_reach_profiles_of_a_constant_speed_approach(tmp_path):
    center = np.array([0.3, 0.3])
    speed = 0.05  # m/s along the line to the target for 1 s, then still at 5 cm

    def approach(target):
        direction = (np.asarray(target) - center) / 0.1
        return lambda t: center + (speed * np.minimum(t, 1.0))[:, None] * direction

    t3, t5 = tuple(center + 0.1 * np.array([-1, 1]) / math.sqrt(2)), tuple(center - [0, 0.1])
    segments = [("center", 1.0, tuple(center), -2, orbit(center, 0.0)),
                ("target", 2.0, t3, 3, approach(t3)),
                ("center", 1.0, tuple(center), -2, lambda t: np.tile(center, (t.size, 1))),
                ("target", 2.0, t5, 5, approach(t5))]
    run = build_run(tmp_path / "run.h5", segments)
    prof = reach_profiles(run, duration=3.0)
    assert prof["distance_m"].shape == (2, 300) and prof["hand_xy"].shape == (2, 300, 2)
    np.testing.assert_array_equal(prof["target_ids"], [3, 5])
    np.testing.assert_array_equal(prof["presentation_index"], [1, 3])
    np.testing.assert_allclose(prof["target_xy"], [t3, t5])
    t_rel = np.arange(200) / ROWS_PER_S
    np.testing.assert_allclose(prof["time_s"][:, :200], np.tile(t_rel, (2, 1)), atol=1e-9)
    np.testing.assert_allclose(prof["t_axis_s"], np.arange(300) / ROWS_PER_S, atol=1e-9)
    expected = 0.1 - speed * np.minimum(t_rel, 1.0)
    np.testing.assert_allclose(prof["distance_m"][:, :200], np.tile(expected, (2, 1)), atol=TOL_M)
    # central differences are exact on straight segments; skip the onset and the 1 s kink rows
    moving, still = slice(1, 100), slice(101, 199)
    np.testing.assert_allclose(prof["speed_m_s"][:, moving], speed, atol=1e-4)
    np.testing.assert_allclose(prof["speed_m_s"][:, still], 0.0, atol=1e-4)
    # the requested 3 s exceed the 2 s reaches: padded with NaN, not with the next presentation
    assert np.isnan(prof["distance_m"][:, 200:]).all() and np.isnan(prof["time_s"][:, 200:]).all()


def test_reach_profiles_rejects_a_bad_duration(tmp_path):
    run = build_run(tmp_path / "run.h5", training([0.1]))
    with pytest.raises(ValueError, match="duration"):
        reach_profiles(run, duration=0.0)
    assert reach_profiles(run)["distance_m"].shape == (0, 500)
