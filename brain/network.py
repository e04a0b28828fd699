"""``Network``: the brain as the co-simulation master sees it.

The master calls ``step_block(afferents)`` once per 10 ms exchange. Delay convention (both
delays are configuration values, ``delays.afferent`` and ``delays.motor``):

* afferents: the sample given at the start of block k (time t_k) drives A from t_k + d_aff on,
  for one block. With d_aff = 20 ms the sample of block k drives A during block k+2; before
  enough samples exist the first one is used.
* motor: ``step_block`` returns alpha as it was d_motor before the end of the block it just
  advanced, i.e. alpha(t_{k+1} - d_motor): the plant holds it during the next block.
"""
from __future__ import annotations

import copy
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import kernel
from .build import N_PORTS, RULE_CODES, BuiltNetwork, build_network, seed_children
from .config import BrainConfig, load_config
from .kernel import FloatScalar as FS
from .kernel import FloatSeg as F
from .kernel import IntScalar as IS
from .kernel import IntSeg as I
from .spec import ABLATIONS, CHG, DH, IC, STATIC

_RULE_NAMES = {code: name for name, code in RULE_CODES.items()}


class _Packer:
    """Lays out named segments in one flat array and records (offset, length) per segment."""

    def __init__(self, enum, dtype):
        self.enum, self.dtype, self.parts = enum, dtype, {}

    def put(self, key, values):
        self.parts[key] = np.ascontiguousarray(np.asarray(values, dtype=self.dtype).ravel())

    def pack(self):
        header = np.zeros(2 * len(self.enum), dtype=np.int64)
        chunks, offset = [], 0
        for key in self.enum:
            part = self.parts.get(key, np.zeros(0, self.dtype))
            header[2 * key], header[2 * key + 1] = offset, part.size
            chunks.append(part)
            offset += part.size
        return np.concatenate(chunks) if chunks else np.zeros(0, self.dtype), header


