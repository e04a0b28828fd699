"""The brain's compiled kernels are cached across processes in the user cache
(``$COSIM_CACHE_DIR/numba``), not in the source tree or site-packages; an explicit
``NUMBA_CACHE_DIR`` wins."""
import os
import subprocess
import sys
from pathlib import Path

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
