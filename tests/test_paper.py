"""`cosim paper`: every task on a 2-worker Dask local cluster (shortened protocol), resume, and
the report beside the paper's numbers."""
import argparse
import json
import os

import pytest

from cosim.core.trial_spec import TrialSpec
from cosim.study.configs import config_number, config_source
from cosim.study.findings import FINDINGS, explanation
from cosim.study.paper import (
    ABLATIONS,
    PAPER_ROWS,
    SHORT_PROTOCOL,
    PaperPlan,
    _outside_section,
    add_paper_parser,
    applicable_ablations,
    collect,
    comparison_rows,
    main_paper,
    plan_from_args,
    run_paper,
)

TRIAL = TrialSpec(protocol_overrides={**SHORT_PROTOCOL, "fields_grid_points": 2}, keep_run_files=False,
                  progress=False)


def _parse(*argv):
    parser = argparse.ArgumentParser(prog="cosim")
    add_paper_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["paper", *argv])


def test_paper_on_a_local_cluster_then_resume(tmp_path):
    plan = PaperPlan(configs=("static",), seeds=(1, 2), out_dir=tmp_path, trial=TRIAL,
                     ablation_seeds=(1, 2), ablations=("ia_ib",), short=True)
    first = run_paper(plan, workers=2, progress=False)
    # 2 trials, 1 mass-change trial, 2 ablation trials, 1 + 6 + 15 direction-field conditions
    assert first.tasks.failed == {} and len(first.tasks.ran) == 2 + 1 + 2 + 22
    assert not list(tmp_path.rglob("*.h5"))                     # run files deleted once analysed
    for seed in (1, 2):
        analysis = json.loads((tmp_path / "trials" / f"static_seed{seed}" / "analysis.json").read_text())
        assert {"center_out", "drift", "contraction"} <= set(analysis)
    mass = json.loads((tmp_path / "mass" / "static_seed1" / "analysis.json").read_text())
    assert {"light", "heavy"} <= set(mass) and "paths" in mass["light"]
    fields = json.loads((tmp_path / "fields" / "static" / "analysis.json").read_text())
    assert fields["n_pairs"] == 15 and fields["n_grid"] == 4
    assert (tmp_path / "trials" / "static_seed1" / "fig2_training.png").is_file()
    assert not (tmp_path / "trials" / "static_seed2" / "fig2_training.png").exists()

    report = (tmp_path / "report.md").read_text()
    for row in ("| Failed reaches before the first success | 3 static | 0 ± 0 |",
                "| Center-out error (cm) | 3 static | 2.9 ± 0.0003 |",
                "| M units tuned to direction | 3 static | 12 ± 0 |",
                "| R² for predicted PD (original's definition) | 3 static | 0.86 ± 0.01 |",
                "| PD distribution main axis (deg, original's definition) | 3 static | 54 ± 0.5 |",
                "| PD drift angle (deg, M units) | 3 static | 0.3 ± 0.2 |",
                "| Center-out error, light arm (cm) | 3 static | 3 |",
                "| no Ia/Ib (II instead) | 3 static |",
                "| 3 static | center_out |", "| 3 static | 0."):
        assert row in report, row
    for figure in ("fig5_pd_polar_static.png", "fig6_pd_distributions.png", "fig7_jpca.png",
                   "fig8_mass_change.png", "fig9_direction_fields_static.png"):
        assert (tmp_path / "figures" / figure).is_file() and f"figures/{figure}" in report

    # resume: nothing reruns; a task killed before its done file reruns alone, from scratch
    done = tmp_path / "trials" / "static_seed2" / "task.json"
    stamp = os.stat(done).st_mtime_ns
    second = run_paper(plan, workers=2, progress=False)
    assert second.tasks.ran == [] and len(second.tasks.skipped) == len(first.tasks.ran)
    assert os.stat(done).st_mtime_ns == stamp
    killed = tmp_path / "ablations" / "static_no-ia_ib_seed2"
    (killed / "task.json").unlink()
    (killed / "leftover.h5").write_bytes(b"partial")
    third = run_paper(plan, workers=2, progress=False)
    assert third.tasks.ran == ["ablation-static_no-ia_ib_seed2"]
    assert (killed / "task.json").is_file() and not (killed / "leftover.h5").exists()


