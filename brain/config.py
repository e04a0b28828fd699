"""Brain configuration files (``models/configs/*.toml``): loading and validation.

A configuration is a TOML file whose every key is checked against ``SCHEMA``: an unknown key, a
missing key, a value of the wrong type or outside its range stops loading with a ``ConfigError``
that names the file, the key and the value. The five configurations of the paper are
``spinal`` (1), ``cortical`` (2), ``static`` (3), ``synergistic`` (4) and ``mixed`` (5).

Variants: ``NAME@VARIANT`` (e.g. ``static@as-run``) loads ``models/configs/<variant>/NAME.toml``
(``-`` becomes ``_``), a small *overlay* file whose ``base = "static"`` names the configuration it
modifies and whose other keys replace or add values of that base, key by key (a table in the
overlay changes only the keys it lists). The overlay is merged into the base's text and the
result validated like any configuration, so ``source_text`` is the complete configuration used.
The ``as-run`` variants are what the authors' batch actually ran where it differs from the
paper's text (``models/configs/as_run/``; docs/paper.md "As-run variants").
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cosim.paths import models_dir  # standard library only: brain/ stays free of FMI and the master

CONFIG_DIR = models_dir() / "configs"
CONFIG_NAMES = ("spinal", "cortical", "static", "synergistic", "mixed")


class ConfigError(ValueError):
    """A configuration file is missing, unreadable, or has a bad key or value.

    ``file``, ``key`` (dotted, e.g. ``"M_C.lrate"``) and ``value`` say where.
    """

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None,
                 value: Any = None):
        where = []
        if file is not None:
            where.append(f"file {file}")
        if key is not None:
            where.append(f"key '{key}'")
        if value is not None:
            where.append(f"value {value!r}")
        super().__init__(f"{message} ({', '.join(where)})" if where else message)
        self.file = file
        self.key = key
        self.value = value


@dataclass(frozen=True)
class Field:
    """One allowed key: its type, range and whether it must be present.

    ``kind`` is "float", "int", "bool", "str", "floats6" (a list of 6 floats),
    "float_or_floats6" or "matrix12" (12 lists of 12 floats); ``low``/``high`` bound numbers
    (``low_open`` excludes ``low``); ``choices`` restricts strings.
    """
    kind: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple[str, ...] = ()
    required: bool = True


def _f(low=-math.inf, high=math.inf, *, low_open=False, required=True):
    return Field("float", low, high, low_open, required=required)


def _pos(high=math.inf, *, required=True):
    return Field("float", 0.0, high, True, required=required)


def _nonneg(high=math.inf, *, required=True):
    return Field("float", 0.0, high, required=required)


def _delay():
    return Field("float", 0.0, 1.0, True)


_SIGMOID_UNIT = {"beta": _pos(100.0), "eta": _f(-20.0, 20.0), "tau": _pos(100.0)}
_FILTERS = {"tau_fast": _pos(100.0), "tau_mid": _pos(100.0)}

_INTERNEURON = {
    **_SIGMOID_UNIT, **_FILTERS,
    "init_low": _nonneg(1.0), "init_high": _nonneg(1.0),
    "tau_slow": _pos(1000.0), "noise_sigma": _nonneg(10.0), "adapt_amp": _nonneg(100.0),
}

_PLASTIC = {
    "lrate": _nonneg(1e5, required=False),
    "w_sum": _nonneg(100.0, required=False),
    "init_low": _nonneg(10.0, required=False),
    "init_high": _nonneg(10.0, required=False),
}

SCHEMA: dict[str, Any] = {
    "name": Field("str"),
    "number": Field("int", 1, 5),
    "description": Field("str"),
    "timing": {
        "substep": _pos(0.01),
        "plasticity_interval": _pos(0.01),
        "block": _pos(1.0),
        "input_filter_init": _f(-10.0, 10.0),
    },
    "delays": {key: _delay() for key in (
        "afferent", "motor", "A_SA", "A_M", "A_C", "SA_SPA", "SP_SPA", "SP_CHG", "SPA_M",
        "SPA_ACT", "CHG_ACT", "ACT_C", "ACT_M", "M_M", "M_C", "M_alpha", "C_C", "C_alpha",
        "alpha_alpha")},
    "heterogeneity": {"spread": _nonneg(0.5)},
    "A": {
        "tau": _pos(100.0), "tau_fast": _pos(100.0),
        "afferent_weight_Ib": _f(-100.0, 100.0), "afferent_weight_Ia": _f(-100.0, 100.0),
        "afferent_weight_II": _f(-100.0, 100.0),
        "thresh_Ib": Field("float_or_floats6", -10.0, 10.0),
        "thresh_Ia": Field("float_or_floats6", -10.0, 10.0),
        "thresh_II": Field("float_or_floats6", -10.0, 10.0),
    },
    "S_A": {"beta": _pos(100.0), "eta": Field("float_or_floats6", -20.0, 20.0),
            "tau": _pos(100.0), "init": _f(0.0, 1.0)},
    "S_P": {"init": _f(0.0, 1.0), **_FILTERS},
    "S_PA": {**_SIGMOID_UNIT, **_FILTERS, "init": _f(0.0, 1.0),
             "des_out_w_abs_sum": _pos(100.0)},
    "M": {**_SIGMOID_UNIT, **_FILTERS, "init": _f(0.0, 1.0), "tau_slow": _pos(1000.0),
          "noise_sigma": _nonneg(10.0), "adapt_amp": _nonneg(100.0),
          "des_out_w_abs_sum": _pos(100.0), "cid": _nonneg(10.0, required=False)},
    "CE": dict(_INTERNEURON),
    "CI": dict(_INTERNEURON),
    "alpha": {**_SIGMOID_UNIT, **_FILTERS, "init": _f(0.0, 1.0)},
    "CHG": {**_SIGMOID_UNIT, "init": _f(0.0, 1.0)},
    "ACT": {"g": _pos(100.0), "theta": _f(-20.0, 20.0), "tau_u": _pos(1000.0),
            "gamma": _f(-1000.0, 1000.0), "tau_slow": _pos(1000.0), "y_min": _f(0.0, 1.0),
            "reset_threshold": _f(-10.0, 10.0), "reset_rate": _nonneg(1e4),
            "init": _f(0.0, 1.0)},
    "adaptation": {"trigger": _f(-10.0, 10.0), "cap": _f(-10.0, 10.0)},
    "spinal_cord": {
        "layout": Field("str", choices=("pairs", "synergistic")),
        "cid": _pos(10.0),
        "CE_CE_synergist": _f(-100.0, 100.0), "CE_CE_partial_synergist": _f(-100.0, 100.0),
        "CE_CI_antagonist": _f(-100.0, 100.0), "CE_CI_partial_antagonist": _f(-100.0, 100.0),
        "CE_CI_same": _f(-100.0, 100.0), "CI_CE_same": _f(-100.0, 100.0),
        "CE_alpha": _f(-100.0, 100.0), "CI_alpha": _f(-100.0, 100.0),
    },
    "links": {"A_SA": _f(-100.0, 100.0), "SPA_ACT": _f(-100.0, 100.0),
              "CHG_ACT": _f(-100.0, 100.0), "ACT_C": _f(-100.0, 100.0),
              "ACT_M": _f(-100.0, 100.0), "M_M": _f(-100.0, 100.0)},
    "dh": {"lambda": _nonneg(100.0), "second_derivative_rate": _pos(1e4)},
    "SPA_M": {"rule": Field("str", choices=("one_to_one", "dh", "mixed")),
              "weight": _f(-100.0, 100.0, required=False),
              "matrix": Field("matrix12", -100.0, 100.0, required=False), **_PLASTIC},
    "M_C": {"rule": Field("str", choices=("dh", "static")), **_PLASTIC},
    "M_alpha": {"rule": Field("str", choices=("dh", "static")), **_PLASTIC},
    "A_C": {"rule": Field("str", choices=("ic", "static")),
            "sources": Field("str", choices=("Ib_Ia_II", "Ib_Ia")),
            "w_max_frac": _nonneg(1.0, required=False),
            "init": _nonneg(10.0, required=False), **_PLASTIC},
    "A_M": {"rule": Field("str", choices=("ic", "static")),
            "w_max_frac": _nonneg(1.0, required=False),
            "init": _nonneg(10.0, required=False), **_PLASTIC,
            "w_sum": _nonneg(100.0)},   # every rule: M's threshold includes A_M.w_sum/2 (notes §3.2)
    "CHG_syn": {"lrate": _nonneg(1e5), "init": _nonneg(10.0)},
}


@dataclass(frozen=True)
class BrainConfig:
    """A validated configuration: ``values`` mirrors the TOML tables (``values["M"]["beta"]``).

    A variant (an overlay file, see the module docstring) also has ``base`` (the base
    configuration's name), ``base_path`` and ``overrides``: one ``(dotted key, base value, new
    value)`` per key whose value the overlay changes (``name`` and ``description`` aside), the base
    value ``None`` where the base has no such key.
    """
    name: str
    number: int
    path: Path
    source_text: str
    values: dict = field(repr=False)
    base: str | None = None
    base_path: Path | None = None
    overrides: tuple = field(default=(), repr=False)

    def __getitem__(self, section: str) -> dict:
        return self.values[section]

    def get(self, section: str, key: str, default=None):
        return self.values.get(section, {}).get(key, default)

    def require(self, section: str, key: str):
        """The value of ``section.key``; ConfigError naming it if the file omits it."""
        try:
            return self.values[section][key]
        except KeyError:
            raise ConfigError("missing key required by this rule", file=str(self.path),
                              key=f"{section}.{key}") from None

    def error(self, message: str, key: str, value=None) -> ConfigError:
        return ConfigError(message, file=str(self.path), key=key, value=value)


def resolve_config_path(name) -> Path:
    """Path of a configuration given as a name, a number 1..5, ``NAME@VARIANT`` (a variant, e.g.
    ``static@as-run`` or ``3@as-run``) or a path to a .toml file."""
    if isinstance(name, Path) or (isinstance(name, str) and name.endswith(".toml")):
        return Path(name)
    if isinstance(name, str) and "@" in name:
        base, _, variant = (part.strip() for part in name.partition("@"))
        try:
            stem = resolve_config_path(base).stem if base and "@" not in base else None
        except ConfigError:
            stem = None
        if stem not in CONFIG_NAMES:
            raise ConfigError(f"unknown configuration {base!r} in {name!r}; use one of "
                              f"{', '.join(CONFIG_NAMES)} or a number 1..5 before the '@'")
        folder = variant.replace("-", "_")
        path = CONFIG_DIR / folder / f"{stem}.toml"
        if not re.fullmatch(r"[A-Za-z0-9_-]+", variant) or not path.is_file():
            raise ConfigError(f"configuration {stem!r} has no variant {variant!r}; available: "
                              f"{', '.join(config_variants()) or 'none'}")
        return path
    if isinstance(name, bool):
        raise ConfigError(f"unknown configuration {name!r}")
    if isinstance(name, int) or (isinstance(name, str) and name.strip().isdecimal()):   # not "²": int() refuses it
        number = int(name)
        if not 1 <= number <= len(CONFIG_NAMES):
            raise ConfigError(f"configuration number must be 1..5, got {name!r}")
        name = CONFIG_NAMES[number - 1]
    if isinstance(name, str) and name in CONFIG_NAMES:
        return CONFIG_DIR / f"{name}.toml"
    raise ConfigError(f"unknown configuration {name!r}; use one of {', '.join(CONFIG_NAMES)}, "
                      "a number 1..5, NAME@VARIANT (" + (", ".join(config_variants()) or "none")
                      + ") or a path to a .toml file")


def config_variants(variant: str | None = None) -> tuple[str, ...]:
    """The shipped variants as ``NAME@VARIANT`` (e.g. ``("static@as-run", "mixed@as-run")``),
    only those of ``variant`` if given; in ``CONFIG_NAMES`` order within each variant."""
    found = []
    if CONFIG_DIR.is_dir():
        for folder in sorted(p for p in CONFIG_DIR.iterdir() if p.is_dir()):
            label = folder.name.replace("_", "-")
            if variant is None or label == variant:
                found += [f"{n}@{label}" for n in CONFIG_NAMES if (folder / f"{n}.toml").is_file()]
    return tuple(found)


def load_config(name) -> BrainConfig:
    """Load and validate a configuration (``"spinal"``, ``3``, ``"3"``, ``"static@as-run"`` or a
    .toml path, which may be an overlay naming its ``base``); a ``BrainConfig`` is returned as it is
    (a configuration built in memory, e.g. one of ``cosim tune``'s candidates)."""
    if isinstance(name, BrainConfig):
        return name
    path = resolve_config_path(name)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read configuration: {exc.strerror}", file=str(path)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not UTF-8 text (byte {exc.start})", file=str(path)) from None
    return parse_config(text, path)


