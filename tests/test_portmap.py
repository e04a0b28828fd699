"""Port maps and plant validation (issue 7): every problem reported at once, by name, with a hint;
minor modelDescription issues are warnings; capabilities are detected from the FMU."""
from __future__ import annotations

import math
import re
import types
import warnings
import zipfile

import numpy as np
import pytest

from cosim.cli import main as cosim_main
from cosim.core.plant import Plant, PlantError, PlantValidationError, PlantWarning, rest_afferents, validate_plant
from cosim.core.portmap import (
    AFFERENT_NAMES,
    DEFAULT_PORT_MAP,
    INPUT_NAMES,
    RECORDED_OUTPUT_NAMES,
    PlantCapabilities,
    load_port_map,
    main_validate,
)
from plant_fmu.build import ensure_fmu

ARM6_MAP = DEFAULT_PORT_MAP.read_text()


@pytest.fixture(scope="module")
def arm6():
    return ensure_fmu()


def patched_fmu(source, target, edit=lambda xml: xml, drop=()):
    """A copy of ``source`` with its modelDescription.xml passed through ``edit`` and the files in
    ``drop`` left out (the binary is untouched, so its GUID still matches)."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return target


def rename_variables(xml: str, renames: dict[str, str]) -> str:
    for old, new in renames.items():
        xml, n = re.subn(f'name="{re.escape(old)}"', f'name="{new}"', xml)
        assert n == 1
    return xml


def write_map(tmp_path, text, name="map.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_default_map_covers_every_signal_of_arm6_as_identity(arm6):
    port_map = load_port_map(None, arm6)
    assert [s.name for s in port_map.inputs] == list(INPUT_NAMES)
    assert [s.name for s in port_map.afferents] == list(AFFERENT_NAMES)
    assert [s.name for s in port_map.kinematics] == list(RECORDED_OUTPUT_NAMES)
    # our FMU's variables carry the canonical names, so the default map is the identity
    assert all(s.variable == s.name and s.is_identity for _, s in port_map.signals()
               if not s.where.startswith("geometry"))
    report = validate_plant(arm6)
    assert report.ok and report.problems == ()
    assert report.capabilities == PlantCapabilities(True, True, True, False)


def test_fmu_missing_afferents_is_refused_listing_the_missing_names(arm6, tmp_path):
    renames = {"Ia_2": "spindle_Ia_2", "II_4": "spindle_II_4", "alpha_3": "drive_3"}
    fmu = patched_fmu(arm6, tmp_path / "few_afferents.fmu", lambda xml: rename_variables(xml, renames))
    with pytest.raises(PlantValidationError) as caught:
        validate_plant(fmu)
    errors = caught.value.report.errors
    assert [e.where for e in errors] == ["inputs.alpha[3] = 'alpha_3'", "afferents.Ia[2] = 'Ia_2'",
                                         "afferents.II[4] = 'II_4'"]
    assert all(e.message == "the FMU has no variable of that name" for e in errors)
    assert [e.hint for e in errors] == ["unmapped FMU variables that fit: drive_3",
                                        "did you mean 'spindle_Ia_2'?", "did you mean 'spindle_II_4'?"]
    assert all(name in str(caught.value) for name in renames)
    with pytest.raises(PlantValidationError, match="3 problems"):  # Plant refuses before instantiating
        Plant(fmu)


def test_causality_and_type_errors_are_all_reported_at_once(arm6, tmp_path):
    text = (ARM6_MAP
            .replace('"alpha_5"]', '"hand_x"]')          # an input mapped to an output
            .replace('"Ib_0", "Ib_1"', '"alpha_0", "Ib_1"')  # an afferent mapped to an input
            .replace('"q_shoulder_start", "q_elbow_start"', '"q_shoulder_start", "hand_y"')
            .replace('hand_y = "hand_y"', 'hand_y = "max_steps"'))  # an Integer parameter
    report = validate_plant(arm6, write_map(tmp_path, text), raise_on_error=False)
    found = {(e.where, e.message) for e in report.errors}
    assert found == {
        ("inputs.alpha[5] = 'hand_x'", "has causality 'output'"),
        ("afferents.Ib[0] = 'alpha_0'", "has causality 'input'"),
        ("kinematics.hand_y = 'max_steps'", "is Integer, not Real"),
        ("kinematics.hand_y = 'max_steps'", "has causality 'parameter'"),
        ("geometry.start_pose[1] = 'hand_y'", "has causality 'output'"),
        ("geometry.start_pose[1] = 'hand_y'", "has variability 'continuous'"),
    }
    hints = {e.where: e.hint for e in report.errors}
    assert hints["inputs.alpha[5] = 'hand_x'"] == 'inputs must be FMU inputs (causality="input")'
    assert hints["afferents.Ib[0] = 'alpha_0'"] == 'afferents must be FMU outputs (causality="output")'
    # alpha_5 now drives nothing: a warning, not an error
    assert [w.where for w in report.warnings] == ["FMU input 'alpha_5'"]


def test_malformed_map_lists_every_structural_problem_with_hints(arm6, tmp_path):
    text = (ARM6_MAP.replace("[afferents]", "[afferents]\nIaa = \"x\"")
            .replace('II = ["II_0", "II_1", "II_2", "II_3", "II_4", "II_5"]', 'II = ["II_0", "II_1"]')
            .replace("[drawing]", "[drawnig]")
            .replace('alpha = ["alpha_0"', 'alpha = { variables = ["alpha_0"')
            .replace('"alpha_5"]', '"alpha_5"], scale = 0.0 }')
            .replace('Ib = ["Ib_0", "Ib_1", "Ib_2", "Ib_3", "Ib_4", "Ib_5"]', "")
            .replace('link_lengths = ["L_upper", "L_fore"]', "link_lengths = [0.3, -0.2]"))
    with pytest.raises(PlantValidationError) as caught:
        Plant(arm6, write_map(tmp_path, text))
    problems = {(p.where, p.message, p.hint) for p in caught.value.report.errors}
    assert problems == {
        ("drawnig", "unknown section or key", "did you mean 'drawing'?"),
        ("inputs.alpha.scale", "a scale of 0 disconnects the signal", "use a non-zero scale (negative flips the sign)"),
        ("afferents.Ib", "missing (required)", "map the 6 FMU variables of Ib (Ib_0, Ib_1, Ib_2, Ib_3, Ib_4, Ib_5)"),
        ("afferents.Iaa", "unknown key", "did you mean 'Ia'?"),
        ("geometry.link_lengths[1]", "link length -0.2 is not positive", "give the segment length in metres"),
        ("afferents.II", "expected 6 variable names, got 2",
         "one FMU variable per muscle, in the brain's muscle order (docs/plant_swap.md)"),
    }


def test_toml_syntax_error_and_missing_map_are_validation_errors(arm6, tmp_path):
    bad = write_map(tmp_path, "[inputs]\nalpha = [\"alpha_0\",\n")
    with pytest.raises(PlantValidationError, match=r"not valid TOML: Invalid value \(at end of document\)"):
        validate_plant(arm6, bad)
    with pytest.raises(PlantValidationError, match="no such port-map file"):
        validate_plant(arm6, tmp_path / "absent.toml")


def test_model_exchange_only_or_foreign_platform_fmu_is_refused_with_hints(arm6, tmp_path):
    def model_exchange(xml):
        head, rest = xml.split("<CoSimulation ", 1)
        rest = rest.split(">", 1)[1]
        return head + '<ModelExchange modelIdentifier="arm6">' + rest.replace("</CoSimulation>", "</ModelExchange>")

    me = patched_fmu(arm6, tmp_path / "me.fmu", model_exchange)
    report = validate_plant(me, raise_on_error=False)
    assert [(e.message, e.hint) for e in report.errors] == [
        ("no <CoSimulation> element (Model Exchange only)", "export a Co-Simulation FMU (with its solver inside)")]
    no_binary = patched_fmu(arm6, tmp_path / "nobin.fmu", drop=("binaries/linux64/arm6.so",))
    report = validate_plant(no_binary, raise_on_error=False)
    assert [(e.where, e.hint) for e in report.errors] == [
        ("binaries/linux64/arm6.so", "compile the FMU's sources/ for linux64")]


def test_minor_model_description_issues_are_warnings_and_the_plant_runs(arm6, tmp_path):
    def sloppy(xml):  # a schema violation and an incomplete ModelStructure, as some exporters write
        xml = xml.replace('generationTool="plant_fmu.variables"', 'generationTool="x" vendorFlag="1"')
        start = xml.index("<Unknown", xml.index("<Outputs>"))
        return xml[:start] + xml[xml.index("/>", start) + 2:]

    fmu = patched_fmu(arm6, tmp_path / "sloppy.fmu", sloppy)
    report = validate_plant(fmu)
    assert report.ok
    messages = [w.message for w in report.warnings]
    assert any("vendorFlag" in m for m in messages)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with Plant(fmu) as plant, Plant(arm6) as reference:
            for _ in range(20):
                a = plant.exchange(np.full(6, 0.3), 0.01).copy()
                b = reference.exchange(np.full(6, 0.3), 0.01)
    assert any(issubclass(w.category, PlantWarning) and "vendorFlag" in str(w.message) for w in caught)
    np.testing.assert_array_equal(a, b)  # same binary: the warnings changed nothing


def test_fmu_without_state_save_or_variable_step_reports_the_fallbacks(arm6, tmp_path):
    def limited(xml):
        return (xml.replace('canGetAndSetFMUstate="true"', 'canGetAndSetFMUstate="false"')
                .replace('canSerializeFMUstate="true"', 'canSerializeFMUstate="false"')
                .replace('canHandleVariableCommunicationStepSize="true"',
                         'canHandleVariableCommunicationStepSize="false"'))

    fmu = patched_fmu(arm6, tmp_path / "limited.fmu", limited)
    report = validate_plant(fmu)
    assert report.ok  # missing capabilities limit features, they do not refuse the plant
    limits = report.capabilities.limitations()
    assert len(limits) == 3 and "`cosim linear` uses its fallback" in limits[0]
    assert "`cosim linear` uses its fallback" in report.format()
    with Plant(fmu) as plant:
        assert plant.capabilities == PlantCapabilities(False, False, False, False)
        with pytest.raises(PlantError, match=r"cannot save its state \(canGetAndSetFMUstate=false\)"):
            plant.get_state()
        with pytest.raises(PlantError, match=r"cannot serialise its state"):
            plant.serialize_state()
        plant.exchange(np.zeros(6), 0.01)
        plant.exchange(np.zeros(6), 0.01)
        with pytest.raises(PlantError, match=r"cannot change its communication step.*0.01 s, this one 0.005 s"):
            plant.exchange(np.zeros(6), 0.005)
        assert plant.time == pytest.approx(0.02)


def test_scale_and_offset_are_applied_on_both_sides(arm6, tmp_path):
    text = (ARM6_MAP
            .replace('alpha = ["alpha_0"', 'alpha = { variables = ["alpha_0"')
            .replace('"alpha_5"]', '"alpha_5"], scale = 0.5 }')
            .replace('Ia = ["Ia_0", "Ia_1", "Ia_2", "Ia_3", "Ia_4", "Ia_5"]',
                     'Ia = { variables = ["Ia_0", "Ia_1", "Ia_2", "Ia_3", "Ia_4", "Ia_5"], scale = 2.0, '
                     'offset = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5] }')
            .replace('hand_x = "hand_x"', 'hand_x = { variable = "hand_x", scale = 100.0, offset = -1.0 }'))
    scaled_map = write_map(tmp_path, text)
    rng = np.random.default_rng(3)
    with Plant(arm6, scaled_map) as scaled, Plant(arm6) as plain:
        for _ in range(30):
            alpha = rng.uniform(0.0, 0.4, 6)
            # the map halves the inputs: 2 alpha through it is exactly alpha for the FMU
            a = scaled.exchange(2.0 * alpha, 0.01).copy()
            b = plain.exchange(alpha, 0.01).copy()
        ia = slice(6, 12)
        np.testing.assert_allclose(a[ia], 2.0 * b[ia] + np.arange(6) * 0.1, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.delete(a, np.r_[ia]), np.delete(b, np.r_[ia]))
        np.testing.assert_allclose(scaled.afferents(), a, rtol=0, atol=0)
        rows = scaled.record(), plain.record()
        assert rows[0][0] == pytest.approx(100.0 * rows[1][0] - 1.0, abs=1e-12)
        np.testing.assert_array_equal(rows[0][1:], rows[1][1:])


def test_partial_map_records_nan_and_uses_numeric_link_lengths(arm6, tmp_path):
    text = ARM6_MAP.split("[kinematics]")[0] + (
        '[kinematics]\nhand_x = "hand_x"\nhand_y = "hand_y"\nq_shoulder = "q_shoulder"\n'
        '[geometry]\nlink_lengths = [0.3, 0.3]\n')
    path = write_map(tmp_path, text)
    report = validate_plant(arm6, path)
    assert report.ok
    assert {w.where for w in report.warnings} == {"kinematics", "geometry.start_pose"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plant = Plant(arm6, path)
    assert [str(w.message).split(": ")[2] for w in caught if w.category is PlantWarning] == [
        "kinematics", "geometry.start_pose"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the warnings of one FMU and map come once per process
        Plant(arm6, path).close()
    with plant:
        row = plant.record()
        assert np.isfinite(row[:3]).all() and np.isnan(row[3:]).all()
        assert plant.link_lengths == (0.3, 0.3)
        geometry = plant.geometry()
        assert geometry["muscles"] == []
        assert geometry["elbow"] == pytest.approx((0.3 * math.cos(row[2]), 0.3 * math.sin(row[2])), abs=1e-15)
        assert plant.forward_kinematics(*plant.inverse_kinematics(0.35, 0.25)) == pytest.approx((0.35, 0.25))
    no_geometry = write_map(tmp_path, text.split("[geometry]")[0], "no_geometry.toml")
    with pytest.warns(PlantWarning) as caught, Plant(arm6, no_geometry) as plant:
        assert plant.link_lengths is None
        with pytest.raises(PlantError, match="gives no geometry.link_lengths"):
            plant.inverse_kinematics(0.3, 0.3)
        with pytest.raises(PlantError, match="gives no geometry.link_lengths"):
            plant.require_link_lengths()
    assert "geometry.link_lengths: not given" in " ".join(str(w.message) for w in caught)
    with pytest.raises(PlantError, match="gives no geometry.start_pose parameters"):
        Plant(arm6, path, start_pose=(0.1, 1.0))
    with pytest.raises(PlantError, match="gives no geometry.start_pose parameters"):
        rest_afferents((0.1, 1.0), arm6, port_map=path)


def test_validate_plant_command_prints_all_problems_and_exits_non_zero(arm6, tmp_path, capsys):
    assert main_validate(types.SimpleNamespace(fmu=str(arm6), port_map=None, variables=True)) == 0
    out = capsys.readouterr().out
    assert "input (6):" in out and "0 errors, 0 warnings: the plant is usable" in out
    fmu = patched_fmu(arm6, tmp_path / "few.fmu", lambda xml: rename_variables(xml, {"Ib_1": "gto_1"}))
    assert main_validate(types.SimpleNamespace(fmu=str(fmu), port_map=None, variables=False)) == 2
    captured = capsys.readouterr()
    assert "error: afferents.Ib[1] = 'Ib_1': the FMU has no variable of that name" in captured.out
    # nothing unmapped is spelled like Ib_1: the hint points to the variable listing
    assert "hint: `cosim validate-plant FMU --variables` lists the FMU's variables" in captured.out
    assert "Traceback" not in captured.out + captured.err


def test_cosim_run_with_an_unusable_plant_exits_2_without_traceback(arm6, tmp_path, capsys):
    fmu = patched_fmu(arm6, tmp_path / "few.fmu", lambda xml: rename_variables(xml, {"II_0": "x0", "II_5": "x5"}))
    status = cosim_main(["run", "--plant", str(fmu), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2
    assert "afferents.II[0] = 'II_0'" in err and "afferents.II[5] = 'II_5'" in err
    assert "Traceback" not in err
