"""Loop analyses with python-control, for any loop gain L in the negative-feedback convention.

Convention: the loop is closed as u = r − L u (``control.feedback(L, I)``); an interconnection
whose signals return with a + sign (the arm and brain: u_plant = z^-1 B(z) P(z) u_plant) has
L = −z^-1 B P (:func:`negative_feedback_loop`).

* loop-at-a-time margins: channel i broken, the others closed (:func:`loop_at_a_time`), then
  ``control.stability_margins`` on the frequency response (gain and phase margins,
  crossovers), the delay margin min_i PM_i / ω_c,i over every gain crossover, and the SISO disk
  margin;
* the multiloop disk margin (:func:`disk_margin`): python-control 0.10.2's
  ``disk_margins`` needs slycot's AB13MD for MIMO loops, which is not a dependency here, so the
  structured-singular-value upper bound is computed by D-scaling (below);
* singular values and closed-loop poles.

Disk margin (Seiler, Packard & Gahinet, "An introduction to disk margins", IEEE Control
Systems Magazine 40(5):78–95, 2020): with the balanced skew σ = 0 the loop tolerates every
simultaneous, independent gain-and-phase perturbation f_i of the channels inside the disk
D(α) = {(1 + δ/2)/(1 − δ/2) : |δ| < α}, where α = 1 / sup_ω μ_Δ(S(e^{jω}) − I/2) for
S = (I + L)^-1 and Δ the diagonal complex uncertainty (one 1×1 block per channel). μ_Δ(M) ≤
min_D σ̄(D M D⁻¹) over positive diagonal D (exact for up to 3 channels); σ̄(e^d M e^-d) is convex
in d (Sezginer & Overton 1990), and its gradient is σ̄ (|u_i|² − |v_i|²) with u, v the top
singular vectors, so BFGS finds the minimum.
"""
from __future__ import annotations

import math

import control
import numpy as np
import scipy.linalg
from scipy.optimize import minimize


class MarginError(ValueError):
    """A loop cannot be analysed as asked (wrong shape, non-square, no frequencies)."""


# ----------------------------------------------------------------------------- realisation
def era_realization(markov, dt, *, order=None, tol=1e-9, max_order=None):
    """Eigensystem realisation (Juang & Pappa 1985) of Markov parameters ``markov`` (p, m, N+1).

    ``markov[:, :, 0]`` is D, ``markov[:, :, k]`` = C A^{k-1} B. The Hankel matrix uses all the
    data (half the parameters for its rows, half for its columns). ``order`` None: the number of
    Hankel singular values above ``tol`` times the largest (capped at ``max_order``). Returns
    (control.StateSpace with sample time ``dt``, relative error) where the error is the largest
    absolute deviation of the realisation's Markov parameters from the data over the largest
    |markov| entry. (control.eigensys_realization does the same arithmetic but scales B by dt and
    needs the order beforehand, so the SVD would be done twice.)
    """
    Y = np.asarray(markov, dtype=float)
    if Y.ndim != 3 or Y.shape[2] < 4:
        raise MarginError(f"Markov parameters must have shape (p, m, N + 1) with N >= 3, got {Y.shape}")
    p, m, length = Y.shape
    rows = (length - 1) // 2
    cols = length - 1 - rows
    h = Y[:, :, 1:]
    H0 = np.empty((p * rows, m * (cols - 1)))
    H1 = np.empty_like(H0)
    for r in range(rows):
        H0[r * p:(r + 1) * p] = h[:, :, r:r + cols - 1].transpose(0, 2, 1).reshape(p, -1)
        H1[r * p:(r + 1) * p] = h[:, :, r + 1:r + cols].transpose(0, 2, 1).reshape(p, -1)
    U, s, Vh = np.linalg.svd(H0, full_matrices=False)
    if s[0] == 0:
        raise MarginError("all Markov parameters are zero: nothing to realise")
    if order is None:
        order = int(np.sum(s > tol * s[0]))
        if max_order is not None:
            order = min(order, max_order)
    order = max(1, min(order, s.size))
    root = np.sqrt(s[:order])
    Ur, Vr = U[:, :order] / root, Vh[:order].T / root
    A = Ur.T @ H1 @ Vr
    B = (root[:, None] * Vh[:order])[:, :m]
    C = (U[:, :order] * root)[:p]
    D = Y[:, :, 0]
    sys = control.ss(A, B, C, D, dt)
    scale = np.max(np.abs(Y))
    return sys, float(np.max(np.abs(markov_parameters(sys, length - 1) - Y)) / scale)


