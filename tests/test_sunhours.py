"""Hours of direct sun (demshade sunhours, demshade.sun_hours): the solar sampling,
analytic scenes (plain, trench, polar day and night), interpolated against exact, and
the command end to end."""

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
from demshade.sun import Sun, disc_fraction_above
from demshade.sunhours import SunPath, dates_of, parse_step

from conftest import SAMPLE, rough_terrain, write_tif
from sun_scenes import LAT, LON, assert_bits, day_steps, path_of, random_tangents, shared_of


def test_sun_positions_are_spa_at_each_time():
    times = solar.day_times(dt.date(2026, 6, 21), dt.timedelta(hours=3), LON)
    az, alt = solar.sun_positions(times, LON, LAT, 1500.0)
    for t, a, e in zip(times, az, alt, strict=True):
        assert (a, e) == solar.sun_position(t, LON, LAT, 1500.0)


def test_day_steps_are_midpoints_centred_on_mean_solar_noon():
    times = solar.day_times(dt.date(2026, 3, 20), dt.timedelta(minutes=10), 30.0)
    assert len(times) == 144
    noon = dt.datetime(2026, 3, 20, 12, tzinfo=dt.timezone.utc) - dt.timedelta(hours=2)
    assert times[0] == noon - dt.timedelta(hours=12) + dt.timedelta(minutes=5)
    assert times[71] + dt.timedelta(minutes=5) == noon
    with pytest.raises(demshade.UsageError):
        parse_step("7min")
    with pytest.raises(demshade.UsageError):
        dates_of("2026-06-21", "2026-06-20")


def spa_day_length(date, lon=LON, lat=LAT):
    """Hours between the sun's centre rising through and setting through apparent altitude 0,
    by bisection on SPA (independent of the stepping)."""
    noon = dt.datetime.combine(dt.date.fromisoformat(date), dt.time(12),
                               tzinfo=dt.timezone.utc) - dt.timedelta(hours=lon / 15.0)

    def alt(h):
        return solar.sun_position(noon + dt.timedelta(hours=h), lon, lat)[1]

    def cross(a, b):
        for _ in range(40):
            m = 0.5 * (a + b)
            a, b = (m, b) if (alt(m) > 0) == (alt(a) > 0) else (a, m)
        return 0.5 * (a + b)

    return cross(0.0, 12.0) - cross(-12.0, 0.0)


@pytest.mark.parametrize("date", ["2026-06-21", "2026-12-21", "2026-03-20"])
def test_plain_gets_the_day_length(date):
    z = np.full((6, 7), 250.0)
    p = path_of(date)
    # the same steps: each lights the plain by its disc's share above altitude 0 ...
    analytic = sum(p.step_hours * float(disc_fraction_above(0.0, e, 0.533)) for e in p.altitudes)
    h = demshade.sun_hours(z, cellsize=(30.0, 30.0), lonlat=(LON, LAT), date=date, rays=None)
    np.testing.assert_allclose(h, analytic, atol=1e-5)
    # ... or by its counted rays above 0
    rays = sum(p.step_hours * float(np.sum(Sun(0.0, e, 0.533).ray_altitudes(10) > 0)) / 10
               for e in p.altitudes)
    h10 = demshade.sun_hours(z, cellsize=(30.0, 30.0), lonlat=(LON, LAT), date=date)
    np.testing.assert_allclose(h10, rays, atol=1e-5)
    # and, stepped finely, the time the sun's centre is up (SPA, found by bisection)
    fine = demshade.sun_hours(z, cellsize=(30.0, 30.0), lonlat=(LON, LAT), date=date,
                              every="2min", rays=None)
    assert abs(float(fine[0, 0]) - spa_day_length(date)) < 1.5 / 60


