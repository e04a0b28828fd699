"""Declarative description of the network: populations and projections, built from a config.

Nothing here holds simulation state: ``build_spec`` turns a ``BrainConfig`` (plus the ablations)
into a ``NetworkSpec`` listing every population (unit model, parameters, ports) and every
projection (source, target, input port, delay, connection pairs, initial weights, rule). The
builder (``brain.build``) turns that into the flat arrays the kernel steps.

Muscles are numbered 0..5 (notes §1.2); antagonist pairs (0,3), (1,2), (4,5).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .config import BrainConfig

N_MUSCLES = 6
ANTAGONIST = (3, 2, 1, 0, 5, 4)
"""Index of each muscle's antagonist."""

# Pairwise muscle relations inside the spinal cord (notes §3.5); every list is symmetric.
ANTAGONISTS = ((0, 3), (1, 2), (4, 5))
PARTIAL_ANTAGONISTS = ((0, 2), (0, 5), (3, 4), (1, 3))
SYNERGISTS = ((0, 1), (0, 4), (2, 3), (3, 5))
PARTIAL_SYNERGISTS = ((1, 4), (2, 5))
UNRELATED = ((1, 5), (2, 4))

SYNERGY_PAIRS = ((0, 1), (2, 3), (0, 2), (1, 3), (0, 4), (3, 5),
                 (0, 5), (3, 4), (1, 4), (2, 5), (1, 5), (2, 4))
"""Motoneurons driven by SYNE_k/SYNI_k in configuration 4; pairs (2m, 2m+1) are antagonists."""

MIXING_R = np.array([[1, 1, 1, 1, 1, 1],
                     [1, 1, 1, -1, -1, -1],
                     [1, -2, 1, -1, 2, -1],
                     [-1, -1, 2, 2, -1, -1],
                     [-1, 1, 0, 0, 1, -1],
                     [-1, 0, 1, -1, 0, 1]], dtype=float)
"""The orthogonal matrix R of the mixed-errors network (paper, Appendix "Variations")."""

ABLATIONS = frozenset({"act", "noise", "dh", "ic", "ia_ib", "agonist_antagonist"})

# Unit models.
LOG, SIGMOID, ACT, SOURCE = "log", "sigmoid", "act", "source"
# Plasticity rules.
STATIC, DH, IC, CHG = "static", "dh", "ic", "chg"


@dataclass(frozen=True)
class UniformWeights:
    """Initial weights drawn independently from U(low, high) for each synapse."""
    low: float
    high: float


@dataclass(frozen=True)
class PopulationSpec:
    """A population of identical units.

    ``drive_ports``: input ports whose scaled sum enters the unit's activation function;
    ``adapt_port``: port whose input triggers I_adapt (eq:low-pass/eq:decay), -1 if none;
    ``dh_ports``: (error port, lateral port, Delta t in s) when the unit is postsynaptic to
    eq:rga21 synapses; ``ic_error_port``: error port of eq:inp_corr synapses onto the unit.
    ``heterogeneous``: parameters multiplied by 1 + spread*(U - 0.5) (the paper's ^x).
    """
    name: str
    size: int
    model: str
    tau: tuple = ()
    beta: tuple = ()
    eta: tuple = ()
    eta_offset: float = 0.0
    init: tuple | UniformWeights = ()
    drive_ports: tuple[int, ...] = (0,)
    noise_sigma: float = 0.0
    adapt_amp: float = 0.0
    adapt_port: int = -1
    tau_fast: float = np.inf
    tau_mid: float = np.inf
    tau_slow: float = np.inf
    des_out_w_abs_sum: float = 1.0
    dh_ports: tuple | None = None
    ic_error_port: int = -1
    heterogeneous: tuple[str, ...] = ()
    gain_knob: str = ""


