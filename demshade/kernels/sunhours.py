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

:func:`irradiate_sun_rays` is the same pass for ``sunhours --irradiance``: each step's
lit rays weighed per cell by the step's weight per ray (its direct normal irradiance x
hours) times the cosine of the sun's incidence on the cell's slope, from the unit
surface normals of :func:`surface_normals` (the Horn gradient of
:mod:`demshade.kernels.hillshade`, the Lambert term's: ``max(0, n . s)`` is its
``standard`` hillshade of that sun).
"""

import math

import numpy as np
from numba import njit

from . import listen_for_compiles
from .hillshade import _window, horn

listen_for_compiles()


@njit(cache=True, nogil=True, inline="always")
def _blocked(a, d, t, alts, k0, k1):
    """How many of the sorted ray altitudes ``alts[k0:k1]`` lie strictly below the
    horizon ``h = a + t d`` (``a`` itself where ``t == 0``); all of them where ``h`` is
    NaN."""
    h = a if t == 0.0 else a + t * d
    if h != h:
        return k1 - k0
    k = k0
    while k < k1 and alts[k] < h:
        k += 1
    return k - k0


#: :func:`_bracket` of a cell: its rays are counted one by one, all escape, all are blocked.
MIXED, ESCAPE, BLOCKED = 0, 1, 2


@njit(cache=True, nogil=True, inline="always")
def _bracket(a, b, low, high):
    """Whether the horizons interpolated from angle ``a`` to ``b`` (the whole bracket)
    leave every ray from ``low`` to ``high`` lit (:data:`ESCAPE`), hide them all
    (:data:`BLOCKED`), or neither (:data:`MIXED`; also where ``a`` or ``b`` is NaN)."""
    e = a + (b - a)
    if e == e:  # (a and b are numbers)
        lo = a if a <= e else e
        hi = e if a <= e else a
        if hi <= low:
            return ESCAPE
        if lo > high:
            return BLOCKED
    return MIXED


@njit(cache=True, nogil=True, inline="always")
def _count_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start, alts,
               klass, blocked):
    """Add row ``i``'s blocked rays, per weight class, into ``blocked`` ``(classes,
    cols)`` (:func:`count_sun_rays`' arguments)."""
    nq = slot_a.size
    cols = angles.shape[2]
    for q in range(nq):
        ra = angles[slot_a[q], i]
        rb = angles[slot_b[q], i]
        low = ray_lo[q]
        high = ray_hi[q]
        g0 = group_start[q]
        g1 = group_start[q + 1]
        for j in range(cols):
            a = ra[j]
            d = rb[j] - a
            state = _bracket(a, rb[j], low, high)
            if state == ESCAPE:
                continue  # every ray of these steps escapes
            if state == BLOCKED:
                for g in range(g0, g1):
                    blocked[klass[g], j] += alt_start[g + 1] - alt_start[g]
                continue
            for g in range(g0, g1):
                blocked[klass[g], j] += _blocked(a, d, ts[g], alts, alt_start[g],
                                                 alt_start[g + 1])


@njit(cache=True, nogil=True, inline="always")
def _lit_row(blocked, weights, class_rays, out, i):
    """``out[i] = sum over classes c (in order) of weights[c] * (class_rays[c] -
    blocked[c])`` (``blocked`` one row's, ``(classes, cols)``)."""
    nc = weights.size
    for j in range(out.shape[1]):
        acc = 0.0
        for c in range(nc):
            acc += weights[c] * float(class_rays[c] - blocked[c, j])
        out[i, j] = acc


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
    cols = angles.shape[2]
    blocked = np.zeros((weights.size, cols), dtype=np.int64)  # one row's, per class
    for i in range(r0, r1):
        blocked[:] = 0
        _count_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                   alts, klass, blocked)
        _lit_row(blocked, weights, class_rays, out, i)


@njit(cache=True, nogil=True)
def block_sun_rays(angles, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start, alts,
                   klass, r0, r1, blocked):
    """:func:`count_sun_rays`' counts of blocked rays for rows ``r0:r1``, added into
    ``blocked`` ``(classes, rows, cols)`` (int64) instead of turned into hours: the
    brackets of a day can be counted a few at a time (their directions' angles held only
    while they are counted), and :func:`lit_hours` then gives :func:`count_sun_rays`'
    hours, bit for bit (the counts are whole numbers)."""
    for i in range(r0, r1):
        _count_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                   alts, klass, blocked[:, i])


@njit(cache=True, nogil=True)
def lit_hours(blocked, weights, class_rays, r0, r1, out):
    """Rows ``r0:r1`` of :func:`count_sun_rays`' hours from :func:`block_sun_rays`' counts
    ``blocked`` ``(classes, rows, cols)``."""
    for i in range(r0, r1):
        _lit_row(blocked[:, i], weights, class_rays, out, i)


