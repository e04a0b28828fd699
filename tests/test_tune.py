"""`cosim tune` (cosim.study.tune): space files, the search on a cheap objective, the journal and resume."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from cosim.cli import main
from cosim.study import tune

CHEAP = """
config = "spinal"
[objective]
reaches = 1
presentation_s = 2.0
center_out_rounds = 0
[[parameter]]
key = "M.beta"
low = 0.3
high = 6.0
log = true
[[parameter]]
key = "S_A.eta[2]"
low = 0.05
high = 2.0
"""


def space_file(tmp_path, text=CHEAP, name="space.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("edit, message", [
    (("config = \"spinal\"", "config = \"nosuch\""), "config = 'nosuch': not a configuration"),
    (("key = \"M.beta\"", "key = \"M.betta\""), "parameter[0].key = 'M.betta': the configuration spinal has no"),
    (("key = \"S_A.eta[2]\"", "key = \"S_A.eta[9]\""), "S_A.eta is not a list of numbers that long"),
    (("low = 0.3", "low = 7.0"), "parameter[0].high = 6.0: must exceed low = 7.0"),
    (("low = 0.3", "low = -1.0"), "a log-scale parameter needs low > 0"),
    (("reaches = 1", "reaches = -1"), "objective.reaches = -1: an integer >= 0"),
    (("reaches = 1", "reachs = 1"), "objective.reachs = 1: unknown key"),
    (("[objective]", "seed = 3\n[objective]"), "seed = 3: unknown key"),
    (("key = \"M.beta\"", "key = \"portmap.inputs.alpha.gain[0]\""), "write portmap.inputs.alpha.scale[i]"),
    (("low = 0.3", "low = \"small\""), "parameter[0].low = 'small': a finite number is required"),
])
def test_space_errors_name_file_key_and_value(tmp_path, edit, message):
    path = space_file(tmp_path, CHEAP.replace(*edit))
    with pytest.raises(tune.SpaceError) as info:
        tune.load_space(path)
    assert str(path) in str(info.value) and message in str(info.value)
    assert len(str(info.value).splitlines()) == 1


def test_a_bad_space_is_one_line_from_the_command(tmp_path, capsys):
    path = space_file(tmp_path, CHEAP.replace("low = 0.3", "low = 7.0"))
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "must exceed low" in err


def test_phases_scale_the_papers_populations_to_the_budget():
    assert tune.plan_phases("ga+pso", 4050) == [tune.Phase("ga", 90, 30), tune.Phase("pso", 45, 30)]
    assert tune.plan_phases("ga+pso", 200) == [tune.Phase("ga", 20, 6), tune.Phase("pso", 10, 6)]
    assert tune.plan_phases("pso", 100)[0].population >= 4
    with pytest.raises(tune.SpaceError, match="too small"):
        tune.plan_phases("ga+pso", 10)


def test_candidates_set_list_entries_plant_parameters_and_interface_terms(tmp_path):
    from cosim.core.portmap import load_port_map

    space = tune.load_space(space_file(tmp_path))
    cfg, plant = tune.candidate_config(space, {"M.beta": 2.5, "S_A.eta[2]": 0.9, "plant.m_fore": 1.1})
    assert cfg["M"]["beta"] == 2.5 and list(cfg["S_A"]["eta"]) == [0.75, 0.4, 0.9, 0.75, 0.3, 0.4]
    assert plant == {"m_fore": 1.1} and cfg["plant"] == {"m_fore": 1.1}
    base = load_port_map()
    pm = tune.candidate_port_map(base, {"portmap.inputs.alpha.scale[3]": 0.7, "portmap.afferents.II.offset[1]": 0.05})
    assert pm.inputs[3].scale == 0.7 and pm.afferents[13].offset == 0.05 and pm.inputs[2] == base.inputs[2]
    assert tune.candidate_port_map(base, {"M.beta": 1.0}) is base


def test_a_failing_candidate_scores_worst_with_its_reason(tmp_path):
    space = tune.load_space(space_file(tmp_path))
    result = tune.evaluate(space, {"M.beta": 1.5, "plant.m_fore": -1.0}, str(tmp_path / "e"), None, None)
    assert result["score"] == tune.WORST_SCORE and "m_fore" in result["error"]


def _journal(path):
    return [json.loads(line) for line in path.read_text().splitlines()][1:]


def test_search_improves_and_resumes_from_a_cut_journal_to_the_same_best(tmp_path, capsys):
    """A GA over 3 generations of 9 on 2-s trials: its best beats the best of its first, random,
    generation; after the journal is cut in the middle of a line (a kill while writing), --resume
    reruns only the missing evaluations and ends with the same best and the same scores."""
    space = tune.load_space(space_file(tmp_path))
    out = tmp_path / "out"
    first = tune.run_tune(space, out, budget=27, algorithm="ga", seed=3, workers=1, progress=False)
    generations = first.generations
    assert len(generations) == 3 and len(first.evaluations) == 27 and first.ran == 27
    assert first.best["score"] < min(generations[0]["scores"])
    for name in ("best.toml", "best.json", "convergence.png", "parameters.png", "report.md"):
        assert (out / name).is_file()
    best_toml = (out / "best.toml").read_text()
    assert f"beta = {first.best['values']['M.beta']!r}" in best_toml
    full = (out / tune.JOURNAL).read_bytes()
    lines = full.split(b"\n")
    cut = len(b"\n".join(lines[:8])) + 1 + len(lines[8]) // 2      # header + 7 whole lines + half of one
    (out / tune.JOURNAL).write_bytes(full[:cut])
    capsys.readouterr()
    again = tune.run_tune(space, out, budget=27, algorithm="ga", seed=3, workers=1, progress=False, resume=True)
    assert "cut short" in capsys.readouterr().err
    assert again.reused == 7 and again.ran == 20
    assert again.best["score"] == first.best["score"] and again.best["values"] == first.best["values"]
    scores = {e["key"]: e["score"] for e in _journal(out / tune.JOURNAL)}
    assert scores == {e["key"]: e["score"] for e in first.evaluations} and len(scores) == 27
    # the journal belongs to its search: another seed is refused, a folder with a search is not reused
    with pytest.raises(tune.JournalError, match="another search"):
        tune.run_tune(space, out, budget=27, algorithm="ga", seed=4, workers=1, progress=False, resume=True)
    with pytest.raises(FileExistsError, match="--resume"):
        tune.run_tune(space, out, budget=27, algorithm="ga", seed=3, workers=1, progress=False)
    # a damaged line before the last is an error naming the file and the line
    damaged = tmp_path / "damaged"
    shutil.copytree(out, damaged)
    text = (damaged / tune.JOURNAL).read_text().splitlines()
    text[3] = text[3][:10]
    (damaged / tune.JOURNAL).write_text("\n".join(text) + "\n")
    with pytest.raises(tune.JournalError, match="line 4 is damaged"):
        tune.run_tune(space, damaged, budget=27, algorithm="ga", seed=3, workers=1, progress=False, resume=True)
    assert np.isfinite(first.best["score"])


def test_the_rerun_command_keeps_the_plant_its_map_and_the_slopes_the_candidates_had(tmp_path):
    """best.toml's rerun: the space's plant and map (best_portmap.toml where interface terms were
    searched) and --gain 1, since on a plant other than arm6 the default would be auto."""
    import shlex

    from cosim.cli import build_parser

    text = CHEAP.replace('config = "spinal"', 'config = "spinal"\nplant = "models/arm26.fmu"\n'
                                              'port_map = "models/portmaps/arm26.toml"')
    space = tune.load_space(space_file(tmp_path, text))
    out = tmp_path / "a folder"                                  # quoted in the command
    for tuned, expected_map in ((False, space.port_map), (True, str(out / "best_portmap.toml"))):
        words = shlex.split(tune.rerun_command(space, out, tuned))
        assert words[:2] == ["cosim", "run"]
        args = build_parser("run").parse_args(words[1:])
        assert (args.config, args.plant, args.port_map, args.gain) == (
            str(out / "best.toml"), space.plant, expected_map, "1")
