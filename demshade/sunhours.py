"""Hours of direct sun per day: cast shadows summed over the sun's path.

The sun's positions over the DEM's centre come from the same code as ``shade --time``
(:mod:`demshade.solar`: NREL SPA with refraction for the standard atmosphere at the
centre cell's elevation, turned to grid north by the meridian convergence there). Each
day is the 24 hours centred on local mean solar noon, cut into steps of ``every``
(which must divide a day); each step is the sun at its midpoint and counts for its
whole duration (the midpoint rule). A step lights a cell by the visible fraction of
the sun's disc, exactly as ``shade`` does (counted rays or the analytic disc, the part
below altitude 0 never counting), so a cell's sun hours are::

    hours = sum over steps of  step_hours * lit_fraction(step)   (averaged over the days)

Two ways to get each step's lit fraction:

* ``exact``: one horizon per step, at the step's own azimuth: every step is one
  ``shade`` run (its horizon traced only as far as that sun needs).
* interpolated (the default): horizons toward ``directions`` azimuths ``360 k / N``; a
  step whose sun stands at azimuth ``a = (1 - t) a_k + t a_k+1`` sees the horizon
  ``(1 - t) g_k + t g_k+1`` (angles interpolated linearly in azimuth, as ``r.sun`` does
  with ``r.horizon``'s rasters), and its disc is counted against it as ``shade`` would.
  Each day needs a direction only between the lowest ray of that day's suns next to it
  and the horizon that hides them whatever the neighbour holds (:func:`clamps`; below, a
  horizon is reported as the floor; above, as some value over the ceiling), and only the
  directions bracketing the day's azimuths. A run over several days traces each
  direction once for all of them (per kind of trace: see below), at the lowest of their
  floors and the highest of their ceilings, and each day sees it at its own floor
  (:func:`at_floor`): so it is bit for bit the mean of its days each traced alone, and a
  tiled run equals an untiled one. A direction whose floor lies under
  :data:`SWEEP_BELOW` degrees (the sun low beside it: few cells
  can be proven lit, and traces run far) takes its whole horizon from the O(n) sweep
  (one pass, the near field exact), where the sweep's range allows (every azimuth on
  uniform grids, north-south dominant ones on geographic grids) and the default method
  and unlimited reach are asked for; the others, the bounded exact trace (the choice is
  each day's: a direction on the sweep some days and on the bounded trace on others is
  traced once each way). The steps'
  rays are then counted against the interpolated angles in one pass over the cells
  (:func:`demshade.kernels.sunhours.count_sun_rays`).

``irradiance=True`` (``sunhours --irradiance``) weighs each step instead by its clear-sky
direct normal irradiance and the cosine of the sun's incidence on each cell's slope::

    Wh m-2 = sum over steps of  step_hours * DNI(step) * max(0, n . s(step)) * lit_fraction(step)

``DNI`` from pvlib's Ineichen-Perez clear-sky model (:func:`clear_sky_dni`) for the same
apparent sun positions, ``n`` the cell's unit normal from the Horn gradient (that of the
Lambert term and of gdaldem's hillshade:
:func:`demshade.kernels.sunhours.surface_normals`), computed once per tile, ``s`` the
unit vector toward the disc's centre; the lit fraction is the one sun hours counts, in
the same pass (:func:`demshade.kernels.sunhours.irradiate_sun_rays`).
"""

from __future__ import annotations

import collections
import contextvars
import dataclasses
import datetime as dt
import math
import re
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import dataarray, provenance, solar
from .engine import checker, checkpoint
from .errors import InputError, UsageError
from .horizon_angles import DEFAULT_DIRECTIONS, Ticker, directions_azimuths, report_of, run_file
from .horizon_model import FarFields
from .kernels.dispatch import (
    block_sun_rays,
    count_sun_rays,
    irradiate_sun_rays,
    irradiate_sun_rays_into,
    lit_hours,
    split_angles,
    surface_normals,
)
from .options import HORIZON_METHODS, METHODS, human_mb, resolve_options
from .planning import azimuth_table_bytes, plan_sized, sweep_tile_size
from .shader import LightSet, ShadowModel
from .sun import Light, Sun

#: Default time step.
DEFAULT_EVERY = "10min"
#: Longest date range (days).
MAX_DAYS = 3660
#: Default directions of the interpolated path (within 5 min/day of exact on every bench
#: DEM: bench/results/sunhours.md).
SUN_DIRECTIONS = DEFAULT_DIRECTIONS
#: Directions whose floor (the lowest ray of the day's suns beside them) lies below this
#: altitude (degrees) take the whole horizon from the O(n) sweep (one pass, the near field
#: exact): there the bounded trace proves few cells and traces far; above it, the bounded
#: exact trace proves most cells lit at once and is the cheaper (bench/sunhours.py).
SWEEP_BELOW = 20.0
SWEEP_PASSES = 1
#: Count a day's rays with its directions streamed through a few angle arrays
#: (:meth:`SunHours._streamed`: the tile's memory does not grow with the directions);
#: ``False`` holds every direction's angles at once (:meth:`SunHours._whole_days`, the
#: oracle the tests compare it with). The same bits either way.
STREAM = True
#: Angle arrays the streamed count starts with (each one core-sized float64): a day's
#: brackets move through the azimuths in order, so two or three are open at once.
STREAM_SLOTS = 6
#: Default Linke turbidity of ``--irradiance``: the mean over temperate lowlands (about 3;
#: 2 to 3 in mountains, over 4 in large cities and the tropics, less in dry Arctic air:
#: the climatological values summarised under "turbidity factor" in the meteorology
#: references). pvlib's ``lookup_linke_turbidity`` reads monthly maps of it (Remund et al.
#: 2003) from an HDF5 file, which needs h5py: not used here.
DEFAULT_LINKE_TURBIDITY = 3.0
#: The Linke turbidities accepted: 1 is the pure, dry (Rayleigh) atmosphere, by the
#: definition (the optical thickness over Rayleigh's: CIE term 17-29-107, "total
#: turbidity factor"); clear skies stay well under 10.
LINKE_RANGE = (1.0, 10.0)
#: What the two products' values are (band description, units).
HOURS = ("hours of direct sun per day", "hour")
IRRADIATION = ("clear-sky direct (beam) irradiation on the slope, W h m-2 per day",
               "W h m-2 day-1")


def parse_date(text, what: str = "--date") -> dt.date:
    """``YYYY-MM-DD`` to a date (a :class:`UsageError` naming ``what`` otherwise)."""
    if isinstance(text, dt.datetime):
        return text.date()
    if isinstance(text, dt.date):
        return text
    try:
        return dt.date.fromisoformat(str(text).strip())
    except ValueError:
        raise UsageError(f"{what} {text!r}: write the date as YYYY-MM-DD "
                         "(e.g. 2026-06-21)") from None


def parse_step(text) -> dt.timedelta:
    """``"10min"``, ``"30s"``, ``"1h"`` (a bare number is minutes), or a timedelta."""
    if isinstance(text, dt.timedelta):
        step = text
    else:
        m = re.fullmatch(r"\s*(\d+\.?\d*|\.\d+)\s*(s|sec|min|m|h|hr)?\s*", str(text))
        v = float(m.group(1)) if m else math.nan
        if not (0 < v < 1e6):
            raise UsageError(f"--every {text!r}: write e.g. 10min, 30s or 1h")
        unit = m.group(2) or "min"
        step = dt.timedelta(seconds=v * {"s": 1, "sec": 1, "min": 60, "m": 60, "h": 3600,
                                         "hr": 3600}[unit])
    if not dt.timedelta(seconds=1) <= step <= dt.timedelta(days=1):
        raise UsageError(f"--every {text}: give a step from 1s to 24h")
    n = dt.timedelta(days=1) / step
    if abs(n - round(n)) > 1e-9:
        raise UsageError(f"--every {text} does not divide a day into whole steps; choose e.g. "
                         "5min, 10min, 15min, 20min, 30min or 1h")
    return step