def markov_parameters(sys, n: int) -> np.ndarray:
    """(p, m, n + 1) Markov parameters D, CB, CAB, ... of a discrete state-space system."""
    A, B, C, D = (np.asarray(x) for x in (sys.A, sys.B, sys.C, sys.D))
    out = np.empty((C.shape[0], B.shape[1], n + 1))
    out[:, :, 0] = D
    X = B.copy()
    for k in range(1, n + 1):
        out[:, :, k] = C @ X
        X = A @ X
    return out


# ----------------------------------------------------------------------------- loops
def negative_feedback_loop(plant, controller, *, delay_samples: int = 0):
    """L = −z^-d K P for a loop closed with a + sign: u = z^-d K(z) P(z) u.

    ``plant`` P and ``controller`` K are discrete control systems with the same sample time; the
    result is square (inputs of P). The arm and brain: P the identified plant, K the lifted
    brain, d = 1 (the plant holds the brain's output of the previous exchange).
    """
    loop = controller * plant
    if delay_samples:
        n = loop.ninputs
        shift = control.ss(np.zeros((n * delay_samples, n * delay_samples)),
                           np.zeros((n * delay_samples, n)), np.zeros((n, n * delay_samples)),
                           np.zeros((n, n)), plant.dt)
        A = np.asarray(shift.A)
        B = np.asarray(shift.B)
        C = np.asarray(shift.C)
        for k in range(delay_samples):
            if k == 0:
                B[:n] = np.eye(n)
            else:
                A[k * n:(k + 1) * n, (k - 1) * n:k * n] = np.eye(n)
        C[:, (delay_samples - 1) * n:] = np.eye(n)
        loop = control.ss(A, B, C, np.zeros((n, n)), plant.dt) * loop
    return -loop


def _check_square(L):
    if L.ninputs != L.noutputs:
        raise MarginError(f"the loop gain must be square, got {L.noutputs}x{L.ninputs}")


def closed_loop(L):
    """The closed loop (I + L)^-1 L of a square loop gain L (negative feedback)."""
    _check_square(L)
    return control.feedback(L, np.eye(L.ninputs))


def closed_loop_poles(L) -> np.ndarray:
    """Poles of the closed loop u = r − L u, sorted by decreasing stability distance."""
    poles = np.asarray(control.poles(closed_loop(control.ss(L))))
    key = np.abs(poles) if L.isdtime() else poles.real
    return poles[np.argsort(-key)]


def is_stable(poles, dt) -> bool:
    """All poles strictly inside the unit circle (discrete) or left half-plane (continuous)."""
    poles = np.asarray(poles)
    return bool(np.all(np.abs(poles) < 1.0)) if dt else bool(np.all(poles.real < 0.0))


def frequency_grid(dt, n: int = 1500, low: float = 1e-3, high: float | None = None) -> np.ndarray:
    """Log-spaced frequencies (rad/s) up to just below the Nyquist frequency π/dt when discrete."""
    top = high if high is not None else (0.999 * math.pi / dt if dt else 1e3)
    return np.logspace(math.log10(low), math.log10(top), n)