def with_overrides(cfg: BrainConfig, **values) -> BrainConfig:
    """A copy of ``cfg`` with values replaced, e.g. ``with_overrides(cfg, timing__substep=1e-3)``.

    Keys are ``section__key`` (or a top-level key). The replacement is made in the TOML text, so
    ``source_text`` of the result shows the values actually used, and the result is validated.
    """
    lines = cfg.source_text.splitlines()
    for dotted, value in values.items():
        section, _, key = dotted.rpartition("__")
        literal = _toml_literal(value)
        current, done = "", False
        for i, line in enumerate(lines):
            stripped = line.strip()
            header = stripped.split("#", 1)[0].strip()  # a table header may carry a comment
            if header.startswith("[") and header.endswith("]"):
                current = header[1:-1].strip()
            elif current == section and re.match(rf"{re.escape(key)}\s*=", stripped):
                comment = line[line.index("#"):] if "#" in line.split("=", 1)[1] else ""
                lines[i] = f"{key} = {literal}" + (f"   {comment}" if comment else "")
                done = True
                break
        if not done:
            raise ConfigError("cannot override a key the file does not set", file=str(cfg.path),
                              key=f"{section}.{key}" if section else key, value=value)
    result = parse_config("\n".join(lines) + "\n", cfg.path)
    return replace(result, base=cfg.base, base_path=cfg.base_path, overrides=cfg.overrides)