def dates_of(date, to=None) -> list[dt.date]:
    """Every date from ``date`` to ``to`` (inclusive; default: ``date`` alone)."""
    a = parse_date(date, "--date")
    b = a if to is None else parse_date(to, "--to")
    if b < a:
        raise UsageError(f"--to {b} is before --date {a}")
    n = (b - a).days + 1
    if n > MAX_DAYS:
        raise UsageError(f"--date {a} --to {b} spans {n} days, more than {MAX_DAYS}; "
                         "sample fewer dates")
    return [a + dt.timedelta(days=k) for k in range(n)]


def irradiance_options(irradiance: bool, linke_turbidity) -> float | None:
    """The Linke turbidity of an ``irradiance`` run (None without one); a
    :class:`UsageError` for a value out of :data:`LINKE_RANGE` or one given without
    ``irradiance``."""
    if not irradiance:
        if linke_turbidity is not None:
            raise UsageError("--linke-turbidity sets the atmosphere of --irradiance; add "
                             "--irradiance or leave it out")
        return None
    if linke_turbidity is None:
        return DEFAULT_LINKE_TURBIDITY
    try:
        tl = float(linke_turbidity)
    except (TypeError, ValueError):
        tl = math.nan
    lo, hi = LINKE_RANGE
    if not lo <= tl <= hi:
        raise UsageError(f"--linke-turbidity {linke_turbidity!r}: give a Linke turbidity from "
                         f"{lo:g} (the pure, dry atmosphere) to {hi:g} (3, the default, is "
                         "usual over temperate lowlands)")
    return tl


def clear_sky_dni(times, altitudes, elevation_m: float, linke_turbidity: float) -> np.ndarray:
    """Clear-sky direct normal irradiance (W m-2) at ``times`` with the sun at apparent
    ``altitudes`` (degrees), at ``elevation_m`` metres: pvlib's Ineichen-Perez model
    (``pvlib.clearsky.ineichen``, Ineichen & Perez 2002) with Kasten-Young (1989) relative
    airmass of the apparent zenith, made absolute at the standard-atmosphere pressure
    that the refraction uses (:func:`demshade.solar.pressure_at`), and the day's
    extraterrestrial irradiance (``pvlib.irradiance.get_extra_radiation`` of the UTC day
    of the year, Spencer 1971).
    0 with the sun's centre below the horizon."""
    from pvlib import atmosphere, clearsky, irradiance

    days = np.array([t.astimezone(dt.timezone.utc).timetuple().tm_yday for t in times],
                    dtype=np.float64)
    zenith = 90.0 - np.asarray(altitudes, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):  # (the night's zeniths)
        relative = atmosphere.get_relative_airmass(zenith, model="kastenyoung1989")
        absolute = atmosphere.get_absolute_airmass(relative, solar.pressure_at(elevation_m))
        extra = np.asarray(irradiance.get_extra_radiation(days), dtype=np.float64)
        dni = clearsky.ineichen(zenith, absolute, linke_turbidity, altitude=elevation_m,
                                dni_extra=extra)["dni"]
    dni = np.asarray(dni, dtype=np.float64)
    return np.where(zenith < 90.0, dni, 0.0)


class SunPath:
    """The sun's positions at every step of some days, over one place.

    ``azimuths`` (grid north) and ``altitudes`` (apparent), degrees, one per step, day
    after day (``per_day`` steps a day); ``step_hours`` the duration of each step;
    ``days`` how many days they cover; ``dni`` (W m-2, one per step, or None) the direct
    normal irradiance that weighs each step of an irradiance run, ``model`` its model's
    parameters (provenance).
    """

    def __init__(self, azimuths, altitudes, step_hours, days, note="", dni=None, model=None):
        self.azimuths = np.asarray(azimuths, dtype=np.float64) % 360.0
        self.altitudes = np.asarray(altitudes, dtype=np.float64)
        self.step_hours = float(step_hours)
        self.days = int(days)
        self.per_day = self.azimuths.size // max(1, self.days)
        self.note = note
        self.dni = None if dni is None else np.asarray(dni, dtype=np.float64)
        self.model = model

    @classmethod
    def over(cls, lon, lat, dates, every=DEFAULT_EVERY, elevation_m=0.0, convergence=0.0,
             linke_turbidity=None):
        """The path over ``(lon, lat)`` (WGS 84 degrees) on ``dates`` every ``every``;
        ``convergence`` turns true azimuths to grid azimuths (added). A
        ``linke_turbidity`` gives each step its clear-sky DNI (:func:`clear_sky_dni`)."""
        step = parse_step(every)
        times = [t for d in dates for t in solar.day_times(d, step, lon)]
        az, alt = solar.sun_positions(times, lon, lat, elevation_m)
        note = (f"sun path over lon {lon:.5f} lat {lat:.5f} ({elevation_m:.0f} m): "
                f"{len(dates)} day(s) from {dates[0]}, {len(times)} steps of "
                f"{step.total_seconds() / 60:g} min, highest {float(np.max(alt)):.2f} deg")
        dni = model = None
        if linke_turbidity is not None:
            dni = clear_sky_dni(times, alt, elevation_m, linke_turbidity)
            model = {"irradiance": "clear-sky direct (beam) normal irradiance from "
                                   "pvlib.clearsky.ineichen (Ineichen-Perez), x the cosine "
                                   "of incidence on the Horn slope, x the lit disc fraction",
                     "linke_turbidity": float(linke_turbidity),
                     "airmass": "Kasten-Young 1989 of the apparent zenith, absolute at "
                                f"{solar.pressure_at(elevation_m):.0f} Pa",
                     "dni_extra": "pvlib.irradiance.get_extra_radiation (Spencer)",
                     "dni_elevation_m": float(elevation_m), "pvlib": _pvlib_version(),
                     "peak_dni_w_m2": float(np.max(dni))}
            note += f", clear-sky DNI up to {float(np.max(dni)):.0f} W m-2 (Linke " \
                    f"turbidity {float(linke_turbidity):g})"
        return cls(az + convergence, alt, step.total_seconds() / 3600.0, len(dates), note,
                   dni, model)

    def lights(self, sun_diameter, rays, method="exact") -> list:
        """Per day, one :class:`~demshade.shader.LightSet` per step whose sun can light a
        cell (its weight: the step's hours per day of the mean)."""
        return [[ls for _, ls in day] for day in self.lit_steps(sun_diameter, rays, method)]

    def lit_steps(self, sun_diameter, rays, method="exact") -> list:
        """:meth:`lights` with each step's index: per day, ``[(k, LightSet)]``. With
        :attr:`dni`, each step weighs its hours times its DNI, and steps without direct
        beam are left out."""
        w = self.step_hours / self.days
        days = []
        for d in range(self.days):
            out = []
            for k in range(d * self.per_day, (d + 1) * self.per_day):
                a, e = float(self.azimuths[k]), float(self.altitudes[k])
                if e + 0.5 * sun_diameter <= 0.0:
                    continue  # the whole disc below the horizon: dark
                weight = w
                if self.dni is not None:
                    if not self.dni[k] > 0.0:
                        continue  # no direct beam (the disc's centre below the horizon)
                    weight = w * float(self.dni[k])  # W h m-2 per day at normal incidence
                ls = LightSet((Light(Sun(a, min(e, 90.0), sun_diameter), weight),), method,
                              rays)
                if not ls.dark:
                    out.append((k, ls))
            days.append(out)
        return days


