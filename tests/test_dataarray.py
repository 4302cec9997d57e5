"""xarray DataArrays (rioxarray) and Dask arrays through demshade.shade, hillshade and sky_view.

A DataArray read with ``rioxarray.open_rasterio(path, masked=True)`` must shade to exactly what
the CLI writes for the same file (values bit for bit, nodata, CRS, transform), on geographic,
projected, nodata, south-up and feet DEMs; a Dask-backed one lazily, through map_overlap with
chunks unlike the planner's tiles, to the same bits.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
import rasterio
from affine import Affine

import demshade
from demshade.cli.main import cli
from demshade.errors import InputError, UsageError
from demshade.grid import Grid, cell_sizes

from conftest import SAMPLE, rough_terrain, south_up, write_tif

xr = pytest.importorskip("xarray")
rioxarray = pytest.importorskip("rioxarray")
da = pytest.importorskip("dask.array")

JACKSBORO = str(SAMPLE / "jacksboro_srtm3.tif")  # geographic (EPSG:4326), no nodata
RMNP = str(SAMPLE / "rmnp_dem.tif")  # projected (UTM)
STORML = str(SAMPLE / "storml_elev_nodata.tif")  # projected, with nodata
LOW_SUN = ["-a", "300", "-e", "12"]
LOW_SUN_KW = {"azimuth": 300.0, "altitude": 12.0}


def feet(src, dst):
    """``src`` in feet (float32 elevations / 0.3048, band unit "ft")."""
    with rasterio.open(src) as ds:
        z, prof = ds.read(1, masked=True), ds.profile
    prof.update(dtype="float32", nodata=-9999.0)
    with rasterio.open(dst, "w", **prof) as out:
        out.write((z.astype(np.float64) / 0.3048).filled(-9999.0).astype(np.float32), 1)
        out.set_band_unit(1, "ft")
    return str(dst)


def read_file(path):
    with rasterio.open(path) as ds:
        return ds.read(1), ds.nodata, ds.crs, ds.transform


def assert_same_raster(got_path, want_path):
    """Two GeoTIFFs hold the same bits: values (NaN where NaN), nodata, CRS, transform."""
    g, gnd, gcrs, gt = read_file(got_path)
    w, wnd, wcrs, wt = read_file(want_path)
    assert g.dtype == w.dtype and g.shape == w.shape
    assert (gnd is None) == (wnd is None)
    if wnd is not None:
        assert (math.isnan(gnd) and math.isnan(wnd)) or gnd == wnd
    assert gcrs == wcrs and gt == wt
    gn, wn = np.isnan(g), np.isnan(w)
    np.testing.assert_array_equal(gn, wn)
    np.testing.assert_array_equal(g[~gn].view(np.uint32), w[~wn].view(np.uint32))


def cli_run(runner, args):
    res = runner.invoke(cli, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("dems")
    return {"geographic": JACKSBORO, "projected": RMNP, "nodata": STORML,
            "south-up": south_up(JACKSBORO, d / "south_up.tif"),
            "south-up nodata": south_up(STORML, d / "south_up_nodata.tif"),
            "feet": feet(RMNP, d / "feet.tif")}


@pytest.mark.parametrize("kind", ["geographic", "projected", "nodata", "south-up",
                                  "south-up nodata", "feet"])
def test_dataarray_equals_the_cli_bit_for_bit(runner, tmp_path, inputs, kind):
    src = inputs[kind]
    want = tmp_path / "cli.tif"
    cli_run(runner, ["shade", src, "-o", want, "-q", *LOW_SUN])
    arr = rioxarray.open_rasterio(src, masked=True)
    with pytest.warns(demshade.DemshadeWarning) if kind == "feet" else _no_warning():
        got = demshade.shade(arr, **LOW_SUN_KW)
    assert isinstance(got, xr.DataArray)
    assert got.dims == arr.dims and got.shape == arr.shape
    for name in arr.coords:
        if name != "spatial_ref":
            np.testing.assert_array_equal(got[name].values, arr[name].values)
    assert got.rio.crs == arr.rio.crs
    assert got.attrs["long_name"].startswith("fraction of the sun's disc")
    assert got.attrs["units"] == "fraction"
    got.rio.to_raster(tmp_path / "xr.tif", recalc_transform=False)
    assert_same_raster(tmp_path / "xr.tif", want)
    # the scene casts shadows (an all-lit result would prove nothing)
    v = got.values
    assert np.nanmin(v) == 0.0 and np.nanmax(v) == 1.0


class _no_warning:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("error", demshade.DemshadeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


@pytest.mark.parametrize("kind", ["geographic", "south-up"])
def test_the_analytic_disc_equals_the_cli(runner, tmp_path, inputs, kind):
    """Continuous intensities: any last-bit difference in the cell sizes would show here."""
    want = tmp_path / "cli.tif"
    cli_run(runner, ["shade", inputs[kind], "-o", want, "-q", "--analytic", *LOW_SUN])
    got = demshade.shade(rioxarray.open_rasterio(inputs[kind], masked=True), rays=None,
                         **LOW_SUN_KW)
    assert len(np.unique(got.values)) > 50
    got.rio.to_raster(tmp_path / "xr.tif", recalc_transform=False)
    assert_same_raster(tmp_path / "xr.tif", want)


def test_the_defaults_are_the_clis(runner, tmp_path):
    """No option at all: the API's defaults (sun, disc, rays, method, curvature) are the CLI's."""
    want = tmp_path / "cli.tif"
    cli_run(runner, ["shade", JACKSBORO, "-o", want, "-q"])
    demshade.shade(rioxarray.open_rasterio(JACKSBORO, masked=True)).rio.to_raster(
        tmp_path / "xr.tif", recalc_transform=False)
    assert_same_raster(tmp_path / "xr.tif", want)


def test_feet_come_from_the_units_attribute_and_zscale_overrides(inputs):
    arr = rioxarray.open_rasterio(inputs["feet"], masked=True)
    assert arr.attrs["units"] == "ft"
    with pytest.warns(demshade.DemshadeWarning, match="feet"):
        from_unit = demshade.shade(arr, **LOW_SUN_KW)
    np.testing.assert_array_equal(from_unit.values,
                                  demshade.shade(arr, zscale=0.3048, **LOW_SUN_KW).values)
    # taken as metres the relief is 3.28 times taller: longer shadows
    tall = demshade.shade(arr, zscale=1.0, **LOW_SUN_KW).values
    assert np.nansum(tall == 0) > np.nansum(from_unit.values == 0)


def test_unmasked_dataarray_equals_masked(inputs):
    """Raw values with .rio.nodata (masked=False) are the same DEM as NaN-masked ones."""
    masked = demshade.shade(rioxarray.open_rasterio(STORML, masked=True), **LOW_SUN_KW)
    raw_arr = rioxarray.open_rasterio(STORML)
    assert raw_arr.rio.nodata is not None and not np.isnan(raw_arr.rio.nodata)
    raw = demshade.shade(raw_arr, **LOW_SUN_KW)
    np.testing.assert_array_equal(raw.values, masked.values)
    assert raw.rio.encoded_nodata == masked.rio.encoded_nodata == raw_arr.rio.nodata


def test_a_2d_dataarray_stays_2d_and_a_transposed_one_keeps_its_dims():
    arr = rioxarray.open_rasterio(JACKSBORO, masked=True)
    want = demshade.shade(arr, **LOW_SUN_KW).values[0]
    flat = arr.squeeze("band", drop=True)
    got = demshade.shade(flat, **LOW_SUN_KW)
    assert got.dims == ("y", "x")
    np.testing.assert_array_equal(got.values, want)
    t = demshade.shade(flat.transpose("x", "y"), **LOW_SUN_KW)
    assert t.dims == ("x", "y")
    np.testing.assert_array_equal(t.values.T, want)


@pytest.mark.parametrize("command,fn,extra,kw", [
    ("hillshade", demshade.hillshade, ["--dtype", "float32", "-az", "300", "-alt", "30"],
     {"azimuth": 300.0, "altitude": 30.0}),
    ("sky", demshade.sky_view, ["--directions", "8"], {"directions": 8}),
])
@pytest.mark.parametrize("kind", ["geographic", "south-up nodata"])
def test_hillshade_and_sky_view_equal_the_cli(runner, tmp_path, inputs, command, fn, extra, kw,
                                              kind):
    src = inputs[kind]
    want = tmp_path / "cli.tif"
    cli_run(runner, [command, src, "-o", want, "-q", *extra])
    got = fn(rioxarray.open_rasterio(src, masked=True), **kw)
    assert got.attrs["units"] == "fraction" and got.attrs["long_name"]
    got.rio.to_raster(tmp_path / "xr.tif", recalc_transform=False)
    assert_same_raster(tmp_path / "xr.tif", want)


# -- Dask --------------------------------------------------------------------------------

@pytest.mark.parametrize("kw", [
    {"altitude": 5.0, "azimuth": 300.0},                      # long shadows: halo > chunks
    {"altitude": 5.0, "azimuth": 300.0, "method": "sweep"},
    {"altitude": 20.0, "azimuth": 45.0, "method": "march", "tile_size": 64},
    {"altitude": 10.0, "azimuth": 170.0, "rays": None, "lambert": True},
    {"lights": [(300, 8), (120, 20, 2.0)], "tile_size": 100},
    {"altitude": 12.0, "azimuth": 250.0, "maxsearch": 15.0, "method": "exact"},
], ids=["exact-low", "sweep-low", "march", "analytic-lambert", "lights", "maxsearch"])
@pytest.mark.parametrize("chunks", [(37, 53), (120, 403), (344, 31)])
def test_dask_equals_eager_with_chunks_unlike_the_tiles(kw, chunks):
    """map_overlap's blocks are not the planner's tiles (any chunks, merged where the halo is
    longer than a chunk), yet every cell is the eager result's, bit for bit."""
    arr = rioxarray.open_rasterio(STORML, masked=True).squeeze("band", drop=True)
    eager = demshade.shade(arr, **kw)
    calls = []
    lazy = demshade.shade(arr.chunk({"y": chunks[0], "x": chunks[1]}),
                          progress=lambda d, t: calls.append((d, t)), **kw)
    assert isinstance(lazy.data, da.Array)
    assert lazy.data.chunks == arr.chunk({"y": chunks[0], "x": chunks[1]}).data.chunks
    assert calls == []  # nothing shaded before compute
    got = lazy.compute(scheduler="threads")
    assert calls and calls[-1][0] == calls[-1][1] == len(calls)
    np.testing.assert_array_equal(got.values, eager.values)
    assert got.rio.encoded_nodata == eager.rio.encoded_nodata


