"""The options and argument types that several ``cosim`` subcommands share (``run``, ``sweep``,
``paper``, ``linear``, ``calibrate``): the one definition of each, in a module of their own so that
the command (:mod:`cosim.cli`) and the subcommands defined elsewhere (:mod:`cosim.study.paper`,
:mod:`cosim.linear.cli`) import it without importing each other."""
from __future__ import annotations

import argparse
import sys

PROTOCOL_OPTIONS = {"train_targets": "training_targets", "presentation_s": "training_presentation_s",
                    "center_out_reps": "center_out_repetitions", "hold_s": "center_out_hold_s"}
"""The protocol overrides of :func:`add_plant_protocol_options` (and of ``cosim.run``'s keyword
arguments of the same names): option -> ``Protocol`` field."""


def protocol_overrides(**options) -> dict:
    """The ``Protocol`` fields set by the :data:`PROTOCOL_OPTIONS` among ``options`` that are not None."""
    return {PROTOCOL_OPTIONS[name]: value for name, value in options.items() if value is not None}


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


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def positive(text: str) -> float:
    """A finite number > 0 (``export-brain --gain``)."""
    value = _number(text)
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def phase_margin(text: str) -> float:
    """A disk phase margin in degrees, in (0, 90) (``cosim linear --target-phase-margin``)."""
    value = _number(text)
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
    """Resolve ``--plant``, ``--port-map`` and ``--plant-param`` into ``args.port_map``
    (``cosim.core.trial_setup.plant_port_map``: the parameters checked against the FMU, one line
    naming a bad one, and written with the map as its ``[parameters]``; then, unless ``calibrate``
    or ``--no-calibrate`` says no, the calibrated map when the plant needs one, one line on stderr):
    for the commands that take a plant but run no trial of their own (``cosim linear``,
    ``calibrate``, ``paper``'s direction fields)."""
    from .core.plant_parameters import parse_assignments
    from .core.trial_setup import plant_port_map

    quiet = getattr(args, "no_progress", False) or getattr(args, "quiet", False)
    args.port_map = plant_port_map(
        args.plant, args.port_map, parse_assignments(getattr(args, "plant_param", None)), protocol,
        calibrate=calibrate and not getattr(args, "no_calibrate", False),
        report=None if quiet else (lambda line: print(line, file=sys.stderr)))
