"""The paper's numbering of the configurations, shared by the study (``paper``) and its figures
(``paper_figures``) so that neither imports the other, and the configurations a study was given
as files (``cosim paper --configs my.toml``, ``cosim sweep --configs my.toml``).

A study names each configuration by a *label* (folders, report rows, figure titles): the name of
a shipped one (``spinal``, ``static@as-run``) or, for a file, the ``name`` inside it. Workers load
what :func:`config_source` gives (the file's path for a file), so a label never has to be a path.
"""
from __future__ import annotations

CONFIG_NUMBERS = {"spinal": 1, "cortical": 2, "static": 3, "synergistic": 4, "mixed": 5}

_FILES: dict[str, tuple[str, int | None]] = {}   # label -> (path, the paper's number) of a file


def study_config(spec) -> str:
    """The label of a configuration given as a name, a number, ``NAME@VARIANT`` or a .toml path
    (loaded and validated here; a file is remembered, with its ``number``, for
    :func:`config_source` and :func:`config_number`). Two different files with one ``name`` are
    refused: their results would share folders."""
    from brain import load_config
    from brain.config import ConfigError

    cfg = load_config(spec)
    if not str(spec).endswith(".toml"):
        return cfg.name
    label, path = cfg.name, str(cfg.path.resolve())
    if label in CONFIG_NUMBERS or "@" in label:
        raise ConfigError(f"configuration file {spec} is named {label!r}, like a shipped one; give it "
                          "a name of its own (its results would share the shipped one's folders)")
    known = _FILES.get(label)
    if known is not None and known[0] != path:
        raise ConfigError(f"configurations {known[0]} and {path} are both named {label!r}")
    _FILES[label] = (path, cfg.number)
    return label


def config_source(label: str) -> str:
    """What ``brain.load_config`` takes for a study label: the file's path for a configuration
    given as a file (:func:`study_config`), else the label itself."""
    return _FILES.get(label, (label, None))[0]


def config_number(config) -> int | None:
    """The paper's number of a configuration label: a shipped name, a variant's
    (``static@as-run``), or a file's ``number`` (an overlay's is its base's)."""
    number = CONFIG_NUMBERS.get(str(config).partition("@")[0])
    return number if number is not None else _FILES.get(str(config), (None, None))[1]