class Interpolated:
    """Horizons toward any azimuth, interpolated in angle between those of the
    directions ``360 k / N`` around it (duck-types :meth:`HorizonModel.horizon` for
    :class:`~demshade.shader.ShadowModel`). ``tangents`` maps direction ``k`` to its
    horizon tangents over one tile's core, traced at a floor at or under ``floors[k]``
    (a tangent; none: the trace's own): each direction is seen at that floor
    (:func:`at_floor`: ``max(h, floor)``, NaN kept), which is what a trace at that floor
    reports. ``stack`` holds the angles (radians), one slice per direction
    (``slot[k]``), ``angles[k]`` the same slices by direction.

    Angles are computed only where they can matter (:meth:`_angles`): a cell at or under
    its floor takes the floor's angle, computed once (by the same ``np.arctan``: its
    bits are the cell's own); a cell over the direction's ceiling ``ceilings[k]`` (above
    which every ray that reads it is hidden whatever the neighbour holds:
    :func:`clamps`) takes :data:`HIDDEN`, an angle over every ray (the counts, and so
    the hours, are the same bits: every ray there is blocked either way); the others
    their own ``np.arctan``, which gives the same bits on any subset of an array."""

    def __init__(self, tangents: dict, n: int, floors: dict | None = None,
                 ceilings: dict | None = None, buffers: list | None = None):
        self.raw = tangents
        self.floors = dict(floors or {})
        self.ceilings = dict(ceilings or {})
        keys = sorted(tangents)
        shape = np.shape(tangents[keys[0]]) if keys else (0, 0)
        # ``buffers`` (a list) lends its arrays to the next Interpolated, which must come
        # after this one is no longer used (sun hours' days, one after the other): fresh
        # pages cost about as much as the arctangents themselves
        buffers = [] if buffers is None else buffers
        if not buffers or buffers[0].shape[1:] != shape or buffers[0].shape[0] < len(keys):
            buffers[:] = [np.empty((len(keys), *shape))]
        self.stack = buffers[0][:len(keys)]
        self.slot = {k: s for s, k in enumerate(keys)}
        work = buffers[1:]  # (one mask for every direction)
        for k, s in self.slot.items():
            self._angles(tangents[k], self.floors.get(k), self.ceilings.get(k, math.inf),
                         self.stack[s], work)
        buffers[1:] = work
        self.angles = {k: self.stack[s] for k, s in self.slot.items()}
        self.n = n
        self._at_floor = {}

    @staticmethod
    def _angles(h: np.ndarray, floor, ceiling: float, out: np.ndarray,
                buffers: list | None = None) -> None:
        """``out = arctan(max(h, floor))`` (NaN kept), but :data:`HIDDEN` over ``ceiling``.
        ``buffers`` (a list) keeps the work mask for the next call."""
        if floor is None:
            np.arctan(h, out=out)
            if ceiling < math.inf:
                out[h > ceiling] = HIDDEN
            return
        buffers = [] if buffers is None else buffers
        if not buffers or buffers[0].shape != h.shape:
            buffers[:] = [np.empty(h.shape, dtype=np.bool_)]
        rest = buffers[0]
        fa = float(np.arctan(np.full(1, floor))[0])  # (the cells' own arctangent's bits)
        split_angles(h, float(floor), float(ceiling), fa, HIDDEN, out, rest)
        np.arctan(h, out=out, where=rest)

    def tangent(self, k: int) -> np.ndarray:
        """Direction ``k``'s horizon tangents at its floor."""
        f = self.floors.get(k)
        if f is None:
            return self.raw[k]
        if k not in self._at_floor:
            self._at_floor[k] = at_floor(self.raw[k], f)
        return self._at_floor[k]

    def horizon(self, z, tile, az, ceil=math.inf, pyramid=None):
        j, t = bracket(az, self.n)
        if t == 0.0:
            return self.tangent(j)
        return np.tan((1.0 - t) * self.angles[j] + t * self.angles[(j + 1) % self.n])


#: The angle (radians) :class:`Interpolated` gives a cell over its direction's ceiling:
#: ``arctan(inf)``, over every ray.
HIDDEN = float(np.arctan(np.full(1, np.inf))[0])


def at_floor(h: np.ndarray, floor: float, out: np.ndarray | None = None) -> np.ndarray:
    """Horizon tangents ``h`` traced at a floor ``f' <= floor`` as a trace at ``floor``
    reports them: ``max(h, floor)``, NaN (nodata) kept.

    A trace starts at its floor and keeps the largest value it meets; what it meets
    beyond the reach that ``floor`` allows lies under ``floor`` (that reach is where
    even the highest elevation is seen under it), so ``max(floor, trace at f')`` is the
    trace at ``floor`` (the proofs of the bounded trace only spare work: its answers are
    the trace's). Floors are never negative (rays at or under altitude 0 never count),
    so no ``-0.0`` reaches here where the trace at ``floor`` would give ``0.0``.
    """
    return np.maximum(h, floor, out=out)


def bracket(az: float, n: int) -> tuple[int, float]:
    """``(k, t)``: ``az`` lies ``t`` (0 <= t < 1) of the way from direction ``k`` to
    ``k + 1`` of ``n`` directions ``360 k / n``."""
    x = (az % 360.0) * n / 360.0
    k = math.floor(x)
    return k % n, x - k


def directions_of(lights: list, n: int) -> set:
    """The directions that the interpolated horizons toward these LightSets' azimuths
    read (both around each azimuth; one where it falls on a direction)."""
    out = set()
    for ls in lights:
        for az in ls.azimuths:
            k, t = bracket(az, n)
            out.add(k)
            if t > 0:
                out.add((k + 1) % n)
    return out


def clamps(day: list, n: int) -> dict:
    """``{k: (floor, ceiling)}`` (tangents) of the directions one day's steps are
    interpolated from. The floor is the lowest ray of the steps between the direction and
    its neighbours: horizons below it are reported as it. The ceiling is the horizon above
    which every ray of those steps is hidden whatever the neighbour holds: a ray of
    altitude ``e`` at weight ``w`` on this direction (``1 - w`` on its neighbour, whose
    horizon is at least its floor ``f``) is hidden once the horizon passes
    ``(e - (1 - w) f) / w``; above that the trace may report any value (it stops early)
    and the count is the same, so the answer does not depend on where traces stop."""
    floor, uses = {}, []
    for ls in day:
        for az in ls.azimuths:
            k, t = bracket(az, n)
            top = ls.ceilings[az]
            if t > 0:
                k1 = (k + 1) % n
                uses += [(k, 1.0 - t, k1, top), (k1, t, k, top)]
                near = (k, k1)
            else:
                uses.append((k, 1.0, k, top))
                near = (k,)
            for j in near:
                floor[j] = min(floor.get(j, math.inf), ls.tan_low)
    ceiling = {}
    for j, w, other, top in uses:
        c = math.inf
        if math.isfinite(top):
            a = (math.atan(top) - (1.0 - w) * math.atan(floor[other])) / w
            if a < 0.5 * math.pi - 1e-6:
                c = math.tan(a + 1e-9)  # (a margin over the rounding of the interpolation)
        ceiling[j] = max(ceiling.get(j, -math.inf), c)
    return {j: (floor[j], ceiling[j]) for j in sorted(floor)}


