"""One trial of the paper's protocol: training, then center-out, in one continuous simulation.

``run_trial`` is the main job behind ``cosim run``: it writes ``run.h5`` (incrementally),
``summary.json`` and the figures into the results folder.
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
from .protocols import Protocol, build_schedule, load_protocol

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


def run_trial(config="spinal", seed: int = 1, out_dir=None, *, plant_path=None, port_map=None,
              protocol: Protocol | None = None, progress: bool = True, figures: bool = True,
              ablate=frozenset(), plant_parameters=None) -> dict:
    """Run training + center-out for one configuration and seed; return the summary dict.

    Everything random (initial weights, heterogeneity, noise, targets) derives from ``seed``.
    Results go to ``out_dir`` (default ``results/<config>_seed<seed>``).
    """
    from .figures import make_figures
    from .metrics import summarize
    from .record import RunWriter

    wall_start = time.perf_counter()
    cfg = loop_config(load_config(config))
    # the configuration's own plant parameters (e.g. configuration 4's muscle gains), then the caller's
    plant_parameters = {**cfg.values.get("plant", {}), **(plant_parameters or {})}
    protocol = protocol or load_protocol()
    out_dir = Path(out_dir) if out_dir is not None else default_out_dir(cfg.name, seed)
    out_dir.mkdir(parents=True, exist_ok=True)

    plant = Plant(plant_path, port_map, start_pose=START_POSE, parameters=plant_parameters)
    fmu_path = plant.fmu_path
    net = Network(cfg, seed=seed, ablate=frozenset(ablate))
    rng = np.random.default_rng([seed, 0x7A46E7])  # protocol stream, independent of the brain's
    schedule = build_schedule(protocol, rng, link_lengths=plant.require_link_lengths())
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
    }
    n_total = sum(round(p.duration_s / net.block_dt) for p in schedule)
    flush_blocks = max(1, round(protocol.flush_every_s / net.block_dt))

    with RunWriter(out_dir / "run.h5", meta=meta, unit_names=list(net.unit_names),
                   weight_names=[f"{pre}->{post}" for pre, post, *_ in net.plastic_synapses],
                   plant_signal_names=list(plant.RECORDED_OUTPUT_NAMES),
                   sample_every=protocol.sample_every, block_dt=net.block_dt) as writer:
        loop = ClosedLoop(plant, net, writer)
        bar = _progress_bar(n_total, net.block_dt, enabled=progress)
        noise_on = True
        try:
            for pres in schedule:
                if pres.phase != "train" and noise_on and not protocol.center_out_noise:
                    net.set_noise(False)
                    noise_on = False
                sp = patterns[pres.target_xy]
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
                        bar.set_postfix_str(f"{pres.phase} {pres.index + 1}/{len(schedule)} "
                                            f"error {100 * err:5.1f} cm", refresh=False)
                        bar.update(chunk * net.block_dt)
                writer.add_presentation(index=pres.index, phase=pres.phase, t_start=t_start,
                                        t_end=loop.t, target_xy=pres.target_xy,
                                        target_id=pres.target_id)
                writer.flush()
        finally:
            if bar is not None:
                bar.close()
            plant.close()

    from .record import load_run
    run = load_run(out_dir / "run.h5")
    summary = summarize(run)
    summary.update(config=cfg.name, seed=seed, ablate=sorted(ablate),
                   wall_s=time.perf_counter() - wall_start, versions=meta["versions"])
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if figures:
        summary["figures"] = [str(p) for p in make_figures(run, out_dir)]
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _progress_bar(n_blocks: int, block_dt: float, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=n_blocks * block_dt, dynamic_ncols=True, desc="simulated",
                bar_format="{desc} {n:.0f}/{total:.0f} s |{bar}| [{elapsed}<{remaining}] {postfix}")
