"""The Python API: :func:`run`, :func:`run_spec`, :func:`load`, :func:`sweep`, :func:`linear`, and
the :class:`Result` and :class:`Sweep` they return. ``cosim/__init__.py`` re-exports them
(``cosim.run`` ...); the ``cosim`` command is a thin layer over them (``cosim run`` calls
:func:`run`, ``cosim run --spec`` :func:`run_spec`).

Only the standard library is imported at module level, so ``import cosim`` stays cheap; every
function imports what it needs when it is called. Errors a user can cause are exceptions with a
one-line message (``ValueError`` subclasses for bad input: ``brain.ConfigError``,
``cosim.core.protocols.ProtocolError``, ``cosim.core.trial_spec.SpecError``,
``cosim.core.checkpoint.ResultsFolderError``, ...; ``OSError`` subclasses for files), the same
ones the command line turns into one line on stderr and an exit status.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .core.trial_spec import TrialSpec

if TYPE_CHECKING:       # for the annotations only
    import pandas
    import xarray

def _figure_names(filename: str) -> tuple[str, ...]:
    """The names ``Result.figure`` takes for a figure file ``figN_words.png``: the file name,
    ``figN_words``, ``figN`` and ``words``."""
    stem = filename.removesuffix(".png")
    number, _, words = stem.partition("_")
    return filename, stem, number, words


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# --- one trial --------------------------------------------------------------------------------------

def trial_spec(config: str = "spinal", seed: int = 1, *, plant=None, port_map=None,
               plant_params: dict | None = None, protocol=None, train_targets: int | None = None,
               presentation_s: float | None = None, center_out_reps: int | None = None,
               hold_s: float | None = None, ablate: tuple[str, ...] | list[str] = (), figures: bool = True,
               animate: bool = False, progress: bool = False, calibrate: bool = True,
               plant_timeout: float | None = None, keep_run_files: bool = True) -> TrialSpec:
    """The :class:`~cosim.core.trial_spec.TrialSpec` of :func:`run`'s arguments (at gain 1: the
    gain is chosen by :func:`run`). The four protocol options set the ``Protocol`` fields of
    :data:`cosim.cli_options.PROTOCOL_OPTIONS`.

    >>> trial_spec("static", 3, train_targets=2).protocol_overrides
    (('training_targets', 2),)
    """
    from .cli_options import protocol_overrides

    overrides = protocol_overrides(train_targets=train_targets, presentation_s=presentation_s,
                                   center_out_reps=center_out_reps, hold_s=hold_s)
    return TrialSpec(config=config, seed=seed, plant=plant, port_map=port_map, plant_params=plant_params or {},
                     protocol=protocol, protocol_overrides=overrides, ablate=tuple(ablate), figures=figures,
                     animate=animate, progress=progress, calibrate=calibrate, plant_timeout=plant_timeout,
                     keep_run_files=keep_run_files)


def run(config: str = "spinal", seed: int = 1, *, out=None, plant=None, port_map=None,
        plant_params: dict | None = None, gain: float | str | None = None, gain_margin_target: float | None = None,
        protocol=None, train_targets: int | None = None, presentation_s: float | None = None,
        center_out_reps: int | None = None, hold_s: float | None = None, ablate: tuple[str, ...] | list[str] = (),
        figures: bool = True, animate: bool = False, progress: bool = False, calibrate: bool = True,
        plant_timeout: float | None = None, overwrite: bool = False, resume: bool = False) -> Result:
    """Run one trial — training, then center-out — and return its :class:`Result`; what
    ``cosim run`` does, with the same arguments (``--train-targets`` is ``train_targets``, ...).

    ``config``: ``spinal``, ``cortical``, ``static``, ``synergistic``, ``mixed``, a number 1-5,
    ``NAME@as-run`` or a TOML path; ``seed``: the seed of everything random; ``out``: the results
    folder (default ``results/<config>_seed<seed>``; one that holds a run is refused unless
    ``overwrite`` or ``resume``). ``plant``, ``port_map``, ``plant_params``: another plant FMU, its
    port map and FMU parameters (docs/plant_swap.md); ``gain``: the slope multiplier k of M and
    S_A, or ``"auto"`` (chosen from the loop's margins and calibration trials, docs/gain.md;
    ``gain_margin_target`` in degrees; default None: 1 on arm6 as built (no plant parameters) or
    with ``calibrate`` false, "auto" on any other plant); ``protocol`` and the four protocol
    options: the protocol file and what to change in it; ``ablate``: elements of the model to
    remove; ``figures``: Figs. 2-4; ``animate``: two clips; ``progress``: a progress bar on stderr;
    ``calibrate``: the calibrated interface of a plant other than arm6; ``plant_timeout``: the
    bound on one call of a supervised plant (s).

    The same arguments and seed give a bit-identical ``run.h5``. Errors are exceptions with one
    line of text (a bad configuration, a missing FMU, a folder that holds a run, ...).

    >>> import cosim
    >>> r = cosim.run("static", seed=3, train_targets=2, presentation_s=5, center_out_reps=1,
    ...               out="results/quick")                                  # doctest: +SKIP
    >>> r.summary["center_out_error_cm"]                                    # doctest: +SKIP
    3.54
    """
    spec = trial_spec(config, seed, plant=plant, port_map=port_map, plant_params=plant_params,
                      protocol=protocol, train_targets=train_targets, presentation_s=presentation_s,
                      center_out_reps=center_out_reps, hold_s=hold_s, ablate=ablate, figures=figures,
                      animate=animate, progress=progress, calibrate=calibrate, plant_timeout=plant_timeout)
    return run_spec(with_gain(spec, gain, gain_margin_target), out=out, overwrite=overwrite, resume=resume)


def with_gain(spec: TrialSpec, gain: float | str | None = None, margin_deg: float | None = None) -> TrialSpec:
    """``spec`` at the slope multiplier ``gain``: a number as it is, or ``"auto"``, chosen for the
    spec's configuration, plant and port map (``cosim.linear.gain.choose_gain``: the loop's
    margins and calibration trials, cached; ``spec.gain_choice`` records how); None: the default
    for the spec's plant (``resolve_gain``). A number on a plant other than the default is checked
    first: one line on stderr where the loop is predicted to oscillate (``fixed_gain_warning``).
    Both simulate the plant, supervised like a trial."""
    from .linear.gain import resolve_gain

    protocol = spec.load_protocol()
    gain = resolve_gain(gain, spec.plant, spec.calibrate, protocol, plant_parameters=dict(spec.plant_params),
                         port_map=spec.port_map, report=_say if spec.progress else None)
    if gain != "auto" and spec.plant is None:
        return spec.replace(gain=gain, gain_choice=None)
    from .core.plant_watch import supervised
    from .core.trial_setup import spec_port_map
    from .linear.gain import choose_gain, fixed_gain_warning, stderr_report

    port_map = spec_port_map(spec, protocol, report=_say if spec.progress else None)
    watched = {"fmu": spec.plant, "timeout": spec.plant_timeout}
    if gain == "auto":
        choice = supervised(lambda: choose_gain(spec.config, plant_path=spec.plant, port_map=port_map,
                                                protocol=protocol, margin_deg=margin_deg, ablate=spec.ablate,
                                                report=stderr_report(spec.progress)), **watched)
        return spec.replace(gain=choice.multiplier, gain_choice=choice.as_dict())
    warning = supervised(lambda: fixed_gain_warning(spec.config, gain, plant_path=spec.plant, port_map=port_map,
                                                    center=protocol.center), **watched)
    if warning:
        _say(f"cosim: warning: {warning}")
    return spec.replace(gain=gain, gain_choice=None)


def run_spec(spec: TrialSpec, *, out=None, overwrite: bool = False, resume: bool = False) -> Result:
    """Run the trial ``spec`` (a :class:`~cosim.core.trial_spec.TrialSpec`, e.g. ``cosim.load(path).spec``)
    into ``out`` and return its :class:`Result`: what ``cosim run --spec`` does. The same spec gives
    a bit-identical ``run.h5``.

    >>> import cosim
    >>> first = cosim.load("results/quick")                                   # doctest: +SKIP
    >>> again = cosim.run_spec(first.spec, out="results/quick_again")         # doctest: +SKIP
    """
    from .core.trial_setup import default_out_dir
    from .trial import run_trial

    if not isinstance(spec, TrialSpec):
        raise TypeError(f"run_spec takes a TrialSpec, got {type(spec).__name__}")
    folder = Path(out) if out is not None else default_out_dir(spec.config, spec.seed)
    summary = run_trial(spec, folder, overwrite=overwrite, resume=resume)
    return Result(folder, summary=summary, spec=spec)


class Result:
    """A results folder of one trial (``cosim run``, :func:`run`, :func:`load`).

    * ``path``: the folder; ``summary``: its ``summary.json`` as a dict (errors, ``learned``,
      ``failed_reaches``, ``center_out_error_cm``, ...); ``spec``: the
      :class:`~cosim.core.trial_spec.TrialSpec` it ran (None for a summary written before cosim
      recorded one).
    * :meth:`to_xarray`: ``run.h5`` as an ``xarray.Dataset``, opened lazily; :meth:`figure`: the path
      of one of its figures, drawn if missing; :meth:`animate`: a clip of the arm.

    >>> import cosim
    >>> r = cosim.load("results/static_seed3")                                  # doctest: +SKIP
    >>> r.summary["learned"], r.spec.seed                                       # doctest: +SKIP
    (True, 3)
    """

    def __init__(self, path, *, summary: dict, spec: TrialSpec | None):
        self.path = Path(path)
        self.summary = summary
        self.spec = spec

    def __repr__(self) -> str:
        s = self.summary
        return (f"Result({str(self.path)!r}, config={s.get('config')!r}, seed={s.get('seed')!r}, "
                f"learned={s.get('learned')!r}, center_out_error_cm={s.get('center_out_error_cm')!r})")

    @property
    def run_file(self) -> Path:
        """``run.h5`` of the folder (training and center-out)."""
        return self.path / "run.h5"

    def to_xarray(self) -> xarray.Dataset:
        """``run.h5`` as an ``xarray.Dataset`` through its HDF5 dimension scales (engine
        ``h5netcdf``), opened lazily: a variable is read when its values are first used.

        Dimensions and coordinates: ``t`` (s) of ``activities`` (t, unit), ``plant`` (t, signal),
        ``target_xy`` (t, xy) and ``sp`` (t, sp_unit); ``weights_t`` (s) of ``weights``
        (weights_t, weight); ``presentation`` of ``presentations``. Each variable's ``units``,
        ``columns`` and ``description`` are in its ``attrs``; the file's metadata (``meta_json``,
        with the spec) in the dataset's. Close it (or use ``with``) when done.

        >>> ds = cosim.load("results/static_seed3").to_xarray()                 # doctest: +SKIP
        >>> ds["plant"].sel(signal="hand_x")                                    # doctest: +SKIP
        >>> ds["activities"].sel(unit="M0", t=slice(0, 10)).mean()              # doctest: +SKIP
        """
        if not self.run_file.is_file():
            from .core.checkpoint import ResultsFolderError

            raise ResultsFolderError(f"{self.path} has no run.h5 (the trial kept no results file: "
                                     "keep_run_files false, or cosim sweep --no-run-files)")
        import xarray

        return xarray.open_dataset(self.run_file, engine="h5netcdf")

    def load_run(self):
        """``run.h5`` as a ``cosim.core.record.Run`` (lazy; ``run.unit("M3")``, ``run.hand``, ...)."""
        from .core.record import load_run

        return load_run(self.run_file)

    def figure(self, name: str) -> Path:
        """The path of the run's figure ``name`` (``"fig2"``, ``"fig3"``, ``"fig4"``, ``"training"``,
        ``"center_out"``, ``"reach_profiles"`` or the file name, e.g. ``"fig2_training.png"``);
        drawn from ``run.h5`` when the folder does not hold it (a run with ``figures=False``).

        >>> cosim.load("results/static_seed3").figure("fig3")                   # doctest: +SKIP
        PosixPath('results/static_seed3/fig3_center_out.png')
        """
        from .views.figures import FIGURES, FigureSkipped, make_figures

        found = [filename for filename in FIGURES if name in _figure_names(filename)]
        if not found:
            known = [n for filename in FIGURES for n in _figure_names(filename)]
            raise ValueError(f"no figure named {name!r}; known: {', '.join(known)}")
        filename = found[0]
        path = self.path / filename
        if path.is_file():
            return path
        written = make_figures(self.load_run(), self.path, [filename])
        if not written:
            raise FigureSkipped(f"{filename} cannot be drawn for this run (its phase is absent)")
        return written[0]

    def animate(self, out=None, *, t_from: float | None = None, t_to: float | None = None,
                speed: float = 1.0, fps: float | None = None, color_by: str = "alpha") -> Path:
        """A clip of the arm (MP4, or GIF by ``out``'s suffix) between ``t_from`` and ``t_to``
        simulated seconds, ``speed`` x real time: what ``cosim animate`` does. Returns the file
        (default ``<folder>/animation.mp4``).

        >>> cosim.load("results/static_seed3").animate("reach.gif", t_to=10)   # doctest: +SKIP
        """
        from .views.animate import FPS, animate_results

        report = animate_results(self.path, out, t_from=t_from, t_to=t_to, speed=speed,
                                 fps=FPS if fps is None else fps, color_by=color_by)
        return Path(report.path)


def load(path) -> Result:
    """The :class:`Result` of a results folder (or its ``summary.json``) that ``cosim run``,
    :func:`run`, a sweep or the study wrote. A missing folder, one without a summary (a run that
    did not finish: ``cosim run --resume`` continues it) and a damaged summary or spec are
    one-line errors (``ResultsFolderError``, ``SpecError``).

    >>> import cosim
    >>> r = cosim.load("results/static_seed3")                                  # doctest: +SKIP
    >>> cosim.run_spec(r.spec, out="results/again").summary == ...             # doctest: +SKIP
    """
    from .core.checkpoint import ResultsFolderError

    path = Path(path)
    folder = path.parent if path.name == "summary.json" else path
    if not folder.exists():
        raise ResultsFolderError(f"no results folder {folder}")
    if not folder.is_dir():
        raise ResultsFolderError(f"{folder} is not a results folder (give the folder or its summary.json)")
    summary_file = folder / "summary.json"
    if not summary_file.is_file():
        what = ("a run that did not finish: `cosim run --resume` continues it"
                if (folder / "checkpoint.npz").is_file() or (folder / "run.h5").is_file()
                else "not a cosim results folder")
        raise ResultsFolderError(f"{folder} holds no summary.json ({what})")
    try:
        summary = json.loads(summary_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ResultsFolderError(f"{summary_file} is damaged ({' '.join(str(error).split())})") from None
    if not isinstance(summary, dict):
        raise ResultsFolderError(f"{summary_file} is damaged (not a JSON object)")
    spec = TrialSpec.from_dict(summary["spec"], source=str(summary_file)) if "spec" in summary else None
    return Result(folder, summary=summary, spec=spec)


# --- many trials --------------------------------------------------------------------------------------

class Sweep:
    """The trials of a :func:`sweep`: ``path`` (its folder), ``results`` (one :class:`Result` per
    trial, in (configuration, seed) order) and :meth:`table`."""

    def __init__(self, path, results: list[Result]):
        self.path = Path(path)
        self.results = results

    def __repr__(self) -> str:
        return f"Sweep({str(self.path)!r}, {len(self.results)} trials)"

    def __len__(self) -> int:
        return len(self.results)

    def table(self) -> pandas.DataFrame:
        """One row per trial: ``config``, ``seed``, ``learned``, ``error_last4_m``,
        ``failed_reaches``, ``center_out_error_cm``, ``simulated_s``, ``wall_s``, ``gain`` and
        ``path``, sorted by configuration and seed.

        A pandas ``DataFrame``, not an xarray ``Dataset``: a sweep's summaries are a table of
        scalars, one record per trial with mixed types (text, booleans, counts, errors), which is
        what a DataFrame is for (``groupby("config")``, ``describe()``, CSV); xarray is for the
        per-trial time series on shared labelled dimensions (:meth:`Result.to_xarray`).

        >>> s = cosim.sweep(["spinal", "static"], [1, 2], out="results/sweep")   # doctest: +SKIP
        >>> s.table().groupby("config")["center_out_error_cm"].mean()            # doctest: +SKIP
        """
        import pandas

        columns = ("config", "seed", "learned", "error_last4_m", "failed_reaches", "center_out_error_cm",
                   "simulated_s", "wall_s")
        rows = []
        for result in self.results:
            s = result.summary
            gain = s.get("gain")
            rows.append({**{k: s.get(k) for k in columns},
                         "gain": gain.get("multiplier") if isinstance(gain, dict) else gain,
                         "path": str(result.path)})
        frame = pandas.DataFrame(rows, columns=[*columns, "gain", "path"])
        return frame.sort_values(["config", "seed"], ignore_index=True)


def sweep(configs: list[str] | str, seeds: list[int] | str, *, out, plant=None, port_map=None,
          plant_params: dict | None = None, gain: float | str | None = None, gain_margin_target: float | None = None,
          protocol=None, train_targets: int | None = None, presentation_s: float | None = None,
          center_out_reps: int | None = None, hold_s: float | None = None, ablate: tuple[str, ...] | list[str] = (),
          figures: bool = True, keep_run_files: bool = True, progress: bool = False, calibrate: bool = True,
          plant_timeout: float | None = None, workers: int | None = None, scheduler: str | None = None) -> Sweep:
    """Every (configuration, seed) trial as an independent task on Dask, into
    ``out/<config>_seed<N>/``; what ``cosim sweep`` does. Resumable: a trial whose completion
    marker exists is read back, not rerun. ``seeds``: integers, or the text of ``--seeds``
    (``"1-10"``, ``"1,3,5"``, ``"20"``); ``workers``: local worker processes (default 2), or
    ``scheduler``: the address of a running Dask scheduler. The other arguments are :func:`run`'s,
    for every trial. Returns a :class:`Sweep` (``.table()``: one row per trial).

    >>> s = cosim.sweep(["static"], [1, 2], out="results/sweep", train_targets=2,
    ...                 presentation_s=5, center_out_reps=1)                 # doctest: +SKIP
    >>> s.table()[["seed", "center_out_error_cm"]]                           # doctest: +SKIP
    """
    from .linear.gain import resolve_gain
    from .study.sweep import gain_label, parse_seeds, run_sweep, trial_dir

    configs = [c.strip() for c in (configs.split(",") if isinstance(configs, str) else configs) if str(c).strip()]
    if not configs:
        raise ValueError("configs names no configuration")
    seeds = parse_seeds(seeds) if isinstance(seeds, str) else sorted(set(seeds))
    base = trial_spec(plant=plant, port_map=port_map, plant_params=plant_params, protocol=protocol,
                      train_targets=train_targets, presentation_s=presentation_s, center_out_reps=center_out_reps,
                      hold_s=hold_s, ablate=ablate, figures=figures, progress=progress, calibrate=calibrate,
                      plant_timeout=plant_timeout, keep_run_files=keep_run_files)
    gain = resolve_gain(gain, base.plant, base.calibrate, base.load_protocol(),      # the folders' names say it
                        plant_parameters=dict(base.plant_params), port_map=base.port_map,
                        report=_say if progress else None)
    summaries = run_sweep(configs, seeds, out, spec=base, scheduler=scheduler,
                          workers=2 if workers is None else workers, gain=gain, margin_deg=gain_margin_target)
    label = gain_label(gain)
    results = [Result(trial_dir(out, s["config"], s["seed"], base.ablate, label), summary=s,
                      spec=TrialSpec.from_dict(s["spec"]) if "spec" in s else None) for s in summaries]
    return Sweep(out, results)


# --- the linearised loop ---------------------------------------------------------------------------------

def linear(config: str = "static", seed: int = 1, *, plant=None, port_map=None, plant_params: dict | None = None,
           pose: tuple[float, float] | None = None, gain: float = 1.0, train_targets: int = 0,
           presentation_s: float | None = None, target_phase_margin: float | None = None,
           plots: bool = False, out=None, calibrate: bool = True, quiet: bool = True) -> dict:
    """The loop's margins at its operating point: what ``cosim linear --json`` prints (the
    linearised brain and plant, the disk margins, the oscillation onset, and with
    ``target_phase_margin`` the gain that gives it; docs/linear.md). ``gain``: the slope
    multiplier analysed (``--multiplier``); ``pose``: the joint angles of the operating point
    (default: the hand at (0.3, 0.3) m); ``train_targets`` (and ``presentation_s``): training
    presentations before it; ``out``: also write ``linear.json`` (and the plots with ``plots``)
    there; ``quiet``: no per-stage lines on stderr.

    >>> m = cosim.linear("static")                                          # doctest: +SKIP
    >>> m["disk_phase_margin_deg"], m["onset_multiplier"]                    # doctest: +SKIP
    """
    from .core.trial_setup import plant_port_map
    from .linear.cli import linear_margins

    port_map = plant_port_map(plant, port_map, plant_params, None, calibrate=calibrate,
                              report=None if quiet else _say)
    return linear_margins(config, seed, pose=pose, plant=plant, port_map=port_map, multiplier=float(gain),
                          train_targets=train_targets, presentation_s=presentation_s,
                          target_phase_margin=target_phase_margin, out=out, plots=plots, quiet=quiet)
