"""Hillshade, formula for formula the same as ``gdaldem hillshade``.

The kernel is :func:`demshade.kernels.hillshade.hillshade`; this module adds the
array and file APIs. The one deliberate difference from gdaldem is the cell
size: gdaldem divides by the transform's pixel size times one constant
``-s`` scale (111120 for degrees), so the east-west slope of a geographic
DEM is wrong by ``1 / cos(latitude)``; demshade uses each row's true ground
size in metres (:func:`demshade.grid.cell_sizes`). Giving ``scale`` restores
gdaldem's constant-scale arithmetic exactly, igor's pixel-space aspect
included.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import dataarray, provenance, reading, writing
from .errors import UsageError
from .grid import CellSizes, cell_sizes
from .kernels import GRADIENTS, MODES
from .kernels.dispatch import hillshade as _hillshade_kernel
from .options import RunReport, default_workers, is_real
from .runners import tiles_to_file
from .sun import Sun
from .tiling import fixed_halo_tiles
from .units import resolve_zscale

#: Byte nodata, as gdaldem writes it.
BYTE_NODATA = 0
_ALIASES = {"horn": "horn", "zevenbergenthorne": "zevenbergenthorne", "zt": "zevenbergenthorne",
            "zevenbergen-thorne": "zevenbergenthorne"}


def _check(azimuth, altitude, mode, gradient):
    if mode not in MODES:
        raise UsageError(f"unknown hillshade mode {mode!r}; choose one of {', '.join(MODES)}")
    g = _ALIASES.get(str(gradient).lower())
    if g is None:
        raise UsageError(f"unknown gradient {gradient!r}; choose Horn or ZevenbergenThorne")
    Sun(azimuth, altitude, 0.0)  # the same angle checks as every light
    return MODES.index(mode), GRADIENTS.index(g)


def _positive(name, v):
    """``v`` is None or a positive, finite real number (not NaN, not inf, not a bool)."""
    if v is not None and not (is_real(v) and math.isfinite(v) and v > 0):
        raise UsageError(f"{name} must be a positive, finite number, got {v!r}")


class HillshadeModel:
    """Hillshade of one raster's tiles; see :func:`hillshade` for the parameters."""

    def __init__(self, cells: CellSizes, azimuth, altitude, mode, gradient, edges,
                 pixel_aspect=False):
        self.cells = cells
        self.azimuth = float(azimuth)
        self.altitude = float(altitude)
        self.mode, self.gradient = _check(azimuth, altitude, mode, gradient)
        self.edges = bool(edges)
        self.pixel_aspect = bool(pixel_aspect)

    def shade_tile(self, z, tile):
        r0, r1, c0, c1 = tile.core_in_read
        out = np.empty((r1 - r0, c1 - c0))
        _hillshade_kernel(z, self.cells.dx, self.cells.dy, tile.read[0], r0, r1, c0, c1,
                          self.azimuth, self.altitude, self.mode, self.gradient, self.edges,
                          self.pixel_aspect, out)
        return out.astype(np.float32)

    def to_byte(self, intensity):
        """gdaldem's byte value: ``1 + 254 I`` (``255 I`` for igor), 0 = nodata."""
        k, b = (255.0, 0.0) if MODES[self.mode] == "igor" else (254.0, 1.0)
        v = np.floor(np.clip(intensity, 0.0, 1.0) * k + b + 0.5)
        return np.where(np.isnan(intensity), BYTE_NODATA, v).astype(np.uint8)


def hillshade(elevation, *, cellsize=None, azimuth=315.0, altitude=45.0, mode="standard",
              gradient="horn", edges=True, nodata=None, zfactor=None, workers=None,
              tile_size=512):
    """Hillshade intensity (0..1, float32, NaN = nodata), as gdaldem computes it.

    Parameters
    ----------
    elevation : 2-D array (row 0 = north), Dask array or xarray DataArray
        A DataArray georeferenced by rioxarray brings its cell sizes, vertical
        unit, nodata and orientation as a file does, and gives a DataArray back;
        a Dask array is hillshaded lazily (see :func:`demshade.shade`).
    cellsize : (dx, dy) ground metres, numbers or one value per row; required
        for a bare array
    azimuth, altitude : light direction, degrees (``multidirectional`` ignores
        ``azimuth``; ``igor`` ignores ``altitude``, as in gdaldem)
    mode : "standard", "combined", "multidirectional" or "igor"
    gradient : "horn" or "zevenbergenthorne"
    edges : compute edge cells by extrapolation (gdaldem ``-compute_edges``)
    zfactor : metres per elevation unit; None = 1 for an array, a DataArray's
        own unit (``units`` attribute, else its CRS's)

    ``1 + 254 * I`` is gdaldem's byte value (``255 * I`` for igor).
    """
    _positive("zfactor", zfactor)
    _check(azimuth, altitude, mode, gradient)

    def job(zm, cells, stats):
        model = HillshadeModel(cells, azimuth, altitude, mode, gradient, edges)
        return dataarray.run_tiles(zm, fixed_halo_tiles(zm.shape, tile_size, 1),
                                   model.shade_tile, workers or default_workers(),
                                   depth=lambda: (1, 1, 1, 1))

    meaning = dataarray.Meaning(f"hillshade intensity ({mode}), 0..1", "fraction", "nan")
    return dataarray.run(elevation, job, meaning, cellsize=cellsize, zscale=zfactor,
                         nodata=nodata, option="zfactor")


