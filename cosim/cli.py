"""The ``cosim`` command: one entry point with subcommands.

    cosim run [--config NAME|PATH] [--seed N] [--out DIR] [--plant FMU]   the main job
    cosim sweep --configs A,B --seeds 1-10 [--workers 2] [--scheduler ADDR] seeds x configs
    cosim paper [--configs 1,2,3,4,5] [--seeds 20] [--scheduler ADDR] [--out DIR]  the study
    cosim validate-plant FMU [--port-map TOML]                            check a plant
    cosim linear [--config NAME] [--pose Q1 Q2] [--target-phase-margin DEG] loop gain, margins
    cosim calibrate --plant FMU [--port-map TOML] [--out TOML] [--plant-param NAME=VALUE]  interface terms
    cosim tune SPACE.toml --out DIR [--budget N] [--algorithm ga+pso|ga|pso|cmaes] [--resume]  parameter search
    cosim animate RESULTS [--from S] [--to S] [--speed X] [--fps N] [--out FILE.mp4|.gif]  arm animation
    cosim info --config NAME [--json]                                     network summary
    cosim build-fmu [--force] [--out FMU]                                 build the plant FMU
    cosim demo [--out DIR]                                                open-loop plant demo
    cosim export-brain --config NAME --seed N [--out FILE.fmu] [--ssp DIR]   the brain as an FMU

Errors a user can cause (bad configuration, missing FMU, malformed protocol) are reported in
one line on stderr with exit status 2, without a traceback.
"""
from __future__ import annotations

import argparse
import atexit
import json
import os
import sys
import threading
from pathlib import Path

from .cli_options import (
    PROTOCOL_OPTIONS,
    add_plant_param_option,
    add_plant_protocol_options,
    apply_plant_args,
    at_least_one,
    count,
    positive,
    protocol_overrides,
)


def _cmd_build_fmu(args) -> int:
    from plant_fmu.build import build_fmu

    path = build_fmu(Path(args.out) if args.out else None, force=args.force, variant=args.variant)
    print(path)
    return 0


def _cmd_demo(args) -> int:
    from .core.checkpoint import check_folder_path
    from .views.demo import run_open_loop_demo

    out = check_folder_path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(run_open_loop_demo(out))
    return 0


def _cmd_export_brain(args) -> int:
    from .fmi_export.exporter import ExportError, export_brain, write_ssp

    out = Path(args.out) if args.out else None
    if args.target is not None and args.ssp is None:
        raise ExportError("--target sets the S_P pattern of the SSP system: give --ssp too")
    for path in (out, Path(args.ssp) if args.ssp else None):
        if path is not None and path.exists() and not args.overwrite:
            raise FileExistsError(f"{path} exists; use --overwrite to replace it")
    fmu = export_brain(args.config, args.seed, out, gain=args.gain, overwrite=args.overwrite)
    print(fmu)
    if args.ssp:
        print(write_ssp(args.ssp, fmu, plant_fmu=args.plant, port_map=args.port_map, target_xy=args.target,
                        overwrite=args.overwrite))
    return 0


def _cmd_info(args) -> int:
    from brain import load_config
    from brain.summary import format_summary, network_summary

    from .core.jit_cache import COMPILE_S, cache_report

    summary = network_summary(load_config(args.config))
    cache = cache_report()
    if args.json:
        print(json.dumps({**summary, "compiled_cache": cache}, indent=2))
        return 0
    print(format_summary(summary))
    if cache["warm"]:
        print(f"compiled kernels: cached in {cache['folder']} (a trial loads them)")
    elif cache["warm"] is None:
        print(f"compiled kernels: cache in {cache['folder']}; this numba's cache index is not one cosim can read, "
              "so whether it is warm is unknown")
    else:
        print(f"compiled kernels: not cached for this machine and these sources in {cache['folder']} "
              f"({len(cache['missing'])} missing); the next trial compiles them first, about {COMPILE_S} s")
    return 0