class Network:
    """The firing-rate network of one configuration, advanced in 10 ms blocks.

    ``Network(cfg, seed=1, heterogeneity=True, ablate=frozenset())``: ``cfg`` is a
    ``BrainConfig`` (or anything ``load_config`` accepts); ``ablate`` is a subset of
    {"act", "noise", "dh", "ic", "ia_ib", "agonist_antagonist"}. All randomness (initial
    weights, heterogeneity, noise) comes from ``np.random.SeedSequence(seed)``.
    ``spec``: a hand-made ``brain.spec.NetworkSpec`` replacing the configuration's populations
    and projections (small test networks; the configuration still gives timing and constants).
    """

    def __init__(self, cfg, seed: int = 1, *, heterogeneity: bool = True, ablate=frozenset(),
                 spec=None, noise_ahead: bool = True):
        if not isinstance(cfg, BrainConfig):
            cfg = load_config(cfg)
        ablate = frozenset(ablate)
        if not ablate <= ABLATIONS:
            raise ValueError(f"unknown ablation(s) {sorted(ablate - ABLATIONS)}; "
                             f"allowed: {sorted(ABLATIONS)}")
        self.config = cfg
        self.seed = seed
        self.ablate = ablate
        self.built: BuiltNetwork = build_network(cfg, seed, heterogeneity=heterogeneity,
                                                 ablate=ablate, spec=spec)
        self._noise_rng = np.random.default_rng(seed_children(seed)[3])
        self._noise = None
        self._noise_next = 0
        self._next_noise = None   # the batch after self._noise, being drawn (a Future) ...
        self._noise_thread = None  # ... by this thread (started when first needed; close() ends it)
        self._noise_ahead = bool(noise_ahead)
        self._lr_scale = 1.0
        self._gain = (1.0, 1.0)
        self._noise_enabled = "noise" not in ablate
        self._pack()

    # ------------------------------------------------------------------ construction
    def _pack(self):
        b = self.built
        tm = b.timing
        n_units, n_syn = b.n_units, b.pre.size
        # a multiple of the substeps per interval: then pos - delay + L + substeps <= 2L always
        longest = int(max(b.delay_substeps.max(initial=0), b.motor_delay_substeps))
        hist_len = (longest // tm.substeps + 2) * tm.substeps
        plastic = b.rule != RULE_CODES[STATIC]
        reads = np.concatenate([b.delay_steps[plastic], b.dh_delay_steps, [0]])
        ring_len = int(reads.max()) + 2
        block_sub = tm.substeps * tm.intervals_per_block
        aff_slots = b.afferent_delay_substeps // block_sub + 2
        noisy = np.flatnonzero(b.noise_sigma > 0)
        self._noise_row = np.full(n_units, -1, dtype=np.int64)
        self._noise_row[noisy] = np.arange(noisy.size)
        self._n_noisy = int(noisy.size)
        self._block_sub = block_sub

        self._hist_len, self._ring_len, self._aff_slots = hist_len, ring_len, aff_slots
        # static synapses of weight 0 (null links) are left out of the input sums
        self._summed = (b.rule != RULE_CODES[STATIC]) | (b.w0 != 0.0)
        self._pack_ints()

        ap = b.act_params
        sf = np.zeros(FS.N_SCALARS)
        sf[FS.DT] = tm.dt
        sf[FS.ACT_G] = ap["g"]
        sf[FS.ACT_THETA] = ap["theta"]
        sf[FS.ACT_GAMMA] = ap["gamma"]
        sf[FS.ACT_TAU_U] = ap["tau_u"]
        sf[FS.ACT_Y_MIN] = ap["y_min"]
        sf[FS.ACT_RESET_THR] = ap["reset_threshold"]
        sf[FS.ACT_RESET_RATE] = ap["reset_rate"]
        sf[FS.ADAPT_TRIGGER] = b.adapt_trigger
        sf[FS.ADAPT_CAP] = b.adapt_cap
        sf[FS.D2_STEP] = b.second_derivative_rate * tm.interval
        init = b.init
        n_mon = self._n_mon
        fp = _Packer(F, np.float64)
        fp.put(F.SCALARS, sf)
        fp.put(F.BETA, b.beta)
        fp.put(F.ETA, b.eta)
        euler = np.isin(b.model, (int(kernel.Model.LOG), int(kernel.Model.SIGMOID)))
        fp.put(F.DT_RTAU, np.where(euler, tm.dt / b.tau, 0.0))
        fp.put(F.ADAPT_AMP, b.adapt_amp)
        fp.put(F.NOISE_AMP, np.zeros(n_units))
        fp.put(F.FAST_PROP, np.exp(-tm.interval / b.tau_fast))
        fp.put(F.MID_PROP, np.exp(-tm.interval / b.tau_mid))
        fp.put(F.SLOW_PROP, np.exp(-tm.interval / b.tau_slow))
        fp.put(F.SOURCE_VALUE, init)
        fp.put(F.DES_OUT, b.des_out)
        fp.put(F.RATE, np.zeros(n_syn))
        fp.put(F.W_SUM, b.w_sum)
        fp.put(F.W_MAX, b.w_max)
        fp.put(F.LAMBDA, b.lam)
        fp.put(F.AFF_WEIGHT, b.afferent_weights)
        fp.put(F.ACT, init)
        fp.put(F.HIST, np.repeat(init[:, None], 2 * hist_len, axis=1))
        for seg in (F.LPF_FAST, F.LPF_MID, F.LPF_SLOW):
            fp.put(seg, init)
        fp.put(F.RING_FAST, np.repeat(init[:, None], ring_len, axis=1))
        fp.put(F.RING_DERIV, np.zeros((n_units, ring_len)))
        for seg in (F.MON_FAST, F.MON_MID, F.MON_SLOW):
            fp.put(seg, np.full(n_mon, b.input_filter_init))
        fp.put(F.ADAPT, np.zeros(n_units))
        fp.put(F.W, b.w0)
        fp.put(F.EJ_SLOW, np.zeros(n_syn))
        fp.put(F.EAVG_SLOW, np.zeros(n_units))
        fp.put(F.AFF_SAMPLES, np.zeros((aff_slots, b.afferent_units.size)))
        fp.put(F.ALPHA_OUT, init[b.alpha_units])
        fp.put(F.DRV, np.zeros(n_units * tm.substeps))
        fp.put(F.MON, np.zeros(n_mon * tm.substeps))
        for seg in (F.INV_IN, F.OUT_NORM, F.AFF_NORM, F.EP, F.CP, F.CIP):
            fp.put(seg, np.zeros(n_units))
        fp.put(F.TARGET, np.zeros(tm.substeps * n_units))
        fp.put(F.KICK, np.zeros(tm.substeps * n_units))
        fp.put(F.AFF_SUM, np.zeros(n_units))
        n_sig = int(self._ih[2 * I.SIG_UNITS + 1])    # the sigmoid units _pack_ints listed
        for seg in (F.SIG_ARG, F.SIG_VAL):
            fp.put(seg, np.zeros(n_sig * tm.substeps))
        self._floats, self._fh = fp.pack()
        self._views()
        self._apply_settings()
        self._refresh_sums()

    def _views(self):
        """Named numpy views into the flat arrays (re-made after set_state)."""
        b = self.built

        def fv(seg):
            o, n = self._fh[2 * seg], self._fh[2 * seg + 1]
            return self._floats[o:o + n]

        def iv(seg):
            o, n = self._ih[2 * seg], self._ih[2 * seg + 1]
            return self._ints[o:o + n]

        self._si = iv(I.SCALARS)
        hist_len = int(self._si[IS.HIST_LEN])
        self._act = fv(F.ACT)
        self._hist = fv(F.HIST).reshape(b.n_units, 2 * hist_len)
        self._w = fv(F.W)
        self._rate = fv(F.RATE)
        self._beta = fv(F.BETA)
        self._noise_amp = fv(F.NOISE_AMP)
        self._source = fv(F.SOURCE_VALUE)
        self._aff = fv(F.AFF_SAMPLES).reshape(int(self._si[IS.AFF_SLOTS]), b.afferent_units.size)
        self._alpha_out = fv(F.ALPHA_OUT)
        self._fviews = {name: fv(seg) for name, seg in (
            ("lpf_fast", F.LPF_FAST), ("lpf_mid", F.LPF_MID), ("lpf_slow", F.LPF_SLOW),
            ("adapt", F.ADAPT))}
        self._mon_slow = fv(F.MON_SLOW)
        self._plastic = b.plastic

    def _pack_ints(self, running=None):
        """The integer array: wiring, synapse lists (of the summed synapses) and the clock."""
        b = self.built
        tm = b.timing
        n_units, n_syn = b.n_units, b.pre.size
        hist_len, ring_len, aff_slots = self._hist_len, self._ring_len, self._aff_slots
        port_start = np.searchsorted(b.post * N_PORTS + b.port,
                                     np.arange(n_units * N_PORTS + 1)).astype(np.int64)
        dh = np.flatnonzero(b.rule == RULE_CODES[DH])
        ic = np.flatnonzero(b.rule == RULE_CODES[IC])
        chg = np.flatnonzero(b.rule == RULE_CODES[CHG])
        ic_aff_port = np.full(n_units, -1, dtype=np.int64)
        for s in ic:
            if ic_aff_port[b.post[s]] not in (-1, b.port[s]):
                raise ValueError(f"unit {b.unit_names[b.post[s]]} has input-correlation "
                                 "synapses at two ports")
            ic_aff_port[b.post[s]] = b.port[s]
        dh_posts = np.unique(b.post[dh])
        dh_pres = np.unique(b.pre[dh])
        ic_posts = np.unique(b.post[ic])
        if dh.size and np.any(b.dh_err_port[dh_posts] < 0):
            raise ValueError("a DH synapse ends on a unit without DH ports")

        # monitored (unit, port) input sums: adaptation triggers, ACT's inputs, IC error ports
        act_model = int(kernel.Model.ACT)
        mon_pairs = [(u, int(b.adapt_port[u])) for u in range(n_units) if b.adapt_port[u] >= 0]
        if b.act_unit >= 0:
            mon_pairs += [(b.act_unit, 0), (b.act_unit, 1)]
        mon_pairs += [(int(u), int(b.ic_err_port[u])) for u in ic_posts]
        mon_pairs = list(dict.fromkeys(mon_pairs))
        mon_row = {pair: r for r, pair in enumerate(mon_pairs)}
        adapt_row = np.array([mon_row.get((u, int(b.adapt_port[u])), -1) for u in range(n_units)],
                             dtype=np.int64)
        ic_err_row = np.array([mon_row.get((u, int(b.ic_err_port[u])), -1)
                               for u in range(n_units)], dtype=np.int64)
        in_sum = self._summed
        drives = (b.drive[b.post, b.port] > 0) & (b.model[b.post] != act_model)
        monitored = np.array([(b.post[s], b.port[s]) in mon_row for s in range(n_syn)], dtype=bool)
        drive_syn = np.flatnonzero(in_sum & drives & ~monitored)
        mon_drives = np.array([b.drive[u, p] > 0 and b.model[u] != act_model
                               for u, p in mon_pairs], dtype=np.int64)
        mon_syn = np.array([s for s in np.flatnonzero(in_sum) if (b.post[s], b.port[s]) in mon_row],
                           dtype=np.int64)
        mon_dst = np.array([mon_row[(b.post[s], b.port[s])] for s in mon_syn], dtype=np.int64)

        si = np.zeros(IS.N_SCALARS, dtype=np.int64)
        si[IS.N_UNITS] = n_units
        si[IS.SUBSTEPS] = tm.substeps
        si[IS.INTERVALS_PER_BLOCK] = tm.intervals_per_block
        si[IS.HIST_LEN] = hist_len
        si[IS.RING_LEN] = ring_len
        si[IS.ACT_ROW_ERROR] = mon_row.get((b.act_unit, 0), -1)
        si[IS.ACT_ROW_RESET] = mon_row.get((b.act_unit, 1), -1)
        si[IS.AFF_DELAY] = b.afferent_delay_substeps
        si[IS.MOTOR_DELAY] = b.motor_delay_substeps
        si[IS.AFF_SLOTS] = aff_slots
        si[IS.NOISE_ON] = 1
        if running is not None:  # re-packing a running network keeps its clock
            for key in (IS.POS, IS.INTERVAL, IS.BLOCK, IS.NOISE_ON):
                si[key] = running[key]
        ip = _Packer(I, np.int64)
        ip.put(I.SCALARS, si)
        ip.put(I.MODEL, b.model)
        ip.put(I.NOISE_ROW, self._noise_row)
        ip.put(I.ADAPT_ROW, adapt_row)
        ip.put(I.DRIVE_SYN, drive_syn)
        ip.put(I.DRIVE_DST, b.post[drive_syn] * tm.substeps)
        ip.put(I.DRIVE_SRC, b.pre[drive_syn] * 2 * hist_len + hist_len
               - b.delay_substeps[drive_syn])
        ip.put(I.MON_SYN, mon_syn)
        ip.put(I.MON_DST, mon_dst * tm.substeps)
        ip.put(I.MON_SRC, b.pre[mon_syn] * 2 * hist_len + hist_len - b.delay_substeps[mon_syn])
        ip.put(I.MON_UNIT, [u for u, _ in mon_pairs])
        ip.put(I.MON_DRIVES, mon_drives)
        ip.put(I.PORT_START, port_start)
        ip.put(I.PRE, b.pre)
        ip.put(I.POST, b.post)
        ip.put(I.DELAY_STEP, b.delay_steps)
        ip.put(I.DH_LIST, dh)
        ip.put(I.IC_LIST, ic)
        ip.put(I.CHG_LIST, chg)
        ip.put(I.DH_POSTS, dh_posts)
        ip.put(I.IC_POSTS, ic_posts)
        ip.put(I.DH_PRES, dh_pres)
        ip.put(I.OUT_LIST, np.flatnonzero(np.isin(b.pre, dh_pres) & in_sum))
        ip.put(I.DH_ERR_PORT, b.dh_err_port)
        ip.put(I.DH_LAT_PORT, b.dh_lat_port)
        ip.put(I.DH_DELAY, b.dh_delay_steps)
        ip.put(I.IC_ERR_ROW, ic_err_row)
        ip.put(I.AFF_UNITS, b.afferent_units)
        ip.put(I.ALPHA_UNITS, b.alpha_units)
        ip.put(I.SIG_UNITS, np.flatnonzero(b.model == int(kernel.Model.SIGMOID)))
        self._ints, self._ih = ip.pack()
        self._ic_aff_port = ic_aff_port
        self._n_mon = len(mon_pairs)


    def _refresh_sums(self):
        """Recompute the kept weight sums (AFF_SUM) after weights change from outside."""
        b = self.built
        o, n = self._fh[2 * F.AFF_SUM], self._fh[2 * F.AFF_SUM + 1]
        aff_sum = self._floats[o:o + n]
        aff_sum[:] = 0.0
        at_aff = self._ic_aff_port[b.post] == b.port
        np.add.at(aff_sum, b.post[at_aff], np.abs(self._w[at_aff]))

    def _apply_settings(self):
        """Write the rate, gain and noise settings into the kernel's parameters."""
        b = self.built
        tm = b.timing
        scale = np.where(np.isin(b.rule, (RULE_CODES[DH], RULE_CODES[IC])), self._lr_scale, 1.0)
        self._rate[:] = b.lrate * tm.interval * scale
        m_scale, sa_scale = self._gain
        self._beta[:] = b.beta * np.where(b.m_slope_units, m_scale, 1.0) * np.where(
            b.sa_slope_units, sa_scale, 1.0)
        on = self._noise_enabled and "noise" not in self.ablate
        self._noise_amp[:] = b.noise_sigma * np.sqrt(tm.dt) if on else 0.0
        self._si[IS.NOISE_ON] = int(on and self._n_noisy > 0)

    # ------------------------------------------------------------------ the master's interface
    @property
    def block_dt(self) -> float:
        """Exchange interval (s) advanced by one ``step_block`` call."""
        return self.built.timing.block

    @property
    def n_units(self) -> int:
        return self.built.n_units

    @property
    def unit_names(self) -> list:
        return list(self.built.unit_names)

    @property
    def populations(self) -> dict:
        """Population name -> unit indices (copies)."""
        return {k: v.copy() for k, v in self.built.populations.items()}

    @property
    def t(self) -> float:
        """Brain time (s): intervals done times the plasticity interval."""
        return int(self._si[IS.INTERVAL]) * self.built.timing.interval

    def step_block(self, afferents) -> np.ndarray:
        """Advance one block; ``afferents`` (18,): Ib0-5, Ia0-5, II0-5 sampled at its start.

        Returns the alpha activities the plant must hold during the next block (a new array).
        The closed loop (``cosim.core.loop``) makes the same step (``kernel.step_block`` with the
        noise of ``noise_blocks``) from its compiled loop.
        """
        afferents = np.asarray(afferents, dtype=np.float64)
        if afferents.shape != (self._aff.shape[1],):
            afferents = np.ascontiguousarray(np.broadcast_to(afferents, (self._aff.shape[1],)))
        noise, first, _ = self.noise_blocks()
        kernel.step_block(self._ints, self._floats, self._ih, self._fh, noise[first], afferents)
        self.noise_used(1)
        return self._alpha_out.copy()

    def kernel_arrays(self) -> tuple:
        """(ints, floats, int header, float header): the kernel's state and parameters, for a
        compiled master that calls ``kernel.step_block`` itself (re-made by ``set_state``)."""
        return self._ints, self._floats, self._ih, self._fh

    def noise_blocks(self) -> tuple:
        """(noise, first, count): the N(0, 1) noise of the next ``count`` blocks is
        ``noise[first:first + count]`` (one batch, drawn now if the last one is used up); with
        the noise off, ``noise[0]`` is an empty block and ``count`` is unlimited. Report the blocks
        run with ``noise_used``."""
        if not self._si[IS.NOISE_ON]:
            return _NO_NOISE, 0, sys.maxsize
        if self._noise is None or self._noise_next == len(self._noise):
            # one generator call per batch of blocks: the per-call cost dominates otherwise (the
            # values do not depend on the batch size: none is ever skipped)
            self._noise = self._next_noise.result() if self._next_noise is not None else self._draw_noise()
            self._noise_next = 0
            self._next_noise = None
            if self._noise_ahead:
                # the next batch is drawn meanwhile, on another core if there is one (numpy's
                # generator releases the GIL; one batch at a time: the same values in the same order)
                if self._noise_thread is None:
                    self._noise_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="noise")
                self._next_noise = self._noise_thread.submit(self._draw_noise)
        return self._noise, self._noise_next, len(self._noise) - self._noise_next

    def close(self) -> None:
        """End the thread that draws the noise ahead (it also ends once the network is garbage);
        the network still works, and starts it again when it needs it. ``cosim.core.simulation``
        closes its networks, so that no thread outlives a trial (it forks only without threads)."""
        if self._noise_thread is not None:
            self._drawn_ahead()
            self._noise_thread.shutdown(wait=True)
            self._noise_thread = None

    def _draw_noise(self) -> np.ndarray:
        return self._noise_rng.standard_normal((_NOISE_BATCH, self._n_noisy, self._block_sub))

    def _drawn_ahead(self) -> np.ndarray | None:
        """The batch drawn ahead (waiting for it), or None; the generator is then idle."""
        return None if self._next_noise is None else self._next_noise.result()

    def noise_used(self, blocks: int) -> None:
        """``blocks`` blocks of ``noise_blocks``'s noise have been run."""
        if self._si[IS.NOISE_ON]:
            self._noise_next += blocks

    def set_sp_target(self, sp) -> None:
        """Set the S_P source values (they switch at the next substep).

        Before the first block the pattern counts as held since ever: the S_P history takes it
        too (the S_P filters keep their initial value, as in the original).
        """
        self.set_source("S_P", sp)

    def set_source(self, population: str, values) -> None:
        """Set the values of a source population (S_P, or a test's own sources)."""
        idx = self.built.populations[population]
        values = np.broadcast_to(np.asarray(values, dtype=float), idx.shape)
        if np.any(self.built.model[idx] != kernel.Model.SOURCE):
            raise ValueError(f"population {population} is not a source")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"non-finite source values {values}")
        self._source[idx] = values
        if self._si[IS.INTERVAL] == 0:
            self._act[idx] = values
            self._hist[idx, :] = values[:, None]

    def sp_pattern_from_II(self, II_rest) -> np.ndarray:
        """S_P pattern for a rest posture from its II afferents (notes §3.8 steps 3-4).

        A_II = log(1 + max(w_II * II - T_A, 0)) with the II A-units' thresholds, then
        S_P = sigma(beta_SA * (A_II - eta_SA)) with the current S_A slope (gain included).
        """
        b = self.built
        ii = np.asarray(II_rest, dtype=float)
        a_units = b.populations["A"][12:18]
        sa_units = b.populations["S_A"]
        a_ii = np.log1p(np.maximum(b.afferent_weights[12:18] * ii - b.eta[a_units], 0.0))
        return 1.0 / (1.0 + np.exp(-self._beta[sa_units] * (a_ii - b.eta[sa_units])))

    @property
    def activities(self) -> np.ndarray:
        """Every unit's activity at time ``t`` (a copy)."""
        return self._act.copy()

    @property
    def plastic_weights(self) -> np.ndarray:
        """Weights of every non-static synapse (DH, IC, CHG), in ``plastic_synapses`` order."""
        return self._w[self._plastic]

    @property
    def plastic_indices(self) -> np.ndarray:
        """Synapse indices of ``plastic_weights`` (into ``weights``)."""
        return self._plastic

    @property
    def alpha_out(self) -> np.ndarray:
        """The α the last block returned (``step_block``'s value; a copy)."""
        return self._alpha_out.copy()

    @property
    def plastic_synapses(self) -> list:
        """(pre unit name, post unit name, rule) of each plastic weight; rule: dh, ic or chg."""
        b = self.built
        names = b.unit_names
        return [(names[b.pre[s]], names[b.post[s]], _RULE_NAMES[int(b.rule[s])])
                for s in self._plastic]

    def set_noise(self, enabled: bool) -> None:
        """Exploration noise on or off (stays off when the "noise" ablation is active)."""
        self._noise_enabled = bool(enabled)
        self._apply_settings()

    @property
    def learning_rate_scale(self) -> float:
        """Multiplies the DH and IC learning rates (0 freezes those weights).

        The CHG synapses (eq:chg_syn) are ACT's change detector, not learning: unaffected.
        """
        return self._lr_scale

    @learning_rate_scale.setter
    def learning_rate_scale(self, value: float) -> None:
        value = float(value)
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"learning_rate_scale must be finite and >= 0, got {value}")
        self._lr_scale = value
        self._apply_settings()

    def set_gain(self, m_slope_scale: float = 1.0, sa_slope_scale: float = 1.0) -> None:
        """The paper's loop-gain knob: multiply beta of the M and S_A units."""
        for name, v in (("m_slope_scale", m_slope_scale), ("sa_slope_scale", sa_slope_scale)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        self._gain = (float(m_slope_scale), float(sa_slope_scale))
        self._apply_settings()

    @property
    def gain(self) -> tuple[float, float]:
        """(m_slope_scale, sa_slope_scale) last given to ``set_gain`` (read-only)."""
        return self._gain

    @property
    def slopes(self) -> np.ndarray:
        """β of every unit as the kernel uses it, ``set_gain``'s multipliers applied (a copy;
        NaN for units without a sigmoid). Read by ``cosim.linear`` to linearise eq:sig."""
        return self._beta.copy()

    def get_state(self) -> dict:
        """A deep copy of the complete state (activities, delay buffers, filters, weights,
        adaptation, RNG state, settings); ``set_state`` restores it bit for bit."""
        ahead = self._drawn_ahead()
        if self._noise is None:
            noise = None
        else:   # the unused rest of the batch and the one drawn ahead: the stream goes on from there
            rest = self._noise[self._noise_next:]
            noise = rest.copy() if ahead is None else np.concatenate([rest, ahead])
        return {"ints": self._ints.copy(), "int_header": self._ih.copy(),
                "summed": self._summed.copy(), "floats": self._floats.copy(),
                "rng": copy.deepcopy(self._noise_rng.bit_generator.state),
                "noise": (noise, 0),
                "settings": (self._lr_scale, self._gain, self._noise_enabled),
                "config": self.config.name, "n_units": self.n_units}

    def set_state(self, state: dict) -> None:
        if state.get("config") != self.config.name or state.get("n_units") != self.n_units or \
                state["floats"].shape != self._floats.shape:
            raise ValueError("state comes from a different network")
        self._ints, self._ih = state["ints"].copy(), state["int_header"].copy()
        self._summed = state["summed"].copy()
        self._floats[:] = state["floats"]
        self._views()
        self._drawn_ahead()   # the generator must be idle before its state is replaced
        self._next_noise = None
        self._noise_rng.bit_generator.state = copy.deepcopy(state["rng"])
        noise, self._noise_next = state["noise"]
        self._noise = None if noise is None else noise.copy()
        self._lr_scale, self._gain, self._noise_enabled = state["settings"]

    # ------------------------------------------------------------------ inspection and set-up
    @property
    def weights(self) -> np.ndarray:
        """Every synapse's weight (a copy), in ``synapse_table`` order."""
        return self._w.copy()

    def synapse_table(self) -> dict:
        """Every synapse: pre/post unit names, port, delay (s), rule."""
        b = self.built
        return {"pre": [b.unit_names[i] for i in b.pre],
                "post": [b.unit_names[i] for i in b.post],
                "port": b.port.copy(), "delay": b.delay.copy(),
                "rule": [_RULE_NAMES[int(r)] for r in b.rule]}

    def filters(self) -> dict:
        """Copies of lpf_fast, lpf_mid, lpf_slow, adapt (I_adapt) per unit, and ACT's I~
        (the slow-filtered S_PA input sum, ``act_input_lpf``)."""
        out = {k: v.copy() for k, v in self._fviews.items()}
        row = int(self._si[IS.ACT_ROW_ERROR])
        if row >= 0:
            out["act_input_lpf"] = float(self._mon_slow[row])
        return out

    def recent_activity(self, n_substeps: int) -> np.ndarray:
        """(n_units, n) activities of the last ``n`` substeps, oldest first, ending at ``t``."""
        hist_len = int(self._si[IS.HIST_LEN])
        if not 1 <= n_substeps <= hist_len:
            raise ValueError(f"n_substeps must be in 1..{hist_len}")
        pos = int(self._si[IS.POS]) + hist_len
        return self._hist[:, pos - n_substeps + 1: pos + 1].copy()

    def set_initial_activities(self, values) -> None:
        """Set every unit's activity, history and filters at t = 0 (open-loop set-up)."""
        if self._si[IS.INTERVAL] != 0:
            raise RuntimeError("initial activities can only be set before the first block")
        x = np.asarray(values, dtype=float)
        if x.shape != (self.n_units,):
            raise ValueError(f"expected {self.n_units} activities, got shape {x.shape}")
        b = self.built
        src = b.model == kernel.Model.SOURCE
        keep = np.where(src, self._act, x)  # sources keep their values, filters start at init
        self._act[:] = keep
        self._hist[:] = keep[:, None]
        ring_len = int(self._si[IS.RING_LEN])
        for name in ("lpf_fast", "lpf_mid", "lpf_slow"):
            self._fviews[name][:] = np.where(src, self._fviews[name], x)
        o, n = self._fh[2 * F.RING_FAST], self._fh[2 * F.RING_FAST + 1]
        ring = self._floats[o:o + n].reshape(self.n_units, ring_len)
        ring[~src] = x[~src, None]

    def set_weights(self, pre, post, weights) -> int:
        """Set weights of the synapses given by (pre name, post name); returns how many.

        Every named pair must exist; plant->A weights are not synapses (see afferent weights).
        """
        b = self.built
        index = {(b.pre[s], b.post[s]): s for s in range(b.pre.size)}
        pos = {name: i for i, name in enumerate(b.unit_names)}
        count = 0
        for p, q, wv in zip(pre, post, weights):
            key = (pos[p], pos[q])
            if key not in index:
                raise KeyError(f"no synapse {p}->{q}")
            self._w[index[key]] = wv
            count += 1
        newly = (self._w != 0.0) & ~self._summed
        if np.any(newly):
            self._summed |= newly
            self._pack_ints(running=self._si.copy())
            self._views()
        self._refresh_sums()
        return count


_NO_NOISE = np.zeros((1, 0, 0))
_NOISE_BATCH = 500   # blocks; the closed loop runs up to this many per compiled call
"""Blocks of noise drawn per generator call."""
