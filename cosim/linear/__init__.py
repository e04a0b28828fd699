"""Linearised loop gain and stability margins of the arm and brain (issue 6); see docs/linear.md."""
