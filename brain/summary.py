"""The network summary behind ``cosim info --config NAME [--json]``."""
from __future__ import annotations

from .config import BrainConfig, load_config
from .spec import STATIC, build_spec

_RULE_LABELS = {"static": "static", "dh": "DH (eq:rga21)", "ic": "IC (eq:inp_corr)",
                "chg": "CHG (eq:chg_syn)"}


def network_summary(config, ablate=frozenset()) -> dict:
    """Populations and sizes, projections (delay, rule, connection count), unit and synapse
    totals of a configuration (a ``BrainConfig`` or anything ``load_config`` accepts)."""
    cfg = config if isinstance(config, BrainConfig) else load_config(config)
    spec = build_spec(cfg, ablate)
    timing = cfg.values["timing"]
    projections = [{"name": p.name, "source": p.source, "target": p.target, "port": p.port,
                    "delay_ms": round(1000.0 * p.delay, 6), "rule": p.rule,
                    "connections": len(p.pairs)} for p in spec.projections]
    n_syn = sum(p["connections"] for p in projections)
    n_plastic = sum(p["connections"] for p in projections if p["rule"] != STATIC)
    return {
        "config": cfg.name,
        "number": cfg.number,
        "description": cfg.values["description"],
        "file": str(cfg.path),
        "variant_of": None if cfg.base is None else {
            "config": cfg.base, "file": str(cfg.base_path),
            "overrides": [{"key": k, "base": _jsonable(old), "value": _jsonable(new)}
                          for k, old, new in cfg.overrides]},
        "populations": [{"name": p.name, "size": p.size, "model": p.model}
                        for p in spec.populations],
        "projections": projections,
        "n_units": sum(p.size for p in spec.populations),
        "n_synapses": n_syn,
        "n_plastic_synapses": n_plastic,
        "afferent_inputs": len(spec.afferent_weights),
        "timing": {"substep_ms": 1000.0 * timing["substep"],
                   "plasticity_interval_ms": 1000.0 * timing["plasticity_interval"],
                   "block_ms": 1000.0 * timing["block"]},
        "delays_ms": {"afferent": 1000.0 * cfg.values["delays"]["afferent"],
                      "motor": 1000.0 * cfg.values["delays"]["motor"]},
    }


def format_summary(d: dict) -> str:
    """Human-readable form of ``network_summary``'s dictionary."""
    lines = [f"configuration {d['number']} '{d['config']}': {d['description']}",
             f"  file {d['file']}",
             *_variant_lines(d.get("variant_of")),
             f"  timing: Euler substep {d['timing']['substep_ms']:g} ms, plasticity every "
             f"{d['timing']['plasticity_interval_ms']:g} ms, exchange block "
             f"{d['timing']['block_ms']:g} ms; afferent delay {d['delays_ms']['afferent']:g} ms, "
             f"motor delay {d['delays_ms']['motor']:g} ms",
             "", "populations:"]
    for p in d["populations"]:
        lines.append(f"  {p['name']:<6} {p['size']:>3}  {p['model']}")
    lines += ["", f"  {'projection':<14} {'port':>4} {'delay':>8} {'connections':>11}  rule"]
    for p in d["projections"]:
        lines.append(f"  {p['name']:<14} {p['port']:>4} {p['delay_ms']:>5g} ms "
                     f"{p['connections']:>11}  {_RULE_LABELS.get(p['rule'], p['rule'])}")
    lines += ["", f"n_units {d['n_units']}, synapses {d['n_synapses']} "
                  f"(plastic {d['n_plastic_synapses']}), afferent inputs {d['afferent_inputs']}"]
    return "\n".join(lines)


def _jsonable(value):
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _short(value) -> str:
    if value is None:
        return "(not set)"
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
        return f"a {len(value)}x{len(value[0])} matrix"
    return repr(value)


def _variant_lines(variant) -> list[str]:
    """The overlay's changes to its base, one line each (``cosim info`` of e.g. static@as-run)."""
    if not variant:
        return []
    lines = [f"  variant of '{variant['config']}' ({variant['file']}); it changes:"]
    lines += [f"    {o['key']}: {_short(o['base'])} -> {_short(o['value'])}"
              for o in variant["overrides"]] or ["    nothing"]
    return lines