@dataclass(frozen=True)
class ProjectionSpec:
    """Connections from ``source`` to ``target`` population at input ``port`` of the target.

    ``pairs``: (pre index, post index) within the two populations; ``weights``: one initial
    weight per pair, or ``UniformWeights``; ``rule``: static, dh (eq:rga21 + eq:w_norm),
    ic (eq:inp_corr) or chg (eq:chg_syn).
    """
    name: str
    source: str
    target: str
    port: int
    delay: float
    pairs: tuple[tuple[int, int], ...]
    weights: tuple | UniformWeights
    rule: str = STATIC
    lrate: float = 0.0
    w_sum: float = np.nan
    w_max: float = np.nan
    lam: float = 0.0


@dataclass
class NetworkSpec:
    config_name: str
    populations: list[PopulationSpec] = field(default_factory=list)
    projections: list[ProjectionSpec] = field(default_factory=list)
    afferent_targets: tuple[str, tuple[int, ...]] = ("A", tuple(range(18)))
    afferent_weights: tuple[float, ...] = ()
    motor_source: str = "alpha"

    def population(self, name: str) -> PopulationSpec:
        for pop in self.populations:
            if pop.name == name:
                return pop
        raise KeyError(name)


def _six(value) -> tuple:
    return tuple(float(v) for v in value) if np.ndim(value) else (float(value),) * N_MUSCLES


def _all_to_all(n_pre: int, n_post: int) -> tuple:
    return tuple((i, j) for i in range(n_pre) for j in range(n_post))


def ago_core() -> np.ndarray:
    """Hand-set agonist matrix W[target, source]: 1 for the muscle itself, 0.5 for synergists."""
    w = np.eye(N_MUSCLES)
    for a, b in SYNERGISTS:
        w[a, b] = w[b, a] = 0.5
    return w


def antag_core() -> np.ndarray:
    """Column j is column ANTAGONIST[j] of ``ago_core`` (1 from the antagonist)."""
    return ago_core()[:, list(ANTAGONIST)]


def _row_normalised(w: np.ndarray, total: float) -> np.ndarray:
    return total * w / w.sum(axis=1, keepdims=True)


def _matrix_projection(name, source, target, port, delay, w_target_source, **kw):
    """All-to-all projection whose weights come from a W[target, source] matrix."""
    n_post, n_pre = w_target_source.shape
    pairs = _all_to_all(n_pre, n_post)
    weights = tuple(float(w_target_source[j, i]) for i, j in pairs)
    return ProjectionSpec(name, source, target, port, delay, pairs, weights, **kw)