def _toml_literal(value, multiline: bool = False) -> str:
    if multiline and isinstance(value, (list, tuple)) and value \
            and all(isinstance(v, (list, tuple)) for v in value):
        return "[\n" + "".join(f"    {_toml_literal(v)},\n" for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_literal(v) for v in value) + "]"
    return repr(value)


def parse_config(text: str, path) -> BrainConfig:
    """Validate configuration ``text`` (read from ``path``, which error messages name). A text
    with a top-level ``base`` key is an overlay, merged into its base first
    (:func:`merge_overlay`)."""
    path = Path(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {exc}", file=str(path)) from None
    if "base" in data:
        return merge_overlay(data, path)
    plant = _validate_plant_table(data.pop("plant", {}), str(path))
    motor = _validate_motor_table(data.pop("motor", {}), str(path))
    values = _validate_table(data, SCHEMA, str(path), prefix="")
    values["plant"] = plant
    values["motor"] = motor
    _check_timing(values, str(path))
    _check_rules(values, str(path))
    return BrainConfig(name=values["name"], number=values["number"], path=path,
                       source_text=text, values=values)


def merge_overlay(data: dict, path: Path) -> BrainConfig:
    """The configuration an overlay describes (``data``: the parsed overlay file ``path``): its
    ``base`` (a configuration name, or a .toml path relative to the overlay) with every other key
    of the overlay replacing or adding the base's value. The merged text is validated like any
    configuration; its errors name the overlay file."""
    file = str(path)
    data = dict(data)
    base = data.pop("base")
    if not isinstance(base, str) or not base.strip():
        raise ConfigError("expected the name of a configuration", file=file, key="base",
                          value=base)
    if base.endswith(".toml"):
        base_path = Path(base) if Path(base).is_absolute() else path.parent / base
    elif base in CONFIG_NAMES:
        base_path = CONFIG_DIR / f"{base}.toml"
    else:
        raise ConfigError(f"unknown base configuration; use one of {', '.join(CONFIG_NAMES)} "
                          "or a .toml path", file=file, key="base", value=base)
    try:
        base_text = base_path.read_text(encoding="utf-8")
        base_data = tomllib.loads(base_text)
    except OSError as exc:
        raise ConfigError(f"cannot read the base configuration: {exc.strerror}", file=file,
                          key="base", value=base) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"the base configuration is not UTF-8 text (byte {exc.start})", file=file,
                          key="base", value=base) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"invalid TOML: {exc}", file=str(base_path)) from None
    if "base" in base_data:
        raise ConfigError("the base of an overlay must be a complete configuration, not another "
                          "overlay", file=file, key="base", value=base)
    if "name" not in data:
        raise ConfigError('an overlay must give its own name (e.g. "static@as-run")', file=file,
                          key="name")
    lines = base_text.splitlines()
    overrides = []
    marker = f"   # <- {path.parent.name}/{path.name}"
    for key, value in data.items():
        expected = SCHEMA.get(key, {} if key in ("plant", "motor") else None)
        if isinstance(value, dict):
            if not isinstance(expected, dict):
                raise ConfigError("unknown table" if expected is None else "expected a value, "
                                  "not a table", file=file, key=key)
            base_table = base_data.get(key, {})
            for sub, sub_value in value.items():
                if isinstance(sub_value, dict):
                    raise ConfigError("unknown table", file=file, key=f"{key}.{sub}")
                if base_table.get(sub) != sub_value:
                    overrides.append((f"{key}.{sub}", base_table.get(sub), sub_value))
                _set_line(lines, key, sub, sub_value, marker, file)
        else:
            if isinstance(expected, dict):
                raise ConfigError("expected a table", file=file, key=key, value=value)
            if key not in ("name", "description") and base_data.get(key) != value:
                overrides.append((key, base_data.get(key), value))
            _set_line(lines, "", key, value, marker, file)
    header = [f"# Configuration {data['name']!r}: the overlay {path.parent.name}/{path.name} "
              f"applied to {base_path.name}",
              "# (lines marked '<-' come from the overlay; brain/config.py merge_overlay).", ""]
    merged = parse_config("\n".join(header + lines) + "\n", path)
    return replace(merged, base=base_data.get("name", base_path.stem), base_path=base_path,
                   overrides=tuple(overrides))


