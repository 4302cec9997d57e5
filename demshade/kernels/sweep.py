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
between two lines, and queries both hulls with its own elevation. Rather
than interpolating the two lines' horizons (a convex combination of maxima,
which overestimates), the row of each line's tangent vertex is read on the
cell's *own* path, a true sample of the cell's profile, and the larger of
the two slopes is kept. The result is never above the true horizon; it
misses a far-field maximum only where neither neighbouring line finds it.
The nearest ``near`` rows are left to the exact per-patch trace (the
caller's), where sampling at rows only would hurt most. Errors are measured
in ``bench/accuracy.py``.
"""

import math

import numpy as np
from numba import njit


BLOCK = 64  # sweep lines advanced together


@njit(cache=True, nogil=True)
def sweep_horizon(z, Fi, Ff, D, ell, per_line, t_floor, near, out):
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
        of ``D`` when ``per_line`` is true.
    t_floor : float
        Horizons below this tangent are reported as ``t_floor``.
    near : int
        Rows left out next to each cell (>= 1): the hull a cell in row ``r``
        queries holds the line's samples of rows ``<= r - near`` only. The
        caller supplies the near field exactly (see ``exact_horizon``).
    out : float64[rows, cols]
        Result; NaN where ``z`` is NaN.
    """
    rows, cols = z.shape
    out[:, :] = t_floor
    if rows == 0 or cols == 0:
        return
    fmin = Fi[0]
    fmax = Fi[0]
    for r in range(rows):
        if Fi[r] < fmin:
            fmin = Fi[r]
        if Fi[r] > fmax:
            fmax = Fi[r]
    # Lines advance together in blocks, row by row, so that the cells and
    # samples of neighbouring lines are neighbours in memory.
    nblk = BLOCK
    sD = np.empty((nblk, rows))  # each line's hull (a stack): distance, height, row
    sH = np.empty((nblk, rows))
    sR = np.empty((nblk, rows), dtype=np.int64)
    tops = np.empty(nblk, dtype=np.int64)
    dls = np.empty(nblk)
    qD = np.empty((nblk, near))  # samples waiting ``near`` rows to join the hull
    qH = np.empty((nblk, near))
    qR = np.empty((nblk, near), dtype=np.int64)
    b_first = -fmax - 1
    b_last = cols - fmin - 1
    for b0 in range(b_first, b_last + 1, nblk):
        nb = min(nblk, b_last + 1 - b0)
        for l in range(nb):
            tops[l] = -1
            dls[l] = 0.0
            for q in range(near):
                qH[l, q] = np.nan
        for r in range(rows):
            f = Ff[r]
            fi = Fi[r]
            slot = r % near
            Dr = D[r]
            for l in range(nb):
                k = b0 + l + fi
                if per_line:
                    if r > 0:
                        p = k + f
                        pc = 0 if p < 0 else (cols - 1 if p > cols - 1 else int(p))
                        dls[l] += ell[pc]
                    Dr = dls[l]
                top = tops[l]
                # the sample of row r - near joins the hull
                hs = qH[l, slot]
                if hs == hs:
                    qH[l, slot] = np.nan
                    Ds = qD[l, slot]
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
                    sR[l, top] = qR[l, slot]
                    tops[l] = top
                if k < -1 or k >= cols:
                    continue
                # the two cells this line passes between query its hull: the
                # tangent from (Dr, zc), walking down from the top while the
                # slope rises (cross-multiplied: all Dr - sD are positive)
                if top >= 0:
                    for side in range(2):
                        kk = k + side
                        if kk < 0 or kk >= cols or (side == 1 and f == 0.0):
                            continue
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
                        # the tangent row of this line, read on the cell's own
                        # path: a true sample of its profile (never too high)
                        rt = sR[l, i]
                        p = (kk - fi) + (Fi[rt] + (Ff[rt] - f))
                        pi = math.floor(p)
                        c0 = int(pi)
                        fr = p - pi
                        if c0 < 0 or c0 >= cols or (fr > 0.0 and c0 + 1 >= cols):
                            continue
                        ha = z[rt, c0]
                        if fr > 0.0:
                            hb = z[rt, c0 + 1]
                            ha = ha + fr * (hb - ha)
                        if ha != ha:
                            continue
                        h = (ha - zc) / den
                        if h > out[r, kk]:
                            out[r, kk] = h
                # the line's own sample waits ``near`` rows before it joins the hull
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
                qD[l, slot] = Dr
                qH[l, slot] = hs
                qR[l, slot] = r
    for r in range(rows):
        for c in range(cols):
            if z[r, c] != z[r, c]:
                out[r, c] = np.nan
