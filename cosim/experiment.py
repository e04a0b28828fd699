"""One trial of the paper's protocol: training, then center-out, in one continuous simulation,
optionally followed by the PD-drift and mass-change stages (``cosim.protocols.STAGES``).

``run_trial`` is the main job behind ``cosim run``: it writes ``run.h5`` (incrementally),
``summary.json`` and the figures into the results folder. Each stage after center-out is
recorded in a file of its own, ``<stage>.h5`` (same layout, time running on), so every results
file holds center-out phases of one kind only and ``cosim.metrics.summarize`` applies to each.
With ``analyse=True`` the per-trial analyses of ``cosim.trial_analysis`` are written to
``analysis.json``.
"""
from __future__ import annotations

import json
import math
import platform
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from brain import Network, load_config
from brain.config import with_overrides

from .loop import ClosedLoop, exchange_hold_compensation
from .plant import Plant, rest_afferents
from .protocols import DEFAULT_STAGES, Protocol, build_schedule, check_stages, load_protocol

START_POSE = (0.0, math.pi / 2)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages whose behaviour the results depend on."""
    versions = {"python": platform.python_version()}
    for name in ("cosim", "numpy", "scipy", "numba", "fmpy", "h5py", "control", "matplotlib"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def target_patterns(net, schedule, plant, plant_parameters=None) -> dict:
    """S_P pattern of every distinct target of the schedule (notes §3.8).

    The pose comes from the plant's own kinematics and the II afferents at rest with the hand on
    the target from the plant FMU itself (instantiated at that pose), so a swapped plant gets
    patterns consistent with its own geometry; the brain maps them through A and S_A.
    """
    patterns = {}
    for pres in schedule:
        key = pres.target_xy
        if key not in patterns:
            pose = plant.inverse_kinematics(*key)
            afferents = rest_afferents(pose, plant.fmu_path, parameters=plant_parameters,
                                       port_map=plant.port_map)
            patterns[key] = np.asarray(net.sp_pattern_from_II(afferents[12:18]), dtype=float)
    return patterns


def loop_config(cfg, block_dt: float | None = None):
    """The brain configuration with its plant-side delays shortened by the exchange's hold.

    ``delays.afferent`` and ``delays.motor`` in the configuration are the paper's transmission
    delays (20 ms). Across the 10 ms exchange each signal is also held for one interval, which adds
    h/2 on average; the brain applies the rest (see ``cosim.loop``).
    """
    h = cfg["timing"]["block"] if block_dt is None else block_dt
    delays = cfg["delays"]
    return with_overrides(cfg, delays__afferent=exchange_hold_compensation(delays["afferent"], h),
                          delays__motor=exchange_hold_compensation(delays["motor"], h))


def default_out_dir(config_name: str, seed: int) -> Path:
    return Path("results") / f"{config_name}_seed{seed}"


def stage_file(stage: str) -> str:
    """Results file of a stage: ``run.h5`` for training and center-out, else ``<stage>.h5``."""
    return "run.h5" if stage in DEFAULT_STAGES else f"{stage}.h5"


def spa_to_m_matrix(net) -> np.ndarray:
    """The realised S_PA -> M weights W[j, s] (M unit j, S_PA unit s) of a network, (n_M, n_SPA).

    Read from ``Network.synapse_table`` and ``Network.weights`` (current values, so the learned
    weights of configuration 2); pairs without a synapse are 0.
    """
    m_units = [net.unit_names[i] for i in net.populations["M"]]
    spa_units = [net.unit_names[i] for i in net.populations["S_PA"]]
    row = {name: j for j, name in enumerate(m_units)}
    col = {name: s for s, name in enumerate(spa_units)}
    table = net.synapse_table()
    w = np.zeros((len(m_units), len(spa_units)))
    for pre, post, value in zip(table["pre"], table["post"], net.weights):
        if pre in col and post in row:
            w[row[post], col[pre]] += value
    return w


def run_trial(config="spinal", seed: int = 1, out_dir=None, *, plant_path=None, port_map=None,
              protocol: Protocol | None = None, progress: bool = True, figures: bool = True,
              ablate=frozenset(), plant_parameters=None, stages=DEFAULT_STAGES,
              analyse: bool = False, gain: float = 1.0, gain_choice: dict | None = None) -> dict:
    """Run the ``stages`` of the protocol for one configuration and seed; return the summary.

    Default: training + center-out (``cosim run``). Later stages (``drift``, ``light``,
    ``heavy``) continue the same simulation and are recorded in ``<stage>.h5``; their summaries
    (``cosim.metrics.summarize`` of each file) are under ``summary["stages"]``. Exploration noise
    follows each presentation's ``noise`` flag and the mass change sets the plant's parameters
    when its stage begins. With ``analyse`` the per-trial analyses (``cosim.trial_analysis``)
    go to ``analysis.json``.

    ``gain``: the slope multiplier k of M and S_A (``Network.set_gain(k, k)``, the paper's gain
    knob; S_P's target patterns follow it), 1 = the configuration's own slopes. ``gain_choice``:
    how k was chosen (``cosim.gain.GainChoice.as_dict``), stored in the metadata and summary.

    Everything random (initial weights, heterogeneity, noise, targets) derives from ``seed``.
    Results go to ``out_dir`` (default ``results/<config>_seed<seed>``).
    """
    from .figures import make_figures
    from .metrics import summarize
    from .record import RunWriter

    wall_start = time.perf_counter()
    stages = check_stages(stages)
    cfg = loop_config(load_config(config))
    # the configuration's own plant parameters (e.g. configuration 4's muscle gains), then the caller's
    plant_parameters = {**cfg.values.get("plant", {}), **(plant_parameters or {})}
    protocol = protocol or load_protocol()
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(cfg.name, seed)
    out_dir.mkdir(parents=True, exist_ok=True)

    plant = Plant(plant_path, port_map, start_pose=START_POSE, parameters=plant_parameters)
    fmu_path = plant.fmu_path
    link_lengths = plant.require_link_lengths()
    net = Network(cfg, seed=seed, ablate=frozenset(ablate))
    net.set_gain(gain, gain)
    gain_record = {"multiplier": float(gain), "mode": "fixed", **(gain_choice or {})}
    rng = np.random.default_rng([seed, 0x7A46E7])  # protocol stream, independent of the brain's
    schedule = build_schedule(protocol, rng, link_lengths=link_lengths, stages=stages)
    patterns = target_patterns(net, schedule, plant, plant_parameters)

    meta = {
        "config": cfg.name,
        "config_toml": cfg.source_text,
        "seed": seed,
        "ablate": sorted(ablate),
        "protocol_toml": protocol.source,
        "protocol": {k: v for k, v in protocol.__dict__.items() if k != "source"},
        "fmu": str(fmu_path),
        "port_map": plant.port_map.source,
        "link_lengths": plant.link_lengths,
        "plant_parameters": plant_parameters or {},
        "versions": package_versions(),
        "geometry": plant.geometry(),
        "block_dt": net.block_dt,
        "gain": gain_record,
    }
    if stages != DEFAULT_STAGES:
        meta["stages"] = list(stages)
    n_total = sum(round(p.duration_s / net.block_dt) for p in schedule)
    flush_blocks = max(1, round(protocol.flush_every_s / net.block_dt))
    files = list(dict.fromkeys(stage_file(stage) for stage in stages))
    spa_to_m: dict[str, np.ndarray] = {}     # the realised S_PA -> M weights at each stage's end

    loop = ClosedLoop(plant, net)
    bar = _progress_bar(n_total, net.block_dt, enabled=progress)
    noise_on = True  # a new network's noise is on (the "noise" ablation is kept by set_noise)
    try:
        for file in files:
            file_stages = [stage for stage in stages if stage_file(stage) == file]
            file_meta = meta if file == "run.h5" else {**meta, "stage": file_stages[0]}
            with RunWriter(out_dir / file, meta=file_meta, unit_names=list(net.unit_names),
                           weight_names=[f"{pre}->{post}" for pre, post, *_ in net.plastic_synapses],
                           plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES),
                           sample_every=protocol.sample_every, block_dt=net.block_dt) as writer:
                loop.writer = writer
                for stage in file_stages:
                    for pres in (p for p in schedule if p.stage == stage):
                        if pres.noise != noise_on:
                            net.set_noise(pres.noise)
                            noise_on = pres.noise
                        if pres.plant_parameters:
                            plant.set_parameters(**dict(pres.plant_parameters))
                        _present(loop, writer, pres, patterns[pres.target_xy], flush_blocks, bar,
                                 len(schedule))
                    spa_to_m[stage] = spa_to_m_matrix(net)
            loop.writer = None
    finally:
        if bar is not None:
            bar.close()
        plant.close()

    from .record import load_run
    run = load_run(out_dir / "run.h5")
    summary = summarize(run)
    summary.update(config=cfg.name, seed=seed, ablate=sorted(ablate), gain=gain_record,
                   wall_s=time.perf_counter() - wall_start, versions=meta["versions"])
    extra = {stage: load_run(out_dir / stage_file(stage)) for stage in stages
             if stage_file(stage) != "run.h5"}
    if extra:
        summary["stages"] = {stage: summarize(stage_run) for stage, stage_run in extra.items()}
        summary["simulated_s"] += sum(s["simulated_s"] for s in summary["stages"].values())
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if figures:
        summary["figures"] = [str(p) for p in make_figures(run, out_dir)]
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if analyse:
        from .trial_analysis import analyse_trial, write_analysis

        analysis = analyse_trial({"center_out": run, **extra}, protocol, spa_to_m=spa_to_m,
                                 seed=seed, link_lengths=link_lengths, fmu_path=fmu_path,
                                 port_map=plant.port_map, plant_parameters=plant_parameters,
                                 summary=summary)
        analysis.update(config=cfg.name, seed=seed, ablate=sorted(ablate), stages=list(stages))
        write_analysis(analysis, out_dir / "analysis.json")
        summary["wall_s"] = time.perf_counter() - wall_start
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _present(loop, writer, pres, sp, flush_blocks: int, bar, n_presentations: int) -> None:
    """Hold one presentation's S_P target for its duration, flushing every ``flush_blocks``."""
    net, plant = loop.brain, loop.plant
    net.set_sp_target(sp)
    t_start = loop.t
    n_blocks = round(pres.duration_s / net.block_dt)
    done = 0
    while done < n_blocks:
        chunk = min(n_blocks - done, flush_blocks)
        loop.run(chunk, target_xy=pres.target_xy, sp=sp)
        done += chunk
        writer.flush()
        if bar is not None:
            hand = plant.record()[0:2]
            err = math.dist(hand, pres.target_xy)
            label = pres.phase if pres.stage in DEFAULT_STAGES else f"{pres.stage} {pres.phase}"
            bar.set_postfix_str(f"{label} {pres.index + 1}/{n_presentations} "
                                f"error {100 * err:5.1f} cm", refresh=False)
            bar.update(chunk * net.block_dt)
    writer.add_presentation(index=pres.index, phase=pres.phase, t_start=t_start, t_end=loop.t,
                            target_xy=pres.target_xy, target_id=pres.target_id)
    writer.flush()


def _progress_bar(n_blocks: int, block_dt: float, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=n_blocks * block_dt, dynamic_ncols=True, desc="simulated",
                bar_format="{desc} {n:.0f}/{total:.0f} s |{bar}| [{elapsed}<{remaining}] {postfix}")
