"""O(n) horizon sweep along sun-aligned lines (Numba, plain arrays).

After Dozier & Frew (1990) and Timonen & Westerholm (2010): along a straight
line toward the sun, the horizon of every point is the tangent from that
point to the upper convex hull of the profile between it and the sun. Walking
the line away from the sun and keeping the hull on a stack costs amortised
O(1) per point, with unlimited reach.

The raster is given *oriented* (see :class:`demshade.paths.SweepGeometry`):
the sun lies toward row 0 and line ``b`` crosses row ``r`` at column
``b + Fi[r] + Ff[r]``. In each row, a line's sample is the linear (bilinear on
a row) interpolation between its two neighbouring cells, and the two cells it
passes between query the line's hull with their *own* elevation. A cell's
horizon is the distance-weighted mean of the two lines passing either side of
it (the lines are one column apart, so the weights are ``1 - Ff`` and
``Ff``). Rows are the only sample points and a cell's far field is
interpolated between two lines: that is the method's approximation, so the
nearest ``near`` rows are left to the exact per-patch march, where it would
hurt most (measured in ``bench/accuracy.py``).
"""

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _hull_tangent(sD, sH, top, Dq, hq):
    """Largest slope from ``(Dq, hq)`` to the hull on the stack; -inf if empty."""
    if top < 0:
        return -math.inf
    i = top
    best = (sH[i] - hq) / (Dq - sD[i])
    while i > 0:
        cand = (sH[i - 1] - hq) / (Dq - sD[i - 1])
        if cand >= best:
            best = cand
            i -= 1
        else:
            break
    return best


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
    out[:, :] = 0.0
    if rows == 0 or cols == 0:
        return
    fmin = Fi[0]
    fmax = Fi[0]
    for r in range(rows):
        if Fi[r] < fmin:
            fmin = Fi[r]
        if Fi[r] > fmax:
            fmax = Fi[r]
    sD = np.empty(rows)
    sH = np.empty(rows)
    qD = np.empty(near)  # samples waiting to join the hull (ring buffer)
    qH = np.empty(near)
    for b in range(-fmax - 1, cols - fmin):
        top = -1
        dline = 0.0
        for q in range(near):
            qH[q] = np.nan
        for r in range(rows):
            k = b + Fi[r]
            f = Ff[r]
            if per_line:
                if r > 0:
                    p = k + f
                    pc = 0 if p < 0 else (cols - 1 if p > cols - 1 else int(p))
                    dline += ell[pc]
                Dr = dline
            else:
                Dr = D[r]
            # the sample of row r - near joins the hull
            slot = r % near
            hs = qH[slot]
            qH[slot] = np.nan
            if hs == hs:
                Ds = qD[slot]
                while top >= 1:
                    s_top = (sH[top] - hs) / (Ds - sD[top])
                    s_prev = (sH[top - 1] - hs) / (Ds - sD[top - 1])
                    if s_prev >= s_top:
                        top -= 1
                    else:
                        break
                top += 1
                sD[top] = Ds
                sH[top] = hs
            if k < -1 or k >= cols:
                continue
            # the two cells this line passes between query its hull
            if k >= 0:
                zc = z[r, k]
                if zc == zc:
                    h = _hull_tangent(sD, sH, top, Dr, zc)
                    out[r, k] += (1.0 - f) * (h - t_floor if h > t_floor else 0.0)
            if f > 0.0 and k + 1 < cols:
                zc = z[r, k + 1]
                if zc == zc:
                    h = _hull_tangent(sD, sH, top, Dr, zc)
                    out[r, k + 1] += f * (h - t_floor if h > t_floor else 0.0)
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
            qD[slot] = Dr
            qH[slot] = hs
    # interpolated excess over the floor: no excess gives exactly ``t_floor``
    for r in range(rows):
        for c in range(cols):
            if z[r, c] != z[r, c]:
                out[r, c] = np.nan
            else:
                out[r, c] += t_floor