class Tracer:
    """One pass's traces over one tile (:meth:`SunHours.hours`): each trace key is traced
    when it is first taken and kept while more takes of it remain (``uses``: one per day
    and direction that read it), then dropped.

    With ``threads > 1`` (a tile that has the run's workers to itself), :meth:`ahead`
    names the keys a day will take, in order: they are traced that many at a time, each
    on one thread (``HorizonModel.with_inner(1)``), so the serial parts of one trace (its
    proofs, copies and arctangents) overlap another's kernels. A trace's answer does not
    depend on its threads: the same bits."""

    def __init__(self, z, tile, traces: dict, pyramid: list, far, uses, threads: int = 1):
        self.z, self.tile, self.traces, self.pyramid, self.far = z, tile, traces, pyramid, far
        self.left = collections.Counter(uses)
        self.kept: dict = {}
        r0, r1, c0, c1 = tile.core_in_read
        self.core_shape = (r1 - r0, c1 - c0)
        self.threads = max(1, int(threads))
        self._order: list = []
        self._running: dict = {}
        self._pool = None

    def _trace(self, key, threads=None) -> np.ndarray:
        model, ceil = self.traces[key]
        if threads is not None:
            model = model.with_inner(threads)
        return model.horizon(self.z, self.tile, model.azimuths[0], ceil, self.pyramid, self.far)

    def ahead(self, keys) -> None:
        """The keys about to be taken, in order (traced ahead, ``threads`` at a time)."""
        if self.threads < 2:
            return
        self._order = [k for k in dict.fromkeys(keys) if k not in self.kept]
        self._fill()

    def _fill(self) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="demshade_trace")
        while self._order and len(self._running) < self.threads:
            key = self._order.pop(0)
            if key in self._running or key in self.kept:
                continue
            ctx = contextvars.copy_context()  # (the run's cancel scope reaches the thread)
            self._running[key] = self._pool.submit(ctx.run, self._trace, key, 1)

    def take(self, key) -> np.ndarray:
        """The horizon tangents of trace ``key`` over the tile's core."""
        h = self.kept.pop(key, None)
        if h is None:
            checkpoint()  # a cancelled run stops between kernel calls
            job = self._running.pop(key, None)
            if job is None:
                if key in self._order:
                    self._order.remove(key)  # (taken before its turn: never traced twice)
                h = self._trace(key)
            else:
                h = job.result()
                self._fill()
        self.left[key] -= 1
        if self.left[key] > 0:
            self.kept[key] = h
        return h

    def skip(self, key) -> None:
        """One use of ``key`` that needs no trace."""
        self.left[key] -= 1
        if self.left[key] <= 0:
            self.kept.pop(key, None)

    def close(self) -> None:
        """Wait for traces still running (a cancelled or failed day) and stop the threads."""
        self._order = []
        if self._pool is not None:
            for job in self._running.values():
                job.cancel()
            self._pool.shutdown(wait=True)
            self._pool = None
        self._running = {}


