"""The plant FMU adapter: one :class:`Plant` is one instance of a plant FMU (default
``models/arm6.fmu``) seen through its port map (:mod:`cosim.core.portmap`).

The hot path is compiled: ``cosim.core.fmi_compiled.fmi_exchange`` (fmi2SetReal, fmi2DoStep,
fmi2GetReal through the FMU's own function pointers, the map's scale and offset, the non-finite
check) and ``fmi_record`` are numba functions that take :attr:`Plant.fmi_arrays`: the function addresses,
the instance, the value references and the buffers, scales and offsets built once from the port map.
:meth:`Plant.exchange` calls it for one exchange; the master (:mod:`cosim.core.loop`) calls it from
its own compiled loop, with the brain, for many. fmpy loads the FMU and reads its model description;
everything outside the exchange goes through its ctypes bindings. Nothing here knows the brain.
"""
from __future__ import annotations

import atexit
import ctypes
import math
import shutil
import tempfile
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
    fmi2LastSuccessfulTime,
    fmi2Real,
)

from plant_fmu.build import built_variant, resolve_fmu_path

from .fmi_layout import (
    DO_STEP_FAILED,
    FI_RECORD_INDEX,
    GET_REAL_FAILED,
    NON_FINITE_AFFERENTS,
)
from .plant_parameters import check_parameters
from .plant_watch import in_call
from .portmap import (  # noqa: F401 - the names are part of this module's API
    AFFERENT_NAMES,
    DRAWING_NAMES,
    INPUT_NAMES,
    N_MUSCLES,
    RECORDED_OUTPUT_NAMES,
    PlantCapabilities,
    PlantError,
    PlantReport,
    PlantValidationError,
    PlantWarning,
    PortMap,
    Signal,
    load_port_map,
    validate_plant,
    warn_about,
)

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
DEFAULT_START_POSE = (0.0, math.pi / 2)

# --- extraction, cached by FMU path and modification time ---------------------------------------
_EXTRACTED: dict[tuple[str, int], tuple[str, object]] = {}
_EXTRACT_ROOT: list[Path] = []


def _cleanup_extracted() -> None:
    for root in _EXTRACT_ROOT:
        shutil.rmtree(root, ignore_errors=True)


atexit.register(_cleanup_extracted)


def _extracted(fmu_path: Path) -> tuple[str, object]:
    key = (str(fmu_path.resolve()), fmu_path.stat().st_mtime_ns)
    if key not in _EXTRACTED:
        if not _EXTRACT_ROOT:
            _EXTRACT_ROOT.append(Path(tempfile.mkdtemp(prefix="arm6-fmu-")))
        target = tempfile.mkdtemp(dir=_EXTRACT_ROOT[0])
        try:
            unzip_dir = extract(str(fmu_path), unzipdir=target)
        except Exception as error:
            raise PlantError(f"{fmu_path} is not a readable FMU: it is not a zip archive "
                             f"({_without(error, target)}); {_fmu_hint(fmu_path)}") from None
        if not (Path(unzip_dir) / "modelDescription.xml").is_file():
            raise PlantError(f"{fmu_path} is not a readable FMU: the archive holds no "
                             f"modelDescription.xml; {_fmu_hint(fmu_path)}")
        try:
            # validate_plant has reported fmpy's schema findings (warnings for third-party FMUs)
            description = read_model_description(unzip_dir, validate=False)
        except Exception as error:
            raise PlantError(f"{fmu_path} is not a readable FMU: its modelDescription.xml cannot "
                             f"be read ({type(error).__name__}: {_without(error, target)}); "
                             f"{_fmu_hint(fmu_path)}") from None
        if description.coSimulation is None:
            raise PlantError(f"{fmu_path} is not a Co-Simulation FMU")
        _EXTRACTED[key] = (unzip_dir, description)
    return _EXTRACTED[key]