def _protocol_from_args(args):
    from .core.protocols import load_protocol

    return load_protocol(args.protocol, **protocol_overrides(**{name: getattr(args, name)
                                                                 for name in PROTOCOL_OPTIONS}))


def _cmd_calibrate(args) -> int:
    from .core.calibration import calibrate_to_file, report_lines

    if args.out is not None and Path(args.out).exists() and not args.overwrite:
        raise FileExistsError(f"{args.out} exists; use --overwrite to replace it")
    protocol = _protocol_from_args(args)
    apply_plant_args(args, protocol, calibrate=False)
    path, calibration = calibrate_to_file(args.plant, args.port_map, None, protocol, out=args.out,
                                          use_cache=not args.no_cache)
    if calibration is None:
        print(f"read from the cache: {path}")
    else:
        print("\n".join(report_lines(calibration)))
        print(f"calibrated port map: {path}")
    return 0


_LOCKED_FOLDERS = {"run": "results folder", "sweep": "sweep folder", "paper": "paper study folder",
                   "tune": "tune folder"}


def _folder_in_use(command: str | None, argv: list[str]) -> str | None:
    """The refusal of a ``--out`` another live process writes (``cosim.core.folder_lock``), read
    from ``argv`` as typed, or None."""
    if command not in _LOCKED_FOLDERS:
        return None
    out = None
    for i, word in enumerate(argv):
        if word == "--out" and i + 1 < len(argv):
            out = argv[i + 1]
        elif word.startswith("--out="):
            out = word.split("=", 1)[1]
    if not out:
        return None
    from .core.folder_lock import FolderLockedError, refuse_if_locked

    try:
        refuse_if_locked(out, _LOCKED_FOLDERS[command])
    except FolderLockedError as error:
        return str(error)
    except OSError:
        return None     # the command's own checks name what is wrong with the path
    return None


def _cmd_run(args) -> int:
    """``cosim run``: :func:`cosim.run` of the options, or :func:`cosim.run_spec` of ``--spec``."""
    from . import api

    if args.spec is not None:
        result = api.run_spec(_rerun_spec(args), out=args.out, overwrite=args.overwrite, resume=args.resume)
    else:
        from .core.plant_parameters import parse_assignments

        result = api.run(args.config, args.seed, out=args.out, plant=args.plant, port_map=args.port_map,
                         plant_params=parse_assignments(args.plant_param), gain=args.gain,
                         gain_margin_target=args.gain_margin_target, protocol=args.protocol,
                         train_targets=args.train_targets, presentation_s=args.presentation_s,
                         center_out_reps=args.center_out_reps, hold_s=args.hold_s, ablate=args.ablate or (),
                         animate=args.animate, progress=not args.no_progress, calibrate=not args.no_calibrate,
                         plant_timeout=args.plant_timeout, overwrite=args.overwrite, resume=args.resume)
    summary = result.summary
    keys = ("config", "seed", "learned", "error_last4_m", "failed_reaches",
            "center_out_error_cm", "simulated_s", "wall_s")
    print(json.dumps({**{k: summary.get(k) for k in keys},
                      "gain": summary["gain"]["multiplier"]}, indent=2))
    return 0


#: What may be given beside ``cosim run --spec``: where the rerun goes, and whether it draws a bar.
_BESIDE_SPEC = {"spec", "out", "resume", "overwrite", "no_progress"}


def _rerun_spec(args):
    """The spec of ``cosim run --spec FILE`` (its paths resolved: it reruns from any folder), with a
    progress bar unless ``--no-progress``, as any ``cosim run``; any other option typed beside it
    must agree with the spec, else a one-line error naming the first that does not."""
    from .core.trial_spec import SpecError, TrialSpec

    spec = TrialSpec.from_file(args.spec, paths="resolved")
    typed = _typed_options("run", args.argv)
    for dest, value in typed.items():
        if dest in _BESIDE_SPEC:
            continue
        agrees, held = _agrees_with_spec(spec, dest, value)
        if not agrees:
            option = "--" + dest.replace("_", "-")
            words = value if isinstance(value, list) else [] if value is True else [value]
            shown = "".join(f" {word}" for word in words)
            raise SpecError(f"{option}{shown} conflicts with the spec in {args.spec} ({held}); leave it out "
                            "(beside --spec only --out, --resume, --overwrite and --no-progress), or run "
                            "without --spec")
    return spec.replace(progress=not args.no_progress)


