"""Paths of shadow rays through the grid, in grid units (pure numpy, no I/O).

Grid conventions: ``z[i, j]`` with ``i`` = row (row 0 = north for north-up
rasters, rows grow southward) and ``j`` = column (growing eastward); cell
centres sit at integer ``(i, j)``. Cell sizes are ground metres, given per row
(``dx_row[i]`` east-west, ``dy_row[i]`` north-south) so that geographic grids,
whose metres per degree change with latitude, are exact row by row.

A ray toward azimuth ``az`` moves ``cos(az)`` north and ``sin(az)`` east per
metre of ground; in grid units that is ``dr = -cos(az) / dy``,
``dc = sin(az) / dx`` per metre.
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
    ``p`` and ``D`` is unused.
    """

    transpose: bool
    flip: bool
    Fi: np.ndarray
    Ff: np.ndarray
    D: np.ndarray
    ell: np.ndarray
    per_line: bool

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

    North-south dominant suns get lines that follow each row's true cell
    aspect (exact on geographic grids). East-west dominant suns get straight
    lines with the slope of the central row; on geographic grids this bends
    the azimuth by at most the change of ``cos(latitude)`` across the raster,
    while step lengths still follow each line's own latitude.
    """
    s, c = sincosd(azimuth)
    mid = dx_row.size // 2
    if abs(c) / dy_row[mid] >= abs(s) / dx_row[mid]:
        flip = c < 0  # sun to the south: sweep from the last row
        dxo = dx_row[::-1] if flip else dx_row
        dyo = dy_row[::-1] if flip else dy_row
        shift = (-s / dxo) / (abs(c) / dyo)  # columns per row, away from the sun
        sm = 0.5 * (shift[1:] + shift[:-1])
        F = np.concatenate([[0.0], np.cumsum(sm)])
        dxm = 0.5 * (dxo[1:] + dxo[:-1])
        dym = 0.5 * (dyo[1:] + dyo[:-1])
        D = np.concatenate([[0.0], np.cumsum(np.hypot(dym, sm * dxm))])
        ell = np.zeros(1)
        per_line = False
        transpose = False
    else:
        # oriented rows are raster columns; oriented columns are raster rows
        flip = s > 0  # sun to the east: sweep from the last column
        shift = (c / dy_row[mid]) / (abs(s) / dx_row[mid])  # raster rows per column away
        r = np.arange(ncols, dtype=np.float64)
        F = shift * r
        ell = np.hypot(dx_row, shift * dy_row)  # step length at each raster row
        per_line = not bool(np.all(ell == ell[0]))
        D = ell[0] * r
        transpose = True
    Fi = np.floor(F)
    return SweepGeometry(transpose, bool(flip), Fi.astype(np.int64), F - Fi, D, ell, per_line)


def max_reach_cells(reach_m: float, dx_row: np.ndarray, dy_row: np.ndarray, azimuth: float):
    """Rows and columns (ceil) a ground distance toward ``azimuth`` can span."""
    s, c = sincosd(azimuth)
    if not math.isfinite(reach_m):
        return math.inf, math.inf
    return (math.ceil(reach_m * abs(c) / float(dy_row.min())),
            math.ceil(reach_m * abs(s) / float(dx_row.min())))