def test_dask_dataarray_equals_the_cli(runner, tmp_path, inputs):
    src = inputs["south-up nodata"]
    want = tmp_path / "cli.tif"
    cli_run(runner, ["shade", src, "-o", want, "-q", *LOW_SUN])
    lazy = demshade.shade(rioxarray.open_rasterio(src, masked=True, chunks={"y": 50, "x": 64}),
                          **LOW_SUN_KW)
    assert isinstance(lazy.data, da.Array)
    lazy.rio.to_raster(tmp_path / "xr.tif", recalc_transform=False)  # computes it
    assert_same_raster(tmp_path / "xr.tif", want)


@pytest.mark.parametrize("fn,kw", [(demshade.hillshade, {"mode": "combined"}),
                                   (demshade.sky_view, {"directions": 8}),
                                   (demshade.sky_view, {"directions": 8, "maxsearch": 20.0})])
def test_dask_hillshade_and_sky_view_equal_eager(fn, kw):
    arr = rioxarray.open_rasterio(JACKSBORO, masked=True)
    eager = fn(arr, **kw)
    lazy = fn(arr.chunk({"y": 45, "x": 70}), **kw)
    assert isinstance(lazy.data, da.Array)
    np.testing.assert_array_equal(lazy.compute().values, eager.values)


