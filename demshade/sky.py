"""Sky light: the sky-view factor from horizons in many azimuths.

For ``N`` azimuths ``360 k / N`` (default 16) the horizon elevation angle
``g_k >= 0`` of every cell comes from the same kernels as cast shadows (the
O(n) sweep, unlimited reach, by default; ``exact`` with ``maxsearch``).
Then, as in RVT (Zaksek et al. 2011) and rayshader's ``ambient_shade``:

* ``svf`` (default): the visible fraction of the sky hemisphere's solid angle,
  ``SVF = 1 - mean_k sin(g_k)``;
* ``cosine``: the fraction of diffuse light from a uniform sky reaching a
  horizontal surface, ``1 - mean_k sin^2(g_k)``.

A flat plain is 1 for both. On the floor of a long trench of width ``W`` and
depth ``D`` (``a = 2 D / W``) they tend to ``1 - (2 / pi) atan(a)`` and
``1 / sqrt(1 + a^2)`` as ``N`` grows. Beyond the raster there is no terrain
(horizon 0), so cells near the edge see more sky than they would.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from . import provenance
from .api import shade_array, shade_file
from .dataarray import Meaning
from .engine import checkpoint
from .errors import UsageError
from .horizon_model import HorizonModel
from .kernels.dispatch import sky_accumulate
from .options import HORIZON_METHODS, METHODS, Options, RunReport, resolve_options
from .tiling import Tile

WEIGHTINGS = ("svf", "cosine")


def sky_azimuths(directions: int) -> list[float]:
    if isinstance(directions, bool) or not isinstance(directions, (int, np.integer)) \
            or directions < 4:
        raise UsageError(f"directions must be a whole number >= 4, got {directions!r}")
    return [360.0 * k / directions for k in range(directions)]


class SkyModel:
    """Per-tile sky view from a :class:`~demshade.horizon_model.HorizonModel`'s horizons
    toward ``azimuths`` (whole horizons: floor 0, no ceiling)."""

    def __init__(self, horizons: HorizonModel, azimuths: list[float], weighting: str):
        self.horizons = horizons
        self.azimuths = azimuths
        self.squared = weighting == "cosine"

    def shade_tile(self, z: np.ndarray, tile: Tile) -> np.ndarray:
        r0, r1, c0, c1 = tile.core_in_read
        acc = np.zeros((r1 - r0, c1 - c0))
        for az in self.azimuths:
            checkpoint()  # a cancelled run stops between horizons (a kernel call cannot)
            sky_accumulate(self.horizons.horizon(z, tile, az), self.squared, acc)
        out = (1.0 - acc / len(self.azimuths)).astype(np.float32)
        out[np.isnan(z[r0:r1, c0:c1])] = np.nan
        return out


def sky_options(directions: int = 16, *, maxsearch: float | None = None,
                quality: str = "default", method: str | None = None,
                zscale: float | None = None, curvature: bool | None = None,
                tile_size: int | None = None, workers: int | None = None,
                memory_limit: float | None = None) -> Options:
    """The sky view's validated :class:`~demshade.options.Options`: horizons toward
    ``directions`` azimuths (:func:`sky_azimuths`), no lights."""
    azimuths = sky_azimuths(directions)
    if method in METHODS and method not in HORIZON_METHODS:
        raise UsageError(f"the sky view's horizons come from the {', '.join(HORIZON_METHODS)} "
                         f"methods, not {method}")
    if method is None and maxsearch is None and quality != "exact":
        # whole horizons in every direction, unlimited reach: the sweep's case (the exact
        # trace's bounds prune nothing when the whole horizon is wanted)
        method = "sweep"
    return resolve_options(maxsearch=maxsearch, quality=quality, method=method, zscale=zscale,
                           curvature=curvature, tile_size=tile_size, workers=workers,
                           memory_limit=memory_limit, sky=azimuths)


def _weighting(weighting: str) -> str:
    if weighting not in WEIGHTINGS:
        raise UsageError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {weighting!r}")
    return weighting


def sky_view(elevation, *, cellsize=None, directions: int = 16, weighting: str = "svf",
             maxsearch: float | None = None, quality: str = "default", method: str | None = None,
             nodata: float | None = None, zscale: float | None = None,
             curvature: bool | None = None, tile_size: int | None = None,
             workers: int | None = None):
    """Sky-view factor 0..1 (float32, NaN = nodata) of a height field.

    ``directions`` azimuths (>= 4); ``weighting`` "svf" (solid angle) or
    "cosine" (diffuse light on a horizontal surface); ``maxsearch`` limits
    the horizon search (cells; default unlimited). Other parameters as in
    :func:`demshade.shade`: ``cellsize`` is required for a bare array, and an
    xarray DataArray (rioxarray) or Dask array is taken and returned as there.
    """
    _weighting(weighting)
    opts = sky_options(directions, maxsearch=maxsearch, quality=quality, method=method,
                       zscale=zscale, curvature=curvature, tile_size=tile_size, workers=workers)
    band = provenance.sky_band("float32", weighting)
    return shade_array(elevation, cellsize, opts, nodata=nodata,
                       meaning=Meaning(band.description, band.units),
                       tile_fn=lambda plan: SkyModel(plan.horizons, list(opts.sky),
                                                     weighting).shade_tile)


@provenance.api
def sky_file(src: str, dst, options: Options | None = None, *, weighting: str = "svf",
             band: int | None = None, dtype: str = "float32",
             creation_options: dict | None = None, overwrite: bool = False,
             progress: Callable[[int, int], None] | None = None,
             on_plan: Callable[[RunReport], None] | None = None, cog: bool = False,
             dry_run: bool = False, plan_progress: Callable[[int, int], None] | None = None,
             **shading) -> RunReport:
    """Sky-view factor of the DEM ``src`` into a GeoTIFF ``dst`` on its grid.

    The horizons are ``options`` (from :func:`sky_options`) or the keywords of
    :func:`sky_options` (``directions``, ``maxsearch``, ``quality``, ``method``,
    ``zscale``, ``curvature``, ``tile_size``, ``workers``, ``memory_limit``), not both;
    the other parameters are :func:`demshade.shade_file`'s.
    """
    _weighting(weighting)
    if options is not None and shading:
        raise UsageError(f"give options or sky keywords ({', '.join(sorted(shading))}), "
                         "not both")
    opts = options if options is not None else sky_options(**shading)
    if opts.sky is None:
        raise UsageError("these options are a shading run's, not the sky view's: "
                         "make them with sky_options")
    azimuths = list(opts.sky)

    def product(record, dtype):
        record.add("directions", len(azimuths))
        record.add("azimuths", azimuths, ",".join(f"{a:g}" for a in azimuths))
        record.add("weighting", weighting)
        return provenance.sky_band(dtype, weighting)

    report = shade_file(src, dst, opts, band=band, dtype=dtype,
                        creation_options=creation_options, overwrite=overwrite,
                        progress=progress, on_plan=on_plan, cog=cog, dry_run=dry_run,
                        plan_progress=plan_progress, product=product,
                        tile_fn=lambda plan: SkyModel(plan.horizons, azimuths,
                                                      weighting).shade_tile)
    report.options = {"directions": len(azimuths), "weighting": weighting,
                      "method": report.options["method"],
                      "maxsearch": None if math.isinf(opts.maxsearch) else opts.maxsearch,
                      "zscale": report.options["zscale"],
                      "curvature": report.options["curvature"]}
    return report
