"""Property-based fuzzing of our plant FMUs (arm6 and arm26) through the raw FMI 2.0 calls.

Random sequences of: setting the inputs (alpha_0..5, NaN/inf/huge/negative values included) and
the tunable parameters (m_upper, m_fore, bad values included; and a fixed one, which must be
refused mid-run), fmi2DoStep with random step sizes (0, negative, tiny, huge, NaN, at a wrong
time), fmi2Get/Set/FreeFMUstate, serialising and deserialising states (truncated, extended,
bit-flipped copies and copies with a bad double written anywhere too), fmi2Reset, fmi2Terminate
and free/re-instantiate. They run in a worker
subprocess (tests/fmu_fuzz_worker.py) so that a crash is seen as a dead worker and a hang as a
silent one. The property: no crash, no hang, no fmi2Fatal, and never a non-finite value from
fmi2GetReal together with fmi2OK (an error status for bad input is fine).
"""
from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from plant_fmu.build import ensure_fmu, variant_fmu_path

WORKER = Path(__file__).with_name("fmu_fuzz_worker.py")
#: Examples per FMU; COSIM_FUZZ_EXAMPLES=2000 for a longer hunt.
MAX_EXAMPLES = int(os.environ.get("COSIM_FUZZ_EXAMPLES", "40"))
#: A whole sequence (at most 40 operations) takes well under a second; this is a hang.
SEQUENCE_TIMEOUT_S = 20.0

BAD = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1.7976931348623157e308, 5e-324, -5e-324, 0.0, -0.0]
value = st.one_of(st.sampled_from(BAD), st.floats(-1e3, 1e3), st.floats(allow_nan=True, allow_infinity=True))
alpha = st.one_of(st.floats(0.0, 1.0), st.floats(-2.0, 3.0), value)
mass = st.one_of(st.floats(0.05, 20.0), st.sampled_from([0.0, -1.0, 1e-300, 1e-12, 1e6, 1e300]), value)
step_size = st.one_of(
    st.floats(1e-4, 0.05),
    st.sampled_from([0.0, -0.0, -0.01, -1e300, 5e-324, 1e-300, 1e-15, 1e-9, 0.5, 2.0, 50.0, 1e6, 1e300,
                     math.nan, math.inf, -math.inf]),
)
time_offset = st.one_of(st.just(0.0), st.sampled_from([1e-12, -1e-3, 1.0, math.nan, math.inf]))
index = st.integers(0, 7)
mutation = st.one_of(
    st.none(),
    st.tuples(st.sampled_from(["truncate", "extend", "flip", "poke"]), st.integers(0, 10_000), st.integers(0, 255)),
)
operation = st.one_of(
    st.tuples(st.just("alpha"), st.lists(alpha, min_size=6, max_size=6)),
    st.tuples(st.just("param"), st.sampled_from(["m_upper", "m_fore", "L_upper"]), mass),
    st.tuples(st.just("step"), step_size, time_offset),
    st.tuples(st.just("step"), st.floats(1e-3, 0.02), st.just(0.0)),   # ordinary steps, more of them
    st.tuples(st.just("get_state")),
    st.tuples(st.just("overwrite_state"), index),
    st.tuples(st.just("set_state"), index),
    st.tuples(st.just("free_state"), index),
    st.tuples(st.just("serialize")),
    st.tuples(st.just("deserialize"), index, mutation),
    st.tuples(st.just("reinstantiate")),
    st.tuples(st.just("reset")),
    st.tuples(st.just("terminate")),
)
sequence = st.lists(operation, min_size=3, max_size=40)


STATUS_COUNTS: dict[str, int] = {}   # what the sequences got, for a look with -s


class Worker:
    """One worker subprocess for one FMU; restarted after a crash or a hang."""

    def __init__(self, fmu: Path):
        self.fmu = fmu
        self.process: subprocess.Popen | None = None

    def start(self) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        self.process = subprocess.Popen([sys.executable, str(WORKER), str(self.fmu)], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        ready = self._reply(60.0)
        assert isinstance(ready, dict) and "ready" in ready, f"the fuzz worker did not start: {self._stderr()}"

    def _reply(self, timeout: float) -> dict | str:
        """The worker's next reply, "hang" when it says nothing for ``timeout`` seconds, "dead"
        when its output ends."""
        ready, _, _ = select.select([self.process.stdout], [], [], timeout)
        if not ready:
            return "hang"
        line = self.process.stdout.readline()
        return json.loads(line) if line else "dead"

    def _stderr(self) -> str:
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        return self.process.stderr.read()[-2000:]

    def run(self, operations: list) -> dict:
        if self.process is None or self.process.poll() is not None:
            self.start()
        try:
            self.process.stdin.write(json.dumps(operations) + "\n")
            self.process.stdin.flush()
        except BrokenPipeError:
            pass
        reply = self._reply(SEQUENCE_TIMEOUT_S)
        if isinstance(reply, dict):
            return reply
        if reply == "hang":
            self.process.kill()
            self.process.wait()
            self.process = None
            pytest.fail(f"{self.fmu.name} hung (no reply in {SEQUENCE_TIMEOUT_S:.0f} s) on {operations}")
        stderr = self._stderr()
        code = self.process.returncode
        self.process = None
        pytest.fail(f"{self.fmu.name} crashed (worker exit code {code}) on {operations}\n{stderr}")

    def close(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.stdin.close()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


@pytest.fixture(scope="module", params=["arm6", "arm26"])
def worker(request):
    w = Worker(ensure_fmu(variant_fmu_path(request.param)))
    w.start()
    yield w
    w.close()


@settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=os.environ.get("COSIM_FUZZ_EXAMPLES") is None,
          database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(operations=sequence)
def test_random_fmi_call_sequences_never_crash_hang_or_return_nan_with_ok(worker, operations):
    reply = worker.run(operations)
    for key, count in reply["statuses"].items():
        STATUS_COUNTS[key] = STATUS_COUNTS.get(key, 0) + count
    assert reply["problems"] == [], f"{worker.fmu.name} on {operations}: {reply['problems']}"


def test_the_fuzz_worker_reports_statuses_and_sees_a_crash(tmp_path):
    """The harness itself: a plain sequence comes back with its statuses, and a worker that dies
    is reported as a crash, not as a pass."""
    w = Worker(ensure_fmu(variant_fmu_path("arm6")))
    try:
        reply = w.run([["alpha", [0.1] * 6], ["step", 0.01, 0.0], ["step", -1.0, 0.0], ["serialize"],
                       ["deserialize", 0, ["truncate", 5, 0]], ["deserialize", 0, None]])
        assert reply["problems"] == []
        assert reply["statuses"] == {"alpha:OK": 1, "step:OK": 1, "step:Error": 1, "serialize:OK": 1,
                                     "deserialize:Error": 1, "deserialize:OK": 1}
        w.process.kill()
        w.process.wait()
        w.process.stdout.close()
        w.process = subprocess.Popen([sys.executable, "-c", "import os, sys; sys.stdin.readline(); os.abort()"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        with pytest.raises(pytest.fail.Exception, match="crashed"):
            w.run([["get_state"]])
    finally:
        w.close()