def _set_line(lines: list, section: str, key: str, value, marker: str, file: str) -> None:
    """Set ``section.key`` (``section`` "" for a top-level key) in the TOML ``lines`` in place:
    replace its line, else add it at the end of its table, else add the table at the end."""
    text = f"{key} = {_toml_literal(value, multiline=True)}{marker}"
    current, last, first_header = "", None, None
    for i, line in enumerate(lines):
        content = line.strip().split("#", 1)[0].strip()
        if content.startswith("[") and content.endswith("]") and "=" not in content:
            first_header = i if first_header is None else first_header
            current = content[1:-1].strip()
            if current == section:
                last = i
            continue
        if current != section:
            continue
        if content:
            last = i
        if re.match(rf"{re.escape(key)}\s*=", content):
            if content.count("[") != content.count("]"):   # every shipped value is on one line
                raise ConfigError("cannot override a base value that spans several lines",
                                  file=file, key=f"{section}.{key}" if section else key)
            lines[i] = text
            return
    if section == "":
        lines.insert(len(lines) if first_header is None else first_header, text)
    elif last is not None:
        lines.insert(last + 1, text)
    else:
        lines += ["", f"[{section}]", text]


def is_finite_number(value) -> bool:
    """A number (not a boolean) that is finite as a float: not NaN or an infinity, nor an integer
    beyond the float range (tomllib reads integers of any size)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _validate_plant_table(table, file: str) -> dict:
    """The optional ``[plant]`` table: plant FMU parameters this configuration needs (FMU variable
    name -> number or boolean), e.g. configuration 4's own muscle gains (notes §2.1). The brain
    never reads them; the co-simulation master sets them on the plant."""
    if not isinstance(table, dict):
        raise ConfigError("expected a table", file=file, key="plant", value=table)
    out = {}
    for name, value in table.items():
        if isinstance(value, bool):
            out[name] = value
        elif is_finite_number(value):
            out[name] = float(value)
        else:
            raise ConfigError("expected a finite number or a boolean", file=file,
                              key=f"plant.{name}", value=value)
    return out


def _validate_motor_table(table, file: str) -> dict:
    """The optional ``[motor]`` table: ``alpha_scale``, one positive factor per motoneuron α by
    which the co-simulation master multiplies the motor command before the plant (through the port
    map's input scale, so it works on every plant), e.g. configuration 4's own muscle gains relative
    to the other configurations' (notes §2.1). The brain never reads it."""
    if not isinstance(table, dict):
        raise ConfigError("expected a table", file=file, key="motor", value=table)
    for name in table:
        if name != "alpha_scale":
            raise ConfigError("unknown key (the [motor] table takes alpha_scale)", file=file, key=f"motor.{name}")
    if "alpha_scale" not in table:
        return {}
    scale = table["alpha_scale"]
    if not (isinstance(scale, list) and len(scale) == 6
            and all(is_finite_number(v) and v > 0 for v in scale)):
        raise ConfigError("expected a list of 6 finite numbers > 0, one per motoneuron", file=file,
                          key="motor.alpha_scale", value=scale)
    return {"alpha_scale": [float(v) for v in scale]}


def _validate_table(data: dict, schema: dict, file: str, prefix: str) -> dict:
    out = {}
    for key, value in data.items():
        dotted = prefix + key
        if key not in schema:
            raise ConfigError("unknown key", file=file, key=dotted, value=value)
        expected = schema[key]
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError("expected a table", file=file, key=dotted, value=value)
            out[key] = _validate_table(value, expected, file, dotted + ".")
        else:
            out[key] = _validate_value(value, expected, file, dotted)
    for key, expected in schema.items():
        if key in data:
            continue
        if isinstance(expected, dict) or expected.required:
            raise ConfigError("missing key", file=file, key=prefix + key)
    return out


def _validate_value(value, spec: Field, file: str, key: str):
    def bad(msg):
        return ConfigError(msg, file=file, key=key, value=value)

    def number(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise bad("expected a number")
        if not is_finite_number(v):
            raise bad("expected a finite number")
        v = float(v)
        below = v <= spec.low if spec.low_open else v < spec.low
        if below or v > spec.high:
            lo = "(" if spec.low_open else "["
            raise bad(f"out of range {lo}{spec.low}, {spec.high}]")
        return v

    if spec.kind == "str":
        if not isinstance(value, str):
            raise bad("expected a string")
        if spec.choices and value not in spec.choices:
            raise bad(f"expected one of {', '.join(spec.choices)}")
        return value
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise bad("expected true or false")
        return value
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("expected an integer")
        if value < spec.low or value > spec.high:
            raise bad(f"out of range [{spec.low}, {spec.high}]")
        return value
    if spec.kind == "float":
        return number(value)
    if spec.kind in ("floats6", "float_or_floats6"):
        if isinstance(value, list):
            if len(value) != 6:
                raise bad("expected a list of 6 numbers (one per muscle)")
            return tuple(number(v) for v in value)
        if spec.kind == "floats6":
            raise bad("expected a list of 6 numbers (one per muscle)")
        return (number(value),) * 6
    if spec.kind == "matrix12":
        if (not isinstance(value, list) or len(value) != 12
                or not all(isinstance(row, list) and len(row) == 12 for row in value)):
            raise ConfigError("expected 12 lists of 12 numbers (W[M unit, S_PA unit])",
                              file=file, key=key)
        element = Field("float", spec.low, spec.high)
        return tuple(tuple(_validate_value(v, element, file, f"{key}[{r}][{c}]")
                           for c, v in enumerate(row)) for r, row in enumerate(value))
    raise ValueError(f"schema kind {spec.kind!r} unknown")  # a bug in SCHEMA, not in the file


def _check_rules(values: dict, file: str) -> None:
    """Keys that the network cannot be built from together: the static A->C matrices are the
    hand-set [antag | antag/2] of Ib and Ia (brain/spec.py, notes §3.5), so they take no II."""
    a_c = values["A_C"]
    if a_c["rule"] == "static" and a_c["sources"] != "Ib_Ia":
        raise ConfigError('the static (hand-set) A->C matrices take Ib and Ia only; use sources = "Ib_Ia" '
                          'or rule = "ic"', file=file, key="A_C.sources", value=a_c["sources"])


def _check_timing(values: dict, file: str) -> None:
    """The substep must divide the plasticity interval, which must divide the block."""
    timing = values["timing"]
    for small, big in (("substep", "plasticity_interval"), ("plasticity_interval", "block")):
        ratio = timing[big] / timing[small]
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(f"timing.{small} must divide timing.{big} ({timing[big]})",
                              file=file, key=f"timing.{small}", value=timing[small])