def frequency_response(L, omega) -> np.ndarray:
    """(len(omega), p, m) complex response L(e^{jω dt}) (discrete) or L(jω) (continuous).

    Through the complex Schur form A = Z T Zᴴ (unitary Z, so as accurate as a dense solve even
    where A is defective, as the loop's delay chains make it): L(z) = C Z (z − T)⁻¹ Zᴴ B + D,
    a triangular solve per frequency, O(n²) instead of python-control's O(n³) dense solve
    (1.7 s for the ~120-state loop on 1,500 frequencies).
    """
    omega = np.asarray(omega, dtype=float)
    A, B, C, D = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (L.A, L.B, L.C, L.D))
    z = np.exp(1j * omega * L.dt) if L.dt else 1j * omega
    out = np.empty((omega.size, C.shape[0], B.shape[1]), dtype=complex)
    if A.size == 0:
        out[:] = D
        return out
    T, Z = scipy.linalg.schur(A, output="complex")
    CZ, ZB = C @ Z, Z.conj().T @ B
    eye = np.eye(A.shape[0])
    for k, zk in enumerate(z):
        out[k] = CZ @ scipy.linalg.solve_triangular(zk * eye - T, ZB, check_finite=False) + D
    return out


def loop_at_a_time(Lw) -> np.ndarray:
    """(len(omega), n) responses of the SISO loops L_i: channel i broken, every other channel
    closed (negative feedback): L_i = L_ii − L_ir (I + L_rr)⁻¹ L_ri, r the other channels."""
    Lw = np.asarray(Lw)
    if Lw.ndim != 3 or Lw.shape[1] != Lw.shape[2]:
        raise MarginError(f"expected (frequencies, n, n) loop responses, got shape {Lw.shape}")
    n = Lw.shape[1]
    out = np.empty(Lw.shape[:2], dtype=complex)
    for i in range(n):
        r = [j for j in range(n) if j != i]
        if not r:
            out[:, i] = Lw[:, i, i]
            continue
        Lrr = Lw[:, r][:, :, r]
        Lri = Lw[:, r, i][:, :, None]
        Lir = Lw[:, i, r][:, None, :]
        out[:, i] = Lw[:, i, i] - (Lir @ np.linalg.solve(np.eye(n - 1)[None] + Lrr, Lri))[:, 0, 0]
    return out


def siso_margins(response, omega, dt, closed_loop_stable: bool) -> dict:
    """Margins of a SISO loop from its frequency response (negative feedback convention), by
    ``control.stability_margins`` on the FRD (python-control's polynomial method is
    ill-conditioned for loops of this order, and its fallback would pick a coarse grid).

    Returns gain_margin (factor; inf when the phase never crosses −180°), phase_margin_deg,
    phase_crossover_rad_s, gain_crossover_rad_s, stability_margin, delay_margin_s (min over
    every gain crossover of PM_i/ω_i; 0 when the closed loop is unstable) and the balanced disk
    margin with its gain and phase margins (:func:`disk_margin`).
    """
    omega = np.asarray(omega)
    data = control.frd(np.asarray(response).reshape(1, 1, -1), omega, dt=dt)
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(data)
    _, pms, _, _, wgcs, _ = control.stability_margins(data, returnall=True)
    delay = math.inf
    for p_deg, w in zip(np.atleast_1d(pms), np.atleast_1d(wgcs)):
        if w > 0 and np.isfinite(p_deg):
            delay = min(delay, math.radians(p_deg % 360.0) / w)
    if not closed_loop_stable:
        delay = 0.0
    disk = disk_margin(np.asarray(response).reshape(-1, 1, 1), omega, closed_loop_stable)
    return {"gain_margin": float(gm), "phase_margin_deg": float(pm),
            "phase_crossover_rad_s": float(wpc), "gain_crossover_rad_s": float(wgc),
            "stability_margin": float(sm), "delay_margin_s": float(delay),
            **{k: v for k, v in disk.items() if k != "frequency_rad_s"},
            "closed_loop_stable": bool(closed_loop_stable)}


def system_margins(L, omega=None) -> dict:
    """Everything for a square loop gain system L: per-channel ``siso_margins``
    (``loop_at_a_time``), the multiloop ``disk_margin`` and the closed-loop poles."""
    _check_square(L)
    omega = frequency_grid(L.dt) if omega is None else np.asarray(omega)
    Lw = frequency_response(L, omega)
    poles = closed_loop_poles(L)
    stable = is_stable(poles, L.dt)
    per_channel = [siso_margins(r, omega, L.dt, stable) for r in loop_at_a_time(Lw).T]
    return {"loop_at_a_time": per_channel, "multiloop_disk": disk_margin(Lw, omega, stable),
            "closed_loop_poles": poles, "closed_loop_stable": stable}


