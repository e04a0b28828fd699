"""Run our plant FMUs under valgrind memcheck: ``python -m plant_fmu.memcheck``.

By default it checks one variant of each muscle model (``MEMCHECK_VARIANTS``: arm6 and arm26;
arm6_alt is arm6's code with other start values); ``--fmu`` checks one FMU file instead. For each
it builds the FMU if needed, compiles ``plant_fmu/driver/fmu_driver.c`` against the FMU's own
``sources/`` (so the driver's value references match the binary), and runs it under
``valgrind --leak-check=full --error-exitcode=1``: 1,000 steps of one instance, then 2,000
instantiate/free cycles. Exits non-zero with a message on any memcheck error or definite leak.
``--no-valgrind`` runs the driver natively (a quick functional check).
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from plant_fmu import variables
from plant_fmu.build import BUILD_DIR, CFLAGS, DRIVER_DIR, BuildError, ensure_fmu, fmi_header_dir, variant_fmu_path

DRIVER_SOURCE = DRIVER_DIR / "fmu_driver.c"
#: The first variant of each muscle model: together they run every line of C.
MEMCHECK_VARIANTS = tuple(dict.fromkeys(
    next(name for name, v in variables.VARIANTS.items() if v.muscle_model == model)
    for model in variables.MUSCLE_MODELS))


class MemcheckError(RuntimeError):
    """valgrind found errors or leaks, or the driver failed."""


def prepare(fmu_path: Path | None, work: Path) -> tuple[Path, Path]:
    """Extract the FMU's library and sources into ``work`` and compile the driver there."""
    fmu_path = ensure_fmu(fmu_path)
    with zipfile.ZipFile(fmu_path) as zf:
        zf.extractall(work)
    libraries = sorted((work / "binaries").glob("*/*.so"))
    if not libraries:
        raise MemcheckError(f"{fmu_path} holds no binaries/*/*.so")
    gcc = shutil.which("gcc")
    if gcc is None:
        raise BuildError("gcc was not found on PATH")
    driver = work / "fmu_driver"
    flags = [f for f in CFLAGS if f not in ("-fPIC", "-fvisibility=hidden")]
    command = [gcc, *flags, "-g", "-I", str(work / "sources"), "-I", str(fmi_header_dir()), str(DRIVER_SOURCE),
               "-o", str(driver), "-ldl", "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise BuildError("compiling the driver failed:\n" + " ".join(command) + "\n" + result.stderr)
    return driver, libraries[0]


def run(fmu_path: Path | None = None, steps: int = 1000, cycles: int = 2000, use_valgrind: bool = True) -> str:
    """Run the driver (under valgrind unless told otherwise) and return its report; raise
    :class:`MemcheckError` when it fails, valgrind reports errors, or memory is definitely lost."""
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="memcheck-", dir=BUILD_DIR))
    try:
        driver, library = prepare(fmu_path, work)
        command = [str(driver), str(library), str(steps), str(cycles)]
        if use_valgrind:
            valgrind = shutil.which("valgrind")
            if valgrind is None:
                raise MemcheckError("valgrind was not found on PATH (apt-get install valgrind)")
            command = [valgrind, "--tool=memcheck", "--leak-check=full", "--errors-for-leak-kinds=definite",
                       "--error-exitcode=1", *command]
        result = subprocess.run(command, capture_output=True, text=True)
        report = result.stdout + result.stderr
        if result.returncode != 0:
            raise MemcheckError(f"{' '.join(command)} exited with {result.returncode}:\n{report}")
        if use_valgrind:
            summary = re.search(r"ERROR SUMMARY: (\d+) errors", report)
            lost = re.search(r"definitely lost: ([\d,]+) bytes", report)
            if summary is None or int(summary.group(1)) != 0:
                raise MemcheckError(f"valgrind reported errors:\n{report}")
            if lost is not None and int(lost.group(1).replace(",", "")) != 0:
                raise MemcheckError(f"valgrind found definite leaks:\n{report}")
        return report
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m plant_fmu.memcheck", description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path, default=None,
                        help=f"FMU to check (default: models/<variant>.fmu for {', '.join(MEMCHECK_VARIANTS)})")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--cycles", type=int, default=2000)
    parser.add_argument("--no-valgrind", action="store_true", help="run the driver natively")
    args = parser.parse_args(argv)
    paths = [args.fmu] if args.fmu is not None else [variant_fmu_path(name) for name in MEMCHECK_VARIANTS]
    for path in paths:
        try:
            report = run(path, args.steps, args.cycles, use_valgrind=not args.no_valgrind)
        except (MemcheckError, BuildError) as error:
            print(f"memcheck FAILED for {path}: {error}", file=sys.stderr)
            return 1
        lines = [line for line in report.splitlines()
                 if "fmu_driver:" in line or "ERROR SUMMARY" in line or "definitely lost" in line
                 or "All heap blocks were freed" in line]
        print(f"{path}:")
        print("\n".join(lines))
        print("memcheck passed" + ("" if args.no_valgrind else ": 0 errors, 0 definite leaks"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