@njit(cache=True, nogil=True, inline="always")
def _irradiate_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                   alts, step, weights, sun, normals, acc):
    """Add row ``i``'s irradiation into ``acc`` (``cols``; :func:`irradiate_sun_rays`'
    arguments)."""
    nq = slot_a.size
    cols = angles.shape[2]
    for q in range(nq):
        ra = angles[slot_a[q], i]
        rb = angles[slot_b[q], i]
        low = ray_lo[q]
        high = ray_hi[q]
        g0 = group_start[q]
        g1 = group_start[q + 1]
        for j in range(cols):
            nx = normals[0, i, j]
            ny = normals[1, i, j]
            nz = normals[2, i, j]
            if nz != nz:
                continue
            a = ra[j]
            d = rb[j] - a
            state = _bracket(a, rb[j], low, high)
            if state == BLOCKED:
                continue  # every ray of these steps is blocked
            escape = state == ESCAPE
            for g in range(g0, g1):
                s = step[g]
                c = nx * sun[s, 0] + ny * sun[s, 1] + nz * sun[s, 2]
                if c <= 0.0:
                    continue
                k0 = alt_start[g]
                k1 = alt_start[g + 1]
                lit = k1 - k0
                if not escape:
                    lit -= _blocked(a, d, ts[g], alts, k0, k1)
                acc[j] += weights[s] * c * float(lit)


@njit(cache=True, nogil=True)
def irradiate_sun_rays(angles, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                       alts, step, weights, sun, normals, r0, r1, out):
    """Direct irradiation of rows ``r0:r1`` into ``out[r0:r1]``: :func:`count_sun_rays`'
    pass with group ``g``'s lit rays weighed by ``weights[step[g]] * max(0, n . sun[step[g]])``.

    ``weights[s]`` is step ``s``'s weight per ray, ``sun[s]`` its unit sun vector (east,
    north, up: the disc's centre), ``normals`` ``(3, rows, cols)`` the cells' unit surface
    normals in the same axes (NaN: nodata, which gets 0 here). The other arguments as
    :func:`count_sun_rays`' (``step`` in place of ``klass``)."""
    cols = angles.shape[2]
    acc = np.zeros(cols)
    for i in range(r0, r1):
        acc[:] = 0.0
        _irradiate_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                       alts, step, weights, sun, normals, acc)
        for j in range(cols):
            out[i, j] = acc[j]


@njit(cache=True, nogil=True)
def irradiate_sun_rays_into(angles, slot_a, slot_b, ray_lo, ray_hi, group_start, ts,
                            alt_start, alts, step, weights, sun, normals, r0, r1, acc):
    """:func:`irradiate_sun_rays` for rows ``r0:r1``, added into ``acc`` ``(rows, cols)``
    (zeros at first) instead of written: the brackets of a day can be counted a few at a
    time, in order, and the sums are :func:`irradiate_sun_rays`', bit for bit (each cell
    adds the same terms in the same order)."""
    for i in range(r0, r1):
        _irradiate_row(angles, i, slot_a, slot_b, ray_lo, ray_hi, group_start, ts, alt_start,
                       alts, step, weights, sun, normals, acc[i])


@njit(cache=True, nogil=True)
def surface_normals(z, dx_row, dy_row, row0, r0, r1, c0, c1, out):
    """Unit surface normals (east, north, up) of ``z[r0:r1, c0:c1]`` into ``out`` ``(3,
    r1 - r0, c1 - c0)``, NaN where ``z`` is: the Horn gradient of
    :func:`demshade.kernels.hillshade.hillshade` (its window, edges extrapolated and
    nodata neighbours taking the cell's value, as the Lambert term asks: ``edges=True``),
    ``n = (x, -y, 1) / sqrt(1 + x^2 + y^2)`` with its ``x`` (minus the eastward slope) and
    ``y`` (the northward slope), so that ``n . s = cos i`` of its ``standard`` mode for
    the sun vector ``s = (cos a sin A, cos a cos A, sin a)``. Arguments as the hillshade
    kernel's."""
    w = np.empty(9, np.float64)
    for i in range(r0, r1):
        dx = dx_row[row0 + i]
        dy = dy_row[row0 + i]
        for j in range(c0, c1):
            z0 = z[i, j]
            if z0 != z0:
                out[0, i - r0, j - c0] = np.nan
                out[1, i - r0, j - c0] = np.nan
                out[2, i - r0, j - c0] = np.nan
                continue
            _window(z, i, j, w)
            for k in range(9):
                if w[k] != w[k]:
                    w[k] = z0
            x, y = horn(w, dx, dy)
            r = math.sqrt(1.0 + (x * x + y * y))
            out[0, i - r0, j - c0] = x / r
            out[1, i - r0, j - c0] = -y / r
            out[2, i - r0, j - c0] = 1.0 / r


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