def build_spec(cfg: BrainConfig, ablate=frozenset()) -> NetworkSpec:
    """Populations and projections of configuration ``cfg`` with the given ablations removed.

    Ablations: ``act`` (ACT's outputs cut, so no adaptation is ever triggered), ``noise``
    (exploration noise off for good), ``dh`` (DH rates 0: random M->C/alpha or S_PA->M weights
    frozen), ``ic`` (IC rates 0, A->C/M frozen at w_sum/N each), ``ia_ib`` (A->C and A->M take
    the II A units instead of Ib/Ia), ``agonist_antagonist`` (the four C->C inter-trio weights 0).
    """
    ablate = frozenset(ablate)
    unknown = ablate - ABLATIONS
    if unknown:
        raise ValueError(f"unknown ablation(s) {sorted(unknown)}; allowed: {sorted(ABLATIONS)}")
    v = cfg.values
    d = v["delays"]
    layout = v["spinal_cord"]["layout"]
    c_names = ("SYNE", "SYNI") if layout == "synergistic" else ("CE", "CI")
    n_c = len(SYNERGY_PAIRS) if layout == "synergistic" else N_MUSCLES
    spec = NetworkSpec(config_name=cfg.name)
    pops = spec.populations
    proj = spec.projections

    # ---- populations (order fixes unit indices: A, S_A, S_P, S_PA, M, CE, CI, alpha, ACT, CHG)
    a = v["A"]
    thresholds = _six(a["thresh_Ib"]) + _six(a["thresh_Ia"]) + _six(a["thresh_II"])
    pops.append(PopulationSpec("A", 18, LOG, tau=(a["tau"],) * 18, eta=thresholds,
                               init=(0.0,) * 18, tau_fast=a["tau_fast"]))
    spec.afferent_weights = ((a["afferent_weight_Ib"],) * 6 + (a["afferent_weight_Ia"],) * 6
                             + (a["afferent_weight_II"],) * 6)
    s_a = v["S_A"]
    pops.append(PopulationSpec("S_A", 6, SIGMOID, tau=(s_a["tau"],) * 6, beta=(s_a["beta"],) * 6,
                               eta=_six(s_a["eta"]), init=(s_a["init"],) * 6,
                               gain_knob="sa_slope"))
    s_p = v["S_P"]
    pops.append(PopulationSpec("S_P", 6, SOURCE, init=(s_p["init"],) * 6,
                               tau_fast=s_p["tau_fast"], tau_mid=s_p["tau_mid"]))
    spa = v["S_PA"]
    spa_dh = v["SPA_M"]["rule"] == "dh"
    pops.append(PopulationSpec("S_PA", 12, SIGMOID, tau=(spa["tau"],) * 12,
                               beta=(spa["beta"],) * 12, eta=(spa["eta"],) * 12,
                               init=(spa["init"],) * 12, tau_fast=spa["tau_fast"],
                               tau_mid=spa["tau_mid"], des_out_w_abs_sum=spa["des_out_w_abs_sum"],
                               heterogeneous=("beta", "eta", "tau", "init")))
    m = v["M"]
    m_noise = 0.0 if "noise" in ablate else m["noise_sigma"]
    pops.append(PopulationSpec(
        "M", 12, SIGMOID, tau=(m["tau"],) * 12, beta=(m["beta"],) * 12, eta=(m["eta"],) * 12,
        eta_offset=v["A_M"]["w_sum"] / 2.0,  # notes §3.2: the threshold includes A_M.w_sum/2
        init=(m["init"],) * 12, drive_ports=(1, 2, 3), noise_sigma=m_noise,
        adapt_amp=m["adapt_amp"], adapt_port=0 if m["adapt_amp"] > 0 else -1,
        tau_fast=m["tau_fast"], tau_mid=m["tau_mid"], tau_slow=m["tau_slow"],
        des_out_w_abs_sum=m["des_out_w_abs_sum"],
        dh_ports=(1, 3, cfg.require("M", "cid")) if spa_dh else None,
        ic_error_port=1 if v["A_M"]["rule"] == "ic" else -1,
        heterogeneous=("beta", "eta", "tau", "init"), gain_knob="m_slope"))
    mc_dh = v["M_C"]["rule"] == "dh"
    cid = v["spinal_cord"]["cid"]
    for name, sec in zip(c_names, ("CE", "CI")):
        c = v[sec]
        pops.append(PopulationSpec(
            name, n_c, SIGMOID, tau=(c["tau"],) * n_c, beta=(c["beta"],) * n_c,
            eta=(c["eta"],) * n_c, init=UniformWeights(c["init_low"], c["init_high"]),
            drive_ports=(0, 1, 2), noise_sigma=0.0 if "noise" in ablate else c["noise_sigma"],
            adapt_amp=c["adapt_amp"], adapt_port=3, tau_fast=c["tau_fast"],
            tau_mid=c["tau_mid"], tau_slow=c["tau_slow"],
            dh_ports=(0, 1, cid) if mc_dh else None,
            ic_error_port=0 if v["A_C"]["rule"] == "ic" else -1))
    al = v["alpha"]
    pops.append(PopulationSpec(
        "alpha", 6, SIGMOID, tau=(al["tau"],) * 6, beta=(al["beta"],) * 6, eta=(al["eta"],) * 6,
        init=(al["init"],) * 6, drive_ports=(0, 1, 2), tau_fast=al["tau_fast"],
        tau_mid=al["tau_mid"],
        # notes §3.6: the alpha units' Delta t is cid minus the C->alpha delay
        dh_ports=(0, 1, cid - d["C_alpha"]) if v["M_alpha"]["rule"] == "dh" else None,
        heterogeneous=("beta", "eta", "tau", "init")))
    act = v["ACT"]
    pops.append(PopulationSpec("ACT", 1, ACT, init=(act["init"],), drive_ports=(0,),
                               tau_slow=act["tau_slow"]))
    chg = v["CHG"]
    pops.append(PopulationSpec("CHG", 1, SIGMOID, tau=(chg["tau"],), beta=(chg["beta"],),
                               eta=(chg["eta"],), init=(chg["init"],)))

    # ---- projections
    links = v["links"]
    one6 = tuple((i, i) for i in range(6))
    proj.append(ProjectionSpec("A->S_A", "A", "S_A", 0, d["A_SA"],
                               tuple((12 + i, i) for i in range(6)), (links["A_SA"],) * 6))
    dual = one6 + tuple((i, 6 + i) for i in range(6))  # S_PA_i: S_A_i - S_P_i; S_PA_6+i: reverse
    proj.append(ProjectionSpec("S_A->S_PA", "S_A", "S_PA", 0, d["SA_SPA"], dual,
                               (1.0,) * 6 + (-1.0,) * 6))
    proj.append(ProjectionSpec("S_P->S_PA", "S_P", "S_PA", 0, d["SP_SPA"], dual,
                               (-1.0,) * 6 + (1.0,) * 6))
    chg_syn = v["CHG_syn"]
    proj.append(ProjectionSpec("S_P->CHG", "S_P", "CHG", 0, d["SP_CHG"],
                               tuple((i, 0) for i in range(6)), (chg_syn["init"],) * 6, rule=CHG,
                               lrate=chg_syn["lrate"]))
    proj.append(ProjectionSpec("S_PA->ACT", "S_PA", "ACT", 0, d["SPA_ACT"],
                               tuple((i, 0) for i in range(12)), (links["SPA_ACT"],) * 12))
    proj.append(ProjectionSpec("CHG->ACT", "CHG", "ACT", 1, d["CHG_ACT"], ((0, 0),),
                               (links["CHG_ACT"],)))
    act_out = 0.0 if "act" in ablate else 1.0
    for c_name in c_names:
        proj.append(ProjectionSpec(f"ACT->{c_name}", "ACT", c_name, 3, d["ACT_C"],
                                   tuple((0, j) for j in range(n_c)),
                                   (act_out * links["ACT_C"],) * n_c))
    if links["ACT_M"] != 0.0:
        proj.append(ProjectionSpec("ACT->M", "ACT", "M", 0, d["ACT_M"],
                                   tuple((0, j) for j in range(12)),
                                   (act_out * links["ACT_M"],) * 12))

    _add_spa_m(proj, cfg, ablate)
    if links["M_M"] != 0.0:
        # notes §3.5: built all-to-all (autapses included) with zeros except the dual pairs
        w = np.zeros((12, 12))
        for i in range(6):
            w[i, 6 + i] = w[6 + i, i] = links["M_M"]
        proj.append(_matrix_projection("M->M", "M", "M", 3, d["M_M"], w))
    _add_m_c(proj, cfg, ablate, c_names, n_c, layout)
    _add_a_inputs(proj, cfg, ablate, c_names, n_c)
    _add_spinal_cord(proj, cfg, ablate, c_names, layout)
    return spec


