"""The sun's position from date, time and place (NREL SPA via pvlib).

pvlib's ``nrel_numpy`` solar position is the NREL Solar Position Algorithm
(Reda & Andreas 2004, uncertainty +-0.0003 deg), with atmospheric
refraction from the site's pressure and temperature. I chose it over
astral (NOAA formulas, about 0.01 deg and no refraction model to speak of)
because the shadows of a low sun are where users look, and refraction is
half a degree at the horizon.

The SPA runs from pvlib's own module ``pvlib/spa.py`` (numpy only), exactly as
``pvlib.solarposition.get_solarposition(method="nrel_numpy")`` calls it (the same
arguments: pressure in hPa, refraction 0.5667 deg at the horizon, pvlib's default
``delta_t`` of 67.0 s; tested bit for bit against it), but loaded on its own
(:func:`pvlib_spa`): importing the ``pvlib`` package runs its ``__init__``, which imports
all of pvlib with pandas and SciPy, about 0.9 s of every ``--time``, ``sunhours`` and
``animate --date`` run.

Azimuths from the solar position algorithm are from *true* north; demshade's
azimuths are from *grid* north. :func:`grid_convergence` gives the angle
between them at a point of the raster, so that a sun from ``--time`` lights
a projected DEM from the right direction.
"""

from __future__ import annotations

import datetime as dt
import importlib.util
import math
import os
import threading
from pathlib import Path

from .errors import InputError, UsageError

#: Standard temperature (deg C) for refraction when none is given.
STANDARD_TEMPERATURE = 12.0
#: pvlib's ``spa_python`` defaults: TT - UT1 (s) and the refraction at sunrise (deg).
DELTA_T = 67.0
ATMOS_REFRACT = 0.5667

_SPA: list = []
_SPA_LOCK = threading.Lock()


def pvlib_spa():
    """pvlib's NREL SPA module (``pvlib/spa.py``, numpy only), loaded without the ``pvlib``
    package's ``__init__`` (see the module docstring); its numpy code path, as
    ``method="nrel_numpy"`` runs it, whatever ``PVLIB_USE_NUMBA`` says."""
    with _SPA_LOCK:
        if not _SPA:
            spec = importlib.util.find_spec("pvlib")  # finds, does not import, the package
            if spec is None or not spec.submodule_search_locations:
                raise InputError("pvlib is not installed: pip install pvlib")
            path = Path(next(iter(spec.submodule_search_locations))) / "spa.py"
            mod_spec = importlib.util.spec_from_file_location("demshade._pvlib_spa", path)
            module = importlib.util.module_from_spec(mod_spec)
            saved = os.environ.pop("PVLIB_USE_NUMBA", None)
            try:
                mod_spec.loader.exec_module(module)
            finally:
                if saved is not None:
                    os.environ["PVLIB_USE_NUMBA"] = saved
            _SPA.append(module)
        return _SPA[0]


