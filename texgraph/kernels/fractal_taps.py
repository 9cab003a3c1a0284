"""Band-limited fractal sums by footprint taps: the nodes' ``antialias: auto``.

``fractal_taps`` (``fractal3t`` / ``fractal4t``) is ``gradient_noise.fractal`` (same octaves,
shifts, amplitudes, period and modes) with the footprint given as the pixel's two screen-axis
steps instead of one isotropic width, and octave_fade's tap rule (its section Taps): per block
of ``BLOCK`` samples, the octaves some sample keeps are computed, each at the 1, 2 or 4 taps
``octave_fade.allocate`` gives it out of the evaluations the dropped octaves free, less
``RESERVE`` (evaluations per sample kept back for the footprint geometry, the weights and the
chains), so a block computes at most ceil(octaves) - RESERVE evaluations per sample where
point sampling computes ceil(octaves); its taps' mean is weighted per sample by
``octave_fade.tap_weight`` and the rest of it replaced by its mean. Samples without a
footprint come out as the point-sampled sum (all their taps coincide, their weights are 1),
though not bit for bit: antialias off calls fractal3. Cost, measured (1 thread, kernel only,
fbm 10 octaves on bench/accuracy.py's receding plane at 512 x 384): 1.55x point sampling's
(1.37x before point sampling's own loads and stores lost their wraparound selects, which
made it 1.42x faster and this kernel 1.21x). Where it goes (perf samples in this kernel):
the noise evaluations half (6.1 octaves a sample and their 2.9 taps, against point
sampling's 10), the footprint pass 8.5 % (2.4 ns a sample, compute-bound: the same with its
inputs in cache), forming the taps' coordinates 9.4 %, loading the points 9 %, the weights
about 5 %. The taps are what makes the rule >= 2x closer than point sampling: RESERVE 2
leaves ridged 1.85x closer on bench/accuracy.py's proof plane (8 octaves, 256 x 192),
RESERVE 3 every mode there under 2x; so RESERVE stays 1, short of point sampling's cost.

Bakes: a footprint that is one sample's for all (``uniform``) gives every block the same
octaves, taps and weights. ``plan_uniform`` works them out once; where no octave needs taps
(a bake at its own resolution keeps every octave it can resolve) the nodes run
``gradient_noise.fractal`` with those per-octave weights instead: the same values, bit for
bit, at point sampling's cost.

Chains: ridged's feedback is not linear, so once an octave is evaluated at 2 taps the sum runs
as 2 chains (one per half of the pixel along L), at 4 taps as 4 (one per cell), each fed by
its own taps and the chains' mean is the value. Turbulence keeps chains too when ``slots`` is
given (marble, kernels/pattern.py ``marble``): per chain the part of the sum its taps differ
in, on top of the common sum; slot i (the cells of a 4-tap split) is written from the chain
that covers it, chain (i ns) // 4 of ns.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from texgraph.kernels import octave_fade as of
from texgraph.kernels.gradient_noise import MAX_OCTAVES, _scratch, mode_mean, octave_noise
from texgraph.kernels.lowlevel import INLINE, stack_array
from texgraph.kernels.noise_blocks import BLOCK, VEC, load_points, pad_points, store_block
from texgraph.kernels.octave_fade import _FM, FBM, RIDGED

RESERVE = 1  # evaluations per sample a block keeps back for the taps' own work (see above)
_SLOTS = 4 * BLOCK  # 4 values per sample: the chains (stack array sizes must be literals)
_GAINS = 2 * MAX_OCTAVES


@njit(**INLINE)
def _f32_of_bits(b):
    """The float32 (>= 0, finite or +inf) whose bits are b, as a float64."""
    e, mant = b >> 23, b & 0x7FFFFF
    if e == 255:
        return math.inf
    return math.ldexp(float(mant | 0x800000), e - 150) if e > 0 else math.ldexp(mant, -149)


@njit(nogil=True, fastmath=_FM, error_model="numpy")
def _geometry(b0, m, uniform, mx, geo, la, ax, c, log_lac, F):
    """a**2, W_C a**2 and W_C b**2 of sample j into la[0..2][j] and its noise-space axes L, S
    into ax[0..5][j] (``octave_fade.footprint_axes``, once per sample: a second pass for the
    axes of the blocks that use taps -- nearly all of a receding plane's -- cost 2.8 ns a
    sample against this pass's 2.2). Returns (how many octaves some sample keeps (f a <
    2**TAP_TOP; all of them without a footprint), the block's largest a**2, log2 of the RMS
    a and b over every 16th sample with a footprint -- the block's typical footprint -- and
    whether it has any). Straight loops and integer reductions only (float ones would not
    vectorise without reassociation; a**2 >= 0 orders as its float32 bits do). Compiled
    apart (one call per block), which keeps the octave loop small enough for LLVM to
    optimise steadily."""
    fields = of.block_fields(geo, b0, m, uniform)
    cf = F(c)
    if uniform:
        r = of.footprint_axes(np.int64(0), mx, fields)  # int64, as below: one signature
        for j in range(m):
            la[0][j], la[1][j], la[2][j] = F(r[6]), cf * F(r[6]), cf * F(r[7])
            ax[0][j], ax[1][j], ax[2][j] = F(r[0]), F(r[1]), F(r[2])
            ax[3][j], ax[4][j], ax[5][j] = F(r[3]), F(r[4]), F(r[5])
    else:
        for j in range(m):
            r = of.footprint_axes(j, mx, fields)
            la[0][j], la[1][j], la[2][j] = F(r[6]), cf * F(r[6]), cf * F(r[7])
            ax[0][j], ax[1][j], ax[2][j] = F(r[0]), F(r[1]), F(r[2])
            ax[3][j], ax[4][j], ax[5][j] = F(r[3]), F(r[4]), F(r[5])
    bits = la[0][:m].view(np.int32)
    low, high = np.int32(0x7F800000), np.int32(0)  # +inf's bits, 0
    for j in range(m):
        low, high = min(low, bits[j]), max(high, bits[j])
    amin2, amax2 = _f32_of_bits(low), _f32_of_bits(high)
    ncomp = 99  # a sample without a footprint (a = 0) needs every octave
    if low > 0:
        top = (of.TAP_TOP - 0.5 * math.log2(amin2)) / log_lac
        ncomp = int(math.ceil(min(max(top, -1.0), 99.0)))
    if uniform:  # one footprint: itself (a sum would round differently with the block size)
        if low == 0:
            return ncomp, amax2, 0.0, 0.0, False
        return ncomp, amax2, 0.5 * math.log2(la[0][0]), 0.5 * math.log2(
            max(la[2][0] / c, la[0][0] * 1e-12)), True
    sa, sb, cnt = 0.0, 0.0, 0
    for j in range(0, m, 16):
        sa += la[0][j]
        sb += la[2][j]
        cnt += 1 if la[0][j] > 0 else 0
    if cnt == 0:  # none of those has a footprint: every sample
        for j in range(m):
            sa += la[0][j]
            sb += la[2][j]
            cnt += 1 if la[0][j] > 0 else 0
    if cnt == 0:
        return ncomp, amax2, 0.0, 0.0, False
    sb = max(sb / c, sa * 1e-12)
    return ncomp, amax2, 0.5 * math.log2(sa / cnt), 0.5 * math.log2(sb / cnt), True


@njit(**INLINE)
def _plan(b0, m, uniform, mx, geo, la, ax, c, log_lac, nmax, octaves, gain, mode, kk, gains,
          F):
    """Block [b0, b0 + m)'s octaves: (how many are computed, its largest a**2, its finest tap
    pattern), the taps of each into kk and the footprint geometry into la, ax (``_geometry``)."""
    ncomp, amax2, lam, lbm, has = _geometry(b0, m, uniform, mx, geo, la, ax, c, log_lac, F)
    ncomp = min(ncomp, nmax)
    for o in range(ncomp):
        kk[o] = 1
    if has and ncomp > 0 and nmax - ncomp > RESERVE:
        return ncomp, amax2, of.allocate(kk, gains, ncomp, nmax - ncomp - RESERVE, lam, lbm,
                                         log_lac, gain, octaves, mode)
    return ncomp, amax2, of.SINGLE


@njit(**INLINE, fastmath=_FM)
def _cell_scales(f, na, nb, F):
    """What turns sample j's la[0..2][j] into ``tap_weight``'s arguments at lattice frequency
    f for taps on an na x nb split: f**2, f**2 / na**2, f**2 / nb**2 (as F)."""
    return F(f * f), F(f * f / (na * na)), F(f * f / (nb * nb))


@njit(**INLINE, fastmath=_FM)
def _first_weight(la, scales, F):
    """``tap_weight`` of sample 0 (a uniform footprint's, for every sample)."""
    f2, ia, ib = scales
    return of.tap_weight(la[0][0] * f2, la[1][0] * ia, la[2][0] * ib, F)


@njit(**INLINE, fastmath=_FM)
def _spread_term(ampo, w, kind, F):
    """What an octave of amplitude ampo and weight w (kind 1; kind 2: none kept) adds to
    marble's phase spread: the share of its variance its taps leave out, ampo**2 (1 - w**2)."""
    return ampo * ampo * (F(1.0) - (w * w if kind == 1 else F(0.0)))


@njit(cache=True, nogil=True, fastmath=_FM)
def plan_uniform(geo, mx, octaves, lac, gain, mode, kinds, weights, spread):
    """For a footprint that is one sample's for all (``uniform``: a bake), whether
    ``fractal_taps`` computes every block at one tap per octave (pattern SINGLE, so no
    chains); then, for float32, each octave's kind (``octave_fade.octave_kind``) into kinds
    (MAX_OCTAVES,) int64, its weight into weights (MAX_OCTAVES,) float32 and the sum that
    fractal_taps writes as every sample's spread (marble's slots) into spread (1,) float32:
    what ``gradient_noise.fractal`` needs to give fractal_taps' values, bit for bit, at point
    sampling's cost, with no per-block geometry or weights (the slots are then all the sum,
    the codes SINGLE)."""
    F = np.float32
    la = (stack_array(VEC, F), stack_array(VEC, F), stack_array(VEC, F))
    ax = (stack_array(VEC, F), stack_array(VEC, F), stack_array(VEC, F),
          stack_array(VEC, F), stack_array(VEC, F), stack_array(VEC, F))
    kk, gains = stack_array(MAX_OCTAVES, np.int64), stack_array(_GAINS, np.float64)
    octaves = min(max(octaves, 0.0), float(MAX_OCTAVES))
    nmax = int(np.ceil(octaves))
    log_lac = max(math.log2(lac), 1e-9)
    c = of.W_C[mode]
    lo, one = np.int64(0), np.int64(1)  # not literals: the types fractal_taps compiles for
    ncomp, amax2, pattern = _plan(lo, one, one > lo, mx, geo, la, ax, c, log_lac, nmax, octaves,
                                  gain, mode, kk, gains, F)
    if pattern != of.SINGLE:
        return False
    f, amp, sp = 1.0, 1.0, F(0.0)
    for o in range(nmax):
        kinds[o] = of.octave_kind(o, ncomp, c, amax2, f)
        # one tap: its cell is the whole pixel (na = nb = 1)
        weights[o] = _first_weight(la, _cell_scales(f, one, one, F), F) \
            if kinds[o] == 1 else F(1.0)
        if kinds[o] != 0:
            sp += _spread_term(F(amp * min(1.0, octaves - o)), weights[o], kinds[o], F)
        f *= lac
        amp *= gain
    spread[0] = sp
    return True


@njit(inline="always", fastmath=_FM)  # numba-level: its stack arrays join the kernel's frame
def _tap_octave(bx, by, bz, bw, ax, m, f, o, per, tab, pat, mode, off, ns, n, gs, F, four):
    """Octave o's signal at the taps of ``pat``: into n for one tap, else their mean into n
    or (ns > 1 chains) each tap's into the chains it feeds (chain c at gs[c BLOCK:]). The
    kernel's only site of the noise (a second one cost 20-40 % of the octave loop's speed
    here, and each costs seconds of compile). Inlined: compiled apart, its call (with the
    scratch arrays set up again per block and octave) cost 6 % of the kernel."""
    sc = _scratch(F)
    tx, ty, tz = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64), \
        stack_array(BLOCK, np.float64)
    tsum = stack_array(BLOCK, F)
    ntap = of.tap_pattern(pat)[0]
    for t in range(ntap):
        if ntap > 1:
            u, v = of.tap_offset(pat, t)
            fu, fv = F(u), F(v)
            for j in range(m):
                tx[j] = bx[j] + (fu * ax[0][j] + fv * ax[3][j])
                ty[j] = by[j] + (fu * ax[1][j] + fv * ax[4][j])
                tz[j] = bz[j] + (fu * ax[2][j] + fv * ax[5][j])
        octave_noise(tx if ntap > 1 else bx, ty if ntap > 1 else by, tz if ntap > 1 else bz,
                     bw, m, f, o, per, tab, sc, F, n, four)
        of.signal(mode, m, off, n)
        if ntap == 1:
            return
        if ns > 1:  # 2 chains: tap t; 4 chains: tap t of 4, or taps 2t, 2t + 1 of a pair
            for c in range(ns):
                if (c * ntap) // ns == t:
                    for j in range(m):
                        gs[c * BLOCK + j] = n[j]
        else:
            for j in range(m):
                tsum[j] = n[j] if t == 0 else tsum[j] + n[j]
    if ns == 1:
        inv = F(1.0 / ntap)
        for j in range(m):
            n[j] = tsum[j] * inv