def test_the_planning_pass_reads_each_block_once_and_the_shading_waits_for_compute():
    z = rough_terrain(300, 280, seed=4)
    reads = []

    def source(b):
        reads.append(b.shape)
        return b

    lazy = da.from_array(z, chunks=(100, 140)).map_blocks(source, dtype=float,
                                                          meta=np.empty((0, 0)))
    got = demshade.shade(lazy, cellsize=(30.0, 30.0), **LOW_SUN_KW)
    assert len(reads) == 6  # the planning pass: one Dask computation, each block read once
    assert isinstance(got, da.Array) and len(reads) == 6  # nothing shaded yet
    np.testing.assert_array_equal(got.compute(), demshade.shade(z, cellsize=(30.0, 30.0),
                                                                **LOW_SUN_KW))
    assert len(reads) > 6


def test_the_depth_is_the_plans_asymmetric_halo_and_one_cell_would_be_wrong():
    """The sun in the west-north-west: halos on the top and left sides only, as long as the
    relief's longest shadow; xarray-spatial's fixed depth of 1 misses shadows at block edges."""
    from demshade import dataarray
    from demshade.options import resolve_options
    from demshade.planning import cellsizes_from_arg, plan_sized

    z = rough_terrain(160, 150, seed=6)
    zm = da.from_array(z, chunks=(40, 50))
    opts = resolve_options(**LOW_SUN_KW)
    cells = cellsizes_from_arg((30.0, 30.0), z.shape[0])
    stats = dataarray.Stats(zm)
    plan = plan_sized(z.shape, cells, opts, stats)
    depth = dataarray.halo_depth(plan, cells, opts.maxsearch, stats)
    top, bottom, left, right = depth
    assert top > 2 and left > 2 and bottom == 0 and right == 0
    relief = float(np.nanmax(z) - np.nanmin(z))
    assert top >= relief / math.tan(math.radians(12 - 0.533 / 2)) / 30.0 * 0.5  # ~reach
    want = demshade.shade(z, cellsize=(30.0, 30.0), **LOW_SUN_KW)
    np.testing.assert_array_equal(
        dataarray.map_tiles(zm, depth, plan.shadows.shade_tile).compute(), want)
    fixed = dataarray.map_tiles(zm, (1, 1, 1, 1), plan.shadows.shade_tile).compute()
    assert not np.array_equal(fixed, want)


