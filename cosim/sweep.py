"""Seeds × configurations as independent trials on Dask distributed.

Each (configuration, seed) pair is one task running :func:`cosim.experiment.run_trial` in a
worker process, writing into ``OUT/<config>_seed<N>/``. A task whose ``summary.json`` already
exists is skipped, so rerunning the same command resumes after a crash or a kill. By default a
local cluster of single-threaded worker processes is started; ``scheduler`` connects to an
existing Dask scheduler instead.
"""
from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from pathlib import Path

from .protocols import Protocol


def parse_seeds(text: str) -> list[int]:
    """'1-10' → [1..10]; '1,4,7' → [1, 4, 7]; '20' → [1..20] (the first N seeds)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if "-" in part:
            low, high = (int(x) for x in part.split("-", 1))
            if high < low:
                raise ValueError(f"seed range '{part}' is empty")
            seeds.extend(range(low, high + 1))
        elif part:
            seeds.append(int(part))
    if len(seeds) == 1 and "," not in str(text) and "-" not in str(text):
        seeds = list(range(1, seeds[0] + 1))
    if not seeds or min(seeds) < 0:
        raise ValueError(f"invalid seeds '{text}'")
    return sorted(set(seeds))


def trial_dir(out_dir: Path, config: str, seed: int, ablate=()) -> Path:
    suffix = "".join(f"_no-{a}" for a in sorted(ablate))
    return Path(out_dir) / f"{config}{suffix}_seed{seed}"


def _run_task(config: str, seed: int, out: str, protocol_fields: dict, plant_path, port_map,
              ablate: tuple, keep_run_file: bool, figures: bool) -> dict:
    """One trial in a worker process; returns its summary (and leaves summary.json behind)."""
    from .experiment import run_trial

    protocol = Protocol(**protocol_fields)
    summary = run_trial(config, seed, out, plant_path=plant_path, port_map=port_map, protocol=protocol,
                        progress=False, figures=figures, ablate=frozenset(ablate))
    if not keep_run_file:
        (Path(out) / "run.h5").unlink(missing_ok=True)
    return summary


def run_sweep(configs, seeds, out_dir, *, protocol: Protocol, plant_path=None, port_map=None, ablate=(),
              scheduler: str | None = None, workers: int = 2, keep_run_files: bool = True,
              figures: bool = True, progress: bool = True) -> list[dict]:
    """Run every (configuration, seed) trial not already finished; return all their summaries.

    Finished trials (``summary.json`` present) are read back, not rerun. A trial whose folder
    exists without a summary (killed mid-way) is started again from scratch.
    """
    from dask.distributed import Client, LocalCluster, as_completed

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    from brain import load_config

    # validate every configuration up front; a path stays a path for the workers
    named = [(str(Path(c).resolve()) if str(c).endswith(".toml") else c, load_config(c).name)
             for c in configs]
    done: list[dict] = []
    todo: list[tuple[str, int, Path]] = []
    for config, name in named:
        for seed in seeds:
            folder = trial_dir(out_dir, name, seed, ablate)
            summary_file = folder / "summary.json"
            if summary_file.is_file():
                done.append(json.loads(summary_file.read_text()))
            else:
                if folder.exists():
                    shutil.rmtree(folder)
                todo.append((config, seed, folder))
    if not todo:
        return done

    fields = {k: v for k, v in asdict(protocol).items()}
    plant = str(plant_path) if plant_path is not None else None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        cluster = None
        client = Client(scheduler)
    try:
        if plant is None:
            # build the FMU once here, not concurrently in every worker
            from plant_fmu.build import ensure_fmu
            plant = str(ensure_fmu())
        port_map = str(port_map) if port_map is not None else None
        futures = [client.submit(_run_task, config, seed, str(folder), fields, plant, port_map, tuple(ablate),
                                 keep_run_files, figures, key=f"trial-{folder.name}", pure=False)
                   for config, seed, folder in todo]
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(futures), desc="trials", unit="trial")
        for future in as_completed(futures):
            summary = future.result()
            done.append(summary)
            if bar is not None:
                bar.set_postfix_str(f"{summary['config']} seed {summary['seed']}: "
                                    f"center-out {summary.get('center_out_error_cm') or float('nan'):.2f} cm",
                                    refresh=False)
                bar.update(1)
        if bar is not None:
            bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return done


def seed_table(summaries: list[dict]) -> str:
    """A Markdown table: one row per trial, then mean ± sd per configuration."""
    import numpy as np

    rows = sorted(summaries, key=lambda s: (s["config"], s["seed"]))
    lines = ["| config | seed | learned | last-4 error (cm) | failed reaches | center-out error (cm) | wall (s) |",
             "|---|---|---|---|---|---|---|"]
    for s in rows:
        co = s.get("center_out_error_cm")
        lines.append(f"| {s['config']} | {s['seed']} | {'yes' if s['learned'] else 'NO'} | "
                     f"{100 * s['error_last4_m']:.1f} | {s['failed_reaches']} | "
                     f"{'-' if co is None else f'{co:.2f}'} | {s['wall_s']:.1f} |")
    lines += ["", "| config | n | learned | failed reaches (mean ± sd) | center-out error cm (mean ± sd) |",
              "|---|---|---|---|---|"]
    for config in sorted({s["config"] for s in rows}):
        group = [s for s in rows if s["config"] == config]
        fr = np.array([s["failed_reaches"] for s in group], dtype=float)
        co = np.array([s["center_out_error_cm"] for s in group
                       if s.get("center_out_error_cm") is not None], dtype=float)
        co_text = f"{co.mean():.2f} ± {co.std():.2f}" if co.size else "-"
        lines.append(f"| {config} | {len(group)} | {sum(bool(s['learned']) for s in group)}/{len(group)} | "
                     f"{fr.mean():.1f} ± {fr.std():.1f} | {co_text} |")
    return "\n".join(lines)
