"""Spec -> flat arrays: one entry per unit and one per synapse, ready for the kernel.

Units are numbered in population order; synapses are sorted by (postsynaptic unit, port) so each
unit's inputs at a port are one contiguous slice. All randomness (heterogeneity, initial
activities, initial weights) comes from child generators of ``np.random.SeedSequence(seed)``,
one per purpose, so switching heterogeneity off does not change the initial weights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import BrainConfig, ConfigError
from .kernel import N_PORTS, Model, Rule
from .spec import ACT, CHG, DH, IC, LOG, SIGMOID, SOURCE, STATIC, NetworkSpec, UniformWeights, build_spec

MODEL_CODES = {LOG: int(Model.LOG), SIGMOID: int(Model.SIGMOID), ACT: int(Model.ACT),
               SOURCE: int(Model.SOURCE)}
RULE_CODES = {STATIC: int(Rule.STATIC), DH: int(Rule.DH), IC: int(Rule.IC), CHG: int(Rule.CHG)}


@dataclass
class Timing:
    dt: float                # Euler substep (s)
    interval: float          # plasticity interval (s): filters and synapses update once in it
    block: float             # exchange interval with the plant (s)
    substeps: int            # substeps per interval
    intervals_per_block: int


@dataclass
class BuiltNetwork:
    """Flat description of a network (parameters and initial values; no running state)."""
    spec: NetworkSpec
    timing: Timing
    unit_names: list
    populations: dict
    model: np.ndarray
    tau: np.ndarray
    beta: np.ndarray
    eta: np.ndarray
    init: np.ndarray
    drive: np.ndarray            # (U, N_PORTS) 1.0 where the port enters the activation
    noise_sigma: np.ndarray
    adapt_amp: np.ndarray
    adapt_port: np.ndarray
    tau_fast: np.ndarray
    tau_mid: np.ndarray
    tau_slow: np.ndarray
    des_out: np.ndarray
    dh_err_port: np.ndarray
    dh_lat_port: np.ndarray
    dh_delay_steps: np.ndarray   # Delta t of eq:rga21 in plasticity intervals (-1: not a DH post)
    ic_err_port: np.ndarray
    m_slope_units: np.ndarray
    sa_slope_units: np.ndarray
    # synapses
    pre: np.ndarray
    post: np.ndarray
    port: np.ndarray
    delay: np.ndarray
    delay_substeps: np.ndarray
    delay_steps: np.ndarray
    rule: np.ndarray
    w0: np.ndarray
    lrate: np.ndarray
    w_sum: np.ndarray
    w_max: np.ndarray
    lam: np.ndarray
    projection_of: np.ndarray
    # wiring with the plant
    afferent_units: np.ndarray
    afferent_weights: np.ndarray
    alpha_units: np.ndarray
    act_unit: int
    sp_units: np.ndarray
    afferent_delay_substeps: int
    motor_delay_substeps: int
    input_filter_init: float
    act_params: dict
    adapt_trigger: float
    adapt_cap: float
    second_derivative_rate: float

    @property
    def n_units(self) -> int:
        return len(self.unit_names)

    @property
    def plastic(self) -> np.ndarray:
        """Indices of the non-static synapses (DH, IC and CHG), in synapse order."""
        return np.flatnonzero(self.rule != RULE_CODES[STATIC])


def _steps(cfg: BrainConfig, key: str, seconds: float, unit: float, what: str) -> int:
    n = seconds / unit
    if abs(n - round(n)) > 1e-6:
        raise ConfigError(f"must be a multiple of the {what} ({unit} s)", file=str(cfg.path),
                          key=key, value=seconds)
    return int(round(n))


def seed_children(seed: int):
    """Independent streams of ``seed``: heterogeneity, initial activities, weights, noise."""
    return np.random.SeedSequence(seed).spawn(4)


def build_network(cfg: BrainConfig, seed: int = 1, *, heterogeneity: bool = True,
                  ablate=frozenset(), spec: NetworkSpec | None = None) -> BuiltNetwork:
    """Build the flat network of ``cfg``; randomness from ``SeedSequence(seed)``.

    ``spec`` replaces the configuration's own populations and projections (tests use small
    hand-made networks with the configuration's timing and ACT/adaptation constants).
    """
    spec = build_spec(cfg, ablate) if spec is None else spec
    t = cfg.values["timing"]
    timing = Timing(dt=t["substep"], interval=t["plasticity_interval"], block=t["block"],
                    substeps=int(round(t["plasticity_interval"] / t["substep"])),
                    intervals_per_block=int(round(t["block"] / t["plasticity_interval"])))
    het_rng, init_rng, weight_rng = (np.random.default_rng(s) for s in seed_children(seed)[:3])
    spread = cfg.values["heterogeneity"]["spread"] if heterogeneity else 0.0

    names, populations, offset = [], {}, {}
    cols = {k: [] for k in ("model", "tau", "beta", "eta", "init", "noise", "adapt_amp",
                            "adapt_port", "fast", "mid", "slow", "des_out", "dh_err", "dh_lat",
                            "dh_steps", "ic_err", "m_knob", "sa_knob")}
    drive = []
    for pop in spec.populations:
        n = pop.size
        offset[pop.name] = len(names)
        populations[pop.name] = np.arange(len(names), len(names) + n)
        names += [f"{pop.name}{i}" for i in range(n)]

        def per_unit(values, default=np.nan, n=n):
            return np.asarray(values, dtype=float) if len(values) else np.full(n, default)

        tau, beta, eta = per_unit(pop.tau, 1.0), per_unit(pop.beta), per_unit(pop.eta)
        if isinstance(pop.init, UniformWeights):
            init = init_rng.uniform(pop.init.low, pop.init.high, n)
        else:
            init = per_unit(pop.init)
        factors = {p: 1.0 + spread * (het_rng.random(n) - 0.5) for p in pop.heterogeneous}
        tau = tau * factors.get("tau", 1.0)
        beta = beta * factors.get("beta", 1.0)
        eta = eta * factors.get("eta", 1.0) + pop.eta_offset
        init = init * factors.get("init", 1.0)
        cols["model"] += [MODEL_CODES[pop.model]] * n
        cols["tau"] += list(tau)
        cols["beta"] += list(beta)
        cols["eta"] += list(eta)
        cols["init"] += list(init)
        cols["noise"] += [pop.noise_sigma] * n
        cols["adapt_amp"] += [pop.adapt_amp] * n
        cols["adapt_port"] += [pop.adapt_port] * n
        cols["fast"] += [pop.tau_fast] * n
        cols["mid"] += [pop.tau_mid] * n
        cols["slow"] += [pop.tau_slow] * n
        cols["des_out"] += [pop.des_out_w_abs_sum] * n
        if pop.dh_ports is not None:
            err, lat, cid = pop.dh_ports
            steps = int(round(cid / timing.interval))
            cols["dh_err"] += [err] * n
            cols["dh_lat"] += [lat] * n
            cols["dh_steps"] += [steps] * n
        else:
            cols["dh_err"] += [-1] * n
            cols["dh_lat"] += [-1] * n
            cols["dh_steps"] += [-1] * n
        cols["ic_err"] += [pop.ic_error_port] * n
        cols["m_knob"] += [pop.gain_knob == "m_slope"] * n
        cols["sa_knob"] += [pop.gain_knob == "sa_slope"] * n
        mask = np.zeros(N_PORTS)
        mask[list(pop.drive_ports)] = 1.0
        drive += [mask] * n

    # ---- synapses
    rows = []
    for p_id, pr in enumerate(spec.projections):
        if isinstance(pr.weights, UniformWeights):
            w = weight_rng.uniform(pr.weights.low, pr.weights.high, len(pr.pairs))
        else:
            w = np.asarray(pr.weights, dtype=float)
        dkey = f"delays ({pr.name})"
        dsub = _steps(cfg, dkey, pr.delay, timing.dt, "substep")
        dstep = _steps(cfg, dkey, pr.delay, timing.interval, "plasticity interval")
        if dstep < 1:
            raise ConfigError("every delay must be at least one plasticity interval",
                              file=str(cfg.path), key=dkey, value=pr.delay)
        for (i, j), wk in zip(pr.pairs, w):
            rows.append((offset[pr.target] + j, pr.port, offset[pr.source] + i, dsub, dstep,
                         RULE_CODES[pr.rule], wk, pr.lrate, pr.w_sum, pr.w_max, pr.lam,
                         pr.delay, p_id))
    order = sorted(range(len(rows)), key=lambda k: (rows[k][0], rows[k][1]))  # stable
    arr = [rows[k] for k in order]

    def col(idx, dtype):
        return np.array([r[idx] for r in arr], dtype=dtype)

    d = cfg.values["delays"]
    aff_dsub = _steps(cfg, "delays.afferent", d["afferent"], timing.dt, "substep")
    motor_dsub = _steps(cfg, "delays.motor", d["motor"], timing.dt, "substep")
    act = cfg.values["ACT"]
    return BuiltNetwork(
        spec=spec, timing=timing, unit_names=names, populations=populations,
        model=np.array(cols["model"], dtype=np.int64), tau=np.array(cols["tau"]),
        beta=np.array(cols["beta"]), eta=np.array(cols["eta"]), init=np.array(cols["init"]),
        drive=np.array(drive), noise_sigma=np.array(cols["noise"]),
        adapt_amp=np.array(cols["adapt_amp"]),
        adapt_port=np.array(cols["adapt_port"], dtype=np.int64),
        tau_fast=np.array(cols["fast"]), tau_mid=np.array(cols["mid"]),
        tau_slow=np.array(cols["slow"]), des_out=np.array(cols["des_out"]),
        dh_err_port=np.array(cols["dh_err"], dtype=np.int64),
        dh_lat_port=np.array(cols["dh_lat"], dtype=np.int64),
        dh_delay_steps=np.array(cols["dh_steps"], dtype=np.int64),
        ic_err_port=np.array(cols["ic_err"], dtype=np.int64),
        m_slope_units=np.array(cols["m_knob"], dtype=bool),
        sa_slope_units=np.array(cols["sa_knob"], dtype=bool),
        pre=col(2, np.int64), post=col(0, np.int64), port=col(1, np.int64),
        delay=col(11, float), delay_substeps=col(3, np.int64), delay_steps=col(4, np.int64),
        rule=col(5, np.int64), w0=col(6, float), lrate=col(7, float), w_sum=col(8, float),
        w_max=col(9, float), lam=col(10, float), projection_of=col(12, np.int64),
        afferent_units=populations.get("A", np.zeros(0, np.int64)).copy(),
        afferent_weights=np.asarray(spec.afferent_weights, dtype=float),
        alpha_units=populations.get("alpha", np.zeros(0, np.int64)).copy(),
        act_unit=int(populations["ACT"][0]) if "ACT" in populations else -1,
        sp_units=populations.get("S_P", np.zeros(0, np.int64)).copy(),
        afferent_delay_substeps=aff_dsub,
        motor_delay_substeps=motor_dsub,
        input_filter_init=cfg.values["timing"]["input_filter_init"],
        act_params=dict(act), adapt_trigger=cfg.values["adaptation"]["trigger"],
        adapt_cap=cfg.values["adaptation"]["cap"],
        second_derivative_rate=cfg.values["dh"]["second_derivative_rate"])
