"""Measured explanations of the paper-table cells that fall outside the paper's ±2σ (issue 13 §3).

Each entry: (``PaperRow.key`` or ``"learned"``, configuration label) -> one line naming the controlled experiment
(one variable changed, the same seeds, ≥ 10 of them) and its numbers; docs/paper.md "Cells
outside ±2σ" has the commands. The report (``cosim.study.paper``, section 3) prints the line
beside the cell and counts the cells it explains; a cell without one says "none yet". Measured
at the shipped timing (5 ms plasticity interval), on arm6, at the configurations' own slopes,
against ``cosim paper --seeds 20 --variant as-run`` (seeds 1-20) unless the line says otherwise.
"""
from __future__ import annotations

_QUIRK = "the original plant's forearm-velocity quirk (`[plant] legacy_forearm_velocity = true`, decision 2)"

FINDINGS: dict[tuple[str, str], str] = {
    # configuration 2
    ("main_axis", "cortical"):
        f"{_QUIRK}: with it 55.1 ± 4.0° (inside), a paired shift of −4.2° (p = 0.004, seeds 1–20)",
    # configuration 3, the text's fully static build
    ("center_out_error", "static"):
        "the loop at the paper's slopes sits past its onset (k = 0.873, docs/gain.md): at k = 0.75 "
        "2.76 ± 0.02 cm (seeds 1–10); the batch's plastic A→C/M (static@as-run) 2.86 ± 0.04",
    ("pd_drift", "static"):
        "past the onset the hand oscillates and the PDs with it: at k = 0.75 0.28 ± 0.18° (seeds "
        "1–10), the paper's 0.3 ± 0.2",
    ("muscle_pd_drift", "static"):
        "past the onset the hand oscillates: at k = 0.75 0.19 ± 0.10° (seeds 1–10), the paper's "
        "0.2 ± 0.2",
    # configuration 3 as run: plastic input-correlation A→C and A→M (notes §3.9)
    ("r2", "static@as-run"):
        "its plastic A→M: with A→M hand-set (only A→C plastic) .879 ± .072 (inside), with neither "
        "(static) .847 ± .005",
    ("main_axis", "static@as-run"):
        "plastic afferent synapses move the PDs: only A→C plastic 61.4 ± 7.3°, both 63.4 ± 7.7, "
        "neither (static) 54.0 ± 0.2 (inside); at k = 0.75 55.1 ± 1.4 (seeds 1–10)",
    ("pd_drift", "static@as-run"):
        "plasticity goes on in the drift stage: only A→C plastic 2.4°, both 5.7, neither 1.3; "
        "below the onset (k = 0.75, seeds 1–10) 2.0 against the static network's 0.28",
    ("muscle_pd_drift", "static@as-run"):
        "plasticity goes on in the drift stage: only A→C plastic 1.9°, both 4.8, neither 1.8; "
        "below the onset (k = 0.75, seeds 1–10) 3.9 against the static network's 0.19",
    # configuration 4: the "learned" count (last-4 error < 10 cm), not a row of the table
    ("learned", "synergistic"):
        "seed 6 learns late (14 failed reaches; last-4 error 11.5 cm, center-out 4.4 cm): its hand "
        "moves twice as much as seed 1's over the last 10 s of the training presentations (median "
        "109 against 54 mm), the loop near its onset; at k = 0.8 (--gain auto's choice) seed 6 "
        "learns after 4 failed reaches, seeds 1–10 all learn and the other 9 keep their counts",
    # configuration 5
    ("n_tuned", "mixed"):
        "the text's [[R*, −R*], [−R*, R*]] S_PA→M matrix: the realised one (mixed@as-run) tunes "
        "12 ± 0 units",
    ("r2", "mixed"):
        "the text's S_PA→M matrix: the realised one (mixed@as-run) gives .866 ± .020 (inside)",
    ("main_axis", "mixed"):
        f"the text's S_PA→M matrix (mixed@as-run: 55.8 ± 0.8°) and {_QUIRK} (both: 57.9 ± 0.7°, "
        "inside)",
    ("center_out_error", "mixed"):
        "the text's S_PA→M matrix: mixed@as-run 2.96 ± 0.11 cm; with the forearm-velocity quirk "
        "as well 2.89 ± 0.10 (inside)",
    ("main_axis", "mixed@as-run"):
        f"{_QUIRK}: with it 57.9 ± 0.7° (inside), center-out 2.89 ± 0.10 cm, R² .849 ± .032, no "
        "cell outside (seeds 1–20)",
    ("center_out_error", "mixed@as-run"):
        f"{_QUIRK}: with it 2.89 ± 0.10 cm (inside; seeds 1–20)",
}


def explanation(key: str, config: str) -> str | None:
    """The measured explanation of cell (``key``, ``config``), if there is one."""
    return FINDINGS.get((key, config))