class SunHours:
    """Per tile: hours of direct sun per day, summed over the steps' shade passes, day by
    day. Interpolated, the days are grouped into passes (:attr:`passes`: all of them,
    unless ``--memory-limit`` asks for fewer at once); in a pass each direction is traced
    once for all its days (per kind of trace they take: sweep or bounded), at the lowest
    floor and the highest ceiling of those days, and each day sees it at its own floor
    (:func:`at_floor`): the very values a trace for that day alone gives, up to its
    ceiling (beyond it every ray of the day is hidden either way). So a run over several
    days is bit for bit the mean of its days, each traced alone.

    ``slopes`` (the cells' ``(dx_row, dy_row)``, metres) makes it an irradiance run: each
    step's lit fraction is weighed by the cosine of its incidence on each cell's slope
    (the steps' weights carry their DNI: :meth:`SunPath.lit_steps`)."""

    def __init__(self, days, n, tick, build_model, inner=1, passes=None, slopes=None,
                 far=None):
        # per day: (directions or None, [(LightSet, horizons or None)]); directions:
        # {k: (trace key, the day's floor and ceiling tangents)}
        self.days = days
        # per pass: ({trace key: (HorizonModel at its floor, ceiling)}, [day indices])
        self.passes = passes if passes is not None else [({}, list(range(len(days))))]
        self.n = n
        self.tick = tick
        self.model = build_model  # (LightSet, horizons) -> ShadowModel
        self.inner = inner  # threads for one tile's ray counts (fewer tiles than workers)
        self.slopes = slopes
        self.far = far  # the sweep's far fields, kept between tiles (horizon_model.FarFields)

    def __call__(self, z, tile):
        return self.hours(z, tile).astype(np.float32)[None]

    def hours(self, z, tile) -> np.ndarray:
        """The tile's core's hours of sun per day (float64, NaN = nodata); with
        :attr:`slopes`, its direct irradiation (W h m-2 per day)."""
        r0, r1, c0, c1 = tile.core_in_read
        acc = np.zeros((r1 - r0, c1 - c0))
        normals = None
        if self.slopes is not None:
            normals = np.empty((3, r1 - r0, c1 - c0))
            surface_normals(z, *self.slopes, tile.read[0], r0, r1, c0, c1, normals)
        pyramid = []  # shared by every trace of this tile (built by the first that needs it)
        buffers = []  # the angles' arrays, lent from day to day
        for traces, days in self.passes:
            if not STREAM:
                self._whole_days(z, tile, traces, days, pyramid, normals, acc)
                continue
            tracer = Tracer(z, tile, traces, pyramid, self.far,
                            [key for d in days for key, *_ in (self.days[d][0] or {}).values()],
                            self.inner)
            try:
                self._pass(z, tile, tracer, days, normals, acc, buffers)
            finally:
                tracer.close()
        acc[np.isnan(z[r0:r1, c0:c1])] = np.nan
        return acc

    def _pass(self, z, tile, tracer, days, normals, acc, buffers) -> None:
        """:meth:`hours` over one pass of days, their traces taken from ``tracer``."""
        for d in days:
            directions, steps = self.days[d]
            if directions is not None and self.counted(steps):
                acc += self._streamed(tracer, directions, steps, normals, buffers)
                for _ in steps:
                    self.tick()
                continue
            shared = None if directions is None else \
                self._interpolated(tracer, directions, buffers)
            self._per_step(z, tile, shared, steps, normals, acc)

    def _interpolated(self, tracer: Tracer, directions: dict, buffers: list) -> Interpolated:
        """A day's :class:`Interpolated` horizons: ``directions`` ``{k: (trace key, floor,
        ceiling)}``, their traces taken from ``tracer``."""
        tangents = {k: tracer.take(key) for k, (key, _, _) in directions.items()}
        return Interpolated(tangents, self.n, {k: f for k, (_, f, _) in directions.items()},
                            {k: c for k, (_, _, c) in directions.items()}, buffers)

    @staticmethod
    def counted(steps: list) -> bool:
        """Whether a day's steps count rays (one pass over the cells for all of them)."""
        return bool(steps) and all(light.groups[0] is not None for light, _ in steps)

    def _per_step(self, z, tile, shared, steps, normals, acc) -> None:
        """Add the steps' lit shares one step at a time (the analytic disc; the exact
        path, whose steps carry their own horizons, where ``shared`` is None)."""
        for light, horizons in steps:
            model = self.model(light, shared if shared is not None else horizons)
            if normals is None:
                acc += light.lights[0].weight * model.shade_tile(z, tile)  # its lit share
            else:
                acc += light.lights[0].weight * incidence(normals, light.lights[0].sun) \
                    * model.shade_tile(z, tile)
            self.tick()

    def _whole_days(self, z, tile, traces, days, pyramid, normals, acc) -> None:
        """:meth:`hours`' pass with each day's angles all held at once (:data:`STREAM`
        off: the oracle of the streamed count)."""
        for d, shared in self.horizons(z, tile, traces, days, pyramid):
            steps = self.days[d][1]
            if shared is not None and self.counted(steps):
                acc += self._counted_rows(shared, steps) if normals is None else \
                    self._irradiated_rows(shared, steps, normals)
                for _ in steps:
                    self.tick()
                continue
            self._per_step(z, tile, shared, steps, normals, acc)

    def _streamed(self, tracer, directions: dict, steps: list, normals, buffers) -> np.ndarray:
        """One day's lit hours (``normals``: its irradiation) over the tile, the day's
        directions streamed through a few angle arrays.

        The brackets (:func:`ray_brackets`) are counted in their order, as many at a time
        as their directions' angles fit in the stack's free slots; a direction's angles
        are made when a bracket first needs them (its trace taken from ``tracer``, which
        drops it after its last use) and freed after the last bracket that reads them.
        The blocked rays are whole numbers (:func:`~demshade.kernels.sunhours.block_sun_rays`)
        and the irradiation adds each cell's terms in the order one pass would
        (:func:`~demshade.kernels.sunhours.irradiate_sun_rays_into`), so the result is
        the one-pass count's, bit for bit, with the tile's memory independent of the
        number of directions (:data:`STREAM_SLOTS` arrays, more only where the brackets
        jump back and forth in azimuth)."""
        per_step = normals is not None
        brackets, classes = ray_brackets(steps, self.n, per_step)
        weights, class_rays = class_arrays(classes, per_step)
        shape = normals.shape[1:] if per_step else tracer.core_shape
        if per_step:
            total = np.zeros(shape)
            suns = np.array([sun_vector(steps[s][0].lights[0].sun) for s in class_rays],
                            dtype=np.float64).reshape(-1, 3)
        else:
            total = np.zeros((weights.size, *shape), dtype=np.int64)
        last = {}
        for q, (k, kb, _) in enumerate(brackets):
            last[k] = last[kb] = q
        tracer.ahead(directions[x][0] for k, kb, _ in brackets for x in (k, kb))
        if not buffers or buffers[0].shape[1:] != shape:
            buffers[:] = [np.empty((STREAM_SLOTS, *shape))]
        stack = buffers[0]
        work = buffers[1:]  # (the angles' mask)
        slot: dict = {}
        free = list(range(stack.shape[0]))[::-1]
        q = 0
        while q < len(brackets):
            e, new = q, []
            while e < len(brackets):
                want = [x for x in dict.fromkeys(brackets[e][:2]) if x not in slot and
                        x not in new]
                if len(new) + len(want) > len(free):
                    break
                new += want
                e += 1
            if e == q:  # directions still to be read elsewhere hold the slots: grow
                grown = np.empty((2 * stack.shape[0], *shape))
                grown[:stack.shape[0]] = stack
                free = list(range(stack.shape[0], grown.shape[0]))[::-1] + free
                buffers[0] = stack = grown
                continue
            for x in new:
                slot[x] = free.pop()
                key, floor, ceiling = directions[x]
                Interpolated._angles(tracer.take(key), floor, ceiling, stack[slot[x]], work)
            args = bracket_arrays(brackets[q:e], slot)
            if per_step:
                self._into_bands(irradiate_sun_rays_into, stack,
                                 (*args, weights, suns, normals), total)
            else:
                self._into_bands(block_sun_rays, stack, args, total)
            for x in [x for x in slot if last[x] < e]:
                free.append(slot.pop(x))
            q = e
        buffers[1:] = work
        for x, (key, _, _) in directions.items():
            if x not in last:
                tracer.skip(key)  # (a direction no ray reads: not traced)
        if per_step:
            return total
        out = np.empty(shape)
        self._into_bands(lit_hours, total, (weights, class_rays), out)
        return out

    def _into_bands(self, kernel, first, args: tuple, out) -> None:
        """``kernel(first, *args, r0, r1, out)`` over the rows of ``out`` (its last two
        axes: the tile's core), in bands of rows on ``inner`` threads."""
        rows = out.shape[-2]
        n = self.inner
        if n < 2 or rows < 2 * n:
            kernel(first, *args, 0, rows, out)
            return
        cuts = [rows * k // n for k in range(n + 1)]
        check = checker()  # helper threads do not see the run's context

        def band(a, b):
            check()
            kernel(first, *args, a, b, out)

        with ThreadPoolExecutor(n) as pool:
            list(pool.map(band, cuts[:-1], cuts[1:]))

    def horizons(self, z, tile, traces: dict, days: list, pyramid: list, only=None):
        """``(d, Interpolated or None)`` for each day ``d`` of ``days`` in turn (None: the
        exact path, whose steps carry their own horizons), every direction of a day held
        at once. Each of ``traces`` is traced over the tile when the first day needs it
        and dropped after the last (:class:`Tracer`); ``only`` (a set of directions) limits
        each day to those directions."""
        chosen = [{k: v for k, v in (self.days[d][0] or {}).items() if only is None or k in only}
                  for d in days]
        tracer = Tracer(z, tile, traces, pyramid, self.far,
                        [key for ds in chosen for key, _, _ in ds.values()])
        r0, r1, c0, c1 = tile.core_in_read
        widest = max((len(ds) for ds in chosen), default=0)
        buffers = [np.empty((widest, r1 - r0, c1 - c0))]  # the days' angles, day after day
        for d, ds in zip(days, chosen, strict=True):
            if self.days[d][0] is None:
                yield d, None
                continue
            yield d, self._interpolated(tracer, ds, buffers)

    def _counted_rows(self, shared: Interpolated, steps: list) -> np.ndarray:
        """:meth:`_counted` over the tile, in bands of rows on ``inner`` threads (the
        kernel releases the GIL)."""
        return self._in_bands(count_sun_rays, shared, count_arrays(shared, steps))

    def _irradiated_rows(self, shared: Interpolated, steps: list,
                         normals: np.ndarray) -> np.ndarray:
        """The steps' direct irradiation over the tile for cells of unit ``normals``
        (:func:`irradiance_arrays`, the kernel
        :func:`~demshade.kernels.sunhours.irradiate_sun_rays`), as :meth:`_counted_rows`
        runs it."""
        return self._in_bands(irradiate_sun_rays, shared,
                              irradiance_arrays(shared, steps, normals))

    def _in_bands(self, kernel, shared: Interpolated, args: tuple) -> np.ndarray:
        """``kernel(angles, *args, r0, r1, out)`` over the tile's rows into a new ``out``
        (:meth:`_into_bands`)."""
        out = np.empty(shared.stack.shape[1:])
        self._into_bands(kernel, shared.stack, args, out)
        return out

    def _counted(self, shared: Interpolated, steps: list) -> np.ndarray:
        """One day's lit hours from counted rays against interpolated horizons: a ray of
        altitude ``e`` escapes where the interpolated horizon angle ``h = a + t (b - a)``
        is at most ``e`` (the comparison ``shade`` makes in tangents, made in angles), each
        step weighing its lit rays out of ``rays`` (:func:`count_arrays`, the kernel
        :func:`~demshade.kernels.sunhours.count_sun_rays`)."""
        out = np.empty(shared.stack.shape[1:])
        count_sun_rays(shared.stack, *count_arrays(shared, steps), 0, out.shape[0], out)
        return out


def lit_rays(shared: Interpolated, light: LightSet) -> np.ndarray:
    """How many of one step's rays escape the interpolated horizons, per cell (float64,
    whole numbers: :meth:`SunHours._counted`'s count of that step alone, a ray weighing
    1)."""
    args = list(count_arrays(shared, [(light, None)]))
    args[9] = np.ones_like(args[9])  # (one class: every ray weighs 1)
    out = np.empty(shared.stack.shape[1:])
    count_sun_rays(shared.stack, *args, 0, out.shape[0], out)
    return out


def incidence(normals: np.ndarray, sun) -> np.ndarray:
    """``max(0, n . s)``: the cosine of ``sun``'s incidence on the cells of unit
    ``normals`` (east, north, up; NaN kept), ``s`` the unit vector toward its centre."""
    s = sun_vector(sun)
    return np.maximum(normals[0] * s[0] + normals[1] * s[1] + normals[2] * s[2], 0.0)


def sun_vector(sun) -> tuple:
    """The unit vector (east, north, up) toward a :class:`~demshade.sun.Sun`'s centre,
    as the hillshade kernel builds it from the azimuth (grid north) and altitude."""
    a, az = math.radians(sun.altitude), math.radians(sun.azimuth)
    return math.cos(a) * math.sin(az), math.cos(a) * math.cos(az), math.sin(a)


def irradiance_arrays(shared: Interpolated, steps: list, normals: np.ndarray) -> tuple:
    """The arguments of :func:`~demshade.kernels.sunhours.irradiate_sun_rays` after the
    angles: :func:`count_arrays` with one class per step (its weight per ray: DNI x
    hours), the steps' sun vectors, and the cells' unit ``normals``."""
    args = count_arrays(shared, steps, per_step=True)
    suns = np.array([sun_vector(steps[s][0].lights[0].sun) for s in args[-1]],
                    dtype=np.float64).reshape(-1, 3)
    return (*args[:10], suns, normals)


def count_arrays(shared: Interpolated, steps: list, per_step: bool = False) -> tuple:
    """The steps' ray groups as :func:`~demshade.kernels.sunhours.count_sun_rays` takes
    them: by bracket (the direction each group's azimuth follows), each group's fraction
    ``t``, sorted ray altitudes (radians) and weight class (its step's weight per ray, in
    order of first use: the order the lit hours are summed in). ``per_step``: a class
    for each step (the last array then holds each class's step index, not its rays)."""
    brackets, classes = ray_brackets(steps, shared.n, per_step)
    return (*bracket_arrays(brackets, shared.slot), *class_arrays(classes, per_step))


def ray_brackets(steps: list, n: int, per_step: bool = False) -> tuple:
    """``(brackets, classes)`` of :func:`count_arrays`: ``brackets`` in order of first use,
    each ``(k, k_b, groups)``, interpolated from direction ``k`` to ``k_b`` (``k + 1``, or
    ``k`` itself where every group falls on ``k``), ``groups`` its ``[(t, sorted ray
    altitudes, class)]``; ``classes`` ``{key: [class, rays, weight per ray, step]}``."""
    brackets: dict = {}  # direction k -> [(t, sorted altitudes, class)]
    classes: dict = {}  # weight per ray (per_step: step) -> [class, rays, weight, step]
    for s, (light, _) in enumerate(steps):
        w = light.lights[0].weight / light.rays
        key = s if per_step else w
        for g in light.groups[0]:
            alts = np.sort(np.arctan(g.tan_alt))
            k, t = bracket(g.azimuth, n)
            if key not in classes:
                classes[key] = [len(classes), 0, w, s]
            classes[key][1] += alts.size
            brackets.setdefault(k, []).append((t, alts, classes[key][0]))
    return ([(k, (k + 1) % n if any(t > 0.0 for t, _, _ in groups) else k, groups)
             for k, groups in brackets.items()], classes)


def bracket_arrays(brackets: list, slot) -> tuple:
    """The first nine arrays of :func:`count_arrays` for ``brackets`` (of
    :func:`ray_brackets`), direction ``k``'s angles at ``slot[k]`` of the stack."""
    slot_a, slot_b, lo, hi, start, ts, alt_start, alts, klass = ([] for _ in range(9))
    for k, kb, groups in brackets:
        slot_a.append(slot[k])
        slot_b.append(slot[kb])
        rays = [a for _, a, _ in groups if a.size]
        lo.append(min((float(a[0]) for a in rays), default=math.inf))
        hi.append(max((float(a[-1]) for a in rays), default=-math.inf))
        start.append(len(ts))
        for t, a, c in groups:
            ts.append(t)
            alt_start.append(sum(x.size for x in alts))
            alts.append(a)
            klass.append(c)
    start.append(len(ts))
    alt_start.append(sum(x.size for x in alts))
    i64 = np.int64
    return (np.array(slot_a, dtype=i64), np.array(slot_b, dtype=i64),
            np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64),
            np.array(start, dtype=i64), np.array(ts, dtype=np.float64),
            np.array(alt_start, dtype=i64),
            np.concatenate(alts) if alts else np.empty(0, dtype=np.float64),
            np.array(klass, dtype=i64))


