"""The brain as an FMI 2.0 Co-Simulation FMU (``cosim export-brain``, docs/brain_fmu.md): libcosim
runs it with arm6.fmu in closed loop from the exported SSP system and reproduces our own master's
hand trajectory bit for bit on the same clock; two brain FMUs coexist in one process.

libcosim runs in a subprocess that writes its results before it exits: pythonfmu's unload
destructor may abort the process at exit after the simulation has finished, so the run is judged
by its results file.
"""
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu", reason="the brain FMU is built with pythonfmu (pip install '.[test]')")
pytest.importorskip("libcosimpy", reason="the closed loop runs under libcosim (pip install '.[test]')")

from cosim.cli import main  # noqa: E402
from cosim.fmi_export.exporter import export_brain, read_export, write_ssp  # noqa: E402
from cosim.fmi_export.libcosim_run import libcosim_time, master_reference  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SECONDS = 2.0
# two brains of different configurations and seeds, one system a folder, the other a zipped .ssp
SYSTEMS = (("spinal", 1, (0.3, 0.3), "spinal_1"), ("static", 2, (0.35, 0.32), "static_2.ssp"))


@pytest.fixture(scope="module")
def libcosim_run(tmp_path_factory):
    """Both SSP systems run under libcosim in one process, in lockstep: (t, hand, folder)."""
    folder = tmp_path_factory.mktemp("brain_fmu")
    ssps = []
    for config, seed, target, name in SYSTEMS:
        fmu, ssp = folder / f"brain_{config}_{seed}.fmu", folder / name
        assert main(["export-brain", "--config", config, "--seed", str(seed), "--out", str(fmu),
                     "--ssp", str(ssp), "--target", *map(str, target)]) == 0
        ssps.append(str(ssp))
    out = folder / "libcosim.npz"
    done = subprocess.run([sys.executable, "-m", "cosim.fmi_export.libcosim_run", *ssps, "--seconds", str(SECONDS),
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    # a non-zero status after the results were written is pythonfmu's exit-time abort (see above)
    assert out.is_file(), f"libcosim wrote no results (status {done.returncode}):\n{done.stderr[-3000:]}"
    results = np.load(out)
    return results["t"], results["hand"], folder


def test_libcosim_reproduces_our_master_bit_for_bit(libcosim_run):
    t, hand, _ = libcosim_run
    config, seed, target, _ = SYSTEMS[0]
    n = round(SECONDS / 0.01)
    assert t.shape == (n,) and hand.shape == (len(SYSTEMS), n, 2)
    reference = master_reference(config, seed, target, SECONDS, libcosim_clock=True)
    np.testing.assert_array_equal(t, reference["t"])
    np.testing.assert_array_equal(hand[0], reference["hand"])
    assert np.ptp(hand[0], axis=0).max() > 1e-3, "the hand did not move: the comparison shows nothing"


def test_our_own_clock_differs_only_in_the_last_bits(libcosim_run):
    """With the master's ``t += h`` the plant's steps end an ulp apart from the 7th exchange on;
    over 2 s the hands stay within 1e-12 m (measured: 5e-16 m)."""
    _, hand, _ = libcosim_run
    config, seed, target, _ = SYSTEMS[0]
    reference = master_reference(config, seed, target, SECONDS, libcosim_clock=False)
    difference = np.abs(hand[0] - reference["hand"]).max()
    assert difference < 1e-12


def test_two_brain_fmus_coexist_in_one_process(libcosim_run):
    """Each export's script has a module name of its own, so the second FMU runs its own class
    (configuration static, seed 2) next to the first, not the first one's."""
    _, hand, folder = libcosim_run
    config, seed, target, name = SYSTEMS[1]
    reference = master_reference(config, seed, target, SECONDS, libcosim_clock=True)
    np.testing.assert_array_equal(hand[1], reference["hand"])
    assert np.abs(hand[1] - hand[0]).max() > 1e-4
    modules = set()
    for config, seed, _, _ in SYSTEMS:
        with zipfile.ZipFile(folder / f"brain_{config}_{seed}.fmu") as archive:
            modules.add(archive.read("resources/slavemodule.txt").decode())
    assert len(modules) == len(SYSTEMS)
    with zipfile.ZipFile(folder / name) as archive:
        assert {"SystemStructure.ssd", f"brain_{config}_{seed}.fmu", "arm6.fmu"} <= set(archive.namelist())


def test_export_records_the_parameters_and_the_hold_compensation(tmp_path):
    from fmpy import read_model_description

    fmu = export_brain("spinal", 3, tmp_path / "brain.fmu", gain=1.5)
    export = read_export(fmu)
    assert (export["config"], export["seed"], export["gain"], export["block_dt"]) == ("spinal", 3, 1.5, 0.01)
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert [variables[f"alpha_{i}"].causality for i in range(6)] == ["output"] * 6
    assert all(variables[n].causality == "input" for n in ("Ib_0", "Ia_5", "II_3", "S_P_0"))
    assert variables["seed"].start == "3" and variables["config"].start == "spinal"
    ssd = write_ssp(tmp_path / "system", fmu).joinpath("SystemStructure.ssd").read_text()
    assert 'startConnector="alpha_5"' in ssd and 'endConnector="II_5"' in ssd
    assert 'name="q_elbow_start"' in ssd and 'baseStepSize="0.01"' in ssd


def test_export_refuses_an_existing_file(tmp_path, capsys):
    out = tmp_path / "brain.fmu"
    out.write_bytes(b"")
    assert main(["export-brain", "--out", str(out)]) == 2
    assert "use --overwrite" in capsys.readouterr().err
    assert main(["export-brain", "--target", "0.3", "0.3"]) == 2
    assert "--ssp" in capsys.readouterr().err


def test_libcosim_time_is_integer_nanoseconds():
    t = 0.0
    for _ in range(6):
        t += 0.01
    assert libcosim_time(6, 10_000_000) == 0.06 != t
