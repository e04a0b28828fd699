"""The compiled plant exchange: :func:`fmi_exchange` and :func:`fmi_record` (numba) call the
FMU's own fmi2SetReal, fmi2DoStep and fmi2GetReal through their addresses, over a plant's
``Plant.fmi_arrays`` (their layout: ``cosim.core.fmi_layout``).

A module of its own so that importing ``cosim.core.plant`` (the command-line parser does, through
the protocols) loads no numba; a Plant imports it when it opens its FMU.
"""
from __future__ import annotations

import math

from llvmlite import ir
from numba import int32, njit, types, uint64
from numba.extending import intrinsic

from cosim.paths import use_numba_cache

from .fmi_layout import (
    DO_STEP_FAILED,
    FI_AFFINE,
    FI_DO_STEP,
    FI_GET_REAL,
    FI_INSTANCE,
    FI_N_AFFERENTS,
    FI_N_INPUTS,
    FI_N_RECORDED,
    FI_RECORD_INDEX,
    FI_SET_REAL,
    GET_REAL_FAILED,
    NON_FINITE_AFFERENTS,
    SET_REAL_FAILED,
)

use_numba_cache()  # before the first @njit(cache=True) below


@intrinsic
def _get_set_real(typingctx, address, instance, vr, n, values):
    """Call fmi2SetReal or fmi2GetReal at ``address`` (pointers passed as 64-bit integers, the
    same registers in the x86-64 and AArch64 C calling conventions); returns its fmi2Status."""
    sig = types.int32(types.uint64, types.uint64, types.uint64, types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        function = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), [i64] * 4).as_pointer())
        return builder.call(function, args[1:])
    return sig, codegen


@intrinsic
def _do_step(typingctx, address, instance, t, h, no_prior_state):
    """Call fmi2DoStep at ``address``; returns its fmi2Status."""
    sig = types.int32(types.uint64, types.uint64, types.float64, types.float64, types.int32)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(64), ir.DoubleType(), ir.DoubleType(), ir.IntType(32)])
        function = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(function, args[1:])
    return sig, codegen


@njit(cache=True)
def _affine(values, scale, offset):
    """values = scale * values + offset in place."""
    for i in range(values.size):
        values[i] *= scale[i]
    for i in range(values.size):
        values[i] += offset[i]


@njit(cache=True)
def _read(ints, vrs, floats, first_vr, first_value, n):
    """fmi2GetReal of ``n`` values: references ``vrs[first_vr:]`` into ``floats[first_value:]``."""
    return _get_set_real(uint64(ints[FI_GET_REAL]), uint64(ints[FI_INSTANCE]), vrs[first_vr:].ctypes.data,
                         uint64(n), floats[first_value:].ctypes.data)


@njit(cache=True)
def fmi_exchange(ints, vrs, floats, alpha, t, dt):
    """One exchange of a plant (``Plant.fmi_arrays``): the 6 motor inputs ``alpha`` through the port
    map (fmi2SetReal), fmi2DoStep from ``t`` by ``dt``, the 18 afferents through the map into the
    afferent buffer (fmi2GetReal). Returns 0, or the code of the call that failed
    (``SET_REAL_FAILED + status``, ...; ``NON_FINITE_AFFERENTS``); from ``GET_REAL_FAILED`` on, the
    step itself was done."""
    n_in, n_aff = ints[FI_N_INPUTS], ints[FI_N_AFFERENTS]
    inputs = floats[:n_in]
    for i in range(n_in):
        inputs[i] = alpha[i]
    if ints[FI_AFFINE]:
        _affine(inputs, floats[n_in:2 * n_in], floats[2 * n_in:3 * n_in])
    status = _get_set_real(uint64(ints[FI_SET_REAL]), uint64(ints[FI_INSTANCE]), vrs.ctypes.data,
                           uint64(n_in), inputs.ctypes.data)
    if status > 1:
        return SET_REAL_FAILED + status
    # noSetFMUStatePriorToCurrentPoint = fmi2True
    status = _do_step(uint64(ints[FI_DO_STEP]), uint64(ints[FI_INSTANCE]), t, dt, int32(1))
    if status > 1:
        return DO_STEP_FAILED + status
    a = 3 * n_in
    status = _read(ints, vrs, floats, n_in, a, n_aff)
    if status > 1:
        return GET_REAL_FAILED + status
    afferents = floats[a:a + n_aff]
    if ints[FI_AFFINE + 1]:
        _affine(afferents, floats[a + n_aff:a + 2 * n_aff], floats[a + 2 * n_aff:a + 3 * n_aff])
    for i in range(n_aff):
        if not math.isfinite(afferents[i]):
            return NON_FINITE_AFFERENTS
    return 0


@njit(cache=True)
def fmi_record(ints, vrs, floats):
    """Read the recorded outputs of a plant (``Plant.fmi_arrays``) through its map into its record
    row. Returns 0 or ``GET_REAL_FAILED + status``."""
    n_in, n_aff, n_rec = ints[FI_N_INPUTS], ints[FI_N_AFFERENTS], ints[FI_N_RECORDED]
    if n_rec:
        a = 3 * (n_in + n_aff)
        status = _read(ints, vrs, floats, n_in + n_aff, a, n_rec)
        if status > 1:
            return GET_REAL_FAILED + status
        values = floats[a:a + n_rec]
        if ints[FI_AFFINE + 2]:
            _affine(values, floats[a + n_rec:a + 2 * n_rec], floats[a + 2 * n_rec:a + 3 * n_rec])
        row = floats[a + 3 * n_rec:]
        for i in range(n_rec):
            row[ints[FI_RECORD_INDEX + i]] = values[i]
    return 0