def _unix_seconds(times):
    """Seconds since 1970-01-01 UTC of aware datetimes, as pvlib computes them (integer
    nanoseconds, divided as float64)."""
    import numpy as np

    epoch = dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
    ns = [((t - epoch) // dt.timedelta(microseconds=1)) * 1000 for t in times]
    return np.array(ns, dtype=np.int64) / np.int64(1_000_000_000)


def _spa(times, lon, lat, elevation_m, pressure_pa, temperature_c, delta_t):
    """(azimuths from true north, apparent altitudes), degrees, float64 arrays."""
    import numpy as np

    if not (-90.0 <= lat <= 90.0 and -360.0 <= lon <= 360.0):
        raise InputError(f"the place ({lon:g}, {lat:g}) is not a longitude and latitude")
    pressure = pressure_at(elevation_m) if pressure_pa is None else pressure_pa
    result = pvlib_spa().solar_position(
        _unix_seconds(times), lat, lon, elevation_m, pressure / 100.0, temperature_c,
        DELTA_T if delta_t is None else delta_t, ATMOS_REFRACT, 4)
    _app_zenith, _zenith, app_elevation, _elevation, azimuth, _eot = result
    return (np.asarray(azimuth, dtype=np.float64) % 360.0,
            np.asarray(app_elevation, dtype=np.float64))


def parse_time(text: str) -> dt.datetime:
    """An ISO 8601 date and time with a UTC offset (``Z`` for UTC), as an aware datetime."""
    s = str(text).strip()
    if s.endswith(("Z", "z")):
        s = s[:-1] + "+00:00"
    try:
        when = dt.datetime.fromisoformat(s)
    except ValueError:
        raise UsageError(f"time {text!r} is not ISO 8601; write e.g. 2026-06-21T08:00:00-05:00 "
                         "or 2026-06-21T13:00:00Z") from None
    if when.tzinfo is None:
        raise UsageError(f"time {text!r} has no UTC offset; add one (e.g. -05:00) or Z for UTC")
    return when


def pressure_at(elevation_m: float) -> float:
    """Standard-atmosphere air pressure (Pa) at ``elevation_m`` metres."""
    return 101325.0 * (1.0 - 2.25577e-5 * max(min(elevation_m, 11000.0), -500.0)) ** 5.25588


def sun_position(when: dt.datetime, lon: float, lat: float, elevation_m: float = 0.0, *,
                 pressure_pa: float | None = None, temperature_c: float = STANDARD_TEMPERATURE,
                 delta_t: float | None = None) -> tuple[float, float]:
    """``(azimuth, altitude)`` of the sun's centre, degrees, seen from a place.

    ``azimuth`` is clockwise from true north; ``altitude`` is the apparent
    (refracted) elevation above the horizon, negative below it. ``pressure_pa``
    defaults to the standard atmosphere at ``elevation_m``; ``delta_t``
    (TT - UT1, seconds) to pvlib's default, :data:`DELTA_T`.
    """
    az, alt = _spa([when.astimezone(dt.timezone.utc)], lon, lat, elevation_m, pressure_pa,
                   temperature_c, delta_t)
    return float(az[0]), float(alt[0])


def lonlat_of(crs, x: float, y: float) -> tuple[float, float]:
    """Longitude and latitude (WGS 84) of the point ``(x, y)`` in ``crs``."""
    from rasterio.warp import transform

    if crs is None or not crs:
        raise InputError("--time needs the DEM's CRS to place the sun; set one "
                         "(gdal_edit.py -a_srs) or give --azimuth and --altitude")
    lon, lat = transform(crs, "EPSG:4326", [x], [y])
    return float(lon[0]), float(lat[0])


def grid_convergence(crs, x: float, y: float) -> float:
    """Grid azimuth of true north at ``(x, y)``, degrees clockwise from grid north.

    Add it to a true azimuth to get the grid azimuth (0 for geographic CRSs).
    """
    from rasterio.warp import transform

    if crs.is_geographic:
        return 0.0
    lon, lat = lonlat_of(crs, x, y)
    d = 1e-4 if lat < 89.0 else -1e-4
    xs, ys = transform("EPSG:4326", crs, [lon, lon], [lat, lat + d])
    ang = math.degrees(math.atan2(xs[1] - xs[0], ys[1] - ys[0]))
    return ang if d > 0 else ang + 180.0


def sun_positions(times, lon: float, lat: float, elevation_m: float = 0.0, *,
                  pressure_pa: float | None = None,
                  temperature_c: float = STANDARD_TEMPERATURE):
    """:func:`sun_position` at many times in one SPA call: ``(azimuths, altitudes)``,
    float64 arrays in degrees (true north; apparent, refracted altitudes)."""
    return _spa([t.astimezone(dt.timezone.utc) for t in times], lon, lat, elevation_m,
                pressure_pa, temperature_c, None)


def day_times(day: dt.date, step: dt.timedelta, lon: float) -> list[dt.datetime]:
    """The midpoints of the time steps of one day at longitude ``lon`` (UTC datetimes).

    The day is the 24 hours centred on local mean solar noon (12:00 UTC minus
    ``lon / 15`` hours), so that no daylight is split between two days anywhere
    on Earth; it is cut into ``24 h / step`` steps (``step`` must divide a day),
    each standing for its whole duration: the midpoint rule.
    """
    whole = dt.timedelta(days=1)
    n = whole / step
    if step <= dt.timedelta(0) or abs(n - round(n)) > 1e-9:
        raise UsageError(f"a time step of {step} does not divide a day into whole steps; "
                         "choose e.g. 5min, 10min, 15min, 20min, 30min or 1h")
    start = dt.datetime.combine(day, dt.time(0), tzinfo=dt.timezone.utc) \
        - dt.timedelta(hours=lon / 15.0)
    return [start + (k + 0.5) * step for k in range(int(round(n)))]
