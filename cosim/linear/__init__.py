"""Linearised loop gain and stability margins of the arm and brain (issue 6); see docs/linear.md.

``cosim linear`` (:func:`main_linear`, :func:`add_linear_parser`) runs the whole analysis;
the pieces: ``operating`` (the loop at rest), ``plant_id`` (the FMU's pulse responses → ERA),
``brain_model`` (the brain's exact lifted linearisation), ``margins`` (python-control analyses
of any loop gain), ``analysis`` (L = −z⁻¹BP, margins, onset, auto-gain), ``validation`` (the
nonlinear sweep), ``plots``, and ``gain`` (``--gain auto``: the loop gain from the margins
and calibration trials, docs/gain.md).
"""
from .cli import add_linear_parser, main_linear

__all__ = ["add_linear_parser", "main_linear"]