def mu_upper_bound(M, d0=None) -> tuple:
    """min over positive diagonal D of σ̄(D M D⁻¹): the upper bound of μ for diagonal complex
    scalar uncertainty (one block per channel; exact for up to 3 channels). Returns (bound,
    log-scaling d) so that a neighbouring frequency can start from d."""
    M = np.asarray(M, dtype=complex)
    n = M.shape[0]
    if n == 1:
        return float(abs(M[0, 0])), np.zeros(0)

    def f(d_free):
        d = np.r_[0.0, d_free]
        N = np.exp(d)[:, None] * M * np.exp(-d)[None, :]
        U, s, Vh = np.linalg.svd(N)
        u, v = U[:, 0], Vh[0].conj()
        grad = (np.abs(u) ** 2 - np.abs(v) ** 2)[1:]      # d log σ̄ / d d_i
        return math.log(s[0]), grad

    start = np.zeros(n - 1) if d0 is None else d0
    res = minimize(f, start, jac=True, method="BFGS", options={"gtol": 1e-8, "maxiter": 200})
    bound = math.exp(res.fun)
    unscaled = float(np.linalg.norm(M, 2))
    return (bound, res.x) if bound < unscaled else (unscaled, np.zeros(n - 1))


def disk_margin(Lw, omega, closed_loop_stable: bool = True) -> dict:
    """Balanced (σ = 0) disk margin from loop responses ``Lw`` (len(omega), n, n) at ``omega``
    (see the module docstring; n = 1: the SISO disk margin).

    Returns disk_margin α, disk_gain_margin_db 20 log10((1 + α/2)/(1 − α/2)),
    disk_phase_margin_deg 2 atan(α/2) in degrees, and the frequency (rad/s) where it is smallest.
    For n = 1 it equals ``control.disk_margins``'s balanced margin. Only the frequencies whose
    unscaled bound σ̄(S − I/2) exceeds the best scaled bound found so far are optimised (in
    decreasing order of σ̄): the others cannot hold the maximum. An unstable closed loop has no
    margin: α = 0.
    """
    Lw = np.asarray(Lw)
    omega = np.asarray(omega)
    n = Lw.shape[1]
    eye = np.eye(n)
    Ms = np.linalg.inv(eye[None] + Lw) - 0.5 * eye[None]
    unscaled = np.linalg.norm(Ms, 2, axis=(1, 2))
    best, where = -1.0, 0
    for k in np.argsort(-unscaled):
        if unscaled[k] <= best:
            break
        mu, _ = mu_upper_bound(Ms[k])
        if mu > best:
            best, where = mu, int(k)
    alpha = 1.0 / best if closed_loop_stable else 0.0
    return {"disk_margin": float(alpha), **disk_gain_phase(alpha),
            "frequency_rad_s": float(omega[where])}


def disk_gain_phase(alpha: float) -> dict:
    """Gain (dB) and phase (deg) margins of a balanced disk of size α (Seiler et al. 2020):
    gain factors in [(1 − α/2)/(1 + α/2), (1 + α/2)/(1 − α/2)], phase ±2 atan(α/2)."""
    if alpha >= 2.0:
        return {"disk_gain_margin_db": math.inf, "disk_phase_margin_deg": 90.0}
    return {"disk_gain_margin_db": 20.0 * math.log10((1 + alpha / 2) / (1 - alpha / 2)),
            "disk_phase_margin_deg": math.degrees(2.0 * math.atan(alpha / 2))}


def singular_values(Lw) -> np.ndarray:
    """(len(omega), n) singular values of the loop responses, largest first."""
    return np.linalg.svd(np.asarray(Lw), compute_uv=False)