def class_arrays(classes: dict, per_step: bool = False) -> tuple:
    """The last two arrays of :func:`count_arrays`: each class's weight per ray, and its
    rays (``per_step``: its step's index)."""
    return (np.array([w for _, _, w, _ in classes.values()], dtype=np.float64),
            np.array([s if per_step else r for _, r, _, s in classes.values()],
                     dtype=np.int64))


def day_groups(uses: list, room: float) -> list:
    """Consecutive days whose traces are held together: ``uses[d]`` holds day ``d``'s
    trace keys; a pass of days holds at most all their distinct traces, ``room``
    core-sized float64 arrays of a tile (each day's own angles beside them, as a day
    alone holds them); a day that alone needs more still makes a pass of its own."""
    groups, keys = [], set()
    for d, use in enumerate(uses):
        more = keys | set(use)
        if groups and len(more) > room:
            groups.append([d])
            keys = set(use)
        else:
            if not groups:
                groups.append([])
            groups[-1].append(d)
            keys = more
    return groups


def shared_traces(uses: list, days: list) -> dict:
    """``{key: (HorizonModel, ceiling)}``: one trace per key for ``days``, at the lowest
    of their floors and the highest of their ceilings (``uses[d][key] = (model, floor,
    ceiling)``: what day ``d`` alone would trace)."""
    spec = {}
    for d in days:
        for key, (h, f, c) in uses[d].items():
            if key in spec:
                h0, f0, c0 = spec[key]
                spec[key] = (h0, min(f0, f), max(c0, c))
            else:
                spec[key] = (h, f, c)
    return {key: (h.with_floor(f), c) for key, (h, f, c) in spec.items()}


def shading_options(sun_diameter, rays, maxsearch, quality, method, zscale, curvature, tile_size,
             workers, memory_limit, directions):
    directions_azimuths(directions)
    if method in METHODS and method not in HORIZON_METHODS:
        raise UsageError(f"sun hours take their horizons from the "
                         f"{', '.join(HORIZON_METHODS)} methods, not {method}")
    shading = dict(sun_diameter=sun_diameter, rays=rays, maxsearch=maxsearch, quality=quality,
                   method=method, zscale=zscale, curvature=curvature, tile_size=tile_size,
                   workers=workers, memory_limit=memory_limit)
    resolve_options(**shading)  # every option checked before any work
    return shading


