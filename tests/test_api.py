"""The Python API (``cosim.run``, ``cosim.load``, ``cosim.run_spec``, ``cosim.sweep``) and the
``TrialSpec`` behind it: a result opened from Python, its spec written and read back, a rerun that
is bit-identical, and one-line errors for what a user can get wrong."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

import cosim
from cosim.cli import main
from cosim.core.checkpoint import ResultsFolderError
from cosim.core.trial_spec import SpecError, TrialSpec

ROOT = Path(__file__).resolve().parents[1]
#: a short trial: 2 x 5 s of training, then one round of the 8 center-out targets with 1 s holds
SHORT = dict(train_targets=2, presentation_s=5, center_out_reps=1, hold_s=1)


def datasets(path: Path) -> dict[str, np.ndarray]:
    """Every data set of an HDF5 file, by name."""
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def assert_same_datasets(a: Path, b: Path) -> None:
    """The same data sets, with the same dtype, shape and bytes (h5diff is not installed here)."""
    first, second = datasets(a), datasets(b)
    assert sorted(first) == sorted(second)
    for name in first:
        x, y = first[name], second[name]
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert (x.tolist() == y.tolist()) if x.dtype == object else (x.tobytes() == y.tobytes()), name


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("api") / "r"
    return cosim.run(config="static", seed=3, out=out, figures=False, **SHORT)


def test_import_cosim_is_cheap():
    code = ("import sys, cosim; "
            "print(','.join(m for m in ('numpy', 'numba', 'h5py', 'xarray', 'fmpy') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.strip() == ""


def test_a_run_gives_its_summary_spec_and_files(result):
    assert isinstance(result, cosim.Result) and result.path.is_dir()
    assert result.summary == json.loads((result.path / "summary.json").read_text())
    assert result.summary["config"] == "static" and result.summary["seed"] == 3
    assert result.summary["simulated_s"] == pytest.approx(2 * 5 + 8 * 2 * 1)
    assert np.isfinite(result.summary["center_out_error_cm"])
    spec = result.spec
    assert spec == TrialSpec(config="static", seed=3, figures=False, protocol_overrides={
        "training_targets": 2, "training_presentation_s": 5, "center_out_repetitions": 1, "center_out_hold_s": 1})
    assert result.summary["spec"] == spec.to_dict()
    with h5py.File(result.run_file, "r") as f:         # the spec is in run.h5's metadata too
        assert json.loads(f.attrs["meta_json"])["spec"] == spec.to_dict()


def test_load_gives_the_same_spec_and_summary(result):
    loaded = cosim.load(result.path)
    assert loaded.spec == result.spec and loaded.summary == result.summary
    assert cosim.load(result.path / "summary.json").path == result.path


def test_a_rerun_of_the_spec_is_bit_identical(result, tmp_path):
    again = cosim.run_spec(cosim.load(result.path).spec, out=tmp_path / "again")
    assert_same_datasets(result.run_file, again.run_file)
    assert again.summary["center_out_error_cm"] == result.summary["center_out_error_cm"]


def test_cosim_run_spec_reruns_it_and_refuses_what_conflicts(result, tmp_path, capsys):
    summary = result.path / "summary.json"
    assert main(["run", "--spec", str(summary), "--out", str(tmp_path / "r2"), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["center_out_error_cm"] == result.summary["center_out_error_cm"]
    assert_same_datasets(result.run_file, tmp_path / "r2" / "run.h5")
    # an option that says what the spec says is no conflict
    assert main(["run", "--spec", str(summary), "--seed", "3", "--train-targets", "2", "--config", "3",
                 "--out", str(tmp_path / "r3"), "--no-progress"]) == 0        # configuration 3 is static
    capsys.readouterr()
    for extra, held in ((["--seed", "4"], "seed 3"), (["--config", "spinal"], "config static"),
                        (["--center-out-reps", "2"], "center_out_repetitions 1"), (["--ablate", "dh"], "ablate []"),
                        (["--gain", "0.9"], "gain 1")):
        assert main(["run", "--spec", str(summary), "--out", str(tmp_path / "r4"), *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"cosim run: error: {' '.join(extra)} conflicts with the spec")
        assert f"({held}" in err[0], err[0]
    assert not (tmp_path / "r4").exists()


def test_to_xarray_has_the_dimensions_coordinates_and_units(result):
    with result.to_xarray() as ds:
        assert ds["activities"].dims == ("t", "unit") and ds["plant"].dims == ("t", "signal")
        assert ds["weights"].dims == ("weights_t", "weight") and ds["target_xy"].dims == ("t", "xy")
        assert ds["t"].attrs["units"] == "s" and ds["weights_t"].attrs["units"] == "s"
        assert all("units" in ds[name].attrs for name in ("activities", "plant", "target_xy", "weights"))
        assert "M0" in list(ds["unit"].values) and "hand_x" in list(ds["signal"].values)
        run = result.load_run()
        np.testing.assert_array_equal(ds["t"].values, run.t)
        np.testing.assert_array_equal(ds["plant"].sel(signal="hand_x").values, run.signal("hand_x"))
        assert json.loads(ds.attrs["meta_json"])["spec"] == result.spec.to_dict()


def test_a_figure_is_drawn_on_request_and_named_briefly(result):
    assert not (result.path / "fig3_center_out.png").exists()     # the run drew none
    path = result.figure("fig3")
    assert path == result.path / "fig3_center_out.png" and path.stat().st_size > 1000
    assert result.figure("fig3_center_out.png") == path
    with pytest.raises(ValueError, match="no figure named 'fig9'"):
        result.figure("fig9")


def test_load_of_a_missing_or_damaged_folder_is_one_line(result, tmp_path):
    cases = {}
    cases["missing"] = tmp_path / "missing"
    (tmp_path / "empty").mkdir()
    cases["empty"] = tmp_path / "empty"
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    (damaged / "summary.json").write_text('{"config": "static", "se')
    cases["damaged"] = damaged
    for name, folder in cases.items():
        with pytest.raises(ResultsFolderError) as raised:
            cosim.load(folder)
        assert "\n" not in str(raised.value) and str(folder) in str(raised.value), name
    bad_spec = tmp_path / "bad_spec"
    bad_spec.mkdir()
    summary = json.loads((result.path / "summary.json").read_text())
    summary["spec"]["seed"] = "three"
    (bad_spec / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(SpecError, match=r"spec key 'seed': must be an integer >= 0, got 'three'") as raised:
        cosim.load(bad_spec)
    assert "\n" not in str(raised.value) and "bad_spec/summary.json" in str(raised.value)


def test_from_dict_refuses_unknown_keys_and_wrong_types_naming_the_key():
    good = TrialSpec(config="spinal", seed=2, plant_params={"m_fore": 1.6}, ablate=("noise", "dh"))
    assert TrialSpec.from_dict(good.to_dict()) == good and good.ablate == ("dh", "noise")
    assert TrialSpec.from_dict(json.loads(json.dumps(good.to_dict()))) == good
    for change, message in (({"sede": 1}, r"unknown spec key\(s\) \['sede'\]"),
                            ({"gain": -1}, r"spec key 'gain': must be a finite number > 0"),
                            ({"ablate": ["cerebellum"]}, r"spec key 'ablate': unknown ablation"),
                            ({"figures": "yes"}, r"spec key 'figures': must be true or false"),
                            ({"stages": ["center_out"]}, r"spec key 'stages'"),
                            ({"protocol_overrides": {"training_targetz": 2}}, r"unknown protocol field"),
                            ({"spec_version": 99}, r"spec_version 99")):
        with pytest.raises(SpecError, match=message) as raised:
            TrialSpec.from_dict({**good.to_dict(), **change}, source="x.json")
        assert str(raised.value).startswith("x.json: ") and "\n" not in str(raised.value)


def test_a_rerun_takes_the_paths_given_in_their_resolved_form(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    spec = TrialSpec(config="models/configs/static.toml", port_map="models/portmaps/arm6.toml")
    data = spec.to_dict()
    assert data["resolved"]["port_map"] == str(ROOT / "models/portmaps/arm6.toml")
    assert TrialSpec.from_dict(data) == spec                        # as given
    rerun = TrialSpec.from_dict(data, paths="resolved")
    assert rerun.port_map == str(ROOT / "models/portmaps/arm6.toml") and rerun.config == str(
        ROOT / "models/configs/static.toml")
    assert TrialSpec.from_dict(TrialSpec(config="static").to_dict(), paths="resolved").config == "static"


def test_a_sweep_table_has_a_row_per_trial_with_their_errors(tmp_path):
    sweep = cosim.sweep(["static"], [1, 2], out=tmp_path / "sweep", workers=1, figures=False, **SHORT)
    table = sweep.table()
    assert len(table) == 2 and list(table["seed"]) == [1, 2] and set(table["config"]) == {"static"}
    for row in table.itertuples():
        summary = cosim.load(row.path).summary
        assert row.center_out_error_cm == summary["center_out_error_cm"]
        assert bool(row.learned) == summary["learned"] and row.failed_reaches == summary["failed_reaches"]
    assert [r.spec.seed for r in sweep.results] == [1, 2]
