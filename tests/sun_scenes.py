"""Sun-hours test scenes shared by the sun-hours and irradiance tests: the arrays' place, a
day's sun path and lit steps, random horizon tangents, and a bit-for-bit assertion."""

import math

import numpy as np

from demshade.sunhours import SunPath, dates_of

LON, LAT = -105.6, 46.0  # the arrays' place (a mid-latitude site; noon sun below 75 deg)


def path_of(date, every="10min", lon=LON, lat=LAT):
    return SunPath.over(lon, lat, dates_of(date), every)


def day_steps(date, lat=LAT, rays=10, n=48, weights=1):
    """One day's lit steps as SunHours counts them: ``(LightSet, None)`` pairs (``weights``
    > 1 spreads the steps over that many weights per ray, interleaved)."""
    from demshade.shader import LightSet
    from demshade.sun import Light

    path = path_of(date, lat=lat)
    day = path.lights(0.533, rays)[0]
    out = []
    for i, ls in enumerate(day):
        if weights > 1:
            light = ls.lights[0]
            ls = LightSet((Light(light.sun, light.weight * (1 + i % weights)),), "exact", rays)
        out.append((ls, None))
    return out, n


def shared_of(tangents, n):
    from demshade.sunhours import Interpolated

    return Interpolated(tangents, n)


def assert_bits(got, want):
    assert got.shape == want.shape
    np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))


def random_tangents(steps, n, shape, seed):
    """Horizon tangents of every direction the steps use: per cell, all directions at one
    floor under every ray (lit all day: the equal-floor shortcut), all over every ray
    (dark), or random angles around the suns' altitudes with some cells at the floor, some
    far over every ray and some NaN in one direction."""
    from demshade.sunhours import bracket

    rng = np.random.default_rng(seed)
    used = set()
    for ls, _ in steps:
        for g in ls.groups[0]:
            k, t = bracket(g.azimuth, n)
            used |= {k, (k + 1) % n} if t > 0 else {k}
    low = min(float(np.min(g.tan_alt)) for ls, _ in steps for g in ls.groups[0])
    floor = math.tan(math.atan(low) - 0.01)
    regime = rng.random(shape)
    out = {}
    for k in sorted(used):
        t = np.tan(rng.uniform(-0.05, 1.2, shape))
        t[rng.random(shape) < 0.3] = floor
        t[rng.random(shape) < 0.05] = 50.0
        t[rng.random(shape) < 0.01] = np.nan
        t[regime < 0.3] = floor
        t[(regime >= 0.3) & (regime < 0.4)] = 50.0
        out[k] = t
    return out
