"""The numba step kernel: advances every unit and synapse of the network for one exchange block.

All parameters and state live in two flat arrays, ``ints`` (int64) and ``floats`` (float64); a
header of (offset, length) pairs locates each named segment (``IntSeg``/``FloatSeg``). One call
of ``run_block`` is one 10 ms block, made of ``intervals_per_block`` plasticity intervals of
``substeps`` forward-Euler substeps each. Per interval:

1. input sums for every substep from the activity history (exact delays; every delay is at
   least one interval, so the interval's inputs are all known at its start): the sum over a
   unit's driving ports (``drive``) and, separately, the sums at "monitored" ports (adaptation
   trigger, ACT's inputs, the error ports of input-correlation synapses);
2. forward Euler (Euler-Maruyama for noisy units) of every unit over the interval;
3. filters and adaptation from the activities at the start of the interval (as the original);
4. one update of every plastic synapse (eq:rga21 + eq:w_norm, eq:inp_corr, eq:chg_syn).

Hot loops index with unsigned integers: numba then skips negative-index wraparound checks. The
input sums (most of step 1) run in an llvmlite intrinsic (``_sum_rows8``) that keeps a row's
eight substep sums in vector registers: the same IEEE operations in the same order, so the
results are bit for bit those of the plain loop (still used when the substeps per interval are
not a multiple of 8). eq:sig's exp is the kernel's own (``exp``: glibc's algorithm, bit for bit,
which numba inlines and vectorises: ``_sigmoid_all``), and the kernel is compiled without
numba's reference counting (``NO_REFCOUNTS``).
"""
from __future__ import annotations

import math
from enum import IntEnum

from llvmlite import ir
from numba import njit, types, uint64
from numba.extending import intrinsic

from cosim.paths import use_numba_cache  # standard library only: brain/ stays free of FMI and the master

# Compiled kernels are cached across processes in the user cache (an explicit NUMBA_CACHE_DIR wins).
use_numba_cache()

#: Compiled without numba's runtime (NRT): the kernel's functions take every array from their
#: caller and make none, so nothing needs counting, and numba would otherwise count every view of
#: the flat arrays (``_seg``), an atomic increment and decrement each, ~160 per interval: 11 % of
#: the kernel. ``_nrt`` is numba's own switch for it (an underscored option; numba's maintainers
#: give it as the way around refcount overhead, numba/numba#2345 and #2350);
#: ``tests/test_kernel_exp.py`` checks that the compiled kernel counts nothing.
NO_REFCOUNTS = {"_nrt": False}

N_PORTS = 4


class Model(IntEnum):
    LOG = 0
    SIGMOID = 1
    ACT = 2
    SOURCE = 3


class Rule(IntEnum):
    STATIC = 0
    DH = 1
    IC = 2
    CHG = 3


class IntScalar(IntEnum):
    N_UNITS = 0
    SUBSTEPS = 1
    INTERVALS_PER_BLOCK = 2
    HIST_LEN = 3          # L: the activity history holds L values per unit, stored twice
    RING_LEN = 4          # filter history length, in intervals
    ACT_ROW_ERROR = 5     # monitored row of ACT's port 0 (S_PA)
    ACT_ROW_RESET = 6     # monitored row of ACT's port 1 (CHG)
    AFF_DELAY = 7         # afferent delay in substeps
    MOTOR_DELAY = 8       # motor delay in substeps
    AFF_SLOTS = 9        # number of afferent samples kept
    POS = 10              # history position of the current time
    INTERVAL = 11         # intervals done so far
    BLOCK = 12            # blocks done so far
    NOISE_ON = 13
    N_SCALARS = 14


class IntSeg(IntEnum):
    SCALARS = 0
    MODEL = 1
    NOISE_ROW = 2
    ADAPT_ROW = 3         # per unit: monitored row of its adaptation trigger port, -1 if none
    DRIVE_SYN = 4         # synapses entering a driving input sum ...
    DRIVE_DST = 5         # ... the offset of their unit's row in DRV ...
    MON_SYN = 6           # synapses at monitored ports ...
    MON_DST = 7           # ... the offset of their row in MON
    PORT_START = 8        # (U*N_PORTS + 1): synapses of unit u at port p are [start, next)
    PRE = 9
    POST = 10
    DELAY_STEP = 11
    DH_LIST = 12
    IC_LIST = 13
    CHG_LIST = 14
    DH_POSTS = 15
    IC_POSTS = 16
    DH_PRES = 17
    OUT_LIST = 18         # synapses leaving a DH presynaptic unit (for sum |w_out|)
    DH_ERR_PORT = 19
    DH_LAT_PORT = 20
    DH_DELAY = 21         # Delta t of eq:rga21 in intervals
    IC_ERR_ROW = 22       # per unit: monitored row of its IC error port
    AFF_UNITS = 23
    ALPHA_UNITS = 24
    MON_UNIT = 25         # per monitored row: its unit
    MON_DRIVES = 26       # per monitored row: 1 if that port also drives its unit
    DRIVE_SRC = 27        # per DRIVE_SYN entry: pre * 2L + L - delay (+ POS: first history read)
    MON_SRC = 28
    SIG_UNITS = 29        # the sigmoid units, in unit order


