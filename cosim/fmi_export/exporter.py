"""``cosim export-brain``: package the brain of one configuration and seed as an FMI 2.0
Co-Simulation FMU (pythonfmu), and write an SSP system that wires it to a plant FMU.

The FMU holds a generated script: a subclass of ``cosim.fmi_export.slave.BrainSlave`` with the
export's parameter defaults, under a module name unique to the export (``cosim_brain_<config>_
<random hex>``). Two FMUs whose scripts shared a module name would collide in one process: the
embedded interpreter imports a module once, so the second FMU would silently run the first one's
class. The FMU runs in a Python environment where ``cosim`` is installed (it is not a standalone
binary): pythonfmu's library embeds or joins the interpreter and imports ``cosim.fmi_export.slave``.

The SSP system (``write_ssp``) is a folder, or a zipped ``.ssp``, holding ``SystemStructure.ssd``,
the brain FMU and a copy of the plant FMU: the plant's 18 afferent outputs feed the brain's
inputs, the brain's 6 α outputs the plant's motor inputs (through the plant's port map, scale and
offset as SSP linear transformations), the plant starts at the trial's start pose with the
configuration's plant parameters, and the brain's S_P inputs hold the S_P pattern of a fixed hand
target (``cosim.core.trial_setup.target_pattern``). Its default experiment is libcosim's fixed-step
algorithm with the base step h.
"""
from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..core.portmap import AFFERENT_NAMES, INPUT_NAMES

SP_NAMES = tuple(f"S_P_{i}" for i in range(6))
"""FMI names of the brain FMU's S_P target pattern inputs."""

SSD_NAME = "SystemStructure.ssd"
BRAIN_ELEMENT = "brain"
PLANT_ELEMENT = "plant"


class ExportError(ValueError):
    """The brain cannot be exported as asked (bad option, missing pythonfmu)."""


def _require_pythonfmu():
    try:
        from pythonfmu import FmuBuilder
    except ImportError:
        raise ExportError("exporting the brain needs pythonfmu: pip install 'cosim[test]' "
                          "(or pip install pythonfmu)") from None
    return FmuBuilder


def _config_parameter(config) -> str:
    """The ``config`` parameter's value: a name as given, a TOML file as an absolute path (the
    FMU resolves it with ``brain.load_config`` when it builds the network)."""
    path = Path(str(config))
    return str(path.resolve()) if path.suffix == ".toml" and path.is_file() else str(config)


def export_brain(config="spinal", seed: int = 1, out=None, *, gain: float = 1.0,
                 overwrite: bool = False) -> Path:
    """Write the brain FMU of ``config`` and ``seed`` (default ``brain_<config>_seed<N>.fmu``);
    return its path. ``gain``: the slope multiplier k of M and S_A (``Network.set_gain(k, k)``).
    An existing ``out`` is refused unless ``overwrite``."""
    from brain import load_config

    from ..core.loop import initial_alpha
    from ..core.trial_setup import loop_config, trial_network

    builder = _require_pythonfmu()
    cfg = load_config(config)
    if not (gain > 0 and gain < float("inf")):
        raise ExportError(f"--gain must be finite and > 0, got {gain}")
    out = Path(out) if out is not None else Path(f"brain_{cfg.name}_seed{seed}.fmu")
    if out.suffix != ".fmu":
        raise ExportError(f"{out}: the FMU file name must end in .fmu")
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; use --overwrite to replace it")
    if out.is_dir():
        raise IsADirectoryError(f"{out} is a folder")
    net = trial_network(loop_config(cfg), seed, gain=gain)
    delays = cfg["delays"]
    export = {"config": _config_parameter(config), "seed": int(seed), "gain": float(gain),
              "afferent_delay": float(delays["afferent"]), "motor_delay": float(delays["motor"]),
              "block_dt": float(net.block_dt),
              "sp_start": [float(v) for v in net.activities[net.populations["S_P"]]],
              "alpha_start": [float(v) for v in initial_alpha(net)]}
    tag = re.sub(r"\W", "_", cfg.name)
    module = f"cosim_brain_{tag}_{uuid.uuid4().hex[:12]}"
    class_name = f"brain_{tag}_seed{seed}"
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim-brain-fmu-") as work:
        script = Path(work) / f"{module}.py"
        script.write_text(_script(class_name, cfg.name, seed, export))
        built = Path(work) / "build" / f"{class_name}.fmu"
        try:
            builder.build_FMU(script, dest=built, canHandleVariableCommunicationStepSize=False)
        finally:
            # the builder imports the script and leaves its folder on sys.path
            sys.modules.pop(module, None)
            while work in sys.path:
                sys.path.remove(work)
        shutil.move(str(built), out)
    return out


