"""Linearisation of the brain at an operating point, exact at its Euler substep, lifted to the
10 ms exchange.

At a steady state x* of the network (afferents y* held, noise off, plastic weights frozen at
their current values) every unit with an activation function contributes, per substep dt
(forward Euler of eq:unit, as ``brain.kernel._units`` steps it):

    δx_u[n+1] = (1 − dt/τ_u) δx_u[n] + (dt/τ_u) g_u δI_u[n],   δI_u[n] = Σ_s w_s δx_pre(s)[n − d_s]

with g_u = β_u σ(z*)(1 − σ(z*)), z* = β_u (I_u* − adapt_amp·I_adapt − η_u) for sigmoidal units
(eq:sig; β with ``set_gain``'s multipliers) and g_u = 1/(1 + I_u* − T_u) for I_u* > T_u, else 0,
for the logarithmic A units (eq:log). Delays are exact z^-d_s at the substep (taps of each unit's
own history). Frozen, and so absent from the model: the sources (S_P), ACT and its change detector
(their inputs only reach ACT), I_adapt (eq:decay: thresholded and slow) and every plastic weight.

Lifting. The exchange makes the loop periodic with period one block of S substeps: A's drive at
substep n is the afferent sample of block ⌊(n − d_aff)/S⌋ (``delays.afferent``), and the block's
output is α(t_{b+1} − d_motor). Composing the S substep maps of a block (sparse, applied to the
identity) gives an exact LTI system at the block rate with input y[b] (the 18 afferents given to
``step_block`` b) and output u[b] (its return value, the α the plant holds during block b + 1):

    ξ[b+1] = A ξ[b] + B y[b],   u[b] = C ξ[b] + D y[b]

Its state is the taps plus registers holding the last afferent samples. It is exact but large
(≈ 2,000 states); ``BrainModel.reduced`` is an ERA realisation of its Markov parameters whose
error is reported (``BrainModel.reduction_error``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from brain.kernel import Model

from .margins import era_realization


class LinearisationError(RuntimeError):
    """The brain or the plant cannot be linearised where asked (the message says why)."""


@dataclass
class BrainModel:
    """The brain's linear model at the block rate (see the module docstring).

    ``A, B, C, D``: the exact lifted system (A sparse CSR). ``markov``: its Markov parameters
    (6, 18, N + 1), ``markov[:, :, k]`` the response of u[k] to a unit impulse on y[0].
    ``reduced``: control.StateSpace (dt = block) from ERA; ``reduction_error``: worst absolute
    deviation of its Markov parameters from the exact ones, relative to the largest one.
    ``gains``: g_u per unit (NaN for frozen units); ``steady_residual``: max |σ(z*) − x*| over the
    modelled units (how far the network was from a steady state).
    """
    A: sp.csr_matrix
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    markov: np.ndarray
    reduced: object
    reduction_error: float
    gains: np.ndarray
    steady_residual: float
    unit_names: list


def unit_gains(net, afferents, *, slope_scale: float = 1.0):
    """Input sums I*, target values and g_u = d(target)/dI of every unit at the current state.

    ``afferents``: the 18 held afferent values (A's drive is w_aff · y). ``slope_scale``
    multiplies β of the M and S_A units on top of the network's own ``set_gain`` (used to scale
    the loop gain at a fixed operating point). Returns (gains, targets, modelled mask).
    """
    b = net.built
    x = net.activities
    w = net.weights
    beta = net.slopes * np.where(b.m_slope_units | b.sa_slope_units, slope_scale, 1.0)
    adapt = net.filters()["adapt"]
    drives = b.drive[b.post, b.port] > 0
    total = np.zeros(b.n_units)
    np.add.at(total, b.post[drives], w[drives] * x[b.pre[drives]])
    total[b.afferent_units] += b.afferent_weights * np.asarray(afferents, dtype=float)
    modelled = np.isin(b.model, (int(Model.LOG), int(Model.SIGMOID)))
    gains = np.full(b.n_units, np.nan)
    targets = np.full(b.n_units, np.nan)
    log_units = b.model == int(Model.LOG)
    above = total - b.eta
    targets[log_units] = np.log1p(np.maximum(above[log_units], 0.0))
    # below threshold the log unit is flat; exactly at it the derivative is taken from the right
    gains[log_units] = np.where(above[log_units] >= 0.0, 1.0 / (1.0 + np.maximum(above[log_units], 0.0)),
                                0.0)
    sig = b.model == int(Model.SIGMOID)
    z = beta[sig] * (total[sig] - b.adapt_amp[sig] * adapt[sig] - b.eta[sig])
    s = 1.0 / (1.0 + np.exp(-z))
    targets[sig] = s
    gains[sig] = beta[sig] * s * (1.0 - s)
    return gains, targets, modelled


def linearise_brain(net, afferents, *, slope_scale: float = 1.0, markov_blocks: int = 200,
                    order: int | None = None) -> BrainModel:
    """Exact lifted linear model of ``net`` about its current state with ``afferents`` held.

    The network should be at a steady state (its ``steady_residual`` says how close). Plastic
    weights enter at their current values; ``slope_scale`` as in :func:`unit_gains`.
    ``markov_blocks``: Markov parameters kept for the ERA reduction (2 s by default: the brain's
    impulse response has decayed to ~1e-12 by then); ``order``: ERA order (None: from the
    Hankel singular values).
    """
    b = net.built
    tm = b.timing
    S = tm.substeps * tm.intervals_per_block      # substeps per block
    dt = tm.dt
    gains, targets, modelled = unit_gains(net, afferents, slope_scale=slope_scale)
    x = net.activities
    residual = float(np.max(np.abs(targets[modelled] - x[modelled]))) if modelled.any() else 0.0
    w = net.weights
    drives = (b.drive[b.post, b.port] > 0) & (w != 0.0) & modelled[b.post] & modelled[b.pre]
    syn = np.flatnonzero(drives)
    d_aff, d_mot = int(b.afferent_delay_substeps), int(b.motor_delay_substeps)
    alpha = b.alpha_units
    if not np.all(modelled[alpha]):
        raise LinearisationError("the alpha units must be sigmoidal units to be linearised")

    # taps 0..D_u of every modelled unit (D_u: its longest outgoing delay; alpha: d_motor too)
    depth = np.zeros(b.n_units, dtype=np.int64)
    np.maximum.at(depth, b.pre[syn], b.delay_substeps[syn])
    depth[alpha] = np.maximum(depth[alpha], d_mot)
    units = np.flatnonzero(modelled)
    offset = np.full(b.n_units, -1, dtype=np.int64)
    offset[units] = np.concatenate([[0], np.cumsum(depth[units] + 1)[:-1]])
    n_taps = int(np.sum(depth[units] + 1))
    # afferent registers r_q = y[b - q]: substep j of a block reads sample b - q_j
    q = np.array([-((j - d_aff) // S) for j in range(S)])
    if q.min() < 0:
        raise LinearisationError(f"afferent delay {d_aff} substeps is negative")
    n_reg = int(q.max()) + 1                        # r_0 = y[b] itself, r_1 .. r_Q
    n_aff = b.afferent_units.size
    n = n_taps + n_reg * n_aff

    a = np.ones(b.n_units)
    c = np.zeros(b.n_units)
    a[units] = 1.0 - dt / b.tau[units]
    c[units] = dt / b.tau[units] * gains[units]

    # the part of a substep map that does not depend on the substep: shifts and unit updates
    rows, cols, vals = [], [], []
    for u in units:
        o = offset[u]
        rows += [o]
        cols += [o]
        vals += [a[u]]
        if depth[u]:
            rows += list(range(o + 1, o + depth[u] + 1))
            cols += list(range(o, o + depth[u]))
            vals += [1.0] * int(depth[u])
    rows += list(offset[b.post[syn]])
    cols += list(offset[b.pre[syn]] + b.delay_substeps[syn])
    vals += list(c[b.post[syn]] * w[syn])
    reg_idx = np.arange(n_taps, n)
    rows += list(reg_idx)
    cols += list(reg_idx)
    vals += [1.0] * reg_idx.size                   # registers hold during the block
    base = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    a_rows = offset[b.afferent_units]
    a_gain = c[b.afferent_units] * b.afferent_weights

    lifted = sp.identity(n, format="csr")
    for j in range(S):
        extra = sp.csr_matrix((a_gain, (a_rows, n_taps + q[j] * n_aff + np.arange(n_aff))),
                              shape=(n, n))
        lifted = (base + extra) @ lifted
    # block end: r_Q <- r_{Q-1} <- ... <- r_1 <- r_0 (r_0 is the next block's input)
    shift = sp.lil_matrix((n, n))
    shift[np.arange(n_taps), np.arange(n_taps)] = 1.0
    for k in range(1, n_reg):
        for i in range(n_aff):
            shift[n_taps + k * n_aff + i, n_taps + (k - 1) * n_aff + i] = 1.0
    full = (shift.tocsr() @ lifted).tocsr()
    state = np.r_[np.arange(n_taps), np.arange(n_taps + n_aff, n)]   # drop r_0
    A = full[state][:, state].tocsr()
    B = full[state][:, n_taps:n_taps + n_aff].toarray()
    # output: alpha tap d_motor after the block (taps are untouched by the register shift)
    out = sp.csr_matrix((np.ones(alpha.size), (np.arange(alpha.size), offset[alpha] + d_mot)),
                        shape=(alpha.size, n))
    after = (out @ lifted).tocsr()
    C = after[:, state].toarray()
    D = after[:, n_taps:n_taps + n_aff].toarray()

    markov = np.zeros((alpha.size, n_aff, markov_blocks + 1))
    markov[:, :, 0] = D
    X = B.copy()
    for k in range(1, markov_blocks + 1):
        markov[:, :, k] = C @ X
        X = A @ X
    reduced, error = era_realization(markov, tm.block, order=order)
    return BrainModel(A=A, B=B, C=C, D=D, dt=tm.block, markov=markov, reduced=reduced,
                      reduction_error=error, gains=np.where(modelled, gains, np.nan),
                      steady_residual=residual, unit_names=list(b.unit_names))