def test_comparison_rows_and_the_band():
    plan = PaperPlan(configs=("spinal",), seeds=(1, 2), trial=TRIAL, ablations=())
    trials = [{"seed": s, "task": {"failed_reaches": f, "center_out_error_cm": e},
               "analysis": {"center_out": {"tuning": {"n_tuned": n}}}}
              for s, f, e, n in ((1, 1, 3.0, 12), (2, 11, 3.5, 9))]
    data = {"trials": {"spinal": trials}, "mass": {"spinal": None}}
    rows = {r["key"]: r for r in comparison_rows(plan, data)}
    assert rows["failed_reaches"]["ours"] == pytest.approx((6.0, 5.0)) and rows["failed_reaches"]["n"] == 2
    assert rows["failed_reaches"]["inside"] is False            # |6 - 1.8| > 2 * 2
    # center-out: paper 3.3 ± .01 printed; the band takes the sd as metres (± 1 cm)
    assert rows["center_out_error"]["inside"] is True
    assert rows["n_tuned"]["inside"] is False                   # 10.5 vs 11.8 ± 0.4
    assert rows["light_error"]["ours"] is None and rows["light_error"]["inside"] is None


def test_which_ablations_apply():
    assert applicable_ablations("static") == ("ia_ib", "agonist_antagonist")
    assert applicable_ablations("spinal") == ABLATIONS
    assert set(applicable_ablations("cortical")) == set(ABLATIONS)   # DH S_PA->M, noise in M


def test_a_configuration_file_takes_its_base_number_and_a_folder_of_its_own(tmp_path):
    overlay = tmp_path / "legacy.toml"
    overlay.write_text('base = "cortical"\nname = "cortical_legacy"\n[plant]\nlegacy_forearm_velocity = true\n')
    plan = plan_from_args(_parse("--configs", f"{overlay},static", "--seeds", "1", "--short",
                                 "--ablations", "none", "--no-mass", "--no-fields", "--out", str(tmp_path / "p")))
    assert plan.configs == ("cortical_legacy", "static")
    assert config_number("cortical_legacy") == 2 and config_source("cortical_legacy") == str(overlay)
    outcome = run_paper(plan, workers=2, progress=False)
    assert outcome.tasks.failed == {}
    task = json.loads((tmp_path / "p" / "trials" / "cortical_legacy_seed1" / "task.json").read_text())
    assert task["config"] == "cortical_legacy"
    rows = [r for r in comparison_rows(plan, collect(plan)) if r["config"] == "cortical_legacy"]
    assert rows and {r["number"] for r in rows} == {2}          # compared with the paper's column 2


def test_outside_cells_carry_their_explanation_and_rescaled_sigmas_are_flagged():
    def row(key, config, inside, sd_scale=1.0):
        return {"key": key, "label": key, "config": config, "number": 2, "paper_mean": 1.0,
                "paper_sd": 0.1, "ours": (2.0, 0.1), "n": 20, "inside": inside, "sd_scale": sd_scale}
    known_key, known_config = next(iter(FINDINGS))
    rows = [row(known_key, known_config, False), row("r2", "cortical", False), row("jpca", "cortical", True),
            row("center_out_error", "cortical", False, sd_scale=100.0)]
    outside = [r for r in rows if r["inside"] is False and r["sd_scale"] == 1.0]
    text = "\n".join(_outside_section(rows, outside))
    assert "4 cells with a paper σ; **2 outside ±2σ**, 1 of them with a measured explanation" in text
    assert "1 more outside only under a reinterpreted σ" in text
    assert explanation(known_key, known_config) in text and "| r2 | 2 cortical |" in text
    assert "**none yet**" in text and "center_out_error, configuration 2 (cortical)" in text


def test_every_finding_names_a_paper_row_and_a_shipped_configuration():
    from brain.config import CONFIG_NAMES, config_variants

    keys = {row.key for row in PAPER_ROWS} | {"learned"}
    for (key, config), text in FINDINGS.items():
        assert key in keys and config in (*CONFIG_NAMES, *config_variants()), (key, config)
        assert "\n" not in text and len(text) > 40


def test_command_line_plan(tmp_path):
    plan = plan_from_args(_parse("--configs", "1,static", "--seeds", "3", "--short",
                                 "--ablations", "dh,noise", "--out", str(tmp_path)))
    assert plan.configs == ("spinal", "static") and plan.seeds == (1, 2, 3)
    assert plan.ablation_seeds == (1, 2, 3, 4, 5) and plan.ablations == ("dh", "noise")
    assert plan.protocol.training_targets == SHORT_PROTOCOL["training_targets"] and plan.short
    full = plan_from_args(_parse("--ablations", "none", "--hold-s", "4"))
    assert full.configs == ("spinal", "cortical", "static", "synergistic", "mixed")
    assert full.seeds == tuple(range(1, 21)) and full.ablations == () and full.ablation_seeds == ()
    assert full.protocol.center_out_hold_s == 4.0 and full.protocol.drift_hold_s == 4.0
    assert full.protocol.training_targets == 16
    with pytest.raises(ValueError, match="unknown ablation"):
        plan_from_args(_parse("--ablations", "cerebellum"))
    assert main_paper(_parse("--configs", "7")) == 2            # one-line error, no traceback
