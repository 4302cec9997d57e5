"""Several lights, the Lambert term, local rays and the sun from date and time."""

import datetime as dt
import math
import subprocess
import sys

import numpy as np
import pytest
import rasterio
from hypothesis import given, settings, strategies as st
from rasterio.transform import from_origin

import demshade
from demshade import horizon_model, solar
from demshade.cli.main import cli

from conftest import rough_terrain, shared, write_tif

Z = rough_terrain(48, 52, seed=4, relief=200.0)
CELL = (30.0, 30.0)


@pytest.mark.parametrize("method", ["reference", "exact", "sweep"])
def test_lights_are_the_weighted_mean_of_single_runs(method):
    lights = [(315.0, 20.0, 2.0), (100.0, 35.0, 1.0), (315.0, 40.0, 0.5)]
    got = demshade.shade(Z, cellsize=CELL, lights=lights, method=method, curvature=False)
    want = sum(w * demshade.shade(Z, cellsize=CELL, azimuth=a, altitude=e, method=method,
                                  curvature=False) for a, e, w in lights) / 3.5
    assert np.allclose(got, want, atol=1e-6)


def test_one_horizon_per_distinct_azimuth(monkeypatch):
    calls = []
    real = horizon_model.HorizonModel.horizon

    def counting(self, z, tile, az, *args):
        calls.append(az)
        return real(self, z, tile, az, *args)

    monkeypatch.setattr(horizon_model.HorizonModel, "horizon", counting)
    demshade.shade(Z, cellsize=CELL, lights=[(315, 10), (315, 30), (315, 60), (200, 20)],
                   tile_size=1024, curvature=False)
    assert sorted(calls) == [200.0, 315.0]


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 359), st.floats(5, 80), st.floats(0.1, 5)), min_size=1,
                max_size=4), st.floats(0.1, 10))
def test_light_weights_are_relative_and_order_free(lights, k):
    a = demshade.shade(Z, cellsize=CELL, lights=lights, curvature=False, method="exact")
    b = demshade.shade(Z, cellsize=CELL, lights=[(x, y, w * k) for x, y, w in lights[::-1]],
                       curvature=False, method="exact")
    assert np.allclose(a, b, atol=1e-6)
    assert np.all((a >= 0) & (a <= 1))


def test_a_light_below_the_horizon_counts_as_dark():
    lit = demshade.shade(Z, cellsize=CELL, lights=[(315, 30)], curvature=False)
    half = demshade.shade(Z, cellsize=CELL, lights=[(315, 30), (90, -10)], curvature=False)
    assert np.allclose(half, lit / 2, atol=1e-6)


def test_bad_lights_are_input_errors():
    for bad in ([], [(1,)], [(1, 2, 3, 4)], [(0, 10, -1)], [(0, 100)], [("a", 2)]):
        with pytest.raises(demshade.InputError):
            demshade.shade(Z, cellsize=CELL, lights=bad)


# -- Lambert --------------------------------------------------------------------------
def test_lambert_on_a_plain_is_the_sine_of_the_altitude():
    flat = np.zeros((20, 20))
    for alt in (5.0, 30.0, 90.0):
        s = demshade.shade(flat, cellsize=CELL, altitude=alt, lambert=True)
        assert np.allclose(s, math.sin(math.radians(alt)), atol=1e-6), alt


def test_lambert_is_absolute_on_a_plane_facing_the_sun():
    # a plane rising to the west at 30 deg faces a sun in the east at 60 deg head on
    cols = np.arange(30)
    z = np.tile((29 - cols) * 30.0 * math.tan(math.radians(30.0)), (30, 1))
    s = demshade.shade(z, cellsize=CELL, azimuth=90, altitude=60, lambert=True, rays=None)
    assert np.allclose(s[5:-5, 5:-5], 1.0, atol=1e-6)
    s = demshade.shade(z, cellsize=CELL, azimuth=90, altitude=30, lambert=True, rays=None)
    assert np.allclose(s[5:-5, 5:-5], math.cos(math.radians(30.0)), atol=1e-6)


def test_lambert_only_darkens_and_is_tiling_independent():
    plain = demshade.shade(Z, cellsize=CELL, azimuth=200, altitude=25)
    lam = demshade.shade(Z, cellsize=CELL, azimuth=200, altitude=25, lambert=True)
    assert np.all(lam <= plain + 1e-7) and (lam < plain - 0.01).any()
    tiled = demshade.shade(Z, cellsize=CELL, azimuth=200, altitude=25, lambert=True,
                           tile_size=16)
    assert np.array_equal(lam, tiled)