def _dh_kwargs(cfg, section, ablate):
    lrate = 0.0 if "dh" in ablate else cfg.require(section, "lrate")
    return dict(rule=DH, lrate=lrate, w_sum=cfg.require(section, "w_sum"),
                lam=cfg.values["dh"]["lambda"]), UniformWeights(cfg.require(section, "init_low"),
                                                               cfg.require(section, "init_high"))


def _add_spa_m(proj, cfg, ablate):
    sec = cfg.values["SPA_M"]
    delay = cfg.values["delays"]["SPA_M"]
    rule = sec["rule"]
    if "matrix" in sec and rule != "mixed":
        raise cfg.error("SPA_M.matrix is only used with rule \"mixed\"", "SPA_M.rule", rule)
    if rule == "one_to_one":
        w = cfg.require("SPA_M", "weight")
        proj.append(ProjectionSpec("S_PA->M", "S_PA", "M", 1, delay,
                                   tuple((i, i) for i in range(12)), (w,) * 12))
    elif rule == "mixed":
        if "matrix" in sec:      # an explicit W[M, S_PA], e.g. the original's realised one
            w = np.array(sec["matrix"], dtype=float)
        else:
            r_star = MIXING_R / np.linalg.norm(MIXING_R, axis=1, keepdims=True)
            w = np.block([[r_star, -r_star], [-r_star, r_star]])  # as the paper writes it
        proj.append(_matrix_projection("S_PA->M", "S_PA", "M", 1, delay, w))
    else:
        kw, init = _dh_kwargs(cfg, "SPA_M", ablate)
        proj.append(ProjectionSpec("S_PA->M", "S_PA", "M", 1, delay, _all_to_all(12, 12),
                                   init, **kw))


