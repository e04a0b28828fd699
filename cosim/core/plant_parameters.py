"""Plant parameters a user sets: ``--plant-param NAME=VALUE`` and a port map's ``[parameters]``.

Every value is checked against the FMU's own modelDescription.xml before the plant is
instantiated, so a mistake is one line naming the parameter, the value and what is wrong: an
unknown name (with the closest names), a variable that is not a parameter, a value of the wrong
type, or one outside the variable's ``min``/``max``. Constraints the XML cannot state (arm6's
positive masses, say) are the FMU's own: it refuses them at initialisation with a message.
"""
from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from pathlib import Path

from .portmap import PlantError


class PlantParameterError(PlantError):
    """A plant parameter that the FMU does not have or cannot take (one-line message)."""


def parse_assignments(items: Iterable[str] | None) -> dict[str, str]:
    """``["m_fore=1.2", ...]`` -> ``{"m_fore": "1.2"}`` (values still text; the last one wins)."""
    out: dict[str, str] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise PlantParameterError(f"--plant-param {item!r}: write NAME=VALUE, e.g. --plant-param m_fore=1.2")
        out[name] = value
    return out


def _convert(name: str, raw, type_name: str, where: str):
    """``raw`` (text from the command line, or a TOML value) as the FMU variable's type."""
    if type_name == "Boolean":
        if isinstance(raw, bool):
            return raw
        if isinstance(raw, str) and raw.lower() in ("true", "false", "1", "0"):
            return raw.lower() in ("true", "1")
        raise PlantParameterError(f"{where}{name} = {raw!r}: {name} is a Boolean; give true or false")
    if type_name in ("Integer", "Enumeration"):
        try:
            value = int(raw) if not isinstance(raw, bool) else None
        except (TypeError, ValueError):
            value = None
        if value is None or (isinstance(raw, float) and raw != int(raw)):
            raise PlantParameterError(f"{where}{name} = {raw!r}: {name} is an {type_name}; give a whole number")
        return value
    if isinstance(raw, bool):
        raise PlantParameterError(f"{where}{name} = {raw!r}: {name} is a Real; give a number")
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise PlantParameterError(f"{where}{name} = {raw!r}: {name} is a Real; give a number") from None
    if not math.isfinite(value):
        raise PlantParameterError(f"{where}{name} must be finite, got {'NaN' if math.isnan(value) else 'infinity'}")
    return value


def check_parameters(values: Mapping[str, object], model_description, fmu_path: str | Path,
                     where: str = "") -> dict[str, float | bool | int]:
    """``values`` (name -> text or number) checked against the FMU's variables and converted to
    their types; raises :class:`PlantParameterError` at the first problem. ``where`` prefixes the
    message (e.g. ``"port map x.toml [parameters]: "``)."""
    variables = {v.name: v for v in model_description.modelVariables}
    parameters = [n for n, v in variables.items() if v.causality == "parameter"]
    out: dict[str, float | bool | int] = {}
    for name, raw in values.items():
        variable = variables.get(name)
        if variable is None:
            close = difflib.get_close_matches(name, parameters, n=3, cutoff=0.5)
            hint = f"closest: {', '.join(close)}" if close else \
                f"`cosim validate-plant {fmu_path} --variables` lists them"
            raise PlantParameterError(f"{where}{fmu_path} has no variable named {name!r} ({hint})")
        if variable.causality in ("output", "local", "calculatedParameter", "independent"):
            raise PlantParameterError(f"{where}{name} is computed by the FMU (causality {variable.causality}); "
                                      "it cannot be set")
        if variable.causality != "parameter" or variable.variability == "constant":
            raise PlantParameterError(f"{where}{name} is not a settable parameter of {fmu_path} "
                                      f"(causality {variable.causality}, variability {variable.variability})")
        value = _convert(name, raw, variable.type, where)
        if variable.type in ("Real", "Integer"):
            low = float(variable.min) if variable.min not in (None, "") else -math.inf
            high = float(variable.max) if variable.max not in (None, "") else math.inf
            if not low <= value <= high:
                raise PlantParameterError(f"{where}{name} = {value}: outside the FMU's range "
                                          f"[{variable.min if low > -math.inf else '-inf'}, "
                                          f"{variable.max if high < math.inf else 'inf'}]")
        out[name] = value
    return out
