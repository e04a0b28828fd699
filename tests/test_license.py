"""The license (BSD-3-Clause, LICENSE at the root, declared in pyproject.toml per PEP 639) and the
citation (CITATION.cff: the project and the paper it re-implements). Builds nothing: the wheel's
metadata is checked in tests/test_packaging.py."""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_DOI = "10.7554/eLife.77216"

#: The three clauses and the disclaimer of https://opensource.org/license/bsd-3-clause, word for word.
BSD3_PHRASES = (
    "Redistribution and use in source and binary forms, with or without modification, are permitted "
    "provided that the following conditions are met:",
    "1. Redistributions of source code must retain the above copyright notice, this list of conditions "
    "and the following disclaimer.",
    "2. Redistributions in binary form must reproduce the above copyright notice, this list of "
    "conditions and the following disclaimer in the documentation and/or other materials provided "
    "with the distribution.",
    "3. Neither the name of the copyright holder nor the names of its contributors may be used to "
    "endorse or promote products derived from this software without specific prior written permission.",
    'THIS SOFTWARE IS PROVIDED BY THE COPYRIGHT HOLDERS AND CONTRIBUTORS "AS IS" AND ANY EXPRESS OR '
    "IMPLIED WARRANTIES,",
    "EVEN IF ADVISED OF THE POSSIBILITY OF SUCH DAMAGE.",
)


def _words(text: str) -> str:
    return " ".join(text.split())


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def test_license_file_is_bsd_3_clause_of_the_cosim_developers():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.splitlines()[0] == "BSD 3-Clause License"
    assert re.search(r"^Copyright \(c\) 2026, The cosim developers$", text, re.MULTILINE)
    words = _words(text)
    for phrase in BSD3_PHRASES:
        assert phrase in words, phrase
    assert "4." not in words  # not the 4-clause (advertising) variant


def test_pyproject_declares_the_license_pep_639():
    pyproject = _pyproject()
    project = pyproject["project"]
    assert project["license"] == "BSD-3-Clause"
    assert {"LICENSE", "CITATION.cff"} <= set(project["license-files"])
    assert not [c for c in project["classifiers"] if c.startswith(("Private ::", "License ::"))]
    # setuptools reads PEP 639 fields from 77 on
    (setuptools,) = [r for r in pyproject["build-system"]["requires"] if r.startswith("setuptools")]
    assert re.fullmatch(r"setuptools>=(\d+)(\.\d+)*", setuptools) and int(re.findall(r"\d+", setuptools)[0]) >= 77


def _cff_top_level(text: str) -> dict[str, str]:
    """The top-level ``key: value`` pairs of a YAML file (values unquoted; a block is '')."""
    pairs = {}
    for line in text.splitlines():
        match = re.match(r"^([A-Za-z][\w-]*):\s*(.*?)\s*$", line)
        if match:
            pairs[match[1]] = match[2].strip('"')
    return pairs


def _cff_block(text: str, key: str) -> str:
    """The indented block below a top-level key."""
    match = re.search(rf"^{re.escape(key)}:.*\n((?:[ \t]+.*\n|\n)*)", text, re.MULTILINE)
    assert match, f"no {key} in CITATION.cff"
    return match[1]


def test_citation_cff_has_the_required_keys_and_cites_the_project():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    top = _cff_top_level(text)
    # CFF 1.2.0's required keys
    assert {"cff-version", "message", "title", "authors"} <= set(top)
    assert top["cff-version"] == "1.2.0"
    assert top["title"] == "cosim" and top["type"] == "software"
    assert top["license"] == "BSD-3-Clause"
    assert top["version"] == _pyproject()["project"]["version"]
    assert re.search(r"^\s+- name: \"?The cosim developers\"?$", _cff_block(text, "authors"), re.MULTILINE)


def test_citation_cff_cites_the_paper():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    paper = _cff_block(text, "preferred-citation")
    assert re.search(r'^\s+title: "?Self-configuring feedback loops for sensorimotor control"?$', paper, re.MULTILINE)
    assert re.search(r"^\s+doi: \"?" + re.escape(PAPER_DOI) + r"\"?$", paper, re.MULTILINE)
    assert re.search(r'^\s+journal: "?eLife"?$', paper, re.MULTILINE)
    assert re.search(r"^\s+year: 2022$", paper, re.MULTILINE)
    for family in ("Verduzco-Flores", "De Schutter"):
        assert re.search(rf'^\s+- family-names: "?{family}"?$', paper, re.MULTILINE), family


def test_citation_cff_parses_as_yaml_where_pyyaml_is_installed():
    yaml = pytest.importorskip("yaml")  # not a dependency; the regex checks above stand alone
    data = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert data["cff-version"] == "1.2.0" and data["authors"] == [{"name": "The cosim developers"}]
    assert data["preferred-citation"]["doi"] == PAPER_DOI
    assert data["preferred-citation"]["type"] == "article"
