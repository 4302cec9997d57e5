"""The public Python API: shade an array or a raster file.

Data flows one way: read (``io``) -> plan (``grid``, ``tiling``) -> shade
(``shader`` over ``kernels``, run by ``engine``) -> write (``io``).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import io as rio_io
from .engine import default_workers, run_tiles
from .errors import DemshadeWarning, InputError
from .grid import CellSizes, cell_sizes, vertical_scale
from .shader import METHODS, ShadowModel
from .sun import Light, Sun
from .tiling import core_windows, plan_tiles

DEFAULT_TILE = 512

#: Quality presets: the method and, for the sweep, how many rows next to each
#: cell are traced exactly (see README "Accuracy" for what each costs and errs).
QUALITY = {
    "draft": {"method": "sweep", "near": 4, "passes": 1},
    "default": {"method": "sweep", "near": 8, "passes": 4},
    "exact": {"method": "exact", "near": 8, "passes": 4},
}
#: Default march step in grid units (see README: step convergence).
DEFAULT_STEP = 0.05
#: Standard coefficient of atmospheric refraction, and the Earth's mean radius (m).
REFRACTION_K = 0.13
EARTH_RADIUS = 6371008.8


@dataclass
class Options:
    """Resolved shading options (what actually runs)."""

    lights: list
    method: str
    rays: int | None
    step: float
    maxsearch: float
    zscale: float | None  # None: from the raster's vertical unit (files), else 1
    tile_size: int
    workers: int
    near: int = 8
    passes: int = 4
    curvature: bool | None = None
    lambert: bool = False
    horizon_floor: float | None = None
    memory_mb: float = 1200.0

    @property
    def sun(self) -> Sun:
        """The first (usually only) light's sun."""
        return self.lights[0].sun

    def describe(self) -> dict:
        return {"azimuth": self.sun.azimuth, "altitude": self.sun.altitude,
                "sun_diameter": self.sun.sun_diameter,
                "lights": [{"azimuth": x.sun.azimuth, "altitude": x.sun.altitude,
                            "weight": x.weight} for x in self.lights],
                "lambert": self.lambert, "method": self.method,
                "rays": self.rays if self.rays is not None else "analytic",
                "step": self.step, "near": self.near, "passes": self.passes,
                "maxsearch": None if math.isinf(self.maxsearch) else self.maxsearch,
                "zscale": self.zscale, "curvature": self.curvature,
                "memory_limit_mb": self.memory_mb}


@dataclass
class RunReport:
    """What a run did: options, tiles, halos, timings (for ``-v`` and ``--json``)."""

    options: dict
    shape: tuple
    cells: str
    tiles: int
    halo_max: tuple
    reach_m: float | None
    seconds: float = 0.0
    output: str | None = None
    notes: list = field(default_factory=list)
    sun: str | None = None
    tile_size: int | None = None
    workers: int | None = None
    memory_mb: float | None = None  # estimated peak resident memory
    estimated_seconds: float | None = None


