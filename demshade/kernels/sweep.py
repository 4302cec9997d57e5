"""O(n) horizon sweep along sun-aligned lines (Numba, plain arrays).

After Dozier & Frew (1990) and Timonen & Westerholm (2010): along a straight
line toward the sun, the horizon of every point is the tangent from that
point to the upper convex hull of the profile between it and the sun. Walking
the line away from the sun and keeping the hull on a stack costs amortised
O(1) per point, with unlimited reach.

The raster is given *oriented* (see :class:`demshade.paths.SweepGeometry`):
the sun lies toward row 0 and line ``b`` crosses row ``r`` at column
``b + Fi[r] + Ff[r]``. In each row a line's sample is the linear (bilinear on
a row) interpolation between its two neighbouring cells. Each cell lies
between two lines and queries the hull of the nearer one (at most half a
column away): with several passes, the farther line never changed the
worst case measured by ``bench/accuracy.py``, and skipping it saves a
quarter of a pass; a single pass queries both (``both``). Rather
than taking the line's horizon (which belongs to another profile), the row
of the line's tangent vertex is read on the cell's *own* path, a true
sample of the cell's profile. The result is never above the true horizon; it
misses a far-field maximum only where neither neighbouring line finds it.
Samples are taken where a line crosses a row and where it crosses a
column line (the surface is linear along both), so narrow crests between
rows are not missed. The nearest ``near`` rows are left to the exact
per-patch trace (the caller's). Errors are measured
in ``bench/accuracy.py``.
"""

import math

import numpy as np
from numba import njit

from . import listen_for_compiles

listen_for_compiles()

BLOCK = 64  # sweep lines advanced together


@njit(cache=True, nogil=True, inline="always")
def _int_range(a):
    """``(min, max)`` of a non-empty int64 array by one loop (``a.min()`` compiles numpy's
    generic reductions: about half a second of a cold start; inlined, as a function of its
    own it is compiled and cached separately)."""
    lo = a[0]
    hi = a[0]
    for k in range(1, a.size):
        v = a[k]
        lo = v if v < lo else lo
        hi = v if v > hi else hi
    return lo, hi


@njit(cache=True, nogil=True, inline="always")
def _path_ratio(A, B, C, t, s0, L, zc, curv):
    """(h(t) - zc) / s - curv s at row fraction ``t`` of a patch, ``s = s0 - t L``."""
    sd = s0 - t * L
    return (A + t * (B + C * t) - zc) / sd - curv * sd


@njit(cache=True, nogil=True, inline="always")
def _patch_peak(z, ri, c0, fc, x0, dq, s0, L, zc, curv, best):
    """``best`` raised to the highest ``(h - zc) / s - curv s`` on a cell's own path in the
    patch of rows ``ri .. ri + 1``, columns ``c0 .. c0 + 1`` (where its sample lay, at
    column fraction ``fc``).

    The path crosses the band at columns ``x0 + dq t`` (row fraction ``t``), at ground
    distance ``s0 - t L`` from the cell. The heights are a quadratic of ``t``: its value
    at the ends of the path's piece in the patch and at the stationary points of the
    ratio (curvature aside) are all true points of the path, so the result never exceeds
    its true horizon. Unchanged when a corner is nodata or the piece is not in the raster,
    and where the heights are convex along the path (no saddle: the sample's readback is
    kept, as elsewhere in the sweep).
    """
    rows, cols = z.shape
    if c0 + 1 >= cols or s0 - L <= 0.0 or L <= 0.0:
        return best
    z00 = z[ri, c0]
    b = z[ri + 1, c0] - z00
    c = z[ri, c0 + 1] - z00
    d = z[ri + 1, c0 + 1] - z00 - b - c
    if not d * dq < 0.0:  # False for NaN corners too
        return best
    w0 = x0 - c0
    # the path's piece in the patch's columns: c0 <= x0 + dq t <= c0 + 1
    t_lo = 0.0
    t_hi = 1.0
    if dq > 0.0:
        # max(t_lo, u_lo) and min(t_hi, u_hi) as the builtins compare (which compile an
        # implementation of their own on a first run)
        u_lo = -w0 / dq
        u_hi = (1.0 - w0) / dq
        t_lo = u_lo if u_lo > t_lo else t_lo
        t_hi = u_hi if u_hi < t_hi else t_hi
    elif dq < 0.0:
        u_lo = (1.0 - w0) / dq
        u_hi = -w0 / dq
        t_lo = u_lo if u_lo > t_lo else t_lo
        t_hi = u_hi if u_hi < t_hi else t_hi
    elif not (0.0 <= w0 <= 1.0):
        return best
    if not t_lo <= t_hi:
        return best
    A = z00 + c * w0
    B = b + c * dq + d * w0
    C = d * dq
    g = _path_ratio(A, B, C, t_lo, s0, L, zc, curv)
    if g > best:
        best = g
    g = _path_ratio(A, B, C, t_hi, s0, L, zc, curv)
    if g > best:
        best = g
    if C != 0.0:
        # d/dt of (h - zc) / (s0 - t L) = 0: C L t^2 - 2 C s0 t - (B s0 + (A - zc) L) = 0
        a2 = C * L
        b2 = -2.0 * C * s0
        c2 = -(B * s0 + (A - zc) * L)
        disc = b2 * b2 - 4.0 * a2 * c2
        if disc >= 0.0:
            q = -0.5 * (b2 + math.copysign(math.sqrt(disc), b2))
            for tr in (q / a2, c2 / q if q != 0.0 else -1.0):
                if t_lo < tr < t_hi:
                    g = _path_ratio(A, B, C, tr, s0, L, zc, curv)
                    if g > best:
                        best = g
    return best


