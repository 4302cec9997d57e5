"""Cast-shadow models: the light side of shading a tile.

A :class:`LightSet` holds the suns and what they need of the horizons: the
azimuths, the floor (the tangent of the lowest altitude that lights a cell),
and per azimuth the ceiling above which every light is hidden. Planning builds
it first (the floor sets the reach, the curvature and the tiles), then the
:class:`~demshade.horizon_model.HorizonModel` over its azimuths, then the
:class:`ShadowModel` that shades tiles with both
(:meth:`ShadowModel.shade_tile`).

Methods
-------
``reference``
    One march per ray over the bilinear surface (the oracle); no horizons.
``march``, ``exact``, ``sweep``
    Horizon methods (:mod:`demshade.horizon_model`): the horizon angle toward each
    azimuth gives the counted rays (``march`` counts what ``reference`` counts)
    or the analytic disc fraction, for every one of them.
``local``
    The background article's local raytraced slope: rays over -90..90 deg
    toward the light, one grid unit long (no cast shadows at all).

Several lights are a weighted mean of their intensities. A horizon depends
on the azimuth only, so it is computed once per distinct azimuth and shared
by every light (and every altitude) that needs it. ``lambert`` multiplies
each light's intensity by the cosine of its incidence angle on the Horn
slope (absolute, not rescaled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .engine import checkpoint
from .horizon_model import HorizonModel
from .kernels.dispatch import (
    count_lit_rays,
    disc_lit_fraction,
    hillshade as _hillshade,
    local_rays,
    raymarch_shade,
)
from .options import HORIZON_METHODS, METHODS
from .paths import band_directions, march_directions
from .sun import Light
from .tiling import Tile


@dataclass(frozen=True, eq=False)
class LightSet:
    """The suns, and what they need of the horizons.

    Parameters
    ----------
    lights : sequence of Light (or Sun)
        The suns and their weights; the result is their weighted mean.
    method : str
        One of :data:`~demshade.options.METHODS`.
    rays : int or None
        Counted rays across the disc; ``None`` = analytic disc fraction (the
        horizon methods; ``reference`` counts rays).

    Built here: ``groups`` (per light, its ray groups, or None), ``tan_low`` (the
    tangent of the lowest altitude that lights a cell, ``inf`` when none can),
    ``azimuths`` (sorted, the distinct ones whose horizons are needed),
    ``ceilings`` (per azimuth, the highest horizon tangent that still matters),
    ``dark`` (no light can light a cell).
    """

    lights: tuple
    method: str
    rays: int | None
    groups: list = field(init=False)
    tan_low: float = field(init=False)
    azimuths: tuple = field(init=False)
    ceilings: dict = field(init=False)
    dark: bool = field(init=False)

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"not a method: {self.method!r}")
        put = object.__setattr__  # frozen: every field is fixed here, once
        lights = tuple(x if isinstance(x, Light) else Light(x) for x in self.lights)
        put(self, "lights", lights)
        # per light: tangent of the lowest altitude that can light a cell (None: none can)
        groups_all, lows, needed = [], [], []
        # analytic discs wide in azimuth (high suns): columns with their own horizons
        columns = {}
        for light in lights:
            sun = light.sun
            groups = sun.ray_groups(self.rays) if self.rays is not None else None
            if self.method == "local":
                # local rays light every cell that is not under a wall: one unit of reach
                low, groups = 0.0, None
            elif groups is not None:
                # the floor that proofs and traces settle cells at: for counted rays the very
                # tangent the rays are counted with (math.tan and np.tan can differ by one
                # unit in the last place, which left a plain dark under its lowest ray)
                tans = [float(np.min(g.tan_alt)) for g in groups if g.tan_alt.size]
                low = min(tans) if tans else None
            else:
                low = sun.lowest_lit_altitude(None)
                low = None if low is None else math.tan(math.radians(low))
            if self.method == "local":
                azs = [sun.azimuth]
            elif low is None:
                azs = []
            else:
                azs = [g.azimuth for g in groups] if groups is not None else sun.azimuths()
                cols = sun.disc_columns() if groups is None else None
                if cols is not None:
                    columns[len(needed)] = cols
                    azs = list(dict.fromkeys(cols[0]))
            groups_all.append(groups)
            lows.append(low)
            needed.append(azs)
        put(self, "groups", groups_all)
        put(self, "_columns", columns)
        put(self, "_needed", needed)
        tan_lows = [low for low in lows if low is not None]
        put(self, "_lit", [low is not None for low in lows])
        put(self, "dark", not tan_lows)
        put(self, "tan_low", min(tan_lows) if tan_lows else math.inf)
        azimuths = tuple(sorted({az for azs in needed for az in azs}))
        put(self, "azimuths", azimuths)
        # per azimuth, the highest horizon that still matters: above it every light that
        # needs this azimuth is hidden, so traces may stop there
        ceil = {az: -math.inf for az in azimuths}
        for k in range(len(lights)):
            for az in needed[k]:
                ceil[az] = max(ceil[az], self._top(k, az))
        if self.method == "local":
            ceil = {az: math.inf for az in azimuths}
        put(self, "ceilings", ceil)

    def _top(self, k: int, az: float) -> float:
        """Tangent of light ``k``'s highest ray (or disc edge) seen toward ``az``."""
        groups = self.groups[k]
        if groups is not None:
            return max(float(np.max(g.tan_alt)) for g in groups if g.azimuth == az)
        if k in self._columns:
            azs, _, hi = self._columns[k]
            top = max(float(h) for a, h in zip(azs, hi, strict=True) if a == az)
            return math.inf if top >= 90.0 else math.tan(math.radians(top))
        sun = self.lights[k].sun
        if az != sun.azimuth or sun.top >= 90.0:
            return math.inf  # the part of the disc past the zenith: keep the whole horizon
        return math.tan(math.radians(sun.top))


