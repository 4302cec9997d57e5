"""Horizon rasters: the horizon elevation angle of every cell in N azimuths.

Band ``k`` (0-based) holds, in degrees, the elevation angle of the horizon seen from
each cell toward azimuth ``360 k / N`` clockwise from grid north: the highest angle
at which the terrain (the bilinear surface through the cell centres, lowered by Earth
curvature and refraction where that applies) rises along the path, found by the same
kernels as cast shadows (``demshade shade``) with unlimited reach, or ``maxsearch``
cells.

The floor is the astronomical horizon, 0 degrees: a horizon lower than that (a cell
on a summit, looking down) is reported as 0, because demshade never lights a cell with
the part of the sun below altitude 0 (see :mod:`demshade.sun`). A cell whose path
leaves the raster at once (an edge cell looking outward), or meets no terrain above 0,
gets 0: there is no terrain beyond the raster. Nodata cells are nodata in every band;
nodata never blocks a path.

This module also holds the small driver that both horizon rasters and sun hours
(:mod:`demshade.sunhours`) use: plan tiles with scene-sized halos, run a per-tile
function giving several bands, write them atomically on the DEM's grid.
"""

from __future__ import annotations

import math
import threading
import time
import warnings

import numpy as np

from . import dataarray, provenance, reading, writing
from .engine import checkpoint, run_tiles
from .errors import DemshadeWarning, UsageError
from .grid import cell_sizes
from .options import RunReport
from .planning import plan_sized
from .runners import cache_mb, dem_stats
from .sky import sky_options
from .units import resolve_zscale

#: Default number of directions: every 7.5 degrees (see README, Sun hours and horizons).
DEFAULT_DIRECTIONS = 48
MAX_DIRECTIONS = 3600


def directions_azimuths(directions) -> list[float]:
    """The azimuths ``360 k / N`` of ``directions`` (a whole number, 4..3600)."""
    if isinstance(directions, bool) or not isinstance(directions, (int, np.integer)) \
            or not 4 <= directions <= MAX_DIRECTIONS:
        raise UsageError(f"directions must be a whole number from 4 to {MAX_DIRECTIONS}, "
                         f"got {directions!r}")
    return [360.0 * k / int(directions) for k in range(int(directions))]


def band_description(azimuth: float) -> str:
    return f"horizon elevation angle, degrees, toward azimuth {azimuth:g} deg (grid north, clockwise)"


class HorizonBands:
    """Per tile: the horizon angles (degrees, float32) toward each azimuth of a
    :class:`~demshade.horizon_model.HorizonModel` (floor 0, no ceiling)."""

    def __init__(self, horizons, azimuths, tick=None):
        self.horizons = horizons
        self.azimuths = list(azimuths)
        self.tick = tick

    def __call__(self, z, tile):
        r0, r1, c0, c1 = tile.core_in_read
        hole = np.isnan(z[r0:r1, c0:c1])
        bands = np.empty((len(self.azimuths), r1 - r0, c1 - c0), dtype=np.float32)
        pyramid = []  # shared between azimuths (built by the first trace that needs it)
        for k, az in enumerate(self.azimuths):
            checkpoint()  # a cancelled run stops between horizons
            g = np.degrees(np.arctan(self.horizons.horizon(z, tile, az, math.inf, pyramid)))
            g[hole] = np.nan
            bands[k] = np.maximum(g, 0.0)  # (NaN stays NaN)
        if self.tick is not None:
            self.tick()
        return bands


# -- the driver shared with sun hours ---------------------------------------------------

class Ticker:
    """A thread-safe ``progress(done, total)`` over ``total`` units of work."""

    def __init__(self, total, progress):
        self.total, self.progress = total, progress
        self.done = 0
        self.lock = threading.Lock()

    def __call__(self, n=1):
        if self.progress is None:
            return
        with self.lock:
            self.done += n
            self.progress(self.done, self.total)