@njit(cache=True, nogil=True)
def sweep_horizon(z, Fi, Ff, D, ell, per_line, t_floor, near, curv, both, part, parts, out):
    """Tangent of the horizon angle of every cell of an oriented raster.

    Parameters
    ----------
    z : float64[rows, cols]
        Oriented elevations, metres (NaN = nodata, never blocks).
    Fi, Ff : int64[rows], float64[rows]
        Integer and fractional column offset of the lines in each row.
    D : float64[rows]
        Ground distance (metres) of each row along a line, from row 0.
    ell : float64[cols]
        Ground length (metres) of one row step at each column, used instead
        of ``D`` when ``per_line`` is true: the step of the path that starts
        in that column (a cell's own); a cell's horizon is measured with its
        own column's steps, whichever line found its tangent vertex.
    t_floor : float
        Horizons below this tangent are reported as ``t_floor``.
    near : int
        Rows left out next to each cell (>= 1): the hull a cell in row ``r``
        queries holds the line's samples of rows ``<= r - near`` only. The
        caller supplies the near field exactly (see ``exact_horizon``).
    curv : float
        Earth curvature and refraction, 1/m (the surface drops ``curv s^2``
        at distance ``s``); applied to the samples read on each cell's path.
    both : bool
        Each cell queries both lines it lies between, not only the nearer
        (for a single pass, where no other pass brings a line close).
    part, parts : int
        Sweep only the ``part``-th of ``parts`` contiguous ranges of lines
        (for threads; the element-wise maximum of all parts is the answer).
    out : float64[rows, cols]
        Result; NaN where ``z`` is NaN.
    """
    rows, cols = z.shape
    out[:, :] = t_floor
    if rows == 0 or cols == 0:
        return
    fmin, fmax = _int_range(Fi)
    # Between rows r - 1 and r every line crosses at most one column line, at
    # the same fraction tx[r] of the step for all lines (they are translates),
    # at column (line's base at r - 1) + cx[r]; there the surface is linear
    # along the column, so the crossing is an exact sample too.
    tx = np.empty(rows, np.float64)
    tx[:] = -1.0
    cx = np.empty(rows, np.int64)
    cx[:] = 0
    for r in range(1, rows):
        q0 = Ff[r - 1]
        dq = (Fi[r] - Fi[r - 1]) + (Ff[r] - Ff[r - 1])
        if dq > 0.0 and q0 > 0.0 and 1.0 < dq + q0:
            if 1.0 - q0 < dq:
                tx[r] = (1.0 - q0) / dq
                cx[r] = 1
        elif dq < 0.0 and q0 > 0.0 and q0 < -dq:
            tx[r] = q0 / (-dq)
            cx[r] = 0
    # The (at most two) segments of every line between rows r - 1 and r, split at the
    # column crossing: row fractions sta..stb, the patch's column offset sob from the
    # line's base at r - 1, and the line's column fraction sw0 in that patch at r - 1
    # (sw0 < 0: no segment). Along a segment the surface is a quadratic of the fraction.
    sta = np.empty((rows, 2), np.float64)
    sta[:, :] = 0.0
    stb = np.empty((rows, 2), np.float64)
    stb[:, :] = 0.0
    sob = np.empty((rows, 2), np.int64)
    sob[:, :] = 0
    sw0 = np.empty((rows, 2), np.float64)
    sw0[:, :] = -1.0
    sdq = np.empty(rows, np.float64)
    sdq[:] = 0.0
    for r in range(1, rows):
        q0 = Ff[r - 1]
        dq = (Fi[r] - Fi[r - 1]) + (Ff[r] - Ff[r - 1])
        sdq[r] = dq
        t = tx[r]
        n = 2 if t > 0.0 else 1
        for e in range(n):
            ta = 0.0 if e == 0 else t
            tb = (t if n == 2 else 1.0) if e == 0 else 1.0
            ob = math.floor(q0 + dq * 0.5 * (ta + tb))
            sta[r, e] = ta
            stb[r, e] = tb
            sob[r, e] = ob
            sw0[r, e] = q0 - ob
    # Lines advance together in blocks, row by row, so that the cells and
    # samples of neighbouring lines are neighbours in memory.
    nblk = BLOCK
    cap = 4 * rows
    sD = np.empty((nblk, cap), np.float64)  # each line's hull (a stack): distance, height,
    sH = np.empty((nblk, cap), np.float64)  # and row position (fractional for crossings)
    sP = np.empty((nblk, cap), np.float64)
    tops = np.empty(nblk, np.int64)
    dls = np.empty(nblk, np.float64)
    # samples wait ``near`` rows to join the hull, four per row in order along the line:
    # the top of the segment before the column crossing, the crossing, the top of the
    # segment after it, the row's own sample
    nq = 4 * near
    qD = np.empty((nblk, nq), np.float64)
    qH = np.empty((nblk, nq), np.float64)
    qP = np.empty((nblk, nq), np.float64)
    b_first = -fmax - 1
    b_last = cols - fmin - 1
    nblocks = (b_last - b_first) // nblk + 1
    lo = b_first + nblk * ((nblocks * part) // parts)
    hi = b_first + nblk * ((nblocks * (part + 1)) // parts)
    for b0 in range(lo, b_last + 1 if b_last + 1 < hi else hi, nblk):  # min(hi, b_last + 1)
        nb = b_last + 1 - b0 if b_last + 1 - b0 < nblk else nblk
        for l in range(nb):
            tops[l] = -1
            dls[l] = 0.0
            for q in range(nq):
                qH[l, q] = np.nan
        for r in range(rows):
            f = Ff[r]
            fi = Fi[r]
            slot = 4 * (r % near)
            Dr = D[r]
            step = D[r] - D[r - 1] if r > 0 else 0.0
            for l in range(nb):
                k = b0 + l + fi
                if per_line:
                    if r > 0:
                        p = k + f
                        pc = 0 if p < 0 else (cols - 1 if p > cols - 1 else math.floor(p))
                        step = ell[pc]
                        dls[l] += step
                    Dr = dls[l]
                top = tops[l]
                # the samples of row r - near (crossing first) join the hull
                for e in range(4):
                    hs = qH[l, slot + e]
                    if hs != hs:
                        continue
                    qH[l, slot + e] = np.nan
                    Ds = qD[l, slot + e]
                    while top >= 1:
                        # pop the top while it lies on or under the chord to the one below
                        if ((sH[l, top - 1] - hs) * (Ds - sD[l, top])
                                >= (sH[l, top] - hs) * (Ds - sD[l, top - 1])):
                            top -= 1
                        else:
                            break
                    top += 1
                    sD[l, top] = Ds
                    sH[l, top] = hs
                    sP[l, top] = qP[l, slot + e]
                tops[l] = top
                if k < -1 or k >= cols:
                    continue
                # the nearer of the two cells this line passes between queries its
                # hull: the tangent from (Dr, zc), walking down from the top while
                # the slope rises (cross-multiplied: all Dr - sD are positive)
                if top >= 0:
                    for side in range(2):
                        kk = k + side
                        if kk < 0 or kk >= cols or (side == 1 and f == 0.0):
                            continue
                        if not both and (side == 0) == (f > 0.5):
                            continue  # the other line lies nearer to this cell
                        zc = z[r, kk]
                        if zc != zc:
                            continue
                        i = top
                        num = sH[l, i] - zc
                        den = Dr - sD[l, i]
                        while i > 0:
                            n2 = sH[l, i - 1] - zc
                            d2 = Dr - sD[l, i - 1]
                            if n2 * den >= num * d2:
                                num = n2
                                den = d2
                                i -= 1
                            else:
                                break
                        # the tangent vertex's position, read on the cell's own
                        # path: a true sample of its profile (so never too high)
                        rp = sP[l, i]
                        ri = math.floor(rp)
                        fr = rp - ri
                        pcol = (kk - fi) + (Fi[ri] + (Ff[ri] - f))
                        if fr > 0.0:
                            pcol += fr * ((Fi[ri + 1] - Fi[ri]) + (Ff[ri + 1] - Ff[ri]))
                        pf = math.floor(pcol)
                        c0 = pf
                        fc = pcol - pf
                        if c0 < 0 or c0 >= cols or (fc > 0.0 and c0 + 1 >= cols):
                            continue
                        ha = z[ri, c0]
                        if fc > 0.0:
                            ha = ha + fc * (z[ri, c0 + 1] - ha)
                        if fr > 0.0:
                            hb = z[ri + 1, c0]
                            if fc > 0.0:
                                hb = hb + fc * (z[ri + 1, c0 + 1] - hb)
                            ha = ha + fr * (hb - ha)
                        if ha != ha:
                            continue
                        if per_line:
                            # the distance along the cell's own path, not the line's: a
                            # line between two rows steps as its upper row, and a cell of
                            # the other row steps farther or less far (a horizon above the
                            # true one where its steps are longer)
                            den = (r - rp) * ell[kk]
                        h = (ha - zc) / den - curv * den
                        if not per_line and ri + 1 < rows:
                            # the best point of the cell's own path inside the patch that
                            # holds this sample: the line's peak lies up to half a column
                            # off the path, whose own peak may sit elsewhere in the patch
                            h = _patch_peak(z, ri, c0, fc, (kk - fi) + (Fi[ri] + (Ff[ri] - f)),
                                            (Fi[ri + 1] - Fi[ri]) + (Ff[ri + 1] - Ff[ri]),
                                            Dr - D[ri], D[ri + 1] - D[ri], zc, curv, h)
                        if h > out[r, kk]:
                            out[r, kk] = h
                # this line's samples wait ``near`` rows before they join the hull:
                # the column crossing since row r - 1, then the row's own sample
                t = tx[r]
                if t > 0.0:
                    c = b0 + l + Fi[r - 1] + cx[r]
                    if 0 <= c < cols:
                        za = z[r - 1, c]
                        zb = z[r, c]
                        if za == za and zb == zb:
                            qD[l, slot + 1] = Dr - (1.0 - t) * step
                            qH[l, slot + 1] = za + t * (zb - za)
                            qP[l, slot + 1] = (r - 1) + t
                if r > 0:
                    # inside a patch the line's height is a quadratic; where it peaks
                    # between two samples (a saddle patch: a spike's corner), the peak is
                    # a sample too, or lines grazing a spike would miss it
                    kp = b0 + l + Fi[r - 1]
                    for e in range(2):
                        if sw0[r, e] < 0.0:
                            continue
                        cb = kp + sob[r, e]
                        if cb < 0 or cb + 1 >= cols:
                            continue
                        z00 = z[r - 1, cb]
                        zb_ = z[r, cb] - z00
                        zc_ = z[r - 1, cb + 1] - z00
                        zd_ = z[r, cb + 1] - z00 - zb_ - zc_
                        dq = sdq[r]
                        c2 = zd_ * dq
                        if not c2 < 0.0:  # False for NaN corners too
                            continue
                        w0 = sw0[r, e]
                        tpk = -(zb_ + zc_ * dq + zd_ * w0) / (2.0 * c2)
                        if not (sta[r, e] < tpk < stb[r, e]):
                            continue
                        wp = w0 + dq * tpk
                        hp = z00 + zb_ * tpk + zc_ * wp + zd_ * tpk * wp
                        q = slot + 2 * e
                        qD[l, q] = Dr - (1.0 - tpk) * step
                        qH[l, q] = hp
                        qP[l, q] = (r - 1) + tpk
                if k < 0 or (f > 0.0 and k + 1 >= cols):
                    continue
                za = z[r, k]
                if f > 0.0:
                    zb = z[r, k + 1]
                    if za == za and zb == zb:
                        hs = za + f * (zb - za)
                    else:
                        continue  # nodata never blocks
                else:
                    if za != za:
                        continue
                    hs = za
                qD[l, slot + 3] = Dr
                qH[l, slot + 3] = hs
                qP[l, slot + 3] = r
    for r in range(rows):
        for c in range(cols):
            if z[r, c] != z[r, c]:
                out[r, c] = np.nan


@njit(cache=True, nogil=True, inline="always")
def _lit_lines(Fi, Ff, cols, wide, ra, rb, ca, cb):
    """The lit proofs' line geometry over a window of ``cols`` columns whose core is rows
    ``ra .. rb - 1``, columns ``ca .. cb - 1`` (see :func:`sweep_lit`): ``(span, nq,
    b_first, nl, l_lo, l_hi, dmax, gm)``."""
    span = 3 + 2 * wide  # columns of a line's range in one row
    nq = cols + span - 1  # E[q]: columns q - span + 1 .. q of rows r - 1, r
    fmin, fmax = _int_range(Fi)
    b_first = -fmax - span
    b_last = cols - fmin + wide
    nl = b_last - b_first + 1
    # the lines through the core (a cell belongs to the line at or left of it)
    l_lo = nl
    l_hi = 0
    for r in range(ra, rb):
        base = Fi[r] + (1 if Ff[r] > 0.0 else 0) + b_first
        l_lo = ca - base if ca - base < l_lo else l_lo
        l_hi = cb - base if cb - base > l_hi else l_hi
    l_lo = l_lo if l_lo > 0 else 0
    l_hi = l_hi if l_hi < nl else nl
    dmax = 0  # most columns a line steps between two rows
    for r in range(1, rb):
        d = Fi[r] - Fi[r - 1]
        d = d if d > 0 else -d
        dmax = d if d > dmax else dmax
    gm = 2 * dmax + 1  # margins: a line's next row is up to dmax columns off
    return span, nq, b_first, nl, l_lo, l_hi, dmax, gm


@njit(cache=True, nogil=True, inline="always")
def _row_segments(z, r, Fi, D, t_low, wide, span, nq, b_first, nl, l_lo, l_hi, dmax, gm,
                  zp, E, H, seg):
    """Row ``r`` of the lit proofs' sweep: its corner maxima over ``span`` columns (``E``,
    ``H`` updated) and, for ``r >= 1``, ``seg[L]``, the bound ``corner height + t_low *
    D[r]`` of the segment (rows ``r - 1 .. r``) of each core line ``L`` in ``l_lo ..
    l_hi - 1`` (``-inf`` where the line has none); False for row 0 (no segment)."""
    cols = z.shape[1]
    # this row's maxima over ``span`` columns where the core's lines need them (q of
    # line L is L + sh): E within dmax columns of the lines, H within dmax more
    sh = b_first + Fi[r] + 2 + wide
    ea = l_lo + sh - dmax - 1
    eb = l_hi + sh + dmax + 1
    qa = l_lo + sh - gm - 1
    qb = l_hi + sh + gm + 1
    qa = qa if qa > 0 else 0
    qb = qb if qb < nq else nq
    c_a = qa - span + 1
    c_b = qb if qb < cols else cols
    for c in range(c_a if c_a > 0 else 0, c_b):
        v = z[r, c]
        zp[c + span - 1] = v if v == v else -np.inf
    for q in range(qa, qb):
        m = zp[q]
        for e in range(1, span):
            x = zp[q + e]
            m = m if m > x else x
        if ea <= q < eb:
            h = H[q]
            E[q] = m if m > h else h
        H[q] = m
    if r == 0:
        return False
    # this row's segment (rows r - 1 .. r) of the core's lines
    dk = Fi[r - 1] - Fi[r]
    wD = t_low * D[r]
    lo = -sh - dk if -sh - dk < -sh else -sh  # max(0, min(-sh, -sh - dk))
    lo = lo if lo > 0 else 0
    hi = nq - sh - dk if nq - sh - dk > nq - sh else nq - sh  # min(nl, max(...))
    hi = hi if hi < nl else nl
    lo = lo if lo > l_lo else l_lo
    hi = hi if hi < l_hi else l_hi
    for L in range(l_lo, l_hi):
        seg[L] = -np.inf
    for L in range(lo, hi):
        q = L + sh
        e = E[q] if 0 <= q < nq else -np.inf
        q2 = q + dk
        if dk != 0 and 0 <= q2 < nq:
            e2 = E[q2]
            if e2 > e:
                e = e2
        seg[L] = e + wD
    return True


@njit(cache=True, nogil=True)
def sweep_lit(z, Fi, Ff, D, t_low, near, wide, ra, rb, ca, cb, out):
    """Cells whose far field certainly cannot rise above the tangent ``t_low``.

    ``z`` is oriented as for :func:`sweep_horizon` (sun toward row 0, lines
    ``b + Fi[r] + Ff[r]``). The path of a cell lies, at every row, less than one
    column to the right of the line at or left of it (paths are translates of
    the lines; on grids whose cell size changes with the row, within ``wide``
    more columns on either side, see the caller), so between rows ``r' - 1`` and
    ``r'`` it only touches bilinear patches whose corners lie in those two rows
    and in the line's columns ``k - wide .. k + 2 + wide`` (one more where the
    line steps a column); no point there is higher than the highest of those
    corners. ``D[r]`` is a lower bound of the ground distance along a path from
    row 0 to row ``r`` (differences are used), so no point there is nearer than
    ``D[r] - D[r']``. A cell in row ``r`` is marked (``out[r, c] = True``) when,
    for every ``r' <= r - near``, that highest corner is at or under
    ``z[r, c] + t_low * (D[r] - D[r'])``: a running maximum along each line, O(1)
    per cell. The rows ``r - near < r' <= r`` are the caller's (the exact
    trace). Earth curvature only lowers the far field, so it is left out (the
    test stays conservative), and a 1e-12 relative margin covers rounding.
    Nodata never blocks; rows past an edge of the raster hold no surface.

    Only the cells of the core, oriented rows ``ra .. rb - 1`` and columns
    ``ca .. cb - 1``, are marked (the others are False), and only the lines
    through it are swept (a tile's halo is mostly off its core's lines): the
    marks there are those of a sweep of every line.
    """
    rows, cols = z.shape
    out[:, :] = False
    rb = rb if rb < rows else rows
    ca = ca if ca > 0 else 0
    cb = cb if cb < cols else cols
    if rows == 0 or cols == 0 or ra >= rb or ca >= cb:
        return
    span, nq, b_first, nl, l_lo, l_hi, dmax, gm = _lit_lines(Fi, Ff, cols, wide, ra, rb,
                                                           ca, cb)
    E = np.empty(nq, np.float64)  # this row's segment maxima
    zp = np.empty(cols + 2 * (span - 1), np.float64)  # the row, nodata as -inf, padded
    zp[:] = -np.inf
    H = np.empty(nq, np.float64)  # the previous row's maxima over ``span`` columns
    H[:] = -np.inf
    seg = np.empty(nl, np.float64)  # this row's segment bounds, per line
    M = np.empty(nl, np.float64)  # per line: running max of (corner height + t_low * D[r'])
    M[:] = -np.inf
    ring = np.empty((near, nl), np.float64)  # rows that wait before joining M (near > 1)
    ring[:, :] = -np.inf
    for r in range(rb):
        slot = r % near
        if near > 1 and r >= near:
            for L in range(l_lo, l_hi):
                w = ring[slot, L]
                if w > M[L]:
                    M[L] = w
        if r >= ra:
            # core cells of row r against their line (the one at or left of each cell)
            base = Fi[r] + (1 if Ff[r] > 0.0 else 0) + b_first
            lim0 = t_low * D[r]
            for c in range(ca, cb):
                v = z[r, c]
                lim = v + lim0
                out[r, c] = M[c - base] <= lim - 1e-12 * abs(lim)  # False for NaN
            if r == rb - 1:
                break
        if not _row_segments(z, r, Fi, D, t_low, wide, span, nq, b_first, nl, l_lo, l_hi,
                             dmax, gm, zp, E, H, seg):
            continue
        for L in range(l_lo, l_hi):
            w = seg[L]
            if near > 1:
                ring[slot, L] = w
            elif w > M[L]:
                M[L] = w


@njit(cache=True, nogil=True)
def sweep_lit_levels(z, Fi, Ff, D, t_low, levels, wide, ra, rb, ca, cb, out):
    """:func:`sweep_lit` for several near fields in one pass.

    ``levels`` (int64, ascending, at least 1) are near fields in rows. ``out[r, c]``
    (uint8) is the index ``i`` of the first level that :func:`sweep_lit` with
    ``near = levels[i]`` marks (its far field beyond ``levels[i]`` rows cannot rise
    above ``t_low``), 255 where none does (NaN cells, cells outside the core). The
    marks are those of :func:`sweep_lit` (the oracle; tests compare every level): the
    running maximum over a line's segments is kept for the last ``levels[-1]`` rows, and
    level ``i`` reads it ``levels[i]`` rows late.
    The caller traces a cell of level ``i`` exactly over its nearest ``levels[i]``
    rows, and no further.
    """
    rows, cols = z.shape
    out[:, :] = 255
    nlev = levels.size
    near = levels[nlev - 1]
    rb = rb if rb < rows else rows
    ca = ca if ca > 0 else 0
    cb = cb if cb < cols else cols
    if rows == 0 or cols == 0 or ra >= rb or ca >= cb:
        return
    span, nq, b_first, nl, l_lo, l_hi, dmax, gm = _lit_lines(Fi, Ff, cols, wide, ra, rb,
                                                           ca, cb)
    E = np.empty(nq, np.float64)  # this row's segment maxima
    zp = np.empty(cols + 2 * (span - 1), np.float64)  # the row, nodata as -inf, padded
    zp[:] = -np.inf
    H = np.empty(nq, np.float64)  # the previous row's maxima over ``span`` columns
    H[:] = -np.inf
    seg = np.empty(nl, np.float64)  # this row's segment bounds, per line
    # per line: P, the running max of (corner height + t_low * D[r']) over the segments
    # r' <= r, and its value after each of the last ``near`` rows (level i compares a
    # cell of row r with P after row r - levels[i])
    P = np.empty(nl, np.float64)
    P[:] = -np.inf
    hist = np.empty((near, nl), np.float64)
    hist[:, :] = -np.inf
    for r in range(rb):
        slot = r % near
        if r >= ra:
            # core cells of row r against their line (the one at or left of each cell)
            base = Fi[r] + (1 if Ff[r] > 0.0 else 0) + b_first
            lim0 = t_low * D[r]
            for c in range(ca, cb):
                v = z[r, c]
                lim = v + lim0
                lim = lim - 1e-12 * abs(lim)
                L = c - base
                for i in range(nlev):
                    n = levels[i]
                    m = hist[(r - n) % near, L] if r >= n else -np.inf
                    if m <= lim:  # never for NaN
                        out[r, c] = i
                        break
            if r == rb - 1:
                break
        if not _row_segments(z, r, Fi, D, t_low, wide, span, nq, b_first, nl, l_lo, l_hi,
                             dmax, gm, zp, E, H, seg):
            continue
        hs = hist[slot]
        for L in range(l_lo, l_hi):
            w = seg[L]
            m = P[L]
            m = w if w > m else m
            P[L] = m
            hs[L] = m




@njit(cache=True, nogil=True, inline="always")
def _row_low(z, r, k0):
    """Lowest of ``z[r, k0 .. k0 + 2]``: no point of row ``r`` between columns ``k0`` and
    ``k0 + 2`` is lower (the surface is linear along a row). ``-inf`` where a corner of
    rows ``r, r + 1``, columns ``k0 - 1 .. k0 + 2`` is nodata: the patches through which a
    path reaches that stretch of row ``r`` from row ``r + 1`` are then all surface, so the
    trace evaluates the point."""
    m = np.inf
    for q in range(k0 - 1, k0 + 3):
        a = z[r, q]
        b = z[r + 1, q]
        if a != a or b != b:
            return -np.inf
        if q >= k0 and a < m:
            m = a
    return m


@njit(cache=True, nogil=True)
def sweep_dark(z, Fi, Ff, D, t_ceil, window, out):
    """Cells whose horizon certainly rises above the tangent ``t_ceil``: the dark proof.

    The mirror of :func:`sweep_lit`, from below. ``z`` is oriented as for
    :func:`sweep_horizon`; the lines must be the paths' exact translates
    (uniform grids). A cell's path crosses row ``r' < r`` less than one column
    right of its line, so within the line's columns ``k .. k + 2`` there; the
    surface there is no lower than the lowest of those three corners, a true
    lower bound of a point on the cell's own path, ``D[r] - D[r']`` away (where
    the patches that lead there are surface: :func:`_row_low`). A cell
    in row ``r`` is marked when, for some ``r - window <= r' < r``, that bound is
    above ``z[r, c] + t_ceil * (D[r] - D[r'])``: a running maximum of
    ``bound + t_ceil * D[r']`` along each line (over the last ``window`` rows, by
    block prefix and suffix maxima, where ``window < rows``), O(1) per cell.
    The caller passes ``t_ceil`` raised by ``curv * S`` (Earth curvature drops a
    point ``s <= S`` away by ``curv * s**2 <= curv * S * s``) and a ``window``
    inside the trace's reach. Rows and columns on the raster's edge are not
    used, nodata never counts, and a margin of 1e-9 of the heights covers
    rounding (of ``D`` against the trace's own distances too).
    """
    rows, cols = z.shape
    out[:, :] = False
    if rows < 3 or cols < 5:
        return
    fmin, fmax = _int_range(Fi)
    b_first = -fmax - 3
    nl = cols - fmin + fmax + 4
    win = window if window < rows else rows
    windowed = win < rows
    if win < 1:
        return
    # suffix maxima within blocks of ``win`` rows (only for a window shorter than the raster)
    S = np.empty((rows if windowed else 1, nl), np.float64)
    if windowed:
        for r in range(rows - 1, -1, -1):
            last = r % win == win - 1 or r == rows - 1
            lo = 1 - b_first - Fi[r]
            hi = cols - 4 - b_first - Fi[r] + 1  # k0 + 2 <= cols - 2
            lo = lo if lo > 0 else 0
            hi = hi if hi < nl else nl
            for L in range(nl):
                w = -np.inf
                if 1 <= r < rows - 1 and lo <= L < hi:
                    w = _row_low(z, r, L + b_first + Fi[r]) + t_ceil * D[r]
                if not last:
                    p = S[r + 1, L]
                    w = w if w > p else p
                S[r, L] = w
    P = np.empty(nl, np.float64)  # prefix maxima (of the current block)
    for L in range(nl):
        P[L] = -np.inf
    for r in range(rows):
        if r >= 2:
            base = Fi[r] + (1 if Ff[r] > 0.0 else 0) + b_first
            a = r - win
            lim0 = t_ceil * D[r]
            for c in range(1, cols - 1):
                v = z[r, c]
                if v != v:
                    continue
                L = c - base
                m = P[L]
                if windowed and a >= 1:
                    s = S[a, L]
                    m = m if m > s else s
                lim = v + lim0
                out[r, c] = m > lim + 1e-9 * (abs(lim) + abs(m) + 1.0)
        if windowed and r % win == 0:
            for L in range(nl):
                P[L] = -np.inf
        if 1 <= r < rows - 1:  # (the last row is nobody's far field)
            lo = 1 - b_first - Fi[r]
            hi = cols - 4 - b_first - Fi[r] + 1
            lo = lo if lo > 0 else 0
            hi = hi if hi < nl else nl
            wD = t_ceil * D[r]
            for L in range(lo, hi):
                w = _row_low(z, r, L + b_first + Fi[r]) + wD
                if w > P[L]:
                    P[L] = w
