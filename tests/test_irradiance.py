"""Clear-sky direct irradiation on the slope (demshade sunhours --irradiance,
demshade.sun_hours(irradiance=True)): plains and uniform slopes against sums computed here
from pvlib alone, trench floors against their walls' geometry, the kernels against numpy
oracles, nodata, polar night, the file's metadata and the option errors."""

import datetime as dt
import json
import math

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

import demshade
from demshade import solar
from demshade.cli.main import cli
from demshade.sun import disc_fraction_above

from conftest import rough_terrain, write_tif
from sun_scenes import day_steps, random_tangents, shared_of

LON, LAT = -105.6, 46.0


def clear_sky(date, every="10min", lon=LON, lat=LAT, elevation=0.0, tl=3.0):
    """``(hours, azimuth, apparent altitude, DNI)`` of each step of one day, from pvlib's
    own Location (its SPA positions at its standard pressure, Kasten-Young airmass and
    Ineichen-Perez clear sky), at the midpoints of the 24 h centred on mean solar noon."""
    import pandas as pd
    import pvlib

    step = pd.Timedelta(every).to_pytimedelta()
    noon = dt.datetime.combine(dt.date.fromisoformat(date), dt.time(12),
                               tzinfo=dt.timezone.utc) - dt.timedelta(hours=lon / 15.0)
    n = round(dt.timedelta(days=1) / step)
    times = pd.DatetimeIndex([noon - dt.timedelta(hours=12) + (k + 0.5) * step
                              for k in range(n)])
    site = pvlib.location.Location(lat, lon, altitude=elevation)
    pos = site.get_solarposition(times)
    sky = site.get_clearsky(times, model="ineichen", linke_turbidity=tl, solar_position=pos)
    return (step.total_seconds() / 3600.0, np.asarray(pos["azimuth"]),
            np.asarray(pos["apparent_elevation"]), np.asarray(sky["dni"]))


def beam_on(normal, date, **kw):
    """Sum over the steps of DNI x max(0, n . s) x hours on a surface of unit ``normal``
    (east, north, up) that sees the whole sky above its own plane."""
    hours, az, alt, dni = clear_sky(date, **kw)
    a, e = np.radians(az), np.radians(alt)
    s = np.stack([np.cos(e) * np.sin(a), np.cos(e) * np.cos(a), np.sin(e)])
    cos = np.maximum(np.tensordot(normal, s, 1), 0.0)
    return float(np.sum(np.where(alt > 0, dni, 0.0) * cos) * hours)


def api(z, date="2026-03-20", **kw):
    args = dict(cellsize=(30.0, 30.0), lonlat=(LON, LAT), date=date, irradiance=True,
                curvature=False)
    args.update(kw)
    return demshade.sun_hours(z, **args)


@pytest.mark.parametrize("date, kw", [("2026-06-21", {}), ("2026-12-21", {"rays": None}),
                                      ("2026-03-20", {"quality": "exact"}),
                                      ("2026-09-01", {"linke_turbidity": 5.0,
                                                      "every": "20min"})])
def test_plain_gets_the_pvlib_sum_of_dni_times_sin_altitude(date, kw):
    z = np.full((6, 7), 250.0)
    got = api(z, date, **kw)
    want = beam_on((0.0, 0.0, 1.0), date, every=kw.get("every", "10min"),
                   tl=kw.get("linke_turbidity", 3.0))
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=2e-6)
    assert want > 1000.0


def test_more_turbidity_less_beam():
    z = np.zeros((5, 5))
    clean, hazy = (float(api(z, linke_turbidity=tl)[2, 2]) for tl in (2.0, 6.0))
    assert hazy < 0.8 * clean


def slope(aspect, degrees, rows=40, cols=44, d=30.0):
    """A uniform plane facing ``aspect`` (degrees clockwise from north), ``degrees`` steep,
    and its unit normal (east, north, up)."""
    g = math.tan(math.radians(degrees))
    a = math.radians(aspect)
    east = (np.arange(cols) * d)[None, :]
    north = ((rows - 1 - np.arange(rows)) * d)[:, None]  # row 0 is north
    z = 1000.0 - g * (math.sin(a) * east + math.cos(a) * north)
    n = np.array([g * math.sin(a), g * math.cos(a), 1.0]) / math.sqrt(1.0 + g * g)
    return z, n


