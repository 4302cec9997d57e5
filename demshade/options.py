"""Shading options: the user-facing parameters, validated once, and the run report."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

import numpy as np

from .defaults import DEFAULT_ALTITUDE, DEFAULT_AZIMUTH
from .errors import UsageError
from .sun import Light, Sun

#: The shading methods (see :mod:`demshade.shader`), and those that compute horizons
#: (:mod:`demshade.horizon_model`); ``reference`` marches every ray, ``local`` reaches one cell.
METHODS = ("reference", "march", "exact", "sweep", "local")
HORIZON_METHODS = ("march", "exact", "sweep")

DEFAULT_TILE = 512
#: Resident memory of a run before any tile (Python, numpy, Numba's kernels, rasterio and
#: GDAL's 64 MB block cache), MB: measured by bench/memory.py.
BASE_MB = 220.0
#: Default budget for a run's peak resident memory, MB (``--memory-limit``).
DEFAULT_MEMORY_MB = 1200.0
#: Most rays across the disc: 1/100000 levels are finer than float32 output can matter
#: (``--analytic`` is their limit).
MAX_RAYS = 100_000
#: Models that planning may hold at once (two methods at two tile sizes; two while tiles shrink).
PLANNED_MODELS = 4

#: Quality presets: the method and, for the sweep, how many rows next to each
#: cell are traced exactly and how many passes it makes (see README "Accuracy" for
#: what each costs and errs). ``default`` is the exact trace (bounded: it only traces
#: what the scene needs); ``exact`` is kept as its alias. With unlimited reach,
#: ``draft`` lets planning run the exact trace instead when that is estimated cheaper.
QUALITY = {
    "draft": {"method": "sweep", "near": 4, "passes": 1},
    "default": {"method": "exact", "near": 8, "passes": 4},
    "exact": {"method": "exact", "near": 8, "passes": 4},
}
#: Presets whose method planning may change (see ``planning.plan_sized``).
AUTO_PRESETS = ("draft",)
#: Default march step in grid units (see README: step convergence), and the largest allowed.
DEFAULT_STEP = 0.05
MAX_STEP = 4.0
#: Standard coefficient of atmospheric refraction, and the Earth's mean radius (m).
REFRACTION_K = 0.13
EARTH_RADIUS = 6371008.8


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Options:
    """Resolved shading options, as asked (planning's choices are in its ``Plan``).

    Built by :func:`resolve_options`; frozen: change a field with
    :func:`dataclasses.replace` (or :func:`with_lights`, which validates new suns).
    ``sky`` holds the sky view's azimuths (:mod:`demshade.sky`): horizons only, with
    floor 0, and no lights.
    """

    lights: tuple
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
    sky: tuple | None = None
    memory_mb: float = DEFAULT_MEMORY_MB
    #: the method came from an automatic preset: planning may pick the other of exact trace
    #: and sweep when the scene's reach makes it cheaper (see ``planning.plan_sized``)
    auto_method: bool = False
    #: the quality preset asked for (recorded in every output's provenance)
    quality: str = "default"
    #: core-sized float64 arrays a tile holds beside its window and one horizon trace's
    #: work, where a run holds those instead of one horizon per azimuth and one intensity
    #: per light (sun hours, whose directions are traced one at a time: see
    #: ``planning.tile_bytes``); 0: one per azimuth and per light
    held: float = 0

    @property
    def sun(self) -> Sun:
        """The first (usually only) light's sun."""
        return self.lights[0].sun

    def describe(self, method: str | None = None) -> dict:
        """The options as a report shows them; ``method``: the one planning chose."""
        sun = {} if not self.lights else {
            "azimuth": self.sun.azimuth, "altitude": self.sun.altitude,
            "sun_diameter": self.sun.sun_diameter}
        return {**sun,
                "lights": [{"azimuth": x.sun.azimuth, "altitude": x.sun.altitude,
                            "weight": x.weight} for x in self.lights],
                "lambert": self.lambert, "method": method or self.method,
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
    #: valid cells in shadow (below full sun as written: < 1.0 in float32, < 254 in uint8;
    #: with ``lambert`` the shadow alone, not its cosine), and valid cells, of the output
    #: (a list, one per output, for per-light outputs); None where not counted (a plan, the
    #: sky view). 0 in shadow means the run shaded nothing: see :func:`unshaded_note`.
    cells_in_shadow: int | list | None = None
    valid_cells: int | list | None = None


def resolve_options(*, azimuth=DEFAULT_AZIMUTH, altitude=DEFAULT_ALTITUDE, sun_diameter=0.533,
                    rays=10,
                    maxsearch=None, step=None, method=None, quality="default", zscale=None,
                    tile_size=None, workers=None, curvature=None, lights=None,
                    lambert=False, memory_limit=None, sky=None) -> Options:
    """Validate user-facing parameters and fill in preset defaults.

    ``lights``, a list of ``(azimuth, altitude)`` or ``(azimuth, altitude,
    weight)``, replaces ``azimuth`` and ``altitude`` with several suns. ``sky``,
    the sky view's azimuths (:func:`demshade.sky.sky_azimuths`), asks for horizons
    only (floor 0, analytic, no lights: ``azimuth``, ``altitude``, ``lights`` and
    ``rays`` are not used).
    """
    if sky is not None:
        if lights is not None:
            raise UsageError("the sky view takes directions, not lights")
        lights, rays, sky = (), None, tuple(float(a) for a in sky)
    else:
        lights = tuple(_lights(lights, azimuth, altitude, sun_diameter))
    if quality not in QUALITY:
        raise UsageError(f"unknown quality {quality!r}; choose one of {', '.join(QUALITY)}")
    preset = QUALITY[quality]
    if maxsearch is not None and not (is_real(maxsearch) and math.isfinite(maxsearch)
                                      and maxsearch > 0):
        raise UsageError(f"maxsearch must be a positive, finite number of cells (None = "
                         f"unlimited), got {maxsearch!r}")
    ms = math.inf if maxsearch is None else float(maxsearch)
    auto = method is None and quality in AUTO_PRESETS and math.isinf(ms)
    if method is None:
        method = preset["method"]
        if method == "sweep" and math.isfinite(ms):
            method = "exact"  # the sweep cannot stop early
    if method not in METHODS:
        raise UsageError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "local":
        if maxsearch is not None:
            raise UsageError("the local method reaches one cell; it takes no maxsearch")
        ms = 1.0
    if method == "sweep" and math.isfinite(ms):
        raise UsageError("the sweep method has unlimited reach; use --method exact, march "
                         "or reference with --maxsearch")
    if rays is None and method == "reference":
        raise UsageError("the reference method counts rays (no analytic disc): give rays >= 1 "
                         "or another method")
    if step is None:
        step = DEFAULT_STEP
    if not (is_real(step) and math.isfinite(step) and 0 < step <= MAX_STEP):
        raise UsageError(f"step must be a number of cells in (0, {MAX_STEP:g}], got {step!r}")
    if rays is not None and (isinstance(rays, bool) or not isinstance(rays, (int, np.integer))
                             or rays < 1):
        raise UsageError(f"rays must be a whole number >= 1, got {rays!r}")
    if zscale is not None and not (is_real(zscale) and math.isfinite(zscale) and zscale > 0):
        raise UsageError(f"zscale must be a positive number (metres per elevation unit), "
                         f"got {zscale}")
    tile_size = DEFAULT_TILE if tile_size is None else tile_size
    if not (_whole(tile_size) and tile_size >= 1):
        raise UsageError(f"tile size must be a whole number of cells >= 1, got {tile_size!r}")
    workers = default_workers() if workers is None else workers
    _check_workers(workers)
    if curvature not in (None, True, False):
        raise UsageError(f"curvature must be None (auto), True or False, got {curvature!r}")
    if lambert not in (True, False):
        raise UsageError(f"lambert must be True or False, got {lambert!r}")
    memory_mb = DEFAULT_MEMORY_MB if memory_limit is None else memory_limit
    if not (is_real(memory_mb) and math.isfinite(memory_mb) and memory_mb >= BASE_MB + 16):
        raise UsageError(f"memory limit must be at least {BASE_MB + 16:.0f} MB (demshade itself "
                         f"takes about {BASE_MB:.0f} MB), got {memory_limit!r}")
    _check_rays(rays, len(lights), workers, memory_mb)
    return Options(lights, method, None if rays is None else int(rays), float(step), ms,
                   None if zscale is None else float(zscale), int(tile_size), int(workers),
                   int(preset["near"]), int(preset["passes"]), curvature, bool(lambert),
                   sky, float(memory_mb), auto, quality)


def unshaded_note(lights, *, lambert: bool = False, relief_m: float | None = None,
                  extent_m: float | None = None, timed: bool = False,
                  outputs: list | None = None) -> str:
    """What to say when no valid cell of a shadow map is in shadow, and what to try.

    ``lights`` are the run's (or the outputs') :class:`~demshade.sun.Light`; ``relief_m``
    (highest minus lowest elevation) and ``extent_m`` (the raster's longer ground side)
    give the scale; ``timed``: the sun came from a time; ``outputs``: the per-light outputs
    that have no shadow (None: the one output)."""
    alts = sorted({round(x.sun.altitude, 2) for x in lights})
    where = (f"at altitude {alts[0]:g} deg" if len(alts) == 1
             else f"at altitudes {', '.join(f'{a:g}' for a in alts)} deg")
    what = ("no cell is in cast shadow (only --lambert's cosine darkens slopes)" if lambert
            else "no cell is in shadow")
    if outputs:
        what += f" in {', '.join(map(str, outputs))}"
    scale = []
    if relief_m is not None and math.isfinite(relief_m):
        scale.append(f"relief {relief_m:,.0f} m")
    if extent_m is not None and math.isfinite(extent_m) and extent_m > 0:
        scale.append(f"over {extent_m / 1000:,.1f} km" if extent_m >= 1000
                     else f"over {extent_m:,.0f} m")
    note = f"{what} {where}" + (f" ({' '.join(scale)})" if scale else "")
    if relief_m is not None and relief_m <= 0:
        return note + ": the DEM is flat, so nothing can cast a shadow"
    if timed:
        return note + "; a lower sun casts shadows: try a time nearer sunrise or sunset"
    low = suggested_altitude(alts[0])
    option = "a lower --altitude" if len(lights) == 1 else "lower --light altitudes"
    return note + f"; try {option}, e.g. {low:g}"


def suggested_altitude(altitude: float) -> float:
    """A lower sun to try when ``altitude`` shaded nothing: about half of it (a shadow
    twice as long), on a multiple of 5 degrees from 10 up, a whole degree below, at
    least 1."""
    half = altitude / 2.0
    return float(max(1, 5 * math.floor(half / 5) if half >= 10 else math.floor(half)))


def with_sun(opts: Options, azimuth: float, altitude: float) -> Options:
    """``opts`` with one sun at ``azimuth``/``altitude`` (its disc as before) in place of
    its lights: the sun that ``--time`` places, validated as :func:`resolve_options` would."""
    return with_lights(opts, [(azimuth, altitude)])


def with_lights(opts: Options, lights, workers: int | None = None) -> Options:
    """``opts`` with other ``lights`` (``(azimuth, altitude[, weight])``, discs as before)
    and, when given, ``workers``: validated as :func:`resolve_options` would."""
    new = tuple(_lights(lights, None, None, opts.sun.sun_diameter))
    workers = opts.workers if workers is None else workers
    _check_workers(workers)
    _check_rays(opts.rays, len(new), workers, opts.memory_mb)
    return dataclasses.replace(opts, lights=new, workers=int(workers))


def _check_workers(workers) -> None:
    if not (_whole(workers) and workers >= 1):
        raise UsageError(f"workers must be a whole number >= 1, got {workers!r}")


def _check_rays(rays, lights: int, workers, memory_mb) -> None:
    if rays is None:
        return
    need = ray_table_mb(int(rays), lights, int(workers))
    if BASE_MB + need > memory_mb:
        many = f" with {lights} lights" if lights > 1 else ""
        raise UsageError(f"--rays {rays}{many} needs about {human_mb(need)} for its ray "
                         f"tables, over --memory-limit {memory_mb:g} MB; use fewer --rays "
                         "or --analytic")
    if rays > MAX_RAYS:
        raise UsageError(f"--rays {rays} is more than {MAX_RAYS}: levels of 1/{MAX_RAYS} are "
                         "finer than any output shows; use --analytic for the exact disc "
                         "fraction")


def ray_table_mb(rays: int, lights: int, workers: int) -> float:
    """MB of the tables that grow with ``rays`` (measured with tracemalloc).

    Building one light's equal-area rays peaks at 64 bytes per ray (the
    bisection's arrays); each light keeps 8 bytes per ray in every planned
    model (planning may hold up to :data:`PLANNED_MODELS`), and the
    reference method copies 16 bytes per ray for each tile in flight.
    """
    return rays * (64.0 + 8.0 * PLANNED_MODELS * lights + 16.0 * workers) / 2 ** 20


def human_mb(mb: float) -> str:
    return f"{mb / 1024:,.1f} GB" if mb >= 1024 else f"{mb:,.0f} MB"


def is_real(v) -> bool:
    """A real number (not a bool, a string or None); NaN and inf still need their own test."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _whole(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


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
            raise UsageError(f"a light is (azimuth, altitude[, weight]), got {item!r}") from None
        if len(values) not in (2, 3):
            raise UsageError(f"a light is (azimuth, altitude[, weight]), got {item!r}")
        out.append(Light(Sun(values[0], values[1], sun_diameter),
                         values[2] if len(values) == 3 else 1.0))
    if not out:
        raise UsageError("give at least one light")
    return out