def _add_m_c(proj, cfg, ablate, c_names, n_c, layout):
    v = cfg.values
    d = v["delays"]
    if v["M_C"]["rule"] == "dh":
        kw, init = _dh_kwargs(cfg, "M_C", ablate)
        for c_name in c_names:
            proj.append(ProjectionSpec(f"M->{c_name}", "M", c_name, 0, d["M_C"],
                                       _all_to_all(12, n_c), init, **kw))
    else:
        if layout == "synergistic":
            raise cfg.error("the synergistic layout needs a plastic M->C projection",
                            "M_C.rule", "static")
        w_sum = cfg.require("M_C", "w_sum")
        ago, antag = ago_core(), antag_core()
        w_ce = _row_normalised(np.hstack([ago, antag]), w_sum)  # W[CE, M0..M11]
        w_ci = _row_normalised(np.hstack([antag, ago]), w_sum)
        proj.append(_matrix_projection("M->CE", "M", "CE", 0, d["M_C"], w_ce))
        proj.append(_matrix_projection("M->CI", "M", "CI", 0, d["M_C"], w_ci))
    if v["M_alpha"]["rule"] == "dh":
        kw, init = _dh_kwargs(cfg, "M_alpha", ablate)
        proj.append(ProjectionSpec("M->alpha", "M", "alpha", 0, d["M_alpha"],
                                   _all_to_all(12, 6), init, **kw))
    else:
        half = 0.5 * cfg.require("M_alpha", "w_sum")
        w = np.zeros((6, 12))
        for i in range(6):
            w[i, i] = half
            w[i, 6 + ANTAGONIST[i]] = half
        proj.append(_matrix_projection("M->alpha", "M", "alpha", 0, d["M_alpha"], w))


