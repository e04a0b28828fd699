"""``cosim linear``: margins of the linearised loop, the oscillation onset and the auto-gain.

    cosim linear [--config NAME] [--pose Q1 Q2] [--plant FMU] [--target-phase-margin DEG]
                 [--out DIR] [--plots] [--json] [--quiet] [--seed N] [--multiplier K]
                 [--knob both|m|sa] [--train-targets N] [--presentation-s S] [--port-map TOML]

Prints a margins table at the analysed multiplier (default 1: the paper's slopes), the onset
multiplier and frequency, and (with ``--target-phase-margin``) the proposed multiplier; writes
``linear.json`` into ``--out`` (default results/linear), and the plots too with ``--plots`` or
when ``--out`` is given.
"""
from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path

# The analysis (python-control, the brain, matplotlib) is imported when it runs: `cosim`
# builds this parser for every subcommand, and `cosim run` should not carry python-control.
KNOB_CHOICES = ("both", "m", "sa")   # the keys of cosim.linear.operating.KNOBS
DEFAULT_OUT = "results/linear"


def output_folder(args) -> tuple[Path, bool]:
    """Where ``cosim linear`` writes linear.json, and whether it writes the plots there: with
    ``--plots``, or when ``--out`` names the folder (default: linear.json only, in
    :data:`DEFAULT_OUT`)."""
    return Path(args.out or DEFAULT_OUT), bool(args.plots or args.out is not None)


def add_linear_parser(subparsers):
    """Add the ``linear`` subcommand to ``cosim``'s subparsers; returns its parser."""
    from ..cli_options import add_plant_param_option, count, phase_margin, positive

    cmd = subparsers.add_parser("linear", help="linearised loop gain, stability margins, onset "
                                               "of oscillations and auto-gain (python-control)")
    cmd.add_argument("--config", default="static",
                     help="spinal|cortical|static|synergistic|mixed, 1-5, or a TOML path")
    cmd.add_argument("--seed", type=count, default=1,
                     help="seed of the network (its random initial weights and noise) and of the "
                          "--train-targets training, as in `cosim run` (default 1)")
    cmd.add_argument("--pose", type=float, nargs=2, metavar=("Q1", "Q2"), default=None,
                     help="operating pose: shoulder and elbow angles (rad); default the center "
                          "(0.3, 0.3) m")
    cmd.add_argument("--plant", default=None, help="plant FMU (default models/arm6.fmu)")
    cmd.add_argument("--port-map", default=None, help="port map TOML of the plant")
    cmd.add_argument("--multiplier", type=positive, default=1.0,
                     help="slope multiplier to analyse (default 1: the paper's slopes)")
    cmd.add_argument("--knob", choices=KNOB_CHOICES, default="both",
                     help="which slopes the multiplier scales: M and S_A (both, the paper's "
                          "gain knob), M alone (m) or S_A alone (sa)")
    cmd.add_argument("--train-targets", type=count, default=0,
                     help="linearise after a training run of N presentations at the analysed "
                          "slopes (default 0)")
    cmd.add_argument("--presentation-s", type=positive, default=None,
                     help="length of each training presentation (default the protocol's 40 s)")
    cmd.add_argument("--target-phase-margin", type=phase_margin, default=None, metavar="DEG",
                     help="propose the multiplier whose multiloop disk phase margin is DEG")
    cmd.add_argument("--out", default=None,
                     help=f"folder for linear.json and the plots (default {DEFAULT_OUT}; "
                          "naming it also writes the plots)")
    cmd.add_argument("--json", action="store_true", help="print the JSON summary")
    cmd.add_argument("--plots", action="store_true",
                     help="write the Bode, Nyquist, singular-value, pole and spectral-radius plots "
                          "(also written when --out is given)")
    cmd.add_argument("--quiet", action="store_true", help="no per-stage lines on stderr")
    add_plant_param_option(cmd)
    cmd.set_defaults(func=main_linear)
    return cmd


