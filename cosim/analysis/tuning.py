"""Directional tuning of the M units: PD vectors, their significance, prediction and distribution.

Paper: Results "Center-out reaching 2", Methods "Preferred Direction vectors" and "Statistical
tests"; model-notes §4 and §4.1 (what the original analysis computed and where it differs).

Conventions (all functions work on plain arrays):

* ``activity``: (n_samples, n_units), one row per sample, sampled every ``dt`` seconds.
* ``onsets``: sample index of each reach's target onset; ``target_ids``: the target of each reach
  (integers 0..n_targets-1, target k at angle 2*pi*k/n_targets).
* ``target_positions``: (n_targets, 2) target coordinates relative to the center, in metres.
* condition means: (n_targets, n_units), the rate of each unit averaged over the PD window and
  over the repetitions of each target.
* PD vectors: (n_units, 2). Angles are radians in (-pi, pi] unless a name ends in ``_deg``.

Where the paper's definition and the original code's differ, ``variant="paper"`` computes the
paper's text and ``variant="original"`` the code that produced the paper's numbers (notes §4.1);
docs/analysis.md explains each.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PAPER = "paper"
ORIGINAL = "original"
VARIANTS = (PAPER, ORIGINAL)

# notes §1.2: max((l_rest - l_target)/l_rest, 0) for muscles 0..5 (rows) and the targets at
# 0, 45, ..., 315 degrees (columns), radius 0.1 m around (0.3, 0.3); the paper's Fig. 2B.
NOTES_REQUIRED_CONTRACTION = np.array([
    [0.0, 0.0, 0.0051, 0.0296, 0.0334, 0.0104, 0.0, 0.0],
    [0.0287, 0.1375, 0.1686, 0.1286, 0.0281, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.1060, 0.1635, 0.1009],
    [0.0309, 0.0158, 0.0, 0.0, 0.0, 0.0, 0.0166, 0.0326],
    [0.0, 0.0, 0.0, 0.0, 0.0913, 0.1332, 0.0913, 0.0],
    [0.1178, 0.1605, 0.1178, 0.0165, 0.0, 0.0, 0.0, 0.0165],
])

# notes §4.1 item 5: the original's fixed bimodality threshold sqrt(-2 ln(1 - 0.99)).
ORIGINAL_BIMODALITY_THRESHOLD = math.sqrt(-2.0 * math.log(0.01))


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")


def _as_pd_array(pds, name: str = "pds") -> np.ndarray:
    pds = np.asarray(pds, dtype=float)
    if pds.ndim != 2 or pds.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n_units, 2), got {pds.shape}")
    return pds


def _as_positions(target_positions) -> np.ndarray:
    positions = np.asarray(target_positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 2 or positions.shape[0] < 3:
        raise ValueError("target_positions must have shape (n_targets >= 3, 2), "
                         f"got {positions.shape}")
    return positions


def center_out_target_positions(n_targets: int = 8, radius: float = 0.1) -> np.ndarray:
    """Target k at angle 2*pi*k/n_targets and distance ``radius`` (m) from the center.

    Returns (n_targets, 2) coordinates relative to the center (notes §3.8: 8 targets, 0.1 m).
    """
    if n_targets < 3 or radius <= 0:
        raise ValueError(f"need n_targets >= 3 and radius > 0, got {n_targets}, {radius}")
    angles = 2.0 * np.pi * np.arange(n_targets) / n_targets
    return radius * np.column_stack([np.cos(angles), np.sin(angles)])


# --- windows and averages ---------------------------------------------------------------------

def reach_windows(activity, onsets, dt: float, duration_s: float,
                  start_s: float = 0.0) -> np.ndarray:
    """Samples [onset + start_s, onset + start_s + duration_s) of every reach.

    ``activity`` is (n_samples, n_units) sampled every ``dt`` s; returns
    (n_reaches, n_window, n_units) with n_window = round(duration_s / dt).
    """
    activity = np.asarray(activity, dtype=float)
    if activity.ndim != 2:
        raise ValueError(f"activity must have shape (n_samples, n_units), got {activity.shape}")
    if dt <= 0 or duration_s <= 0 or start_s < 0:
        raise ValueError(f"need dt > 0, duration_s > 0, start_s >= 0; got {dt}, {duration_s}, "
                         f"{start_s}")
    onsets = np.asarray(onsets)
    if onsets.ndim != 1 or not np.issubdtype(onsets.dtype, np.integer):
        raise ValueError("onsets must be a 1-D array of integer sample indices")
    n_window = int(round(duration_s / dt))
    offset = int(round(start_s / dt))
    if n_window < 1:
        raise ValueError(f"window of {duration_s} s is shorter than one sample of {dt} s")
    first = onsets + offset
    if first.size and (first.min() < 0 or first.max() + n_window > activity.shape[0]):
        raise ValueError(f"a window of {n_window} samples starting {offset} samples after an "
                         f"onset runs outside the {activity.shape[0]} recorded samples")
    index = first[:, None] + np.arange(n_window)[None, :]
    return activity[index]


def reach_means(activity, onsets, dt: float = 0.01, window_s: float = 4.0,
                start_s: float = 0.0) -> np.ndarray:
    """Mean rate of each unit in each reach's PD window: (n_reaches, n_units).

    The PD window is 4 s from target onset (Methods "Preferred Direction vectors"; notes §4).
    """
    return reach_windows(activity, onsets, dt, window_s, start_s).mean(axis=1)


def _target_ids(target_ids, n_reaches: int, n_targets: int) -> np.ndarray:
    ids = np.asarray(target_ids)
    if ids.shape != (n_reaches,) or not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"target_ids must be {n_reaches} integers, got shape {ids.shape}")
    if ids.size == 0:
        raise ValueError("no reaches given")
    if ids.min() < 0 or ids.max() >= n_targets:
        raise ValueError(f"target_ids must lie in 0..{n_targets - 1}")
    return ids


def condition_means(per_reach, target_ids, n_targets: int) -> np.ndarray:
    """Average over the repetitions of each target.

    ``per_reach`` is (n_reaches, ...) (for instance reach means, or reach windows); returns
    (n_targets, ...). Every target needs at least one reach.
    """
    per_reach = np.asarray(per_reach, dtype=float)
    ids = _target_ids(target_ids, per_reach.shape[0], n_targets)
    counts = np.bincount(ids, minlength=n_targets)
    if np.any(counts == 0):
        raise ValueError(f"targets {np.flatnonzero(counts == 0).tolist()} have no reaches")
    sums = np.zeros((n_targets,) + per_reach.shape[1:])
    np.add.at(sums, ids, per_reach)
    return sums / counts.reshape((n_targets,) + (1,) * (per_reach.ndim - 1))


# --- PD vectors -------------------------------------------------------------------------------

def _gradient_operator(target_positions) -> np.ndarray:
    """(2, n_targets) matrix taking the condition means to the least-squares slopes (a, b)."""
    positions = _as_positions(target_positions)
    design = np.column_stack([positions, np.ones(len(positions))])
    if np.linalg.matrix_rank(design) < 3:
        raise ValueError("target positions are collinear: no plane can be fitted")
    return np.linalg.pinv(design)[:2]


def plane_fit_gradients(cond_means, target_positions) -> np.ndarray:
    """Slopes (a, b) of the least-squares plane rate ~ a*x + b*y + c over the targets.

    ``cond_means`` is (n_targets, n_units); returns (n_units, 2), in rate units per metre.
    This is the original code's PD vector (notes §4).
    """
    cond_means = np.asarray(cond_means, dtype=float)
    operator = _gradient_operator(target_positions)
    if cond_means.ndim != 2 or cond_means.shape[0] != operator.shape[1]:
        raise ValueError(f"cond_means must be (n_targets={operator.shape[1]}, n_units), got "
                         f"{cond_means.shape}")
    return (operator @ cond_means).T


def preferred_directions(cond_means, target_positions, variant: str = PAPER) -> np.ndarray:
    """PD vectors of the units, (n_units, 2).

    ``paper``: the projection on the XY plane of the unit normal of the fitted plane, pointing
    from the plane towards the XY plane (Methods "Preferred Direction vectors"): (a, b)/sqrt(1 +
    a^2 + b^2), dimensionless and shorter than 1. ``original``: the slopes (a, b) themselves
    (notes §4). Both have the same angle; only the lengths differ.
    """
    _check_variant(variant)
    gradients = plane_fit_gradients(cond_means, target_positions)
    if variant == ORIGINAL:
        return gradients
    return gradients / np.sqrt(1.0 + np.sum(gradients ** 2, axis=1, keepdims=True))


def pd_angles(pds) -> np.ndarray:
    """Angles of PD vectors in (-pi, pi]."""
    pds = _as_pd_array(pds)
    return np.arctan2(pds[:, 1], pds[:, 0])


@dataclass(frozen=True)
class TuningSignificance:
    """Outcome of the target-shuffle bootstrap (Methods "Statistical tests")."""
    pd_length: np.ndarray   # |(a, b)| of each unit's true PD (rate units per metre)
    threshold: np.ndarray   # the given percentile of the shuffled |(a, b)|, per unit
    tuned: np.ndarray       # bool, |PD| >= threshold
    n_shuffles: int

    @property
    def n_tuned(self) -> int:
        return int(np.count_nonzero(self.tuned))


def tuning_significance(per_reach, target_ids, target_positions, rng: np.random.Generator,
                        n_shuffles: int = 10_000, percentile: float = 99.9) -> TuningSignificance:
    """Bootstrap test of directional tuning by shuffling which target each reach went to.

    ``per_reach`` is (n_reaches, n_units) (see ``reach_means``). For each shuffle the reach-target
    assignment is permuted, the condition means and PDs recomputed; a unit is tuned when its true
    |PD| is at least the ``percentile`` of its shuffled |PD|s (the original's ``>=``, notes §4).
    Both PD variants are monotonic in |(a, b)|, so this verdict holds for both.
    """
    per_reach = np.asarray(per_reach, dtype=float)
    if per_reach.ndim != 2:
        raise ValueError(f"per_reach must be (n_reaches, n_units), got {per_reach.shape}")
    if n_shuffles < 1 or not 0 < percentile < 100:
        raise ValueError(f"need n_shuffles >= 1 and 0 < percentile < 100, got {n_shuffles}, "
                         f"{percentile}")
    operator = _gradient_operator(target_positions)
    n_targets = operator.shape[1]
    ids = _target_ids(target_ids, per_reach.shape[0], n_targets)
    counts = np.bincount(ids, minlength=n_targets).astype(float)
    if np.any(counts == 0):
        raise ValueError(f"targets {np.flatnonzero(counts == 0).tolist()} have no reaches")

    true_length = np.linalg.norm(operator @ condition_means(per_reach, ids, n_targets), axis=0)
    # Permutations keep each target's repetition count, so the means are one-hot sums / counts.
    # Each (target, reach) weight is fed straight into the gradient operator: (S, 2, R).
    shuffled_ids = rng.permuted(np.broadcast_to(ids, (n_shuffles, ids.size)), axis=1)
    weights = operator / counts[None, :]                       # (2, K)
    reach_weights = weights[:, shuffled_ids]                   # (2, S, R)
    shuffled_length = np.linalg.norm(reach_weights @ per_reach, axis=0)   # (S, U)
    threshold = np.percentile(shuffled_length, percentile, axis=0)
    return TuningSignificance(pd_length=true_length, threshold=threshold,
                              tuned=true_length >= threshold, n_shuffles=n_shuffles)


# --- predicted PDs ----------------------------------------------------------------------------

def required_contraction(rest_lengths, target_lengths) -> np.ndarray:
    """Required contraction of each muscle for each target: max((l_rest - l_target)/l_rest, 0).

    ``rest_lengths`` (n_muscles,) at the center; ``target_lengths`` (n_muscles, n_targets).
    Notes §1.2; the paper's Fig. 2B and the bracket [.]_+ of Methods "Preferred Direction
    vectors".
    """
    rest = np.asarray(rest_lengths, dtype=float)
    target = np.asarray(target_lengths, dtype=float)
    if rest.ndim != 1 or target.ndim != 2 or target.shape[0] != rest.shape[0]:
        raise ValueError(f"need rest_lengths (n_muscles,) and target_lengths (n_muscles, "
                         f"n_targets); got {rest.shape} and {target.shape}")
    if np.any(rest <= 0):
        raise ValueError("rest lengths must be positive")
    return np.maximum((rest[:, None] - target) / rest[:, None], 0.0)


def vector_sum_directions(cond_means, target_positions) -> np.ndarray:
    """Sum over targets of each column's value times the unit vector r_k towards target k.

    ``cond_means`` (n_targets, n_units) -> (n_units, 2). This is the paper's "sum of wedges taken
    as vectors": the direction of maximum contraction of Fig. 2B and the muscle PDs of Fig. 2C.
    """
    positions = _as_positions(target_positions)
    cond_means = np.asarray(cond_means, dtype=float)
    if cond_means.ndim != 2 or cond_means.shape[0] != positions.shape[0]:
        raise ValueError(f"cond_means must be (n_targets={positions.shape[0]}, n_units), got "
                         f"{cond_means.shape}")
    norms = np.linalg.norm(positions, axis=1, keepdims=True)
    if np.any(norms == 0):
        raise ValueError("a target sits on the center: its direction is undefined")
    return cond_means.T @ (positions / norms)


def contraction_directions(contraction, target_positions) -> np.ndarray:
    """v_i = sum_k [(l0_i - l_ik)/l0_i]_+ r_k of each muscle (Methods "Preferred Direction
    vectors").

    ``contraction`` is the (n_muscles, n_targets) matrix of ``required_contraction``; returns
    (n_muscles, 2).
    """
    contraction = np.asarray(contraction, dtype=float)
    if contraction.ndim != 2:
        raise ValueError(f"contraction must be (n_muscles, n_targets), got {contraction.shape}")
    return vector_sum_directions(contraction.T, target_positions)


def predicted_pds(contraction_dirs, spa_to_m_weights) -> np.ndarray:
    """Predicted PD d_j = sum_i (W[j, i] - W[j, i + n]) v_i of each M unit.

    ``contraction_dirs`` (n, 2) are the v_i of the n muscles; ``spa_to_m_weights`` W is
    (n_M, 2n), W[j, s] the weight from S_PA unit s to M unit j. S_PA unit i + n carries the error
    of muscle i with the opposite sign, so its direction is -v_i (the paper's sum over i = 0..5,
    extended to the dual units as the original code does, notes §4). For one-to-one
    configurations W is the identity: units 0..n-1 get v_i, their duals -v_i.
    """
    dirs = _as_pd_array(contraction_dirs, "contraction_dirs")
    weights = np.asarray(spa_to_m_weights, dtype=float)
    n = dirs.shape[0]
    if weights.ndim != 2 or weights.shape[1] != 2 * n:
        raise ValueError(f"spa_to_m_weights must be (n_M, {2 * n}), got {weights.shape}")
    return (weights[:, :n] - weights[:, n:]) @ dirs


# --- angles, R^2, main axis, bimodality, drift ------------------------------------------------

def smallest_rotation(a, b) -> np.ndarray:
    """Signed angle of the smallest rotation taking angle b to angle a, in [-pi, pi)."""
    return np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + np.pi,
                  2.0 * np.pi) - np.pi


def angle_difference_original(a, b) -> np.ndarray:
    """The original code's unsigned angle difference (notes §4.1 item 1), kept for comparison.

    With big = max(a, b) and lil = min(a, b): if lil < 0 < big it returns
    min(pi - big - lil, big - lil), else big - lil. The first branch is not the smallest rotation
    (that would be min(2 pi - (big - lil), big - lil)): for a = 3, b = -3 it gives pi, not 0.28.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    big = np.maximum(a, b)
    lil = np.minimum(a, b)
    straddle = (lil < 0) & (big > 0)
    return np.where(straddle, np.minimum(np.pi - big - lil, big - lil), big - lil)


def r_squared(true_pds, predicted, variant: str = PAPER) -> float:
    """Coefficient of determination of the predicted PD angles (Methods "Statistical tests").

    Residual eps_j = angle of the true PD minus angle of the prediction, scaled by |true PD_j|;
    SS_res = sum eps_j^2 and R^2 = 1 - SS_res/SS_tot.

    ``paper``: eps_j uses the smallest rotation; SS_tot = sum (theta_j - mean theta)^2 with
    angles in (-pi, pi], unscaled (so R^2 depends on the PD length scale: use the paper's
    dimensionless PDs). ``original`` (notes §4.1 item 1): both the residuals and the deviations
    from the plain mean angle use ``angle_difference_original`` and are scaled by |PD|.
    """
    _check_variant(variant)
    true_pds = _as_pd_array(true_pds, "true_pds")
    predicted = _as_pd_array(predicted, "predicted")
    if true_pds.shape != predicted.shape:
        raise ValueError(f"true_pds {true_pds.shape} and predicted {predicted.shape} differ")
    theta = pd_angles(true_pds)
    theta_pred = pd_angles(predicted)
    lengths = np.linalg.norm(true_pds, axis=1)
    if variant == PAPER:
        residuals = smallest_rotation(theta, theta_pred) * lengths
        deviations = theta - theta.mean()
    else:
        residuals = angle_difference_original(theta_pred, theta) * lengths
        deviations = angle_difference_original(theta, theta.mean()) * lengths
    ss_tot = float(np.sum(deviations ** 2))
    if ss_tot == 0.0:
        raise ValueError("all PD angles are equal (SS_tot = 0): R^2 is undefined")
    return 1.0 - float(np.sum(residuals ** 2)) / ss_tot


def main_axis_deg(pds, variant: str = PAPER) -> float:
    """Angle of the main axis of the PD distribution, in degrees (Methods "Preferred Direction
    vectors").

    Angles in the lower half plane are reflected by +pi (``paper``: theta < 0; ``original``:
    theta <= 0), then theta_main = atan2(sum r_i sin theta*_i, sum r_i cos theta*_i).
    """
    _check_variant(variant)
    pds = _as_pd_array(pds)
    theta = pd_angles(pds)
    lengths = np.linalg.norm(pds, axis=1)
    lower = theta < 0 if variant == PAPER else theta <= 0
    reflected = np.where(lower, theta + np.pi, theta)
    return math.degrees(math.atan2(np.sum(lengths * np.sin(reflected)),
                                   np.sum(lengths * np.cos(reflected))))


def bimodal_rayleigh_r(angles) -> np.ndarray:
    """Modified Rayleigh r = (1/N) [(sum cos 2 phi)^2 + (sum sin 2 phi)^2] along the last axis.

    The paper prints cos twice; the statistic of Lillicrap & Scott (2013) uses sin and cos
    (notes §4.1 item 5).
    """
    angles = np.asarray(angles, dtype=float)
    n = angles.shape[-1]
    if n == 0:
        raise ValueError("no angles given")
    return (np.sum(np.cos(2 * angles), axis=-1) ** 2
            + np.sum(np.sin(2 * angles), axis=-1) ** 2) / n


@dataclass(frozen=True)
class BimodalityTest:
    r: float            # the statistic of the variant
    threshold: float    # value r must exceed
    p_value: float      # bootstrap p (paper); nan for the original's fixed threshold
    bimodal: bool
    n_angles: int       # how many PDs entered the statistic


def bimodality_test(pds, rng: np.random.Generator, n_samples: int = 100_000,
                    percentile: float = 99.9) -> BimodalityTest:
    """The paper's bimodality test (Methods "Statistical tests").

    r over the angles of all PDs, against the ``percentile`` of r computed ``n_samples`` times from
    as many angles drawn uniformly on (0, pi). p = fraction of uniform r at least as large.
    """
    angles = pd_angles(pds)
    if n_samples < 1 or not 0 < percentile < 100:
        raise ValueError(f"need n_samples >= 1 and 0 < percentile < 100, got {n_samples}, "
                         f"{percentile}")
    r = float(bimodal_rayleigh_r(angles))
    null = bimodal_rayleigh_r(rng.uniform(0.0, np.pi, size=(n_samples, angles.size)))
    threshold = float(np.percentile(null, percentile))
    return BimodalityTest(r=r, threshold=threshold, p_value=float(np.mean(null >= r)),
                          bimodal=r > threshold, n_angles=angles.size)


def bimodality_original(pds) -> BimodalityTest:
    """The original code's bimodality check (notes §4.1 item 5), kept for comparison.

    Only the PDs longer than the mean PD length enter; r = 2 |sum exp(2 i phi)|^2 / N against the
    fixed threshold sqrt(-2 ln 0.01) ~ 3.03 (about p = 0.22 under uniformity).
    """
    pds = _as_pd_array(pds)
    lengths = np.linalg.norm(pds, axis=1)
    angles = pd_angles(pds)[lengths > lengths.mean()]
    if angles.size == 0:
        raise ValueError("all PDs have the same length: none is longer than the mean")
    r = 2.0 * float(bimodal_rayleigh_r(angles))
    return BimodalityTest(r=r, threshold=ORIGINAL_BIMODALITY_THRESHOLD, p_value=float("nan"),
                          bimodal=r > ORIGINAL_BIMODALITY_THRESHOLD, n_angles=angles.size)


def pd_drift_deg(pds_before, pds_after) -> np.ndarray:
    """Unsigned change of each PD angle, in degrees in [0, 180] (Results "Center-out reaching 2").

    Works for the M units' PDs and for the muscles' PDs of Fig. 2C alike.
    """
    before = _as_pd_array(pds_before, "pds_before")
    after = _as_pd_array(pds_after, "pds_after")
    if before.shape != after.shape:
        raise ValueError(f"pds_before {before.shape} and pds_after {after.shape} differ")
    return np.degrees(np.abs(smallest_rotation(pd_angles(after), pd_angles(before))))


# --- everything of one center-out run ---------------------------------------------------------

@dataclass(frozen=True)
class CenterOutTuning:
    """All tuning statistics of one center-out run, in both variants where they differ."""
    cond_means: np.ndarray          # (n_targets, n_units)
    pds_paper: np.ndarray           # (n_units, 2), dimensionless
    pds_original: np.ndarray        # (n_units, 2), rate per metre
    predicted: np.ndarray           # (n_units, 2)
    significance: TuningSignificance
    r2_paper: float
    r2_original: float
    main_axis_paper_deg: float
    main_axis_original_deg: float
    bimodality_paper: BimodalityTest
    bimodality_original: BimodalityTest

    @property
    def n_tuned(self) -> int:
        return self.significance.n_tuned


def center_out_tuning(activity, onsets, target_ids, target_positions, contraction,
                      spa_to_m_weights, rng: np.random.Generator, *, dt: float = 0.01,
                      window_s: float = 4.0, n_shuffles: int = 10_000,
                      n_uniform: int = 100_000) -> CenterOutTuning:
    """PDs, tuning significance, predicted-PD R^2, main axis and bimodality of one run.

    ``activity`` (n_samples, n_units) of the M units every ``dt`` s; ``onsets`` and ``target_ids``
    per reach; ``target_positions`` (n_targets, 2) relative to the center; ``contraction`` the
    (n_muscles, n_targets) required-contraction matrix; ``spa_to_m_weights`` the realised
    S_PA -> M matrix (n_units, 2 n_muscles). The paper variant uses the paper's PDs, the original
    variant the original's PDs (docs/analysis.md).
    """
    positions = _as_positions(target_positions)
    per_reach = reach_means(activity, onsets, dt=dt, window_s=window_s)
    means = condition_means(per_reach, target_ids, positions.shape[0])
    pds_paper = preferred_directions(means, positions, PAPER)
    pds_original = preferred_directions(means, positions, ORIGINAL)
    predicted = predicted_pds(contraction_directions(contraction, positions), spa_to_m_weights)
    if predicted.shape != pds_paper.shape:
        raise ValueError(f"{predicted.shape[0]} predicted PDs for {pds_paper.shape[0]} units")
    return CenterOutTuning(
        cond_means=means, pds_paper=pds_paper, pds_original=pds_original, predicted=predicted,
        significance=tuning_significance(per_reach, target_ids, positions, rng, n_shuffles),
        r2_paper=r_squared(pds_paper, predicted, PAPER),
        r2_original=r_squared(pds_original, predicted, ORIGINAL),
        main_axis_paper_deg=main_axis_deg(pds_paper, PAPER),
        main_axis_original_deg=main_axis_deg(pds_original, ORIGINAL),
        bimodality_paper=bimodality_test(pds_paper, rng, n_uniform),
        bimodality_original=bimodality_original(pds_original))
