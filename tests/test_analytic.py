"""Scenes with answers worked out by hand: towers, plains, cliffs, penumbrae."""

import math

import numpy as np
import pytest

import demshade

METHODS = [("reference", 0.01), ("march", 0.01), ("exact", None), ("sweep", None)]
AZIMUTHS = [0, 45, 90, 135, 180, 225, 270, 315]


def _shadow_cells(s, i0, j0, dx, dy):
    ii, jj = np.nonzero(s < 0.5)
    east = (jj - j0) * dx
    north = -(ii - i0) * dy
    return east, north


@pytest.mark.parametrize("method,step", METHODS)
@pytest.mark.parametrize("cells", [(10.0, 10.0), (10.0, 16.0)])
@pytest.mark.parametrize("alt", [15.0, 30.0, 60.0])
def test_tower_shadow_length_and_direction(method, step, cells, alt):
    dx, dy = cells
    n = 101
    z = np.zeros((n, n))
    i0 = j0 = n // 2
    H = 100.0
    z[i0 - 1:i0 + 2, j0 - 1:j0 + 2] = H  # a 3 x 3 cell tower with a flat top
    L = H / math.tan(math.radians(alt))
    for az in AZIMUTHS:
        s = demshade.shade(z, cellsize=cells, azimuth=az, altitude=alt, sun_diameter=0.0,
                           rays=1, method=method, step=step)
        east, north = _shadow_cells(s, i0, j0, dx, dy)
        assert east.size > 0, (az, alt)
        dist = np.hypot(east, north)
        k = int(np.argmax(dist))
        tol = math.hypot(dx, dy)
        # the shadow tip lies L beyond the top's edge, 0..1 cell from its centre (+-1 cell)
        assert L - tol <= dist[k] <= L + 2 * tol, (az, alt, dist[k], L)
        # the shadow points away from the sun
        bearing = math.degrees(math.atan2(east[k], north[k])) % 360
        anti = (az + 180) % 360
        diff = abs((bearing - anti + 180) % 360 - 180)
        assert diff <= math.degrees(math.atan2(2 * tol, L)) + 1.0, (az, alt, bearing, anti)
        # nothing on the sun's side of the tower is shadowed (beyond one cell)
        sa, ca = math.sin(math.radians(az)), math.cos(math.radians(az))
        toward = east * sa + north * ca
        assert np.all(toward <= 2 * tol), (az, alt)


@pytest.mark.parametrize("method,step", METHODS)
@pytest.mark.parametrize("alt", [0.5, 5.0, 45.0, 89.0, 90.0])
def test_plain_is_fully_lit(method, step, alt):
    z = np.full((20, 30), 123.0)
    for az in (0, 100, 315):
        s = demshade.shade(z, cellsize=(30.0, 30.0), azimuth=az, altitude=alt, rays=10,
                           method=method, step=step)
        assert s.dtype == np.float32
        np.testing.assert_array_equal(s, 1.0)


@pytest.mark.parametrize("method,step", METHODS)
@pytest.mark.parametrize("alt", [10.0, 30.0])
def test_vertical_step_casts_its_length(method, step, alt):
    """A cliff of height H facing away from the sun shades H / tan(alt) of the plain."""
    dx = 5.0
    H = 40.0
    z = np.zeros((5, 120))
    z[:, 80:] = H  # plateau to the east, sun in the east: shadow to the west
    s = demshade.shade(z, cellsize=(dx, dx), azimuth=90, altitude=alt, sun_diameter=0.0,
                       rays=1, method=method, step=step)
    L = H / math.tan(math.radians(alt))
    row = s[2]
    shaded = np.nonzero(row < 0.5)[0]
    # the plateau's edge is at column 80; the shadow ends L metres west of it
    length = (80 - shaded.min()) * dx
    assert abs(length - L) <= dx, (length, L)
    assert np.all(row[80:] == 1.0)


def _penumbra_width(H, alt, diameter, dx=2.0):
    z = np.zeros((3, 1200))
    z[:, 1100:] = H
    s = demshade.shade(z, cellsize=(dx, dx), azimuth=90, altitude=alt,
                       sun_diameter=diameter, rays=64, method="exact")[1]
    soft = np.nonzero((s > 0) & (s < 1))[0]
    return soft.size * dx


def test_penumbra_width_grows_with_distance():
    alt, d = 20.0, 2.0
    widths = [_penumbra_width(H, alt, d) for H in (20.0, 60.0, 120.0)]
    assert widths[0] < widths[1] < widths[2]
    rho = math.radians(d / 2)
    a = math.radians(alt)
    for H, w in zip((20.0, 60.0, 120.0), widths):
        expected = H * (1 / math.tan(a - rho) - 1 / math.tan(a + rho))
        assert abs(w - expected) <= 2 * 2.0 + 0.05 * expected, (H, w, expected)


def test_counted_rays_converge_to_the_analytic_disc():
    z = np.zeros((3, 600))
    z[:, 500:] = 100.0
    kw = dict(cellsize=(2.0, 2.0), azimuth=90, altitude=15, sun_diameter=3.0, method="exact")
    exact = demshade.shade(z, rays=None, **kw)
    errs = [np.abs(demshade.shade(z, rays=n, **kw) - exact).max() for n in (4, 16, 64)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] <= 1.0 / 64 + 1e-6


def test_levels_are_multiples_of_one_over_rays():
    z = np.zeros((3, 300))
    z[:, 250:] = 50.0
    s = demshade.shade(z, cellsize=(2.0, 2.0), azimuth=90, altitude=20, sun_diameter=2.0,
                       rays=7, method="exact")
    np.testing.assert_allclose(s * 7, np.round(s * 7), atol=1e-5)
    assert 0 < np.count_nonzero((s > 0) & (s < 1))