def resolve_options(*, azimuth=315.0, altitude=45.0, sun_diameter=0.533, rays=10,
                    maxsearch=None, step=None, method=None, quality="default", zscale=None,
                    tile_size=None, workers=None, curvature=None, lights=None,
                    lambert=False, horizon_floor=None, memory_limit=None) -> Options:
    """Validate user-facing parameters and fill in preset defaults.

    ``lights``, a list of ``(azimuth, altitude)`` or ``(azimuth, altitude,
    weight)``, replaces ``azimuth`` and ``altitude`` with several suns.
    """
    lights = _lights(lights, azimuth, altitude, sun_diameter)
    if quality not in QUALITY:
        raise InputError(f"unknown quality {quality!r}; choose one of {', '.join(QUALITY)}")
    preset = QUALITY[quality]
    if maxsearch is not None:
        if not (isinstance(maxsearch, (int, float, np.integer, np.floating)) and maxsearch > 0):
            raise InputError(f"maxsearch must be a positive number of cells, got {maxsearch}")
    ms = math.inf if maxsearch is None else float(maxsearch)
    if method is None:
        method = preset["method"]
        if method == "sweep" and math.isfinite(ms):
            method = "exact"  # the sweep cannot stop early
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "local":
        if maxsearch is not None:
            raise InputError("the local method reaches one cell; it takes no maxsearch")
        ms = 1.0
    if method == "sweep" and math.isfinite(ms):
        raise InputError("the sweep method has unlimited reach; use --method exact, march "
                         "or reference with --maxsearch")
    if rays is None and method == "reference":
        raise InputError("the reference method counts rays (no analytic disc): give rays >= 1 "
                         "or another method")
    if step is None:
        step = DEFAULT_STEP
    if rays is not None and (isinstance(rays, bool) or not isinstance(rays, (int, np.integer))
                             or rays < 1):
        raise InputError(f"rays must be a whole number >= 1, got {rays!r}")
    if zscale is not None and not (isinstance(zscale, (int, float, np.floating))
                                   and math.isfinite(zscale) and zscale > 0):
        raise InputError(f"zscale must be a positive number (metres per elevation unit), "
                         f"got {zscale}")
    tile_size = tile_size or DEFAULT_TILE
    if tile_size < 1:
        raise InputError(f"tile size must be at least 1 cell, got {tile_size}")
    workers = workers or default_workers()
    if workers < 1:
        raise InputError(f"workers must be at least 1, got {workers}")
    if curvature not in (None, True, False):
        raise InputError(f"curvature must be None (auto), True or False, got {curvature!r}")
    if lambert not in (True, False):
        raise InputError(f"lambert must be True or False, got {lambert!r}")
    memory_mb = DEFAULT_MEMORY_MB if memory_limit is None else memory_limit
    if not (isinstance(memory_mb, (int, float)) and math.isfinite(memory_mb)
            and memory_mb >= BASE_MB + 16):
        raise InputError(f"memory limit must be at least {BASE_MB + 16:.0f} MB (demshade itself "
                         f"takes about {BASE_MB:.0f} MB), got {memory_limit!r}")
    return Options(lights, method, None if rays is None else int(rays), float(step), ms,
                   None if zscale is None else float(zscale), int(tile_size), int(workers), int(preset["near"]),
                   int(preset["passes"]), curvature, bool(lambert), horizon_floor,
                   float(memory_mb))


def _lights(lights, azimuth, altitude, sun_diameter) -> list:
    if lights is None:
        return [Light(Sun(azimuth, altitude, sun_diameter))]
    out = []
    for item in lights:
        if isinstance(item, Light):
            out.append(item)
            continue
        try:
            values = [float(v) for v in item]
        except (TypeError, ValueError):
            raise InputError(f"a light is (azimuth, altitude[, weight]), got {item!r}") from None
        if len(values) not in (2, 3):
            raise InputError(f"a light is (azimuth, altitude[, weight]), got {item!r}")
        out.append(Light(Sun(values[0], values[1], sun_diameter),
                         values[2] if len(values) == 3 else 1.0))
    if not out:
        raise InputError("give at least one light")
    return out


def curvature_coefficient(opts: Options, cells: CellSizes, shape, reach_m):
    """Earth curvature and refraction for this scene: ``(curv, note)``.

    The surface at ground distance ``s`` drops by ``curv * s**2`` with
    ``curv = (1 - k) / (2 R)`` (k = 0.13, R = 6371 km). In auto mode it is
    applied when, at the longest reach any shadow can have here (the relief
    over the lowest lit altitude, the raster's extent and ``maxsearch``,
    whichever is least), the drop would tilt horizons by more than a quarter
    of the angle between two rays (analytic disc: a hundredth of the disc,
    its result being continuous; point sun: 0.01 deg). ``curv`` is 0 when
    off.
    """
    c = (1.0 - REFRACTION_K) / (2.0 * EARTH_RADIUS)
    extent = math.hypot(float(cells.dy.sum()), float(cells.dx.mean()) * shape[1])
    longest = min(reach_m if reach_m is not None else 0.0, extent,
                  opts.maxsearch * float(max(cells.dx.max(), cells.dy.max())))
    sd = min(x.sun.sun_diameter for x in opts.lights)
    spacing = (sd / opts.rays if opts.rays else sd / 100.0) if sd > 0 else 0.01
    tilt = math.degrees(c * longest)
    if opts.curvature is False:
        return 0.0, "curvature off (forced)"
    if opts.curvature is True:
        return c, f"curvature and refraction on (forced; {tilt:.3f} deg at {longest / 1e3:.1f} km)"
    if tilt > 0.25 * spacing:
        return c, (f"curvature and refraction on: the bulge tilts horizons by {tilt:.3f} deg at "
                   f"the longest reach, {longest / 1e3:.1f} km")
    return 0.0, (f"curvature off: {tilt:.4f} deg at the longest reach, {longest / 1e3:.1f} km, "
                 f"is under a quarter of the {spacing:.3f} deg between rays")


