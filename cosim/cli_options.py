"""The options and argument types that several ``cosim`` subcommands share (``run``, ``sweep``,
``paper``, ``linear``, ``calibrate``): the one definition of each, in a module of their own so that
the command (:mod:`cosim.cli`) and the subcommands defined elsewhere (:mod:`cosim.study.paper`,
:mod:`cosim.linear.cli`) import it without importing each other."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def count(text: str) -> int:
    """An integer >= 0 (argparse type; the message names the option through argparse)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def at_least_one(text: str) -> int:
    """An integer >= 1 (``--workers``)."""
    value = count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive(text: str) -> float:
    """A finite number > 0 (``export-brain --gain``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def phase_margin(text: str) -> float:
    """A disk phase margin in degrees, in (0, 90) (``cosim linear --target-phase-margin``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < value < 90:
        raise argparse.ArgumentTypeError(f"must lie in (0, 90) deg, got {text}")
    return value


def add_plant_protocol_options(cmd, hold_help: str = "override the center-out hold time (s)") -> None:
    """``--plant``, ``--port-map``, ``--protocol`` and the protocol overrides (run, sweep, paper)."""
    cmd.add_argument("--plant", default=None, help="plant FMU (default: models/arm6.fmu, built if stale)")
    cmd.add_argument("--port-map", default=None,
                     help="port map TOML (default: models/portmaps/<FMU name>.toml, else arm6.toml)")
    cmd.add_argument("--protocol", default=None, help="protocol TOML (default models/protocols/paper.toml)")
    cmd.add_argument("--train-targets", type=count, default=None,
                     help="override the number of training presentations")
    cmd.add_argument("--presentation-s", type=float, default=None,
                     help="override the training presentation length (s)")
    cmd.add_argument("--center-out-reps", type=count, default=None,
                     help="override the repetitions of each center-out target")
    cmd.add_argument("--hold-s", type=float, default=None, help=hold_help)
    add_plant_param_option(cmd)
    cmd.add_argument("--no-calibrate", action="store_true",
                     help="use the port map as it is: no automatic calibration of --plant (cosim calibrate)")
    cmd.add_argument("--plant-timeout", type=positive, default=None, metavar="S",
                     help="end a trial whose plant FMU does not return from a call within S seconds "
                          "(default: 10 s or 100x its slowest call, whichever is longer)")


def add_plant_param_option(cmd) -> None:
    """``--plant-param NAME=VALUE`` (repeatable): FMU parameters of the plant for this command."""
    cmd.add_argument("--plant-param", action="append", default=None, metavar="NAME=VALUE",
                     help="set a parameter of the plant FMU (repeatable), e.g. --plant-param m_fore=1.2; "
                          "checked against the FMU; it joins the port map's [parameters]")


def apply_plant_args(args, protocol=None, *, calibrate: bool = True) -> None:
    """Resolve ``--plant``, ``--port-map`` and ``--plant-param`` into ``args.port_map``: the
    parameters, checked against the FMU (one line naming a bad one), are written with the map as
    its ``[parameters]`` (``cosim.core.calibration.map_with_parameters``), so every process of the
    command (sweep workers included) opens the plant with them; then, unless ``calibrate`` is off,
    the calibrated map when the plant needs one (``cosim.core.calibration.auto_calibrated``, one
    line on stderr)."""
    from .core.calibration import auto_calibrated, map_with_parameters
    from .core.plant_parameters import parse_assignments

    params = parse_assignments(getattr(args, "plant_param", None))
    if params:
        if args.plant is not None and Path(args.plant).is_file():
            from .core.plant import resolve_fmu_path
            from .core.portmap import validate_plant

            # a file that is no FMU (not a zip, no modelDescription.xml): one line, before its parameters are read
            validate_plant(resolve_fmu_path(args.plant), args.port_map)
        args.port_map = str(map_with_parameters(args.plant, args.port_map, params))
    if calibrate and args.plant is not None and not getattr(args, "no_calibrate", False):
        quiet = getattr(args, "no_progress", False) or getattr(args, "quiet", False)
        args.port_map = auto_calibrated(args.plant, args.port_map, None, protocol,
                                        report=None if quiet else (lambda line: print(line, file=sys.stderr)))
