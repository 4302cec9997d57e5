"""demshade.horizons on rioxarray DataArrays and Dask arrays: the file's bands bit for bit,
dims ("azimuth", y, x), nodata, lazy = eager, and the refusals."""

import math

import numpy as np
import pytest
import rasterio

import demshade
from demshade.errors import UsageError

from conftest import SAMPLE, south_up

xr = pytest.importorskip("xarray")
rioxarray = pytest.importorskip("rioxarray")
da = pytest.importorskip("dask.array")

JACKSBORO = str(SAMPLE / "jacksboro_srtm3.tif")  # geographic (EPSG:4326), no nodata
STORML = str(SAMPLE / "storml_elev_nodata.tif")  # projected (UTM), with nodata
N = 8


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """``horizons_file``'s bands of each kind (with conftest's bounded proofs on, as in the
    tests: a module fixture is made before the autouse one applies)."""
    from demshade import horizon_model

    d = tmp_path_factory.mktemp("hz")
    srcs = {"geographic": JACKSBORO, "projected nodata": STORML,
            "south-up nodata": south_up(STORML, d / "south_up.tif")}
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(horizon_model, "BOUNDED_MIN_CELLS", 0)
        for kind, src in srcs.items():
            dst = d / f"{kind.replace(' ', '_')}.tif"
            demshade.horizons_file(src, dst, directions=N, overwrite=True)
            with rasterio.open(dst) as ds:
                out[kind] = (src, dst, ds.read(), ds.nodata, ds.crs, ds.transform)
    return out


@pytest.mark.parametrize("kind", ["geographic", "projected nodata", "south-up nodata"])
def test_dataarray_equals_horizons_file_bit_for_bit(files, tmp_path, kind):
    src, _, want, nd, crs, transform = files[kind]
    arr = rioxarray.open_rasterio(src, masked=True)  # (band, y, x)
    got = demshade.horizons(arr, directions=N)
    assert isinstance(got, xr.DataArray)
    assert got.dims == ("azimuth", "y", "x") and got.shape == (N, *arr.shape[1:])
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got["azimuth"].values, [360.0 * k / N for k in range(N)])
    assert got["azimuth"].attrs["units"] == "degree"
    assert got.attrs == {"long_name": "horizon elevation angle, degrees, floor 0",
                         "units": "degree"}
    for name in ("x", "y"):
        np.testing.assert_array_equal(got[name].values, arr[name].values)
    assert "band" not in got.coords
    assert got.rio.crs == crs and got.rio.transform() == transform
    # the values: the file's where valid, NaN where it wrote nodata
    hole = want == nd if nd is not None else np.zeros(want.shape, bool)
    assert hole.any() == (kind != "geographic")
    np.testing.assert_array_equal(np.isnan(got.values), hole)
    np.testing.assert_array_equal(bits(got.values)[~hole], bits(want)[~hole])
    assert np.nanmax(got.values) > 5.0  # real horizons, not a plain's zeros
    # written by rioxarray: the file's bands, nodata and grid, bit for bit
    got.rio.to_raster(tmp_path / "xr.tif", recalc_transform=False)
    with rasterio.open(tmp_path / "xr.tif") as ds:
        assert ds.count == N and ds.crs == crs and ds.transform == transform
        assert (ds.nodata is None) == (nd is None)
        if nd is not None:
            assert ds.nodata == nd
        np.testing.assert_array_equal(bits(ds.read()), bits(want))


def test_the_numpy_array_with_the_files_cells_is_the_same(files):
    src, _, want, nd, _, _ = files["projected nodata"]
    with rasterio.open(src) as ds:
        z, res = ds.read(1), ds.res
    got = demshade.horizons(z, cellsize=res, nodata=nd, directions=N)
    assert isinstance(got, np.ndarray) and got.shape == want.shape
    hole = want == nd
    np.testing.assert_array_equal(bits(got)[~hole], bits(want)[~hole])
    assert np.isnan(got[hole]).all()