def run_file(src, dst, build, count, *, band=None, zscale=None, creation_options=None,
             overwrite=False, cog=False, descriptions=None, tags=None, on_plan=None,
             plan_progress=None, units="", memory_mb=None):
    """Run a product over the DEM ``src`` into the GeoTIFF ``dst``: ``count`` float32
    bands on the DEM's grid (its CRS, transform, size and nodata: see
    :func:`demshade.writing.output_nodata`), with band ``descriptions`` and ``units``,
    the provenance of every output (:mod:`demshade.provenance`: the report's options)
    and metadata ``tags`` over it. ``build(dem, shape, cells, zscale, stats)`` returns ``(tiles, compute,
    report)``. The one write guard runs first; the file is written atomically. Given the
    run's budget ``memory_mb``, the planning pass keeps the decoded DEM for the tiles where
    it fits beside the plan (:func:`demshade.runners.cache_mb`), as ``shade_file`` does."""
    writing.guard_outputs([(dst, "geotiff")], [src], overwrite)
    t0 = time.perf_counter()
    with reading.bounded_cache(), reading.open_dem(src, band) as dem:
        grid = dem.grid
        writing.check_creation(writing.output_profile(
            grid, "float32", None, None if cog else creation_options),
            dict(creation_options or {}) if cog else None, str(dst))
        zscale, znote = resolve_zscale(zscale, dem.dataset.units[dem.band - 1], grid.crs,
                                       path=src)
        cells = cell_sizes(grid)
        stats, has_nan = dem_stats(dem, zscale, src, plan_progress, memory_mb=memory_mb)
        tiles, compute, report = build(dem, grid.shape, cells, zscale, stats)
        cached = 0.0 if memory_mb is None else cache_mb(grid.shape, report.memory_mb, memory_mb)
        if not cached:
            dem.release()  # no room beside the plan's tiles: they read the file
        report.memory_mb += cached
        report.notes.insert(0, znote)
        record = provenance.product_record((tags or {}).get("DEMSHADE_PRODUCT", "demshade"),
                                           report.options, zscale, znote)
        if report.sun:
            record.add("sun_path", report.sun)
        meta = record.metadata(*[provenance.Band(text, units)
                                 for text in descriptions or []]).with_tags(tags)
        nodata, nd_note = writing.output_nodata("float32", grid.nodata, any(has_nan))
        if nd_note:
            warnings.warn(nd_note, DemshadeWarning, stacklevel=2)
        if on_plan is not None:
            on_plan(report)
        orient = dem.orientation
        profile = writing.output_profile(dem.native, "float32", nodata,
                                         None if cog else creation_options)
        with writing.AtomicRaster(dst, profile, count=count, tags=meta,
                                  cog=dict(creation_options or {}) if cog else None,
                                  overwrite=overwrite) as sink:

            def write(tile, data):
                if nodata is not None and not math.isnan(nodata):
                    data = np.where(np.isnan(data), np.float32(nodata), data)
                sink.write_bands(orient.window(tile.core), orient.flip(data))

            run_tiles(tiles, lambda t: dem.read(t.read, zscale), compute, write,
                      report.workers)
    report.seconds = time.perf_counter() - t0
    report.output = dst
    return report


def report_of(plan, cells, what: dict, notes=()) -> RunReport:
    """A :class:`~demshade.options.RunReport` of a plan (for ``-v`` and ``--json``)."""
    halo = tuple(max(t.halo[k] for t in plan.tiles) for k in range(4))
    report = RunReport(what, plan.shape, cells.note, len(plan.tiles), halo, plan.reach_m,
                       notes=[*notes, plan.note])
    report.memory_mb, report.estimated_seconds = plan.memory_mb, plan.seconds
    report.tile_size, report.workers = plan.tile_size, plan.workers
    return report


# -- horizon rasters --------------------------------------------------------------------

def horizon_options(directions, quality="default", **shading):
    """Whole horizons (floor 0, no ceiling) toward ``directions`` azimuths. The presets are
    ``shade``'s: default (and exact) = the exact trace, draft = the one-pass sweep."""
    directions_azimuths(directions)  # the range this command takes
    if quality not in ("draft", "default", "exact"):
        raise UsageError(f"unknown quality {quality!r}; choose one of draft, default, exact")
    return sky_options(directions, quality="draft" if quality == "draft" else "exact",
                       **shading)


#: the coordinate of a DataArray of horizons: its dim, and the attrs of its azimuths
AZIMUTH_DIM = "azimuth"
AZIMUTH_ATTRS = {"long_name": "azimuth of the horizon, clockwise from grid north",
                 "units": "degree"}
MEANING = "horizon elevation angle, degrees, floor 0"