def _add_a_inputs(proj, cfg, ablate, c_names, n_c):
    """A->C and A->M: input-correlation synapses or the hand-set static matrices."""
    v = cfg.values
    d = v["delays"]
    ii_only = "ia_ib" in ablate
    for sec, targets, delay, port in (("A_C", c_names, d["A_C"], 2), ("A_M", ("M",), d["A_M"], 2)):
        s = v[sec]
        if ii_only:
            sources = tuple(range(12, 18))
        elif sec == "A_C" and s["sources"] == "Ib_Ia_II":
            sources = tuple(range(18))
        else:
            sources = tuple(range(12))
        w_sum = cfg.require(sec, "w_sum")
        if s["rule"] == "ic":
            n_post = 12 if sec == "A_M" else n_c
            pairs = tuple((i, j) for i in sources for j in range(n_post))
            frozen = "ic" in ablate
            init = w_sum / len(sources) if frozen else cfg.require(sec, "init")
            for target in targets:
                proj.append(ProjectionSpec(
                    f"A->{target}", "A", target, port, delay, pairs, (init,) * len(pairs),
                    rule=IC, lrate=0.0 if frozen else cfg.require(sec, "lrate"), w_sum=w_sum,
                    w_max=cfg.require(sec, "w_max_frac") * w_sum))
        else:
            antag, ago = antag_core(), ago_core()
            if sec == "A_C":
                blocks = [antag] if ii_only else [antag, 0.5 * antag]
                w = _row_normalised(np.hstack(blocks), w_sum)
                mats = {t: w for t in targets}  # notes §3.5: the same matrix to CE and CI
            else:
                top = [antag] if ii_only else [antag, 0.5 * antag]
                bottom = [ago] if ii_only else [ago, 0.5 * ago]
                mats = {"M": _row_normalised(np.vstack([np.hstack(top), np.hstack(bottom)]),
                                             w_sum)}
            for target, w in mats.items():
                full = np.zeros((w.shape[0], 18))
                full[:, list(sources)] = w
                n_post = w.shape[0]
                pairs = tuple((i, j) for i in sources for j in range(n_post))
                weights = tuple(float(full[j, i]) for i, j in pairs)
                proj.append(ProjectionSpec(f"A->{target}", "A", target, port, delay, pairs,
                                           weights))


def _add_spinal_cord(proj, cfg, ablate, c_names, layout):
    """Connections inside C and from C to alpha (notes §3.5)."""
    v = cfg.values
    d = v["delays"]
    sc = v["spinal_cord"]
    ce, ci = c_names
    inter = 0.0 if "agonist_antagonist" in ablate else 1.0
    if layout == "synergistic":
        n = len(SYNERGY_PAIRS)
        proj.append(ProjectionSpec(f"{ce}->{ci}", ce, ci, 1, d["C_C"],
                                   tuple((k, k) for k in range(n)) +
                                   tuple((k ^ 1, k) for k in range(n)),
                                   (sc["CE_CI_same"],) * n + (inter * sc["CE_CI_antagonist"],) * n))
        proj.append(ProjectionSpec(f"{ci}->{ce}", ci, ce, 1, d["C_C"],
                                   tuple((k, k) for k in range(n)), (sc["CI_CE_same"],) * n))
        drive = tuple((k, mus) for k, pair in enumerate(SYNERGY_PAIRS) for mus in pair)
        proj.append(ProjectionSpec(f"{ce}->alpha", ce, "alpha", 2, d["C_alpha"], drive,
                                   (sc["CE_alpha"],) * len(drive)))
        proj.append(ProjectionSpec(f"{ci}->alpha", ci, "alpha", 2, d["C_alpha"], drive,
                                   (sc["CI_alpha"],) * len(drive)))
        return

    def sym(pairs):
        return tuple(p for a, b in pairs for p in ((a, b), (b, a)))

    ce_ce = ([(p, inter * sc["CE_CE_synergist"]) for p in sym(SYNERGISTS)]
             + [(p, inter * sc["CE_CE_partial_synergist"]) for p in sym(PARTIAL_SYNERGISTS)]
             + [(p, 0.0) for p in sym(UNRELATED)])
    ce_ci = ([((i, i), sc["CE_CI_same"]) for i in range(6)]
             + [(p, inter * sc["CE_CI_antagonist"]) for p in sym(ANTAGONISTS)]
             + [(p, inter * sc["CE_CI_partial_antagonist"]) for p in sym(PARTIAL_ANTAGONISTS)]
             + [(p, 0.0) for p in sym(UNRELATED)])
    ci_ce = [((i, i), sc["CI_CE_same"]) for i in range(6)] + [(p, 0.0) for p in sym(UNRELATED)]
    ci_ci = [(p, 0.0) for p in sym(UNRELATED)]
    for name, src, dst, table in ((f"{ce}->{ce}", ce, ce, ce_ce), (f"{ce}->{ci}", ce, ci, ce_ci),
                                  (f"{ci}->{ce}", ci, ce, ci_ce), (f"{ci}->{ci}", ci, ci, ci_ci)):
        proj.append(ProjectionSpec(name, src, dst, 1, d["C_C"], tuple(p for p, _ in table),
                                   tuple(w for _, w in table)))
    proj.append(ProjectionSpec("alpha->alpha", "alpha", "alpha", 1, d["alpha_alpha"],
                               tuple((i, j) for i in range(6) for j in range(6) if i != j),
                               (0.0,) * 30))  # null links: they only feed the lateral average
    proj.append(ProjectionSpec(f"{ce}->alpha", ce, "alpha", 2, d["C_alpha"],
                               tuple((i, i) for i in range(6)), (sc["CE_alpha"],) * 6))
    proj.append(ProjectionSpec(f"{ci}->alpha", ci, "alpha", 2, d["C_alpha"],
                               tuple((i, i) for i in range(6)), (sc["CI_alpha"],) * 6))


