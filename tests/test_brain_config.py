"""Brain configuration files: loading, validation errors, overrides, documented deviations."""
from __future__ import annotations

import re

import pytest

from brain import ConfigError, load_config
from brain.config import CONFIG_DIR, CONFIG_NAMES, with_overrides


@pytest.mark.parametrize("number,name", list(enumerate(CONFIG_NAMES, start=1)))
def test_every_configuration_loads_by_name_number_and_path(number, name):
    by_name = load_config(name)
    assert (by_name.name, by_name.number) == (name, number)
    assert load_config(number).values == by_name.values
    assert load_config(str(number)).values == by_name.values
    assert load_config(CONFIG_DIR / f"{name}.toml").values == by_name.values
    assert by_name.source_text == (CONFIG_DIR / f"{name}.toml").read_text()


def _write(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


def _edit(section, key, new_line):
    """The spinal configuration's text with ``key`` of ``[section]`` replaced by new_line."""
    lines, current = load_config("spinal").source_text.splitlines(), ""
    for i, line in enumerate(lines):
        if line.startswith("["):
            current = line.strip("[] ")
        elif current == section and re.match(rf"{key}\s*=", line):
            lines[i] = new_line
            return "\n".join(lines) + "\n"
    raise AssertionError(f"{section}.{key} not in spinal.toml")


@pytest.mark.parametrize("section,key,line,words", [
    ("M", "beta", "beta = 1.5\nbetta = 2.0", ["unknown key", "M.betta", "2.0"]),
    ("M", "beta", 'beta = "steep"', ["expected a number", "M.beta", "'steep'"]),
    ("CE", "tau", "tau = -0.1", ["out of range", "CE.tau", "-0.1"]),
    ("A", "thresh_II", "thresh_II = [1.5, 0.12]", ["6 numbers", "A.thresh_II"]),
    ("M_C", "rule", 'rule = "hebbian"', ["expected one of", "M_C.rule", "'hebbian'"]),
    ("timing", "substep", "substep = 0.003", ["must divide", "timing.substep", "0.003"]),
    ("CHG_syn", "lrate", "", ["missing key", "CHG_syn.lrate"]),
])
def test_a_bad_value_names_file_key_and_value(tmp_path, section, key, line, words):
    path = _write(tmp_path, _edit(section, key, line))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message
    for word in words:
        assert word in message
    assert info.value.file == str(path)


def test_a_rule_missing_its_parameters_is_reported_when_building(tmp_path):
    from brain import Network
    path = _write(tmp_path, _edit("M_C", "lrate", ""))
    with pytest.raises(ConfigError, match=r"M_C\.lrate"):
        Network(load_config(path))


def test_unknown_names_and_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown configuration"):
        load_config("cerebellar")
    with pytest.raises(ConfigError, match="1..5"):
        load_config(6)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_config(_write(tmp_path, "name = \n"))


def test_overrides_change_the_value_and_the_stored_text():
    cfg = with_overrides(load_config("spinal"), timing__substep=0.00125, M_C__lrate=0.0)
    assert cfg.values["timing"]["substep"] == 0.00125
    assert cfg.values["M_C"]["lrate"] == 0.0
    assert "substep = 0.00125" in cfg.source_text
    with pytest.raises(ConfigError, match="timing.substep"):
        with_overrides(load_config("spinal"), timing__substep=0.003)


# Values the original code used instead of the paper's appendix tables (notes §3): each must
# carry a comment citing the notes (issue 3, "next to each value that differs").
DOCUMENTED = {
    "all": [("CI", "tau", "§3.2"), ("ACT", "tau_u", "§3.7"), ("M", "eta", "§3.2"),
            ("SPA_M", "weight", "§3.5")],
    "spinal": [("A", "thresh_Ib", "§3.2"), ("A", "thresh_II", "§3.2"),
               ("spinal_cord", "CE_alpha", "§3.5"), ("CE", "adapt_amp", "§3.7"),
               ("M", "tau", "§3.9"), ("A_C", "sources", "§3.6"), ("delays", "A_C", "§3.4")],
    "cortical": [("M", "cid", "§3.6"), ("links", "M_M", "§3.5"), ("CE", "tau", "§3.9"),
                 ("A_C", "sources", "§3.6")],
    "static": [("spinal_cord", "CI_alpha", "§3.5"), ("A", "thresh_Ia", "§3.2")],
    "synergistic": [("S_A", "beta", "§3.2"), ("CE", "tau", "§3.9"), ("A_C", "sources", "§3.6")],
    "mixed": [("CE", "tau", "§3.9"), ("CE", "adapt_amp", "§3.7"), ("M", "tau", "§3.9")],
}


def _line(text, section, key):
    current = ""
    for line in text.splitlines():
        if line.startswith("["):
            current = line.strip("[] ")
        elif current == section and re.match(rf"{key}\s*=", line):
            return line
    return None


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_deviations_from_the_paper_are_commented_with_the_notes_section(name):
    text = load_config(name).source_text
    for section, key, where in DOCUMENTED["all"] + DOCUMENTED.get(name, []):
        line = _line(text, section, key)
        if line is None or where is None:
            continue  # e.g. SPA_M.weight does not exist in the mixed configuration
        assert f"notes {where}" in line, f"{name}: {section}.{key} lacks 'notes {where}'"


def test_plant_table_is_validated_and_passed_through(tmp_path):
    from brain.config import parse_config
    base = load_config("spinal").source_text
    cfg = parse_config(base + "\n[plant]\nmuscle_gain_1 = 60\nlegacy_forearm_velocity = true\n",
                       tmp_path / "p.toml")
    assert cfg["plant"] == {"muscle_gain_1": 60.0, "legacy_forearm_velocity": True}
    assert load_config("spinal")["plant"] == {}
    # configuration 4's own muscle gains are a motor scale the master applies on any plant
    assert load_config("synergistic")["plant"] == {}
    assert load_config("synergistic")["motor"]["alpha_scale"][5] == 69.0 / 75.0
    with pytest.raises(ConfigError, match="plant.muscle_gain_1") as info:
        parse_config(base + "\n[plant]\nmuscle_gain_1 = 'strong'\n", tmp_path / "p.toml")
    assert "p.toml" in str(info.value)


def test_overrides_reach_tables_whose_header_has_a_comment():
    from brain.config import with_overrides
    cfg = with_overrides(load_config("spinal"), delays__afferent=0.015, timing__plasticity_interval=0.005)
    assert cfg["delays"]["afferent"] == 0.015 and cfg["timing"]["plasticity_interval"] == 0.005
    assert "afferent = 0.015" in cfg.source_text
