"""Paths of shadow rays through the grid, in grid units (pure numpy, no I/O).

Grid conventions: ``z[i, j]`` with ``i`` = row (row 0 = north for north-up
rasters, rows grow southward) and ``j`` = column (growing eastward); cell
centres sit at integer ``(i, j)``. Cell sizes are ground metres, given per row
(``dx_row[i]`` east-west, ``dy_row[i]`` north-south) so that geographic grids,
whose metres per degree change with latitude, are exact row by row.

A ray toward azimuth ``az`` moves ``cos(az)`` north and ``sin(az)`` east per
metre of ground; in grid units that is ``dr = -cos(az) / dy``,
``dc = sin(az) / dx`` per metre.

The path model (every kernel follows it). A path of constant azimuth (a rhumb
line, the loxodrome of the ellipsoid) has, in grid space, the direction
``(-cos(az) / dy(lat), sin(az) / dx(lat))`` per metre, which changes with the
latitude of the row. demshade's path is **straight within each row band**
(between the centres of rows ``k`` and ``k + 1``, the height of one bilinear
patch), with the band's direction per metre the mean of its two rows'
(``-cos(az) (1/dy_k + 1/dy_{k+1}) / 2``, ``sin(az) (1/dx_k + 1/dx_{k+1}) / 2``,
:func:`band_directions`), and bends where it crosses a row line. A path that
runs along a row line (an east or west sun, ``cos(az) == 0``) keeps that row's
own direction. On a sphere (``dy`` constant) this is the trapezoidal rule for
the rhumb line's ``dlon/dlat = tan(az) / cos(lat)``, and its ground distance,
``dy / |cos(az)|`` per row, is exact; on uniform grids it is the straight line.
Within a patch the path is then a straight segment, along which the bilinear
height is a quadratic of the ground distance: the exact kernel's per-patch
maximum is exact for this path, the reference march converges to it as its
step goes to 0 (first order), and the sweep's north-south lines are these
paths themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .sun import sincosd


def march_directions(dx_row: np.ndarray, dy_row: np.ndarray, azimuth: float):
    """Per-row unit direction of a ray toward ``azimuth``, in grid units.

    Returns ``(vr, vc, mg)``: row and column components of the unit grid
    vector (``vr**2 + vc**2 == 1``) and the ground metres covered per grid unit
    of travel, each an array over rows.
    """
    s, c = sincosd(azimuth)
    gr = -c / dy_row
    gc = s / dx_row
    norm = np.hypot(gr, gc)
    return gr / norm, gc / norm, 1.0 / norm


def band_directions(dx_row: np.ndarray, dy_row: np.ndarray, azimuth: float):
    """Per-band unit direction of a path toward ``azimuth`` (see the module's path model).

    Returns ``(vr, vc, mg)`` as :func:`march_directions`, where entry ``k`` is the
    direction inside row band ``k`` (between rows ``k`` and ``k + 1``; the last
    entry, with no band below, is the last row's own). A path at fractional row
    ``y`` moving toward larger rows (``vr > 0``) lies in band ``floor(y)``, one
    moving toward smaller rows in band ``ceil(y) - 1`` (see
    :func:`demshade.kernels.raymarch.path_step`); one with ``vr == 0`` (an
    east or west sun) stays on its row and uses the row's direction, which is
    what these arrays then hold. On uniform grids they equal the rows'
    directions bit for bit. Each band's direction per metre is the midpoint of
    its two rows' (what the first-band and lit proofs of the bounded trace rely on).
    """
    s, c = sincosd(azimuth)
    if (c == 0.0 or dx_row.size < 2
            or (np.all(dx_row == dx_row[0]) and np.all(dy_row == dy_row[0]))):
        # (on uniform grids the rows' directions themselves: the midpoints' ``c * (1 / dy)``
        # is an ulp off ``c / dy`` at some azimuths)
        return march_directions(dx_row, dy_row, azimuth)
    ix = 1.0 / dx_row
    iy = 1.0 / dy_row
    bx = np.concatenate([0.5 * (ix[1:] + ix[:-1]), ix[-1:]])
    by = np.concatenate([0.5 * (iy[1:] + iy[:-1]), iy[-1:]])
    gr = -c * by
    gc = s * bx
    norm = np.hypot(gr, gc)
    return gr / norm, gc / norm, 1.0 / norm


#: Farthest (cells) a path may stray from its sweep line for the sweep to run: there its
#: samples lie on the cell's own path (to a millionth of a cell), as on uniform grids.
STRAY_TOL = 1e-6
#: Relative slack of "at most one column per row" for the sweep's lines.
NS_TOL = 1e-9


@dataclass(frozen=True)
class SweepGeometry:
    """How the horizon sweep for one azimuth walks a whole raster.

    The raster is viewed *oriented* (``transpose`` then ``flip`` of rows) so
    that the sun lies toward oriented row 0 and the sun line moves at most one
    column per row. Sweep line ``b`` (an integer) crosses oriented row ``r`` at
    column ``b + Fi[r] + Ff[r]`` (``0 <= Ff < 1``); ``D[r]`` is the ground
    distance (metres) from row 0 along the line. When ``per_line`` is true
    (east-west sun over a geographic grid) the distance of a step depends on
    the line's latitude: ``ell[p]`` is the step length at oriented column
    ``p`` and ``D`` is unused; a cell measures its horizon with its own column's
    steps (a line shifted between two rows walks with one row's steps only).
    ``stray`` bounds how far (cells) any path of the path model strays from its
    line over the raster: 0 where the lines are the paths (uniform grids;
    north-south lines on any grid), positive for east-west lines on grids whose
    cell size changes with the row (straight lines, curved paths). The sweep's
    guarantees (samples on the cell's own path, never a horizon that is not
    there) need ``stray <= STRAY_TOL`` (:attr:`exact`).
    """

    transpose: bool
    flip: bool
    Fi: np.ndarray
    Ff: np.ndarray
    D: np.ndarray
    ell: np.ndarray
    per_line: bool
    stray: float = 0.0

    @property
    def exact(self) -> bool:
        """The lines follow the paths (to :data:`STRAY_TOL`): the sweep's proven range."""
        return self.stray <= STRAY_TOL

    def orient(self, a: np.ndarray) -> np.ndarray:
        """View of a (rows, cols) array in oriented order (no copy)."""
        v = a.T if self.transpose else a
        return v[::-1] if self.flip else v

    def unorient(self, a: np.ndarray) -> np.ndarray:
        """A raster-order copy of an oriented array (the inverse of :meth:`orient`)."""
        out = np.empty(a.shape[::-1] if self.transpose else a.shape, dtype=a.dtype)
        self.orient(out)[...] = a
        return out

    def oriented_rows(self, rows: slice, cols: slice, shape: tuple[int, int]) -> slice:
        """Global oriented-row range of a window given in raster rows/cols."""
        n = shape[1] if self.transpose else shape[0]
        s = cols if self.transpose else rows
        if self.flip:
            return slice(n - s.stop, n - s.start)
        return slice(s.start, s.stop)


def plan_sweep(dx_row: np.ndarray, dy_row: np.ndarray, azimuth: float, ncols: int) -> SweepGeometry:
    """Plan the sweep over a whole raster of ``len(dx_row)`` rows, ``ncols`` columns.

    Where the paths move at most one column per row in every band (north-south
    dominant suns) the lines are the paths of the path model (the module's
    docstring): per band, its columns per row and ground metres, exact on
    geographic grids too. Otherwise (east-west dominant suns) the lines are
    straight with the slope of the central row; on grids whose cell size
    changes with the row the paths curve away from them, by up to ``stray``
    cells (outside the sweep's proven range unless that is negligible).
    """
    s, c = sincosd(azimuth)
    mid = dx_row.size // 2
    uniform = bool(np.all(dx_row == dx_row[0]) and np.all(dy_row == dy_row[0]))
    # north-south lines where no band moves more than a column per row (to a relative
    # 1e-9: a line that moves 1 + 1e-12 columns is one column's line, and a grid one ulp
    # off uniform then keeps the uniform grid's lines)
    if c == 0.0:
        ns = False
    elif uniform or dx_row.size < 2:
        ns = (abs(s) / dx_row[mid]) / (abs(c) / dy_row[mid]) <= 1.0 + NS_TOL
    else:
        vr, vc, _ = band_directions(dx_row, dy_row, azimuth)
        band_shift = -vc[:-1] / np.abs(vr[:-1])  # columns per row, away from the sun
        ns = bool(np.all(np.abs(band_shift) <= 1.0 + NS_TOL))
    if ns:
        flip = c < 0  # sun to the south: sweep from the last row
        dxo = dx_row[::-1] if flip else dx_row
        dyo = dy_row[::-1] if flip else dy_row
        if uniform or dx_row.size < 2:
            shift = (-s / dxo) / (abs(c) / dyo)  # columns per row, away from the sun
            sm = 0.5 * (shift[1:] + shift[:-1])
            dxm = 0.5 * (dxo[1:] + dxo[:-1])
            dym = 0.5 * (dyo[1:] + dyo[:-1])
            dD = np.hypot(dym, sm * dxm)
        else:
            # each band's own columns per row (away from the sun) and metres per row
            sm = band_shift[::-1] if flip else band_shift
            iy = 1.0 / dyo
            dD = 1.0 / (abs(c) * (0.5 * (iy[1:] + iy[:-1])))
        F = np.concatenate([[0.0], np.cumsum(sm)])
        D = np.concatenate([[0.0], np.cumsum(dD)])
        ell = np.zeros(1)
        per_line = False
        transpose = False
        stray = 0.0
    else:
        # oriented rows are raster columns; oriented columns are raster rows
        flip = s > 0  # sun to the east: sweep from the last column
        shift = (c / dy_row[mid]) / (abs(s) / dx_row[mid])  # raster rows per column away
        r = np.arange(ncols, dtype=np.float64)
        F = shift * r
        ell = np.hypot(dx_row, shift * dy_row)  # step length at each raster row
        # (step lengths within a relative 1e-12 of each other are one length: a grid one ulp
        # off uniform keeps the uniform grid's sweep)
        per_line = bool(np.max(np.abs(ell - ell[0])) > 1e-12 * ell[0])
        D = ell[0] * r
        transpose = True
        stray = 0.0
        if not uniform:
            # raster rows per column of the paths (toward the sun), in every band and on
            # every row line, against the lines'; a path crosses at most every column
            bvr, bvc, _ = band_directions(dx_row, dy_row, azimuth)
            rvr, rvc, _ = march_directions(dx_row, dy_row, azimuth)
            adv = np.concatenate([bvr / np.abs(bvc), rvr / np.abs(rvc)])
            stray = float(ncols * np.max(np.abs(adv + shift)))
        if abs(shift) > 1.0 + NS_TOL:
            stray = math.inf  # lines that skip rows: no sweep (the bands disagree in axis)
    Fi = np.floor(F)
    return SweepGeometry(transpose, bool(flip), Fi.astype(np.int64), F - Fi, D, ell, per_line,
                         stray)


def max_reach_cells(reach_m: float, dx_row: np.ndarray, dy_row: np.ndarray, azimuth: float):
    """Rows and columns (ceil) a ground distance toward ``azimuth`` can span."""
    s, c = sincosd(azimuth)
    if not math.isfinite(reach_m):
        return math.inf, math.inf
    return (math.ceil(reach_m * abs(c) / float(dy_row.min())),
            math.ceil(reach_m * abs(s) / float(dx_row.min())))