def _builder(path: SunPath, shading: dict, exact: bool, n: int, progress, streams=True):
    """``build(shape, cells, stats) -> (plan, SunHours)``. ``streams``: the caller counts
    through :meth:`SunHours.hours` (its days' directions streamed); False for one that
    holds every direction's horizons of a tile at once (``animate --date``'s frames,
    :meth:`SunHours.horizons`): the plan counts what each holds.

    The tiles come from one plan whose lights are the path's lowest sun toward each
    direction used (interpolated) or toward the four cardinal directions (exact): its
    halos cover every step. Its horizon model is the template of each direction's (or
    step's) own, built with that one's floor, so that its traces stop as early as a
    single ``shade`` run's would.
    """
    rays = shading["rays"]
    probe = path.lights(shading["sun_diameter"], rays)
    days = [clamps(day, n) if not exact else None for day in probe]
    steps = [ls for day in probe for ls in day]
    low = min((ls.lights[0].sun.altitude for ls in steps), default=45.0)
    used = sorted({k for d in days if d for k in d})
    # the sweep where the default trace would run with unlimited reach (--method exact,
    # --maxsearch or --quality exact keep the exact trace)
    sweepable = not exact and shading["method"] is None and shading["maxsearch"] is None \
        and shading["quality"] == "default"

    def use_sweep(tan_floor):
        return sweepable and tan_floor < math.tan(math.radians(SWEEP_BELOW))

    def build(shape, cells, stats):
        toward = (0.0, 90.0, 180.0, 270.0) if exact or not used \
            else tuple(360.0 * k / n for k in used)
        opts = resolve_options(lights=[(a, low) for a in toward], **shading)
        if not exact:
            opts = dataclasses.replace(opts, held=held_arrays(len(toward),
                                                              rays is not None and streams,
                                                              path.dni is not None))
        plan = plan_sized(shape, cells, opts, stats)
        if sweepable and shading["tile_size"] is None and plan.method == "exact" and any(
                use_sweep(f) for d in days if d for f, _ in d.values()):
            # the sweep reads every cell of a tile's read window, halo included: tiles
            # twice the halo (as the sweep's own plans grow them), memory allowing
            grown = sweep_tile_size(plan.tile_size, plan.tiles, shape)
            if grown != plan.tile_size:
                g = plan_sized(shape, cells, dataclasses.replace(opts, tile_size=grown), stats)
                if g.memory_mb <= opts.memory_mb:
                    plan = g
        template = plan.horizons
        # each distinct set of azimuths has its geometry built once (over every row), and
        # the days and steps that share it share it: check that it fits first
        distinct = {tuple(ls.azimuths) for ls in steps} if exact else {(k,) for k in used}
        tables = azimuth_table_bytes(sum(len(a) for a in distinct), shape) / 2 ** 20
        if plan.memory_mb + tables > opts.memory_mb:
            raise InputError(f"{len(distinct)} horizon azimuths over {shape[0]:,} x "
                             f"{shape[1]:,} cells need about {human_mb(tables)} for their "
                             f"geometry, over --memory-limit {opts.memory_mb:g} MB; use "
                             f"{'the interpolated path (no --quality exact), ' if exact else ''}"
                             "fewer dates or a longer --every, or raise --memory-limit")
        geometry = {}
        # every model traces one of the run's many horizons: the proofs pay (the plain
        # trace only for small runs of one horizon, see horizon_model.BOUNDED_MIN_CELLS)
        traces = max(template.traces, len(distinct))

        def horizon_model(azimuths, tan_low, sweep=False):
            azimuths = tuple(azimuths)
            if (azimuths, sweep) not in geometry:
                h = dataclasses.replace(template, azimuths=azimuths, traces=traces)
                if sweep and h.method == "exact":
                    s = dataclasses.replace(h, method="sweep", passes=SWEEP_PASSES)
                    # outside the sweep's proven range (geographic grids, east-west):
                    # the bounded exact trace
                    h = h if s.sweep_outside else s
                if h.sweep_outside:
                    from .horizon_model import sweep_refusal
                    az, stray = max(h.sweep_outside.items(), key=lambda kv: kv[1])
                    raise InputError(sweep_refusal(az, stray))
                geometry[azimuths, sweep] = h
            return geometry[azimuths, sweep].with_floor(tan_low)

        def build_model(light, horizons):
            return ShadowModel(light, horizons, cells.dx, cells.dy, template.zmax, plan.step,
                               opts.maxsearch, plan.curv, False)

        work, uses, far = [], [], None
        for day, used_day in zip(probe, days, strict=True):
            sets = day if plan.method == "exact" else \
                [LightSet(ls.lights, plan.method, rays) for ls in day]
            if exact:
                work.append((None, [(ls, horizon_model(ls.azimuths, ls.tan_low))
                                    for ls in sets]))
                continue
            # each direction's trace as this day alone would run it (its kind from the
            # day's floor); days that agree on the kind share one trace
            dirs, use = {}, {}
            for k, (f, c) in used_day.items():
                h = horizon_model((360.0 * k / n,), f, use_sweep(f))
                dirs[k] = ((k, h.kind), f, c)
                use[k, h.kind] = (h, f, c)
            work.append((dirs, [(ls, None) for ls in sets]))
            uses.append(use)
        if exact:
            passes = [({}, list(range(len(work))))]
        else:
            # the traces a pass keeps for its later days, within --memory-limit (one day at
            # a time always runs, as a day alone does)
            core = max((t.core[1] - t.core[0]) * (t.core[3] - t.core[2]) for t in plan.tiles)
            conc = max(1, min(plan.workers, len(plan.tiles)))
            spare = (opts.memory_mb - plan.memory_mb - tables) * 2 ** 20
            # tiles that read the same window (a low sun's halo over the whole raster) share
            # the sweep's far fields
            reads = collections.Counter(tuple(t.read) for t in plan.tiles)
            shared_reads = {r for r, c in reads.items() if c > 1}
            swept = {key for u in uses for key, (h, _, _) in u.items() if h.kind == "sweep"}
            if shared_reads and swept:
                # the far fields first (a kept one spares a sweep of the whole window for
                # each other tile), the rest for more traces at once
                need = len(swept) * sum(8.0 * (r[1] - r[0]) * (r[3] - r[2])
                                        for r in shared_reads)
                far = FarFields(min(need, max(0.0, spare)), shared_reads)
                spare -= far.budget
            # the traces a pass keeps for its later days (the plan counts only the day
            # being counted: its directions stream) come out of the spare memory
            room = max(0.0, spare) / (8.0 * core * conc)
            passes = [(shared_traces(uses, group), group)
                      for group in day_groups(uses, room)]
        tick = Ticker(len(plan.tiles) * max(1, len(steps)), progress)
        slopes = None if path.dni is None else (cells.dx, cells.dy)
        return plan, SunHours(work, n, tick, build_model, plan.inner, passes, slopes, far)

    return build


def held_arrays(directions: int, counted: bool, irradiance: bool) -> float:
    """Core-sized float64 arrays one tile of an interpolated run holds (beside its window
    and one trace's work: :func:`demshade.planning.tile_bytes`): counted rays stream the
    directions (:data:`STREAM_SLOTS` angle arrays, the counts, the day's hours, their sum,
    the float32 result and a mask; the irradiance's normals; the traces in flight are
    counted by the plan); the analytic disc holds every direction's tangents and angles,
    and a step's lit share."""
    if counted and STREAM:
        return STREAM_SLOTS + 4.0 + (3.0 if irradiance else 0.0)
    return 2.0 * directions + 5.0 + (3.0 if irradiance else 0.0)


def _what(path, exact, n, plan, compute, shading, zscale):
    what = {"dates": path.days, "steps": int(path.azimuths.size),
            "lit_steps": sum(len(steps) for _, steps in compute.days),
            "step_minutes": path.step_hours * 60.0,
            "quality": "exact" if exact else f"interpolated between {n} directions",
            "method": plan.method, "rays": shading["rays"] or "analytic",
            "sun_diameter": shading["sun_diameter"], "maxsearch": shading["maxsearch"],
            "zscale": zscale, "curvature": plan.curv > 0}
    if path.model is not None:
        what.update(path.model)
    return what


def _pvlib_version() -> str:
    import pvlib

    return pvlib.__version__