@pytest.mark.parametrize("quality", ["default", "exact"])
def test_slopes_get_the_analytic_cosine_sum(quality):
    date = "2026-03-20"
    plain = beam_on((0.0, 0.0, 1.0), date)
    got = {}
    for aspect in (180.0, 0.0, 90.0, 250.0):
        z, n = slope(aspect, 30.0)
        out = api(z, date, quality=quality, rays=None)
        want = beam_on(n, date)
        # the plane cuts the disc only near grazing incidence, where the cosine is ~0;
        # the four corners take gdaldem's edge gradient (its columns clamped on the first
        # and last rows), as hillshade and the Lambert term do
        corners = np.zeros(out.shape, dtype=bool)
        corners[::out.shape[0] - 1, ::out.shape[1] - 1] = True
        np.testing.assert_allclose(out[~corners], want, rtol=2e-3)
        got[aspect] = float(np.median(out))
    assert got[180.0] > 1.3 * plain > 1.3 * got[0.0]  # facing the noon sun, facing away
    assert got[0.0] < plain and got[90.0] < got[180.0]


def trench(depth, half=2, rows=201, cols=41, along="ns"):
    z = np.zeros((rows, cols))
    if along == "ns":
        c = cols // 2
        z[:, c - half:c + half + 1] = -depth
        return z, (rows // 2, c)
    r = rows // 2
    z[r - half:r + half + 1, :] = -depth
    return z, (r, cols // 2)


def test_trench_floor_gets_the_beam_its_walls_let_through():
    """A north-south trench, 1 m cells: from the floor's centre the walls stand at
    ``atan(depth |sin a| / (half + 1))`` toward azimuth ``a`` (as in test_sunhours'), so
    the floor gets sum DNI x sin(altitude) x disc fraction above the wall x hours."""
    depth, half, date = 10.0, 2, "2026-06-21"
    z, (i, j) = trench(depth, half)
    hours, az, alt, dni = clear_sky(date)
    want = 0.0
    for a, e, b in zip(az, alt, dni, strict=True):
        s, c = abs(math.sin(math.radians(a))), abs(math.cos(math.radians(a)))
        wall = 0.0
        if s > 0 and ((half + 1.0) / s) * c <= z.shape[0] // 2:
            wall = math.degrees(math.atan(depth * s / (half + 1.0)))
        if e > 0:
            want += hours * b * math.sin(math.radians(e)) * float(
                disc_fraction_above(wall, e, 0.533))
    kw = dict(cellsize=(1.0, 1.0), rays=None, quality="exact", date=date)
    got = float(api(z, **kw)[i, j])
    assert abs(got - want) < 2e-4 * want
    assert got < 0.5 * beam_on((0.0, 0.0, 1.0), date)  # the walls take over half


def test_a_shaded_trench_floor_gets_no_beam():
    # an east-west trench 20 m deep and 5 m wide at 46 N in December: the noon sun (about
    # 20.5 deg) never reaches its floor; cells without sun hours get no irradiation
    z, (i, j) = trench(20.0, 2, rows=61, cols=81, along="ew")
    kw = dict(cellsize=(1.0, 1.0), lonlat=(LON, LAT), date="2026-12-21", curvature=False)
    for quality in ("default", "exact"):
        hours = demshade.sun_hours(z, quality=quality, **kw)
        beam = demshade.sun_hours(z, quality=quality, irradiance=True, **kw)
        assert hours[i, j] == 0.0 and beam[i, j] == 0.0
        assert np.all(beam[hours == 0.0] == 0.0)
        # lit flat cells get beam (the rims' Horn slopes lean into the trench: some face
        # away from the sun)
        flat = np.abs(np.arange(61) - i)[:, None] > 3
        assert np.all(beam[flat & (hours > 0.0)] > 0.0) and (flat & (hours > 0.0)).sum() > 3000
        assert (hours == 0.0).sum() >= 3 * 81 and beam[0, 0] > 1000.0


def test_nodata_stays_nodata():
    z = rough_terrain(20, 24, seed=4, relief=300.0)
    z[5:8, 6:9] = np.nan
    out = api(z, "2026-06-21", every="1h")
    assert np.all(np.isnan(out[5:8, 6:9]))
    valid = out[~np.isnan(z)]
    assert np.isfinite(valid).all() and valid.min() >= 0.0 and valid.max() > 3000.0


def test_tiled_threaded_and_several_days():
    z = rough_terrain(50, 56, seed=7, relief=600.0)
    kw = dict(every="30min")
    whole = api(z, "2026-06-21", workers=1, **kw)
    tiled = api(z, "2026-06-21", tile_size=16, workers=2, **kw)
    np.testing.assert_array_equal(whole, tiled)
    # the mean over two days is the mean of the days
    both = api(z, "2026-06-20", to="2026-06-21", **kw)
    one = api(z, "2026-06-20", **kw)
    np.testing.assert_allclose(both, (one.astype(float) + whole) / 2, rtol=1e-5)
    # interpolated horizons and exact ones give nearly the same beam on rugged ground
    exact = api(z, "2026-06-21", quality="exact", **kw)
    assert np.mean(np.abs(exact.astype(float) - whole)) < 0.01 * np.mean(exact)


def test_surface_normals_give_the_hillshade_cosine():
    from demshade.kernels.dispatch import hillshade, surface_normals
    from demshade.sun import Sun
    from demshade.sunhours import incidence

    z = rough_terrain(23, 29, seed=3, relief=2000.0)
    z[4, 5] = np.nan
    dx, dy = np.full(23, 20.0), np.full(23, 31.0)
    n = np.empty((3, 23, 29))
    surface_normals(z, dx, dy, 0, 0, 23, 0, 29, n)
    np.testing.assert_allclose(np.sum(n * n, axis=0)[~np.isnan(z)], 1.0, rtol=1e-12)
    assert np.isnan(n[:, 4, 5]).all() and np.isfinite(n[:, ~np.isnan(z)]).all()
    for az, alt in ((135.0, 30.0), (290.0, 8.0), (0.0, 60.0)):
        want = np.empty((23, 29))
        hillshade(z, dx, dy, 0, 0, 23, 0, 29, az, alt, 0, 0, True, False, want)
        got = incidence(n, Sun(az, alt, 0.533))
        np.testing.assert_allclose(got, want, atol=1e-12)
        assert (want == 0).any() and (want > 0.5).any()  # (slopes facing away, and toward)


@pytest.mark.parametrize("date, seed", [("2026-06-21", 0), ("2026-12-21", 1)])
def test_irradiance_kernel_equals_the_numpy_oracle(date, seed):
    """Each step's lit rays (numpy's searchsorted against the interpolated angle) x its
    weight per ray x max(0, n . s) on random horizons and random normals."""
    from demshade.sunhours import SunHours, bracket, sun_vector

    steps, n = day_steps(date)
    shape = (31, 43)
    shared = shared_of(random_tangents(steps, n, shape, seed), n)
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(3, *shape))
    normals[2] = np.abs(normals[2]) + 0.2
    normals /= np.sqrt(np.sum(normals ** 2, axis=0))
    normals[:, 3, 4] = np.nan
    want = np.zeros(shape)
    for light, _ in steps:
        s = sun_vector(light.lights[0].sun)
        cos = np.maximum(np.tensordot(s, normals, 1), 0.0)
        w = light.lights[0].weight * 987.0 / light.rays  # (any DNI)
        for g in light.groups[0]:
            alts = np.sort(np.arctan(g.tan_alt))
            k, t = bracket(g.azimuth, n)
            a = shared.angles[k]
            h = a if t == 0.0 else a + t * (shared.angles[(k + 1) % n] - a)
            lit = alts.size - np.searchsorted(alts, h, side="left")
            want += w * cos * lit
    from demshade.shader import LightSet
    from demshade.sun import Light

    weighted = [(LightSet((Light(ls.lights[0].sun, ls.lights[0].weight * 987.0),), "exact",
                          ls.rays), None) for ls, _ in steps]
    hours = SunHours([], n, None, None)
    got = hours._irradiated_rows(shared, weighted, normals)
    want[3, 4] = 0.0  # (nodata: the caller masks it)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    hours.inner = 3  # bands of rows on threads: the same bits
    np.testing.assert_array_equal(hours._irradiated_rows(shared, weighted, normals), got)
    assert got.max() > 0 and (got == 0).sum() > 10 and len(np.unique(got)) > 100


def test_polar_night_and_day(tmp_path, runner):
    dem = write_tif(tmp_path / "arctic.tif", np.full((8, 9), 40, dtype="int16"),
                    crs="EPSG:4326", transform=from_origin(15.0, 80.004, 0.001, 0.001))
    for date in ("2026-12-21", "2026-06-21"):
        out = tmp_path / f"{date}.tif"
        r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", date,
                                "--irradiance", "-q"])
        assert r.exit_code == 0, r.output
        with rasterio.open(out) as ds:
            data = ds.read(1)
        if date == "2026-12-21":
            assert np.all(data == 0.0)
        else:  # the midnight sun: every step lights the plain
            want = beam_on((0.0, 0.0, 1.0), date, lon=15.0045, lat=80.0, elevation=40.0)
            np.testing.assert_allclose(data, want, rtol=1e-5)