class FloatScalar(IntEnum):
    DT = 0
    ACT_G = 1
    ACT_THETA = 2
    ACT_GAMMA = 3
    ACT_TAU_U = 4
    ACT_Y_MIN = 5
    ACT_RESET_THR = 6
    ACT_RESET_RATE = 7
    ADAPT_TRIGGER = 8
    ADAPT_CAP = 9
    D2_STEP = 10          # second-derivative filter step, rate * interval
    N_SCALARS = 11


class FloatSeg(IntEnum):
    SCALARS = 0
    BETA = 1
    ETA = 2
    DT_RTAU = 3           # dt / tau (0 for ACT and sources, which have their own update)
    ADAPT_AMP = 4
    NOISE_AMP = 5         # sigma * sqrt(dt), 0 when off
    FAST_PROP = 6         # exp(-interval / tau_fast)
    MID_PROP = 7
    SLOW_PROP = 8
    SOURCE_VALUE = 9
    DES_OUT = 10
    RATE = 11             # per synapse: lrate * interval * scale
    W_SUM = 12
    W_MAX = 13
    LAMBDA = 14
    AFF_WEIGHT = 15
    # state
    ACT = 16
    HIST = 17             # (U, 2L): history, mirrored so any window is contiguous
    LPF_FAST = 18
    LPF_MID = 19
    LPF_SLOW = 20
    RING_FAST = 21        # (U, R): lpf_fast after each interval
    RING_DERIV = 22       # (U, R): lpf_fast - lpf_mid (the derivative estimate) after each interval
    MON_FAST = 23         # per monitored row: filtered input sums
    MON_MID = 24
    MON_SLOW = 25
    ADAPT = 26            # I_adapt
    W = 27
    EJ_SLOW = 28          # per DH synapse: low-passed derivative of its error input
    EAVG_SLOW = 29        # per DH post: low-passed mean error derivative
    AFF_SAMPLES = 30      # (AFF_SLOTS, 18)
    ALPHA_OUT = 31
    # scratch
    DRV = 32              # (U, substeps) driving input sums
    MON = 33              # (N_MON, substeps) monitored input sums
    INV_IN = 34           # per DH post: 1 / sum |w| at its error port
    OUT_NORM = 35         # per DH pre: des_out / sum |w_out|
    AFF_NORM = 36         # per IC post: 1 / sum |w| at its afferent port
    EP = 37
    CP = 38
    CIP = 39
    TARGET = 40           # (substeps, U) scratch
    KICK = 41             # (substeps, U) scratch
    AFF_SUM = 42          # per IC post: sum |w| at its afferent port (kept by the IC update)
    SIG_ARG = 43          # (sigmoid units, substeps) scratch: the arguments of eq:sig ...
    SIG_VAL = 44          # ... and its values


@njit(cache=True, inline="always", **NO_REFCOUNTS)   # inlined: without NRT no call may return an array
def _seg(a, header, k):
    return a[header[2 * k]: header[2 * k] + header[2 * k + 1]]


@njit(cache=True, **NO_REFCOUNTS)
def _back_u(now, steps, ring_len):
    """Ring slot ``steps`` intervals before slot ``now``, unsigned (``now``, ``ring_len`` uint64;
    0 <= steps < ring_len), without a branch."""
    r = now + ring_len - uint64(steps)
    return r - ring_len if r >= ring_len else r


# exp(x) as glibc (2.28 and later, x86-64 with FMA) computes it, bit for bit, in code that numba
# inlines and vectorises: math.exp is a call per value through two wrappers, 4.6 ns with the
# division of sigma(x), a fifth of the kernel (eq:sig runs for ~49 units x 16 substeps a block).
# The algorithm is ARM's optimized-routines exp: x = k ln2/N + r with N = 128, so
# exp(x) = 2^(k/N) e^r; 2^(j/N) (j = k mod N) from a table split into a double H_j and its
# relative tail T_j; e^r - 1 ~ r + C2 r^2 + ... + C5 r^5 (minimax coefficients); the same fused
# multiply-adds, in the same order, as that build. Outside 2^-54 <= |x| < 512 (underflow,
# overflow, tiny arguments, NaN) math.exp takes over.
_EXP_N = 128
_EXP_INV_LN2_N = float.fromhex("0x1.71547652b82fep+7")       # N / ln 2
_EXP_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")   # -ln 2 / N, high part ...
_EXP_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")  # ... and the rest
_EXP_SHIFT = float.fromhex("0x1.8p52")                        # rounds k ln2/N to an integer k
_EXP_C2 = float.fromhex("0x1.ffffffffffdbdp-2")
_EXP_C3 = float.fromhex("0x1.555555555543cp-3")
_EXP_C4 = float.fromhex("0x1.55555cf172b91p-5")
_EXP_C5 = float.fromhex("0x1.1111167a4d017p-7")


