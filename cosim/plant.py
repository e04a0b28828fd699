"""The plant FMU adapter: one :class:`Plant` is one instance of ``models/arm6.fmu``.

The hot path (:meth:`Plant.exchange`) calls the FMU's C functions through fmpy's ctypes bindings
with value-reference arrays and numpy buffers built once, so one 10 ms exchange costs a few
microseconds besides the plant's own integration. Nothing here knows the brain.
"""
from __future__ import annotations

import atexit
import ctypes
import math
import shutil
import tempfile
from collections import deque
from pathlib import Path
from typing import Mapping

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2FMUstate,
    fmi2LastSuccessfulTime,
    fmi2Real,
    fmi2True,
)
from fmpy import calloc, free

from plant_fmu.build import ensure_fmu

N_MUSCLES = 6
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def _names(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}_{i}" for i in range(N_MUSCLES))


#: Afferents in the order of the brain's A population: Ib_0..5, Ia_0..5, II_0..5.
AFFERENT_NAMES: tuple[str, ...] = _names("Ib") + _names("Ia") + _names("II")
INPUT_NAMES: tuple[str, ...] = _names("alpha")
#: Order of :meth:`Plant.record` (one flat float64 array per call, for the recorder).
RECORDED_OUTPUT_NAMES: tuple[str, ...] = (
    ("hand_x", "hand_y", "q_shoulder", "q_elbow", "qd_shoulder", "qd_elbow")
    + _names("length") + _names("velocity") + _names("tension")
)
_GEOMETRY_NAMES: tuple[str, ...] = (
    ("elbow_x", "elbow_y", "hand_x", "hand_y")
    + _names("prox_x") + _names("prox_y") + _names("dist_x") + _names("dist_y")
)
DEFAULT_START_POSE = (0.0, math.pi / 2)


class PlantError(Exception):
    """A call into the plant FMU failed; the message names the variable or the FMU's own log."""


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
            description = read_model_description(unzip_dir)
        except Exception as error:
            raise PlantError(f"{fmu_path} is not a readable FMU ({type(error).__name__}: {error}); "
                             "rebuild it with `cosim build-fmu --force`") from error
        if description.coSimulation is None:
            raise PlantError(f"{fmu_path} is not a Co-Simulation FMU")
        _EXTRACTED[key] = (unzip_dir, description)
    return _EXTRACTED[key]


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

    def __init__(self, pointer: fmi2FMUstate, time: float, owner: "Plant"):
        self._pointer = pointer
        self.time = time
        self._owner = owner