def test_cli_irradiance_file(tmp_path, runner):
    # a plain at 1500 m on a geographic grid: the DNI is the centre elevation's
    z = np.full((10, 12), 1500, dtype="int16")
    z[1, 2] = -32768
    dem = write_tif(tmp_path / "dem.tif", z, crs="EPSG:4326", nodata=-32768,
                    transform=from_origin(-105.6, 46.0, 0.001, 0.001))
    out = tmp_path / "beam.tif"
    r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", "2026-06-21",
                            "--irradiance", "--linke-turbidity", "2.5", "--json", "-q"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["options"]["linke_turbidity"] == 2.5
    want = beam_on((0.0, 0.0, 1.0), "2026-06-21", lon=-105.594, lat=45.995,
                   elevation=1500.0, tl=2.5)
    what = "clear-sky direct (beam) irradiation on the slope, W h m-2 per day"
    with rasterio.open(out) as ds:
        data = ds.read(1)
        assert ds.descriptions[0] == what
        assert ds.units[0] == "W h m-2 day-1" and ds.nodata == -32768
        tags = ds.tags()
    assert data[1, 2] == -32768
    np.testing.assert_allclose(np.delete(data.ravel(), 14), want, rtol=2e-5)
    assert tags["DEMSHADE_PRODUCT"] == what and tags["DEMSHADE_LINKE_TURBIDITY"] == "2.5"
    prov = json.loads(tags["DEMSHADE_PROVENANCE"])
    assert prov["product"] == what and "ineichen" in prov["irradiance"]
    assert prov["linke_turbidity"] == 2.5 and prov["dni_elevation_m"] == 1500.0
    assert "Kasten-Young" in prov["airmass"] and prov["pvlib"]
    # sun hours keep their own meaning and no irradiance parameters
    hours = tmp_path / "hours.tif"
    r = runner.invoke(cli, ["sunhours", dem, "-o", str(hours), "--date", "2026-06-21", "-q"])
    assert r.exit_code == 0, r.output
    with rasterio.open(hours) as ds:
        assert ds.descriptions[0] == "hours of direct sun per day" and ds.units[0] == "hour"
        assert "linke_turbidity" not in json.loads(ds.tags()["DEMSHADE_PROVENANCE"])


