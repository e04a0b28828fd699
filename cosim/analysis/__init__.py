"""The paper's analyses as pure functions on arrays (issue #5, sections 1-2; docs/analysis.md).

* ``tuning``: PD vectors, tuning bootstrap, predicted PDs, R^2, main axis, bimodality, PD drift.
* ``jpca``: skew-symmetric fit, first-plane variance fraction, the original's eigenvalue share.
* ``fields``: linear addition of direction fields (gamma) and its shuffled bootstrap.
* ``stats``: mean ± sd, the one-sided t-test of the Appendix, the paper's ±2σ band.
"""
from .fields import Additivity, AdditivityBootstrap, additivity, additivity_bootstrap, vector_angle
from .jpca import (
    ORIGINAL_WINDOW_S,
    PAPER_WINDOW_S,
    JPCAResult,
    condition_average_traces,
    eigenvalue_share_original,
    fit_skew_symmetric,
    jpca_analysis,
)
from .stats import MeanSD, PaperComparison, TTest, compare_with_paper, inside_paper_band, mean_sd, one_sided_t_test
from .tuning import (
    NOTES_REQUIRED_CONTRACTION,
    ORIGINAL,
    ORIGINAL_BIMODALITY_THRESHOLD,
    PAPER,
    BimodalityTest,
    CenterOutTuning,
    TuningSignificance,
    angle_difference_original,
    bimodal_rayleigh_r,
    bimodality_original,
    bimodality_test,
    center_out_target_positions,
    center_out_tuning,
    condition_means,
    contraction_directions,
    main_axis_deg,
    pd_angles,
    pd_drift_deg,
    plane_fit_gradients,
    predicted_pds,
    preferred_directions,
    r_squared,
    reach_means,
    reach_windows,
    required_contraction,
    smallest_rotation,
    tuning_significance,
    vector_sum_directions,
)

# Explicit, so that the re-exports are visible to readers and linters (a computed list hid them).
__all__ = [
    # the submodules
    "fields", "jpca", "stats", "tuning",
    # .fields
    "Additivity", "AdditivityBootstrap", "additivity", "additivity_bootstrap", "vector_angle",
    # .jpca
    "ORIGINAL_WINDOW_S", "PAPER_WINDOW_S", "JPCAResult", "condition_average_traces",
    "eigenvalue_share_original", "fit_skew_symmetric", "jpca_analysis",
    # .stats
    "MeanSD", "PaperComparison", "TTest", "compare_with_paper", "inside_paper_band", "mean_sd",
    "one_sided_t_test",
    # .tuning
    "NOTES_REQUIRED_CONTRACTION", "ORIGINAL", "ORIGINAL_BIMODALITY_THRESHOLD", "PAPER",
    "BimodalityTest", "CenterOutTuning", "TuningSignificance", "angle_difference_original",
    "bimodal_rayleigh_r", "bimodality_original", "bimodality_test", "center_out_target_positions",
    "center_out_tuning", "condition_means", "contraction_directions", "main_axis_deg", "pd_angles",
    "pd_drift_deg", "plane_fit_gradients", "predicted_pds", "preferred_directions", "r_squared",
    "reach_means", "reach_windows", "required_contraction", "smallest_rotation",
    "tuning_significance", "vector_sum_directions",
]
