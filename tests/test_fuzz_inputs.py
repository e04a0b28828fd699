"""Property-based fuzzing of every TOML file the project reads, and of the ``cosim`` command line:
a bad input is refused in one line, never a traceback (issue "never lose a result").

Loaders, each with its shipped files as seeds:

* brain configurations (``models/configs/**.toml``, ``examples/tune/spinal_detuned.toml``):
  ``brain.config.load_config``, then ``brain.build.build_network`` of what it accepted (what every
  command does with a configuration, ``cosim info`` included);
* port maps (``models/portmaps/*.toml``): ``cosim.core.portmap.load_port_map``, then
  ``validate_plant`` against models/arm6.fmu and its ``[parameters]`` checked against the FMU
  (``cosim.core.plant_parameters.check_parameters``, what opening the plant does);
* protocols (``models/protocols/paper.toml``): ``cosim.core.protocols.load_protocol``;
* tune space files (``examples/tune/*.toml`` with ``[[parameter]]``): ``cosim.study.tune.load_space``.

Their inputs: the shipped data with one to three mutations (a key or a table deleted, a value
replaced by one of another type or out of range: strings, negative numbers, NaN, infinities,
64-bit and larger integers, empty and wrong-length arrays, nested tables, booleans; a key renamed
to a near miss; a known key added where it does not belong; an array element dropped or
repeated), written back as TOML; the shipped text with bytes edited, lines deleted or repeated,
cut short or re-encoded (UTF-16, Latin-1, a BOM); arbitrary bytes and TOML-like text. The
property: the loader returns, or raises one of the errors ``cosim`` reports in one line
(``cosim.cli._user_errors``), whose one-line form (``cosim.cli._one_line``) is not empty.

Command line: ``cosim.cli.main`` in this process on argv of ``run``, ``sweep``, ``tune``,
``calibrate``, ``linear``, ``info``, ``validate-plant`` and ``animate`` (and of no subcommand),
random options with good and bad values, always with one element (the last) that the command
refuses before it simulates anything. The steps that simulate (a trial, a sweep's or search's
tasks, a calibration's settling of the plant, the linearisation, ``--gain auto``, an animation) are replaced by a
sentinel: an argv that reaches one fails the test (a bad value checked too late). The property: a
non-zero status (argparse's usage errors exit with SystemExit(2)), the last line of stderr starts
with "cosim", no "Traceback" on stderr.

``COSIM_FUZZ_EXAMPLES=2000`` for a longer hunt (random, not derandomized, then);
``COSIM_FUZZ_STATS=FILE`` writes the figures per target (inputs tried, accepted, refused) as JSON.
"""
from __future__ import annotations

import itertools
import json
import math
import os
import re
import tomllib
import traceback
import zipfile
from pathlib import Path, PurePosixPath

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim import cli

ROOT = Path(__file__).resolve().parents[1]
#: Examples per test; COSIM_FUZZ_EXAMPLES=2000 for a longer hunt.
MAX_EXAMPLES = int(os.environ.get("COSIM_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=MAX_EXAMPLES, deadline=None, database=None,
                derandomize=os.environ.get("COSIM_FUZZ_EXAMPLES") is None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large, HealthCheck.filter_too_much])
USER_ERRORS = cli._user_errors()
STATS: dict[str, dict[str, int]] = {}
_SERIAL = itertools.count()


def _count(target: str, outcome: str) -> None:
    row = STATS.setdefault(target, {"tried": 0, "accepted": 0, "refused": 0})
    row["tried"] += 1
    row[outcome] += 1


@pytest.fixture(scope="module", autouse=True)
def _report_stats():
    yield
    out = os.environ.get("COSIM_FUZZ_STATS")
    if out:
        Path(out).write_text(json.dumps(STATS, indent=2, sort_keys=True) + "\n")


# --- the shipped files -----------------------------------------------------------------------------
def _is_space(path: Path) -> bool:
    return "parameter" in tomllib.loads(path.read_text())


CONFIGS = sorted((ROOT / "models" / "configs").rglob("*.toml")) + [ROOT / "examples" / "tune" / "spinal_detuned.toml"]
PORT_MAPS = sorted((ROOT / "models" / "portmaps").glob("*.toml"))
PROTOCOLS = [ROOT / "models" / "protocols" / "paper.toml"]
SPACES = [p for p in sorted((ROOT / "examples" / "tune").glob("*.toml")) if _is_space(p)]


def _absolute_paths(data: dict, folder: Path) -> dict:
    """``data`` with its relative file paths (a space's config/plant/port_map, an overlay's base)
    made absolute, so that the mutated copy, written elsewhere, names the same files."""
    out = dict(data)
    for key in ("config", "plant", "port_map", "base"):
        value = out.get(key)
        if isinstance(value, str) and value.endswith((".toml", ".fmu")) and not Path(value).is_absolute():
            out[key] = str((folder / value).resolve())
    return out


def _seeds(paths, extra=()) -> list[tuple[str, dict, bytes]]:
    """(name, data, bytes) of the shipped files, then of ``extra``: (name, data) written by :func:`dump_toml`."""
    shipped = [(p.name, _absolute_paths(tomllib.loads(p.read_text()), p.parent), p.read_bytes()) for p in paths]
    return shipped + [(name, data, dump_toml(data).encode()) for name, data in extra]


