"""How a trial sets up its brain, its targets and its plant's interface: the building blocks that
the trial (:mod:`cosim.core.simulation`), ``cosim linear``, ``--gain auto``, the direction fields
and the brain FMU (``cosim export-brain``) share, so that each builds the brain and the S_P
targets exactly as a trial does.

* :func:`loop_config`: the configuration with its plant-side delays shortened by the exchange's
  hold; :func:`trial_network`: the brain at slope multiplier k;
* :func:`target_pattern` / :func:`target_patterns`: the S_P pattern of a hand target (notes §3.8);
* :func:`plant_port_map`: the map a trial's plant runs through (``--plant-param``, calibration);
  :func:`spec_port_map`: the same for a ``TrialSpec``;
* :func:`spa_to_m_matrix`: the realised S_PA -> M weights (the predicted PDs).
"""
from __future__ import annotations

import math
import platform
from importlib import metadata
from pathlib import Path

import numpy as np

from brain.config import with_overrides

START_POSE = (0.0, math.pi / 2)


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages whose behaviour the results depend on."""
    versions = {"python": platform.python_version()}
    for name in ("cosim", "numpy", "scipy", "numba", "fmpy", "h5py", "control", "matplotlib"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def target_patterns(net, schedule, plant, plant_parameters=None) -> dict:
    """S_P pattern of every distinct target of the schedule (notes §3.8).

    The pose comes from the plant's own kinematics and the II afferents at rest with the hand on
    the target from the plant FMU itself (instantiated at that pose), so a swapped plant gets
    patterns consistent with its own geometry; the brain maps them through A and S_A.
    """
    patterns = {}
    for pres in schedule:
        key = pres.target_xy
        if key not in patterns:
            patterns[key] = target_pattern(net, plant, key, plant_parameters)
    return patterns


def target_pattern(net, plant, target_xy, plant_parameters=None) -> np.ndarray:
    """S_P pattern of one hand target (x, y): ``net.sp_pattern_from_II`` of the II afferents of
    the plant at rest with the hand on the target (see ``target_patterns``)."""
    pose = plant.inverse_kinematics(*target_xy)
    from .plant import rest_afferents

    afferents = rest_afferents(pose, plant.fmu_path, parameters=plant_parameters,
                               port_map=plant.port_map)
    return np.asarray(net.sp_pattern_from_II(afferents[12:18]), dtype=float)


def loop_config(cfg, block_dt: float | None = None):
    """The brain configuration with its plant-side delays shortened by the exchange's hold.

    ``delays.afferent`` and ``delays.motor`` in the configuration are the paper's transmission
    delays (20 ms). Across the 10 ms exchange each signal is also held for one interval, which adds
    h/2 on average; the brain applies the rest (see ``cosim.core.loop``).
    """
    from .loop import exchange_hold_compensation  # numba: only where a loop is built

    h = cfg["timing"]["block"] if block_dt is None else block_dt
    delays = cfg["delays"]
    return with_overrides(cfg, delays__afferent=exchange_hold_compensation(delays["afferent"], h),
                          delays__motor=exchange_hold_compensation(delays["motor"], h))


def trial_network(cfg, seed: int, *, ablate=frozenset(), gain: float = 1.0,
                  noise_ahead: bool = True):
    """The brain of a trial: ``Network(cfg, seed)`` with the slope multiplier k of M and S_A
    (``Network.set_gain(k, k)``). ``cfg`` is the ``loop_config`` of the configuration."""
    from brain import Network

    net = Network(cfg, seed=seed, ablate=ablate, noise_ahead=noise_ahead)
    net.set_gain(gain, gain)
    return net


def default_out_dir(config, seed: int) -> Path:
    """A trial's results folder when none is given: ``results/<configuration>_seed<N>``, the
    configuration's name read without loading it (a TOML path gives its file name)."""
    if isinstance(config, (str, Path)) and Path(str(config)).suffix == ".toml":
        name = Path(str(config)).stem
    else:
        name = getattr(config, "name", None) or str(config)
    return Path("results") / f"{name}_seed{seed}"


def plant_port_map(plant, port_map, user_parameters, protocol, config_parameters=None, *, calibrate: bool = True,
                   report=None):
    """The port map a plant runs through, before a configuration's own ``[motor] alpha_scale``
    (``cosim.core.portmap.config_port_map``): ``port_map`` (None: the FMU's default map), with
    ``user_parameters`` (``--plant-param``, NAME -> value) joined to its ``[parameters]``
    (``cosim.core.calibration.map_with_parameters``: checked against the FMU, one line naming a bad
    one; written once per content in the user cache, so every process of a study opens the plant
    with them), then, with ``calibrate``, the calibrated map when the plant needs one
    (``cosim.core.calibration.auto_calibrated``: cached; ``config_parameters``: a configuration's
    ``[plant]`` table, set on the plant beside the map's; ``protocol``: whose workspace is
    measured). A trial of a ``TrialSpec`` (:func:`spec_port_map`), the gain choice and ``cosim
    linear`` / ``calibrate`` all resolve their plant here. ``report(line)`` is told of a
    calibration once per process and map."""
    from .calibration import auto_calibrated, map_with_parameters

    if user_parameters:
        port_map = str(map_with_parameters(plant, port_map, dict(user_parameters)))
    if not calibrate:
        return port_map
    lines: list[str] = []
    calibrated = auto_calibrated(plant, port_map, config_parameters, protocol, report=lines.append)
    if report is not None and lines and calibrated not in _REPORTED_MAPS:
        for line in lines:
            report(line)
        _REPORTED_MAPS.add(calibrated)
    return calibrated


_REPORTED_MAPS: set = set()


def spec_port_map(spec, protocol=None, plant_parameters=None, *, report=None):
    """:func:`plant_port_map` of the trial ``spec`` (a ``TrialSpec``): its plant, map and
    ``--plant-param`` values, its configuration's ``[plant]`` table (``plant_parameters``: that
    table when the caller has read it already), calibrated unless ``spec.calibrate`` is false;
    ``protocol``: default ``spec.load_protocol()``. A given plant is validated first
    (``validate_plant``: a file that is no FMU, or misses a mapped variable, fails here in one line).
    The one place a trial, a gain choice, a sweep and ``cosim paper`` resolve a plant's map."""
    if plant_parameters is None:
        from brain import load_config

        plant_parameters = dict(load_config(spec.config).values.get("plant", {}))
    if spec.plant is not None:
        from plant_fmu.build import resolve_fmu_path

        from .portmap import validate_plant

        validate_plant(resolve_fmu_path(spec.plant), spec.port_map)
    return plant_port_map(spec.plant, spec.port_map, spec.plant_parameters, protocol or spec.load_protocol(),
                          plant_parameters, calibrate=spec.calibrate, report=report)


def spa_to_m_matrix(net) -> np.ndarray:
    """The realised S_PA -> M weights W[j, s] (M unit j, S_PA unit s) of a network, (n_M, n_SPA).

    Read from ``Network.synapse_table`` and ``Network.weights`` (current values, so the learned
    weights of configuration 2); pairs without a synapse are 0.
    """
    m_units = [net.unit_names[i] for i in net.populations["M"]]
    spa_units = [net.unit_names[i] for i in net.populations["S_PA"]]
    row = {name: j for j, name in enumerate(m_units)}
    col = {name: s for s, name in enumerate(spa_units)}
    table = net.synapse_table()
    w = np.zeros((len(m_units), len(spa_units)))
    for pre, post, value in zip(table["pre"], table["post"], net.weights):
        if pre in col and post in row:
            w[row[post], col[pre]] += value
    return w
