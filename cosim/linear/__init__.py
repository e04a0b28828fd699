"""Linearised loop gain and stability margins of the arm and brain (issue 6); see docs/linear.md.

Called, ``cosim.linear(config="static", seed=1, plant=None, ...)`` is the Python API's
:func:`cosim.api.linear`: the margins summary ``cosim linear --json`` prints. (The package and the
API function share the name ``cosim.linear``, so the package itself is callable.)

``cosim linear`` (:func:`main_linear`, :func:`add_linear_parser`) runs the whole analysis;
the pieces: ``operating`` (the loop at rest), ``plant_id`` (the FMU's pulse responses → ERA),
``brain_model`` (the brain's exact lifted linearisation), ``margins`` (python-control analyses
of any loop gain), ``analysis`` (L = −z⁻¹BP, margins, onset, auto-gain), ``validation`` (the
nonlinear sweep), ``plots``, and ``gain`` (``--gain auto``: the loop gain from the margins
and calibration trials, docs/gain.md).
"""
import sys
import types

from .cli import add_linear_parser, main_linear

__all__ = ["add_linear_parser", "main_linear"]


class _CallablePackage(types.ModuleType):
    """This package, callable: ``cosim.linear(...)`` is ``cosim.api.linear(...)`` whichever of the
    two the name ``cosim.linear`` was last bound to (importing ``cosim.linear.gain`` binds it to the
    package)."""

    def __call__(self, *args, **kwargs) -> dict:
        from ..api import linear

        return linear(*args, **kwargs)


sys.modules[__name__].__class__ = _CallablePackage