def _fmu_hint(fmu_path: Path, broken: str = "archive") -> str:
    """What to do about an unusable FMU: ours are rebuilt; another one's maker must fix it.
    ``broken``: "archive" (not an FMU at all) or "binary" (its shared library does not load)."""
    if built_variant(fmu_path) is not None:
        return "rebuild it with `cosim build-fmu --force`"
    if broken == "binary":
        return ("its shared library is damaged or not built for this machine (linux64); ask its "
                "maker for a working linux64 Co-Simulation build")
    return ("an FMI 2.0 FMU is a zip archive with modelDescription.xml and binaries/linux64/; "
            "check the file or ask its maker for a linux64 Co-Simulation build")


def _without(error: BaseException, unzip_dir) -> str:
    """An error's text with the temporary extraction folder left out (it names nothing the user
    has: paths inside it are shown relative to the FMU archive)."""
    text = str(error)
    for prefix in (str(Path(unzip_dir).resolve()), str(unzip_dir)):
        text = text.replace(prefix + "/", "").replace(prefix, "the FMU")
    return text


def forward_kinematics(q1: float, q2: float, L1: float = 0.3, L2: float = 0.3) -> tuple[float, float]:
    """Hand position (x, y) = (L1 cos q1 + L2 cos(q1+q2), L1 sin q1 + L2 sin(q1+q2)) (notes 1.1)."""
    return (L1 * math.cos(q1) + L2 * math.cos(q1 + q2), L1 * math.sin(q1) + L2 * math.sin(q1 + q2))


def inverse_kinematics(x: float, y: float, L1: float = 0.3, L2: float = 0.3) -> tuple[float, float]:
    """Joint angles putting the hand at (x, y), elbow-up branch with q2 > 0 (notes 1.2):
    q2 = pi - arccos((L1^2 + L2^2 - R^2) / (2 L1 L2)),  q1 = atan2(y, x) - arcsin((L2/R) sin q2)."""
    r_squared = x * x + y * y
    r = math.sqrt(r_squared)
    if r > L1 + L2 or r < abs(L1 - L2) or r == 0.0:
        raise ValueError(f"the hand cannot reach ({x}, {y}) with L1 = {L1}, L2 = {L2}")
    q2 = math.pi - math.acos((L1 * L1 + L2 * L2 - r_squared) / (2.0 * L1 * L2))
    q1 = math.atan2(y, x) - math.asin((L2 / r) * math.sin(q2))
    return q1, q2


class PlantState:
    """An FMU state captured by :meth:`Plant.get_state`; valid until its plant is closed."""

    __slots__ = ("_pointer", "time", "_owner")

    def __init__(self, pointer: fmi2FMUstate, time: float, owner: Plant):
        self._pointer = pointer
        self.time = time
        self._owner = owner


class _Channel:
    """Mapped signals as the hot path uses them: value references (a ctypes array and a uint32
    view of it), one float64 buffer with its ctypes pointer, and scale/offset arrays (None when
    every signal is 1 * x + 0)."""

    __slots__ = ("signals", "labels", "count", "vr", "vr_array", "values", "pointer", "scale", "offset")

    def __init__(self, plant: Plant, signals: Sequence[Signal]):
        self.signals = tuple(signals)
        self.labels = tuple(s.name if s.name == s.variable else f"{s.name} (FMU {s.variable!r})" for s in signals)
        self.count = len(signals)
        self.vr = (ctypes.c_uint * max(1, self.count))(*[plant._variable(s.variable).valueReference
                                                         for s in signals])
        self.values = np.zeros(self.count, dtype=np.float64)
        self.pointer = self.values.ctypes.data_as(ctypes.POINTER(fmi2Real))
        affine = not all(s.is_identity for s in signals)
        self.scale = np.array([s.scale for s in signals]) if affine else None
        self.offset = np.array([s.offset for s in signals]) if affine else None
        self.vr_array = np.frombuffer(self.vr, dtype=np.uint32)