def trench(depth=10.0, half=2, rows=201, cols=41):
    """A north-south trench, ``2 half + 1`` cells wide and ``depth`` deep, along the whole
    raster (1 m cells); from the floor's centre the rim is ``half + 1`` cells away."""
    z = np.zeros((rows, cols))
    c = cols // 2
    z[:, c - half:c + half + 1] = -depth
    return z, (rows // 2, c)


def trench_hours(path, depth, half, rows, exit_rows):
    """The floor centre's sun hours: each step lit by its disc's share above the wall,
    whose angle toward azimuth ``a`` is ``atan(depth |sin a| / (half + 1))`` (flat Earth),
    or 0 where the path leaves the raster's end before meeting the wall."""
    total = 0.0
    for a, e in zip(path.azimuths, path.altitudes, strict=True):
        s, c = abs(math.sin(math.radians(a))), abs(math.cos(math.radians(a)))
        r = half + 1.0
        g = 0.0
        if s > 0 and (r / s) * c <= exit_rows:
            g = math.degrees(math.atan(depth * s / r))
        total += path.step_hours * float(disc_fraction_above(g, e, 0.533))
    return total


@pytest.mark.parametrize("depth", [3.0, 10.0])
def test_trench_floor_gets_what_its_walls_allow(depth):
    z, (i, j) = trench(depth)
    date = "2026-06-21"
    want = trench_hours(path_of(date), depth, 2, z.shape[0], z.shape[0] // 2)
    kw = dict(cellsize=(1.0, 1.0), lonlat=(LON, LAT), date=date, rays=None, curvature=False)
    exact = demshade.sun_hours(z, quality="exact", **kw)
    assert abs(float(exact[i, j]) - want) < 1e-4
    plain = float(demshade.sun_hours(np.zeros_like(z), quality="exact", **kw)[i, j])
    assert want < plain - 1.0  # the walls take more than an hour
    # interpolated between 48 directions: the walls' angle has a kink at azimuth 180
    # (|sin a|), right where the noon sun shines along the trench
    interp = demshade.sun_hours(z, **kw)
    assert abs(float(interp[i, j]) - want) < 10.0 / 60


def test_polar_day_and_night(tmp_path, runner):
    # a plain at 80 N (geographic grid): the sun never sets on 21 June, never rises on
    # 21 December
    dem = write_tif(tmp_path / "arctic.tif", np.full((8, 9), 40, dtype="int16"),
                    crs="EPSG:4326", transform=from_origin(15.0, 80.004, 0.001, 0.001))
    for date, want in (("2026-06-21", 24.0), ("2026-12-21", 0.0)):
        out = tmp_path / f"{date}.tif"
        r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", date, "-q"])
        assert r.exit_code == 0, r.output
        with rasterio.open(out) as ds:
            assert np.all(ds.read(1) == want)
    p = SunPath.over(15.0, 80.0, dates_of("2026-06-21"), "10min")
    assert p.altitudes.min() > 0  # (the scene is a polar day)


def hills(rows, cols, seed=0, count=25, relief=500.0, width=6.0):
    """Smooth Gaussian hills (cells of 30 m): mountains without cell-scale noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:rows, 0:cols]
    z = np.zeros((rows, cols))
    for _ in range(count):
        r, c, h = rng.uniform(0, rows), rng.uniform(0, cols), rng.uniform(0.2, 1.0) * relief
        z += h * np.exp(-((y - r) ** 2 + (x - c) ** 2) / (2 * (rng.uniform(0.5, 1.5) * width) ** 2))
    return z


def test_interpolated_within_the_documented_bound_of_exact():
    z = hills(50, 60, seed=7)
    kw = dict(cellsize=(30.0, 30.0), lonlat=(LON, LAT), date="2026-06-21", every="15min")
    exact = demshade.sun_hours(z, quality="exact", **kw)
    interp = demshade.sun_hours(z, **kw)
    err = np.abs(interp.astype(float) - exact) * 60  # minutes per day
    assert err.mean() < 5.0
    assert err.max() > 0  # (they are two computations)
    coarse = demshade.sun_hours(z, directions=4, **kw)
    assert (np.abs(coarse.astype(float) - exact) * 60).mean() > err.mean()


@pytest.mark.parametrize("date, engines", [("2026-06-21", {"sweep"}),
                                           ("2026-12-21", {"sweep", "bounded"})])
def test_default_on_rugged_terrain_within_the_bound_of_exact(monkeypatch, date, engines):
    # mountains (1 km of relief over 3.6 km) at 46.6 S: the default's directions
    # whose floor is low take the sweep, the others (only in summer, when the sun stands
    # above 20 deg) the bounded trace; the day stays within 5 min of exact per step
    from demshade import sunhours
    from demshade.horizon_model import HorizonModel
    z = rough_terrain(120, 120, seed=5, relief=1000.0) + 300.0
    kw = dict(cellsize=(30.0, 30.0), lonlat=(-73.5, -46.6), date=date)
    exact = demshade.sun_hours(z, quality="exact", **kw)
    kinds = []
    horizon = HorizonModel.horizon

    def spy(self, *a, **k):
        kinds.append(self.kind)
        return horizon(self, *a, **k)

    monkeypatch.setattr(HorizonModel, "horizon", spy)
    default = demshade.sun_hours(z, **kw)
    assert set(kinds) == engines
    err = np.abs(default.astype(float) - exact) * 60  # minutes per day
    assert 0 < err.mean() < 5.0
    # the sweep's own share of it: against the same interpolation of exact horizons
    monkeypatch.setattr(sunhours, "SWEEP_BELOW", -90.0)
    kinds.clear()
    traced = demshade.sun_hours(z, **kw)
    assert "sweep" not in kinds
    assert 0 < np.mean(np.abs(default.astype(float) - traced)) * 60 < 1.0
    assert np.nanmean(exact) < 0.9 * np.nanmean(demshade.sun_hours(np.zeros_like(z), **kw))
    # a finite reach keeps the exact trace
    kinds.clear()
    demshade.sun_hours(z, maxsearch=200, every="1h", **kw)
    assert kinds and "sweep" not in kinds


def test_tiled_equals_untiled_on_rugged_terrain():
    # the bounded traces stop at their ceilings at places that depend on the tiles: a
    # ceiling must be where the interpolated count no longer depends on the value above it
    z = rough_terrain(300, 310, seed=5, relief=1000.0) + 300.0
    kw = dict(cellsize=(30.0, 30.0), lonlat=(-73.5, -46.6), date="2026-12-21")
    whole = demshade.sun_hours(z, workers=1, **kw)
    tiled = demshade.sun_hours(z, tile_size=128, workers=1, **kw)
    np.testing.assert_array_equal(whole, tiled)


def test_tiles_that_read_one_window_share_the_sweeps_far_fields(monkeypatch):
    """A low sun's halo covers the whole raster: every tile reads the same window, and the
    sweep toward a direction runs once for all of them (within the spare memory), with the
    same bits as each tile sweeping it again."""
    from demshade import horizon_model

    z = rough_terrain(220, 230, seed=7, relief=1500.0) + 300.0
    kw = dict(cellsize=(30.0, 30.0), lonlat=(-73.5, -46.6), date="2026-12-21", every="20min",
              tile_size=64, workers=2)
    calls = []
    real = horizon_model.sweep_horizon

    def counted(*a):
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(horizon_model, "sweep_horizon", counted)
    shared = demshade.sun_hours(z, **kw)
    with_far = len(calls)
    calls.clear()
    monkeypatch.setattr(horizon_model.FarFields, "put", lambda self, key, far: None)
    alone = demshade.sun_hours(z, **kw)
    assert with_far > 0 and len(calls) >= 2 * with_far, (with_far, len(calls))
    np.testing.assert_array_equal(shared, alone)


def test_far_fields_keep_to_their_budget_and_pickle_empty():
    import pickle

    from demshade.horizon_model import FarFields
    from demshade.tiling import Tile

    tile = Tile(0, (0, 10, 0, 10), (0, 20, 0, 20), (0, 10, 0, 10))

    class Model:
        tan_low, near, passes, curv = 0.1, 8, 1, 0.0

    far = FarFields(8 * 400, [(0, 20, 0, 20)])
    a, b = far.key(tile, 10.0, Model), far.key(tile, 20.0, Model)
    far.put(a, np.zeros((20, 20)))
    far.put(b, np.zeros((20, 20)))  # over the budget: not kept
    assert far.get(a) is not None and far.get(b) is None and far.used == 3200
    other = Tile(1, (0, 10, 0, 10), (0, 19, 0, 20), (0, 9, 0, 10))
    assert far.key(other, 10.0, Model) is None  # a window no other tile reads
    again = pickle.loads(pickle.dumps(far))
    assert again.kept == {} and again.budget == far.budget and again.shared == far.shared


def test_mean_over_days_is_the_mean_of_the_days():
    z = rough_terrain(20, 24, seed=2, relief=300.0)
    kw = dict(cellsize=(30.0, 30.0), lonlat=(LON, LAT), every="30min", rays=None)
    both = demshade.sun_hours(z, date="2026-06-20", to="2026-06-21", **kw)
    one = demshade.sun_hours(z, date="2026-06-20", **kw)
    two = demshade.sun_hours(z, date="2026-06-21", **kw)
    np.testing.assert_allclose(both, (one.astype(float) + two) / 2, atol=1e-5)


def test_nodata_stays_nodata():
    z = rough_terrain(20, 24, seed=4, relief=300.0)
    z[5:8, 6:9] = np.nan
    h = demshade.sun_hours(z, cellsize=(30.0, 30.0), lonlat=(LON, LAT), date="2026-06-21",
                           every="1h")
    assert np.all(np.isnan(h[5:8, 6:9]))
    assert np.isfinite(h[~np.isnan(z)]).all() and h[~np.isnan(z)].max() <= 24.0


def test_cli_sunhours_end_to_end(tmp_path, runner):
    z = rough_terrain(30, 40, seed=9, relief=400.0).astype("float32") + 1500
    z[2, 3] = -9999.0
    dem = write_tif(tmp_path / "dem.tif", z, nodata=-9999.0)  # UTM 12N, 30 m
    out = tmp_path / "sun.tif"
    args = ["sunhours", dem, "-o", str(out), "--date", "2026-06-21", "--every", "30min"]
    r = runner.invoke(cli, args + ["--json", "-q"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["options"]["steps"] == 48 and doc["output"] == str(out)
    with rasterio.open(dem) as a, rasterio.open(out) as b:
        assert (b.crs, b.transform, b.shape, b.nodata) == (a.crs, a.transform, a.shape, a.nodata)
        assert b.count == 1 and b.dtypes[0] == "float32"
        assert b.descriptions[0] == "hours of direct sun per day"
        assert b.tags()["DEMSHADE_DATES"] == "2026-06-21..2026-06-21"
        data = b.read(1)
    assert data[2, 3] == -9999.0
    valid = np.delete(data.ravel(), 2 * 40 + 3)
    assert valid.min() >= 0.0 and valid.max() <= 24.0 and valid.max() > 10.0
    # never overwrite without --overwrite
    before = out.read_bytes()
    r = runner.invoke(cli, args)
    assert r.exit_code == 1 and "already exists" in r.output
    assert out.read_bytes() == before
    r = runner.invoke(cli, args + ["--overwrite", "-q", "--every", "1h"])
    assert r.exit_code == 0, r.output
    assert out.read_bytes() != before


@pytest.mark.parametrize("bad", [["--date", "2026-13-01"], ["--date", "21/06/2026"],
                                 ["--date", "2026-06-21", "--to", "2026-06-01"],
                                 ["--date", "2026-06-21", "--every", "7min"],
                                 ["--date", "2026-06-21", "--every", "soon"],
                                 ["--date", "2026-06-21", "--method", "local"]])
def test_cli_bad_values_exit_2_in_one_line(tmp_path, runner, bad):
    dem = write_tif(tmp_path / "dem.tif", np.zeros((5, 5), dtype="float32"))
    out = tmp_path / "x.tif"
    r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), *bad])
    assert r.exit_code == 2, r.output
    errors = [line for line in r.output.splitlines() if line.startswith("Error")]
    assert len(errors) == 1 and "Traceback" not in r.output
    assert not out.exists()


@pytest.mark.parametrize("quality", ["default", "exact"])
def test_tiled_equals_untiled(quality):
    z = hills(40, 45, seed=3)
    kw = dict(cellsize=(30.0, 30.0), lonlat=(LON, LAT), date="2026-06-21", every="30min",
              quality=quality)
    whole = demshade.sun_hours(z, **kw)
    tiled = demshade.sun_hours(z, tile_size=16, workers=2, **kw)
    np.testing.assert_array_equal(whole, tiled)


def test_a_dem_without_crs_is_refused(tmp_path, runner):
    dem = tmp_path / "nocrs.tif"
    with rasterio.open(dem, "w", driver="GTiff", width=5, height=5, count=1, dtype="float32",
                       transform=from_origin(0, 5, 1, 1)) as ds:
        ds.write(np.zeros((1, 5, 5), dtype="float32"))
    out = tmp_path / "s.tif"
    r = runner.invoke(cli, ["sunhours", str(dem), "-o", str(out), "--date", "2026-06-21"])
    assert r.exit_code == 1 and "no CRS" in r.output
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["nocrs.tif"]


def test_dataarray_gives_the_file_answer(tmp_path):
    rioxarray = pytest.importorskip("rioxarray")
    z = hills(30, 36, seed=5).astype("float32") + 900
    z[4, 5] = -9999.0
    dem = write_tif(tmp_path / "dem.tif", z, nodata=-9999.0)  # UTM 12N, 30 m
    out = tmp_path / "sun.tif"
    kw = dict(date="2026-06-21", every="30min")
    demshade.sun_hours_file(dem, str(out), **kw)
    with rasterio.open(out) as ds:
        want = ds.read(1, masked=True).filled(np.nan)
    got = demshade.sun_hours(rioxarray.open_rasterio(dem, masked=True), **kw)
    assert got.squeeze().shape == want.shape and got.attrs["units"] == "hour"
    np.testing.assert_array_equal(np.asarray(got).squeeze(), want)
    # a bare array needs its cell size and its place
    with pytest.raises(demshade.UsageError):
        demshade.sun_hours(z, lonlat=(LON, LAT), **kw)
    with pytest.raises(demshade.UsageError):
        demshade.sun_hours(z, cellsize=(30.0, 30.0), **kw)


@pytest.mark.parametrize("cli_args, kwargs", [
    (["--to", "2026-06-23"], {"to": "2026-06-23"}),
    (["--quality", "exact"], {"quality": "exact"}),
    (["--analytic"], {"rays": None}),
    (["-r", "3"], {"rays": 3}),
    (["--sun-diameter", "0"], {"sun_diameter": 0.0}),
    (["--maxsearch", "2"], {"maxsearch": 2.0}),
    (["-n", "4"], {"directions": 4}),
])
def test_cli_sunhours_options_reach_the_library(tmp_path, runner, cli_args, kwargs):
    """Each option of ``demshade sunhours`` changes the result, as sun_hours_file's keyword
    does (the CLI passes it on, not a default)."""
    from demshade.sunhours import sun_hours_file
    z = rough_terrain(24, 30, seed=5, relief=500.0).astype("float32") + 1500
    dem = write_tif(tmp_path / "dem.tif", z)
    base = {"date": "2026-06-21", "every": "2h", "directions": 8}
    out = tmp_path / "cli.tif"
    r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", "2026-06-21",
                            "--every", "2h", "-n", "8", "-q", *cli_args])
    assert r.exit_code == 0, r.output
    sun_hours_file(dem, tmp_path / "lib.tif", **{**base, **kwargs})
    sun_hours_file(dem, tmp_path / "default.tif", **base)
    with rasterio.open(out) as a, rasterio.open(tmp_path / "lib.tif") as b, \
            rasterio.open(tmp_path / "default.tif") as c:
        got, lib, default = a.read(1), b.read(1), c.read(1)
    np.testing.assert_array_equal(lib, got)
    assert not np.array_equal(default, got)


# -- the ray counts' kernel against the numpy oracle ------------------------------------

def counted_numpy(shared, steps):
    """The oracle of ``SunHours._counted``: numpy, one ``searchsorted`` per ray group
    (rays strictly below the interpolated angle ``a + t (b - a)`` are blocked), summed per
    weight class in order of first use (the code the kernel replaced)."""
    from demshade.sunhours import bracket

    angles, n = shared.angles, shared.n
    shape = next(iter(angles.values())).shape
    buf = np.empty(shape)
    per = {}
    for light, _ in steps:
        w = light.lights[0].weight / light.rays
        for g in light.groups[0]:
            alts = np.sort(np.arctan(g.tan_alt))
            k, t = bracket(g.azimuth, n)
            a = angles[k]
            if t == 0.0:
                h = a
            else:
                np.subtract(angles[(k + 1) % n], a, out=buf)
                buf *= t
                buf += a
                h = buf
            if w not in per:
                per[w] = [0, np.zeros(shape, dtype=np.int64)]
            per[w][0] += alts.size
            per[w][1] += np.searchsorted(alts, h, side="left")
    out = np.zeros(shape)
    for w, (rays, blocked) in per.items():
        out += w * (rays - blocked)
    return out


@pytest.mark.parametrize("date,lat,n,weights,seed", [
    ("2026-06-21", LAT, 48, 1, 0), ("2026-12-21", LAT, 48, 1, 1),
    ("2026-03-20", LAT, 16, 3, 2), ("2026-06-21", 80.0, 48, 2, 3),
    ("2026-12-21", -60.0, 7, 1, 4)])
def test_ray_count_kernel_equals_the_numpy_oracle_on_random_horizons(date, lat, n, weights,
                                                                     seed):
    from demshade.sunhours import SunHours

    steps, n = day_steps(date, lat=lat, n=n, weights=weights)
    assert steps
    tangents = random_tangents(steps, n, (37, 53), seed)
    shared = shared_of(tangents, n)
    want = counted_numpy(shared, steps)
    hours = SunHours([], n, None, None)
    assert_bits(hours._counted(shared, steps), want)
    hours.inner = 3  # bands of rows on threads: the same bits
    assert_bits(hours._counted_rows(shared, steps), want)
    # the scene has cells lit all day, dark all day and partly lit
    full = sum(ls.lights[0].weight / ls.rays * g.tan_alt.size for ls, _ in steps
               for g in ls.groups[0])
    assert want.min() == 0.0 and np.isclose(want.max(), full)
    assert len(np.unique(want)) > 10


def test_ray_count_kernel_on_steps_exactly_on_a_direction_and_equal_floors():
    """t == 0 steps (the sun exactly on a direction: h = a, the neighbour unread, even NaN),
    equal floors on both sides (h = a + t * 0), angles equal to a ray (not blocked)."""
    from demshade.shader import LightSet
    from demshade.sun import Light
    from demshade.sunhours import SunHours

    n = 8
    steps = [(LightSet((Light(Sun(az, alt, 0.533), 1.0 / 6.0),), "exact", 10), None)
             for az, alt in ((45.0, 10.0), (45.0, 20.0), (50.0, 12.0), (89.999, 3.0),
                             (90.0, 30.0), (300.0, 0.1))]
    alts = sorted(float(math.atan(t)) for ls, _ in steps for g in ls.groups[0]
                  for t in g.tan_alt)
    rng = np.random.default_rng(7)
    shape = (20, 30)
    tangents = {}
    for k in (1, 2, 6, 7):
        a = rng.choice([alts[0], alts[3], alts[-1], 0.0, -0.01, 0.3, 1.5], shape)
        tangents[k] = np.tan(a)
    tangents[2][:5] = np.nan  # the neighbour of the t == 0 steps at 90 (read by 50 and 89.999)
    tangents[1][5:8] = np.nan
    tangents[1][8:12] = tangents[2][8:12] = math.tan(alts[2])  # equal floors
    shared = shared_of(tangents, n)
    # both directions of the bracket 45..90 one bit over its lowest ray: that ray is
    # blocked (no "all lit" shortcut), one bit under the highest: it escapes
    low = min(float(math.atan(t)) for ls, _ in steps[:4] for g in ls.groups[0]
              for t in g.tan_alt)
    high = max(float(math.atan(t)) for ls, _ in steps[:4] for g in ls.groups[0]
               for t in g.tan_alt)
    for k in (1, 2):
        shared.angles[k][12:15] = np.nextafter(low, 1.0)
        shared.angles[k][15:18] = np.nextafter(high, -1.0)
        shared.angles[k][18:20] = high
    want = counted_numpy(shared, steps)
    assert_bits(SunHours([], n, None, None)._counted(shared, steps), want)
    assert len(np.unique(want)) > 5


def test_ray_count_kernel_equals_the_oracle_on_real_horizons(tmp_path, monkeypatch):
    """The horizons sun hours traces on a real DEM (the bounded trace's floors and
    ceilings, the sweep's directions): the kernel's counts are the oracle's, and a whole
    sun-hours run through the oracle is the same file, bit for bit (each day's angles held
    at once, as the oracle takes them; the streamed count is the same bits:
    test_streamed_counts_are_the_whole_days_bits)."""
    from demshade import sunhours as sh

    monkeypatch.setattr(sh, "STREAM", False)
    dem = str(SAMPLE / "jacksboro_srtm3.tif")
    seen = []
    orig = sh.SunHours._counted_rows

    def both(self, shared, steps):
        got = orig(self, shared, steps)
        want = counted_numpy(shared, steps)
        seen.append(np.array_equal(got.view(np.uint64), want.view(np.uint64)))
        return want

    results = {}
    for name, fn in (("kernel", orig), ("oracle", both)):
        sh.SunHours._counted_rows = fn
        try:
            demshade.sun_hours_file(dem, tmp_path / f"{name}.tif", date="2026-12-21",
                                    workers=1)
        finally:
            sh.SunHours._counted_rows = orig
        with rasterio.open(tmp_path / f"{name}.tif") as ds:
            results[name] = ds.read(1)
    assert seen and all(seen)
    assert_bits(results["kernel"].astype(np.float64), results["oracle"].astype(np.float64))


# -- several days: each direction traced once, bit for bit the days traced alone --------

RUGGED_PLACE = (-73.5, -46.6)


def built(zm, path, n=48, rays=10, streams=True, **kw):
    """Sun hours' own builder over ``zm`` (metres, 30 m cells) for ``path``: ``(plan,
    SunHours)``; ``kw`` as ``sun_hours`` takes them (default one worker)."""
    from demshade.dataarray import Stats
    from demshade.planning import cellsizes_from_arg
    from demshade.sunhours import _builder, shading_options

    opts = dict(sun_diameter=0.533, rays=rays, maxsearch=None, quality="default",
                method=None, zscale=1.0, curvature=None, tile_size=None, workers=1,
                memory_limit=None)
    opts.update(kw)
    shading = shading_options(**opts, directions=n)
    return _builder(path, shading, False, n, None, streams)(
        zm.shape, cellsizes_from_arg((30.0, 30.0), zm.shape[0]), Stats(zm))


def run_builder(zm, path, n=48, rays=10, **kw):
    """Sun hours over ``zm`` (metres, 30 m cells) for ``path`` through sun hours' own
    builder, tile by tile: the float64 sum before the float32 cast, and the compute."""
    plan, compute = built(zm, path, n, rays, **kw)
    out = np.full(zm.shape, np.nan)
    for tile in plan.tiles:
        a, b, c, d = tile.read
        r0, r1, c0, c1 = tile.core
        out[r0:r1, c0:c1] = compute.hours(zm[a:b, c:d], tile)
    return out, compute


def days_alone(zm, path, **kw):
    """The oracle of a run over several days: each day of ``path`` run alone (its own
    floors, ceilings, choice of trace and traces), its steps weighted as the range weighs
    them (``step_hours / days``: a one-day path of ``step_hours / days``), the days'
    float64 sums added in day order, as the range's run adds them."""
    from demshade.sunhours import SunPath

    total = None
    p = path.per_day
    for d in range(path.days):
        one = SunPath(path.azimuths[d * p:(d + 1) * p], path.altitudes[d * p:(d + 1) * p],
                      path.step_hours / path.days, 1)
        assert one.lights(0.533, 10)[0][0].lights[0].weight == \
            path.lights(0.533, 10)[d][0].lights[0].weight
        hours, _ = run_builder(zm, one, **kw)
        total = hours if total is None else total + hours
    return total


@pytest.fixture
def spy_traces(monkeypatch):
    """Every horizon traced: ``(tile index, azimuth, kind, floor)``."""
    from demshade.horizon_model import HorizonModel

    seen = []
    horizon = HorizonModel.horizon

    def spy(self, z, tile, az, *a, **k):
        seen.append((tile.index, az, self.kind, self.tan_low))
        return horizon(self, z, tile, az, *a, **k)

    monkeypatch.setattr(HorizonModel, "horizon", spy)
    return seen


def rugged_with_holes():
    z = rough_terrain(120, 120, seed=5, relief=1000.0) + 300.0
    z[40:43, 70:74] = np.nan
    return z


@pytest.mark.parametrize("start, days, rays", [("2026-03-15", 10, 10),
                                               ("2026-06-19", 4, None)])
def test_several_days_are_the_days_alone_bit_for_bit(spy_traces, start, days, rays):
    # 10 days across the March equinox at 46.6 S (directions whose floor crosses 20 deg
    # switch between the sweep and the bounded trace), counted rays; 4 days of the
    # analytic disc around the June solstice (the sun's columns through the shade path)
    from demshade.sunhours import SunPath

    zm = rugged_with_holes()
    dates = dates_of(start, str(dt.date.fromisoformat(start) + dt.timedelta(days=days - 1)))
    path = SunPath.over(*RUGGED_PLACE, dates, "30min")
    want = days_alone(zm, path, rays=rays)
    alone = list(spy_traces)
    spy_traces.clear()
    got, compute = run_builder(zm, path, rays=rays)
    assert_bits(got, want)
    # one trace per direction and kind (one tile here), far fewer than day by day
    traced = [(az, kind) for _, az, kind, _ in spy_traces]
    assert len(traced) == len(set(traced))
    assert len(traced) < 0.5 * len(alone)
    assert len(compute.passes) == 1
    keys = {key for dirs, _ in compute.days for key, *_ in dirs.values()}
    assert len(traced) == len(keys)
    if rays is not None:
        # some direction takes the sweep on some days and the bounded trace on others:
        # traced once per kind, each day its own kind (as the days alone)
        kinds = {}
        for az, kind in traced:
            kinds.setdefault(az, set()).add(kind)
        assert any(k == {"sweep", "bounded"} for k in kinds.values())
        assert sorted({(az, kind) for _, az, kind, _ in alone}) == sorted(set(traced))
    # the public function: the same sum, as float32, NaN where nodata
    pub = demshade.sun_hours(zm, cellsize=(30.0, 30.0), lonlat=RUGGED_PLACE, date=dates[0],
                             to=dates[-1], every="30min", rays=rays, workers=1)
    assert_bits(pub.astype(np.float64), want.astype(np.float32).astype(np.float64))
    assert np.isnan(pub[41, 71]) and np.isfinite(pub[:40]).all()


def test_several_days_tiled_grouped_and_threaded_are_the_same_bits(monkeypatch, spy_traces):
    from demshade import sunhours as sh
    from demshade.sunhours import SunPath

    zm = rugged_with_holes()
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-03-17", "2026-03-22"), "30min")
    want, _ = run_builder(zm, path)
    spy_traces.clear()
    tiled, compute = run_builder(zm, path, tile_size=48, workers=2)
    assert len(compute.passes) == 1 and len({t for t, *_ in spy_traces}) > 4
    for t in {t for t, *_ in spy_traces}:
        per_tile = [(az, kind) for i, az, kind, _ in spy_traces if i == t]
        assert len(per_tile) == len(set(per_tile))
    assert_bits(tiled, want)
    # days in passes of two (what a tight --memory-limit does): the same bits
    monkeypatch.setattr(sh, "day_groups",
                        lambda uses, room: [[d for d in range(len(uses))][i:i + 2]
                                            for i in range(0, len(uses), 2)])
    paired, compute = run_builder(zm, path)
    assert len(compute.passes) == 3
    assert_bits(paired, want)


def test_day_groups_hold_what_fits():
    from demshade.sunhours import day_groups

    uses = [{1: 0, 2: 0}, {2: 0, 3: 0}, {3: 0, 4: 0, 5: 0}, {5: 0}, {9: 0}]
    assert day_groups(uses, 100) == [[0, 1, 2, 3, 4]]
    # days 0-1: 3 traces; days 2-3: 3
    assert day_groups(uses, 3) == [[0, 1], [2, 3], [4]]
    assert day_groups(uses, 0) == [[0], [1], [2], [3], [4]]  # a day alone always runs


# -- angles only where they matter ------------------------------------------------------

def test_numpy_arctan_gives_the_same_bits_on_any_subset():
    """Interpolated takes np.arctan of some cells only, and of the floor alone (a one-cell
    array): each element's bits must not depend on which others are computed with it."""
    rng = np.random.default_rng(11)
    x = np.tan(rng.uniform(-1.56, 1.56, 200_003))
    x[::97] = np.nan
    x[5::101] = np.inf
    x[7::103] = 0.0
    x[9::107] = rng.uniform(-1e-300, 1e-300, x[9::107].size)
    full = np.arctan(x)
    for _ in range(100):
        n = int(rng.integers(1, 3000))
        s = int(rng.integers(0, x.size - n))
        assert_bits(np.arctan(x[s:s + n]), full[s:s + n])  # odd lengths and alignments
        step = int(rng.integers(2, 9))
        assert_bits(np.arctan(x[s::step][:n]), full[s::step][:n])  # strided
        m = rng.random(x.size) < rng.random()
        assert_bits(np.arctan(x[m]), full[m])  # a mask's cells
        out = np.empty(n + 1)[1:]  # an unaligned output
        np.arctan(x[s:s + n], out=out)
        assert_bits(out, full[s:s + n])
        out = np.full(x.shape, 7.0)  # only where a mask says (runs of every length)
        np.arctan(x, out=out, where=m)
        assert_bits(out[m], full[m])
        assert np.all(out[~m] == 7.0)
    for i in rng.integers(0, x.size, 300):
        assert_bits(np.arctan(np.full(1, x[i])), full[i:i + 1])


def plain_angles(h, floor, ceiling, out, buffers=None):
    """The angles as computed before: arctan(max(h, floor)) of every cell."""
    np.arctan(h if floor is None else np.maximum(h, floor), out=out)


@pytest.mark.parametrize("date,lat,seed", [("2026-06-21", LAT, 0), ("2026-12-21", -60.0, 1),
                                           ("2026-03-20", LAT, 2)])
def test_angles_where_needed_count_the_same_bits(date, lat, seed):
    """Cells at or under the floor take the floor's one arctan, cells over the ceiling an
    angle over every ray: the angles elsewhere, and every count, are the plain ones."""
    from demshade.sunhours import HIDDEN, Interpolated, SunHours, clamps

    steps, n = day_steps(date, lat=lat)
    lim = clamps([ls for ls, _ in steps], n)
    tangents = random_tangents(steps, n, (41, 59), seed)
    rng = np.random.default_rng(seed)
    floors, ceilings = {}, {}
    for k, t in tangents.items():
        f, c = lim[k]
        t[rng.random(t.shape) < 0.3] = f  # at the floor exactly
        t[rng.random(t.shape) < 0.1] = f * (1 - 1e-3)  # under it (a lower trace floor)
        if math.isfinite(c):
            t[rng.random(t.shape) < 0.05] = c  # at the ceiling exactly: its own angle
            t[rng.random(t.shape) < 0.05] = np.nextafter(c, np.inf)
        floors[k], ceilings[k] = f, c
    assert any(math.isfinite(c) for c in ceilings.values())
    buffers = []
    new = Interpolated(tangents, n, floors, ceilings, buffers)
    old = Interpolated({k: np.maximum(t, floors[k]) for k, t in tangents.items()}, n)
    for k, s in new.slot.items():
        t, f, c = tangents[k], floors[k], ceilings[k]
        low = ~(t > c)
        assert_bits(new.stack[s][low], old.stack[old.slot[k]][low])
        assert np.all(new.stack[s][t > c] == HIDDEN)
        assert np.all(old.stack[old.slot[k]][t > c] < HIDDEN)
    hours = SunHours([], n, None, None)
    assert_bits(hours._counted(new, steps), hours._counted(old, steps))
    assert_bits(hours._counted(new, steps), counted_numpy(new, steps))
    # the buffers are lent to the next day's angles: the same bits again
    again = Interpolated(tangents, n, floors, ceilings, buffers)
    assert again.stack.base is new.stack.base
    assert_bits(hours._counted(again, steps), hours._counted(old, steps))


@pytest.mark.parametrize("rays", [10, None])
def test_angles_where_needed_give_the_plain_hours(monkeypatch, rays):
    from demshade import sunhours as sh
    from demshade.sunhours import SunPath

    zm = rugged_with_holes()
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-06-19", "2026-06-22"), "30min")
    got, _ = run_builder(zm, path, rays=rays)
    monkeypatch.setattr(sh.Interpolated, "_angles", staticmethod(plain_angles))
    want, _ = run_builder(zm, path, rays=rays)
    assert_bits(got, want)


@pytest.mark.parametrize("method, rowwise", [("exact", False), ("exact", True),
                                             ("sweep", False), ("march", False)])
def test_a_lower_floor_then_max_is_the_trace_at_the_floor(method, rowwise):
    """What sharing one trace between days rests on: a trace at a floor f' <= f and a
    ceiling c' >= c, raised to f (at_floor), is the trace at f bit for bit wherever that
    one is at most c (and over c where it is over c): bounded (the proofs), plain
    (rows of different cell sizes), sweep and march, with nodata and curvature."""
    from demshade.horizon_model import HorizonModel
    from demshade.sunhours import at_floor
    from demshade.tiling import Tile

    z = rough_terrain(90, 100, seed=3, relief=900.0) + 200.0
    z[30:33, 40:45] = np.nan
    rows, cols = z.shape
    dx = np.full(rows, 30.0) * (np.linspace(1.0, 1.02, rows) if rowwise else 1.0)
    dy = np.full(rows, 30.0)
    tile = Tile(0, (0, rows, 0, cols), (0, rows, 0, cols), (0, 0, 0, 0))

    def tan(d):
        return math.tan(math.radians(d))

    checked = 0
    for az in (0.0, 37.5, 135.0, 202.5, 290.0):
        base = HorizonModel(dx, dy, cols, float(np.nanmax(z)), method, (az,), 0.0,
                            curv=6.8e-8, passes=1 if method == "sweep" else 2)
        if base.sweep_outside:
            continue
        for lo, hi in ((2.0, 5.0), (10.0, 19.0), (15.0, 30.0), (25.0, 26.0)):
            for c, c2 in ((math.inf, math.inf), (tan(hi + 3), tan(hi + 3)),
                          (tan(hi + 3), tan(hi + 9)), (tan(hi + 3), math.inf)):
                want = base.with_floor(tan(hi)).horizon(z, tile, az, c, [])
                got = at_floor(base.with_floor(tan(lo)).horizon(z, tile, az, c2, []), tan(hi))
                under = ~(want > c)
                assert_bits(got[under], want[under])
                assert np.all(got[~under] > c)
                checked += 1
    assert checked >= 16


def chunked_counts(shared, steps, cuts, irradiance=None):
    """The streamed kernels over one day's brackets cut at ``cuts``: counts added up chunk
    by chunk, then turned into hours (or the irradiation added chunk by chunk)."""
    from demshade.kernels.dispatch import block_sun_rays, irradiate_sun_rays_into, lit_hours
    from demshade.sunhours import bracket_arrays, class_arrays, ray_brackets, sun_vector

    per_step = irradiance is not None
    brackets, classes = ray_brackets(steps, shared.n, per_step)
    weights, rays = class_arrays(classes, per_step)
    rows, cols = shared.stack.shape[1:]
    edges = [0, *cuts, len(brackets)]
    if per_step:
        total = np.zeros((rows, cols))
        suns = np.array([sun_vector(steps[s][0].lights[0].sun) for s in rays]).reshape(-1, 3)
    else:
        total = np.zeros((weights.size, rows, cols), dtype=np.int64)
    for a, b in zip(edges[:-1], edges[1:]):
        args = bracket_arrays(brackets[a:b], shared.slot)
        if per_step:
            irradiate_sun_rays_into(shared.stack, *args, weights, suns, irradiance, 0, rows,
                                    total)
        else:
            block_sun_rays(shared.stack, *args, 0, rows, total)
    if per_step:
        return total
    out = np.empty((rows, cols))
    lit_hours(total, weights, rays, 0, rows, out)
    return out


@pytest.mark.parametrize("date, lat, weights", [("2026-06-21", 46.0, 1),
                                                ("2026-12-21", -46.6, 3),
                                                ("2026-06-21", 78.0, 2)])
def test_streamed_kernels_are_the_one_pass_kernels_bit_for_bit(date, lat, weights):
    """block_sun_rays + lit_hours over a day's brackets in chunks give count_sun_rays'
    hours, and irradiate_sun_rays_into in chunks irradiate_sun_rays' irradiation, bit for
    bit, wherever the chunks are cut (random horizons: at the floor, dark, mixed, NaN)."""
    from demshade.kernels.dispatch import irradiate_sun_rays
    from demshade.sunhours import irradiance_arrays, ray_brackets

    steps, n = day_steps(date, lat=lat, weights=weights)
    shared = shared_of(random_tangents(steps, n, (23, 31), seed=3), n)
    want = shared.stack.shape[1:]
    one = np.empty(want)
    from demshade.kernels.dispatch import count_sun_rays
    from demshade.sunhours import count_arrays

    count_sun_rays(shared.stack, *count_arrays(shared, steps), 0, want[0], one)
    nb = len(ray_brackets(steps, n)[0])
    assert nb > 4
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(3, *want))
    normals /= np.sqrt((normals ** 2).sum(axis=0))
    normals[2] = np.abs(normals[2])
    normals[:, 3, 4] = np.nan
    irr = np.empty(want)
    irradiate_sun_rays(shared.stack, *irradiance_arrays(shared, steps, normals), 0, want[0],
                       irr)
    for cuts in ([], [1], [nb // 2], list(range(1, nb)), [2, 3, nb - 1]):
        assert_bits(chunked_counts(shared, steps, cuts), one)
        assert_bits(chunked_counts(shared, steps, cuts, normals), irr)


@pytest.mark.parametrize("slots", [2, 6])
@pytest.mark.parametrize("dates, place, irradiance", [
    (("2026-12-21", None), (-73.5, -46.6), False),
    (("2026-03-17", "2026-03-20"), (-73.5, -46.6), True),
    (("2026-06-21", None), (15.6, 78.2), False),  # polar day: the brackets go round
])
def test_streamed_counts_are_the_whole_days_bits(monkeypatch, slots, dates, place, irradiance):
    """Sun hours (and the irradiation) with each day's directions streamed through a few
    angle arrays are the hours with every direction's angles held at once, bit for bit,
    tiled and threaded; two slots force chunks of one bracket, and the polar day (whose
    first direction is read again by its last bracket) forces the stack to grow."""
    from demshade import sunhours as sh

    zm = rugged_with_holes()
    path = SunPath.over(*place, dates_of(*dates), "30min", linke_turbidity=3.0
                        if irradiance else None)
    grown, streamed = [], []
    real = sh.SunHours._streamed

    def spy(self, tracer, directions, steps, normals, buffers):
        out = real(self, tracer, directions, steps, normals, buffers)
        streamed.append(1)
        grown.append(buffers[0].shape[0] > slots)
        return out

    monkeypatch.setattr(sh.SunHours, "_streamed", spy)
    monkeypatch.setattr(sh, "STREAM_SLOTS", slots)
    got, compute = run_builder(zm, path, tile_size=48, workers=2)
    assert streamed and len(compute.passes[0][1]) == len(dates_of(*dates))
    if place[1] > 70 and slots == 2:
        assert any(grown)
    monkeypatch.setattr(sh, "STREAM", False)
    want, _ = run_builder(zm, path, tile_size=48, workers=2)
    assert_bits(got, want)


def test_sun_hours_memory_does_not_grow_with_the_directions():
    """The streamed count holds a few angle arrays whatever the number of directions: the
    plan's estimate of a tile is the same for 48 and 96 directions (the analytic disc, which holds
    every direction's horizons, grows with them, as does a caller that holds them all:
    ``animate --date``); only the per-azimuth geometry over the rows does."""
    from demshade.planning import tile_bytes

    zm = rugged_with_holes()
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-12-21"), "10min")
    mb = {}
    for rays, streams in ((10, True), (None, True), (10, False)):
        for n in (48, 96):
            plan, _ = built(zm, path, n, rays, streams, tile_size=64)
            mb[rays, streams, n] = max(tile_bytes(plan, t) for t in plan.tiles)
    assert mb[10, True, 48] == mb[10, True, 96]
    assert mb[None, True, 96] > mb[None, True, 48] > mb[10, True, 48]
    # animate --date's frames hold every direction's horizons of a tile: counted so
    assert mb[10, False, 96] > mb[10, False, 48] > mb[10, True, 48]


def test_traces_ahead_on_the_tiles_threads_are_the_same_bits(monkeypatch, spy_traces):
    """A tile with the run's two workers to itself traces the day's directions two at a
    time, each on one thread, ahead of the counts: the same bits as one thread, every
    direction traced once."""
    import threading

    from demshade.horizon_model import HorizonModel

    zm = rugged_with_holes()
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-12-20", "2026-12-21"), "20min")
    want, _ = run_builder(zm, path, workers=1)
    alone = sorted((az, kind) for _, az, kind, _ in spy_traces)
    spy_traces.clear()
    where = []
    horizon = HorizonModel.horizon

    def spy(self, *a, **k):
        where.append((threading.current_thread().name, self.inner))
        return horizon(self, *a, **k)

    monkeypatch.setattr(HorizonModel, "horizon", spy)
    got, compute = run_builder(zm, path, workers=2)
    assert compute.inner == 2
    assert sorted((az, kind) for _, az, kind, _ in spy_traces) == alone
    assert where and all(name.startswith("demshade_trace") and inner == 1
                         for name, inner in where)
    assert_bits(got, want)


def test_tiles_over_the_whole_raster_drop_workers_before_shrinking():
    """A low sun's halo covers the raster: every tile reads all of it, so smaller tiles
    only read (and sweep) it more often. Over the memory limit, the plan keeps its tiles
    and drops a worker (one trace in flight instead of two) before it shrinks them."""
    zm = rough_terrain(600, 600, seed=2, relief=1500.0) + 300.0
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-12-21"), "20min")

    def plan_at(limit):
        return built(zm, path, workers=2, memory_limit=limit)[0]

    free = plan_at(None)
    assert len(free.tiles) == 1 and free.workers == 2 and free.inner == 2
    tight = plan_at(free.memory_mb - 1.0)
    assert tight.memory_mb <= free.memory_mb - 1.0
    assert (tight.tile_size, len(tight.tiles), tight.workers) == (free.tile_size, 1, 1)


def test_tracer_traces_each_key_once_whatever_the_order_of_takes():
    """Tracer.ahead runs traces on its threads in the order named; a key taken before its
    turn is traced there and then, and never again; a key used twice is kept for its
    second take, then dropped; an error in a trace reaches the take."""
    import threading

    from demshade.sunhours import Tracer

    calls = []
    lock = threading.Lock()

    class Model:
        azimuths = (0.0,)

        def __init__(self, name):
            self.name = name

        def with_inner(self, n):
            return self

        def horizon(self, z, tile, az, ceil, pyramid, far):
            with lock:
                calls.append(self.name)
            if self.name == "bad":
                raise ValueError("no trace")
            return np.full(1, len(self.name), dtype=np.float64)

    class Tile:
        core_in_read = (0, 1, 0, 1)

    traces = {k: (Model(k), math.inf) for k in ("a", "bb", "ccc", "bad")}
    tracer = Tracer(None, Tile(), traces, [], None, ["a", "bb", "bb", "ccc", "bad"], threads=2)
    tracer.ahead(["a", "bb", "ccc"])
    assert tracer.take("ccc")[0] == 3  # before its turn
    assert tracer.take("a")[0] == 1 and tracer.take("bb")[0] == 2
    assert "bb" in tracer.kept  # a second use is to come
    assert tracer.take("bb")[0] == 2 and "bb" not in tracer.kept
    with pytest.raises(ValueError, match="no trace"):
        tracer.ahead(["bad"])
        tracer.take("bad")
    tracer.close()
    assert sorted(calls) == ["a", "bad", "bb", "ccc"]


def test_a_range_keeps_traces_for_later_days_only_in_spare_memory():
    """The plan counts the day being counted (its directions stream); the traces a pass
    keeps for its later days must fit in what the limit leaves: with no room the days
    run one pass each (each traces its own directions), with room in one pass."""
    zm = rough_terrain(600, 600, seed=2, relief=1500.0) + 300.0
    path = SunPath.over(*RUGGED_PLACE, dates_of("2026-12-20", "2026-12-22"), "30min")
    plan, roomy = built(zm, path)
    assert len(roomy.passes) == 1
    # (room for the geometry, 1 MB, and less than a trace)
    _, tight = built(zm, path, memory_limit=plan.memory_mb + 3.0)
    assert [days for _, days in tight.passes] == [[0], [1], [2]]


def test_cli_sunhours_grows_its_tiles_unless_a_tile_size_is_given(tmp_path, runner):
    """The CLI's --tile-size defaults to none: a low winter sun's halo covers the raster,
    and sun hours plan one tile over it (every tile would read the whole raster), as the
    library does; an explicit --tile-size is kept."""
    z = rough_terrain(600, 600, seed=4, relief=1500.0).astype("float32") + 300
    dem = write_tif(tmp_path / "dem.tif", z)  # UTM 12N, about 45 N
    docs = {}
    for extra in ([], ["--tile-size", "512"]):
        out = tmp_path / f"sun{len(extra)}.tif"
        r = runner.invoke(cli, ["sunhours", dem, "-o", str(out), "--date", "2026-12-21",
                                "--every", "30min", "--json", "-q", *extra])
        assert r.exit_code == 0, r.output
        docs[len(extra)] = json.loads(r.stdout.strip().splitlines()[-1])
    assert docs[0]["tiles"] == 1 and docs[0]["tile_size"] > 512
    assert docs[2]["tiles"] == 4 and docs[2]["tile_size"] == 512
    with rasterio.open(tmp_path / "sun0.tif") as a, rasterio.open(tmp_path / "sun2.tif") as b:
        np.testing.assert_array_equal(a.read(), b.read())  # tiled = untiled