def _script(class_name: str, config_name: str, seed: int, export: dict) -> str:
    return (f'"""The brain FMU of configuration {config_name}, seed {seed}, written by `cosim export-brain`.\n\n'
            "All the work is done by cosim.fmi_export.slave.BrainSlave, from the installed cosim package.\n"
            '"""\n'
            "from cosim.fmi_export.slave import BrainSlave\n\n\n"
            f"class {class_name}(BrainSlave):\n"
            f"    export = {json.dumps(export)}\n")


def write_ssp(path, brain_fmu, *, plant_fmu=None, port_map=None, target_xy=None, stop_time: float | None = None,
              overwrite: bool = False) -> Path:
    """Write the SSP system of ``brain_fmu`` (from ``export_brain``) and a plant FMU (default
    ``models/arm6.fmu``) into the folder ``path``, or into a zipped archive when ``path`` ends in
    ``.ssp``; return ``path``.

    ``target_xy``: the fixed hand target whose S_P pattern the brain's S_P inputs hold (default:
    the protocol's center-out center). ``stop_time``: the default experiment's stop time (s).
    """
    from brain import load_config

    from ..core.plant import Plant
    from ..core.protocols import load_protocol
    from ..core.trial_setup import START_POSE, loop_config, target_pattern, trial_network

    path, brain_fmu = Path(path), Path(brain_fmu)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path} exists; use --overwrite to replace it")
    export = read_export(brain_fmu)
    target_xy = tuple(load_protocol().center if target_xy is None else target_xy)
    cfg = load_config(export["config"])
    plant_parameters = dict(cfg.values.get("plant", {}))
    plant = Plant(plant_fmu, port_map, start_pose=START_POSE, parameters=plant_parameters)
    try:
        net = trial_network(loop_config(cfg), export["seed"], gain=export["gain"])
        sp = target_pattern(net, plant, target_xy, plant_parameters)
        plant_path, pm = plant.fmu_path, plant.port_map
        types = {v.name: v.type for v in plant.model_description.modelVariables}
        start = {signal.variable: signal.scale * float(q) + signal.offset
                 for signal, q in zip(pm.start_pose or (), START_POSE)}
    finally:
        plant.close()
    plant_values = {name: (types.get(name, "Real"), value)
                    for name, value in {**start, **plant_parameters}.items()}
    brain_values = {name: ("Real", float(v)) for name, v in zip(SP_NAMES, sp)}
    ssd = _ssd(brain_fmu.name, plant_path.name, pm, plant_values, brain_values,
               export["block_dt"], stop_time, target_xy)
    if path.exists():
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    if path.suffix == ".ssp":
        path.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_NAME, ssd)
            archive.write(brain_fmu, brain_fmu.name)
            archive.write(plant_path, plant_path.name)
    else:
        path.mkdir(parents=True)
        (path / SSD_NAME).write_text(ssd)
        if brain_fmu.resolve() != (path / brain_fmu.name).resolve():
            shutil.copy2(brain_fmu, path / brain_fmu.name)
        shutil.copy2(plant_path, path / plant_path.name)
    return path


def read_export(brain_fmu) -> dict:
    """The parameter defaults recorded in a brain FMU by ``export_brain`` (from its script)."""
    brain_fmu = Path(brain_fmu)
    try:
        with zipfile.ZipFile(brain_fmu) as archive:
            module = archive.read("resources/slavemodule.txt").decode().strip()
            text = archive.read(f"resources/{module}.py").decode()
    except (OSError, KeyError, zipfile.BadZipFile):
        raise ExportError(f"{brain_fmu} is not a brain FMU written by `cosim export-brain`") from None
    match = re.search(r"^    export = (\{.*\})$", text, re.MULTILINE)
    if match is None:
        raise ExportError(f"{brain_fmu} is not a brain FMU written by `cosim export-brain`")
    return json.loads(match.group(1))


