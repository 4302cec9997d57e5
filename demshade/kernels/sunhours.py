"""Sun hours' ray counts against interpolated horizon angles (Numba).

One pass over the cells, row by row (each bracket along a row in turn, the row's counts
held per weight class): each cell reads the angles of the directions bracketing the
steps' azimuths, interpolates them as ``h = a + t (b - a)`` and counts the rays of each
step strictly below ``h`` (blocked), exactly as sun hours' numpy oracle
(``tests/test_sunhours.py``) does with ``numpy.searchsorted``. A bracket (two
neighbouring directions) whose angles both lie at or under the lowest ray of all the
steps between them blocks none of them; one whose angles both lie over the highest ray
blocks all of them: no step is visited. The bound is exact in floating point: for
``0 <= t <= 1``, ``fl(a + fl(t fl(b - a)))`` lies between ``a`` and
``fl(a + fl(b - a))`` (rounding is monotone).

:func:`split_angles` lets the angles be computed only where they
matter: the cells at the floor or over the ceiling are written in one pass, the others marked
for one ``numpy.arctan`` with ``where=`` (numpy's, not ``math.atan``: where numpy has a
vector arctangent of its own the two may differ in the last bit).
"""

import numpy as np
from numba import njit

from . import listen_for_compiles

listen_for_compiles()


@njit(cache=True, nogil=True)
def count_sun_rays(angles, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start, alts,
                   klass, weights, class_rays, r0, r1, out):
    """Lit hours of rows ``r0:r1`` into ``out[r0:r1]``.

    ``angles`` ``(m, rows, cols)`` horizon angles (radians) of the used directions.
    Bracket ``q`` interpolates from slot ``slot_a[q]`` to ``slot_b[q]``; its steps' ray
    groups are ``group_start[q]:group_start[q + 1]``, with the lowest and highest ray
    ``ray_lo[q]``, ``ray_hi[q]``. Group ``g``: fraction ``ts[g]`` of the way (0: the
    first direction's angle itself), sorted ray altitudes ``alts[alt_start[g]:alt_start[g +
    1]]``, weight class ``klass[g]``. ``out = sum over classes c (in order) of
    weights[c] * (class_rays[c] - rays blocked in c)``. A NaN ``h`` blocks every ray
    (``searchsorted`` puts NaN after every value).
    """
    nq = slot_a.size
    nc = weights.size
    cols = angles.shape[2]
    blocked = np.zeros((nc, cols), dtype=np.int64)  # one row's, per class
    for i in range(r0, r1):
        blocked[:] = 0
        for q in range(nq):
            ra = angles[slot_a[q], i]
            rb = angles[slot_b[q], i]
            low = ray_lo[q]
            high = ray_hi[q]
            g0 = group_start[q]
            g1 = group_start[q + 1]
            for j in range(cols):
                a = ra[j]
                b = rb[j]
                d = b - a
                e = a + d
                if e == e:  # (a and b are numbers)
                    lo = a if a <= e else e
                    hi = e if a <= e else a
                    if hi <= low:
                        continue  # every ray of these steps escapes
                    if lo > high:
                        for g in range(g0, g1):
                            blocked[klass[g], j] += alt_start[g + 1] - alt_start[g]
                        continue
                for g in range(g0, g1):
                    t = ts[g]
                    h = a if t == 0.0 else a + t * d
                    k0 = alt_start[g]
                    k1 = alt_start[g + 1]
                    if h != h:
                        blocked[klass[g], j] += k1 - k0
                        continue
                    k = k0
                    while k < k1 and alts[k] < h:
                        k += 1
                    blocked[klass[g], j] += k - k0
        for j in range(cols):
            acc = 0.0
            for c in range(nc):
                acc += weights[c] * float(class_rays[c] - blocked[c, j])
            out[i, j] = acc


@njit(cache=True, nogil=True)
def split_angles(h, floor, ceiling, floor_angle, hidden, out, rest):
    """One pass over horizon tangents ``h`` (2-D): where ``h <= floor`` write
    ``floor_angle`` into ``out``, where ``h > ceiling`` write ``hidden``; every other cell
    (NaN included) is marked in ``rest`` for an arctangent (``numpy.arctan(h, out=out,
    where=rest)``). Returns how many were marked."""
    m = 0
    for i in range(h.shape[0]):
        for j in range(h.shape[1]):
            v = h[i, j]
            left = False
            if v <= floor:
                out[i, j] = floor_angle
            elif v > ceiling:
                out[i, j] = hidden
            else:
                left = True
                m += 1
            rest[i, j] = left
    return m
