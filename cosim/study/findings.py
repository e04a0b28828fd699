"""Measured explanations of the paper-table cells that fall outside the paper's ±2σ (issue 13 §3).

Each entry: (``PaperRow.key``, configuration label) -> one line naming the controlled experiment
(the variable changed alone, ≥ 10 seeds) and its numbers; docs/paper.md "Cells outside ±2σ" has
the commands. The report (``cosim.study.paper``, section 3) prints the line beside the cell and
counts the cells it explains; a cell without one says "none yet". Measured with the default
timing (5 ms plasticity interval) on arm6, seeds 1-20 unless said.
"""
from __future__ import annotations

FINDINGS: dict[tuple[str, str], str] = {
    ("center_out_error", "static"):
        "the text's hand-set static A→C/M matrices; the batch's plastic ones (static@as-run, "
        "notes §3.9) give 2.86 ± 0.04 cm against 3.61 ± 0.04 (20 seeds each)",
    ("drift_error", "static"):
        "as the 8-target error: static@as-run gives 2.90 cm against 3.56 (20 seeds each)",
}


def explanation(key: str, config: str) -> str | None:
    """The measured explanation of cell (``key``, ``config``), if there is one."""
    return FINDINGS.get((key, config))