class Plant:
    """One instance of a plant FMU through its port map (default: ``models/arm6.fmu`` with
    ``models/portmaps/arm6.toml``).

    ``fmu_path``: the FMU (None: ``models/arm6.fmu``; ``models/arm6.fmu`` and
    ``models/arm6_alt.fmu`` are built first when missing or stale). ``port_map``: a TOML path or a
    :class:`~cosim.core.portmap.PortMap` (None: ``models/portmaps/<FMU name>.toml`` if it exists, else
    the arm6 map). The FMU is validated against the map first (:func:`validate_plant`); problems
    raise :class:`PlantValidationError` listing all of them, minor ones are :class:`PlantWarning`.

    Parameters are set before initialisation (``parameters`` maps FMU variable names to values;
    for arm6 see ``plant_fmu/variables.py``). ``start_pose`` = (q_shoulder, q_elbow) sets the
    initial pose through the map's ``geometry.start_pose`` parameters (None: the FMU's own start
    values); arm6's bag fibres start at their resting steady state there, tensions and Ib at 0.

    ``capabilities`` (:class:`~cosim.core.portmap.PlantCapabilities`) says what the FMU can do:
    callers pick their fallback from it (``cosim linear`` without ``can_get_and_set_state``).
    """

    AFFERENT_NAMES = AFFERENT_NAMES
    INPUT_NAMES = INPUT_NAMES
    RECORDED_OUTPUT_NAMES = RECORDED_OUTPUT_NAMES
    # slots keep attribute access on the hot path specialised (an instance dict of this many keys
    # is no longer key-shared and every lookup gets slower)
    __slots__ = (
        "fmu_path", "report", "port_map", "capabilities", "model_description", "link_lengths", "parameters",
        "_closed", "_states", "_variables", "_fixed_step", "_messages", "_fmu", "_logger", "_callbacks",
        "_dll", "_c", "_get_real", "_time",
        "_input_channel", "_inputs",
        "_afferent_channel", "_afferent_vr", "_afferent_values", "_afferent_ptr",
        "_record_channel", "_record_row",
        "_drawing_channel", "fmi_arrays", "_fmi_exchange", "_fmi_record", "__weakref__",
    )

    def __init__(self, fmu_path: str | Path | None = None, port_map: str | Path | PortMap | None = None, *,
                 start_pose: tuple[float, float] | None = None,
                 parameters: Mapping[str, float | bool | int] | None = None, instance_name: str = "arm"):
        self._closed = True
        self._states: list[PlantState] = []
        self.fmu_path = resolve_fmu_path(fmu_path)
        if not self.fmu_path.is_file():
            raise PlantError(f"no FMU at {self.fmu_path}; build it with `cosim build-fmu` or check the path")
        unzip_dir, description = _extracted(self.fmu_path)
        self.report: PlantReport = validate_plant(self.fmu_path, port_map)
        if id(self.report) not in _WARNED:
            _WARNED.add(id(self.report))
            warn_about(self.report)
        self.port_map: PortMap = self.report.port_map
        self.capabilities: PlantCapabilities = self.report.capabilities
        self.model_description = description
        # the map's [parameters] under the caller's, each checked against the FMU (one-line errors)
        self.parameters: dict[str, float | bool | int] = check_parameters(
            {**dict(self.port_map.parameters), **dict(parameters or {})}, description, self.fmu_path)
        self._variables = {v.name: v for v in description.modelVariables}
        self._fixed_step = None if self.capabilities.variable_step_size else math.nan
        self._messages: deque[str] = deque(maxlen=20)
        try:
            self._fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzip_dir,
                                  modelIdentifier=description.coSimulation.modelIdentifier,
                                  instanceName=instance_name)
        except Exception as error:   # fmpy raises a bare Exception when dlopen fails
            library = f"binaries/linux64/{description.coSimulation.modelIdentifier}.so"
            reason = _without(error, unzip_dir).replace(f"Failed to load shared library {library}. ", "")
            raise PlantError(f"{self.fmu_path}: cannot load its binary {library} ({reason}); "
                             f"{_fmu_hint(self.fmu_path, 'binary')}") from None
        self._callbacks = self._make_callbacks()
        try:
            with in_call("fmi2Instantiate", 0.0):
                self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as error:
            raise PlantError(f"could not instantiate the plant FMU: {error}{self._log_tail()}") from error
        self._closed = False
        try:
            self._build_channels()
            self._time = 0.0
            with in_call("fmi2SetupExperiment/fmi2EnterInitializationMode", 0.0):
                self._check(self._dll.fmi2SetupExperiment(self._c, 0, 0.0, 0.0, 0, 0.0),
                            "fmi2SetupExperiment")
            values = dict(self.parameters)
            if start_pose is not None:
                if self.port_map.start_pose is None:
                    raise PlantError(f"cannot start {self.fmu_path} at a pose: its port map "
                                     f"{self.port_map.source} gives no geometry.start_pose parameters")
                for signal, q in zip(self.port_map.start_pose, start_pose):
                    values.setdefault(signal.variable, signal.scale * float(q) + signal.offset)
            self._set_values(values)
            with in_call("fmi2SetupExperiment/fmi2EnterInitializationMode", 0.0):
                self._check(self._dll.fmi2EnterInitializationMode(self._c), "fmi2EnterInitializationMode")
                self._check(self._dll.fmi2ExitInitializationMode(self._c), "fmi2ExitInitializationMode")
            self.link_lengths: tuple[float, float] | None = self._read_link_lengths()
        except BaseException:
            self.close()
            raise

    # --- plumbing ----------------------------------------------------------------------------------
    def _build_channels(self) -> None:
        # raw ctypes functions (argtypes set by fmpy): they return the status instead of raising,
        # so errors can carry the FMU's logged message
        dll = self._dll = self._fmu.dll
        self._c = self._fmu.component
        self._get_real = dll.fmi2GetReal
        pm = self.port_map
        inputs = self._input_channel = _Channel(self, pm.inputs)
        afferents = self._afferent_channel = _Channel(self, pm.afferents)
        record = self._record_channel = _Channel(self, pm.kinematics)
        self._drawing_channel = _Channel(self, pm.drawing)
        # the compiled exchange's arrays (their layout: cosim.core.fmi_layout); the channels' buffers become views into
        # ``floats``, so that the Python side (afferents(), error messages) reads the same values
        channels = (inputs, afferents, record)
        address = [ctypes.cast(f, ctypes.c_void_p).value for f in (dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal)]
        header = [*address, int(self._c), *(c.count for c in channels), *(c.scale is not None for c in channels)]
        index = [RECORDED_OUTPUT_NAMES.index(s.name) for s in pm.kinematics]  # unmapped ones stay NaN
        ints = np.array(header + [0] * (FI_RECORD_INDEX - len(header)) + index, dtype=np.int64)
        vrs = np.concatenate([c.vr_array[:c.count] for c in channels]).astype(np.uint32)
        parts = []
        for c in channels:
            parts += [c.values, np.ones(c.count) if c.scale is None else c.scale,
                      np.zeros(c.count) if c.offset is None else c.offset]
        floats = np.concatenate(parts + [np.full(len(RECORDED_OUTPUT_NAMES), np.nan)])
        at = 0
        for c in channels:
            c.values = floats[at:at + c.count]
            c.pointer = c.values.ctypes.data_as(ctypes.POINTER(fmi2Real))
            at += 3 * c.count
        self._record_row = floats[at:]
        self.fmi_arrays = (ints, vrs, floats)
        from .fmi_compiled import fmi_exchange, fmi_record  # numba: loaded with the first plant

        self._fmi_exchange, self._fmi_record = fmi_exchange, fmi_record
        self._inputs = inputs.values
        self._afferent_vr, self._afferent_values, self._afferent_ptr = afferents.vr, afferents.values, \
            afferents.pointer

    def _read_link_lengths(self) -> tuple[float, float] | None:
        pair = self.port_map.link_lengths
        if pair is None:
            return None
        lengths = []
        for signal in pair:
            raw = signal.variable if signal.is_constant else float(self.get(signal.variable)[0])
            lengths.append(signal.scale * raw + signal.offset)
        if not all(math.isfinite(v) and v > 0 for v in lengths):
            raise PlantError(f"{self.fmu_path}: the link lengths of its port map ({pair[0].where}) are "
                             f"{lengths}, not positive lengths in metres")
        return lengths[0], lengths[1]

    def _make_callbacks(self) -> fmi2CallbackFunctions:
        messages = self._messages

        def logger(_env, instance_name, status, category, message):
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            messages.append(f"[{label}] {message.decode('utf-8', 'replace')}")

        callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)  # kept alive for the instance's lifetime
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:
            from fmpy.logging import addLoggerProxy  # formats the variadic arguments in C

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # without the proxy the FMU's pre-formatted messages still arrive
            pass
        return callbacks

    def _log_tail(self) -> str:
        return ("\nFMU log:\n  " + "\n  ".join(self._messages)) if self._messages else ""

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            raise PlantError(f"{what} returned {_STATUS[status] if status < len(_STATUS) else status}"
                             f"{self._log_tail()}")

    def _variable(self, name: str):
        try:
            return self._variables[name]
        except KeyError:
            raise PlantError(f"the plant FMU has no variable named {name!r}") from None

    def _real_buffer(self, names) -> tuple[ctypes.Array, np.ndarray]:
        refs = [self._variable(n).valueReference for n in names]
        return (ctypes.c_uint * len(refs))(*refs), np.zeros(len(refs), dtype=np.float64)

    def _set_values(self, values: Mapping[str, float | bool | int]) -> None:
        with in_call("fmi2Set* (parameters)", getattr(self, "_time", 0.0)):
            self._set_values_unwatched(values)

    def _set_values_unwatched(self, values: Mapping[str, float | bool | int]) -> None:
        for name, value in values.items():
            variable = self._variable(name)
            vr = (ctypes.c_uint * 1)(variable.valueReference)
            if variable.type == "Real":
                status = self._dll.fmi2SetReal(self._c, vr, 1, (fmi2Real * 1)(float(value)))
            elif variable.type == "Boolean":
                status = self._dll.fmi2SetBoolean(self._c, vr, 1, (ctypes.c_int * 1)(1 if value else 0))
            elif variable.type == "Integer":
                if int(value) != value:
                    raise PlantError(f"{name} is an Integer variable, got {value!r}")
                status = self._dll.fmi2SetInteger(self._c, vr, 1, (ctypes.c_int * 1)(int(value)))
            else:
                raise PlantError(f"{name} has unsupported type {variable.type}")
            self._check(status, f"setting {name} = {value!r}")

    def _ensure_open(self) -> None:
        if self._closed:
            raise PlantError("the plant has been closed")

    def _read(self, vr, count, pointer) -> None:
        with in_call("fmi2GetReal", self._time):
            status = self._get_real(self._c, vr, count, pointer)
        if status > 1:
            self._check(status, "fmi2GetReal")

    def _raise_on_nan(self, values: np.ndarray, names) -> None:
        bad = [names[i] for i in np.flatnonzero(~np.isfinite(values))]
        raise PlantError(f"the plant FMU returned non-finite values for {', '.join(bad)} at t = {self._time}"
                         f"{self._log_tail()}")

    # --- simulation ------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Current simulation time [s]."""
        return self._time

    def exchange(self, alpha: np.ndarray, dt: float) -> np.ndarray:
        """Set the 6 motor inputs (alpha_0..5, through the port map), advance by ``dt`` seconds
        (fmi2DoStep), return the 18 afferents in :data:`AFFERENT_NAMES` order (one compiled
        ``fmi_exchange``, as the master's loop makes them).

        The returned array is a view on a buffer that the next call overwrites: copy it to keep it.
        """
        if self._closed:
            raise PlantError("the plant has been closed")
        self.check_step(dt)
        alpha = np.asarray(alpha, dtype=np.float64)
        if alpha.shape != (N_MUSCLES,):
            alpha = np.ascontiguousarray(np.broadcast_to(alpha, (N_MUSCLES,)))
        with in_call("fmi2DoStep", self._time):
            code = self._fmi_exchange(*self.fmi_arrays, alpha, self._time, dt)
        if code == 0 or code >= GET_REAL_FAILED:  # the step was made
            self._time += dt
        if code:
            self.raise_exchange_error(code, dt)
        return self._afferent_values

    def check_step(self, dt: float) -> None:
        """Refuse a communication step ``dt`` that an FMU with a fixed step cannot make
        (canHandleVariableCommunicationStepSize=false: the first exchange fixes it)."""
        if self._fixed_step is not None and dt != self._fixed_step:
            if not math.isnan(self._fixed_step):
                raise PlantError(f"{self.fmu_path} cannot change its communication step "
                                 f"(canHandleVariableCommunicationStepSize=false): the exchanges so far used "
                                 f"{self._fixed_step} s, this one {dt} s")
            self._fixed_step = dt  # the first exchange fixes the step

    def raise_exchange_error(self, code: int, dt: float) -> None:
        """Raise the PlantError of a failed compiled exchange (a code of ``fmi_exchange`` or
        ``fmi_record``; the plant's time is already that of the failure)."""
        status = code % 10
        if code >= NON_FINITE_AFFERENTS:
            self._raise_on_nan(self._afferent_values, self._afferent_channel.labels)
        if code >= GET_REAL_FAILED:
            self._check(status, "fmi2GetReal")
        if code >= DO_STEP_FAILED:
            self._check(status, f"fmi2DoStep(t = {self._time}, dt = {dt})")
        bad = [self._input_channel.labels[i] for i in np.flatnonzero(~np.isfinite(self._inputs))]
        self._check(status, f"fmi2SetReal({', '.join(bad) or 'alpha'})")

    def afferents(self) -> np.ndarray:
        """The 18 afferents at the current time (a new array), without stepping."""
        self._ensure_open()
        values = self._afferent_values
        self._read(self._afferent_vr, 18, self._afferent_ptr)
        if self._afferent_channel.scale is not None:
            values *= self._afferent_channel.scale
            values += self._afferent_channel.offset
        if not np.all(np.isfinite(values)):
            self._raise_on_nan(values, self._afferent_channel.labels)
        return values.copy()

    def record(self, out: np.ndarray | None = None) -> np.ndarray:
        """All recorded outputs as one float64 array in :data:`RECORDED_OUTPUT_NAMES` order:
        hand_x, hand_y, q_shoulder, q_elbow, qd_shoulder, qd_elbow, length_0..5, velocity_0..5,
        tension_0..5 (24 values; NaN where the port map maps none). Writes into ``out`` when given,
        else returns a new array."""
        if self._closed:
            raise PlantError("the plant has been closed")
        code = self._fmi_record(*self.fmi_arrays)
        if code:
            self.raise_exchange_error(code, 0.0)
        if out is None:
            return self._record_row.copy()
        out[:] = self._record_row
        return out

    def _read_channel(self, channel) -> None:
        """Read a mapped channel's FMU values into ``channel.values``, applying scale and offset."""
        self._read(channel.vr, channel.count, channel.pointer)
        if channel.scale is not None:
            channel.values *= channel.scale
            channel.values += channel.offset

    def kinematics(self) -> dict[str, np.ndarray]:
        """hand (x, y), q (2), qd (2), length (6), velocity (6), tension (6) at the current time."""
        r = self.record()
        return {
            "hand": r[0:2], "q": r[2:4], "qd": r[4:6],
            "length": r[6:12], "velocity": r[12:18], "tension": r[18:24],
        }

    def geometry(self) -> dict:
        """Positions for drawing: shoulder (0, 0), elbow, hand and the 6 muscles' insertion points
        ((x_prox, y_prox), (x_dist, y_dist)). The elbow comes from the map's ``drawing`` entries,
        else from q_shoulder and the link lengths (NaN if neither is known); ``muscles`` is empty
        unless the map gives all insertion points."""
        self._ensure_open()
        channel = self._drawing_channel
        if channel.count:
            self._read_channel(channel)
        g = dict(zip((s.name for s in channel.signals), channel.values.tolist()))
        record = self.record()
        hand = (float(record[0]), float(record[1]))
        if "elbow_x" in g and "elbow_y" in g:
            elbow = (g["elbow_x"], g["elbow_y"])
        elif self.link_lengths is not None:
            elbow = (self.link_lengths[0] * math.cos(record[2]), self.link_lengths[0] * math.sin(record[2]))
        else:
            elbow = (math.nan, math.nan)
        points = [f"{k}_{i}" for k in ("prox_x", "prox_y", "dist_x", "dist_y") for i in range(N_MUSCLES)]
        muscles = []
        if all(n in g for n in points):
            muscles = [((g[f"prox_x_{i}"], g[f"prox_y_{i}"]), (g[f"dist_x_{i}"], g[f"dist_y_{i}"]))
                       for i in range(N_MUSCLES)]
        return {"shoulder": (0.0, 0.0), "elbow": (float(elbow[0]), float(elbow[1])), "hand": hand,
                "muscles": muscles}

    def forward_kinematics(self, q1: float, q2: float) -> tuple[float, float]:
        """Hand position of this plant at joint angles (q1, q2), from its port map's link lengths."""
        return forward_kinematics(q1, q2, *self.require_link_lengths())

    def inverse_kinematics(self, x: float, y: float) -> tuple[float, float]:
        """Joint angles (q1, q2) that put this plant's hand at (x, y), elbow-up (notes 1.2), from its
        port map's link lengths; ValueError when (x, y) is out of reach."""
        return inverse_kinematics(x, y, *self.require_link_lengths())

    def require_link_lengths(self) -> tuple[float, float]:
        """(L1, L2) [m] from the port map's ``geometry.link_lengths``; PlantError naming the map
        when it gives none (hand targets cannot then be converted)."""
        if self.link_lengths is None:
            raise PlantError(f"the port map {self.port_map.source} of {self.fmu_path} gives no "
                             "geometry.link_lengths, so hand positions and joint angles cannot be converted")
        return self.link_lengths

    def get(self, *names: str) -> np.ndarray:
        """Current values of any Real variables, by name (slow path, for tests and analysis)."""
        self._ensure_open()
        vr, values = self._real_buffer(names)
        self._read(vr, len(names), values.ctypes.data_as(ctypes.POINTER(fmi2Real)))
        return values

    def set_parameters(self, **values: float | bool | int) -> None:
        """Set parameters; during the simulation only the tunable ones (m_upper, m_fore)."""
        self._ensure_open()
        self._set_values(values)

    # --- FMU state -------------------------------------------------------------------------------
    def _require(self, capable: bool, what: str, flag: str) -> None:
        self._ensure_open()
        if not capable:
            raise PlantError(f"{self.fmu_path} cannot {what} ({flag}=false); check plant.capabilities "
                             "and use the fallback (cosim linear re-simulates to the operating point)")

    def get_state(self) -> PlantState:
        """Capture the complete FMU state (fmi2GetFMUstate); freed when the plant closes."""
        self._require(self.capabilities.can_get_and_set_state, "save its state", "canGetAndSetFMUstate")
        pointer = fmi2FMUstate()
        self._check(self._dll.fmi2GetFMUstate(self._c, ctypes.byref(pointer)), "fmi2GetFMUstate")
        state = PlantState(pointer, self._time, self)
        self._states.append(state)
        return state

    def set_state(self, state: PlantState) -> None:
        """Restore a state captured from this plant by :meth:`get_state`."""
        self._require(self.capabilities.can_get_and_set_state, "restore a state", "canGetAndSetFMUstate")
        if state._owner is not self:
            raise PlantError("a PlantState can only be restored into the plant that captured it; "
                             "use serialize_state/deserialize_state to move states between instances")
        self._check(self._dll.fmi2SetFMUstate(self._c, state._pointer), "fmi2SetFMUstate")
        self._time = state.time

    def serialize_state(self) -> bytes:
        """The current complete state as bytes (fmi2SerializeFMUstate)."""
        self._require(self.capabilities.can_serialize_state, "serialise its state", "canSerializeFMUstate")
        with in_call("fmi2SerializeFMUstate", self._time):
            return self._serialize_state()

    def _serialize_state(self) -> bytes:
        pointer = fmi2FMUstate()
        self._check(self._dll.fmi2GetFMUstate(self._c, ctypes.byref(pointer)), "fmi2GetFMUstate")
        try:
            size = ctypes.c_size_t()
            self._check(self._dll.fmi2SerializedFMUstateSize(self._c, pointer, ctypes.byref(size)),
                        "fmi2SerializedFMUstateSize")
            buffer = ctypes.create_string_buffer(size.value)
            self._check(self._dll.fmi2SerializeFMUstate(self._c, pointer, buffer, size), "fmi2SerializeFMUstate")
            return buffer.raw
        finally:
            self._dll.fmi2FreeFMUstate(self._c, ctypes.byref(pointer))

    def deserialize_state(self, data: bytes) -> None:
        """Make the state serialised by :meth:`serialize_state` (of any arm6 instance of the same
        build) the current one."""
        self._require(self.capabilities.can_serialize_state, "deserialise a state", "canSerializeFMUstate")
        with in_call("fmi2DeSerializeFMUstate", self._time):
            self._deserialize_state(data)

    def _deserialize_state(self, data: bytes) -> None:
        pointer = fmi2FMUstate()
        buffer = ctypes.create_string_buffer(data, len(data))
        try:
            self._check(self._dll.fmi2DeSerializeFMUstate(self._c, buffer, len(data), ctypes.byref(pointer)),
                        "fmi2DeSerializeFMUstate")
            self._check(self._dll.fmi2SetFMUstate(self._c, pointer), "fmi2SetFMUstate")
        finally:
            if pointer:
                self._dll.fmi2FreeFMUstate(self._c, ctypes.byref(pointer))
        time = fmi2Real()
        self._check(self._dll.fmi2GetRealStatus(self._c, fmi2LastSuccessfulTime, ctypes.byref(time)),
                    "fmi2GetRealStatus")
        self._time = time.value

    # --- lifetime ----------------------------------------------------------------------------------
    def close(self) -> None:
        """Free the FMU instance and every state captured from it."""
        if self._closed:
            return
        self._closed = True
        with in_call("fmi2Terminate/fmi2FreeInstance", getattr(self, "_time", 0.0)):
            for state in self._states:
                self._dll.fmi2FreeFMUstate(self._c, ctypes.byref(state._pointer))
            self._states.clear()
            self._dll.fmi2FreeInstance(self._c)
        self._fmu.freeLibrary()

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def rest_afferents(pose: tuple[float, float], fmu_path: str | Path | None = None,
                   parameters: Mapping[str, float | bool | int] | None = None,
                   port_map: str | Path | PortMap | None = None) -> np.ndarray:
    """The 18 afferents (AFFERENT_NAMES order, through ``port_map``) of the plant at rest at
    ``pose`` = (q1, q2), read right after initialisation; for arm6: bag fibres at steady state,
    zero tension and Ib (notes 3.8 uses them for the S_P target patterns)."""
    with Plant(fmu_path, port_map, start_pose=pose, parameters=parameters, instance_name="rest") as plant:
        return plant.afferents()


_WARNED: set[int] = set()  # ids of the (cached) reports whose warnings were emitted