def test_bare_dask_array_with_cellsize_is_lazy_and_equals_numpy():
    z = rough_terrain(150, 170, seed=3)
    want = demshade.shade(z, cellsize=(30.0, 30.0), **LOW_SUN_KW)
    got = demshade.shade(da.from_array(z, chunks=(40, 60)), cellsize=(30.0, 30.0), **LOW_SUN_KW)
    assert isinstance(got, da.Array)
    np.testing.assert_array_equal(got.compute(), want)
    assert np.nanmin(want) == 0.0


@pytest.mark.parametrize("kw", [{"altitude": -5.0}, {"altitude": 90.0}, {"altitude": 0.0},
                                {"method": "local", "altitude": 10.0},
                                {"method": "reference", "altitude": 20.0, "step": 0.5},
                                {"quality": "draft", "altitude": 8.0},
                                {"quality": "exact", "altitude": 8.0}],
                         ids=["below", "zenith", "horizon", "local", "reference", "draft", "exact"])
def test_every_method_and_sun_is_the_same_lazily(kw):
    z = rough_terrain(90, 110, seed=1)
    z[40:47, 50:60] = np.nan
    want = demshade.shade(z, cellsize=(30.0, 20.0), **kw)
    got = demshade.shade(da.from_array(z, chunks=(25, 33)), cellsize=(30.0, 20.0), **kw)
    np.testing.assert_array_equal(got.compute(), want)


def test_all_nodata_dask_is_all_nan():
    z = da.full((20, 30), np.nan, chunks=10)
    got = demshade.shade(z, cellsize=(1.0, 1.0))
    assert np.isnan(got.compute()).all()


# -- refusals --------------------------------------------------------------------------

@pytest.mark.parametrize("fn", [demshade.shade, demshade.hillshade, demshade.sky_view])
def test_a_bare_array_without_cellsize_is_refused(fn):
    with pytest.raises(UsageError, match=r"give cellsize=\(dx, dy\) in metres, or pass a "
                                         r"georeferenced DataArray \(rioxarray\)"):
        fn(np.zeros((8, 8)))
    fn(np.zeros((8, 8)), cellsize=(30.0, 30.0))  # given: fine


def test_dataarray_refusals():
    arr = rioxarray.open_rasterio(JACKSBORO, masked=True)
    two = xr.concat([arr, arr], dim="band")
    with pytest.raises(InputError, match="2 bands"):
        demshade.shade(two)
    with pytest.raises(UsageError, match="drop cellsize"):
        demshade.shade(arr, cellsize=(30.0, 30.0))
    with pytest.raises(UsageError, match="drop nodata"):
        demshade.shade(arr, nodata=0.0)
    bare = xr.DataArray(np.zeros((6, 7)), dims=("y", "x"))
    with pytest.raises(UsageError, match="no CRS"):
        demshade.shade(bare)
    # without a CRS, the caller's cell sizes are used, as for an array
    np.testing.assert_array_equal(demshade.shade(bare, cellsize=(5.0, 5.0)).values,
                                  demshade.shade(np.zeros((6, 7)), cellsize=(5.0, 5.0)))
    with pytest.raises(InputError, match="x/y"):
        demshade.shade(xr.DataArray(np.zeros((6, 7)), dims=("a", "b")).rio.write_crs(4326))


