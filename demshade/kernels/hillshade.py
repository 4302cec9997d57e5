"""gdaldem's hillshade kernel (Numba, plain arrays): Horn / Zevenbergen-Thorne 3 x 3.

Used by :mod:`demshade.hillshading` and by the Lambert term of the shading.

Hillshade follows ``gdaldem hillshade`` formula for formula (GDAL's
``apps/gdaldem_lib.cpp``), so that byte output agrees with it:

* gradients: Horn (1981) or Zevenbergen & Thorne (1987) over the 3 x 3
  window ``w0..w8`` (row-major, ``w4`` the cell)::

      Horn  x = ((w0 + 2 w3 + w6) - (w2 + 2 w5 + w8)) / (8 dx)
            y = ((w0 + 2 w1 + w2) - (w6 + 2 w7 + w8)) / (8 dy)
      ZT    x = (w3 - w5) / (2 dx),   y = (w1 - w7) / (2 dy)

  (``x`` is minus the eastward slope, ``y`` the northward slope, both in
  metres per metre; ``dx``, ``dy`` the cell's ground size);
* ``standard``: ``cos i = (sin a + cos a (x sin A - y cos A)) / sqrt(1 + x^2 + y^2)``
  for sun altitude ``a`` and azimuth ``A``, clipped at 0;
* ``combined``: ``1 - acos(cos i) * atan(slope) / (pi / 2)^2``, clipped at 0;
* ``multidirectional``: USGS (Mark 1992) blend of azimuths 225, 270, 315 and
  360 weighted by ``sin^2(aspect - A)``, halved;
* ``igor``: ``1 - slope / 90deg * (1 - |aspect - (270 - A)| / 180deg)``.

Edges and nodata (``edges=True``, gdaldem ``-compute_edges``): a neighbour
outside the raster is extrapolated linearly (``2 a - b``) from the two
nearest cells across the edge, except on the first and last rows, where
gdaldem repeats the edge column instead; a nodata neighbour takes the cell's
own value. With ``edges=False`` such cells are nodata, as in plain gdaldem.
A raster one cell wide or tall has no second cell to extrapolate from: the
missing neighbours take the cell's own value (gdaldem gives nodata there).
"""

import math

import numpy as np
from numba import njit

from . import GRADIENTS, MODES, listen_for_compiles

listen_for_compiles()

__all__ = ["GRADIENTS", "MODES", "hillshade"]


@njit(cache=True, nogil=True, inline="always")
def _interp(a, b):
    # gdaldem INTERPOL: linear extrapolation, nodata when either is nodata
    if a != a or b != b:
        return np.nan
    return 2.0 * a - b


@njit(cache=True, nogil=True)
def _window(z, i, j, w):
    """gdaldem's 3 x 3 window around ``z[i, j]`` with edge extrapolation into ``w``."""
    rows, cols = z.shape
    top, bottom = i == 0, i == rows - 1
    jl = j - 1 if j > 0 else j
    jr = j + 1 if j < cols - 1 else j
    if top or bottom:
        # first and last rows: columns are clamped, the missing row extrapolated
        cs = (jl, j, jr)
        for k in range(3):
            c = cs[k]
            mid = z[i, c]
            if rows == 1:
                w[k] = mid
                w[3 + k] = mid
                w[6 + k] = mid
                continue
            if top:
                below = z[i + 1, c]
                w[k] = _interp(mid, below)
                w[3 + k] = mid
                w[6 + k] = below
            else:
                above = z[i - 1, c]
                w[k] = above
                w[3 + k] = mid
                w[6 + k] = _interp(mid, above)
        return
    for k in range(3):
        r = i - 1 + k
        mid = z[r, j]
        if cols == 1:
            w[3 * k] = mid
            w[3 * k + 1] = mid
            w[3 * k + 2] = mid
            continue
        if j == 0:
            w[3 * k] = _interp(mid, z[r, j + 1])
        else:
            w[3 * k] = z[r, j - 1]
        w[3 * k + 1] = mid
        if j == cols - 1:
            w[3 * k + 2] = _interp(mid, z[r, j - 1])
        else:
            w[3 * k + 2] = z[r, j + 1]


@njit(cache=True, nogil=True, inline="always")
def horn(w, dx, dy):
    """Horn's gradient over the 3 x 3 window ``w`` (row-major, see the module docstring):
    ``(x, y)``, ``x`` minus the eastward slope and ``y`` the northward slope (m/m), for
    ground cell sizes ``dx``, ``dy`` (m). Also the surface normals of
    :func:`demshade.kernels.sunhours.surface_normals`."""
    x = ((w[0] + w[3] + w[3] + w[6]) - (w[2] + w[5] + w[5] + w[8])) / (8.0 * dx)
    y = ((w[0] + w[1] + w[1] + w[2]) - (w[6] + w[7] + w[7] + w[8])) / (8.0 * dy)
    return x, y


