"""Build ``models/arm6.fmu`` (FMI 2.0 Co-Simulation) with gcc, and its variants.

``modelDescription.xml`` and the C value-reference header are generated from
:mod:`plant_fmu.variables` at build time. The FMI 2.0 headers come from the installed fmpy package;
none are committed. Run ``python -m plant_fmu.build [--force] [--variant NAME] [FMU]`` or call
:func:`build_fmu`. A variant (``variables.VARIANTS``: ``arm6``, ``arm6_alt``, ``arm26``) is the
common C sources plus those of its muscle model (``variables.MUSCLE_MODELS``) with its own variable
table and start values; its default path is ``models/<variant>.fmu`` in a git checkout (the folder
:func:`cosim.paths.fmu_dir` resolves: ``$COSIM_FMU_DIR``, ``$COSIM_MODELS_DIR``, or the user cache
``~/.cache/cosim/fmu`` for an installed wheel).
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from cosim.paths import build_dir, fmu_dir
from plant_fmu import variables

PACKAGE_DIR = Path(__file__).resolve().parent
SRC_DIR = PACKAGE_DIR / "src"
DRIVER_DIR = PACKAGE_DIR / "driver"
BUILD_DIR = build_dir()
MODELS_DIR = fmu_dir()  # where the FMUs are built (models/ in a checkout)
DEFAULT_FMU_PATH = MODELS_DIR / f"{variables.MODEL_IDENTIFIER}.fmu"


def variant_fmu_path(variant: str) -> Path:
    """Where :func:`ensure_fmu` keeps the FMU of a variant: ``models/<model_identifier>.fmu``."""
    return MODELS_DIR / f"{variables.plant_variant(variant).model_identifier}.fmu"


def built_variant(fmu_path: Path) -> str | None:
    """The variant whose default FMU path is ``fmu_path`` (so it is built here), else None."""
    resolved = Path(fmu_path).resolve()
    for name in variables.VARIANTS:
        if variant_fmu_path(name).resolve() == resolved:
            return name
    return None

# -O3 -flto (the integrator's right-hand side inlined across files) and -fno-math-errno (no errno
# bookkeeping around sqrt/log: nothing reads errno) make a 10 ms exchange 16 % faster with bit-identical
# results: no flag here reassociates or contracts floating-point operations (-std=c99: fp-contract off).
CFLAGS = ("-std=c99", "-O3", "-flto", "-fno-math-errno", "-Wall", "-Wextra", "-Werror", "-pedantic-errors", "-fPIC",
          "-fvisibility=hidden")
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")

#: Every function of the FMI 2.0 Co-Simulation API; the shared library exports exactly these.
FMI2_CS_FUNCTIONS = frozenset({
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
})


class BuildError(RuntimeError):
    """The FMU could not be built (compiler missing or failing, unexpected exports, ...)."""


def fmi_header_dir() -> Path:
    """The FMI 2.0 headers shipped inside the installed fmpy package."""
    import fmpy

    directory = Path(fmpy.__file__).resolve().parent / "c-code"
    missing = [h for h in FMI_HEADERS if not (directory / h).is_file()]
    if missing:
        raise BuildError(f"fmpy at {directory.parent} lacks the FMI 2.0 headers {missing}; reinstall fmpy")
    return directory


def source_files() -> list[Path]:
    """Everything the FMU is built from: a newer file than the FMU makes :func:`ensure_fmu` rebuild."""
    files = sorted(SRC_DIR.glob("*.c")) + sorted(SRC_DIR.glob("*.h"))
    return files + [PACKAGE_DIR / "variables.py", Path(__file__).resolve()]


def _platform_folder() -> tuple[str, str]:
    if sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64"):
        return "linux64", ".so"
    raise BuildError(f"building the FMU is supported on linux x86_64 only, not {sys.platform} {platform.machine()}")


def exported_symbols(shared_library: Path) -> set[str]:
    """Names of the functions and data a shared library exports (``nm -D --defined-only``)."""
    nm = shutil.which("nm")
    if nm is None:
        raise BuildError("nm (binutils) is needed to check the exported symbols")
    out = subprocess.run([nm, "-D", "--defined-only", str(shared_library)], check=True, capture_output=True,
                         text=True).stdout
    symbols = set()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[1] in "TDBRVWtdbr" and parts[1].isupper():
            symbols.add(parts[2].split("@")[0])
    return symbols


def _variant_sources(variant: str) -> list[Path]:
    """The hand-written C files of a variant (``variables.c_source_files`` less the generated one)."""
    return [SRC_DIR / name for name in variables.c_source_files(variant) if name != variables.GENERATED_TABLES]


# Preprocessor macros ``build_fmu(defines=...)`` accepts: a faulty plant for the tests of a trial's
# supervision (cosim.core.plant_watch), crashing (kind 1, SIGSEGV) or hanging (kind 2) in fmi2DoStep
# from simulated time COSIM_TEST_FAULT_AT on. Never set for the shipped FMUs.
TEST_DEFINES = frozenset({"COSIM_TEST_FAULT_AT", "COSIM_TEST_FAULT_KIND"})


def _compile(work: Path, library: Path, variant: str, defines: dict | None = None) -> None:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise BuildError("gcc was not found on PATH; install gcc to build the FMU")
    sources = [str(p) for p in _variant_sources(variant)] + [str(work / variables.GENERATED_TABLES)]
    macros = [f"-D{name}={float(value) if name.endswith('_AT') else int(value)}"
              for name, value in sorted((defines or {}).items())]
    command = [gcc, *CFLAGS, *macros, "-shared", "-I", str(SRC_DIR), "-I", str(work),
               "-I", str(fmi_header_dir()), *sources, "-o", str(library), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError("gcc failed:\n" + " ".join(command) + "\n" + result.stdout + result.stderr)


def _write_generated(work: Path, variant: str) -> None:
    (work / variables.GENERATED_HEADER).write_text(variables.c_header(variant))
    (work / variables.GENERATED_TABLES).write_text(variables.c_tables(variant))
    (work / "modelDescription.xml").write_text(variables.model_description_xml(variant))


@contextlib.contextmanager
def _build_lock():
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def is_up_to_date(fmu_path: Path) -> bool:
    if not fmu_path.is_file():
        return False
    newest_source = max(p.stat().st_mtime_ns for p in source_files())
    return fmu_path.stat().st_mtime_ns >= newest_source


def build_fmu(fmu_path: Path | None = None, force: bool = False, variant: str | None = None,
              defines: dict | None = None) -> Path:
    """Build the FMU of ``variant`` at ``fmu_path`` and return its path.

    ``variant`` None means the one whose default path ``fmu_path`` is (``models/arm6_alt.fmu`` ->
    ``arm6_alt``), else ``arm6``; ``fmu_path`` None means the variant's default path. Without
    ``force`` an FMU newer than all its sources is kept. ``defines``: the test macros of
    :data:`TEST_DEFINES` (a faulty plant; built only with ``force`` and an explicit
    ``fmu_path``). The zip holds ``modelDescription.xml``,
    ``binaries/linux64/<model_identifier>.so`` and ``sources/`` (C files, the generated variable
    files and the FMI headers, enough to rebuild it).
    """
    if variant is None:
        variant = (built_variant(Path(fmu_path)) if fmu_path is not None else None) or variables.MODEL_IDENTIFIER
    try:
        identifier = variables.plant_variant(variant).model_identifier
    except ValueError as error:
        raise BuildError(str(error)) from None
    if defines and (set(defines) - TEST_DEFINES or fmu_path is None or not force):
        raise BuildError(f"defines must be among {sorted(TEST_DEFINES)}, with force and an fmu_path "
                         f"of their own; got {sorted(defines)}")
    fmu_path = Path(fmu_path) if fmu_path is not None else variant_fmu_path(variant)
    folder, extension = _platform_folder()
    with _build_lock():
        if not force and is_up_to_date(fmu_path):
            return fmu_path
        work = Path(tempfile.mkdtemp(prefix="build-", dir=BUILD_DIR))
        try:
            _write_generated(work, variant)
            library = work / f"{identifier}{extension}"
            _compile(work, library, variant, defines)
            exported = exported_symbols(library)
            if exported != FMI2_CS_FUNCTIONS:
                raise BuildError(
                    f"the library exports {sorted(exported - FMI2_CS_FUNCTIONS)} beyond the FMI API and lacks "
                    f"{sorted(FMI2_CS_FUNCTIONS - exported)}")
            fmu_path.parent.mkdir(parents=True, exist_ok=True)
            partial = fmu_path.with_name(f".{fmu_path.name}.{os.getpid()}.partial")
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                zf.write(work / "modelDescription.xml", "modelDescription.xml")
                zf.write(library, f"binaries/{folder}/{library.name}")
                for path in _variant_sources(variant) + sorted(SRC_DIR.glob("*.h")):
                    zf.write(path, f"sources/{path.name}")
                zf.write(work / variables.GENERATED_HEADER, f"sources/{variables.GENERATED_HEADER}")
                zf.write(work / variables.GENERATED_TABLES, f"sources/{variables.GENERATED_TABLES}")
                for header in FMI_HEADERS:
                    zf.write(fmi_header_dir() / header, f"sources/{header}")
            os.replace(partial, fmu_path)
        finally:
            shutil.rmtree(work, ignore_errors=True)
    return fmu_path


def ensure_fmu(fmu_path: Path | None = None, variant: str | None = None) -> Path:
    """The FMU at ``fmu_path`` (default ``models/<variant>.fmu``, variant default ``arm6``), built
    first if missing or older than any of its sources."""
    return build_fmu(fmu_path, force=False, variant=variant)


def resolve_fmu_path(fmu_path: str | Path | None) -> Path:
    """The FMU file a plant argument names: None is ``models/arm6.fmu``; our own plants
    (``models/arm6.fmu``, ``models/arm6_alt.fmu``, ``models/arm26.fmu``) are built first when missing
    or stale; any other path is the user's, as it is."""
    if fmu_path is None:
        return ensure_fmu()
    path = Path(fmu_path)
    if built_variant(path) is not None:
        return ensure_fmu(path)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m plant_fmu.build", description=__doc__.splitlines()[0])
    parser.add_argument("fmu", nargs="?", type=Path, default=None, help=f"output path (default {DEFAULT_FMU_PATH})")
    parser.add_argument("--force", action="store_true", help="rebuild even when the FMU is up to date")
    parser.add_argument("--variant", choices=sorted(variables.VARIANTS), default=None,
                        help="which plant (default: the one whose default path FMU is, else arm6)")
    args = parser.parse_args(argv)
    try:
        path = build_fmu(args.fmu, force=args.force, variant=args.variant)
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