def _extra_configs():
    """What no shipped configuration has: a [plant] table, an overlay whose base is a path."""
    spinal = tomllib.loads((ROOT / "models" / "configs" / "spinal.toml").read_text())
    overlay = {"base": str(ROOT / "models" / "configs" / "spinal.toml"), "name": "spinal@test",
               "M": {"beta": 2.0}, "S_A": {"eta": [0.7, 0.4, 0.4, 0.7, 0.3, 0.4]}, "plant": {"m_fore": 1.0}}
    return [("spinal.toml + [plant]", {**spinal, "plant": {"m_fore": 1.2, "flag": True}}),
            ("overlay with a base path", overlay)]


def _extra_port_maps():
    """What no shipped map has: [parameters], [calibration] (as `cosim calibrate` writes it),
    entry tables with a scale and an offset, link lengths as numbers."""
    data = tomllib.loads((ROOT / "models" / "portmaps" / "arm6.toml").read_text())
    data["afferents"]["Ia"] = {"variables": data["afferents"]["Ia"], "scale": [1.0] * 6, "offset": 0.0}
    data["kinematics"]["hand_x"] = {"variable": "hand_x", "scale": 1.0, "offset": 0.0}
    data["geometry"]["link_lengths"] = [0.3, 0.3]
    data["parameters"] = {"m_fore": 1.2, "q_shoulder_start": 0.3}
    data["calibration"] = {"version": 1, "fmu_sha256": "0" * 64, "key": "0" * 64,
                           "plant_parameters": {"m_fore": 1.2}, "motor_factor": 1.2,
                           "balance_factors": [0.9, 1.1, 1.0, 1.0, 0.95, 1.05], "seconds": 2.6}
    return [("arm6.toml + [parameters], [calibration]", data)]


def _extra_spaces():
    """What no shipped space file has: plant_param, port_map, plant.* and portmap.* parameters."""
    data = _absolute_paths(tomllib.loads((ROOT / "examples" / "tune" / "detuned_spinal.toml").read_text()),
                           ROOT / "examples" / "tune")
    data.update(plant=str(ROOT / "models" / "arm6.fmu"), port_map=str(ROOT / "models" / "portmaps" / "arm6.toml"),
                plant_param={"m_upper": 1.0})
    data["parameter"] = data["parameter"] + [{"key": "plant.m_fore", "low": 0.5, "high": 2.0},
                                             {"key": "portmap.afferents.Ia.scale[0]", "low": 0.5, "high": 2.0},
                                             {"key": "S_A.eta[2]", "low": 0.1, "high": 1.0, "log": False}]
    return [("detuned_spinal.toml + plant, port map", data)]


# --- writing TOML ----------------------------------------------------------------------------------
_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE.match(key) else _string(key)


def _string(text: str) -> str:
    out = json.dumps(text, ensure_ascii=False)     # TOML's basic strings take JSON's escapes
    return out.replace("\x7f", "\\u007f")


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_scalar(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r}")


def dump_toml(data: dict) -> str:
    """``data`` as TOML: a table's plain keys, then its sub-tables and arrays of tables."""
    lines: list[str] = []

    def table(node: dict, prefix: tuple[str, ...]) -> None:
        subtables = []
        for k, v in node.items():
            if isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(e, dict) for e in v)):
                subtables.append((k, v))
            else:
                lines.append(f"{_key(k)} = {_scalar(v)}")
        for k, v in subtables:
            name = ".".join(_key(p) for p in (*prefix, k))
            if isinstance(v, dict):
                lines.extend(["", f"[{name}]"])
                table(v, (*prefix, k))
            else:
                for entry in v:
                    lines.extend(["", f"[[{name}]]"])
                    table(entry, (*prefix, k))

    table(data, ())
    return "\n".join(lines) + "\n"