@njit(cache=True, nogil=True, inline="always")
def _angle_diff(a, b):
    two_pi = 2.0 * math.pi
    a = a - two_pi * math.floor(a / two_pi)
    b = b - two_pi * math.floor(b / two_pi)
    d = abs(a - b)
    if d > math.pi:
        d = two_pi - d
    return d


@njit(cache=True, nogil=True)
def hillshade(z, dx_row, dy_row, row0, r0, r1, c0, c1, azimuth_deg, altitude_deg, mode,
              gradient, edges, pixel_aspect, out):
    """Hillshade intensity 0..1 of ``z[r0:r1, c0:c1]`` into ``out``; NaN = nodata.

    ``z`` is the read window (metres, NaN = nodata) and is taken to *be* the
    raster where it ends (tiles pass a one-cell halo where the raster goes
    on). ``dx_row``/``dy_row`` are ground cell sizes (m) per raster row and
    ``row0`` the raster row of ``z[0]``. ``mode`` indexes :data:`MODES`,
    ``gradient`` :data:`GRADIENTS`. gdaldem's byte value is ``1 + 254 I``
    (``255 I`` for ``igor``). ``pixel_aspect`` takes igor's aspect from the
    raw differences, as gdaldem does (the ground aspect otherwise: they
    differ on non-square cells).
    """
    rows, cols = z.shape
    az = math.radians(azimuth_deg)
    alt = math.radians(altitude_deg)
    sin_alt = math.sin(alt)
    cos_alt = math.cos(alt)
    sin_az = math.sin(az)
    cos_az = math.cos(az)
    c225 = math.cos(math.radians(225.0))
    w = np.empty(9, np.float64)
    for i in range(r0, r1):
        dx = dx_row[row0 + i]
        dy = dy_row[row0 + i]
        for j in range(c0, c1):
            z0 = z[i, j]
            if z0 != z0:
                out[i - r0, j - c0] = np.nan
                continue
            at_edge = i == 0 or i == rows - 1 or j == 0 or j == cols - 1
            if at_edge and not edges:
                out[i - r0, j - c0] = np.nan
                continue
            _window(z, i, j, w)
            bad = False
            for k in range(9):
                if w[k] != w[k]:
                    if edges:
                        w[k] = z0
                    else:
                        bad = True
            if bad:
                out[i - r0, j - c0] = np.nan
                continue
            if gradient == 0:
                x, y = horn(w, dx, dy)
            else:
                x = (w[3] - w[5]) / (2.0 * dx)
                y = (w[1] - w[7]) / (2.0 * dy)
            xx_yy = x * x + y * y
            if mode == 0:
                v = (sin_alt + cos_alt * (x * sin_az - y * cos_az)) / math.sqrt(1.0 + xx_yy)
                out[i - r0, j - c0] = v if v > 0.0 else 0.0
            elif mode == 1:
                cang = (sin_alt + cos_alt * (x * sin_az - y * cos_az)) / math.sqrt(1.0 + xx_yy)
                cang = cang if cang > -1.0 else -1.0  # min(1.0, max(-1.0, cang)), as the
                cang = cang if cang < 1.0 else 1.0  # builtins compare (NaN gives -1.0)
                v = 1.0 - math.acos(cang) * math.atan(math.sqrt(xx_yy)) / (0.25 * math.pi ** 2)
                out[i - r0, j - c0] = v if v > 0.0 else 0.0
            elif mode == 2:
                if xx_yy == 0.0:
                    out[i - r0, j - c0] = sin_alt
                    continue
                # gdaldem's terms for azimuths 225, 270, 315 and 360
                v225 = 0.5 * sin_alt + 0.5 * (x - y) * c225 * cos_alt
                v270 = 0.5 * sin_alt - 0.5 * x * cos_alt
                v315 = 0.5 * sin_alt + 0.5 * (x + y) * c225 * cos_alt
                v360 = 0.5 * sin_alt - 0.5 * y * cos_alt
                v225 = v225 if v225 > 0.0 else 0.0
                v270 = v270 if v270 > 0.0 else 0.0
                v315 = v315 if v315 > 0.0 else 0.0
                v360 = v360 if v360 > 0.0 else 0.0
                w225 = 0.5 * xx_yy - x * y
                w315 = xx_yy - w225
                v = ((w225 * v225 + x * x * v270 + w315 * v315 + y * y * v360) / xx_yy
                     / math.sqrt(1.0 + xx_yy))
                out[i - r0, j - c0] = v
            else:
                slope = math.atan(math.sqrt(xx_yy))
                aspect = math.atan2(-y * dy, x * dx) if pixel_aspect else math.atan2(-y, x)
                diff = _angle_diff(aspect, 1.5 * math.pi - az)
                out[i - r0, j - c0] = 1.0 - (slope / (0.5 * math.pi)) * (1.0 - diff / math.pi)