class Plant:
    """One instance of the arm6 plant FMU.

    Parameters are set before initialisation (``parameters`` maps FMU variable names to values;
    see ``plant_fmu/variables.py``). ``start_pose`` = (q_shoulder, q_elbow) sets the initial pose;
    bag fibres start at their resting steady state there, tensions and Ib at 0.
    """

    AFFERENT_NAMES = AFFERENT_NAMES
    INPUT_NAMES = INPUT_NAMES
    RECORDED_OUTPUT_NAMES = RECORDED_OUTPUT_NAMES

    def __init__(self, fmu_path: str | Path | None = None, *, start_pose: tuple[float, float] = DEFAULT_START_POSE,
                 parameters: Mapping[str, float | bool | int] | None = None, instance_name: str = "arm"):
        self._closed = True
        self._states: list[PlantState] = []
        self.fmu_path = Path(fmu_path) if fmu_path is not None else ensure_fmu()
        if not self.fmu_path.is_file():
            raise PlantError(f"no FMU at {self.fmu_path}; build it with `cosim build-fmu`")
        unzip_dir, description = _extracted(self.fmu_path)
        self.model_description = description
        self._variables = {v.name: v for v in description.modelVariables}
        self._messages: deque[str] = deque(maxlen=20)
        self._fmu = FMU2Slave(guid=description.guid, unzipDirectory=unzip_dir,
                              modelIdentifier=description.coSimulation.modelIdentifier,
                              instanceName=instance_name)
        self._callbacks = self._make_callbacks()
        try:
            self._fmu.instantiate(callbacks=self._callbacks)
        except Exception as error:
            raise PlantError(f"could not instantiate the plant FMU: {error}{self._log_tail()}") from error
        self._closed = False
        try:
            # raw ctypes functions (argtypes set by fmpy): they return the status instead of raising,
            # so errors can carry the FMU's logged message
            dll = self._dll = self._fmu.dll
            self._c = self._fmu.component
            self._set_real = dll.fmi2SetReal
            self._get_real = dll.fmi2GetReal
            self._do_step = dll.fmi2DoStep
            self._inputs_vr, self._inputs = self._real_buffer(INPUT_NAMES)
            self._afferent_vr, self._afferent_values = self._real_buffer(AFFERENT_NAMES)
            self._record_vr, self._record_values = self._real_buffer(RECORDED_OUTPUT_NAMES)
            self._geometry_vr, self._geometry_values = self._real_buffer(_GEOMETRY_NAMES)
            self._inputs_ptr = self._inputs.ctypes.data_as(ctypes.POINTER(fmi2Real))
            self._afferent_ptr = self._afferent_values.ctypes.data_as(ctypes.POINTER(fmi2Real))
            self._record_ptr = self._record_values.ctypes.data_as(ctypes.POINTER(fmi2Real))
            self._geometry_ptr = self._geometry_values.ctypes.data_as(ctypes.POINTER(fmi2Real))
            self._time = 0.0
            self._check(self._dll.fmi2SetupExperiment(self._c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment")
            values = dict(parameters or {})
            values.setdefault("q_shoulder_start", float(start_pose[0]))
            values.setdefault("q_elbow_start", float(start_pose[1]))
            self._set_values(values)
            self._check(self._dll.fmi2EnterInitializationMode(self._c), "fmi2EnterInitializationMode")
            self._check(self._dll.fmi2ExitInitializationMode(self._c), "fmi2ExitInitializationMode")
        except BaseException:
            self.close()
            raise

    # --- plumbing ----------------------------------------------------------------------------------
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
        """Set alpha_0..5, advance by ``dt`` seconds (fmi2DoStep), return the 18 afferents in
        :data:`AFFERENT_NAMES` order.

        The returned array is a view on a buffer that the next call overwrites: copy it to keep it.
        """
        if self._closed:
            raise PlantError("the plant has been closed")
        inputs = self._inputs
        inputs[:] = alpha
        status = self._set_real(self._c, self._inputs_vr, N_MUSCLES, self._inputs_ptr)
        if status > 1:
            bad = [INPUT_NAMES[i] for i in np.flatnonzero(~np.isfinite(inputs))]
            self._check(status, f"fmi2SetReal({', '.join(bad) or 'alpha'})")
        status = self._do_step(self._c, self._time, dt, fmi2True)
        if status > 1:
            self._check(status, f"fmi2DoStep(t = {self._time}, dt = {dt})")
        self._time += dt
        values = self._afferent_values
        self._read(self._afferent_vr, 18, self._afferent_ptr)
        if not math.isfinite(values.sum()):  # one reduction: cheaper than np.isfinite(...).all()
            self._raise_on_nan(values, AFFERENT_NAMES)
        return values

    def afferents(self) -> np.ndarray:
        """The 18 afferents at the current time (a new array), without stepping."""
        self._ensure_open()
        self._read(self._afferent_vr, 18, self._afferent_ptr)
        if not np.all(np.isfinite(self._afferent_values)):
            self._raise_on_nan(self._afferent_values, AFFERENT_NAMES)
        return self._afferent_values.copy()

    def record(self, out: np.ndarray | None = None) -> np.ndarray:
        """All recorded outputs as one float64 array in :data:`RECORDED_OUTPUT_NAMES` order:
        hand_x, hand_y, q_shoulder, q_elbow, qd_shoulder, qd_elbow, length_0..5, velocity_0..5,
        tension_0..5 (24 values). Writes into ``out`` when given, else returns a new array."""
        if self._closed:
            raise PlantError("the plant has been closed")
        self._read(self._record_vr, len(RECORDED_OUTPUT_NAMES), self._record_ptr)
        if out is None:
            return self._record_values.copy()
        out[:] = self._record_values
        return out

    def kinematics(self) -> dict[str, np.ndarray]:
        """hand (x, y), q (2), qd (2), length (6), velocity (6), tension (6) at the current time."""
        r = self.record()
        return {
            "hand": r[0:2], "q": r[2:4], "qd": r[4:6],
            "length": r[6:12], "velocity": r[12:18], "tension": r[18:24],
        }

    def geometry(self) -> dict:
        """Positions for drawing: shoulder (0, 0), elbow, hand and the 6 muscles' insertion points
        ((x_prox, y_prox), (x_dist, y_dist))."""
        self._ensure_open()
        self._read(self._geometry_vr, len(_GEOMETRY_NAMES), self._geometry_ptr)
        g = self._geometry_values
        prox_x, prox_y, dist_x, dist_y = (g[4 + 6 * k: 10 + 6 * k] for k in range(4))
        return {
            "shoulder": (0.0, 0.0),
            "elbow": (float(g[0]), float(g[1])),
            "hand": (float(g[2]), float(g[3])),
            "muscles": [((float(prox_x[i]), float(prox_y[i])), (float(dist_x[i]), float(dist_y[i])))
                        for i in range(N_MUSCLES)],
        }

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
    def get_state(self) -> PlantState:
        """Capture the complete FMU state (fmi2GetFMUstate); freed when the plant closes."""
        self._ensure_open()
        pointer = fmi2FMUstate()
        self._check(self._dll.fmi2GetFMUstate(self._c, ctypes.byref(pointer)), "fmi2GetFMUstate")
        state = PlantState(pointer, self._time, self)
        self._states.append(state)
        return state

    def set_state(self, state: PlantState) -> None:
        """Restore a state captured from this plant by :meth:`get_state`."""
        self._ensure_open()
        if state._owner is not self:
            raise PlantError("a PlantState can only be restored into the plant that captured it; "
                             "use serialize_state/deserialize_state to move states between instances")
        self._check(self._dll.fmi2SetFMUstate(self._c, state._pointer), "fmi2SetFMUstate")
        self._time = state.time

    def serialize_state(self) -> bytes:
        """The current complete state as bytes (fmi2SerializeFMUstate)."""
        self._ensure_open()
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
        self._ensure_open()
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
        for state in self._states:
            self._dll.fmi2FreeFMUstate(self._c, ctypes.byref(state._pointer))
        self._states.clear()
        self._dll.fmi2FreeInstance(self._c)
        self._fmu.freeLibrary()

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


def rest_afferents(pose: tuple[float, float], fmu_path: str | Path | None = None,
                   parameters: Mapping[str, float | bool | int] | None = None) -> np.ndarray:
    """The 18 afferents (AFFERENT_NAMES order) of the arm at rest at ``pose`` = (q1, q2): bag fibres at
    steady state, zero tension and Ib (notes 3.8 uses them for the S_P target patterns)."""
    with Plant(fmu_path, start_pose=pose, parameters=parameters, instance_name="rest") as plant:
        return plant.afferents()