def _typed_options(command: str, argv: list[str]) -> dict:
    """The options of ``cosim COMMAND`` that ``argv`` gives (not their defaults), by dest."""
    parser = build_parser(command)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    for action in sub._actions:
        if action.dest != "help":
            action.default = argparse.SUPPRESS
    sub.set_defaults(func=argparse.SUPPRESS)
    typed = vars(parser.parse_args(argv))
    typed.pop("command", None)
    typed.pop("func", None)
    return typed


def _agrees_with_spec(spec, dest: str, value) -> tuple[bool, str]:
    """Whether the option ``dest`` given as ``value`` says what ``spec`` holds; and what it holds."""
    from .core.plant_parameters import parse_assignments
    from .linear.gain import parse_gain

    def same_file(given, held):
        return held is not None and Path(given).absolute() == Path(held).absolute()

    if dest == "config":
        if str(value).endswith(".toml"):
            same = same_file(value, spec.config)
        else:               # a name, a number or NAME@VARIANT: "3" is "static"
            from brain import load_config

            try:
                same = load_config(str(value)).name == load_config(spec.config).name
            except ValueError:
                same = False
        return same, f"config {spec.config}"
    if dest == "seed":
        return value == spec.seed, f"seed {spec.seed}"
    if dest in ("plant", "port_map", "protocol"):
        return same_file(value, getattr(spec, dest)), f"{dest} {getattr(spec, dest)}"
    if dest in PROTOCOL_OPTIONS:
        field = PROTOCOL_OPTIONS[dest]
        held = dict(spec.protocol_overrides).get(field)
        return held is not None and float(held) == float(value), f"{field} {held}"
    if dest == "plant_param":
        given = {k: str(v) for k, v in parse_assignments(value).items()}
        return given == {k: str(v) for k, v in spec.plant_params}, f"plant_params {dict(spec.plant_params)}"
    if dest == "ablate":
        return sorted(set(value)) == list(spec.ablate), f"ablate {list(spec.ablate)}"
    if dest == "gain":
        gain = parse_gain(value)
        chosen = (spec.gain_choice or {}).get("mode") == "auto"
        held = f"gain {spec.gain:g}" + (" chosen by --gain auto" if chosen else "")
        return (chosen if gain == "auto" else (not chosen and gain == spec.gain)), held
    if dest == "gain_margin_target":
        held = (spec.gain_choice or {}).get("margin_deg")
        return held is not None and float(held) == float(value), f"gain margin target {held}"
    if dest == "no_calibrate":
        return not spec.calibrate, f"calibrate {str(spec.calibrate).lower()}"
    if dest == "plant_timeout":
        return spec.plant_timeout == value, f"plant_timeout {spec.plant_timeout}"
    if dest == "animate":
        return spec.animate, f"animate {str(spec.animate).lower()}"
    return False, "an option the spec does not hold"


def _cmd_sweep(args) -> int:
    """``cosim sweep``: :func:`cosim.sweep` of the options; the seed table to stdout and seeds.md."""
    from . import api
    from .core.checkpoint import check_folder_path
    from .core.plant_parameters import parse_assignments
    from .study.sweep import seed_table

    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    if not configs:
        from brain import ConfigError

        raise ConfigError(f"--configs {args.configs!r} names no configuration; give names or numbers, "
                          "e.g. --configs spinal,2")
    check_folder_path(args.out)
    result = api.sweep(configs, args.seeds, out=args.out, plant=args.plant, port_map=args.port_map,
                       plant_params=parse_assignments(args.plant_param), gain=args.gain,
                       gain_margin_target=args.gain_margin_target, protocol=args.protocol,
                       train_targets=args.train_targets, presentation_s=args.presentation_s,
                       center_out_reps=args.center_out_reps, hold_s=args.hold_s, ablate=args.ablate or (),
                       figures=not args.no_figures, keep_run_files=not args.no_run_files,
                       progress=not args.no_progress, calibrate=not args.no_calibrate,
                       plant_timeout=args.plant_timeout, workers=args.workers, scheduler=args.scheduler)
    table = seed_table([r.summary for r in result.results])
    Path(args.out, "seeds.md").write_text(table + "\n")
    print(table)
    return 0


