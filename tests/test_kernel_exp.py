"""The kernel's own exp (brain.kernel.exp) and the vectorised sigmoid built on it; and its compiled
code without reference counting.

Three properties: the table is 2^(j/N) to far more than double precision; every result is within
the algorithm's 0.51 ulp of the exact value (Decimal at 50 digits); and where the platform's exp is
the same algorithm (glibc 2.28 or later on x86-64 with FMA: the machines the results were made on),
it is that exp bit for bit, so the kernel's trajectories are those math.exp gave.
"""
from __future__ import annotations

import math
import platform
from decimal import Decimal, getcontext
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from brain import kernel

getcontext().prec = 50

EDGES = np.array([0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 2.0 ** -54, -(2.0 ** -54), 2.0 ** -55,
                  np.nextafter(2.0 ** -54, 0.0), 1.0, -1.0, 511.999, -511.999, 512.0, -512.0, 700.0,
                  -700.0, 709.78, 710.0, -745.1, -746.0, 1e6, -1e6, np.inf, -np.inf, np.nan])


@njit
def _each(function, x):
    """``function`` (a compiled scalar function) of every element of ``x``."""
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = function(x[i])
    return out


def _exp_each(x):
    return _each(kernel.exp, x)


def _sigmoid_each(x):
    return _each(kernel.sigmoid, x)


def _samples(n: int, seed: int) -> np.ndarray:
    """Log-uniform magnitudes from 1e-20 to 1e3, both signs, and the edge cases."""
    rng = np.random.default_rng(seed)
    x = rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(-20, 3, n)
    return np.concatenate([x, EDGES])


def _same_bits(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))


def test_table_is_two_to_the_j_over_n():
    n = kernel._EXP_N
    for j in range(n):
        high = kernel._EXP_SCALE_BITS[j] + np.uint64((j << 52) // n)
        value = Decimal(float(high.view(np.float64))) * (1 + Decimal(float(kernel._EXP_TAIL[j])))
        exact = Decimal(2) ** (Decimal(j) / n)
        assert abs(value / exact - 1) < Decimal(2) ** -100, j


def test_exp_within_its_error_bound_of_the_exact_value():
    """ARM's optimized-routines exp (the algorithm) is within 0.509 ulp; here 0.52 is allowed."""
    x = np.random.default_rng(7).uniform(-740.0, 709.0, 3000)
    x = np.concatenate([x, np.random.default_rng(8).normal(0.0, 1e-3, 1000)])
    got = _exp_each(x)
    worst = 0.0
    for xi, yi in zip(x, got):
        exact = Decimal(float(xi)).exp()
        ulp = Decimal(math.ulp(float(yi)))
        worst = max(worst, float(abs(Decimal(float(yi)) - exact) / ulp))
    assert worst <= 0.52


def test_exp_special_values():
    got = _exp_each(np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 710.0, -746.0, 1e-300]))
    assert got[0] == 1.0 and got[1] == 1.0 and got[2] == np.inf and got[3] == 0.0
    assert np.isnan(got[4]) and got[5] == np.inf and got[6] == 0.0 and got[7] == 1.0


def _glibc_exp_with_fma() -> bool:
    libc, version = platform.libc_ver()
    if libc != "glibc" or platform.machine() != "x86_64":
        return False
    if tuple(int(p) for p in version.split(".")[:2]) < (2, 28):
        return False
    try:
        flags = Path("/proc/cpuinfo").read_text().split("flags", 1)[1].split("\n", 1)[0].split()
    except (OSError, IndexError):
        return False
    return "fma" in flags and "avx2" in flags


@pytest.mark.skipif(not _glibc_exp_with_fma(),
                    reason="the platform's exp is another algorithm (not glibc >= 2.28 on x86-64 with FMA)")
def test_exp_is_the_platforms_exp_bit_for_bit():
    x = _samples(400_000, seed=1)
    assert _same_bits(_exp_each(x), np.array([_math_exp(v) for v in x])).all()


def _math_exp(v: float) -> float:
    try:
        return math.exp(v)
    except OverflowError:   # where libm's exp returns inf
        return math.inf


def test_vectorised_sigmoid_equals_the_scalar_one():
    """``_sigmoid_all`` (one vectorised pass and a scalar pass where the reduced exp does not
    apply) gives ``sigmoid``'s bits everywhere, arguments of every magnitude and edge included,
    wherever the special values fall in the array."""
    x = _samples(50_000, seed=2)
    for arrangement in (x, x[::-1].copy(), np.random.default_rng(3).permutation(x), x[:-len(EDGES)].copy()):
        out = np.empty_like(arrangement)
        kernel._sigmoid_all(arrangement, out)
        assert _same_bits(out, _sigmoid_each(arrangement)).all()


def test_sigmoid_is_one_over_one_plus_exp():
    x = _samples(20_000, seed=4)
    with np.errstate(over="ignore"):
        expected = 1.0 / (1.0 + _exp_each(-x))
    assert _same_bits(_sigmoid_each(x), expected).all()


def test_the_compiled_kernel_counts_no_references(tmp_path):
    """The kernel runs without numba's runtime (``kernel.NO_REFCOUNTS``): its compiled code has no
    reference-count call left (each view of the flat arrays otherwise costs an atomic increment
    and decrement: 11 % of the kernel). Compiled afresh in a process with an empty cache, whose
    functions then hold their LLVM code (loaded from a cache, they hold none)."""
    import os
    import subprocess
    import sys

    script = """
import re, sys
import numpy as np
from brain import Network, kernel, load_config
net = Network(load_config("spinal"), seed=1)
noise, first, _ = net.noise_blocks()
kernel.step_block(*net.kernel_arrays(), noise[first], np.zeros(18))
for function in (kernel.step_block, kernel.run_block, kernel._inputs, kernel._units,
                 kernel._update_filters, kernel._update_synapses, kernel._act_substeps):
    for signature in function.signatures:
        code = function.inspect_llvm(signature)
        assert "define" in code, function.__name__
        calls = re.findall(r"call \\w+ @NRT_(?:incref|decref)", code)
        print(function.__name__, len(calls))
net.close()
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    counts = dict(line.split() for line in done.stdout.split("\n") if line)
    assert len(counts) == 7 and set(counts.values()) == {"0"}, counts