def sun_hours(elevation, *, cellsize=None, lonlat=None, date, to=None, every=DEFAULT_EVERY,
              elevation_m=0.0, convergence=0.0, directions=SUN_DIRECTIONS,
              quality="default", sun_diameter=0.533, rays=10, maxsearch=None, method=None,
              nodata=None, zscale=None, curvature=None, tile_size=None, workers=None,
              memory_limit=None, progress=None, irradiance=False, linke_turbidity=None):
    """Hours of direct sun per day (float32, NaN = nodata) on a height field.

    ``elevation`` is a 2-D array with ``cellsize=(dx, dy)`` in metres, or a georeferenced
    DataArray (rioxarray: its grid, vertical unit and nodata, as a file gives them; the
    result is a DataArray on its grid). ``lonlat`` places the sun (WGS 84 degrees),
    ``elevation_m`` is the height used for refraction and ``convergence`` the grid azimuth
    of true north (degrees; 0 for a grid aligned with the meridians); for a DataArray,
    ``lonlat=None`` takes all three at its centre, as a file does. ``date`` to ``to``
    (``YYYY-MM-DD``, inclusive) every ``every`` (``"10min"``; it must divide a day): the
    result is the mean over the dates. ``quality="exact"`` traces one horizon per step;
    otherwise steps are interpolated between horizons toward ``directions`` azimuths (see
    the module docstring). ``rays=None`` is the analytic disc. Other parameters as in
    :func:`demshade.shade`; ``progress(done, total)`` over tiles x time steps.

    ``irradiance=True`` gives instead the clear-sky direct (beam) irradiation on each
    cell's slope, W h m-2 per day (the mean over the dates): each step's lit fraction times
    its clear-sky DNI (pvlib's Ineichen-Perez model with ``linke_turbidity``, default
    :data:`DEFAULT_LINKE_TURBIDITY`, at ``elevation_m``) times the cosine of the sun's
    incidence on the cell's Horn slope (see the module docstring).
    """
    shading = shading_options(sun_diameter, rays, maxsearch, quality, method, zscale, curvature,
                       tile_size, workers, memory_limit, directions)
    tl = irradiance_options(irradiance, linke_turbidity)
    dates = dates_of(date, to)
    parse_step(every)
    if lonlat is None:
        if not dataarray.is_dataarray(elevation):
            raise UsageError("give lonlat=(longitude, latitude) in degrees: where the sun is "
                             "computed (a georeferenced DataArray gives its centre)")
        lon, lat, elevation_m, convergence = _place_of_dataarray(elevation, cellsize, zscale)
    else:
        try:
            lon, lat = (float(v) for v in lonlat)
        except (TypeError, ValueError):
            raise UsageError(f"lonlat must be (longitude, latitude) in degrees, got "
                             f"{lonlat!r}") from None
    path = SunPath.over(lon, lat, dates, every, elevation_m, convergence, tl)
    inner = _builder(path, shading, quality == "exact", directions, progress)

    def job(zm, cells, stats):
        if not np.isfinite(stats.zmax):
            return dataarray.nan_like(zm)
        plan, compute = inner(zm.shape, cells, stats)
        return dataarray.run_tiles(
            zm, plan.tiles, lambda z, tile: compute(z, tile)[0], plan.workers, None,
            depth=lambda: dataarray.halo_depth(plan, cells, plan.horizons.maxsearch, stats))

    return dataarray.run(elevation, job, dataarray.Meaning(*(IRRADIATION if tl else HOURS)),
                         cellsize=cellsize, zscale=zscale, nodata=nodata)


def _place_of_dataarray(da, cellsize, zscale):
    """:func:`place_of` for a georeferenced DataArray."""
    from .units import resolve_zscale

    raster = dataarray.Raster.of(da, cellsize)
    grid = raster.grid
    if grid.crs is None or not grid.crs:
        raise InputError("the DataArray has no CRS, so the sun cannot be placed over it; "
                         "set one (.rio.write_crs) or give lonlat")
    rows, cols = grid.shape
    x, y = grid.transform * (cols / 2.0, rows / 2.0)
    lon, lat = solar.lonlat_of(grid.crs, x, y)
    factor, _ = resolve_zscale(zscale, raster.units, grid.crs, path="the DataArray")
    zc = float(np.asarray(raster.elevations()[rows // 2, cols // 2])) * factor
    return lon, lat, zc if np.isfinite(zc) else 0.0, solar.grid_convergence(grid.crs, x, y)


def place_of(dem, zscale: float):
    """``(lon, lat, elevation_m, convergence)`` at the DEM's centre, as ``--time`` uses."""
    rows, cols = dem.grid.shape
    if dem.grid.crs is None or not dem.grid.crs:
        raise InputError(f"{dem.path}: the DEM has no CRS, so the sun cannot be placed over "
                         "it; set one (gdal_edit.py -a_srs EPSG:...)")
    x, y = dem.grid.transform * (cols / 2.0, rows / 2.0)
    lon, lat = solar.lonlat_of(dem.grid.crs, x, y)
    zc = dem.read((rows // 2, rows // 2 + 1, cols // 2, cols // 2 + 1), zscale)[0, 0]
    elev = float(zc) if np.isfinite(zc) else 0.0
    return lon, lat, elev, solar.grid_convergence(dem.grid.crs, x, y)


@provenance.api
def sun_hours_file(src, dst, *, date, to=None, every=DEFAULT_EVERY,
                   directions=SUN_DIRECTIONS, quality="default", sun_diameter=0.533, rays=10,
                   maxsearch=None, method=None, band=None, zscale=None, curvature=None,
                   tile_size=None, workers=None, memory_limit=None, creation_options=None,
                   overwrite=False, cog=False, progress=None, on_plan=None,
                   plan_progress=None, irradiance=False, linke_turbidity=None):
    """Hours of direct sun per day over the DEM ``src`` into a float32 GeoTIFF ``dst`` on
    its grid, the sun placed over the DEM's centre (:func:`place_of`; the DEM needs a
    CRS); ``irradiance=True``: the clear-sky direct irradiation on the slope, W h m-2 per
    day, its DNI at the centre cell's elevation. Parameters as :func:`sun_hours` and
    :func:`demshade.shade_file`; returns a ``RunReport`` (``report.sun`` describes the
    path)."""
    shading = shading_options(sun_diameter, rays, maxsearch, quality, method, zscale, curvature,
                       tile_size, workers, memory_limit, directions)
    tl = irradiance_options(irradiance, linke_turbidity)
    dates = dates_of(date, to)
    parse_step(every)
    exact = quality == "exact"

    def build(dem, shape, cells, zs, stats):
        lon, lat, elev, conv = place_of(dem, zs)
        path = SunPath.over(lon, lat, dates, every, elev, conv, tl)
        sh = {**shading, "zscale": zs}
        plan, compute = _builder(path, sh, exact, directions, progress)(shape, cells, stats)
        report = report_of(plan, cells, _what(path, exact, directions, plan, compute, sh, zs),
                           [path.note])
        report.sun = path.note
        return plan.tiles, compute, report

    what, units = IRRADIATION if tl else HOURS
    tags = {"DEMSHADE_PRODUCT": what,
            "DEMSHADE_DATES": f"{dates[0]}..{dates[-1]}", "DEMSHADE_EVERY": str(every),
            "DEMSHADE_QUALITY": "exact" if exact else f"{directions} directions"}
    return run_file(src, dst, build, 1, band=band, zscale=zscale,
                    creation_options=creation_options, overwrite=overwrite, cog=cog,
                    descriptions=[what], tags=tags, units=units,
                    on_plan=on_plan, plan_progress=plan_progress)