# -- local rays (the article's figure 11) ------------------------------------------
def test_local_rays_on_plain_slope_and_wall():
    flat = np.zeros((10, 10))
    assert np.allclose(demshade.shade(flat, cellsize=CELL, method="local", rays=None), 0.5)
    # ground rising toward the sun (east) at angle s: (90 - s) / 180 of the rays escape
    for s in (10.0, 45.0, 80.0):
        z = np.tile(np.arange(10) * 30.0 * math.tan(math.radians(s)), (10, 1))
        got = demshade.shade(z, cellsize=CELL, azimuth=90, method="local", rays=None)
        assert np.allclose(got[:, :-1], (90 - s) / 180, atol=1e-6), s
        counted = demshade.shade(z, cellsize=CELL, azimuth=90, method="local", rays=1000)
        assert np.allclose(counted[:, :-1], (90 - s) / 180, atol=1.5e-3), s
    # the local method ignores the sun's altitude and casts no shadows
    tower = np.zeros((20, 20))
    tower[10, 10] = 500.0
    a = demshade.shade(tower, cellsize=CELL, azimuth=270, altitude=5, method="local")
    assert a[10, 14] == pytest.approx(0.5)


def test_local_takes_no_maxsearch():
    with pytest.raises(demshade.InputError, match="one cell"):
        demshade.shade(Z, cellsize=CELL, method="local", maxsearch=5)


# -- the sun from date, time and place ----------------------------------------------
def test_spa_matches_the_published_example():
    # Reda & Andreas (2004), NREL/TP-560-34302, Table A5.1: 2003-10-17 12:30:30 -07:00,
    # 39.742476 N 105.1786 W, 1830.14 m, 820 mbar, 11 C, delta T 67 s
    when = solar.parse_time("2003-10-17T12:30:30-07:00")
    az, alt = solar.sun_position(when, -105.1786, 39.742476, 1830.14, pressure_pa=82000.0,
                                 temperature_c=11.0, delta_t=67.0)
    assert abs(az - 194.340241) <= 0.01 / 100
    assert abs((90.0 - alt) - 50.111622) <= 0.01 / 100


@pytest.mark.parametrize("seed", range(4))
def test_spa_is_pvlibs_get_solarposition_bit_for_bit(seed):
    """solar runs pvlib's SPA module on its own (without importing the pvlib package):
    the same numbers as ``get_solarposition(method="nrel_numpy")``, to the bit."""
    import datetime as dt

    import pandas as pd
    from pvlib import solarposition

    rng = np.random.default_rng(seed)
    lat, lon = rng.uniform(-89.9, 89.9), rng.uniform(-180, 180)
    elev, temp = rng.uniform(-400, 5000), rng.uniform(-30, 40)
    start = dt.datetime(1950, 1, 1, tzinfo=dt.timezone.utc)
    times = [start + dt.timedelta(seconds=float(s)) for s in rng.uniform(0, 4.7e9, 50)]
    times += [t.replace(microsecond=int(rng.integers(0, 10**6))) for t in times[:10]]
    tz = dt.timezone(dt.timedelta(hours=int(rng.integers(-11, 13))))
    az, alt = solar.sun_positions([t.astimezone(tz) for t in times], lon, lat, elev,
                                  temperature_c=temp)
    pos = solarposition.get_solarposition(pd.DatetimeIndex(times), lat, lon, altitude=elev,
                                          pressure=solar.pressure_at(elev), temperature=temp,
                                          method="nrel_numpy")
    np.testing.assert_array_equal(az, np.asarray(pos["azimuth"]) % 360.0)
    np.testing.assert_array_equal(alt, np.asarray(pos["apparent_elevation"]))
    one = solar.sun_position(times[3], lon, lat, elev, temperature_c=temp, pressure_pa=90000.0,
                             delta_t=61.5)
    pos = solarposition.get_solarposition(pd.DatetimeIndex(times[3:4]), lat, lon, altitude=elev,
                                          pressure=90000.0, temperature=temp, delta_t=61.5,
                                          method="nrel_numpy")
    assert one == (float(pos["azimuth"].iloc[0]) % 360.0, float(pos["apparent_elevation"].iloc[0]))


