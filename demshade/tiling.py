"""Tiles and the halo each one needs, sized from the scene.

A shadow ray from a cell at elevation ``z0`` can only be blocked by terrain
closer than ``(zmax - z0) / tan(alt_low)`` metres (``zmax`` the highest
elevation anywhere, ``alt_low`` the lowest altitude that lights a cell): past
that the ray is above every summit. A tile whose lowest valid cell is
``zmin`` therefore needs, on the sides facing the sun only, a halo spanning

    reach = (zmax - zmin) / tan(alt_low)  metres   (capped by ``maxsearch``)

converted to rows and columns with the smallest cell sizes, plus 2 cells for
the bilinear neighbours and the last march step. Windows are half-open
``(row_start, row_stop, col_start, col_stop)`` in raster pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .paths import max_reach_cells
from .sun import sincosd


@dataclass(frozen=True)
class Tile:
    """A core window to shade and the padded window to read for it.

    ``core`` and ``read`` are ``(r0, r1, c0, c1)`` in raster pixels; ``halo``
    is ``(top, bottom, left, right)`` in cells, as actually padded (clipped at
    the raster edge).
    """

    index: int
    core: tuple[int, int, int, int]
    read: tuple[int, int, int, int]
    halo: tuple[int, int, int, int]

    @property
    def core_in_read(self) -> tuple[int, int, int, int]:
        """The core window in the coordinates of the read window."""
        r0, r1, c0, c1 = self.core
        return r0 - self.read[0], r1 - self.read[0], c0 - self.read[2], c1 - self.read[2]


def core_windows(shape: tuple[int, int], tile_size: int):
    """Core windows of at most ``tile_size`` x ``tile_size``, row-major."""
    rows, cols = shape
    for r0 in range(0, rows, tile_size):
        for c0 in range(0, cols, tile_size):
            yield r0, min(r0 + tile_size, rows), c0, min(c0 + tile_size, cols)


def halo_cells(relief_m: float, tan_low: float, azimuths, dx_row, dy_row,
               maxsearch: float = math.inf) -> tuple[int, int, int, int]:
    """Halo ``(top, bottom, left, right)`` in cells for one tile.

    ``relief_m`` is ``zmax - zmin`` of the tile (metres), ``tan_low`` the
    tangent of the lowest lighting altitude, ``maxsearch`` the longest path
    in grid units. Sides away from every azimuth get no halo.
    """
    if tan_low > 0:
        reach_m = max(relief_m, 0.0) / tan_low
    else:
        reach_m = math.inf if relief_m > 0 else 0.0
    top = bottom = left = right = 0
    for az in azimuths:
        s, c = sincosd(az)
        nr, nc = max_reach_cells(reach_m, dx_row, dy_row, az)
        if math.isfinite(maxsearch):
            nr = min(nr, math.ceil(maxsearch * 1.0))
            nc = min(nc, math.ceil(maxsearch * 1.0))
        nr = nr + 2 if abs(c) > 0 else 0
        nc = nc + 2 if abs(s) > 0 else 0
        if c > 0:
            top = max(top, nr)
        elif c < 0:
            bottom = max(bottom, nr)
        if s > 0:
            right = max(right, nc)
        elif s < 0:
            left = max(left, nc)
    return top, bottom, left, right


def plan_tiles(shape, tile_size, tile_minima, zmax, tan_low, azimuths, dx_row, dy_row,
               maxsearch=math.inf, min_halo: int = 0) -> list[Tile]:
    """One :class:`Tile` per core window, each padded by its own halo.

    ``tile_minima`` lists the lowest valid elevation (metres) of each core
    window in :func:`core_windows` order (NaN for an all-nodata window).
    ``min_halo`` pads every side by at least that many cells (a 3 x 3
    gradient needs 1).
    """
    rows, cols = shape
    tiles = []
    # the smallest cells of the whole raster: a ray may reach rows with other cell sizes
    # (geographic grids); only their minima matter, taken once (a huge raster has 10^5 tiles)
    dx_min = np.array([np.min(dx_row)], dtype=np.float64)
    dy_min = np.array([np.min(dy_row)], dtype=np.float64)
    halos = {}
    for idx, (core, zmin) in enumerate(zip(core_windows(shape, tile_size), tile_minima,
                                           strict=True)):
        r0, r1, c0, c1 = core
        if not np.isfinite(zmin):
            halo = (0, 0, 0, 0)
        else:
            halo = halos.get(zmin)
            if halo is None:
                halo = halos[zmin] = halo_cells(zmax - zmin, tan_low, azimuths, dx_min,
                                                dy_min, maxsearch)
        top, bottom, left, right = (max(h, min_halo) for h in halo)
        read = (max(0, r0 - _clip(top, rows)), min(rows, r1 + _clip(bottom, rows)),
                max(0, c0 - _clip(left, cols)), min(cols, c1 + _clip(right, cols)))
        actual = (r0 - read[0], read[1] - r1, c0 - read[2], read[3] - c1)
        tiles.append(Tile(idx, core, read, actual))
    return tiles


def _clip(n, limit):
    return limit if not math.isfinite(n) or n > limit else int(n)


def fixed_halo_tiles(shape, tile_size, halo: int) -> list[Tile]:
    """Tiles padded by ``halo`` cells on every side (clipped at the raster edge)."""
    rows, cols = shape
    tiles = []
    for idx, (r0, r1, c0, c1) in enumerate(core_windows(shape, tile_size)):
        read = (max(0, r0 - halo), min(rows, r1 + halo), max(0, c0 - halo), min(cols, c1 + halo))
        tiles.append(Tile(idx, (r0, r1, c0, c1), read,
                          (r0 - read[0], read[1] - r1, c0 - read[2], read[3] - c1)))
    return tiles