@provenance.api
def hillshade_file(src, dst, *, band=None, azimuth=315.0, altitude=45.0, mode="standard",
                   gradient="horn", edges=True, zfactor=None, scale=None, dtype="uint8",
                   creation_options=None, overwrite=False, workers=None, tile_size=512,
                   progress=None, cog=False) -> RunReport:
    """Hillshade the DEM ``src`` into a GeoTIFF ``dst`` on its grid.

    ``dtype="uint8"`` writes gdaldem's bytes (1..255, nodata 0);
    ``"float32"`` the intensity 0..1 (nodata NaN), for combining with other
    layers. ``zfactor=None`` takes the vertical unit from the DEM (band unit,
    else the CRS's vertical or linear unit; see :func:`demshade.units.elevation_unit`),
    or 1 with ``scale``. ``scale`` (gdaldem ``-s``) replaces the ground cell sizes by
    the pixel size times ``scale``, as gdaldem does. ``cog=True`` writes a
    Cloud Optimized GeoTIFF. The output records its parameters (gdaldem's ``-az``,
    ``-alt``, ``-z``, ``-s``, mode, gradient; :mod:`demshade.provenance`).
    """
    if dtype not in writing.DTYPES:
        raise UsageError(f"dtype must be one of {', '.join(writing.DTYPES)}, got {dtype!r}")
    _positive("scale", scale)
    _positive("zfactor", zfactor)
    _check(azimuth, altitude, mode, gradient)
    writing.guard_outputs([(dst, "geotiff")], [src], overwrite)  # the one write guard
    t0 = time.perf_counter()
    with reading.bounded_cache(), reading.open_dem(src, band) as dem:
        grid = dem.grid
        nodata0 = BYTE_NODATA if dtype == "uint8" else float("nan")
        writing.check_creation(writing.output_profile(grid, dtype, nodata0,
                                                      None if cog else creation_options),
                               dict(creation_options or {}) if cog else None, dst)
        if scale is None:
            cells = cell_sizes(grid)
        else:
            t = grid.transform
            rows = grid.shape[0]
            cells = CellSizes(np.full(rows, abs(t.a) * scale), np.full(rows, abs(t.e) * scale),
                              "given", f"pixel size x {scale:g} (gdaldem -s)")
        if scale is not None and zfactor is None:
            # gdaldem's arithmetic: -s gives cells in elevation units, which stay as they are
            zfactor, znote = 1.0, "elevations as stored (-s gives the cells in their unit)"
        else:
            zfactor, znote = resolve_zscale(zfactor, dem.dataset.units[dem.band - 1], grid.crs,
                                            path=src, option="--zfactor")
        model = HillshadeModel(cells, azimuth, altitude, mode, gradient, edges,
                               pixel_aspect=scale is not None)
        tiles = fixed_halo_tiles(grid.shape, tile_size, 1)
        if dtype == "uint8":
            nodata, encode = BYTE_NODATA, model.to_byte
        else:
            nodata, encode = float("nan"), None
        report = RunReport({"azimuth": azimuth, "altitude": altitude, "mode": mode,
                            "gradient": _ALIASES[str(gradient).lower()], "edges": edges,
                            "zfactor": zfactor}, grid.shape, cells.note, len(tiles),
                           (1, 1, 1, 1), None, output=dst, notes=[znote])
        meta = _provenance(azimuth, altitude, mode, _ALIASES[str(gradient).lower()], edges,
                           zfactor, znote, scale, dtype)
        tiles_to_file(dem, dst, tiles, model.shade_tile, dtype=dtype, nodata=nodata,
                      creation_options=creation_options, zscale=zfactor,
                      workers=workers or default_workers(), progress=progress, encode=encode,
                      cog=cog, overwrite=overwrite, tags=meta)
    report.seconds = time.perf_counter() - t0
    return report


def _provenance(azimuth, altitude, mode, gradient, edges, zfactor, znote, scale, dtype):
    """What made a hillshade (gdaldem's parameters) and what its values mean."""
    record = provenance.Record(f"hillshade (gdaldem hillshade, {mode})")
    record.add("azimuth", float(azimuth), f"{azimuth:.10g} deg (gdaldem -az)")
    record.add("altitude", float(altitude), f"{altitude:.10g} deg (gdaldem -alt)")
    record.add("mode", mode)
    record.add("gradient", gradient, f"{gradient} (gdaldem -alg)")
    record.add("compute_edges", bool(edges))
    record.add("zfactor", zfactor, f"{zfactor:.10g} (gdaldem -z: metres per elevation unit)")
    record.add("scale", scale, "none: true ground cell sizes in metres" if scale is None else
               f"{scale:.10g} (gdaldem -s: ground units per pixel unit)")
    record.add("vertical_unit", znote)
    igor = mode == "igor"
    what = f"hillshade intensity ({mode}), 0..1"
    if dtype == "uint8":
        band = provenance.Band(f"hillshade brightness on gdaldem's byte scale: "
                               f"{'255 x' if igor else '1 + 254 x'} the intensity "
                               f"({'0' if igor else '1'}..255), 0 = nodata",
                               "gdaldem hillshade byte")
    else:
        band = provenance.Band(what, "fraction")
    return record.metadata(band)
