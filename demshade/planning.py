"""Planning a run: Earth curvature, tiles and halos, tile sizes within a memory budget,
and the estimated peak memory and time (``demshade plan``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import InputError, UsageError
from .grid import CellSizes
from .horizon_model import HorizonModel, sweep_refusal
from .options import (
    BASE_MB,
    EARTH_RADIUS,
    HORIZON_METHODS,
    PLANNED_MODELS,
    REFRACTION_K,
    Options,
    human_mb,
    ray_table_mb,
)
from .shader import LightSet, ShadowModel
from .tiling import plan_tiles


def curvature_coefficient(opts: Options, cells: CellSizes, shape: tuple,
                          reach_m: float | None) -> tuple[float, str]:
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
    # (the sky view has no disc: a point's spacing)
    sd = min(x.sun.sun_diameter for x in opts.lights) if opts.lights else 0.0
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


def cellsizes_from_arg(cellsize, rows: int) -> CellSizes:
    if isinstance(cellsize, CellSizes):
        return cellsize
    try:
        dx, dy = cellsize
    except (TypeError, ValueError):
        raise UsageError("cellsize must be (dx, dy) in metres") from None
    dx = np.broadcast_to(np.asarray(dx, dtype=np.float64), (rows,)).copy()
    dy = np.broadcast_to(np.asarray(dy, dtype=np.float64), (rows,)).copy()
    if not (np.all(np.isfinite(dx)) and np.all(np.isfinite(dy)) and np.all(dx > 0)
            and np.all(dy > 0)):
        raise UsageError("cell sizes must be positive, finite metres")
    return CellSizes(dx, dy, "given", "given by the caller")


@dataclass(frozen=True, eq=False)
class Plan:
    """What a run will do: the method and why, the tiles, the models and the estimates.

    ``note`` says why (the curvature note, then each choice planning made); ``curv`` is
    the curvature coefficient (1/m) and ``curv_note`` its note. ``reach_m`` is the
    longest shadow in metres (None: no light; ``inf``: a sun at the horizon) and
    ``reach_cells`` the longest path any cell can need, in cells. ``light`` and
    ``shadows`` are None for the sky view (horizons only); ``horizons`` is None for
    the methods that trace their own rays (``reference``, ``local``). ``memory_mb`` and
    ``seconds`` are :func:`estimate`'s.
    """

    method: str
    note: str
    tile_size: int
    workers: int
    inner: int
    near: int
    passes: int
    step: float
    curv: float
    curv_note: str
    reach_m: float | None
    reach_cells: float
    tiles: list
    shape: tuple
    light: LightSet | None
    horizons: HorizonModel | None
    shadows: ShadowModel | None
    memory_mb: float = 0.0
    seconds: float = 0.0
    held: float = 0  # Options.held

    @property
    def azimuths(self) -> tuple:
        """The distinct azimuths whose horizons (or rays) the run needs."""
        return self.light.azimuths if self.light is not None else self.horizons.azimuths

    @property
    def bounded(self) -> bool:
        return self.horizons is not None and self.horizons.bounded

    @property
    def uniform(self) -> bool:
        return self.horizons is not None and self.horizons.uniform

    @property
    def rays(self) -> int | None:
        return None if self.light is None else self.light.rays

    @property
    def lights(self) -> int:
        """Number of lights (0 for the sky view)."""
        return 0 if self.light is None else len(self.light.lights)

    @property
    def intensities(self) -> int:
        """Intensity arrays a tile holds at once: one per light (the sky keeps horizons only)."""
        return 1 if self.light is None else len(self.light.lights)

    @property
    def sweep_outside(self) -> dict:
        return {} if self.horizons is None else self.horizons.sweep_outside

    def with_workers(self, workers: int) -> Plan:
        """This plan run by ``workers`` threads: the threads per tile follow."""
        inner = _inner(workers, self.tiles)
        horizons = shadows = None
        if self.horizons is not None:
            horizons = self.horizons.with_inner(inner)
        if self.shadows is not None:
            shadows = dataclasses.replace(self.shadows, horizons=horizons)
        plan = dataclasses.replace(self, workers=workers, inner=inner, horizons=horizons,
                                   shadows=shadows)
        return _estimated(plan)


def _inner(workers: int, tiles) -> int:
    # fewer tiles than workers: each tile shares out its own work
    return max(1, workers // len(tiles)) if len(tiles) < workers else 1


def _estimated(plan: Plan) -> Plan:
    mb, seconds = estimate(plan)
    return dataclasses.replace(plan, memory_mb=mb, seconds=seconds)


def make_plan(shape, cells: CellSizes, opts: Options, zmax: float, minima) -> Plan:
    """The plan of ``opts.method`` with tiles of ``opts.tile_size``: the light side first
    (its floor sets the reach, the curvature and the tiles), then the horizons over its
    azimuths and the shadow model."""
    if opts.sky is not None:
        # the sky view: whole horizons (floor 0, no ceilings) toward its azimuths
        light, tan_low, azimuths = None, 0.0, tuple(sorted(set(opts.sky)))
    else:
        light = LightSet(opts.lights, opts.method, opts.rays)
        tan_low, azimuths = light.tan_low, light.azimuths
    reach = _reach(zmax, minima, tan_low)
    curv, curv_note = curvature_coefficient(opts, cells, shape, reach)
    tiles = plan_tiles(shape, opts.tile_size, minima, zmax, tan_low, azimuths,
                       cells.dx, cells.dy, opts.maxsearch, min_halo=1 if opts.lambert else 0)
    inner = _inner(opts.workers, tiles)
    horizons = None
    if opts.method in HORIZON_METHODS:
        horizons = HorizonModel(cells.dx, cells.dy, shape[1], zmax, opts.method, azimuths,
                                tan_low, step=opts.step, maxsearch=opts.maxsearch,
                                near=opts.near, passes=opts.passes, curv=curv, inner=inner,
                                # the sky view's sweep hands azimuths outside its proven
                                # range to the exact trace
                                sweep_fallback=opts.sky is not None)
    shadows = None if light is None else ShadowModel(
        light, horizons, cells.dx, cells.dy, zmax, opts.step, opts.maxsearch, curv,
        opts.lambert)
    # the longest path any cell can need, in cells (for the time estimates)
    extent = math.hypot(*shape)
    cell = float(min(cells.dx.min(), cells.dy.min()))
    r = reach if reach is not None else 0.0
    reach_cells = min(extent, opts.maxsearch, r / cell if math.isfinite(r) else math.inf)
    return _estimated(Plan(opts.method, curv_note, opts.tile_size, opts.workers, inner,
                           opts.near, opts.passes, opts.step, curv, curv_note, reach,
                           reach_cells, tiles, tuple(shape), light, horizons, shadows,
                           held=opts.held))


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
    # multiples of 256 (the planning pass reads the DEM once for all of them); at most one
    # tile over the whole raster
    return int(256 * math.ceil(min(max(shape), 2 * halo) / 256))


def plan_sized(shape, cells: CellSizes, opts: Options,
               stats: Callable[[int], tuple[float, list]]) -> Plan:
    """Plan, and for the sweep re-plan with tiles sized to the halo, within the memory limit.

    ``stats(tile_size)`` returns the highest elevation and the lowest of each
    core window (metres). The sweep's tiles grow to twice the halo when that
    fits in ``opts.memory_mb``. With an automatic preset (``opts.auto_method``)
    both the exact trace and the sweep are planned and the cheaper estimate
    runs. Any plan whose estimated peak exceeds the memory limit is re-planned
    with smaller tiles, then fewer workers (see :func:`estimate`). ``opts`` is
    not changed: what was chosen is in the :class:`Plan`.
    """
    check_tables(shape, opts)  # before any model is built
    asked = opts.tile_size
    cache = {}

    def planned(method, size) -> Plan:
        if (method, size) not in cache:
            zmax, minima = stats(size)
            cache[method, size] = make_plan(
                shape, cells, dataclasses.replace(opts, method=method, tile_size=size),
                zmax, minima)
        return cache[method, size]

    def sized(method) -> Plan:
        """The plan of one method: the sweep's tiles grow to twice the halo."""
        plan = planned(method, asked)
        if method != "sweep":
            return plan
        grown = sweep_tile_size(asked, plan.tiles, shape)
        g = planned(method, grown)
        if grown != asked and g.memory_mb <= opts.memory_mb:
            return dataclasses.replace(
                g, note=g.note + f"; sweep tiles enlarged to {grown} cells (twice the halo)")
        return plan

    first = opts.method
    plan = sized(first)
    outside = plan.sweep_outside
    if outside:
        # the sweep's proven range (see HorizonModel.sweep_outside): a preset runs the exact
        # trace instead, the sky view hands those azimuths to it; a forced sweep is refused
        az, stray = max(outside.items(), key=lambda kv: kv[1])
        if opts.auto_method:
            plan = sized("exact")
            plan = dataclasses.replace(plan, note=plan.note + (
                f"; exact trace chosen: the sweep's lines cannot follow the paths on "
                f"this grid toward azimuth {az:g}"))
            first = "exact"
        elif plan.horizons.sweep_fallback:
            plan = dataclasses.replace(plan, note=plan.note + (
                f"; exact trace toward azimuth{'s' if len(outside) > 1 else ''} "
                f"{', '.join(f'{a:g}' for a in sorted(outside))}: the sweep's lines "
                f"cannot follow the paths there on this grid"))
        else:
            raise InputError(sweep_refusal(az, stray))
    if opts.auto_method and first in ("exact", "sweep"):
        other = "sweep" if first == "exact" else "exact"
        o_plan = sized(other)
        if o_plan.sweep_outside:
            o_plan = None  # outside the sweep's proven range: never chosen
        mine_s = plan.seconds
        other_s = o_plan.seconds if o_plan else math.inf
        if other_s < mine_s:
            names = {"exact": "exact trace", "sweep": "sweep"}
            plan = dataclasses.replace(o_plan, note=o_plan.note + (
                f"; {names[other]} chosen: cheaper than the {names[first]} for this reach "
                f"(about {other_s:.2g} s against {mine_s:.2g} s)"))
    size = plan.tile_size

    def fewer_workers(plan: Plan) -> Plan:
        while plan.memory_mb > opts.memory_mb and plan.workers > 1:
            plan = plan.with_workers(plan.workers - 1)
            plan = dataclasses.replace(plan, note=plan.note + (
                f"; {plan.workers} workers to stay within --memory-limit "
                f"{opts.memory_mb:g} MB"))
        return plan

    def whole_reads(plan: Plan) -> bool:
        # every tile reads the whole raster (a low sun's halo): smaller tiles would only
        # read it more often, so fewer workers come first at each tile size
        return all(_cells(t.read) == shape[0] * shape[1] for t in plan.tiles)

    if whole_reads(plan):
        plan = fewer_workers(plan)
    while plan.memory_mb > opts.memory_mb and size > MIN_TILE:
        size = max(MIN_TILE, size // 2)
        cache.clear()  # hold two models at most while shrinking (see PLANNED_MODELS)
        plan = planned(plan.method, size)
        plan = dataclasses.replace(plan, note=plan.note + (
            f"; tiles of {size} cells to stay within --memory-limit {opts.memory_mb:g} MB"))
        if whole_reads(plan):
            plan = fewer_workers(plan)
    plan = fewer_workers(plan)
    peak = plan.memory_mb
    if peak > opts.memory_mb:
        lights = plan.intensities
        per_light = 12.0 * (lights - 1) * max(_cells(t.core) for t in plan.tiles) / 2 ** 20
        if per_light > 0.5 * (peak - BASE_MB):
            raise InputError(f"{lights} lights need about {human_mb(peak)} even with {size}-cell "
                             f"tiles and one worker (one intensity array per light per tile), "
                             f"over --memory-limit {opts.memory_mb:g} MB; give fewer lights "
                             "(--light, or fewer frames per azimuth), or raise --memory-limit")
        raise InputError(f"this scene needs about {peak:,.0f} MB even with {size}-cell tiles and "
                         f"one worker (its halo is {max(max(t.halo) for t in plan.tiles):,} "
                         "cells); raise --memory-limit, or bound the reach with --maxsearch "
                         "and --method exact")
    return plan


MIN_TILE = 64


def _azimuths(opts: Options) -> int:
    """Distinct azimuths a plan needs horizons for (an upper bound: before the model)."""
    if opts.sky is not None:
        return max(1, len(set(opts.sky)))
    return max(1, len({az for x in opts.lights for az in x.sun.azimuths()}))


def _cells(window) -> int:
    r0, r1, c0, c1 = window
    return (r1 - r0) * (c1 - c0)


def azimuth_table_bytes(naz: int, shape) -> float:
    """Bytes of one model's per-azimuth geometry: the march directions (3 float64 per
    row) and the sweep lines (about 4 float64 per row or column)."""
    rows, cols = shape
    return naz * (24.0 * rows + 32.0 * max(rows, cols))


def check_tables(shape: tuple, opts: Options) -> None:
    """Refuse a plan whose option-sized tables alone exceed ``--memory-limit``.

    These do not shrink with the tiles: the ray tables (``--rays`` x lights) and the
    geometry of every azimuth (sky directions, lights) over the raster's rows, for up to
    :data:`~demshade.options.PLANNED_MODELS` models while planning. Checked before any
    model is built: building them is what would run out of memory.
    """
    rays = ray_table_mb(opts.rays, len(opts.lights), opts.workers) if opts.rays else 0.0
    naz = _azimuths(opts)
    az = PLANNED_MODELS * azimuth_table_bytes(naz, shape) / 2 ** 20
    if BASE_MB + rays + az <= opts.memory_mb:
        return
    limit = f"over --memory-limit {opts.memory_mb:g} MB"
    if rays >= az:
        raise InputError(f"--rays {opts.rays} with {len(opts.lights)} light(s) needs about "
                         f"{human_mb(rays)} for its ray tables, {limit}; use fewer --rays or "
                         "--analytic")
    what = (f"--directions {naz}" if opts.sky is not None
            else f"{len(opts.lights)} lights in {naz} azimuths")
    raise InputError(f"{what} over {shape[0]:,} x {shape[1]:,} cells need about {human_mb(az)} "
                     f"for their per-azimuth tables, {limit}; use fewer "
                     f"{'directions' if opts.sky is not None else 'azimuths'}, or "
                     "raise --memory-limit")


#: Bytes per read-window cell of the bounded exact trace's work: the oriented copy and the
#: corner maxima of :func:`~demshade.kernels.sweep.sweep_lit_levels`, its levels and a
#: mask, the pyramid (:func:`tile_bytes`).
BOUNDED_BYTES = 8.0 + 8.0 + 2.0 + 8.0 / 3.0


def tile_bytes(plan: Plan, tile) -> float:
    """Estimated peak bytes while one tile is shaded (its arrays, not the base).

    Read window ``R`` cells, core ``C`` cells, ``A`` distinct azimuths. Every
    method holds the float64 window and, per azimuth, a float64 horizon of
    the core, plus the float64 sum and float32 result. The sweep adds its
    oriented copy of the window, the running maximum, the re-oriented result
    and one buffer per thread of the tile: ``8 R (4 + inner)`` in all. The
    bounded exact trace adds the oriented copy and the corner maxima of
    :func:`~demshade.kernels.sweep.sweep_lit_levels` (and its 64 rows of line
    maxima, about ``0.5 kB`` a column), its levels, a mask and the pyramid, about
    ``20.7 R``. Each light past the first adds its float64 intensity and a
    float32 copy of the core (``12 C``; the sky keeps horizons only).

    A plan that ``held`` (sun hours) holds the window, that many float64 arrays of the
    core, and ``inner`` horizon traces at once (each on one thread: the sweep's work, its
    oriented copy and far field, ``16 R``, or the bounded trace's, whichever is the
    larger, as sun hours takes both, and its float64 result).
    """
    read = _cells(tile.read)
    core = _cells(tile.core)
    if plan.held:
        trace = max(8.0 * read * 2, read * BOUNDED_BYTES) + 8.0 * core
        return 8.0 * read + 8.0 * core * plan.held + trace * max(1, plan.inner)
    naz = max(1, len(plan.azimuths))
    b = 8.0 * read + core * (8.0 * naz + 12.0 + 12.0 * (plan.intensities - 1))
    if plan.method == "sweep":
        b += 8.0 * read * (3 + plan.inner)
    elif plan.method == "exact" and plan.bounded:
        # the oriented copy and corner maxima of sweep_lit_levels, its levels and a mask,
        # the pyramid
        b += read * BOUNDED_BYTES
    return b


def estimate(plan: Plan) -> tuple[float, float]:
    """``(peak MB, seconds)`` expected for a plan on a machine like the bench's.

    Peak = :data:`BASE_MB` + the largest tiles that can be in flight at once + the
    model's tables (per-azimuth geometry, ray tables).
    Time per cell (2 cores, bench/speed.py and the real DEMs of
    bench/accuracy.py): sweep ``30 + 105 * passes`` ns per read cell and
    azimuth (recalibrated after the sweep began sampling each patch's interior peak);
    the bounded exact trace on uniform grids ``30 + 0.13 * reach`` ns per core cell
    plus 10 ns per read cell, the plain one ``40 + 3.6 * mean reach`` ns
    (half that bounded, on grids whose cell size changes with the row), with the
    reach in cells; march 5.4 ns per step (and per ray
    for the reference); local 20 ns plus 10 per ray. An estimate: terrain and hardware change
    it by a factor of two either way.
    """
    tiles, workers = plan.tiles, plan.workers
    conc = max(1, min(workers, len(tiles)))
    sizes = sorted((tile_bytes(plan, t) for t in tiles), reverse=True)
    # the model's own tables: per-azimuth geometry, each light's rays (and the reference
    # method's per-tile copy of them)
    fixed = azimuth_table_bytes(max(1, len(plan.azimuths)), plan.shape)
    if plan.rays:
        fixed += plan.rays * (8.0 * plan.lights
                              + (16.0 * conc if plan.method == "reference" else 0.0))
    peak = BASE_MB + (sum(sizes[:conc]) + fixed) / 2 ** 20
    naz = max(1, len(plan.azimuths))
    read = sum(_cells(t.read) for t in tiles)
    core = sum(_cells(t.core) for t in tiles)
    mean_reach = max(1.0, 0.5 * plan.reach_cells)
    if plan.method == "sweep":
        ns = read * (30.0 + 105.0 * plan.passes) * naz
    elif plan.method == "exact" and plan.bounded and plan.uniform:
        ns = (core * (30.0 + 0.13 * plan.reach_cells) + read * 10.0) * naz
    elif plan.method == "exact":
        # the per-row trace; bounded (the lit proof, no block skipping) it measured 0.27..0.56x
        ns = core * (40.0 + 3.6 * mean_reach) * naz * (0.5 if plan.bounded else 1.0)
    elif plan.method == "local":
        ns = core * (20.0 + 10.0 * (plan.rays or 0)) * plan.lights  # a tan per ray
    else:
        ns = core * 5.4 * mean_reach / plan.step * naz
        if plan.method == "reference":
            ns *= plan.rays or 1
    return peak, ns * 1e-9 * 2.0 / max(1, min(workers, 2 * len(tiles)))


def _reach(zmax: float, minima, tan_low: float) -> float | None:
    finite = [m for m in minima if np.isfinite(m)]
    if not finite or tan_low == math.inf:
        return None
    relief = zmax - min(finite)
    return math.inf if tan_low == 0 and relief > 0 else (relief / tan_low if tan_low else 0.0)
