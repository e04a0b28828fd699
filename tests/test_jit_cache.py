"""The brain's compiled kernels are cached across processes in the user cache
(``$COSIM_CACHE_DIR/numba``), not in the source tree or site-packages; an explicit
``NUMBA_CACHE_DIR`` wins."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.core import jit_cache

ROOT = Path(__file__).resolve().parents[1]
# numba imported first, as a user's script may: the setting must hold all the same
STEP = ("import numpy as np, numba; from brain import Network, load_config; "
        "net = Network(load_config('static'), seed=1); net.step_block(np.zeros(18)); "
        "print(numba.config.CACHE_DIR)")


def _run(env_extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(env_extra, OPENBLAS_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", STEP], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_kernels_are_cached_in_the_user_cache(tmp_path):
    assert _run({"COSIM_CACHE_DIR": str(tmp_path)}) == str(tmp_path / "numba")
    cached = list((tmp_path / "numba").rglob("*.nbi"))
    assert cached, "no numba index files in the user cache"


def test_an_explicit_numba_cache_dir_wins(tmp_path):
    mine = tmp_path / "mine"
    assert _run({"COSIM_CACHE_DIR": str(tmp_path / "user"), "NUMBA_CACHE_DIR": str(mine)}) == str(mine)
    assert list(mine.rglob("*.nbi")) and not (tmp_path / "user" / "numba").exists()


def _cosim(env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)


@pytest.mark.slow
def test_a_cold_cache_is_said_before_the_first_trial_compiles_and_warm_after(tmp_path):
    """With an empty numba cache ``cosim info`` says it is cold (without compiling anything), the
    first ``cosim run`` says it compiles before its progress bar, and then the cache is warm: the
    second run says nothing of it. One compile (~35 s on 2 cores), so one test."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path / "empty"), OPENBLAS_NUM_THREADS="1")
    tiny = ("--train-targets", "1", "--presentation-s", "0.5", "--center-out-reps", "0")
    cold = _cosim(env, "info", "--config", "spinal", "--json")
    assert cold.returncode == 0, cold.stderr
    cache = json.loads(cold.stdout)["compiled_cache"]
    assert cache["warm"] is False and cache["folder"] == str(tmp_path / "empty")
    assert "brain.kernel.step_block" in cache["missing"] and "cosim.core.loop._exchange_blocks" in cache["missing"]
    assert not list((tmp_path / "empty").rglob("*.nbc"))       # telling compiled nothing
    first = _cosim(env, "run", *tiny, "--out", str(tmp_path / "first"))
    assert first.returncode == 0, first.stderr
    lines = first.stderr.replace("\r", "\n").strip().splitlines()
    assert lines[0] == f"compiling the network kernels (first run only, about {jit_cache.COMPILE_S} s)", lines[:3]
    assert any(line.startswith("starting") for line in lines[1:]), lines[:3]      # then the bar
    warm = _cosim(env, "info", "--config", "spinal")
    assert warm.returncode == 0 and warm.stdout.strip().splitlines()[-1].startswith("compiled kernels: cached in ")
    second = _cosim(env, "run", *tiny, "--out", str(tmp_path / "second"))
    assert second.returncode == 0 and "compiling" not in second.stderr, second.stderr



def test_a_numba_whose_cache_cosim_cannot_read_is_unknown_not_an_error(monkeypatch):
    """jit_cache reads numba's private index layout; where another numba lays it out otherwise, the
    answer is "unknown" (None), so a trial says nothing and runs instead of failing on it."""
    def unreadable(dispatcher):
        raise AttributeError("'FunctionCache' object has no attribute '_cache_file'")

    monkeypatch.setattr(jit_cache, "is_cached", unreadable)
    assert jit_cache.missing_kernels() is None and jit_cache.is_warm() is None
    assert jit_cache.cache_report()["warm"] is None