def test_a_transposed_dataarray_keeps_its_dim_order():
    arr = rioxarray.open_rasterio(STORML, masked=True).squeeze("band", drop=True)
    eager = demshade.horizons(arr, directions=4, maxsearch=20.0)
    flipped = demshade.horizons(arr.transpose("x", "y"), directions=4, maxsearch=20.0)
    assert eager.dims == ("azimuth", "y", "x") and flipped.dims == ("azimuth", "x", "y")
    np.testing.assert_array_equal(flipped.transpose("azimuth", "y", "x").values,
                                  eager.values)


@pytest.mark.parametrize("kw,chunks", [({"maxsearch": 15.0}, (37, 53)),
                                       ({"maxsearch": 15.0, "quality": "draft"}, (30, 100)),
                                       ({}, (40, 50))],
                         ids=["maxsearch", "draft", "unlimited"])
def test_dask_is_lazy_and_equals_eager(kw, chunks):
    arr = rioxarray.open_rasterio(STORML, masked=True)
    eager = demshade.horizons(arr, directions=N, **kw)
    calls = []
    lazy = demshade.horizons(arr.chunk({"y": chunks[0], "x": chunks[1]}), directions=N,
                             progress=lambda d, t: calls.append((d, t)), **kw)
    assert isinstance(lazy.data, da.Array)
    assert lazy.data.chunks[1:] == arr.chunk({"y": chunks[0], "x": chunks[1]}).data.chunks[1:]
    assert calls == []  # nothing traced before compute
    got = lazy.compute(scheduler="threads")
    assert calls and calls[-1][0] == calls[-1][1]
    if kw.get("maxsearch"):
        assert calls[-1][1] > 1  # several blocks, each with its halo
    assert got.dims == eager.dims
    np.testing.assert_array_equal(bits(got.values), bits(eager.values))
    assert got.rio.encoded_nodata == eager.rio.encoded_nodata


def test_a_bare_dask_array_with_cellsize_equals_numpy():
    with rasterio.open(STORML) as ds:
        z = ds.read(1).astype(np.float64)
        nd, res = ds.nodata, ds.res
    eager = demshade.horizons(z, cellsize=res, nodata=nd, directions=4, maxsearch=25.0)
    lazy = demshade.horizons(da.from_array(z, chunks=(40, 60)), cellsize=res, nodata=nd,
                             directions=4, maxsearch=25.0)
    assert isinstance(lazy, da.Array) and lazy.shape == eager.shape
    np.testing.assert_array_equal(bits(lazy.compute()), bits(eager))


def test_all_nodata_is_all_nan_lazily_too():
    z = np.full((20, 30), np.nan)
    assert np.isnan(demshade.horizons(z, cellsize=(30.0, 30.0), directions=4)).all()
    lazy = demshade.horizons(da.from_array(z, chunks=10), cellsize=(30.0, 30.0), directions=4)
    assert lazy.shape == (4, 20, 30) and np.isnan(lazy.compute()).all()


def test_refusals():
    with pytest.raises(UsageError, match=r"give cellsize=\(dx, dy\) in metres, or pass a "
                                         r"georeferenced DataArray \(rioxarray\)"):
        demshade.horizons(np.zeros((8, 8)))
    arr = rioxarray.open_rasterio(STORML, masked=True)
    with pytest.raises(UsageError, match="drop cellsize"):
        demshade.horizons(arr, cellsize=(30.0, 30.0))
    with pytest.raises(UsageError, match="drop nodata"):
        demshade.horizons(arr, nodata=0.0)
    # a DataArray with no CRS takes cellsize, as shade's does
    bare = arr.squeeze("band", drop=True).drop_vars("spatial_ref")
    bare.attrs.pop("_FillValue", None)
    got = demshade.horizons(bare.fillna(3000.0), cellsize=(30.0, 30.0), directions=4,
                            maxsearch=10.0)
    assert got.dims == ("azimuth", "y", "x") and not math.isnan(float(got.max()))