def horizons(elevation, *, cellsize=None, directions=DEFAULT_DIRECTIONS, maxsearch=None,
             quality="default", method=None, nodata=None, zscale=None, curvature=None,
             tile_size=None, workers=None, memory_limit=None, progress=None):
    """Horizon elevation angles, degrees, of a height field toward ``directions`` azimuths.

    Returns float32 ``(directions, rows, cols)``: band ``k`` toward azimuth
    ``360 k / directions`` clockwise from grid north, 0 or more (the astronomical
    horizon is the floor; see the module docstring), NaN where the elevation is nodata.
    ``maxsearch`` limits the search (cells; default unlimited); ``quality``:
    ``default`` (and ``exact``) = the exact trace of every cell, ``draft`` = the one-pass
    O(n) sweep (horizons never above the exact ones; see README, Sun hours and
    horizons, for its errors). Other parameters as in :func:`demshade.shade`.

    ``elevation`` is a 2-D array with ``cellsize=(dx, dy)`` in metres, a Dask array with
    ``cellsize``, or a georeferenced DataArray (rioxarray: its grid, vertical unit and
    nodata, as a file gives them). A DataArray gives a DataArray of dims ``("azimuth",
    y, x)`` (a length-1 band dim gives way to ``azimuth``; ``.rio.to_raster`` writes
    ``horizons_file``'s bands), coordinate ``azimuth`` = ``360 k / directions`` degrees,
    the CRS, transform and the nodata a file gets, ``long_name`` and ``units``
    (``degree``). A Dask array stays lazy (``dask.array.map_overlap`` with the planned
    halos; only the planning statistics are computed now).
    """
    opts = horizon_options(directions, maxsearch=maxsearch, quality=quality, method=method,
                           zscale=zscale, curvature=curvature, tile_size=tile_size,
                           workers=workers, memory_limit=memory_limit)
    azimuths = list(opts.sky)
    count = len(azimuths)

    def job(zm, cells, stats):
        if not np.isfinite(stats.zmax):
            return dataarray.nan_stack(count, zm)
        plan = plan_sized(zm.shape, cells, opts, stats)
        if dataarray.is_dask(zm):
            depth = dataarray.halo_depth(plan, cells, plan.horizons.maxsearch, stats)
            return dataarray.map_tiles(zm, depth, HorizonBands(plan.horizons, azimuths),
                                       progress, count=count)
        out = np.empty((count, *zm.shape), dtype=np.float32)

        def write(tile, data):
            r0, r1, c0, c1 = tile.core
            out[:, r0:r1, c0:c1] = data

        compute = HorizonBands(plan.horizons, azimuths, Ticker(len(plan.tiles), progress))
        run_tiles(plan.tiles, lambda t: np.ascontiguousarray(zm[t.read[0]:t.read[1],
                                                              t.read[2]:t.read[3]]),
                  compute, write, plan.workers)
        return out

    return dataarray.run(elevation, job, dataarray.Meaning(MEANING, "degree"),
                         cellsize=cellsize, zscale=zscale, nodata=nodata,
                         bands=(AZIMUTH_DIM, np.asarray(azimuths), AZIMUTH_ATTRS))


@provenance.api
def horizons_file(src, dst, *, directions=DEFAULT_DIRECTIONS, maxsearch=None,
                  quality="default", method=None, band=None, zscale=None, curvature=None,
                  tile_size=None, workers=None, memory_limit=None, creation_options=None,
                  overwrite=False, cog=False, progress=None, on_plan=None,
                  plan_progress=None) -> RunReport:
    """Horizon angles of the DEM ``src`` into an N-band float32 GeoTIFF ``dst`` on its
    grid (band descriptions and the ``DEMSHADE_AZIMUTHS`` tag give the azimuths).
    Parameters as :func:`horizons` and :func:`demshade.shade_file`."""
    shading = dict(maxsearch=maxsearch, quality=quality, method=method,
                   curvature=curvature, tile_size=tile_size, workers=workers,
                   memory_limit=memory_limit)
    opts = horizon_options(directions, zscale=zscale, **shading)
    azimuths = list(opts.sky)

    def build(dem, shape, cells, zs, stats):
        plan = plan_sized(shape, cells, horizon_options(directions, zscale=zs, **shading), stats)
        what = {"directions": len(azimuths), "method": plan.method, "quality": quality,
                "maxsearch": maxsearch,
                "zscale": zs, "curvature": plan.curv > 0, "floor_deg": 0.0}
        compute = HorizonBands(plan.horizons, azimuths, Ticker(len(plan.tiles), progress))
        return plan.tiles, compute, report_of(plan, cells, what)

    tags = {"DEMSHADE_AZIMUTHS": ",".join(f"{a:g}" for a in azimuths),
            "DEMSHADE_PRODUCT": MEANING}
    return run_file(src, dst, build, len(azimuths), band=band, zscale=zscale,
                    creation_options=creation_options, overwrite=overwrite, cog=cog,
                    descriptions=[band_description(a) for a in azimuths], tags=tags,
                    units="degree", memory_mb=opts.memory_mb,
                    on_plan=on_plan, plan_progress=plan_progress)