def test_a_sliced_dataarray_uses_its_own_coordinates(tmp_path):
    """After slicing, the stored GeoTransform is stale: the coordinates give the grid."""
    arr = rioxarray.open_rasterio(STORML, masked=True)
    part = arr.isel(y=slice(20, 120), x=slice(30, 150))
    got = demshade.shade(part, **LOW_SUN_KW)
    assert got.rio.transform().almost_equals(arr.rio.isel_window(
        rasterio.windows.Window(30, 20, 120, 100)).rio.transform())
    z = part.values[0].astype(float)
    cell = abs(arr.rio.resolution()[0])
    np.testing.assert_array_equal(got.values[0],
                                  demshade.shade(z, cellsize=(cell, cell), **LOW_SUN_KW))


# -- ground_cell_sizes ---------------------------------------------------------------------

@pytest.mark.parametrize("src", [JACKSBORO, RMNP])
def test_ground_cell_sizes_are_the_files(src):
    with rasterio.open(src) as ds:
        want = cell_sizes(Grid(ds.transform, ds.crs, ds.shape))
        for crs in (ds.crs, ds.crs.to_wkt(), ds.crs.to_string()):
            got = demshade.ground_cell_sizes(crs, ds.transform, ds.shape)
            np.testing.assert_array_equal(got.dx, want.dx)
            np.testing.assert_array_equal(got.dy, want.dy)
        got = demshade.ground_cell_sizes(ds.crs, ds.transform.to_gdal(), ds.shape)
        np.testing.assert_array_equal(got.dx, want.dx)


def test_ground_cell_sizes_units():
    # geographic: metres per degree shrink east-west with latitude, per row
    t = Affine(1 / 1200, 0, 10.0, 0, -1 / 1200, 60.0)
    g = demshade.ground_cell_sizes("EPSG:4326", t, (3, 2))
    assert g.kind == "geographic" and g.dx.shape == (3,)
    assert 111_000 / 1200 < g.dy[0] < 112_000 / 1200
    np.testing.assert_allclose(g.dx, g.dy * np.cos(np.radians(60 - (np.arange(3) + 0.5) / 1200)),
                               rtol=1e-2)
    assert g.dx[0] < g.dx[2]  # the northern row is narrower
    # US survey feet: the pixel size times 1200/3937
    ft = demshade.ground_cell_sizes("EPSG:2227", Affine(10, 0, 6e6, 0, -10, 2e6), (2, 2))
    np.testing.assert_allclose(ft.dx, 10 * 1200 / 3937, rtol=1e-12)
    # Web Mercator: the true ground size on the WGS 84 ellipsoid at the row's (spherical
    # Mercator) latitude, N cos(lat) / a of the nominal 100 m
    m = demshade.ground_cell_sizes("EPSG:3857", Affine(100, 0, 0, 0, -100, 7.0e6), (2, 2))
    lat = 2 * math.atan(math.exp(6.99995e6 / 6378137.0)) - math.pi / 2
    e2 = (2 - 1 / 298.257223563) / 298.257223563
    np.testing.assert_allclose(m.dx[0], 100 * math.cos(lat) / math.sqrt(1 - e2 * math.sin(lat) ** 2),
                               rtol=1e-4)
    assert m.dx[0] < 70  # not the nominal 100 m
    with pytest.raises(UsageError):
        demshade.ground_cell_sizes("not a crs", t, (3, 2))
    with pytest.raises(UsageError):
        demshade.ground_cell_sizes("EPSG:4326", t, (0, 2))


def test_shading_an_array_imports_neither_xarray_nor_dask():
    code = ("import sys, numpy as np, demshade\n"
            "demshade.shade(np.zeros((4, 4)), cellsize=(1.0, 1.0))\n"
            "print(sorted(m for m in ('xarray', 'rioxarray', 'dask') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_a_projected_dem_made_here_equals_the_array_with_its_cells(tmp_path):
    """A DataArray of a 30 m UTM DEM equals the bare array with cellsize=(30, 30)."""
    z = rough_terrain(60, 70, seed=5).astype(np.float32)
    src = write_tif(tmp_path / "d.tif", z, res=30.0)
    got = demshade.shade(rioxarray.open_rasterio(src, masked=True), **LOW_SUN_KW)
    np.testing.assert_array_equal(got.values[0],
                                  demshade.shade(z, cellsize=(30.0, 30.0), **LOW_SUN_KW))
