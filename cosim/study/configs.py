"""The paper's numbering of the configurations, shared by the study (``paper``) and its figures
(``paper_figures``) so that neither imports the other."""
from __future__ import annotations

CONFIG_NUMBERS = {"spinal": 1, "cortical": 2, "static": 3, "synergistic": 4, "mixed": 5}


def config_number(config) -> int | None:
    """The paper's number of a configuration name, a variant's (``static@as-run``) included."""
    return CONFIG_NUMBERS.get(str(config).partition("@")[0])