def main_linear(args) -> int:
    """Run the analysis described by parsed ``args`` (see :func:`add_linear_parser`): the plant's
    map resolved (``--plant-param``, calibration), then :func:`linear_margins`."""
    from ..cli_options import apply_plant_args

    apply_plant_args(args)
    out, with_plots = output_folder(args)
    summary = linear_margins(args.config, args.seed, pose=args.pose, plant=args.plant, port_map=args.port_map,
                             multiplier=args.multiplier, knob=args.knob, train_targets=args.train_targets,
                             presentation_s=args.presentation_s, target_phase_margin=args.target_phase_margin,
                             out=out, plots=with_plots, quiet=args.quiet)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_table(summary))
    return 0


def linear_margins(config="static", seed: int = 1, *, pose=None, plant=None, port_map=None,
                   multiplier: float = 1.0, knob: str = "both", train_targets: int = 0,
                   presentation_s: float | None = None, target_phase_margin: float | None = None,
                   out=None, plots: bool = False, quiet: bool = False) -> dict:
    """The margins summary of ``cosim linear`` (what ``--json`` prints), also written to
    ``out/linear.json`` where ``out`` is given (with the plots where ``plots``): the loop of
    ``config`` and ``seed`` at its operating point (``pose``, default the center), after
    ``train_targets`` presentations, at slope multiplier ``multiplier`` on ``knob``; with
    ``target_phase_margin`` the multiplier that gives that disk phase margin. ``plant`` and
    ``port_map`` are used as they are (``cosim linear`` resolves ``--plant-param`` and the
    calibration first)."""
    from ..core.jsonsafe import json_ready
    from .analysis import GainSearch, margins_report
    from .brain_model import LinearisationError
    from .operating import new_loop, slope_scales, train
    from .plots import loop_plots

    warnings.simplefilter("ignore", UserWarning)     # python-control's FRD interpolation notes
    start = new_loop(config, seed, pose=pose, plant_path=plant, port_map=port_map)
    try:
        fmu = start.plant.plant
        target = fmu.forward_kinematics(*pose) if pose else (0.3, 0.3)
        if train_targets:
            overrides = {"training_targets": train_targets}
            if presentation_s is not None:
                overrides["training_presentation_s"] = presentation_s
            start.net.set_gain(*slope_scales(multiplier, knob))
            start = train(start, seed, **overrides)
        report = None if quiet else (lambda text: print(f"cosim linear: {text}", file=sys.stderr, flush=True))
        search = GainSearch(start, target_xy=tuple(target), knob=knob, report=report)
        model = search.model(multiplier)
        margins = margins_report(model)
        if report:
            report("searching the oscillation onset")
        try:
            onset = search.onset(multiplier)
        except LinearisationError as error:      # the margins at k still stand
            onset = {"onset_multiplier": None, "onset_frequency_hz": None, "note": str(error)}
        proposal, proposal_note = None, None
        if target_phase_margin is not None and onset["onset_multiplier"] is None:
            proposal_note = "the onset is unknown"
        elif target_phase_margin is not None:
            if report:
                report(f"searching the multiplier for a {target_phase_margin:g} deg disk phase margin")
            try:
                proposal = search.multiplier_for_phase_margin(target_phase_margin, onset["onset_multiplier"])
            except LinearisationError as error:
                proposal_note = str(error)
        label = f"({start.net.config.name}, k = {multiplier:g}, {knob})"
        drawn = loop_plots(model, Path(out), gain_search=search, label=label) if plots and out is not None else []
        worst, disk = margins["worst_channel"], margins["multiloop_disk"]
        summary = {
            "config": start.net.config.name, "seed": seed, "target_xy": list(target),
            "plant": str(fmu.fmu_path), "multiplier": multiplier, "knob": knob,
            "train_targets": train_targets,
            "gain_margin": worst["gain_margin"], "phase_margin_deg": worst["phase_margin_deg"],
            "delay_margin_s": worst["delay_margin_s"], "disk_margin": disk["disk_margin"],
            "disk_gain_margin_db": disk["disk_gain_margin_db"],
            "disk_phase_margin_deg": disk["disk_phase_margin_deg"],
            "closed_loop_stable": margins["closed_loop_stable"],
            "spectral_radius": margins["spectral_radius"],
            "onset_multiplier": onset["onset_multiplier"],
            "onset_frequency_hz": onset["onset_frequency_hz"],
            "onset_note": onset.get("note"),
            "paper_slopes_over_onset": (None if onset["onset_multiplier"] is None
                                        else 1.0 / onset["onset_multiplier"]),
            "least_stable_pairs": [{"radius": r, "frequency_hz": f}
                                   for r, f in model.least_stable_pairs()],
            "proposed_multiplier": None if proposal is None else proposal["multiplier"],
            "target_phase_margin_deg": target_phase_margin,
            "proposal_note": proposal_note,
            "operating_point": {"hand": model.op.hand.tolist(), "alpha": model.op.alpha.tolist(),
                                "damping": model.op.damping, "settle_s": model.op.settle_s},
            "models": {"plant_order": model.plant.system.nstates,
                       "plant_realization_error": model.plant.realization_error,
                       "plant_nonlinearity": model.plant.nonlinearity,
                       "plant_method": model.plant.method,
                       "brain_order": model.brain.reduced.nstates,
                       "brain_reduction_error": model.brain.reduction_error,
                       "brain_steady_residual": model.brain.steady_residual},
            "loop_at_a_time": margins["loop_at_a_time"],
            "plots": [str(p) for p in drawn],
        }
    finally:
        start.plant.close()
    summary = json_ready(summary)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "linear.json").write_text(json.dumps(summary, indent=2))
    return summary


