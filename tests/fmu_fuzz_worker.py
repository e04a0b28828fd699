"""The worker process of tests/test_plant_fuzz.py: drives one plant FMU through fmpy's low-level
FMU2Slave API (raw fmi2* calls that return their status), one operation sequence per input line.

Run as ``python tests/fmu_fuzz_worker.py FMU``. Each stdin line is a JSON list of operations (see
:func:`run_sequence`); each sequence starts on a fresh, initialised instance and ends with every
state and the instance freed. The reply is one JSON line: ``{"problems": [...], "statuses": {...}}``
where a problem is a non-finite value that fmi2GetReal returned together with fmi2OK (or any other
broken promise of the FMI contract checked here). A crash or a hang shows as a dead or silent
worker: the test runs it in a subprocess for that reason.
"""
from __future__ import annotations

import ctypes
import json
import math
import struct
import sys
import tempfile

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

OK, WARNING, DISCARD, ERROR, FATAL = range(5)
POKES = (math.nan, math.inf, -math.inf, -1.0, 0.0, 1e300, -1e300, 5e-324)
NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class Driver:
    def __init__(self, fmu_path: str):
        unzip_dir = extract(fmu_path, unzipdir=tempfile.mkdtemp(prefix="fmu-fuzz-"))
        self.description = md = read_model_description(unzip_dir, validate=False)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fuzz")
        self.dll = self.fmu.dll
        self.messages: list[str] = []

        def logger(_env, _name, status, _category, message):
            if len(self.messages) < 50:
                self.messages.append(message.decode("utf-8", "replace"))

        self.callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        variables = {v.name: v for v in md.modelVariables}
        reals = [v for v in md.modelVariables if v.type == "Real"]
        self.vr = {name: v.valueReference for name, v in variables.items()}
        self.real_names = [v.name for v in reals]
        self.real_vr = (ctypes.c_uint * len(reals))(*[v.valueReference for v in reals])
        self.real_values = (fmi2Real * len(reals))()
        self.alpha_vr = (ctypes.c_uint * 6)(*[self.vr[f"alpha_{i}"] for i in range(6)])
        self.c = None

    # --- one instance ---------------------------------------------------------------------------
    def instantiate(self) -> int:
        self.fmu.instantiate(callbacks=self.callbacks)
        self.c = self.fmu.component
        self.states: list[fmi2FMUstate] = []
        self.blobs: list[bytes] = []
        return self.initialise()

    def initialise(self) -> int:
        worst = OK
        for status in (self.dll.fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 0, 0.0),
                       self.dll.fmi2EnterInitializationMode(self.c),
                       self.dll.fmi2ExitInitializationMode(self.c)):
            worst = max(worst, status)
        return worst

    def free_instance(self) -> None:
        for state in self.states:
            self.dll.fmi2FreeFMUstate(self.c, ctypes.byref(state))
        self.states.clear()
        self.dll.fmi2FreeInstance(self.c)
        self.c = None

    def time(self) -> float:
        value = fmi2Real()
        self.dll.fmi2GetRealStatus(self.c, fmi2LastSuccessfulTime, ctypes.byref(value))
        return value.value

    # --- the operations ---------------------------------------------------------------------------
    def op(self, name: str, *args) -> int:
        dll, c = self.dll, self.c
        if name == "alpha":
            return dll.fmi2SetReal(c, self.alpha_vr, 6, (fmi2Real * 6)(*args[0]))
        if name == "param":
            variable, value = args
            return dll.fmi2SetReal(c, (ctypes.c_uint * 1)(self.vr[variable]), 1, (fmi2Real * 1)(value))
        if name == "step":
            dt, time_offset = args
            return dll.fmi2DoStep(c, self.time() + time_offset, dt, 1)
        if name == "get_state":
            state = fmi2FMUstate()
            status = dll.fmi2GetFMUstate(c, ctypes.byref(state))
            if status <= WARNING:
                self.states.append(state)
            return status
        if name == "overwrite_state":  # fmi2GetFMUstate into an existing state
            if not self.states and self.op("get_state") > WARNING:
                return OK
            return dll.fmi2GetFMUstate(c, ctypes.byref(self.states[args[0] % len(self.states)]))
        if name == "set_state":
            if not self.states and self.op("get_state") > WARNING:
                return OK
            return dll.fmi2SetFMUstate(c, self.states[args[0] % len(self.states)])
        if name == "free_state":
            if not self.states and self.op("get_state") > WARNING:
                return OK
            state = self.states.pop(args[0] % len(self.states))
            return dll.fmi2FreeFMUstate(c, ctypes.byref(state))
        if name == "serialize":
            return self.serialize()
        if name == "deserialize":
            return self.deserialize(*args)
        if name == "reinstantiate":
            self.free_instance()
            return self.instantiate()
        if name == "reset":
            return max(dll.fmi2Reset(c), self.initialise())
        if name == "terminate":
            return dll.fmi2Terminate(c)
        raise ValueError(f"unknown operation {name!r}")

    def serialize(self) -> int:
        dll, c = self.dll, self.c
        state = fmi2FMUstate()
        status = dll.fmi2GetFMUstate(c, ctypes.byref(state))
        if status > WARNING:
            return status
        try:
            size = ctypes.c_size_t()
            status = dll.fmi2SerializedFMUstateSize(c, state, ctypes.byref(size))
            if status > WARNING:
                return status
            buffer = ctypes.create_string_buffer(size.value)
            status = dll.fmi2SerializeFMUstate(c, state, buffer, size)
            if status <= WARNING:
                self.blobs.append(buffer.raw)
            return status
        finally:
            dll.fmi2FreeFMUstate(c, ctypes.byref(state))

    def deserialize(self, index: int, mutation) -> int:
        if not self.blobs and self.serialize() > WARNING:
            return OK
        data = bytearray(self.blobs[index % len(self.blobs)])
        if mutation is not None:
            kind, where, value = mutation
            if kind == "truncate":
                data = data[:where % (len(data) + 1)]
            elif kind == "extend":
                data += bytes([value]) * (1 + where % 64)
            elif kind == "flip" and data:
                data[where % len(data)] ^= value or 1
            elif kind == "poke" and len(data) >= 8:   # a bad double anywhere, header and payload
                offset = where % (len(data) - 7)
                data[offset:offset + 8] = struct.pack("<d", POKES[value % len(POKES)])
        dll, c = self.dll, self.c
        state = fmi2FMUstate()
        buffer = ctypes.create_string_buffer(bytes(data), len(data))
        status = dll.fmi2DeSerializeFMUstate(c, buffer, len(data), ctypes.byref(state))
        try:
            if status <= WARNING:
                status = max(status, dll.fmi2SetFMUstate(c, state))
        finally:
            if state:
                dll.fmi2FreeFMUstate(c, ctypes.byref(state))
        return status

    def check_outputs(self, after: str, problems: list[str]) -> None:
        """Every Real variable must be finite whenever fmi2GetReal says fmi2OK."""
        status = self.dll.fmi2GetReal(self.c, self.real_vr, len(self.real_names), self.real_values)
        if status > WARNING:
            return
        bad = [name for name, value in zip(self.real_names, self.real_values) if not math.isfinite(value)]
        if bad:
            problems.append(f"after {after}: fmi2GetReal returned {NAMES[status]} with non-finite "
                            f"{', '.join(bad[:6])}{' ...' if len(bad) > 6 else ''}")
        t = self.time()
        if not math.isfinite(t):
            problems.append(f"after {after}: the FMU time is {t}")


def run_sequence(driver: Driver, operations: list) -> dict:
    problems: list[str] = []
    statuses: dict[str, int] = {}
    driver.messages.clear()
    status = driver.instantiate()
    if status != OK:
        problems.append(f"a fresh instance did not initialise: {NAMES[status]}: {driver.messages[-3:]}")
    try:
        for operation in operations:
            name, *args = operation
            status = driver.op(name, *args)
            key = f"{name}:{NAMES[status] if 0 <= status < len(NAMES) else status}"
            statuses[key] = statuses.get(key, 0) + 1
            if status > ERROR:
                problems.append(f"{operation} returned {NAMES[status]}")
            driver.check_outputs(json.dumps(operation), problems)
    finally:
        driver.free_instance()
    return {"problems": problems, "statuses": statuses}


def main() -> int:
    driver = Driver(sys.argv[1])
    print(json.dumps({"ready": driver.description.coSimulation.modelIdentifier}), flush=True)
    for line in sys.stdin:
        if not line.strip():
            continue
        print(json.dumps(run_sequence(driver, json.loads(line))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