@dataclass(frozen=True, eq=False)
class ShadowModel:
    """Everything needed to shade tiles of one raster under its lights.

    Parameters
    ----------
    light : LightSet
        The suns, their method and rays.
    horizons : HorizonModel or None
        The horizons over ``light.azimuths`` (the horizon methods); None for
        ``reference`` and ``local``, which trace their own rays.
    dx_row, dy_row : float64[rows]
        Ground cell sizes, metres, of every raster row.
    zmax : float
        Highest elevation in the raster, metres.
    step, maxsearch, curv : float
        The ``reference`` method's march step and longest path (grid units) and
        the curvature coefficient (1/m; see :class:`~demshade.horizon_model.HorizonModel`).
    lambert : bool
        Multiply by the cosine of the incidence angle (Horn gradient).
    """

    light: LightSet
    horizons: HorizonModel | None
    dx_row: np.ndarray
    dy_row: np.ndarray
    zmax: float
    step: float
    maxsearch: float
    curv: float
    lambert: bool = False

    def __post_init__(self):
        if (self.horizons is None) == (self.method in HORIZON_METHODS):
            raise ValueError(f"the {self.method} method "
                             f"{'needs' if self.horizons is None else 'takes no'} horizons")
        put = object.__setattr__
        # the rays' own paths (the horizon methods' live in their HorizonModel)
        azs = self.light.azimuths if self.horizons is None else ()
        put(self, "_dirs", {az: march_directions(self.dx_row, self.dy_row, az) for az in azs}
            if self.method == "local" else {})
        put(self, "_bands", {az: band_directions(self.dx_row, self.dy_row, az) for az in azs}
            if self.method == "reference" else {})

    @property
    def lights(self) -> tuple:
        return self.light.lights

    @property
    def method(self) -> str:
        return self.light.method

    @property
    def rays(self) -> int | None:
        return self.light.rays

    @property
    def azimuths(self) -> tuple:
        return self.light.azimuths

    @property
    def tan_low(self) -> float:
        return self.light.tan_low

    # -- one tile -----------------------------------------------------------------
    def shade_tile(self, z: np.ndarray, tile: Tile, parts: list | None = None) -> np.ndarray:
        """Intensity 0..1 (float32) of the tile's core; NaN where ``z`` is NaN.

        ``z`` is the tile's read window: elevations in metres, float64, NaN
        for nodata. ``parts``, a list, receives the shadow part of the result: the
        lights' weighted mean disc fraction before any Lambert cosine (float32, NaN
        where ``z`` is), the result itself without ``lambert``.
        """
        pre = [] if parts is not None and self.lambert else None
        out = self._blend(self._each(z, tile, pre), z, tile)
        if parts is not None:
            parts.append(out if pre is None else self._blend(pre, z, tile))
        return out

    def _blend(self, ones: list, z: np.ndarray, tile: Tile) -> np.ndarray:
        """The lights' weighted mean of ``ones`` (None = dark) as float32, NaN = nodata."""
        r0, r1, c0, c1 = tile.core_in_read
        total = np.zeros((r1 - r0, c1 - c0))
        for light, one in zip(self.lights, ones, strict=True):
            if one is not None:
                total += light.weight * one
        out = (total / sum(light.weight for light in self.lights)).astype(np.float32)
        out[np.isnan(z[r0:r1, c0:c1])] = np.nan
        return out

    def shade_tile_each(self, z: np.ndarray, tile: Tile, parts: list | None = None) -> list:
        """One intensity array (float32, NaN = nodata) per light, horizons shared.

        For animation frames that differ only in altitude: one pass over the
        data gives every frame. ``parts``, a list, receives each light's shadow part
        (as :meth:`shade_tile`'s: the disc fraction before any Lambert cosine).
        """
        r0, r1, c0, c1 = tile.core_in_read
        hole = np.isnan(z[r0:r1, c0:c1])

        def single(one):  # one light's float32 map, zero where dark, NaN = nodata
            o = np.zeros(hole.shape, dtype=np.float32) if one is None else one.astype(np.float32)
            o[hole] = np.nan
            return o

        pre = [] if parts is not None and self.lambert else None
        outs = [single(one) for one in self._each(z, tile, pre)]
        if parts is not None:
            # each light's disc fraction, made as its output is (the output itself without lambert)
            parts.extend(outs if pre is None else [single(one) for one in pre])
        return outs

    def _each(self, z: np.ndarray, tile: Tile, parts: list | None = None) -> list:
        """Per light: its intensity (float64) over the core, or None when it is dark;
        ``parts``, a list, receives each light's disc fraction before the Lambert cosine."""
        ls = self.light
        if ls.dark:
            if parts is not None:
                parts.extend([None] * len(self.lights))
            return [None] * len(self.lights)
        horizons = {}
        if self.horizons is not None:
            # one horizon per distinct azimuth, shared by all lights that need it
            pyramid = []  # built by the first trace that needs it
            for az in self.azimuths:
                checkpoint()  # a cancelled run stops between kernel calls
                horizons[az] = self.horizons.horizon(z, tile, az, ls.ceilings[az], pyramid)
        out = []
        for k, light in enumerate(self.lights):
            checkpoint()
            if not ls._lit[k]:
                out.append(None)
                if parts is not None:
                    parts.append(None)
                continue
            one = self._light(z, tile, k, horizons)
            if parts is not None:
                parts.append(one.copy() if self.lambert else one)
            if self.lambert:
                one *= self.incidence(z, tile, light.sun)
            out.append(one)
        return out

    def incidence(self, z: np.ndarray, tile: Tile, sun) -> np.ndarray:
        """Cosine of the sun's incidence angle on the Horn slope, clipped at 0."""
        r0, r1, c0, c1 = tile.core_in_read
        out = np.empty((r1 - r0, c1 - c0))
        _hillshade(z, self.dx_row, self.dy_row, tile.read[0], r0, r1, c0, c1, sun.azimuth,
                   min(sun.altitude, 90.0), 0, 0, True, False, out)
        return out

    def _light(self, z, tile, k, horizons) -> np.ndarray:
        """Intensity 0..1 (float64) of light ``k`` alone over the tile's core."""
        sun = self.lights[k].sun
        r0, r1, c0, c1 = tile.core_in_read
        if self.method == "reference":
            return self._reference(z, tile, k).astype(np.float64)
        if self.method == "local":
            rr = slice(tile.read[0], tile.read[1])
            vr, vc, mg = (a[rr] for a in self._dirs[sun.azimuth])
            out = np.empty((r1 - r0, c1 - c0))
            local_rays(z, vr, vc, mg, r0, r1, c0, c1, self.rays or 0, out)
            return out
        if self.rays is not None:
            counts = np.zeros((r1 - r0, c1 - c0))
            for g in self.light.groups[k]:
                count_lit_rays(horizons[g.azimuth], g.tan_alt, counts)
            return counts / self.rays
        if k in self.light._columns:
            # the disc in two dimensions: each column's visible share of cos(alt) dalt
            azs, lo, hi = self.light._columns[k]
            num = np.zeros((r1 - r0, c1 - c0))
            den = 0.0
            for a, lo_j, hi_j in zip(azs, lo, hi, strict=True):
                if hi_j <= lo_j:
                    continue
                s_hi = math.sin(math.radians(hi_j))
                g = np.degrees(np.arctan(horizons[a]))
                num += np.clip(s_hi - np.sin(np.radians(np.maximum(g, lo_j))), 0.0, None)
                den += s_hi - math.sin(math.radians(lo_j))
            return num / den if den > 0 else num
        hs = [horizons[az] for az in self.light._needed[k]]
        out = np.empty((r1 - r0, c1 - c0))
        back = hs[1] if len(hs) > 1 else hs[0]
        disc_lit_fraction(hs[0], back, len(hs) > 1, math.radians(sun.altitude),
                          math.radians(sun.radius), out)
        return out

    def _reference(self, z, tile, k) -> np.ndarray:
        r0, r1, c0, c1 = tile.core_in_read
        rr = slice(tile.read[0], tile.read[1])
        groups = self.light.groups[k]
        vr = np.stack([self._bands[g.azimuth][0][rr] for g in groups])
        vc = np.stack([self._bands[g.azimuth][1][rr] for g in groups])
        mg = np.stack([self._bands[g.azimuth][2][rr] for g in groups])
        ray_dir = np.concatenate([np.full(g.tan_alt.size, n, dtype=np.int64)
                                  for n, g in enumerate(groups)])
        ray_tan = np.concatenate([g.tan_alt for g in groups])
        out = np.empty((r1 - r0, c1 - c0), dtype=np.float32)
        raymarch_shade(z, vr, vc, mg, ray_dir, ray_tan, self.rays, self.step, self.maxsearch,
                       self.zmax, self.curv, r0, r1, c0, c1, out)
        return out