@njit(**INLINE)
def _widen(a4, p4, acc, prev, m, ns, new, ridged, F):
    """From ns to new chains (1 -> 2 or 4, 2 -> 4): new chain c continues old chain
    c ns // new; a first split starts from the single chain (ridged) or from 0 (turbulence
    keeps the common part in acc)."""
    for c in range(new - 1, -1, -1):
        src = (c * ns) // new
        for j in range(m):
            if ns == 1:
                a4[c * BLOCK + j] = acc[j] if ridged else F(0.0)
                p4[c * BLOCK + j] = prev[j]
            else:
                a4[c * BLOCK + j] = a4[src * BLOCK + j]
                p4[c * BLOCK + j] = p4[src * BLOCK + j]


@njit(cache=True, nogil=True, fastmath=_FM)
def fractal_taps(lo, hi, p, w, xf, geo, uniform, mx, tab, octaves, lac, gain, offset,
                 feedback, mode, period, F, out, slots, spread, codes, four):
    """``gradient_noise.fractal`` band-limited by footprint taps, 3-D or (``four``) 4-D (w as
    in ``gradient_noise.fractal4``; taps move in xyz only); ``fractal3t`` / ``fractal4t``
    call it.

    geo = (fw, duv_dx, duv_dy, dpdu, dpdv): flattened float32 (N,), (N * 2,), (N * 2,),
    (N * 3,), (N * 3,) context fields, or one sample's (``uniform``: a bake); mx (9,)
    float32, row-major 3 x 3, maps an object-space step into noise space; fw (noise units)
    stands in where the tangents are 0 (``octave_fade.footprint_axes``). slots (N * 4,) F,
    spread (N,) F and codes (N,) uint8 (else all three (0,)): turbulence per slot, its
    sum_o amplitude_o**2 (1 - weight_o**2) and the block's finest tap pattern.
    """
    bx, by, bz = stack_array(BLOCK, np.float64), stack_array(BLOCK, np.float64), \
        stack_array(BLOCK, np.float64)
    bw = stack_array(BLOCK, np.float64)
    ax = (stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F),
          stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F))
    la = (stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F))
    n, wt = stack_array(BLOCK, F), stack_array(BLOCK, F)
    acc, prev, sp = stack_array(BLOCK, F), stack_array(BLOCK, F), stack_array(BLOCK, F)
    gs, a4, p4 = stack_array(_SLOTS, F), stack_array(_SLOTS, F), stack_array(_SLOTS, F)
    kk, gains = stack_array(MAX_OCTAVES, np.int64), stack_array(_GAINS, np.float64)
    octaves = min(max(octaves, 0.0), float(MAX_OCTAVES))
    nmax = int(np.ceil(octaves))
    log_lac = max(math.log2(lac), 1e-9)
    ws = 1 if w.shape[0] > 1 else 0
    mean = mode_mean(mode, offset, four, F)
    c = of.W_C[mode]
    off, fb = F(offset), F(feedback)
    ridged, chained = mode == RIDGED, mode == RIDGED or slots.shape[0] > 0
    for b0 in range(lo, hi, BLOCK):
        m = min(BLOCK, hi - b0)
        load_points(p, w, ws, xf, b0, m, bx, by, bz, bw, four)
        ncomp, amax2, pattern = _plan(b0, m, uniform, mx, geo, la, ax, c, log_lac, nmax,
                                      octaves, gain, mode, kk, gains, F)
        mm = pad_points(m, bx, by, bz, bw)
        for j in range(m, mm):
            la[0][j], la[1][j], la[2][j] = F(0.0), F(0.0), F(0.0)
        if pattern != of.SINGLE:
            for k in range(6):
                for j in range(m, mm):
                    ax[k][j] = F(0.0)
        for j in range(mm):
            acc[j] = F(0.0)
            prev[j] = F(1.0)
            sp[j] = F(0.0)
            n[j] = F(0.0)  # read (times a zero weight) while no octave has been computed
        ns = 1  # chains so far
        f, amp = 1.0, 1.0
        for o in range(nmax):
            ampo = F(amp * min(1.0, octaves - o))
            kind = of.octave_kind(o, ncomp, c, amax2, f)
            ntap = 1
            if o < ncomp:
                per = max(1, int(round(period * f))) if period > 0 else 0
                pat = pattern if kk[o] == 4 else of.PAIR if kk[o] == 2 else of.SINGLE
                ntap, na, nb = of.tap_pattern(pat)
                if chained and ns < ntap:
                    _widen(a4, p4, acc, prev, mm, ns, ntap, ridged, F)
                    ns = ntap
                _tap_octave(bx, by, bz, bw, ax, mm, f, o, per, tab, pat, mode, off,
                            ns if chained else 1, n, gs, F, four)
                if kind == 1:
                    f2, ia, ib = _cell_scales(f, na, nb, F)
                    if uniform:  # one weight, so no sample's bits depend on its place in
                        # the block (vector and scalar divisions may round apart)
                        w0 = _first_weight(la, (f2, ia, ib), F)
                        for j in range(mm):
                            wt[j] = w0
                    else:
                        for j in range(mm):
                            wt[j] = of.tap_weight(la[0][j] * f2, la[1][j] * ia,
                                                  la[2][j] * ib, F)
            # the chains take every octave (ridged) or those at several taps (turbulence,
            # whose common part goes to acc)
            if ns > 1 and (ridged or ntap > 1):
                for ch in range(ns):
                    k = ch * BLOCK
                    of.add_octave(a4[k:k + BLOCK], p4[k:k + BLOCK],
                                  gs[k:k + BLOCK] if ntap > 1 else n, wt, mm, kind, mean, ampo,
                                  o > 0, fb, ridged, F)
            elif mode != FBM or kind != 2:
                of.add_octave(acc, prev, n, wt, mm, kind, mean, ampo, o > 0, fb, ridged, F)
            if slots.shape[0] > 0 and kind != 0:
                for j in range(mm):
                    sp[j] += _spread_term(ampo, wt[j], kind, F)
            f *= lac
            amp *= gain
        want = slots.shape[0] > 0
        sb = slots[4 * b0:4 * (b0 + m)]
        if ns > 1:  # the chains' mean (ridged), or the common part plus it (turbulence)
            inv = F(1.0 / ns)
            for j in range(m):
                s = a4[j]
                for ch in range(1, ns):
                    s += a4[ch * BLOCK + j]
                base = F(0.0) if ridged else acc[j]
                if want:  # slot i: the chain covering it
                    for i in range(4):
                        sb[4 * j + i] = base + a4[((i * ns) // 4) * BLOCK + j]
                acc[j] = base + s * inv
        elif want:
            for j in range(m):
                for i in range(4):
                    sb[4 * j + i] = acc[j]
        store_block(out, b0, m, acc)
        if want:
            store_block(spread, b0, m, sp)
            cb = codes[b0:b0 + m]
            for j in range(m):
                cb[j] = pattern


def fractal3t(lo, hi, p, xf, geo, uniform, mx, tab, octaves, lac, gain, offset, feedback,
              mode, period, F, out, slots, spread, codes):
    """``fractal_taps`` in 3-D (a kernel for ``parallel.run``)."""
    fractal_taps(lo, hi, p, xf[0], xf, geo, uniform, mx, tab, octaves, lac, gain, offset,
                 feedback, mode, period, F, out, slots, spread, codes, False)


def fractal4t(lo, hi, p, w, xf, geo, uniform, mx, tab, octaves, lac, gain, offset, feedback,
              mode, period, F, out, slots, spread, codes):
    """``fractal_taps`` in 4-D."""
    fractal_taps(lo, hi, p, w, xf, geo, uniform, mx, tab, octaves, lac, gain, offset,
                 feedback, mode, period, F, out, slots, spread, codes, True)