@pytest.mark.parametrize("bad", [["--irradiance", "--linke-turbidity", "-1"],
                                 ["--irradiance", "--linke-turbidity", "0.5"],
                                 ["--irradiance", "--linke-turbidity", "nan"],
                                 ["--irradiance", "--linke-turbidity", "11"],
                                 ["--linke-turbidity", "3"]])
def test_cli_bad_values_exit_2_in_one_line(tmp_path, runner, bad):
    dem = write_tif(tmp_path / "dem.tif", np.zeros((5, 5), dtype="float32"))
    out = tmp_path / "x.tif"
    r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", "2026-06-21", *bad])
    assert r.exit_code == 2, r.output
    errors = [line for line in r.output.splitlines() if line.startswith("Error")]
    assert len(errors) == 1 and "Traceback" not in r.output and "turbidity" in errors[0]
    assert not out.exists()


def test_api_bad_values():
    z = np.zeros((4, 4))
    for kw in ({"linke_turbidity": -2.0}, {"linke_turbidity": "thick"}):
        with pytest.raises(demshade.UsageError, match="turbidity"):
            api(z, **kw)
    with pytest.raises(demshade.UsageError, match="--irradiance"):
        demshade.sun_hours(z, cellsize=(1, 1), lonlat=(LON, LAT), date="2026-06-21",
                           linke_turbidity=3.0)


def test_sun_path_dni_is_the_solar_codes_positions():
    from demshade.sunhours import SunPath, clear_sky_dni, dates_of

    p = SunPath.over(LON, LAT, dates_of("2026-06-21"), "1h", 800.0, 0.0, 3.0)
    times = solar.day_times(dt.date(2026, 6, 21), dt.timedelta(hours=1), LON)
    _, alt = solar.sun_positions(times, LON, LAT, 800.0)
    np.testing.assert_array_equal(p.dni, clear_sky_dni(times, alt, 800.0, 3.0))
    assert np.all(p.dni[alt <= 0] == 0.0) and np.all(p.dni[alt > 5] > 300.0)
    # the steps' weights carry their DNI; steps without beam are left out
    lit = p.lit_steps(0.533, 10)[0]
    assert [k for k, _ in lit] == [k for k in range(24) if p.dni[k] > 0]
    for k, ls in lit:
        assert ls.lights[0].weight == 1.0 * p.dni[k]


def test_dataarray_gives_the_file_answer(tmp_path):
    rioxarray = pytest.importorskip("rioxarray")
    z = rough_terrain(30, 36, seed=5, relief=400.0).astype("float32") + 900
    z[4, 5] = -9999.0
    dem = write_tif(tmp_path / "dem.tif", z, nodata=-9999.0)  # UTM 12N, 30 m
    out = tmp_path / "beam.tif"
    kw = dict(date="2026-06-21", every="30min", irradiance=True, linke_turbidity=4.0)
    demshade.sun_hours_file(dem, str(out), **kw)
    with rasterio.open(out) as ds:
        want = ds.read(1, masked=True).filled(np.nan)
    got = demshade.sun_hours(rioxarray.open_rasterio(dem, masked=True), **kw)
    assert got.attrs["units"] == "W h m-2 day-1" and "irradiation" in got.attrs["long_name"]
    np.testing.assert_array_equal(np.asarray(got).squeeze(), want)
    assert np.nanmax(want) > 5000.0 and np.isnan(want[4, 5])