INPUT_UNIT = "INP"
"""The constant source unit of the isolated cord (value 1)."""


def spinal_sites(cfg: BrainConfig) -> tuple[str, str, int]:
    """(excitatory name, inhibitory name, number of sites) of the configuration's spinal cord:
    ("CE", "CI", 6) for the pairs layout, ("SYNE", "SYNI", 12) for the synergistic one."""
    if cfg.values["spinal_cord"]["layout"] == "synergistic":
        return "SYNE", "SYNI", len(SYNERGY_PAIRS)
    return "CE", "CI", N_MUSCLES


def isolated_cord_spec(cfg: BrainConfig, stimulated=(), *, e_amp: float = 5.0,
                       i_amp: float = 2.0, delay: float = 0.01) -> NetworkSpec:
    """The isolated spinal cord of the direction-field experiments (paper, Results "Spinal
    stimulation produces convergent direction fields"; notes §4 "Direction fields").

    Only the C interneurons (CE/CI, or SYNE/SYNI in the synergistic layout) and the α
    motoneurons of ``cfg``, with their own C->C, C->α and α->α connections, plus one source
    unit ``INP`` (value 1): no A, S_A, S_P, S_PA, M, ACT or CHG, hence no afferent input, no
    plasticity, no noise and no adaptation (ACT never triggers it). ``INP`` drives the CE unit
    of every site in ``stimulated`` at its port 0 with weight ``e_amp`` (E_amp) and the CI unit
    of the same site with ``i_amp`` (I_amp), after ``delay`` s; unstimulated sites get nothing.
    """
    ce, ci, n_sites = spinal_sites(cfg)
    sites = tuple(int(k) for k in stimulated)
    if len(set(sites)) != len(sites) or any(not 0 <= k < n_sites for k in sites):
        raise ValueError(f"stimulated sites must be distinct integers in 0..{n_sites - 1}, "
                         f"got {tuple(stimulated)!r}")
    full = build_spec(cfg)
    keep = {ce, ci, "alpha"}
    populations = [replace(pop, noise_sigma=0.0, adapt_amp=0.0, adapt_port=-1, dh_ports=None,
                           ic_error_port=-1)
                   for pop in full.populations if pop.name in keep]
    populations.append(PopulationSpec(INPUT_UNIT, 1, SOURCE, init=(1.0,)))
    projections = [pr for pr in full.projections if pr.source in keep and pr.target in keep]
    if sites:
        pairs = tuple((0, k) for k in sites)
        projections.append(ProjectionSpec(f"{INPUT_UNIT}->{ce}", INPUT_UNIT, ce, 0, delay, pairs,
                                          (float(e_amp),) * len(sites)))
        projections.append(ProjectionSpec(f"{INPUT_UNIT}->{ci}", INPUT_UNIT, ci, 0, delay, pairs,
                                          (float(i_amp),) * len(sites)))
    return NetworkSpec(config_name=f"{cfg.name} (isolated cord)", populations=populations,
                       projections=projections, afferent_targets=("A", ()), afferent_weights=())