def format_table(summary: dict) -> str:
    """The margins table printed by ``cosim linear``."""
    from .analysis import MUSCLES
    from .operating import KNOBS

    lines = [f"cosim linear: {summary['config']} (seed {summary['seed']}), target "
             f"{tuple(round(v, 3) for v in summary['target_xy'])} m, plant "
             f"{Path(summary['plant']).name}, slope multiplier {summary['multiplier']:g} "
             f"({KNOBS[summary['knob']]})",
             f"{'channel':8} {'GM':>8} {'PM (deg)':>9} {'delay (ms)':>10} {'disk α':>7} "
             f"{'disk GM (dB)':>12} {'disk PM':>8}"]
    for name in MUSCLES:
        m = summary["loop_at_a_time"][name]
        lines.append(f"{name:8} {_fmt(m['gain_margin'])} {_fmt(m['phase_margin_deg'], 9)} "
                     f"{_fmt(m['delay_margin_s'], 10, 1e3)} {_fmt(m['disk_margin'], 7)} "
                     f"{_fmt(m['disk_gain_margin_db'], 12)} {_fmt(m['disk_phase_margin_deg'])}")
    lines.append(f"multiloop disk margin α = {summary['disk_margin']:.4f} "
                 f"(±{_fmt(summary['disk_gain_margin_db'], 0).strip()} dB, "
                 f"±{summary['disk_phase_margin_deg']:.2f} deg in every channel at once)")
    lines.append(f"closed loop {'stable' if summary['closed_loop_stable'] else 'UNSTABLE'}: "
                 f"spectral radius {summary['spectral_radius']:.5f} per 10 ms")
    lines.append("least stable pole pairs: " + ", ".join(
        f"{p['radius']:.5f} at {p['frequency_hz']:.3f} Hz" for p in summary["least_stable_pairs"]))
    if summary["onset_multiplier"] is None:
        lines.append(f"oscillation onset not found: {summary['onset_note']}")
    else:
        lines.append(f"oscillation onset at multiplier {summary['onset_multiplier']:.4f}, "
                     f"{summary['onset_frequency_hz']:.3f} Hz; the paper's slopes are "
                     f"{summary['paper_slopes_over_onset']:.3f} x the onset")
    if summary["proposal_note"] is not None:
        lines.append(f"no multiplier proposed for a {summary['target_phase_margin_deg']:g} deg "
                     f"disk phase margin: {summary['proposal_note']}")
    if summary["proposed_multiplier"] is not None:
        lines.append(f"multiplier for a {summary['target_phase_margin_deg']:g} deg disk phase "
                     f"margin: {summary['proposed_multiplier']:.4f}")
    return "\n".join(lines)


def _fmt(x, width: int = 8, scale: float = 1.0) -> str:
    if isinstance(x, str) or x is None or not math.isfinite(x):
        return f"{'inf' if x in ('inf', math.inf) else str(x):>{width}}"
    return f"{x * scale:{width}.3f}"
