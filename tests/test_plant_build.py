"""The FMU as an artefact: build, zip layout, exports, modelDescription.xml, interoperability."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from plant_fmu import variables
from plant_fmu.build import FMI2_CS_FUNCTIONS, build_fmu, ensure_fmu, exported_symbols, is_up_to_date, source_files


@pytest.fixture(scope="module")
def fmu() -> Path:
    return ensure_fmu()


def test_fmpy_validate_passes(fmu):
    assert validate_fmu(str(fmu)) == []


def test_fmpy_validate_command_line_passes(fmu):
    result = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmu)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "No problems found" in result.stdout


def test_zip_holds_description_binary_and_sources(fmu):
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
    assert "modelDescription.xml" in names
    assert f"binaries/linux64/{variables.MODEL_IDENTIFIER}.so" in names
    for source in variables.C_SOURCE_FILES + (variables.GENERATED_HEADER, "model.h", "dopri5.h", "fmi2Functions.h"):
        assert f"sources/{source}" in names


def test_only_fmi2_functions_are_exported(fmu, tmp_path):
    with zipfile.ZipFile(fmu) as zf:
        zf.extract(f"binaries/linux64/{variables.MODEL_IDENTIFIER}.so", tmp_path)
    exported = exported_symbols(tmp_path / "binaries" / "linux64" / f"{variables.MODEL_IDENTIFIER}.so")
    assert exported == FMI2_CS_FUNCTIONS


def test_description_and_c_header_come_from_one_table(fmu):
    description = read_model_description(str(fmu))
    assert description.guid == variables.guid()
    with zipfile.ZipFile(fmu) as zf:
        header = zf.read(f"sources/{variables.GENERATED_HEADER}").decode()
    defines = dict(re.findall(r"#define ARM6_VR_(\w+) (\d+)\n", header))
    for v in description.modelVariables:
        assert int(defines[v.name.upper()]) == v.valueReference, v.name
        table = variables.BY_NAME[v.name]
        assert (v.type, v.causality, v.variability) == (table.type, table.causality, table.variability)
    assert len(description.modelVariables) == len(variables.VARIABLES)
    assert f'#define ARM6_GUID "{description.guid}"' in header


def test_interface_names_units_and_capabilities(fmu):
    description = read_model_description(str(fmu))
    by_name = {v.name: v for v in description.modelVariables}
    cs = description.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    expected_outputs = ["q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow", "hand_x", "hand_y", "elbow_x", "elbow_y"]
    for prefix in ("Ia", "II", "Ib", "length", "velocity", "tension", "prox_x", "prox_y", "dist_x", "dist_y"):
        expected_outputs += variables.names(prefix)
    for name in expected_outputs:
        assert by_name[name].causality == "output", name
        assert by_name[name].description, name
    for prefix in ("length", "velocity", "tension", "prox_x"):
        assert by_name[f"{prefix}_0"].unit in ("m", "m/s", "N"), prefix
    assert by_name["hand_x"].unit == "m" and by_name["qd_elbow"].unit == "rad/s"
    for name in variables.names("alpha"):
        assert by_name[name].causality == "input"
    assert by_name["m_upper"].variability == "tunable" and by_name["m_fore"].variability == "tunable"
    assert by_name["L_upper"].variability == "fixed"
    assert by_name["legacy_forearm_velocity"].type == "Boolean"
    assert by_name["legacy_forearm_velocity"].start in ("false", False)
    # every physical parameter has a unit unless it is a pure number
    dimensionless = {"limit_torque_gain", "l0_static_fraction", "l0_dynamic_fraction", "f_s_Ia", "f_s_II", "g_Ib",
                     "rel_tol", "abs_tol", "max_steps", "legacy_forearm_velocity", "joint_limits", "muscle_torques"}
    for v in description.modelVariables:
        if v.causality == "parameter" and v.name not in dimensionless:
            assert v.unit, f"parameter {v.name} lacks a unit"
    outputs = {u.variable.name for u in description.outputs}
    initial = {u.variable.name for u in description.initialUnknowns}
    assert outputs == {v.name for v in description.modelVariables if v.causality == "output"}
    assert outputs <= initial


def test_parameter_values_follow_model_notes(fmu):
    by_name = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    start = lambda name: float(by_name[name].start)  # noqa: E731
    assert [start(n) for n in variables.names("muscle_gain")] == [67.11, 75, 75, 67.11, 75, 75]
    assert [start(n) for n in variables.names("g_Ia")] == [7.5, 25, 25, 7.5, 27.5, 27.5]
    assert [start(n) for n in variables.names("g_II")] == [14.92, 16, 16, 14.92, 16, 16]
    assert start("q_shoulder_min") == -0.8 and start("limit_torque_gain") == 0.01


def test_generic_fmpy_master_simulates_the_fmu(fmu):
    result = simulate_fmu(str(fmu), stop_time=0.5, output_interval=0.01, start_values={"alpha_1": 0.3},
                          output=["hand_x", "hand_y", "tension_1"])
    assert len(result) == 51
    assert result["tension_1"][-1] > 1.0  # the excited muscle developed tension
    assert np.hypot(result["hand_x"][-1] - 0.3, result["hand_y"][-1] - 0.3) > 1e-3


def test_ensure_fmu_rebuilds_only_when_stale(tmp_path):
    path = build_fmu(tmp_path / "arm6.fmu", force=True)
    built = path.stat().st_mtime_ns
    assert ensure_fmu(path) == path and path.stat().st_mtime_ns == built  # up to date: kept
    newest = max(p.stat().st_mtime_ns for p in source_files())
    old = (newest - 10**9) / 1e9
    os.utime(path, (old, old))  # now older than its sources
    assert not is_up_to_date(path)
    ensure_fmu(path)
    assert is_up_to_date(path) and path.stat().st_mtime > old + 0.5
    path.unlink()
    ensure_fmu(path)
    assert path.is_file()


def test_built_files_are_not_tracked():
    repo = Path(__file__).resolve().parents[1]
    tracked = subprocess.run(["git", "ls-files", "models", "plant_fmu"], cwd=repo, capture_output=True,
                             text=True).stdout.split()
    assert not [f for f in tracked if f.endswith((".fmu", ".so", ".o")) or "/build/" in f]