def test_the_sun_loads_neither_pandas_nor_the_pvlib_package():
    code = ("import sys\nfrom demshade import solar\n"
            "print(solar.sun_position(solar.parse_time('2026-06-21T10:00:00Z'), 10.0, 50.0))\n"
            "print(sorted(m for m in ('pvlib', 'pandas', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


def test_time_zones_and_noon():
    a = solar.sun_position(solar.parse_time("2026-06-21T12:00:00+02:00"), 10.0, 50.0)
    b = solar.sun_position(solar.parse_time("2026-06-21T10:00:00Z"), 10.0, 50.0)
    assert a == b
    # at solar noon (12:04 UTC at 1 W plus 7.4 min equation of time) the sun is due south
    # in the north and due north in the south
    north = solar.sun_position(solar.parse_time("2026-03-20T12:11:30Z"), -1.0, 40.0)
    south = solar.sun_position(solar.parse_time("2026-03-20T12:11:30Z"), -1.0, -40.0)
    assert abs(north[0] - 180) < 0.5 and (south[0] < 0.5 or south[0] > 359.5)
    # equinox noon: altitude = 90 - latitude (+ refraction, a few hundredths)
    assert abs(north[1] - 50.0) < 0.6


@pytest.mark.parametrize("text", ["2026-06-21T08:00:00", "yesterday", "2026-13-01T00:00Z"])
def test_bad_times_are_input_errors(text):
    with pytest.raises(demshade.InputError):
        solar.parse_time(text)


def test_grid_convergence_turns_true_into_grid_azimuth():
    from rasterio.crs import CRS
    utm = CRS.from_epsg(32612)  # central meridian 111 W
    assert solar.grid_convergence(utm, 500000.0, 4500000.0) == pytest.approx(0.0, abs=1e-6)
    west = solar.grid_convergence(utm, 300000.0, 4500000.0)
    east = solar.grid_convergence(utm, 700000.0, 4500000.0)
    # west of the central meridian true north leans east of grid north, and vice versa;
    # gamma ~ (lon - lon0) sin(lat) ~ 2.3 deg * sin(40.6 deg)
    assert west > 1.0 and east == pytest.approx(-west, rel=0.05)


def test_cli_time_reports_the_sun_and_equals_the_same_azimuth(tmp_path, runner):
    src = shared("jacksboro_srtm3.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "t.tif"), "--time",
                              "2026-06-21T13:00:00Z"])
    assert res.exit_code == 0, res.output
    assert "sun at 2026-06-21T13:00:00+00:00" in res.output
    with rasterio.open(src) as ds:
        c = ds.transform * (ds.width / 2, ds.height / 2)
        zc = float(ds.read(1)[ds.height // 2, ds.width // 2])
    az, alt = solar.sun_position(dt.datetime(2026, 6, 21, 13, tzinfo=dt.timezone.utc), c[0],
                                 c[1], zc)
    same = tmp_path / "a.tif"
    res = runner.invoke(cli, ["shade", src, "-o", str(same), "-a", repr(az), "-e", repr(alt)])
    assert res.exit_code == 0, res.output
    with rasterio.open(tmp_path / "t.tif") as a, rasterio.open(same) as b:
        assert np.array_equal(a.read(1), b.read(1), equal_nan=True)


def test_cli_time_at_night_is_dark(tmp_path, runner):
    src = shared("jacksboro_srtm3.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "n.tif"), "--time",
                              "2026-06-21T03:00:00-05:00"])
    assert res.exit_code == 0, res.output
    assert "below the horizon" in res.output
    with rasterio.open(tmp_path / "n.tif") as ds:
        a = ds.read(1)
    assert np.nanmax(a) == 0.0


def test_cli_time_on_a_projected_dem_uses_grid_north(tmp_path, runner):
    # a DEM far west of its UTM zone's central meridian: grid azimuth = true + convergence
    z = rough_terrain(40, 40, seed=2)
    src = write_tif(tmp_path / "u.tif", z.astype("float32"), crs="EPSG:32612",
                    transform=from_origin(250000.0, 4500000.0, 30.0, 30.0))
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "o.tif"), "--time",
                              "2026-06-21T15:00:00Z"])
    assert res.exit_code == 0, res.output
    line = [x for x in res.output.splitlines() if "sun at" in x][0]
    true = float(line.split("azimuth ")[1].split(" ")[0])
    grid = float(line.split("(true), ")[1].split(" ")[0])
    assert grid - true == pytest.approx(solar.grid_convergence(
        rasterio.crs.CRS.from_epsg(32612), 250600.0, 4499400.0), abs=0.01)
    assert grid - true > 1.0


def test_cli_lights_and_lambert(tmp_path, runner):
    src = shared("storml_elev_nodata.tif")
    out = tmp_path / "m.tif"
    res = runner.invoke(cli, ["shade", src, "-o", str(out), "--light", "315,30",
                              "--light", "200,20,0.5", "--lambert"])
    assert res.exit_code == 0, res.output
    with rasterio.open(src) as ds:
        z = ds.read(1, masked=True).astype(float).filled(np.nan)
        from demshade.grid import Grid, cell_sizes
        cells = cell_sizes(Grid(ds.transform, ds.crs, z.shape, ds.nodata))
    want = demshade.shade(z, cellsize=cells, lights=[(315, 30), (200, 20, 0.5)], lambert=True)
    with rasterio.open(out) as ds:
        assert np.allclose(ds.read(1, masked=True).filled(np.nan), want, equal_nan=True,
                           atol=1e-6)


@pytest.mark.parametrize("args,msg", [
    (["--light", "315,30", "-a", "10"], "cannot be combined"),
    (["--light", "315"], "AZIMUTH,ALTITUDE"),
    (["--light", "315,30", "--time", "2026-06-21T08:00:00Z"], "give one of them"),
    (["--time", "2026-06-21T08:00:00"], "no UTC offset"),
    (["--method", "local", "--maxsearch", "3"], "one cell"),
])
def test_cli_light_errors(tmp_path, runner, args, msg):
    src = shared("storml_elev_nodata.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "o.tif"), *args])
    assert res.exit_code == 2 and msg in res.output, res.output
    assert not (tmp_path / "o.tif").exists()
