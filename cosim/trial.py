"""``run_trial``: one trial of a :class:`~cosim.core.trial_spec.TrialSpec` with everything it makes —
the core's simulation (``cosim.core.simulation.simulate_trial``: run.h5, the stage files,
summary.json) and what the layers above the core add: the figures (``cosim.views.figures``, Figs.
2-4), the per-trial analyses (``cosim.study.trial_analysis``, ``analysis.json``) and the clips of
the arm (``cosim.views.animate``).

This is the layer that may see figures and analyses; ``cosim.core`` imports nothing of
``cosim.views`` or ``cosim.study`` (docs/architecture.md). ``cosim run``, ``cosim.run``,
``cosim sweep``, ``cosim paper`` and ``cosim tune`` all come here.
"""
from __future__ import annotations

import sys
from functools import partial
from pathlib import Path

from .core.simulation import FinishedTrial, TrialOutputs, simulate_trial, stage_file
from .core.trial_spec import TrialSpec


def run_trial(spec: TrialSpec, out_dir=None, *, resume: bool = False, overwrite: bool = False,
              helper_threads: bool = True, supervise: bool = True) -> dict:
    """Run the trial ``spec`` into ``out_dir`` (default ``results/<config>_seed<seed>``) and return
    its summary: ``simulate_trial`` with the figures, analyses and clips the spec asks for
    (:class:`TrialFigures`). See ``cosim.core.simulation.simulate_trial`` for ``resume``,
    ``overwrite``, ``helper_threads`` and ``supervise``."""
    outputs = TrialFigures(spec) if (spec.figures or spec.analyse or spec.animate) else None
    return simulate_trial(spec, out_dir, outputs=outputs, resume=resume, overwrite=overwrite,
                          helper_threads=helper_threads, supervise=supervise)


class TrialFigures(TrialOutputs):
    """The figures, analyses and clips of a trial (``spec.figures``, ``spec.analyse``,
    ``spec.animate``), made at the points ``simulate_trial`` calls.

    The figures are drawn in a child process forked when the simulation starts
    (``cosim.core.forked.InChildProcess``: it imports matplotlib during the simulation and draws
    Fig. 2 once training has ended, ``cosim.views.figures.FIGURES_AFTER``), niced, while this
    process simulates; the others once the simulation is over, while this one packs the files and
    summarises. The analyses read the files (lazily) once the summary is written; the clips
    (``cosim.views.animate.write_run_clips``) come last, their lines on stderr.
    """

    def __init__(self, spec: TrialSpec):
        self.spec = spec
        self.drawing = None
        self.drawn_early: set[str] = set()

    def columns(self, unit_names) -> dict:
        if not self.spec.figures:
            return {}
        from .views.figures import figure_columns

        return figure_columns(unit_names)

    def before_fork(self) -> None:
        if self.spec.figures:
            from .views import figures

            figures.import_matplotlib()
        if self.spec.analyse:
            from .study import trial_analysis  # noqa: F401

    def start(self, out_dir: Path) -> None:
        if self.spec.figures:
            from .core.forked import InChildProcess
            from .views import figures

            # forked now, it imports matplotlib on the other core while this process simulates;
            # niced, so that the simulation's helper threads come first there
            self.drawing = InChildProcess(partial(figures.make_figures, parallel=True),
                                          prepare=figures.import_matplotlib, nice=10)

    def stage_ended(self, stage: str, writer, out_dir: Path) -> None:
        if self.drawing is None:
            return
        from .views.figures import FIGURES_AFTER

        early = FIGURES_AFTER.get(stage, ())
        if early and writer.kept_run() is not None:     # its figures are drawn while the simulation goes on
            writer.flush()
            self.drawing.submit(writer.kept_run(), out_dir, list(early))
            self.drawn_early.update(early)

    def simulated(self, run, out_dir: Path) -> None:
        if self.drawing is not None:     # drawn while the core packs and summarises
            from .views.figures import FIGURES

            self.drawing.submit(run, out_dir, [name for name in FIGURES if name not in self.drawn_early])

    def finish(self, trial: FinishedTrial) -> dict | None:
        if self.drawing is None and not self.spec.analyse and not self.spec.animate:
            return None
        added = {}
        if self.drawing is not None:
            added["figures"] = sorted(str(p) for paths in self.drawing.result() for p in paths)
        if self.spec.analyse:
            self._analyse(trial)
        if self.spec.animate:
            from .core.record import load_run
            from .views.animate import write_run_clips

            for clip in write_run_clips(load_run(trial.out_dir / "run.h5"), trial.out_dir):
                print(clip.line(), file=sys.stderr)     # stderr keeps cosim run's JSON on stdout clean
        return added

    def _analyse(self, trial: FinishedTrial) -> None:
        from .core.record import load_run
        from .study.trial_analysis import analyse_trial, write_analysis

        spec = trial.spec
        # the analyses read other columns than those kept: the files, lazily
        runs = {"center_out": load_run(trial.out_dir / "run.h5")}
        for stage in spec.stages:
            if stage_file(stage) != "run.h5":
                runs[stage] = load_run(trial.out_dir / stage_file(stage))
        analysis = analyse_trial(runs, trial.protocol, spa_to_m=trial.spa_to_m, seed=spec.seed,
                                 link_lengths=trial.link_lengths, fmu_path=trial.fmu_path,
                                 port_map=trial.port_map, plant_parameters=trial.plant_parameters,
                                 summary=trial.summary)
        analysis.update(config=trial.summary["config"], seed=spec.seed, ablate=list(spec.ablate),
                        stages=list(spec.stages))
        write_analysis(analysis, trial.out_dir / "analysis.json")

    def cancel(self) -> None:
        if self.drawing is not None:
            self.drawing.cancel()
