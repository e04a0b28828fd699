"""cosim: a co-simulation of a planar arm FMU and the self-configuring neural feedback loop of
Verduzco-Flores & De Schutter (eLife 2022). The co-simulation master is the only package that
knows both the plant FMU and the brain.

The Python API (implemented in ``cosim.api``; the ``cosim`` command is a thin layer over it):

* :func:`run` — one trial (training, then center-out), a :class:`Result`;
* :func:`run_spec` — one trial of a :class:`TrialSpec` (e.g. ``load(path).spec``: a rerun);
* :func:`load` — the :class:`Result` of a results folder;
* :func:`sweep` — configurations x seeds on Dask, a :class:`Sweep` (``.table()``: pandas);
* ``linear`` — the loop's margins (what ``cosim linear --json`` prints), below;
* :class:`TrialSpec` — the one object that says what a trial is.

>>> import cosim
>>> r = cosim.run(config="static", seed=3, train_targets=2, presentation_s=5, center_out_reps=1,
...               out="r")                                                   # doctest: +SKIP
>>> r.summary["center_out_error_cm"], r.to_xarray()                           # doctest: +SKIP
>>> cosim.load("r").spec == r.spec                                            # doctest: +SKIP
True

``cosim.linear`` is the package of the linearised loop, callable as the function below (the
package and the function share the name):

.. autofunction:: cosim.api.linear
   :no-index:

Everything else is internal by convention. ``import cosim`` imports only the standard library: the
simulation, numba, xarray and matplotlib load when a function needs them.
"""
from . import linear  # noqa: F401 - callable: cosim.linear(...) is cosim.api.linear(...) (see cosim/linear)
from .api import Result, Sweep, load, run, run_spec, sweep
from .core.trial_spec import SpecError, TrialSpec

__all__ = ["Result", "SpecError", "Sweep", "TrialSpec", "linear", "load", "run", "run_spec", "sweep"]