# --- mutations of the data -------------------------------------------------------------------------
def _paths(node, prefix=()) -> list[tuple]:
    """Every place in ``node``: its dict keys and list indices, recursively."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out += _paths(v, (*prefix, k))
    return out


def _get(node, path):
    for p in path:
        node = node[p]
    return node


def _copy(node):
    if isinstance(node, dict):
        return {k: _copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy(v) for v in node]
    return node


BAD_SCALARS = ["", "x", "spinal", "1.0", "nan", "M.beta", "alpha_0", "../nosuch.toml", "é\u2192",
               -1, 0, 1, 2, 3, 5, 6, 7, 12, 90, -1.0, 0.0, -0.0, 0.5, 1e-300, 5e-324, -1e300, 1e300,
               math.nan, math.inf, -math.inf, 2 ** 63 - 1, -(2 ** 63), 10 ** 30, -(10 ** 30), 10 ** 400,
               -(10 ** 400), True, False]
# earlier inputs, in the folder of every input: an overlay's base, a space's config, may name one
BAD_SCALARS += [f"in{i:06d}.toml" for i in (0, 1, 2, 3, 5, 8, 13)]
KEY_WORDS: set[str] = set()      # every key of every shipped file, for added keys (filled below)
scalar = st.one_of(st.sampled_from(BAD_SCALARS), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                   st.text(max_size=6))


def _keys():
    return st.one_of(st.sampled_from(sorted(KEY_WORDS)), st.text(min_size=0, max_size=6))


def bad_value():
    return st.one_of(
        scalar,
        st.lists(scalar, max_size=3),
        st.sampled_from([[], [[]], [{}], {}, [1, "x"], [1.0, 2.0], [0.3, 0.3, 0.3], [[1, 2], [3, 4]]]),
        st.lists(st.sampled_from([0.1, 1.0, -1.0, math.nan, "a", True, 10 ** 400]), min_size=5, max_size=13),
        st.lists(st.lists(st.sampled_from([0.1, -0.5, math.inf, "x"]), min_size=11, max_size=12),
                 min_size=11, max_size=12),
        st.dictionaries(_keys(), scalar, max_size=3),
        st.dictionaries(_keys(), st.dictionaries(_keys(), scalar, max_size=2), min_size=1, max_size=2),
        st.lists(st.dictionaries(_keys(), scalar, max_size=3), min_size=1, max_size=2),
    )


def _perturbed(value):
    """Values near ``value``: its sign flipped, scaled far out, off by half, as text, wrapped."""
    out = [str(value), [value], {"value": value}]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out += [-value, value - 1, 10 ** 400, -(10 ** 400), 2 ** 63, 2 ** 63 - 1, -(2 ** 63) - 1,
                math.nan, math.inf, -math.inf, True, "1"]
        try:            # an earlier mutation may have made it an integer beyond the float range
            out += [value * 1e9, value + 0.5, float(value), -abs(value) - 1e-9]
        except OverflowError:
            pass
        if isinstance(value, int):
            out += [value * 10 ** 20, value * 10 ** 300]
        if isinstance(value, float) and math.isfinite(value) and value == int(value) and abs(value) < 1e15:
            out.append(int(value))
    if isinstance(value, list):
        out += [value[:-1], value + value[-1:], [str(v) for v in value], value[::-1]]
    if isinstance(value, str):
        out += [value.upper(), value + "x", value[:-1], ""]
    return out


def near_misses(key: str) -> list[str]:
    out = {key.upper(), key.lower(), key + "s", key[:-1], key[1:], key.replace("_", "-"), "_" + key,
           key + " ", key.capitalize(), key.replace("_", ""), key + "_s", "ｋ" + key[1:]}
    if len(key) > 1:
        out.add(key[1] + key[0] + key[2:])
    out.discard(key)
    return sorted(out)


@st.composite
def mutated(draw, data: dict) -> dict:
    """``data`` with one to three mutations (see the module docstring)."""
    data = _copy(data)
    for _ in range(draw(st.integers(1, 3))):
        places = _paths(data)
        tables = [()] + [p for p in places if isinstance(_get(data, p), dict)]
        kind = draw(st.sampled_from(["delete", "replace", "replace", "perturb", "rename", "insert", "repeat"]))
        if kind == "insert":
            where = draw(st.sampled_from(tables))
            _get(data, where)[draw(_keys())] = draw(bad_value())
            continue
        # a table, or now and then an array, then one of its entries: small tables are tried as
        # often as big ones (a uniform choice of all places would mostly pick matrix entries)
        dicts = [p for p in tables if _get(data, p)]
        lists = [p for p in places if isinstance(_get(data, p), list) and _get(data, p)]
        if not dicts and not lists:
            continue
        use_list = bool(lists) and (not dicts or draw(st.integers(0, 9)) < 3)
        parent = _get(data, draw(st.sampled_from(lists if use_list else dicts)))
        last = draw(st.sampled_from(range(len(parent)) if use_list else list(parent)))
        if kind == "delete":
            del parent[last]
        elif kind == "replace":
            parent[last] = draw(bad_value())
        elif kind == "perturb":
            parent[last] = draw(st.sampled_from(_perturbed(parent[last])))
        elif kind == "rename" and isinstance(parent, dict):
            new = draw(st.sampled_from(near_misses(last)))
            if new not in parent:
                parent[new] = parent.pop(last)
        elif kind == "repeat" and isinstance(parent, list):
            parent.insert(last, _copy(parent[last]))
    return data


# --- mutations of the text and arbitrary bytes -------------------------------------------------------
TOMLISH = ["[training]", "[[parameter]]", "[a.b]", "x = 1", "targets = -1", "key = \"M.beta\"", "low = nan",
           "= 1", "a = [", "]", "\"", "b = { c = 1", "name = 'x'", "base = \"static\"", "base = 3",
           "format = 1", "alpha = []", "config = 7", "[inputs]", "[geometry]", "link_lengths = [0, 0.3]",
           "d = 1979-05-27T07:32:00Z", "e = 0x1F", "f = 1_000", "g = +inf", "h = '''", "[plant]", "[motor]",
           "alpha_scale = [1, 1]", "[objective]", "seeds = []", "i = \"\\u00e9\"", "\x00", "\ufeff"]


@st.composite
def edited_bytes(draw, text: bytes) -> bytes:
    kind = draw(st.sampled_from(["cut", "byte", "insert", "drop_line", "repeat_line", "utf16", "latin1", "bom",
                                 "swap"]))
    if kind == "cut":
        return text[:draw(st.integers(0, len(text)))]
    if kind in ("byte", "insert"):
        at = draw(st.integers(0, len(text)))
        new = draw(st.binary(min_size=1, max_size=4))
        return text[:at] + new + text[at + (len(new) if kind == "byte" else 0):]
    lines = text.split(b"\n")
    if kind in ("drop_line", "repeat_line"):
        i = draw(st.integers(0, len(lines) - 1))
        lines[i:i + 1] = [] if kind == "drop_line" else [lines[i], lines[i]]
        return b"\n".join(lines)
    if kind == "utf16":
        return text.decode().encode("utf-16")
    if kind == "latin1":
        return text.decode().encode("latin-1", errors="replace") + "\n# \u00e9\u00e8\n".encode("latin-1")
    if kind == "bom":
        return b"\xef\xbb\xbf" + text
    i, j = sorted(draw(st.lists(st.integers(0, len(lines) - 1), min_size=2, max_size=2)))
    lines[i], lines[j] = lines[j], lines[i]
    return b"\n".join(lines)


arbitrary_bytes = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200).map(lambda t: t.encode("utf-8")),
    st.lists(st.sampled_from(TOMLISH), max_size=12).map(lambda ls: "\n".join(ls).encode("utf-8", "surrogatepass")),
)


def inputs(seeds: list[tuple[str, dict, bytes]]):
    """(label, file bytes): a mutated shipped file, an edited shipped text, or arbitrary bytes."""
    def as_toml(data):
        text = dump_toml(data)
        assert _has_nan(data) or tomllib.loads(text) == data, text   # the writer writes what it is given
        return text.encode("utf-8")

    return st.one_of(
        st.sampled_from(seeds).flatmap(lambda s: mutated(s[1]).map(lambda d: (f"{s[0]} mutated", as_toml(d)))),
        st.sampled_from(seeds).flatmap(lambda s: mutated(s[1]).map(lambda d: (f"{s[0]} mutated", as_toml(d)))),
        st.sampled_from(seeds).flatmap(lambda s: edited_bytes(s[2]).map(lambda b: (f"{s[0]} edited", b))),
        arbitrary_bytes.map(lambda b: ("arbitrary", b)),
    )


def _has_nan(node) -> bool:
    if isinstance(node, dict):
        return any(_has_nan(v) for v in node.values())
    if isinstance(node, list):
        return any(_has_nan(v) for v in node)
    return isinstance(node, float) and math.isnan(node)


for _name, _data, _ in _seeds(CONFIGS + PORT_MAPS + PROTOCOLS + SPACES):
    KEY_WORDS.update(str(p[-1]) for p in _paths(_data) if isinstance(p[-1], str))
KEY_WORDS.update(["calibration", "parameters", "fmu_sha256", "plant_parameters", "version", "variables",
                  "variable", "scale", "offset", "plant", "motor", "alpha_scale", "objective", "parameter",
                  "key", "low", "high", "log", "seeds", "base", "matrix", "mass_change", "record"])


def write_input(folder: Path, label: str, content: bytes, suffix=".toml") -> Path:
    """A new file (a new name every time: the port-map loader caches by path and mtime)."""
    path = folder / f"in{next(_SERIAL):06d}{suffix}"
    path.write_bytes(content)
    return path


def check_refusal(target: str, label: str, content: bytes, exc: BaseException) -> None:
    """``exc`` must be a user error with a one-line message; else the traceback is the failure."""
    if not isinstance(exc, USER_ERRORS):
        shown = content[:3000].decode("utf-8", "backslashreplace")
        pytest.fail(f"{target} ({label}): {type(exc).__name__} is not a user error:\n"
                    + "".join(traceback.format_exception(exc)) + f"\n--- input ---\n{shown}")
    line = cli._one_line(exc)
    assert line.strip(), f"{target} ({label}): an empty message from {type(exc).__name__}"
    assert "Traceback" not in line, line
    assert "\n" not in line, line


def _loads(target: str, load, folder: Path, label: str, content: bytes) -> None:
    path = write_input(folder, label, content)
    try:
        load(path)
    except Exception as exc:  # noqa: BLE001 - the property is about which ones
        check_refusal(target, label, content, exc)
        _count(target, "refused")
    else:
        _count(target, "accepted")


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz_inputs")


@pytest.fixture(scope="module")
def arm6():
    from plant_fmu.build import ensure_fmu

    return ensure_fmu()


# --- the loaders -----------------------------------------------------------------------------------
@FUZZ
@given(case=inputs(_seeds(CONFIGS, _extra_configs())))
def test_configuration_files_load_or_are_refused_in_one_line(case, fuzz_dir):
    from brain.build import build_network
    from brain.config import load_config

    def load(path):
        build_network(load_config(path))

    _loads("config", load, fuzz_dir, *case)


@FUZZ
@given(case=inputs(_seeds(PORT_MAPS, _extra_port_maps())))
def test_port_maps_load_or_are_refused_in_one_line(case, fuzz_dir, arm6):
    from fmpy import read_model_description

    from cosim.core.plant_parameters import check_parameters
    from cosim.core.portmap import load_port_map, validate_plant

    description = read_model_description(str(arm6))

    def load(path):
        port_map = load_port_map(path, arm6)
        validate_plant(arm6, path)
        check_parameters(dict(port_map.parameters), description, arm6, where=f"port map {path} [parameters]: ")

    _loads("portmap", load, fuzz_dir, *case)


@FUZZ
@given(case=inputs(_seeds(PROTOCOLS)))
def test_protocol_files_load_or_are_refused_in_one_line(case, fuzz_dir):
    from cosim.core.protocols import STAGES, load_protocol

    def load(path):
        protocol = load_protocol(path)
        protocol.stages_duration_s(STAGES)     # what a run's progress and the study's plan compute

    _loads("protocol", load, fuzz_dir, *case)


@FUZZ
@given(case=inputs(_seeds(SPACES, _extra_spaces())))
def test_tune_space_files_load_or_are_refused_in_one_line(case, fuzz_dir):
    from cosim.study.tune import load_space

    _loads("space", load_space, fuzz_dir, *case)


# --- the command line ------------------------------------------------------------------------------
class ReachedSimulation(AssertionError):
    """An argv got past every check to a step that simulates: a bad value is checked too late."""


def _sentinel(name):
    def reached(*args, **kwargs):
        raise ReachedSimulation(f"the argv reached {name}")
    return reached


@pytest.fixture(scope="module")
def cli_env(tmp_path_factory, arm6):
    """A folder to work in (default results folders land there), a user cache of its own, and
    every step that simulates replaced by a sentinel."""
    import cosim.core.plant
    import cosim.core.simulation
    import cosim.linear.analysis
    import cosim.linear.gain
    import cosim.linear.operating
    import cosim.study.sweep
    import cosim.views.animate

    folder = tmp_path_factory.mktemp("fuzz_cli")
    real_choose_gain = cosim.linear.gain.choose_gain

    def choose_gain(*args, margin_deg=None, **kwargs):
        if margin_deg is not None and not 0.0 < margin_deg < 90.0:   # refused before anything runs
            return real_choose_gain(*args, margin_deg=margin_deg, **kwargs)
        raise ReachedSimulation("the argv reached choose_gain (--gain auto)")

    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(folder)
        mp.setenv("COSIM_CACHE_DIR", str(folder / "cache"))
        for module, name in ((cosim.core.simulation, "_Simulation"), (cosim.study.sweep, "run_tasks"),
                             (cosim.study.sweep, "task_client"), (cosim.core.plant, "rest_afferents"),
                             (cosim.linear.analysis, "GainSearch"), (cosim.linear.operating, "train"),
                             (cosim.views.animate, "animate_run")):
            mp.setattr(module, name, _sentinel(f"{module.__name__}.{name}"))
        mp.setattr(cosim.linear.gain, "choose_gain", choose_gain)
        yield folder


def _files(folder: Path) -> dict[str, Path]:
    """Bad files of every kind a command is given, made once."""
    folder.mkdir(exist_ok=True)
    files = {"missing": folder / "missing.toml", "missing_fmu": folder / "missing.fmu", "dir": folder / "a_dir",
             "file": folder / "a_file", "garbage": folder / "garbage.toml", "binary": folder / "binary.toml",
             "not_table": folder / "not_table.toml", "text_fmu": folder / "text.fmu",
             "empty_zip": folder / "empty.fmu", "bad_space": folder / "bad_space.toml", "run_h5": folder / "run.h5"}
    files["dir"].mkdir(exist_ok=True)
    files["file"].write_text("x")
    files["garbage"].write_text("a = [\n")
    files["binary"].write_bytes(b"\xff\xfe\x00 = 1\n")
    files["not_table"].write_text("x = 1\n")
    files["text_fmu"].write_text("not an FMU")
    with zipfile.ZipFile(files["empty_zip"], "w") as archive:
        archive.writestr("readme.txt", "nothing here")
    files["bad_space"].write_text('config = "spinal"\n[[parameter]]\nkey = "M.nosuch"\nlow = 1\nhigh = 2\n')
    files["run_h5"].write_bytes(b"not HDF5")
    return files


NUMBER_TEXTS = ["0", "1", "-1", "2.5", "-0", "0.0", "nan", "NaN", "inf", "-inf", "1e309", "1e-400", "0x10", "1_0",
                "", " ", "abc", "3-1", "1,,2", "\u0663", "\u00b2", "9" * 30, "1e3", "+2", "1.5e"]
BAD_FLOATS_POSITIVE = ["0", "-1", "-0", "nan", "NaN", "inf", "-inf", "1e309", "1e-400", "abc", "", "0x10"]
BAD_COUNTS = ["-1", "x", "1.5", "", "nan", "1e3", "0x1", "\u00b2", "--", "-5"]
BAD_GAINS = ["0", "-1", "nan", "inf", "-inf", "x", "", "auto!", "1e309", "-0"]
BAD_MARGINS = ["0", "90", "-5", "nan", "inf", "-inf", "1e9", "90.0", "180"]
BAD_SEED_LISTS = ["3-1", "1,,2", "x", "", ",", "-", "1-", "-3", "0", "-0", "1.5", "1-x", "a-b", "1,2,x", "5-1,2",
                  "nan", "1--2", " ", "1 2", "\u0663-\u0661"]
BAD_ASSIGNMENTS = ["m_fore", "=1", "m_fore=", "=", "m_fore=abc", "m_fore=nan", "m_fore=inf", "m_fore=1e400",
                   "nosuch=1", "m_fore=true", "hand_x=1", "alpha_0=1", "M_FORE=1", " = 1", "m_fore==1"]
BAD_CONFIGS = ["nosuch", "0", "6", "-1", "spinal@nope", "@", "@as-run", "static@", "3@x y", "spinal.toml",
               "1.5", "", "true", "SPINAL", "spinal@as-run", "\u00b3", "\u00b2@as-run", "1e0"]
BAD_TOKENS = ["--frobnicate", "--seed=", "--json=x", "extra", "--", "-x", "--no-such-option", "--conf", "---"]
TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)


def _not_a_configuration(text: str) -> bool:
    from brain.config import ConfigError, resolve_config_path

    try:
        return not resolve_config_path(text).is_file()
    except ConfigError:
        return True


def _value(choices):
    return st.one_of(st.sampled_from(choices), st.sampled_from(NUMBER_TEXTS), TEXT)


def _bad_file(files, *kinds):
    return st.sampled_from(kinds).map(lambda k: str(files[k]))


def _options(specs: dict):
    """Any subset of the options in ``specs`` (option -> strategy of its value tokens, a list)."""
    return st.lists(st.sampled_from(sorted(specs)), unique=True, max_size=5).flatmap(
        lambda names: st.tuples(*(specs[n].map(lambda v, n=n: [n, *v]) for n in names)).map(
            lambda groups: [t for g in groups for t in g]) if names else st.just([]))


def _one(choices):
    return _value(choices).map(lambda v: [v])


def _protocol_fillers(files):
    return {"--train-targets": _one(["0", "1", "3"]), "--presentation-s": _one(["1", "0.5", "40"]),
            "--center-out-reps": _one(["0", "1"]), "--hold-s": _one(["1", "5"]),
            "--no-calibrate": st.just([]), "--plant-timeout": _one(["5", "0.5"]),
            "--protocol": _bad_file(files, "missing", "garbage", "dir").map(
                lambda v: [v]) | st.just([str(ROOT / "models" / "protocols" / "paper.toml")])}


def _protocol_poisons(files):
    return [
        st.tuples(st.sampled_from(["--presentation-s", "--hold-s"]), st.sampled_from(BAD_FLOATS_POSITIVE)),
        st.tuples(st.sampled_from(["--train-targets", "--center-out-reps"]), st.sampled_from(BAD_COUNTS)),
        st.tuples(st.just("--protocol"), _bad_file(files, "missing", "dir", "garbage", "binary", "not_table",
                                                   "file")),
        st.tuples(st.just("--plant-param"), st.sampled_from(BAD_ASSIGNMENTS)),
        st.tuples(st.just("--plant"), _bad_file(files, "missing_fmu", "dir", "text_fmu", "empty_zip", "file")),
        st.tuples(st.just("--plant-timeout"), st.sampled_from(BAD_FLOATS_POSITIVE)),
    ]


def _command(name, fillers, poisons, required=None):
    """argv: the command, its required arguments, any fillers, then one poison (last, so that it wins
    over a filler of the same option)."""
    return st.tuples(st.just([]) if required is None else required, _options(fillers), st.one_of(*poisons)).map(
        lambda parts: [name, *parts[0], *parts[1], *[str(t) for t in parts[2]]])


FILE_KINDS = ("missing", "missing_fmu", "dir", "file", "garbage", "binary", "not_table", "text_fmu", "empty_zip",
              "bad_space", "run_h5")


def argv_strategies() -> dict:
    """Command -> strategy of its argv; a bad file is a placeholder ``<kind>`` (:func:`_files` makes
    them)."""
    files = {k: PurePosixPath(f"<{k}>") for k in FILE_KINDS}
    fillers_trial = {
        **_protocol_fillers(files),
        "--seed": _one(["1", "0", "7"]), "--config": _one(["spinal", "1", "static@as-run", "mixed"]),
        "--gain": _one(["1", "0.5", "2"]), "--gain-margin-target": _one(["10", "45"]),
        "--ablate": st.sampled_from(["act", "noise", "dh", "ic", "ia_ib", "agonist_antagonist", "x"]).map(
            lambda v: [v]),
        "--no-progress": st.just([]), "--plant-param": _one(["m_fore=1.2", "m_upper=0.9"]),
    }
    trial_poisons = _protocol_poisons(files) + [
        st.tuples(st.just("--gain"), st.sampled_from(BAD_GAINS)),
        st.tuples(st.just("--gain"), st.just("auto"), st.just("--gain-margin-target"), st.sampled_from(BAD_MARGINS)),
        st.tuples(st.just("--config"), st.sampled_from(BAD_CONFIGS) | _bad_file(files, "missing", "garbage",
                                                                                 "binary", "dir", "not_table")),
        st.tuples(st.sampled_from(["--ablate"]), st.sampled_from(["nosuch", "", "ACT"])),
        st.sampled_from(BAD_TOKENS).map(lambda t: (t,)),
    ]
    run = _command("run", {**fillers_trial, "--resume": st.just([]), "--overwrite": st.just([]),
                           "--animate": st.just([]), "--out": st.just([str(files["dir"] / "run_out")])},
                   trial_poisons + [
                       st.tuples(st.just("--seed"), st.sampled_from(BAD_COUNTS)),
                       st.tuples(st.just("--out"), _bad_file(files, "file")),
                       st.tuples(st.just("--out"), st.just(str(files["file"] / "sub"))),
                       st.just(("--resume", "--overwrite")),
                   ])
    sweep = _command("sweep", {**fillers_trial, "--seeds": _one(["1", "1-2", "1,3"]),
                               "--configs": _one(["spinal", "1,2", "static@as-run"]),
                               "--workers": _one(["1", "2"]), "--scheduler": _one(["tcp://127.0.0.1:1"]),
                               "--no-run-files": st.just([]), "--no-figures": st.just([]),
                               "--out": st.just([str(files["dir"] / "sweep_out")])},
                     trial_poisons + [
                         st.tuples(st.just("--seeds"), st.sampled_from(BAD_SEED_LISTS)),
                         st.tuples(st.just("--configs"), st.sampled_from(["nosuch", "spinal,nosuch", "0", "6",
                                                                           "spinal@x", ",,", "\u00b3", "1,\u00b2"])),
                         st.tuples(st.just("--workers"), st.sampled_from(BAD_COUNTS + ["0"])),
                         st.tuples(st.just("--out"), st.sampled_from([str(files["file"]),
                                                                     str(files["file"] / "sub")])),
                     ])
    spaces = [str(p) for p in SPACES]
    tune = _command("tune", {"--budget": _one(["100", "16"]), "--seed": _one(["1", "0"]),
                             "--algorithm": _one(["ga+pso", "ga", "pso", "cmaes"]),
                             "--workers": _one(["1"]), "--no-progress": st.just([]), "--resume": st.just([]),
                             "--overwrite": st.just([])},
                    [st.tuples(st.just("--budget"), st.sampled_from(BAD_COUNTS + ["0", "1", "3", "7"])),
                     st.tuples(st.just("--seed"), st.sampled_from(BAD_COUNTS)),
                     st.tuples(st.just("--algorithm"), st.sampled_from(["", "GA", "ga+", "pso+ga", "x"])),
                     st.tuples(st.just("--out"), st.sampled_from([str(files["file"]), str(files["file"] / "sub")])),
                     st.just(("--workers", "1", "--scheduler", "tcp://127.0.0.1:1")),
                     st.sampled_from(BAD_TOKENS).map(lambda t: (t,))],
                    required=st.tuples(st.sampled_from(spaces + [str(files[k]) for k in ("missing", "garbage",
                                                                                         "binary", "dir",
                                                                                         "bad_space")]),
                                       st.just(str(files["dir"] / "tune_out"))).map(lambda t: [t[0], "--out", t[1]]))
    tune_bad_space = st.tuples(_bad_file(files, "missing", "garbage", "binary", "dir", "bad_space", "not_table"),
                               _options({"--budget": _one(["100"]), "--seed": _one(["1"])})).map(
        lambda t: ["tune", t[0], "--out", str(files["dir"] / "tune_out"), *t[1]])
    plants = [str(ROOT / "models" / "arm6.fmu"), str(ROOT / "models" / "arm26.fmu")]
    calibrate = _command("calibrate", {"--port-map": _one([str(ROOT / "models" / "portmaps" / "arm6.toml")]),
                                       "--no-cache": st.just([]), "--plant-param": _one(["m_fore=1.2"]),
                                       "--protocol": _one([str(ROOT / "models" / "protocols" / "paper.toml")])},
                         [st.tuples(st.just("--plant"), _bad_file(files, "missing_fmu", "dir", "text_fmu",
                                                                  "empty_zip", "file")),
                          st.tuples(st.just("--port-map"), _bad_file(files, "missing", "garbage", "binary", "dir",
                                                                     "not_table")),
                          st.tuples(st.just("--protocol"), _bad_file(files, "missing", "garbage", "binary", "dir",
                                                                     "not_table")),
                          st.tuples(st.just("--plant-param"), st.sampled_from(BAD_ASSIGNMENTS)),
                          st.tuples(st.just("--out"), _bad_file(files, "file")),
                          st.sampled_from(BAD_TOKENS).map(lambda t: (t,))],
                         required=st.sampled_from(plants).map(lambda p: ["--plant", p]))
    linear = _command("linear", {"--config": _one(["static", "1", "spinal"]), "--seed": _one(["1", "0"]),
                                 "--multiplier": _one(["1", "0.5"]), "--knob": _one(["both", "m", "sa"]),
                                 "--train-targets": _one(["0", "1"]), "--presentation-s": _one(["1", "40"]),
                                 "--target-phase-margin": _one(["10", "45"]), "--json": st.just([]),
                                 "--quiet": st.just([]), "--plots": st.just([]),
                                 "--out": st.just([str(files["dir"] / "linear_out")]),
                                 "--pose": st.just(["0.3", "1.2"])},
                      [st.tuples(st.just("--seed"), st.sampled_from(BAD_COUNTS)),
                       st.tuples(st.just("--multiplier"), st.sampled_from(BAD_FLOATS_POSITIVE)),
                       st.tuples(st.just("--train-targets"), st.sampled_from(BAD_COUNTS)),
                       st.tuples(st.just("--presentation-s"), st.sampled_from(BAD_FLOATS_POSITIVE)),
                       st.tuples(st.just("--target-phase-margin"), st.sampled_from(BAD_MARGINS)),
                       st.tuples(st.just("--knob"), st.sampled_from(["", "M", "x"])),
                       st.tuples(st.just("--config"), st.sampled_from(BAD_CONFIGS)),
                       st.tuples(st.just("--pose"), st.sampled_from(["nan", "9", "x", "inf", "-10"]),
                                 st.sampled_from(["1", "nan", "9"])),
                       st.tuples(st.just("--pose"), st.just("0.3")),
                       st.tuples(st.just("--plant"), _bad_file(files, "missing_fmu", "dir", "text_fmu",
                                                               "empty_zip")),
                       st.tuples(st.just("--port-map"), _bad_file(files, "missing", "garbage", "binary", "dir")),
                       st.tuples(st.just("--plant-param"), st.sampled_from(BAD_ASSIGNMENTS)),
                       st.sampled_from(BAD_TOKENS).map(lambda t: (t,))])
    info = st.tuples(st.sampled_from(BAD_CONFIGS) | _bad_file(files, "missing", "garbage", "binary", "dir",
                                                              "not_table") | TEXT.filter(_not_a_configuration),
                     st.booleans()).map(lambda t: ["info", "--config", t[0], *(["--json"] if t[1] else [])])
    info_tokens = st.sampled_from(BAD_TOKENS).map(lambda t: ["info", t])
    arm6 = str(ROOT / "models" / "arm6.fmu")
    fmus = st.sampled_from([arm6] * 3 + [str(files[k]) for k in ("missing_fmu", "dir", "text_fmu", "empty_zip")])
    validate = st.tuples(fmus | TEXT.map(lambda t: t + ".fmu"),
                         _bad_file(files, "missing", "garbage", "binary", "dir", "not_table") | TEXT,
                         st.booleans()).map(
        lambda t: ["validate-plant", t[0], *(["--port-map", t[1]] if t[0] == arm6 or t[1].startswith("<") else []),
                   *(["--variables"] if t[2] else [])])
    animate = st.tuples(_bad_file(files, "missing", "dir", "run_h5", "file"),
                        _options({"--from": _one(["0", "5"]), "--to": _one(["1", "2"]),
                                  "--speed": _one(["1", "0.5"]), "--fps": _one(["10", "25"]),
                                  "--color-by": _one(["alpha", "tension"]),
                                  "--out": st.just([str(files["dir"] / "clip.gif")])})).map(
        lambda t: ["animate", t[0], *t[1]])
    nothing = st.lists(st.sampled_from(["ru", "runn", "--config", "spinal", "1", "RUN", "", "paperr", "--seed",
                                        "--frobnicate"] + BAD_TOKENS), max_size=3)
    return {"run": run, "sweep": sweep, "tune": tune | tune_bad_space, "calibrate": calibrate, "linear": linear,
            "info": info | info_tokens, "validate-plant": validate, "animate": animate, "(none)": nothing}


@pytest.fixture(scope="module")
def bad_files(cli_env):
    return _files(cli_env / "files")


def _resolve(token: str, files: dict[str, Path]) -> str:
    match = re.match(r"^<(\w+)>", token)
    if match and match[1] in files:
        return str(files[match[1]]) + token[match.end():]
    return token


ARGV = argv_strategies()


@pytest.mark.parametrize("command", sorted(ARGV))
@FUZZ
@given(data=st.data())
def test_the_command_line_refuses_bad_arguments_in_one_line(command, data, bad_files, capsys):
    argv = [_resolve(token, bad_files) for token in data.draw(ARGV[command], label="argv")]
    capsys.readouterr()
    try:
        status = cli.main(argv)
    except SystemExit as exit_:       # argparse's usage errors
        status = exit_.code
    except ReachedSimulation as error:
        pytest.fail(f"{argv}: {error} (a bad value is checked only after the simulation starts)")
    except BaseException as exc:  # noqa: BLE001 - the traceback a user would see
        pytest.fail(f"{argv}: a traceback:\n" + "".join(traceback.format_exception(exc)))
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    _count(f"cli {command}", "refused")
    assert status not in (0, None), (argv, err)
    assert lines, (argv, "nothing on stderr")
    assert lines[-1].startswith("cosim"), (argv, err)
    assert "Traceback" not in err, (argv, err)
