"""Package discovery (the rest of the metadata is in pyproject.toml).

Every folder with an ``__init__.py`` under brain/, cosim/ and plant_fmu/ is a package, so a new
subpackage needs no entry here; the checkout's ``models/`` (configurations, protocols, port maps)
travels as the data package ``cosim.models`` (pyproject.toml's package-data lists its files).
"""
from setuptools import find_packages, setup

PACKAGES = find_packages(include=["brain", "brain.*", "cosim", "cosim.*", "plant_fmu", "plant_fmu.*"])

setup(packages=[*PACKAGES, "cosim.models"], package_dir={"cosim.models": "models"})