def _cellsizes_from_arg(cellsize, rows) -> CellSizes:
    if isinstance(cellsize, CellSizes):
        return cellsize
    try:
        dx, dy = cellsize
    except (TypeError, ValueError):
        raise InputError("cellsize must be (dx, dy) in metres") from None
    dx = np.broadcast_to(np.asarray(dx, dtype=np.float64), (rows,)).copy()
    dy = np.broadcast_to(np.asarray(dy, dtype=np.float64), (rows,)).copy()
    if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dy)) and np.all(dx > 0)
            and np.all(dy > 0)):
        raise InputError("cell sizes must be positive, finite metres")
    return CellSizes(dx, dy, "given", "given by the caller")


def _plan(shape, cells: CellSizes, opts: Options, zmax: float, minima):
    model = ShadowModel(opts.lights, cells.dx, cells.dy, shape[1], zmax, method=opts.method,
                        rays=opts.rays, step=opts.step, maxsearch=opts.maxsearch,
                        near=opts.near, passes=opts.passes, lambert=opts.lambert,
                        horizon_floor=opts.horizon_floor)
    reach = _reach(zmax, minima, model.tan_low)
    model.curv, note = curvature_coefficient(opts, cells, shape, reach)
    tiles = plan_tiles(shape, opts.tile_size, minima, zmax, model.tan_low, model.azimuths,
                       cells.dx, cells.dy, opts.maxsearch, min_halo=1 if opts.lambert else 0)
    # fewer tiles than workers: each tile shares out its own work
    model.inner = max(1, opts.workers // len(tiles)) if len(tiles) < opts.workers else 1
    return model, tiles, reach, note


def sweep_tile_size(tile_size: int, tiles, shape) -> int:
    """Tile edge for the sweep, given a first plan: at least twice the largest halo.

    The sweep processes every cell of a tile's read window, halo included, so
    tiles much smaller than their halo (a low sun) would redo most of the
    raster for each tile; the trace methods only trace core cells and keep
    the asked size.
    """
    halo = max(max(t.halo) for t in tiles)
    if halo <= tile_size // 2:
        return tile_size
    return int(min(max(shape), 256 * math.ceil(2 * halo / 256)))


def _plan_sized(shape, cells, opts, stats):
    """Plan, and for the sweep re-plan with tiles sized to the halo, within the memory limit.

    ``stats(tile_size)`` returns the highest elevation and the lowest of each
    core window (metres). The sweep's tiles grow to twice the halo when that
    fits in ``opts.memory_mb``; any plan whose estimated peak exceeds it is
    re-planned with smaller tiles, then fewer workers (see :func:`estimate`).
    """
    asked = opts.tile_size
    cache = {}

    def plan(size):
        if size not in cache:
            opts.tile_size = size
            zmax, minima = stats(size)
            cache[size] = _plan(shape, cells, opts, zmax, minima)
        return cache[size]

    model, tiles, reach, note = plan(asked)
    size = asked
    if opts.method == "sweep":
        grown = sweep_tile_size(asked, tiles, shape)
        if grown != asked and estimate(plan(grown)[0], plan(grown)[1], opts)[0] <= opts.memory_mb:
            size = grown
            model, tiles, reach, note = plan(size)
            note += f"; sweep tiles enlarged to {size} cells (twice the halo)"
    while estimate(model, tiles, opts)[0] > opts.memory_mb and size > MIN_TILE:
        size = max(MIN_TILE, size // 2)
        model, tiles, reach, note = plan(size)
        note += f"; tiles of {size} cells to stay within --memory-limit {opts.memory_mb:g} MB"
    while estimate(model, tiles, opts)[0] > opts.memory_mb and opts.workers > 1:
        opts.workers -= 1
        model.inner = max(1, opts.workers // len(tiles)) if len(tiles) < opts.workers else 1
        note += f"; {opts.workers} workers to stay within --memory-limit {opts.memory_mb:g} MB"
    peak = estimate(model, tiles, opts)[0]
    if peak > opts.memory_mb:
        raise InputError(f"this scene needs about {peak:,.0f} MB even with {size}-cell tiles and "
                         f"one worker (its halo is {max(max(t.halo) for t in tiles):,} cells); "
                         "raise --memory-limit, or bound the reach with --maxsearch and "
                         "--method exact")
    opts.tile_size = size
    return model, tiles, reach, note


#: Resident memory of a run before any tile (Python, numpy, Numba's kernels, rasterio and
#: GDAL's 64 MB block cache), MB: measured by bench/memory.py.
BASE_MB = 220.0
#: Default budget for a run's peak resident memory, MB (``--memory-limit``).
DEFAULT_MEMORY_MB = 1200.0
MIN_TILE = 64


def tile_bytes(model, tile) -> float:
    """Estimated peak bytes while one tile is shaded (its arrays, not the base).

    Read window ``R`` cells, core ``C`` cells, ``A`` distinct azimuths. Every
    method holds the float64 window and, per azimuth, a float64 horizon of
    the core, plus the float64 sum and float32 result. The sweep adds its
    oriented copy of the window, the running maximum, the re-oriented result
    and one buffer per thread of the tile: ``8 R (4 + inner)`` in all.
    """
    r0, r1, c0, c1 = tile.read
    read = (r1 - r0) * (c1 - c0)
    k0, k1, j0, j1 = tile.core
    core = (k1 - k0) * (j1 - j0)
    naz = max(1, len(model.azimuths))
    b = 8.0 * read + core * (8.0 * naz + 12.0)
    if model.method == "sweep":
        b += 8.0 * read * (3 + model.inner)
    return b


def estimate(model, tiles, opts) -> tuple[float, float]:
    """``(peak MB, seconds)`` expected for a plan on a machine like the bench's.

    Peak = :data:`BASE_MB` + the largest tiles that can be in flight at once.
    Time per cell (2 cores, bench/speed.py): sweep ``40 + 75 * passes`` ns per
    read cell and azimuth; exact 6 ns per cell of mean reach; march 5.4 ns per
    step (and per ray for the reference); local 20 ns. An estimate: terrain
    and hardware change it by a factor of two either way.
    """
    conc = max(1, min(opts.workers, len(tiles)))
    sizes = sorted((tile_bytes(model, t) for t in tiles), reverse=True)
    peak = BASE_MB + sum(sizes[:conc]) / 2 ** 20
    naz = max(1, len(model.azimuths))
    read = sum((t.read[1] - t.read[0]) * (t.read[3] - t.read[2]) for t in tiles)
    core = sum((t.core[1] - t.core[0]) * (t.core[3] - t.core[2]) for t in tiles)
    halo = max((max(t.halo) for t in tiles), default=0)
    mean_reach = max(1.0, 0.5 * min(halo, opts.maxsearch))
    if model.method == "sweep":
        ns = read * (40.0 + 75.0 * model.passes) * naz
    elif model.method == "exact":
        ns = core * 6.0 * mean_reach * naz
    elif model.method == "local":
        ns = core * 20.0 * len(model.lights)
    else:
        ns = core * 5.4 * mean_reach / model.step * naz
        if model.method == "reference":
            ns *= model.rays or 1
    return peak, ns * 1e-9 * 2.0 / max(1, min(opts.workers, 2 * len(tiles)))


def _reach(zmax, minima, tan_low):
    finite = [m for m in minima if np.isfinite(m)]
    if not finite or tan_low == math.inf:
        return None
    relief = zmax - min(finite)
    return math.inf if tan_low == 0 and relief > 0 else (relief / tan_low if tan_low else 0.0)


def shade(elevation, *, cellsize=(1.0, 1.0), azimuth=315.0, altitude=45.0, sun_diameter=0.533,
          rays=10, maxsearch=None, step=None, method=None, quality="default", nodata=None,
          zscale=1.0, tile_size=None, workers=None, curvature=None, lights=None,
          lambert=False, progress=None) -> np.ndarray:
    """Soft cast shadows of a sun over a height field.

    Parameters
    ----------
    elevation : 2-D array
        Heights; row 0 = north, columns grow eastward. Any real dtype.
    cellsize : (dx, dy)
        Ground cell sizes in metres, east-west and north-south; each a number
        or an array with one value per row (geographic grids).
    azimuth : float
        Sun azimuth, degrees clockwise from north (315 = NW light).
    altitude : float
        Sun altitude above the horizon, degrees (-90..90; at or below
        ``-sun_diameter / 2`` the result is 0 everywhere).
    sun_diameter : float
        Angular diameter of the sun's disc, degrees (0 = point light).
    rays : int or None
        Shadow rays across the disc (intensity levels ``0, 1/rays, ..., 1``);
        ``None`` = the analytic fraction of the disc above the horizon.
    maxsearch : float or None
        Longest shadow ray in cells; ``None`` = unlimited (raster edge).
    step : float or None
        March step in cells for the ``reference`` and ``march`` methods.
    method : {"reference", "march", "exact", "sweep", "local"} or None
        Kernel; ``None`` = from ``quality``.
    quality : {"draft", "default", "exact"}
        Preset for method and step.
    nodata : float or None
        Elevation value meaning "no data" (NaN is always nodata).
    zscale : float or None
        Metres per elevation unit (0.3048 for feet); None = 1.
    tile_size, workers : int or None
        Tile edge in cells and worker threads (default: all cores).
    curvature : bool or None
        Earth curvature and refraction (k = 0.13): ``None`` applies it when
        the scene needs it (see :func:`curvature_coefficient`).
    lights : list of (azimuth, altitude[, weight]) or None
        Several suns instead of ``azimuth``/``altitude``: the result is the
        weighted mean of their intensities; one horizon per distinct azimuth.
    lambert : bool
        Multiply each light by the cosine of its incidence angle on the
        (Horn) slope: an absolute cosine, 1 only on ground facing the sun.
    progress : callable(done, total) or None
        Called after each tile.

    Returns
    -------
    float32 array of ``elevation``'s shape: 1.0 = full sun, 0.0 = full
    shadow, NaN where the elevation is nodata.

    Examples
    --------
    >>> import numpy as np, demshade
    >>> z = np.zeros((5, 5)); z[2, 2] = 10.0          # a 10 m tower on a plain
    >>> s = demshade.shade(z, cellsize=(5.0, 5.0), azimuth=270, altitude=45, rays=1)
    >>> s[2].tolist()                                   # its shadow runs 10 m east
    [1.0, 1.0, 1.0, 0.0, 0.0]
    """
    opts = resolve_options(azimuth=azimuth, altitude=altitude, sun_diameter=sun_diameter,
                           rays=rays, maxsearch=maxsearch, step=step, method=method,
                           quality=quality, zscale=zscale, tile_size=tile_size, workers=workers,
                           curvature=curvature, lights=lights, lambert=lambert)
    return shade_array(elevation, cellsize, opts, nodata=nodata, progress=progress)


def shade_array(elevation, cellsize, opts: Options, *, nodata=None, progress=None,
                tile_fn=None) -> np.ndarray:
    """:func:`shade` with resolved options; ``tile_fn`` as in :func:`shade_file`."""
    z = np.asarray(elevation)
    if z.ndim != 2:
        raise InputError(f"elevation must be a 2-D array, got {z.ndim} dimensions")
    if z.size == 0:
        raise InputError("elevation is empty")
    cells = _cellsizes_from_arg(cellsize, z.shape[0])
    zm = z.astype(np.float64) * (opts.zscale or 1.0)
    zm[~np.isfinite(zm)] = np.nan
    if nodata is not None and not math.isnan(nodata):
        zm[z == nodata] = np.nan
    if np.all(np.isnan(zm)):
        return np.full(z.shape, np.nan, dtype=np.float32)
    zmax = float(np.nanmax(zm))

    def stats(size):
        return zmax, [_nanmin(zm[r0:r1, c0:c1]) for r0, r1, c0, c1 in core_windows(z.shape, size)]

    model, tiles, _, _ = _plan_sized(z.shape, cells, opts, stats)
    out = np.empty(z.shape, dtype=np.float32)

    def read(tile):
        r0, r1, c0, c1 = tile.read
        return zm[r0:r1, c0:c1]

    def write(tile, data):
        r0, r1, c0, c1 = tile.core
        out[r0:r1, c0:c1] = data

    run_tiles(tiles, read, tile_fn(model) if tile_fn else model.shade_tile, write, opts.workers,
              progress)
    return out


def _nanmin(a):
    if a.size == 0 or np.all(np.isnan(a)):
        return math.nan
    return float(np.nanmin(a))


def shade_file(src: str, dst: str, *, band: int | None = None, dtype: str = "float32",
               creation_options: dict | None = None, overwrite: bool = False, progress=None,
               on_plan=None, when=None, tile_fn=None, tags=None, cog=False, dry_run=False,
               scheduler=None, **kwargs) -> RunReport:
    """Shade the DEM ``src`` into a georeferenced GeoTIFF ``dst``.

    ``dst`` may also be a list with one path per light of ``lights``: each
    light is then written to its own file (not blended), with the horizons
    of lights that share an azimuth computed once for all of them.
    ``tags`` maps output paths to GeoTIFF metadata dicts. ``cog=True`` writes
    a Cloud Optimized GeoTIFF with overviews (``creation_options`` then go
    to GDAL's COG driver). ``dry_run=True`` plans (tiles, halos, estimated
    memory and time) and returns the report without writing anything;
    ``dst`` may then be None. ``scheduler`` runs the tiles on a Dask cluster
    (the optional extra ``demshade[dask]``): a ``distributed.Client``, a
    scheduler address (``tcp://host:8786``) or ``"local"`` for a
    ``LocalCluster`` of ``workers`` processes; results equal the local pool's.

    ``band=None`` shades a single-band DEM and refuses a multi-band one.
    ``kwargs`` are the shading parameters of :func:`shade` (``azimuth``,
    ``altitude``, ``sun_diameter``, ``rays``, ``maxsearch``, ``step``,
    ``method``, ``quality``, ``zscale``, ``tile_size``, ``workers``,
    ``curvature``). Cell sizes come from the CRS (see
    :func:`demshade.grid.cell_sizes`); with ``zscale=None`` the vertical unit
    comes from the band's unit metadata (metres when none is recorded). The output
    has the input's CRS, transform, size and nodata (see
    :func:`demshade.io.output_nodata`); ``dtype="uint8"`` writes 0..254 with
    255 = nodata. ``on_plan(report)`` is called once the tiles are planned.
    ``when`` (an aware datetime or ISO 8601 text) places the sun from the
    date, time and the DEM's centre instead of ``azimuth``/``altitude``
    (see :func:`sun_at`). ``tile_fn(model)``, for other products built on the
    same horizons (:mod:`demshade.sky`), returns the per-tile function to run
    instead of ``model.shade_tile``.
    """
    if dtype not in rio_io.DTYPES:
        raise InputError(f"dtype must be one of {', '.join(rio_io.DTYPES)}, got {dtype!r}")
    opts = resolve_options(**kwargs)
    dsts = list(dst) if isinstance(dst, (list, tuple)) else [dst]
    if isinstance(dst, (list, tuple)) and len(dsts) != len(opts.lights):
        raise InputError(f"{len(dsts)} outputs for {len(opts.lights)} lights; give one per light")
    for d in dsts:
        if d is not None or not dry_run:
            rio_io.check_output_path(d, src, overwrite)
    t0 = time.perf_counter()
    sun_note = None
    with rio_io.bounded_cache(), rio_io.open_dem(src, band) as dem:
        grid = dem.grid
        if when is not None:
            if kwargs.get("lights"):
                raise InputError("give either a time or lights, not both")
            az, alt, sun_note = sun_at(dem, when, opts.sun.sun_diameter)
            opts = resolve_options(**{**kwargs, "azimuth": az, "altitude": alt})
        cells = cell_sizes(grid)
        if opts.zscale is None:
            factor, znote = vertical_scale(dem.dataset.units[dem.band - 1])
            opts.zscale = factor or 1.0
        else:
            znote = f"elevations x {opts.zscale:g} (--zscale)"
        has_nan = []

        def stats(size):
            """Highest elevation and lowest per core window; notes whether any cell is nodata."""
            zmax, minima = -math.inf, []
            for win in core_windows(grid.shape, size):
                a = dem.read(win, opts.zscale)
                m = _nanmin(a)
                minima.append(m)
                if np.isfinite(m):
                    zmax = max(zmax, float(np.nanmax(a)))
                has_nan.append(bool(np.isnan(a).any()))
            if not np.isfinite(zmax):
                raise InputError(f"{src}: every cell is nodata; nothing to shade")
            return zmax, minima

        model, tiles, reach, note = _plan_sized(grid.shape, cells, opts, stats)
        nodata, nd_note = rio_io.output_nodata(dtype, grid.nodata, any(has_nan))
        if nd_note:
            warnings.warn(nd_note, DemshadeWarning, stacklevel=2)
        halo_max = tuple(max(t.halo[k] for t in tiles) for k in range(4))
        report = RunReport(opts.describe(), grid.shape, cells.note, len(tiles), halo_max,
                           reach, output=dst, notes=[znote, note])
        if sun_note:
            report.notes.insert(0, sun_note)
            report.sun = sun_note
        report.memory_mb, report.estimated_seconds = estimate(model, tiles, opts)
        report.tile_size, report.workers = opts.tile_size, opts.workers
        if on_plan:
            on_plan(report)
        if dry_run:
            report.seconds = time.perf_counter() - t0
            return report
        encode = rio_io.to_uint8 if dtype == "uint8" else None
        if isinstance(dst, (list, tuple)):
            compute_each = model.shade_tile_each
        else:
            compute = tile_fn(model) if tile_fn else model.shade_tile

            def compute_each(z, t):
                return [compute(z, t)]
        runner = None
        if scheduler is not None:
            runner = _dask_runner(scheduler, src, dem.band, opts)
        try:
            tiles_to_files(dem, dsts, tiles, compute_each, dtype=dtype, nodata=nodata,
                           creation_options=creation_options, zscale=opts.zscale,
                           workers=opts.workers, progress=progress, encode=encode, tags=tags,
                           cog=cog, runner=runner)
        finally:
            if runner is not None:
                runner.close()
    report.seconds = time.perf_counter() - t0
    return report


def tiles_to_file(dem, dst, tiles, compute, *, dtype, nodata, creation_options, zscale, workers,
                  progress=None, encode=None, cog=False):
    """Run ``compute(z, tile)`` over ``tiles`` of ``dem`` into a new GeoTIFF ``dst``.

    The output has ``dem``'s grid; ``compute`` returns float32 with NaN for
    nodata, which ``encode`` (or, by default, the float ``nodata`` value)
    turns into what is written. Written atomically (see :class:`io.AtomicRaster`).
    """
    tiles_to_files(dem, [dst], tiles, lambda z, t: [compute(z, t)], dtype=dtype, nodata=nodata,
                   creation_options=creation_options, zscale=zscale, workers=workers,
                   progress=progress, encode=encode, cog=cog)


def tiles_to_files(dem, dsts, tiles, compute_each, *, dtype, nodata, creation_options, zscale,
                   workers, progress=None, encode=None, tags=None, cog=False, runner=None):
    """:func:`tiles_to_file` for several outputs: ``compute_each`` returns one array per
    output. All are written atomically and published only when every one is complete;
    ``tags`` (one dict per output, or None) are written as GeoTIFF metadata.
    ``cog``: write Cloud Optimized GeoTIFFs (``creation_options`` then go to
    GDAL's COG driver)."""
    profile = rio_io.output_profile(dem.grid, dtype, nodata, None if cog else creation_options)
    cog_opts = dict(creation_options or {}) if cog else None
    with contextlib.ExitStack() as stack:
        sinks = [stack.enter_context(rio_io.AtomicRaster(
            d, profile, tags=tags.get(d) if isinstance(tags, dict) else None, cog=cog_opts))
            for d in dsts]

        def write(tile, datas):
            for sink, data in zip(sinks, datas, strict=True):
                if encode is not None:
                    data = encode(data)
                elif nodata is not None and not math.isnan(nodata):
                    data = np.where(np.isnan(data), np.float32(nodata), data)
                sink.write(tile.core, data)

        if runner is not None:
            runner(tiles, compute_each, write, progress)
        else:
            run_tiles(tiles, lambda t: dem.read(t.read, zscale), compute_each, write, workers,
                      progress)


class _DaskRunner:
    """Runs a tile plan on a Dask cluster (see :func:`demshade.engine.run_tiles_dask`)."""

    def __init__(self, client, reader, own):
        self.client, self.reader, self.own = client, reader, own

    def __call__(self, tiles, compute, write, progress):
        from .engine import run_tiles_dask
        run_tiles_dask(tiles, self.reader, compute, write, self.client, progress)

    def close(self):
        if self.own:
            cluster = self.client.cluster
            self.client.close()
            if cluster is not None:
                cluster.close()


def _dask_runner(scheduler, src, band, opts):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("running on a Dask cluster needs the optional extra: "
                         "pip install 'demshade[dask]'") from None
    if src == "-" or src.startswith("/vsimem/"):
        raise InputError("Dask workers open the DEM themselves: give a path they can read, "
                         "not stdin")
    reader = rio_io.WindowReader(os.path.abspath(src) if os.path.exists(src) else src, band,
                                 opts.zscale)
    if not isinstance(scheduler, str):
        return _DaskRunner(scheduler, reader, own=False)
    if scheduler == "local":
        cluster = LocalCluster(n_workers=opts.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        return _DaskRunner(Client(cluster), reader, own=True)
    try:
        client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({e}); check the "
                         "address (tcp://host:8786)") from None
    return _DaskRunner(client, reader, own=True)


def sun_at(dem, when, sun_diameter: float = 0.533) -> tuple[float, float, str]:
    """The sun over the DEM's centre at ``when``: grid azimuth, altitude and a note.

    The position is NREL SPA's (:mod:`demshade.solar`) with refraction for
    the standard atmosphere at the centre cell's elevation; the azimuth is
    turned from true to grid north by the meridian convergence there.
    """
    from . import solar

    if isinstance(when, str):
        when = solar.parse_time(when)
    rows, cols = dem.grid.shape
    x, y = dem.grid.transform * (cols / 2.0, rows / 2.0)
    lon, lat = solar.lonlat_of(dem.grid.crs, x, y)
    zc = dem.read((rows // 2, rows // 2 + 1, cols // 2, cols // 2 + 1))[0, 0]
    elev = float(zc) if np.isfinite(zc) else 0.0
    az_true, alt = solar.sun_position(when, lon, lat, elev)
    conv = solar.grid_convergence(dem.grid.crs, x, y)
    az = (az_true + conv) % 360.0
    note = (f"sun at {when.isoformat()} over lon {lon:.5f} lat {lat:.5f}: azimuth "
            f"{az_true:.3f} (true), {az:.3f} (grid), altitude {alt:.3f} deg (refracted)")
    if alt + 0.5 * sun_diameter <= 0:
        note += "; below the horizon, so everything is in shadow"
    return az, alt, note
