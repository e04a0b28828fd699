"""The wheel carries every subpackage and the shipped data; an installed copy finds its data inside
the package and builds FMUs in the user cache; a checkout keeps models/ (cosim/paths.py)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("brain", "cosim", "plant_fmu")
#: What the wheel is built from: the checkout less everything a wheel never holds.
SOURCES = ("pyproject.toml", "setup.py", "README.md", "LICENSE", "CITATION.cff", *PACKAGES, "models")
SKIP = shutil.ignore_patterns("__pycache__", "*.pyc", "*.fmu", "*.so", "*.o", "build", "*.egg-info")


def _can_build_without_isolation() -> bool:
    """pyproject.toml's PEP 639 license fields need setuptools 77 (the test extra installs it);
    with an older one pip builds in isolation, with setuptools from the registry."""
    import setuptools

    major = int(setuptools.__version__.split(".")[0])
    return major >= 77


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a clean copy of the sources (no stale build/ folder can fill gaps)."""
    tmp = tmp_path_factory.mktemp("packaging")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=SKIP)
        else:
            shutil.copy2(path, src / name)
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"), str(src)]
    if _can_build_without_isolation():
        command.insert(4, "--no-build-isolation")
    result = subprocess.run(command, cwd=tmp, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    (built,) = (tmp / "dist").glob("cosim-*.whl")
    return built


@pytest.fixture(scope="module")
def wheel_names(wheel) -> set[str]:
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def _checkout_files(folder: str, pattern: str) -> list[str]:
    files = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / folder).glob(pattern))
    assert files, f"no {folder}/{pattern} in the checkout"
    return files


def test_wheel_holds_every_subpackage(wheel_names):
    subpackages = sorted(init.parent.relative_to(ROOT).as_posix()
                         for package in PACKAGES for init in (ROOT / package).rglob("__init__.py")
                         if "__pycache__" not in init.parts)
    assert {"cosim/linear", "cosim/analysis"} <= set(subpackages)
    missing = [p for p in subpackages if f"{p}/__init__.py" not in wheel_names]
    assert not missing, f"subpackages missing from the wheel: {missing}"
    modules = [p.relative_to(ROOT).as_posix() for package in PACKAGES for p in (ROOT / package).rglob("*.py")
               if "__pycache__" not in p.parts and "build" not in p.relative_to(ROOT).parts]
    assert not [m for m in modules if m not in wheel_names]


def test_wheel_holds_the_models_data_and_the_c_sources(wheel_names):
    for folder in ("configs", "configs/as_run", "protocols", "portmaps"):
        for name in _checkout_files(f"models/{folder}", "*.toml"):
            assert "cosim/" + name in wheel_names, name  # models/... travels as cosim/models/...
    for name in (_checkout_files("plant_fmu/src", "*.c") + _checkout_files("plant_fmu/src", "*.h")
                 + _checkout_files("plant_fmu/driver", "*.c")):
        assert name in wheel_names, name
    assert not [n for n in wheel_names if n.endswith((".fmu", ".so", ".pyc")) or n.startswith("tests/")]


def test_wheel_metadata(wheel, wheel_names):
    with zipfile.ZipFile(wheel) as zf:
        dist_info = next(n.split("/")[0] for n in wheel_names if n.endswith(".dist-info/METADATA"))
        metadata = zf.read(f"{dist_info}/METADATA").decode()
        entry_points = zf.read(f"{dist_info}/entry_points.txt").decode()
    assert "cosim = cosim.cli:console_main" in entry_points
    for extra in ("test", "dev", "slycot"):
        assert f"Provides-Extra: {extra}" in metadata
    # PEP 639: the license expression, and LICENSE and CITATION.cff under .dist-info/licenses/
    assert "License-Expression: BSD-3-Clause" in metadata.splitlines()
    assert "Classifier: Private :: Do Not Upload" not in metadata and "Classifier: License ::" not in metadata
    for name in ("LICENSE", "CITATION.cff"):
        assert f"License-File: {name}" in metadata.splitlines()
        assert f"{dist_info}/licenses/{name}" in wheel_names, name
    with zipfile.ZipFile(wheel) as zf:
        assert zf.read(f"{dist_info}/licenses/LICENSE") == (ROOT / "LICENSE").read_bytes()


