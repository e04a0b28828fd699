"""Rotational dynamics of the M population: jPCA (Churchland et al. 2012) without PCA preprocessing.

Paper: Results "Center-out reaching 3: Rotational dynamics", Methods "Rotational dynamics";
model-notes §4 and §4.1 items 2-4.

The condition-averaged, mean-subtracted traces m_ij(t) are unrolled into X (J*T x I); the
skew-symmetric M minimising ||X_dot - X M|| is fitted by least squares, and the first jPCA plane is
the plane of its fastest rotation (the conjugate eigenvalue pair of largest modulus). The paper's
statistic is the fraction of the variance of X captured by that plane. The original code reported
an eigenvalue-modulus share instead (``eigenvalue_share_original``); both are returned, labelled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tuning import condition_means, reach_windows

# (start after target onset, duration), seconds. The paper's Methods give 50 ms and 0.5 s; the
# reported statistic came from a window starting at 0.2 s (notes §4).
PAPER_WINDOW_S = (0.05, 0.5)
ORIGINAL_WINDOW_S = (0.2, 0.5)


def condition_average_traces(activity, onsets, target_ids, n_targets: int, dt: float = 0.01,
                             start_s: float = PAPER_WINDOW_S[0],
                             duration_s: float = PAPER_WINDOW_S[1]) -> np.ndarray:
    """Activity from ``start_s`` after each target onset for ``duration_s``, averaged over the
    repetitions of each target: m_{i,j,<k>,t}, shape (n_targets, n_window, n_units)."""
    windows = reach_windows(activity, onsets, dt, duration_s, start_s)
    return condition_means(windows, target_ids, n_targets)


def fit_skew_symmetric(states, derivatives) -> np.ndarray:
    """Skew-symmetric M minimising ||derivatives - states @ M||_F (least squares, minimum norm).

    ``states`` X and ``derivatives`` X_dot are (n_rows, n). This is the vectorised problem of
    Churchland et al.'s Supplementary Information (unknowns: the n(n-1)/2 entries above the
    diagonal), solved through its normal equations A M + M A = X^T X_dot - X_dot^T X with
    A = X^T X: in the basis of the right singular vectors of X (X = V S U^T, s = S^2) they
    decouple into (s_i + s_j) M'_ij = Q'_ij. Pairs the data do not excite (s_i + s_j below
    lstsq's default cutoff on the singular values sqrt(s_i + s_j) of the vectorised design) get
    0: the minimum-norm solution that the original's pseudo-inverse gives.
    """
    states = np.asarray(states, dtype=float)
    derivatives = np.asarray(derivatives, dtype=float)
    if states.ndim != 2 or states.shape != derivatives.shape or states.shape[1] < 2:
        raise ValueError(f"need states and derivatives of equal shape (n_rows, n >= 2); got "
                         f"{states.shape} and {derivatives.shape}")
    n_rows, n = states.shape
    _, singular, u_t = np.linalg.svd(states, full_matrices=n_rows < n)
    s = np.zeros(n)
    s[:singular.size] = singular ** 2
    u = u_t.T
    projected = (states @ u).T @ (derivatives @ u)          # U^T X^T X_dot U
    q = projected - projected.T
    pair_sums = s[:, None] + s[None, :]
    cutoff = (np.finfo(float).eps * max(n_rows * n, n * (n - 1) // 2)) ** 2 * pair_sums.max()
    excited = pair_sums > cutoff
    m_basis = np.where(excited, q / np.where(excited, pair_sums, 1.0), 0.0)
    m = u @ m_basis @ u.T
    return 0.5 * (m - m.T)      # exact skew symmetry against rounding


def _r_squared(derivatives: np.ndarray, fitted: np.ndarray) -> float:
    ss_tot = np.sum((derivatives - derivatives.mean()) ** 2)
    return float(1.0 - np.sum((derivatives - fitted) ** 2) / ss_tot)


def eigenvalue_share_original(stacked, dt: float) -> float:
    """The original's "variance in the first jPCA plane" (notes §4, §4.1 items 2-3).

    On the stacked X (J*T x I): X_dot by forward differences over the whole stack (so across the
    boundaries between conditions), first row 0; the skew fit; the eigenvalues of the transposed
    matrix (the original's C-order reshape) in numpy's unsorted order; then
    max over i in {0, 2, 4} of |lambda_i| / (sum |lambda| / 2.1). It is an eigenvalue-modulus
    share, not a variance fraction, and about 1.05 times the largest pair's share when that pair
    comes first.
    """
    stacked = np.asarray(stacked, dtype=float)
    derivative = np.zeros_like(stacked)
    derivative[1:] = (stacked[1:] - stacked[:-1]) / dt
    m = fit_skew_symmetric(stacked, derivative)
    moduli = np.abs(np.linalg.eigvals(m.T))
    total = moduli.sum() / 2.1
    if total == 0.0:
        raise ValueError("the fitted dynamics matrix is zero: no rotation to measure")
    return float(moduli[[i for i in (0, 2, 4) if i < moduli.size]].max() / total)


@dataclass(frozen=True)
class JPCAResult:
    """jPCA of one set of condition-averaged traces (see ``jpca_analysis``)."""
    m_skew: np.ndarray            # (I, I) skew-symmetric fit of X_dot = X M
    eigenvalues: np.ndarray       # (I,) eigenvalues of m_skew, by decreasing |imag|
    plane: np.ndarray             # (I, 2) orthonormal jPC1, jPC2 (counterclockwise rotation)
    projections: np.ndarray       # (J, T, 2) mean-subtracted traces projected on the plane
    variance_fraction: float      # the paper's statistic: variance of X in the plane / total
    eigenvalue_share_original: float   # the original's statistic (notes §4.1 item 2)
    r2_skew: float                # fit quality of X_dot = X M_skew (within-condition X_dot)
    r2_unconstrained: float       # same with an unconstrained least-squares M

    @property
    def rotation_frequency_hz(self) -> float:
        """Angular frequency of the first plane over 2 pi."""
        return float(abs(self.eigenvalues[0].imag) / (2.0 * np.pi))


def jpca_analysis(traces, dt: float) -> JPCAResult:
    """jPCA of condition-averaged traces (n_conditions, n_times, n_units) sampled every ``dt`` s.

    The cross-condition mean is subtracted (m_ij(t) of Methods "Rotational dynamics"); no PCA,
    no normalisation. X_dot is the forward difference within each condition, paired with the
    midpoint of its two samples (no differences across conditions, notes §4.1 item 3). The plane
    is spanned by the real and imaginary parts of the eigenvector of the largest-modulus pair;
    jPC2 is oriented so that the fitted rotation runs from jPC1 towards jPC2 (counterclockwise in
    the plots).
    """
    traces = np.asarray(traces, dtype=float)
    if traces.ndim != 3 or traces.shape[0] < 2 or traces.shape[1] < 3 or traces.shape[2] < 2:
        raise ValueError("traces must be (n_conditions >= 2, n_times >= 3, n_units >= 2), got "
                         f"{traces.shape}")
    if dt <= 0:
        raise ValueError(f"dt must be positive, got {dt}")
    centred = traces - traces.mean(axis=0, keepdims=True)
    n_units = centred.shape[2]
    stacked = centred.reshape(-1, n_units)
    total_variance = float(np.sum(stacked ** 2))
    if total_variance == 0.0:
        raise ValueError("the traces do not differ between conditions: nothing to analyse")

    states = (0.5 * (centred[:, 1:] + centred[:, :-1])).reshape(-1, n_units)
    derivatives = (np.diff(centred, axis=1) / dt).reshape(-1, n_units)
    m = fit_skew_symmetric(states, derivatives)
    unconstrained, *_ = np.linalg.lstsq(states, derivatives, rcond=None)

    eigenvalues, eigenvectors = np.linalg.eig(m)
    order = np.argsort(-np.abs(eigenvalues.imag), kind="stable")
    eigenvalues, eigenvectors = eigenvalues[order], eigenvectors[:, order]
    if abs(eigenvalues[0].imag) == 0.0:
        raise ValueError("the fitted skew-symmetric matrix is zero: no rotation to measure")
    # For a skew-symmetric matrix Re(v) and Im(v) of a complex eigenvector are orthogonal and of
    # equal length; QR only guards against rounding.
    plane, _ = np.linalg.qr(np.column_stack([eigenvectors[:, 0].real, eigenvectors[:, 0].imag]))
    # Row-vector dynamics c_dot = c (P^T M P): counterclockwise when (P^T M P)[0, 1] > 0.
    if (plane.T @ m @ plane)[0, 1] < 0:
        plane[:, 1] *= -1.0

    return JPCAResult(
        m_skew=m, eigenvalues=eigenvalues, plane=plane, projections=centred @ plane,
        variance_fraction=float(np.sum((stacked @ plane) ** 2)) / total_variance,
        eigenvalue_share_original=eigenvalue_share_original(stacked, dt),
        r2_skew=_r_squared(derivatives, states @ m),
        r2_unconstrained=_r_squared(derivatives, states @ unconstrained))