def _exp_table(n: int = _EXP_N, bits: int = 200):
    """2^(j/n) = H_j (1 + T_j), j < n: (T_j as float64, bits(H_j) - j 2^52/n as uint64).

    2^(j/n) in fixed point with ``bits`` fraction bits (2^(1/n) by repeated integer square roots,
    then its powers, each product truncated: error < 2^-190); H_j and T_j correctly rounded."""
    import numpy as np

    root = 2 << bits
    for _ in range(n.bit_length() - 1):   # n is a power of 2
        root = math.isqrt(root << bits)
    tails, scaled = np.empty(n), np.empty(n, np.uint64)
    power = 1 << bits
    for j in range(n):
        high = math.ldexp(float(power), -bits)         # int -> float rounds correctly
        numerator, denominator = high.as_integer_ratio()
        exact_high = (numerator << bits) // denominator
        tails[j] = (power - exact_high) / exact_high   # int / int rounds correctly
        scaled[j] = (np.float64(high).view(np.uint64) - np.uint64((j << 52) // n))
        power = (power * root) >> bits
    return tails, scaled


_EXP_TAIL, _EXP_SCALE_BITS = _exp_table()


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c rounded once (llvm.fma: the instruction where the CPU has it)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return sig, codegen


@intrinsic
def _bits(typingctx, x):
    """The IEEE-754 bits of a float64, as uint64."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))
    return types.uint64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, u):
    """The float64 whose IEEE-754 bits are ``u``."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.uint64), codegen


@njit(cache=True, **NO_REFCOUNTS)
def _exp_outside(x):
    """True where ``_exp_reduced`` does not apply: |x| < 2^-54, |x| >= 512, inf or NaN."""
    return ((_bits(x) >> uint64(52)) & uint64(0x7FF)) - uint64(0x3C9) > uint64(0x3E)


@njit(cache=True, **NO_REFCOUNTS)
def _exp_reduced(x):
    """exp(x) for 2^-54 <= |x| < 512, without a branch (see _EXP_N)."""
    kd = _fma(x, _EXP_INV_LN2_N, _EXP_SHIFT)
    ki = _bits(kd)
    kd -= _EXP_SHIFT
    r = _fma(kd, _EXP_NEG_LN2_LO_N, _fma(kd, _EXP_NEG_LN2_HI_N, x))
    j = ki & uint64(_EXP_N - 1)
    scale = _from_bits(_EXP_SCALE_BITS[j] + (ki << uint64(45)))   # 2^(k/N) without T_j
    r2 = r * r
    tmp = _fma(r2 * r2, _fma(r, _EXP_C5, _EXP_C4), _fma(_fma(r, _EXP_C3, _EXP_C2), r2, r + _EXP_TAIL[j]))
    return _fma(scale, tmp, scale)


@njit(cache=True, **NO_REFCOUNTS)
def exp(x):
    """e^x, bit for bit as glibc's exp on x86-64 with FMA (see _EXP_N)."""
    return math.exp(x) if _exp_outside(x) else _exp_reduced(x)


@njit(cache=True, **NO_REFCOUNTS)
def sigmoid(x):
    """sigma(x) = 1/(1 + exp(-x)): eq:sig with the sign the paper drops (notes §3.2)."""
    return 1.0 / (1.0 + exp(-x))


@njit(cache=True, error_model="numpy", **NO_REFCOUNTS)   # no zero-divisor branch (1 + e^-x > 0): the loop vectorises
def _sigmoid_all(x, out):
    """``out[i] = sigmoid(x[i])`` for every i: one vectorised pass, then ``sigmoid`` where the
    reduced exp does not apply."""
    outside = uint64(0)
    for i in range(x.size):
        v = -x[i]
        outside |= uint64(_exp_outside(v))
        out[i] = 1.0 / (1.0 + _exp_reduced(v))
    if outside:
        for i in range(x.size):
            if _exp_outside(-x[i]):
                out[i] = sigmoid(x[i])


@intrinsic
def _sum_rows8(typingctx, out, hist, syn, src, dst, w, n, upos):
    """``out[dst[q] + j] += w[syn[q]] * hist[src[q] + upos + j]`` for j < 8, q < n, in that order.

    Arguments are addresses (uint64) and counts. The eight sums of a row stay in two 4-wide
    registers while consecutive synapses have the same ``dst`` (the lists are sorted by
    postsynaptic unit and port), loaded from ``out`` when a row begins and stored when it ends:
    IEEE multiplications and additions lane by lane, in the same order, so the same results as
    the scalar loop. Numba's own loop stores and reloads the row for every synapse (``out`` and
    ``hist`` are views of one array) and does not vectorise it (numba leaves LLVM's SLP
    vectorizer off).
    """
    sig = types.void(*([types.uint64] * 8))

    def codegen(context, builder, signature, args):
        i64, dbl = ir.IntType(64), ir.DoubleType()
        v4 = ir.VectorType(dbl, 4)
        v4p = v4.as_pointer()
        four = ir.Constant(i64, 4)
        outp = builder.inttoptr(args[0], dbl.as_pointer())
        histp = builder.inttoptr(args[1], dbl.as_pointer())
        synp = builder.inttoptr(args[2], i64.as_pointer())
        srcp = builder.inttoptr(args[3], i64.as_pointer())
        dstp = builder.inttoptr(args[4], i64.as_pointer())
        wp = builder.inttoptr(args[5], dbl.as_pointer())
        n, upos = args[6], args[7]

        def row(d):
            at = builder.gep(outp, [d])
            return builder.bitcast(at, v4p), builder.bitcast(builder.gep(at, [four]), v4p)

        pre = builder.append_basic_block("sr8.pre")
        loop = builder.append_basic_block("sr8.loop")
        flush = builder.append_basic_block("sr8.flush")
        body = builder.append_basic_block("sr8.body")
        last = builder.append_basic_block("sr8.last")
        done = builder.append_basic_block("sr8.done")
        builder.cbranch(builder.icmp_unsigned("!=", n, ir.Constant(i64, 0)), pre, done)
        builder.position_at_end(pre)
        cur0 = builder.load(dstp)
        r_lo, r_hi = row(cur0)
        lo0, hi0 = builder.load(r_lo, align=8), builder.load(r_hi, align=8)
        builder.branch(loop)
        # loop: a new row stores the sums of the one before and loads its own
        builder.position_at_end(loop)
        q = builder.phi(i64)
        cur = builder.phi(i64)
        lo = builder.phi(v4)
        hi = builder.phi(v4)
        d = builder.load(builder.gep(dstp, [q]))
        builder.cbranch(builder.icmp_unsigned("!=", d, cur), flush, body)
        builder.position_at_end(flush)
        c_lo, c_hi = row(cur)
        builder.store(lo, c_lo, align=8)
        builder.store(hi, c_hi, align=8)
        d_lo, d_hi = row(d)
        lo_n, hi_n = builder.load(d_lo, align=8), builder.load(d_hi, align=8)
        builder.branch(body)
        builder.position_at_end(body)
        cur_b = builder.phi(i64)
        cur_b.add_incoming(cur, loop)
        cur_b.add_incoming(d, flush)
        lo_in = builder.phi(v4)
        lo_in.add_incoming(lo, loop)
        lo_in.add_incoming(lo_n, flush)
        hi_in = builder.phi(v4)
        hi_in.add_incoming(hi, loop)
        hi_in.add_incoming(hi_n, flush)
        ws = builder.load(builder.gep(wp, [builder.load(builder.gep(synp, [q]))]))
        h = builder.gep(histp, [builder.add(builder.load(builder.gep(srcp, [q])), upos)])
        hl = builder.load(builder.bitcast(h, v4p), align=8)
        hh = builder.load(builder.bitcast(builder.gep(h, [four]), v4p), align=8)
        wv = builder.insert_element(ir.Constant(v4, ir.Undefined), ws, ir.Constant(ir.IntType(32), 0))
        wv = builder.shuffle_vector(wv, wv, ir.Constant(ir.VectorType(ir.IntType(32), 4), [0, 0, 0, 0]))
        lo_b = builder.fadd(lo_in, builder.fmul(wv, hl))
        hi_b = builder.fadd(hi_in, builder.fmul(wv, hh))
        q1 = builder.add(q, ir.Constant(i64, 1))
        q.add_incoming(ir.Constant(i64, 0), pre)
        q.add_incoming(q1, body)
        cur.add_incoming(cur0, pre)
        cur.add_incoming(cur_b, body)
        lo.add_incoming(lo0, pre)
        lo.add_incoming(lo_b, body)
        hi.add_incoming(hi0, pre)
        hi.add_incoming(hi_b, body)
        builder.cbranch(builder.icmp_unsigned("<", q1, n), loop, last)
        builder.position_at_end(last)
        e_lo, e_hi = row(cur_b)
        builder.store(lo_b, e_lo, align=8)
        builder.store(hi_b, e_hi, align=8)
        builder.branch(done)
        builder.position_at_end(done)
        return context.get_dummy_value()
    return sig, codegen


@njit(cache=True, **NO_REFCOUNTS)
def step_block(ints, floats, ih, fh, noise, afferents):
    """One block as the master runs it: keep ``afferents`` (the plant's sample at the block's
    start, in the slot of this block) and advance (``run_block``). ``alpha_out`` then holds the
    α the plant holds during the next block."""
    si = _seg(ints, ih, IntSeg.SCALARS)
    samples = _seg(floats, fh, FloatSeg.AFF_SAMPLES)
    n_aff = _seg(ints, ih, IntSeg.AFF_UNITS).size
    if n_aff:
        row = (si[IntScalar.BLOCK] % si[IntScalar.AFF_SLOTS]) * n_aff
        for a in range(n_aff):
            samples[row + a] = afferents[a]
    run_block(ints, floats, ih, fh, noise)


@njit(cache=True, **NO_REFCOUNTS)
def run_block(ints, floats, ih, fh, noise):
    """Advance the network by one block; ``noise`` is (noisy units, block substeps) N(0, 1)."""
    si = _seg(ints, ih, IntSeg.SCALARS)
    n_int = si[IntScalar.INTERVALS_PER_BLOCK]
    for k in range(n_int):
        _inputs(ints, floats, ih, fh, k)
        _units(ints, floats, ih, fh, noise, k)
        _update_filters(ints, floats, ih, fh)
        _update_synapses(ints, floats, ih, fh)
        pos = si[IntScalar.POS] + si[IntScalar.SUBSTEPS]
        si[IntScalar.POS] = pos - si[IntScalar.HIST_LEN] if pos >= si[IntScalar.HIST_LEN] else pos
        si[IntScalar.INTERVAL] += 1
    si[IntScalar.BLOCK] += 1
    # alpha as it was delays.motor before the end of the block: what the plant holds next
    hist_len = si[IntScalar.HIST_LEN]
    hist = _seg(floats, fh, FloatSeg.HIST)
    alpha_units = _seg(ints, ih, IntSeg.ALPHA_UNITS)
    alpha_out = _seg(floats, fh, FloatSeg.ALPHA_OUT)
    p_out = si[IntScalar.POS] - si[IntScalar.MOTOR_DELAY]
    if p_out < 0:
        p_out += hist_len
    for i in range(alpha_units.size):
        alpha_out[i] = hist[alpha_units[i] * 2 * hist_len + p_out]


@njit(cache=True, **NO_REFCOUNTS)
def _inputs(ints, floats, ih, fh, k):
    """Driving and monitored input sums of interval ``k`` of the block, every substep."""
    si = _seg(ints, ih, IntSeg.SCALARS)
    n_sub = uint64(si[IntScalar.SUBSTEPS])
    pos = si[IntScalar.POS]
    w = _seg(floats, fh, FloatSeg.W)
    hist = _seg(floats, fh, FloatSeg.HIST)
    drv = _seg(floats, fh, FloatSeg.DRV)
    mon = _seg(floats, fh, FloatSeg.MON)
    drv[:] = 0.0
    mon[:] = 0.0
    # afferent sample that drives A at each substep (delays.afferent after its instant)
    aff_units = _seg(ints, ih, IntSeg.AFF_UNITS)
    aff_weight = _seg(floats, fh, FloatSeg.AFF_WEIGHT)
    aff_samples = _seg(floats, fh, FloatSeg.AFF_SAMPLES)
    n_aff = aff_units.size
    subs = si[IntScalar.SUBSTEPS]
    block_sub = si[IntScalar.INTERVALS_PER_BLOCK] * subs
    first = si[IntScalar.BLOCK] * block_sub + k * subs - si[IntScalar.AFF_DELAY]
    # substep m reads the sample of block m // block_sub (block 0's before the first): the
    # block, hence the row, changes at most once within an interval
    block = first // block_sub if first >= 0 else 0
    next_block = (block + 1) * block_sub
    row = block % si[IntScalar.AFF_SLOTS]
    for j in range(subs):
        if first + j == next_block:
            block += 1
            next_block += block_sub
            row = block % si[IntScalar.AFF_SLOTS]
        for a in range(n_aff):
            drv[aff_units[a] * subs + j] = aff_weight[a] * aff_samples[row * n_aff + a]
    upos = uint64(pos)
    for lst_seg, src_seg, dst_seg, out in (
            (IntSeg.DRIVE_SYN, IntSeg.DRIVE_SRC, IntSeg.DRIVE_DST, drv),
            (IntSeg.MON_SYN, IntSeg.MON_SRC, IntSeg.MON_DST, mon)):
        syn = _seg(ints, ih, lst_seg)
        src_base = _seg(ints, ih, src_seg)
        dst_base = _seg(ints, ih, dst_seg)
        if n_sub % uint64(8) == 0:
            for c in range(uint64(0), n_sub, uint64(8)):
                _sum_rows8(uint64(out.ctypes.data) + uint64(8) * c, uint64(hist.ctypes.data),
                           uint64(syn.ctypes.data), uint64(src_base.ctypes.data),
                           uint64(dst_base.ctypes.data), uint64(w.ctypes.data), uint64(syn.size),
                           upos + c)
            continue
        for q in range(syn.size):
            ws = w[syn[q]]
            src = uint64(src_base[q]) + upos   # in the mirrored history: no wraparound needed
            dst = uint64(dst_base[q])
            for j in range(n_sub):
                out[dst + j] += ws * hist[src + j]
    # a monitored port that also drives its unit adds its sum to the drive
    mon_unit = _seg(ints, ih, IntSeg.MON_UNIT)
    mon_drives = _seg(ints, ih, IntSeg.MON_DRIVES)
    for r in range(mon_unit.size):
        if mon_drives[r]:
            d0 = uint64(mon_unit[r]) * n_sub
            m0 = uint64(r) * n_sub
            for j in range(n_sub):
                drv[d0 + j] += mon[m0 + j]


@njit(cache=True, **NO_REFCOUNTS)
def _units(ints, floats, ih, fh, noise, k):
    """Forward Euler (eq:unit, eq:log, eq:langevin, ACT) over the substeps of interval k.

    The activation values of all substeps come first; the Euler recursion then runs over the
    units in the inner loop (independent, so it vectorises), substep after substep.
    """
    si = _seg(ints, ih, IntSeg.SCALARS)
    n_units = uint64(si[IntScalar.N_UNITS])
    n_sub = uint64(si[IntScalar.SUBSTEPS])
    hist_len = uint64(si[IntScalar.HIST_LEN])
    noise_base = uint64(k * si[IntScalar.SUBSTEPS])
    pos = uint64(si[IntScalar.POS])
    noise_on = si[IntScalar.NOISE_ON]
    model = _seg(ints, ih, IntSeg.MODEL)
    noise_row = _seg(ints, ih, IntSeg.NOISE_ROW)
    beta = _seg(floats, fh, FloatSeg.BETA)
    eta = _seg(floats, fh, FloatSeg.ETA)
    dt_rtau = _seg(floats, fh, FloatSeg.DT_RTAU)
    adapt_amp = _seg(floats, fh, FloatSeg.ADAPT_AMP)
    noise_amp = _seg(floats, fh, FloatSeg.NOISE_AMP)
    source_value = _seg(floats, fh, FloatSeg.SOURCE_VALUE)
    act = _seg(floats, fh, FloatSeg.ACT)
    hist = _seg(floats, fh, FloatSeg.HIST)
    adapt = _seg(floats, fh, FloatSeg.ADAPT)
    drv = _seg(floats, fh, FloatSeg.DRV)
    tgt = _seg(floats, fh, FloatSeg.TARGET)     # (substeps, U): activation values, then x
    kick = _seg(floats, fh, FloatSeg.KICK)      # (substeps, U): noise increments
    one = uint64(1)
    kick[:] = 0.0
    for u in range(n_units):
        kind = model[u]
        row = u * n_sub
        e = eta[u]
        if kind == Model.LOG:
            last, value = math.nan, 0.0
            for j in range(n_sub):
                d = drv[row + j]
                if d != last:  # A's input is often constant over a block
                    value = math.log(1.0 + max(0.0, d - e))                      # eq:log
                    last = d
                tgt[j * n_units + u] = value
        elif kind != Model.SIGMOID:   # (sigmoid units: below, all at once)
            for j in range(n_sub):
                tgt[j * n_units + u] = 0.0
        nr = noise_row[u]
        amp = noise_amp[u] if (noise_on != 0 and nr >= 0) else 0.0
        if amp != 0.0:  # the others' kicks are the 0.0 written above
            for j in range(n_sub):
                kick[j * n_units + u] = amp * noise[nr, noise_base + j]
    # eq:sig for every sigmoid unit and substep in one vectorised pass
    sig_units = _seg(ints, ih, IntSeg.SIG_UNITS)
    sig_arg = _seg(floats, fh, FloatSeg.SIG_ARG)
    sig_val = _seg(floats, fh, FloatSeg.SIG_VAL)
    for i in range(uint64(sig_units.size)):
        u = uint64(sig_units[i])
        b, shift, e = beta[u], adapt_amp[u] * adapt[u], eta[u]
        for j in range(n_sub):
            sig_arg[i * n_sub + j] = b * (drv[u * n_sub + j] - shift - e)          # eq:unit
    _sigmoid_all(sig_arg, sig_val)
    for i in range(uint64(sig_units.size)):
        u = uint64(sig_units[i])
        for j in range(n_sub):
            tgt[j * n_units + u] = sig_val[i * n_sub + j]
    # Euler: x += dt/tau (target - x) + sigma dW (eq:langevin); dt/tau is 0 for ACT and sources
    for j in range(n_sub):
        off = j * n_units
        for u in range(n_units):
            x = act[u] + dt_rtau[u] * (tgt[off + u] - act[u]) + kick[off + u]
            act[u] = x
            tgt[off + u] = x
    for u in range(n_units):
        kind = model[u]
        if kind == Model.SOURCE:
            for j in range(n_sub):
                tgt[j * n_units + u] = source_value[u]
            act[u] = source_value[u]
        elif kind == Model.ACT:
            act[u] = _act_substeps(ints, floats, ih, fh, u, tgt)
    for u in range(n_units):
        base = u * uint64(2) * hist_len
        for j in range(n_sub):
            p = pos + j + one
            if p >= hist_len:
                p -= hist_len
            x = tgt[j * n_units + u]
            hist[base + p] = x
            hist[base + p + hist_len] = x


@njit(cache=True, **NO_REFCOUNTS)
def _act_substeps(ints, floats, ih, fh, u, out):
    """ACT (eq:act1, eq:act2): integrates the S_PA error (port 0), reset by CHG (port 1).

    Writes its substep values into ``out[j * U + u]`` and returns the last one.
    """
    si = _seg(ints, ih, IntSeg.SCALARS)
    sf = _seg(floats, fh, FloatSeg.SCALARS)
    n_units = si[IntScalar.N_UNITS]
    n_sub = si[IntScalar.SUBSTEPS]
    mon = _seg(floats, fh, FloatSeg.MON)
    mon_slow = _seg(floats, fh, FloatSeg.MON_SLOW)
    hist = _seg(floats, fh, FloatSeg.HIST)
    x = hist[u * 2 * si[IntScalar.HIST_LEN] + si[IntScalar.POS]]
    row_e = si[IntScalar.ACT_ROW_ERROR]
    row_r = si[IntScalar.ACT_ROW_RESET]
    g = sf[FloatScalar.ACT_G]
    theta = sf[FloatScalar.ACT_THETA]
    y_min = sf[FloatScalar.ACT_Y_MIN]
    gamma = sf[FloatScalar.ACT_GAMMA]
    tau_u = sf[FloatScalar.ACT_TAU_U]
    dt = sf[FloatScalar.DT]
    y_lpf = sigmoid(g * (mon_slow[row_e] - theta))
    for j in range(n_sub):
        if mon[row_r * n_sub + j] < sf[FloatScalar.ACT_RESET_THR]:
            y = sigmoid(g * (mon[row_e * n_sub + j] - theta))
            y_dist = y - y_min
            if y_dist < 0.0:
                du = x * y_dist
            else:
                du = y_dist * (1.0 - x + gamma * (y - y_lpf)) / tau_u
        else:
            du = -sf[FloatScalar.ACT_RESET_RATE] * x
        x += dt * du
        out[j * n_units + u] = x
    return x


@njit(cache=True, **NO_REFCOUNTS)
def _update_filters(ints, floats, ih, fh):
    """Low-pass filters (exact exponential updates), their histories and I_adapt.

    Each unit filter takes the activity at the start of the interval; the filtered input sums
    take the interval's first-substep sums. I_adapt follows eq:low-pass/eq:decay.
    """
    si = _seg(ints, ih, IntSeg.SCALARS)
    sf = _seg(floats, fh, FloatSeg.SCALARS)
    n_units = si[IntScalar.N_UNITS]
    n_sub = si[IntScalar.SUBSTEPS]
    hist_len = si[IntScalar.HIST_LEN]
    ring_len = si[IntScalar.RING_LEN]
    pos = si[IntScalar.POS]
    slot = (si[IntScalar.INTERVAL] + 1) % ring_len
    fast_prop = _seg(floats, fh, FloatSeg.FAST_PROP)
    mid_prop = _seg(floats, fh, FloatSeg.MID_PROP)
    slow_prop = _seg(floats, fh, FloatSeg.SLOW_PROP)
    hist = _seg(floats, fh, FloatSeg.HIST)
    lpf_fast = _seg(floats, fh, FloatSeg.LPF_FAST)
    lpf_mid = _seg(floats, fh, FloatSeg.LPF_MID)
    lpf_slow = _seg(floats, fh, FloatSeg.LPF_SLOW)
    ring_fast = _seg(floats, fh, FloatSeg.RING_FAST)
    ring_deriv = _seg(floats, fh, FloatSeg.RING_DERIV)
    for u in range(n_units):
        x = hist[u * 2 * hist_len + pos]
        lpf_fast[u] = x + (lpf_fast[u] - x) * fast_prop[u]
        lpf_mid[u] = x + (lpf_mid[u] - x) * mid_prop[u]
        lpf_slow[u] = x + (lpf_slow[u] - x) * slow_prop[u]      # eq:low-pass (exact update)
        ring_fast[u * ring_len + slot] = lpf_fast[u]
        ring_deriv[u * ring_len + slot] = lpf_fast[u] - lpf_mid[u]
    mon = _seg(floats, fh, FloatSeg.MON)
    mon_fast = _seg(floats, fh, FloatSeg.MON_FAST)
    mon_mid = _seg(floats, fh, FloatSeg.MON_MID)
    mon_slow = _seg(floats, fh, FloatSeg.MON_SLOW)
    mon_unit = _seg(ints, ih, IntSeg.MON_UNIT)
    for r in range(mon_unit.size):
        u = mon_unit[r]
        v = mon[r * n_sub]
        mon_fast[r] = v + (mon_fast[r] - v) * fast_prop[u]
        mon_mid[r] = v + (mon_mid[r] - v) * mid_prop[u]
        mon_slow[r] = v + (mon_slow[r] - v) * slow_prop[u]
    adapt_row = _seg(ints, ih, IntSeg.ADAPT_ROW)
    adapt = _seg(floats, fh, FloatSeg.ADAPT)
    trigger = sf[FloatScalar.ADAPT_TRIGGER]
    cap = sf[FloatScalar.ADAPT_CAP]
    for u in range(n_units):
        r = adapt_row[u]
        if r >= 0:
            if mon[r * n_sub] > trigger and adapt[u] < cap:
                adapt[u] = lpf_slow[u] * lpf_slow[u]
            else:
                adapt[u] *= slow_prop[u]                         # eq:decay (exact update)


@njit(cache=True, **NO_REFCOUNTS)
def _update_synapses(ints, floats, ih, fh):
    """One update of every plastic synapse, all from the same (pre-update) weight sums.

    Indices are unsigned (no negative-index wraparound checks) and ring slots are found without
    a branch (``_back_u``): the synapse loops are most of the work of an interval's update.
    """
    si = _seg(ints, ih, IntSeg.SCALARS)
    sf = _seg(floats, fh, FloatSeg.SCALARS)
    ring_len = uint64(si[IntScalar.RING_LEN])
    now = uint64((si[IntScalar.INTERVAL] + 1) % si[IntScalar.RING_LEN])
    pre = _seg(ints, ih, IntSeg.PRE)
    post = _seg(ints, ih, IntSeg.POST)
    delay_step = _seg(ints, ih, IntSeg.DELAY_STEP)
    rate = _seg(floats, fh, FloatSeg.RATE)
    w_sum = _seg(floats, fh, FloatSeg.W_SUM)
    w = _seg(floats, fh, FloatSeg.W)
    ring_fast = _seg(floats, fh, FloatSeg.RING_FAST)
    ring_deriv = _seg(floats, fh, FloatSeg.RING_DERIV)
    n_ports = uint64(N_PORTS)

    dh_list = _seg(ints, ih, IntSeg.DH_LIST)
    if dh_list.size > 0:
        port_start = _seg(ints, ih, IntSeg.PORT_START)
        dh_posts = _seg(ints, ih, IntSeg.DH_POSTS)
        dh_pres = _seg(ints, ih, IntSeg.DH_PRES)
        out_list = _seg(ints, ih, IntSeg.OUT_LIST)
        dh_err_port = _seg(ints, ih, IntSeg.DH_ERR_PORT)
        dh_lat_port = _seg(ints, ih, IntSeg.DH_LAT_PORT)
        dh_delay = _seg(ints, ih, IntSeg.DH_DELAY)
        lam = _seg(floats, fh, FloatSeg.LAMBDA)
        des_out = _seg(floats, fh, FloatSeg.DES_OUT)
        ej_slow = _seg(floats, fh, FloatSeg.EJ_SLOW)
        eavg_slow = _seg(floats, fh, FloatSeg.EAVG_SLOW)
        inv_in = _seg(floats, fh, FloatSeg.INV_IN)
        out_norm = _seg(floats, fh, FloatSeg.OUT_NORM)
        ep = _seg(floats, fh, FloatSeg.EP)
        cp = _seg(floats, fh, FloatSeg.CP)
        cip = _seg(floats, fh, FloatSeg.CIP)
        d2 = sf[FloatScalar.D2_STEP]
        # weight sums of eq:w_norm: every outgoing |w| of each DH presynaptic unit ...
        for i in range(uint64(dh_pres.size)):
            out_norm[uint64(dh_pres[i])] = 0.0
        for i in range(uint64(out_list.size)):
            s = uint64(out_list[i])
            out_norm[uint64(pre[s])] += abs(w[s])
        for i in range(uint64(dh_pres.size)):
            j = uint64(dh_pres[i])
            out_norm[j] = des_out[j] / out_norm[j]
        # ... and, per postsynaptic unit, |w| at the error port, <e'>, <c'(t - Delta t)>, c_i'
        for i in range(uint64(dh_posts.size)):
            u = uint64(dh_posts[i])
            pe, pl = uint64(dh_err_port[u]), uint64(dh_lat_port[u])
            total, mean_e = 0.0, 0.0
            a, b = uint64(port_start[u * n_ports + pe]), uint64(port_start[u * n_ports + pe + uint64(1)])
            for s in range(a, b):
                total += abs(w[s])
                mean_e += ring_deriv[uint64(pre[s]) * ring_len + _back_u(now, delay_step[s], ring_len)]
            inv_in[u] = 1.0 / total
            mean_e = mean_e / (b - a) if b > a else 0.0
            # <e''> ~ <e'> - LPF(<e'>), the filter updated first
            eavg_slow[u] += d2 * (mean_e - eavg_slow[u])
            ep[u] = mean_e - eavg_slow[u]
            r_back = _back_u(now, dh_delay[u], ring_len)
            a, b = uint64(port_start[u * n_ports + pl]), uint64(port_start[u * n_ports + pl + uint64(1)])
            mean_c = 0.0
            for s in range(a, b):
                mean_c += ring_deriv[uint64(pre[s]) * ring_len + r_back]
            cp[u] = mean_c / (b - a) if b > a else 0.0
            cip[u] = ring_deriv[u * ring_len + r_back]
        for i in range(uint64(dh_list.size)):
            s = uint64(dh_list[i])
            j, u = uint64(pre[s]), uint64(post[s])
            ej = ring_deriv[j * ring_len + _back_u(now, delay_step[s], ring_len)]
            ej_slow[s] += d2 * (ej - ej_slow[s])
            zeta = 0.5 * w_sum[s] * (inv_in[u] + out_norm[j])
            ws = w[s]
            ws += lam[s] * rate[s] * (zeta - 1.0) * ws                            # eq:w_norm
            ws -= rate[s] * (ej - ej_slow[s] - ep[u]) * (cip[u] - cp[u]) * ws     # eq:rga21
            w[s] = ws

    ic_list = _seg(ints, ih, IntSeg.IC_LIST)
    if ic_list.size > 0:
        ic_posts = _seg(ints, ih, IntSeg.IC_POSTS)
        ic_err_row = _seg(ints, ih, IntSeg.IC_ERR_ROW)
        w_max = _seg(floats, fh, FloatSeg.W_MAX)
        aff_norm = _seg(floats, fh, FloatSeg.AFF_NORM)
        aff_sum = _seg(floats, fh, FloatSeg.AFF_SUM)
        mon_fast = _seg(floats, fh, FloatSeg.MON_FAST)
        mon_mid = _seg(floats, fh, FloatSeg.MON_MID)
        # the renormalisation divides by the sum the previous update left (AFF_SUM)
        for i in range(uint64(ic_posts.size)):
            u = uint64(ic_posts[i])
            aff_norm[u] = 1.0 / aff_sum[u]
            aff_sum[u] = 0.0
        # each post's new sum is added up in a register over its run of consecutive synapses
        # (in the list's order; a store and reload per synapse would chain them through memory)
        n_ic = uint64(ic_list.size)
        u_run = uint64(post[uint64(ic_list[0])])
        total = aff_sum[u_run]
        norm = aff_norm[u_run]
        row = uint64(ic_err_row[u_run])
        err_diff = mon_fast[row] - mon_mid[row]
        for i in range(n_ic):
            s = uint64(ic_list[i])
            u = uint64(post[s])
            if u != u_run:
                aff_sum[u_run] = total
                u_run = u
                total = aff_sum[u]
                norm = aff_norm[u]
                row = uint64(ic_err_row[u])
                err_diff = mon_fast[row] - mon_mid[row]
            ws = w[s]
            if rate[s] != 0.0:  # a rate of 0 freezes the weight, renormalisation included
                r = uint64(pre[s]) * ring_len + _back_u(now, delay_step[s], ring_len)
                ws *= w_sum[s] * norm                                         # renormalise
                ws *= 1.0 + rate[s] * ring_fast[r] * err_diff                 # eq:inp_corr
                ws = min(ws, w_max[s])
                w[s] = ws
            total += abs(ws)
        aff_sum[u_run] = total

    chg_list = _seg(ints, ih, IntSeg.CHG_LIST)
    for i in range(uint64(chg_list.size)):
        s = uint64(chg_list[i])
        r = uint64(pre[s]) * ring_len + _back_u(now, delay_step[s], ring_len)
        w[s] += rate[s] * (abs(ring_deriv[r]) - w[s])                      # eq:chg_syn