def _ssv(kind: str, value) -> str:
    """A parameter value as SSP writes it: shortest round-trip decimal, true/false, integer."""
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def _ssd(brain_source: str, plant_source: str, pm, plant_values: dict, brain_values: dict, h: float,
         stop_time, target_xy) -> str:
    """The SystemStructureDescription (SSP 1.0) text with libcosim's fixed-step annotation."""
    a = quoteattr
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"',
             '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
             '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"',
             '    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"',
             '    name="brain_and_plant" version="1.0">',
             f'  <ssd:System name="closed_loop" description={a(f"brain and plant, S_P target {target_xy}")}>',
             '    <ssd:Elements>']

    def element(name, source, connectors, values):
        lines.append(f'      <ssd:Component name={a(name)} source={a(source)}>')
        lines.append('        <ssd:Connectors>')
        for connector, kind in connectors:
            lines.append(f'          <ssd:Connector name={a(connector)} kind="{kind}"><ssc:Real/></ssd:Connector>')
        lines.append('        </ssd:Connectors>')
        if values:
            lines.extend(['        <ssd:ParameterBindings>', '          <ssd:ParameterBinding>',
                          '            <ssd:ParameterValues>',
                          f'              <ssv:ParameterSet version="1.0" name="{name}_start">',
                          '                <ssv:Parameters>'])
            for key, (kind, value) in values.items():
                lines.append(f'                  <ssv:Parameter name={a(key)}><ssv:{kind} value="{_ssv(kind, value)}"/>'
                             '</ssv:Parameter>')
            lines.extend(['                </ssv:Parameters>', '              </ssv:ParameterSet>',
                          '            </ssd:ParameterValues>', '          </ssd:ParameterBinding>',
                          '        </ssd:ParameterBindings>'])
        lines.append('      </ssd:Component>')

    kinematics = [s for s in pm.kinematics if s.name in ("hand_x", "hand_y")]
    element(BRAIN_ELEMENT, brain_source,
            [(n, "input") for n in AFFERENT_NAMES] + [(n, "input") for n in SP_NAMES]
            + [(n, "output") for n in INPUT_NAMES], brain_values)
    element(PLANT_ELEMENT, plant_source,
            [(s.variable, "output") for s in pm.afferents] + [(s.variable, "input") for s in pm.inputs]
            + [(s.variable, "output") for s in kinematics], plant_values)
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']

    def connection(start, start_connector, end, end_connector, signal):
        tail = "/>" if signal.is_identity else (
            f'><ssc:LinearTransformation factor="{signal.scale!r}" offset="{signal.offset!r}"/></ssd:Connection>')
        lines.append(f'      <ssd:Connection startElement="{start}" startConnector={a(start_connector)} '
                     f'endElement="{end}" endConnector={a(end_connector)}{tail}')

    for signal in pm.afferents:     # master value = scale * FMU value + offset
        connection(PLANT_ELEMENT, signal.variable, BRAIN_ELEMENT, signal.name, signal)
    for signal in pm.inputs:        # FMU value = scale * brain value + offset
        connection(BRAIN_ELEMENT, signal.name, PLANT_ELEMENT, signal.variable, signal)
    stop = "" if stop_time is None else f' stopTime="{float(stop_time)!r}"'
    lines += ['    </ssd:Connections>', '  </ssd:System>',
              f'  <ssd:DefaultExperiment startTime="0.0"{stop}>',
              '    <ssd:Annotations>',
              '      <ssc:Annotation type="com.opensimulationplatform">',
              f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{float(h)!r}"/></osp:Algorithm>',
              '      </ssc:Annotation>',
              '    </ssd:Annotations>',
              '  </ssd:DefaultExperiment>',
              '</ssd:SystemStructureDescription>', '']
    return "\n".join(lines)