def _installed_python(site: Path, cwd: Path, code: str, **env) -> dict:
    """Run ``code`` with the unpacked wheel first on sys.path (an installed copy, not the checkout);
    it prints one JSON object."""
    environ = {k: v for k, v in os.environ.items() if not k.startswith("COSIM_")}
    environ.update(PYTHONPATH=str(site), **env)
    result = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=environ, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


_WHERE = """
import json, brain, cosim, cosim.paths as p, plant_fmu.build as b, cosim.core.portmap as pm, cosim.core.protocols as pr
from brain import load_config
cfg = load_config("spinal")
print(json.dumps({"cosim": cosim.__file__, "brain": brain.__file__, "checkout": p.in_checkout(),
                  "models": str(p.models_dir()), "configs": str(cfg.path), "fmu_dir": str(b.MODELS_DIR),
                  "build_dir": str(b.BUILD_DIR), "portmap": str(pm.DEFAULT_PORT_MAP),
                  "protocol": str(pr.DEFAULT_PROTOCOL)}))
"""


def test_installed_copy_uses_its_own_data_and_the_user_cache(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    cache = tmp_path / "cache"
    where = _installed_python(site, tmp_path, _WHERE, COSIM_CACHE_DIR=str(cache))
    assert Path(where["cosim"]).is_relative_to(site) and Path(where["brain"]).is_relative_to(site)
    data = site / "cosim" / "models"
    assert where["checkout"] is False and where["models"] == str(data)
    assert where["configs"] == str(data / "configs" / "spinal.toml")
    assert where["portmap"] == str(data / "portmaps" / "arm6.toml")
    assert where["protocol"] == str(data / "protocols" / "paper.toml")
    assert where["fmu_dir"] == str(cache / "fmu") and where["build_dir"] == str(cache / "build")
    # without COSIM_CACHE_DIR: XDG_CACHE_HOME/cosim, never site-packages
    where = _installed_python(site, tmp_path, _WHERE, XDG_CACHE_HOME=str(tmp_path / "xdg"))
    assert where["fmu_dir"] == str(tmp_path / "xdg" / "cosim" / "fmu")


def test_models_dir_variables_reach_brain_and_the_fmu_build(tmp_path):
    """COSIM_MODELS_DIR moves the data (brain.config, port maps, protocols) and the built FMUs;
    COSIM_FMU_DIR moves the FMUs only."""
    models = tmp_path / "models"
    shutil.copytree(ROOT / "models", models, ignore=SKIP)
    where = _installed_python(ROOT, tmp_path, _WHERE, COSIM_MODELS_DIR=str(models))
    assert where["configs"] == str(models / "configs" / "spinal.toml")
    assert where["portmap"] == str(models / "portmaps" / "arm6.toml")
    assert where["protocol"] == str(models / "protocols" / "paper.toml")
    assert where["fmu_dir"] == str(models)
    where = _installed_python(ROOT, tmp_path, _WHERE, COSIM_FMU_DIR=str(tmp_path / "fmus"))
    assert where["fmu_dir"] == str(tmp_path / "fmus") and where["models"] == str(ROOT / "models")


def test_checkout_keeps_models_folder(tmp_path):
    """In the git checkout (editable install) everything stays in models/ and plant_fmu/build/."""
    where = _installed_python(ROOT, tmp_path, _WHERE)
    assert where["checkout"] is True and where["cosim"] == str(ROOT / "cosim" / "__init__.py")
    assert where["models"] == str(ROOT / "models") and where["fmu_dir"] == str(ROOT / "models")
    assert where["configs"] == str(ROOT / "models" / "configs" / "spinal.toml")
    assert where["build_dir"] == str(ROOT / "plant_fmu" / "build")