def _add_protocol_options(cmd) -> None:
    add_plant_protocol_options(cmd)
    cmd.add_argument("--ablate", action="append",
                     choices=["act", "noise", "dh", "ic", "ia_ib", "agonist_antagonist"],
                     help="remove an element of the model (repeatable)")
    cmd.add_argument("--no-progress", action="store_true", help="no progress bar")
    from .linear.gain import add_gain_arguments

    add_gain_arguments(cmd, "every trial")


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit status 2), pointing at
    ``--help`` instead of printing the whole usage text."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


#: The subcommands, in the order of ``cosim --help``.
COMMANDS = ("run", "sweep", "paper", "linear", "calibrate", "tune", "animate", "validate-plant", "info", "build-fmu",
            "export-brain", "demo")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``cosim`` argument parser with every subcommand, or with ``command`` only (what
    :func:`main` parses a subcommand's arguments with: the other subcommands' parsers import their
    modules, ``animate`` matplotlib, ``paper`` the study, which ``cosim run`` does not need)."""
    if command is not None and command not in COMMANDS:
        raise ValueError(f"unknown subcommand {command!r}; known: {COMMANDS}")
    parser = OneLineParser(prog="cosim", description=(
        "Co-simulation of a planar arm FMU and the self-configuring neural feedback loop of "
        "Verduzco-Flores & De Schutter (2022)."))
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        if command in (None, name):
            _SUBPARSERS[name](sub)
    return parser


def _add_config_option(parser, seed_help: str | None = None) -> None:
    """``--config`` (and ``--seed`` with ``seed_help``, when the command takes one)."""
    parser.add_argument("--config", default="spinal",
                        help="spinal|cortical|static|synergistic|mixed, 1-5, NAME@as-run, or a TOML path")
    if seed_help:
        parser.add_argument("--seed", type=count, default=1, help=seed_help)


def _add_run_parser(sub) -> None:
    run = sub.add_parser("run", help="train the arm to reach, then center-out (the main job)")
    _add_config_option(run, seed_help="seed of everything random: initial weights, noise, targets (default 1)")
    run.add_argument("--out", default=None, help="results folder (default results/CONFIG_seedN)")
    run.add_argument("--spec", default=None, metavar="SUMMARY.json",
                     help="rerun the trial a summary.json (or a results folder) records, exactly: its "
                          "spec sets every option but --out, --resume, --overwrite and --no-progress")
    resume = run.add_mutually_exclusive_group()
    resume.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint (same arguments "
                             "as the run that was stopped); the result equals an uninterrupted run")
    resume.add_argument("--overwrite", action="store_true",
                        help="empty --out first if it already holds a run (without --resume or "
                             "--overwrite such a folder is refused)")
    run.add_argument("--animate", action="store_true",
                     help="also write two clips: the first training presentations and the last "
                          "center-out round")
    _add_protocol_options(run)
    run.set_defaults(func=_cmd_run)


def _add_sweep_parser(sub) -> None:
    sweep = sub.add_parser("sweep", help="configurations x seeds as independent trials on Dask")
    sweep.add_argument("--configs", default="spinal", help="comma-separated configuration names")
    sweep.add_argument("--seeds", default="1-10", help="'1-10', '1,3,5', or N for seeds 1..N")
    sweep.add_argument("--out", default="results/sweep",
                       help="folder of the trial folders and seeds.md (default results/sweep)")
    sweep.add_argument("--workers", type=at_least_one, default=2,
                       help="local worker processes (>= 1; default 2)")
    sweep.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    sweep.add_argument("--no-run-files", action="store_true",
                       help="delete each trial's run.h5 after its summary and figures")
    sweep.add_argument("--no-figures", action="store_true", help="draw no figures per trial")
    _add_protocol_options(sweep)
    sweep.set_defaults(func=_cmd_sweep)


def _add_paper_parser(sub) -> None:
    from .study.paper import add_paper_parser

    add_paper_parser(sub)


def _add_linear_parser(sub) -> None:
    from .linear import add_linear_parser

    add_linear_parser(sub)


def _add_calibrate_parser(sub) -> None:
    cal = sub.add_parser("calibrate", help="compute a plant's interface terms (afferent maps) against the "
                                           "brain's reference plant; write a calibrated port map")
    cal.add_argument("--plant", required=True, help="plant FMU")
    cal.add_argument("--port-map", default=None,
                     help="port map TOML (default: models/portmaps/<FMU name>.toml, else arm6.toml)")
    cal.add_argument("--out", default=None,
                     help="calibrated port map to write (default: the user cache, where cosim run finds it)")
    cal.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    cal.add_argument("--no-cache", action="store_true", help="compute even when the cache holds this case")
    cal.add_argument("--protocol", default=None, help="protocol TOML whose workspace is measured")
    add_plant_param_option(cal)
    cal.set_defaults(func=_cmd_calibrate, train_targets=None, presentation_s=None, center_out_reps=None,
                     hold_s=None)


def _cmd_tune(args) -> int:
    from .core.checkpoint import check_folder_path
    from .study.tune import load_space, run_tune

    check_folder_path(args.out)
    space = load_space(args.space)
    result = run_tune(space, args.out, budget=args.budget, algorithm=args.algorithm, seed=args.seed,
                      workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                      progress=not args.no_progress, overwrite=args.overwrite)
    print(json.dumps({"best_cm": round(100 * result.best["score"], 4), "parameters": result.best["values"],
                      "evaluations": len(result.evaluations), "run_now": result.ran,
                      "from_journal": result.reused, "best_toml": str(Path(args.out) / "best.toml"),
                      "wall_s": round(result.wall_s, 1)}, indent=2))
    return 0


def _add_tune_parser(sub) -> None:
    from .study.tune import ALGORITHMS

    tune = sub.add_parser("tune", help="the paper's parameter search (GA, then PSO) over a space file, on Dask, "
                                       "resumable")
    tune.add_argument("space", help="space TOML: configuration, [objective], [[parameter]] (docs/tune.md)")
    tune.add_argument("--out", required=True, help="folder of the journal and the results")
    tune.add_argument("--budget", type=at_least_one, default=200, help="evaluations at most (default 200)")
    tune.add_argument("--algorithm", choices=ALGORITHMS, default="ga+pso",
                      help="ga+pso (the paper's, default), ga, pso or cmaes (pymoo)")
    tune.add_argument("--seed", type=count, default=1, help="seed of the search (default 1)")
    where = tune.add_mutually_exclusive_group()
    where.add_argument("--workers", type=at_least_one, default=2, help="local worker processes (default 2)")
    where.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    again = tune.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue the search in --out from its journal (same arguments)")
    again.add_argument("--overwrite", action="store_true", help="start anew in an --out that holds a search")
    tune.add_argument("--no-progress", action="store_true", help="no progress bar")
    tune.set_defaults(func=_cmd_tune)


def _add_animate_parser(sub) -> None:
    from .views.animate import add_animate_parser

    add_animate_parser(sub)


def _add_validate_parser(sub) -> None:
    from .core.portmap import add_validate_arguments, main_validate

    validate = sub.add_parser("validate-plant", help="check a plant FMU against its port map")
    add_validate_arguments(validate)
    validate.set_defaults(func=main_validate)


def _add_info_parser(sub) -> None:
    info = sub.add_parser("info", help="summary of a configuration's network")
    _add_config_option(info)
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.set_defaults(func=_cmd_info)


def _add_build_parser(sub) -> None:
    build = sub.add_parser("build-fmu", help="build the plant FMU with gcc")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.add_argument("--out", default=None, help="FMU path (default models/arm6.fmu)")
    from plant_fmu.variables import VARIANTS

    build.add_argument("--variant", default=None, choices=sorted(VARIANTS),
                       help="which plant to build (default arm6)")
    build.set_defaults(func=_cmd_build_fmu)


def _add_export_parser(sub) -> None:
    export = sub.add_parser("export-brain", help="the brain as an FMI 2.0 Co-Simulation FMU (pythonfmu)")
    _add_config_option(export, seed_help="seed of everything random in the network (default 1)")
    export.add_argument("--out", default=None, help="FMU file (default brain_CONFIG_seedN.fmu)")
    export.add_argument("--gain", type=positive, default=1.0,
                        help="slope multiplier k of M and S_A (default 1: the configuration's own)")
    export.add_argument("--ssp", default=None,
                        help="also write an SSP system wiring the brain to the plant: a folder, or a "
                             "zipped FILE.ssp (libcosim reads either)")
    export.add_argument("--target", type=float, nargs=2, metavar=("X", "Y"), default=None,
                        help="hand target (m) whose S_P pattern the SSP system's brain holds "
                             "(default: the protocol's center-out center)")
    export.add_argument("--plant", default=None,
                        help="plant FMU of the SSP system (default: models/arm6.fmu, built if stale)")
    export.add_argument("--port-map", default=None,
                        help="port map TOML of --plant (default: models/portmaps/<FMU name>.toml, else arm6.toml)")
    export.add_argument("--overwrite", action="store_true",
                        help="replace --out and --ssp if they exist (without it they are refused)")
    export.set_defaults(func=_cmd_export_brain)


def _add_demo_parser(sub) -> None:
    demo = sub.add_parser("demo", help="drive the plant open loop and plot it")
    demo.add_argument("--out", default="results/demo",
                      help="folder of the demo plot (default results/demo)")
    demo.set_defaults(func=_cmd_demo)


_SUBPARSERS = {"run": _add_run_parser, "sweep": _add_sweep_parser, "paper": _add_paper_parser,
               "linear": _add_linear_parser, "calibrate": _add_calibrate_parser, "tune": _add_tune_parser,
               "animate": _add_animate_parser,
               "validate-plant": _add_validate_parser, "info": _add_info_parser,
               "build-fmu": _add_build_parser, "export-brain": _add_export_parser,
               "demo": _add_demo_parser}


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exception types that mean bad input, reported without a traceback."""
    # path problems in what the user typed (a folder that is a file, a file without rights)
    errors: list[type[BaseException]] = [FileNotFoundError, NotADirectoryError, FileExistsError,
                                         IsADirectoryError, PermissionError]
    for module, name in (("brain", "ConfigError"), ("cosim.core.plant", "PlantError"),
                         ("cosim.core.portmap", "PlantValidationError"), ("plant_fmu.build", "BuildError"),
                         ("cosim.linear.brain_model", "LinearisationError"),
                         ("cosim.core.protocols", "ProtocolError"), ("cosim.core.loop", "CoSimulationError"),
                         ("cosim.linear.gain", "GainError"), ("cosim.views.animate", "AnimationError"),
                         ("cosim.core.checkpoint", "ResultsFolderError"), ("cosim.core.record", "RunFileError"),
                         ("cosim.study.sweep", "SeedListError"), ("cosim.fmi_export.exporter", "ExportError"),
                         ("cosim.study.tune", "SpaceError"), ("cosim.study.tune", "JournalError"),
                         ("cosim.core.folder_lock", "FolderLockedError"),
                         ("cosim.core.trial_spec", "SpecError")):
        try:
            errors.append(getattr(__import__(module, fromlist=[name]), name))
        except (ImportError, AttributeError):
            pass
    return tuple(errors)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # a known subcommand first: only its parser (and modules); else all (`cosim --help`, errors)
    command = argv[0] if argv and argv[0] in COMMANDS else None
    refused = _folder_in_use(command, argv)
    if refused:     # before the parser: building it imports python-control (seconds)
        print(f"cosim {command}: error: {refused}", file=sys.stderr)
        return 2
    args = build_parser(command).parse_args(argv)
    args.argv = argv     # the options as typed (cosim run --spec checks those given beside it)
    try:
        status = args.func(args)
        sys.stdout.flush()    # a closed pipe shows here, not at interpreter exit
        return status
    except BrokenPipeError:
        # the reader went away (`cosim info --json | head`): stop quietly, as other tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141    # 128 + SIGPIPE, the shell's status for a command whose pipe closed
    except _stops() as exc:     # SIGTERM / SIGINT: stopped cleanly, with what was kept
        again = f"; continue with: {_resume_command(args.command, argv)}" if args.command in _RESUMABLE else ""
        print(f"cosim {args.command}: {_one_line(exc)}{again}", file=sys.stderr)
        return exc.exit_status
    except _run_failures() as exc:     # the run failed (disk full, a crashing plant): status 1
        print(f"cosim {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except _user_errors() as exc:
        print(f"cosim {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # Ctrl-C: what was written stays (a run continues with --resume)
        resume = " (`--resume` continues it from its last checkpoint)" if args.command == "run" else ""
        print(f"cosim {args.command}: interrupted{resume}", file=sys.stderr)
        return 130    # 128 + SIGINT, the shell's status for an interrupted command


# commands that continue where they stopped: run with --resume, sweep and paper by running again
_RESUMABLE = {"run": "--resume", "sweep": None, "paper": None, "tune": "--resume"}


def _resume_command(command: str, argv: list[str]) -> str:
    """The command line that continues a stopped ``command`` (``argv`` as typed)."""
    import shlex

    words = [word for word in argv if word not in ("--overwrite", "--resume")]
    flag = _RESUMABLE.get(command)
    return shlex.join(["cosim", *words] + ([flag] if flag else []))


def _stops() -> tuple[type[BaseException], ...]:
    from .core.stopping import StopRequested

    return (StopRequested,)


def _run_failures() -> tuple[type[BaseException], ...]:
    """Exception types of a run that failed for a reason outside the command line (exit 1)."""
    from .core.checkpoint import ResultsWriteError
    from .core.plant_watch import PlantCrashed, PlantHung, TrialKilled

    return (ResultsWriteError, PlantCrashed, PlantHung, TrialKilled)


def console_main() -> None:
    """The ``cosim`` command (the package's console script): :func:`main`, then the exit
    without the interpreter's teardown, which after a trial spends 0.15-0.4 s freeing ~850
    modules and their objects for nothing. It runs what a normal exit runs that matters (the
    ``atexit`` functions: logging's flush, multiprocessing's joins, the extracted FMUs'
    removal) and flushes stdout and stderr first; every file was closed by then. Where a
    thread that is not a daemon is still alive (a normal exit would wait for it) it exits the
    normal way."""
    status = main()
    main_thread = threading.main_thread()
    if not isinstance(status, int) or any(t is not main_thread and not t.daemon
                                          for t in threading.enumerate()):
        sys.exit(status)
    atexit._run_exitfuncs()     # what sys.exit runs before the teardown
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):     # a closed pipe or stream: nothing left to say
            pass
    os._exit(status)


def _one_line(exc: BaseException) -> str:
    """An error's message in one line (the validation report's form for a plant's problems)."""
    one_line = getattr(exc, "one_line", None)
    text = one_line() if callable(one_line) else str(exc)
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"    # not "[Errno 20] Not a directory: ..."
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


if __name__ == "__main__":
    console_main()
