"""GCP-only and RPC-only rasters (#12 class 5): no geotransform, so GDAL reports 1-unit
cells at the origin; every command refuses them in one line, naming the gdalwarp that grids
them, instead of shading (or compositing onto) the wrong ground."""

import numpy as np
import pytest
import rasterio
from rasterio.control import GroundControlPoint
from rasterio.crs import CRS
from rasterio.rpc import RPC

from demshade.cli.main import cli

from conftest import rough_terrain, write_tif


def gcp_tif(path, z):
    rows, cols = z.shape[-2:]
    gcps = [GroundControlPoint(0, 0, 500000.0, 4000000.0),
            GroundControlPoint(0, cols, 500000.0 + 30 * cols, 4000000.0),
            GroundControlPoint(rows, 0, 500000.0, 4000000.0 - 30 * rows),
            GroundControlPoint(rows, cols, 500000.0 + 30 * cols, 4000000.0 - 30 * rows)]
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=z.shape[0]
                       if z.ndim == 3 else 1, dtype=z.dtype, gcps=gcps,
                       crs=CRS.from_epsg(32617)) as ds:
        ds.write(z if z.ndim == 3 else z[None])
    return str(path)


def rpc_tif(path, z):
    rows, cols = z.shape
    rpc = RPC(height_off=100.0, height_scale=500.0, lat_off=35.0, lat_scale=0.01,
              line_den_coeff=[1.0] + [0.0] * 19, line_num_coeff=[0.0, 0.0, -1.0] + [0.0] * 17,
              line_off=rows / 2, line_scale=rows / 2, long_off=-80.0, long_scale=0.01,
              samp_den_coeff=[1.0] + [0.0] * 19, samp_num_coeff=[0.0, 1.0] + [0.0] * 18,
              samp_off=cols / 2, samp_scale=cols / 2)
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1,
                       dtype=z.dtype, rpcs=rpc) as ds:
        ds.write(z, 1)
    return str(path)


@pytest.fixture
def dems(tmp_path):
    z = rough_terrain(32, 32, seed=8, relief=200.0).astype("float32")
    return {"gcp": gcp_tif(tmp_path / "gcp.tif", z), "rpc": rpc_tif(tmp_path / "rpc.tif", z)}


def check_refused(r, path, kind):
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert path in lines[0] and "not a grid" in lines[0] and "gdalwarp" in lines[0]
    if kind == "gcp":
        assert "ground control points" in lines[0] and "-t_srs EPSG:32617" in lines[0]
    else:
        assert "RPCs" in lines[0] and "gdalwarp -rpc" in lines[0]


@pytest.mark.parametrize("kind", ["gcp", "rpc"])
def test_every_dem_command_refuses(runner, tmp_path, dems, kind):
    src = dems[kind]
    with rasterio.open(src) as ds:  # what the files are: no geotransform, GCPs or RPCs
        assert ds.transform.is_identity
        assert (len(ds.gcps[0]) == 4) if kind == "gcp" else (ds.rpcs is not None)
    out = tmp_path / "out.tif"
    for cmd in (["shade", src, "-o", str(out)], ["plan", src], ["shade", src, "--dry-run"],
                ["hillshade", src, "-o", str(out)], ["sky", src, "-o", str(out)],
                ["animate", src, "-o", str(tmp_path / "frames"), "--frames", "2"]):
        check_refused(runner.invoke(cli, cmd), src, kind)
    assert not out.exists() and not (tmp_path / "frames").exists()


def test_composite_refuses_a_gcp_only_shadow_or_imagery(runner, tmp_path, dems):
    z = rough_terrain(32, 32, seed=8, relief=200.0).astype("float32")
    dem = write_tif(tmp_path / "dem.tif", z, crs="EPSG:32617")
    shadow = tmp_path / "shadow.tif"
    assert runner.invoke(cli, ["shade", dem, "-o", str(shadow), "-q"]).exit_code == 0
    img = (np.arange(3 * 32 * 32) % 251).astype("uint8").reshape(3, 32, 32)
    gcp_img = gcp_tif(tmp_path / "img_gcp.tif", img)
    good_img = write_tif(tmp_path / "img.tif", img, crs="EPSG:32617")
    out = tmp_path / "c.tif"
    check_refused(runner.invoke(cli, ["composite", str(shadow), gcp_img, "-o", str(out)]),
                  gcp_img, "gcp")
    check_refused(runner.invoke(cli, ["composite", dems["gcp"], good_img, "-o", str(out)]),
                  dems["gcp"], "gcp")
    check_refused(runner.invoke(cli, ["shade", dem, "--over", gcp_img, "-o", str(out)]),
                  gcp_img, "gcp")
    assert not out.exists()


def test_a_grid_with_gcps_too_is_shaded_on_its_grid(runner, tmp_path):
    # GDAL prefers the geotransform when a file has both (a VRT can): a grid, not refused
    z = rough_terrain(32, 32, seed=8, relief=200.0).astype("float32")
    src = write_tif(tmp_path / "grid.tif", z, crs="EPSG:32617")
    vrt = tmp_path / "both.vrt"
    vrt.write_text(
        '<VRTDataset rasterXSize="32" rasterYSize="32"><SRS>EPSG:32617</SRS>'
        '<GeoTransform>500000, 30, 0, 5000000, 0, -30</GeoTransform>'
        '<GCPList Projection="EPSG:32617"><GCP Id="1" Pixel="0" Line="0" X="500000" '
        'Y="5000000"/></GCPList><VRTRasterBand dataType="Float32" band="1"><SimpleSource>'
        '<SourceFilename relativeToVRT="1">grid.tif</SourceFilename><SourceBand>1</SourceBand>'
        '</SimpleSource></VRTRasterBand></VRTDataset>')
    with rasterio.open(vrt) as ds:
        assert len(ds.gcps[0]) == 1 and not ds.transform.is_identity
    for path, out in ((src, "a.tif"), (str(vrt), "b.tif")):
        r = runner.invoke(cli, ["shade", path, "-o", str(tmp_path / out), "-q"])
        assert r.exit_code == 0, r.output
    with rasterio.open(tmp_path / "a.tif") as a, rasterio.open(tmp_path / "b.tif") as b:
        np.testing.assert_array_equal(a.read(), b.read())
        assert a.transform == b.transform


def test_geolocation_arrays_only_are_refused(runner, tmp_path):
    # swath-style data (netCDF/HDF): a longitude and a latitude array instead of a grid
    z = rough_terrain(32, 32, seed=8, relief=200.0).astype("float32")
    write_tif(tmp_path / "z.tif", z, crs=None)
    lon, lat = np.meshgrid(np.linspace(-80, -79.9, 32), np.linspace(35.1, 35.0, 32))
    write_tif(tmp_path / "lon.tif", lon.astype("float64"), crs=None)
    write_tif(tmp_path / "lat.tif", lat.astype("float64"), crs=None)
    vrt = tmp_path / "swath.vrt"
    md = "".join(f'<MDI key="{k}">{v}</MDI>' for k, v in (
        ("SRS", "EPSG:4326"), ("X_DATASET", str(tmp_path / "lon.tif")), ("X_BAND", "1"),
        ("Y_DATASET", str(tmp_path / "lat.tif")), ("Y_BAND", "1"), ("PIXEL_OFFSET", "0"),
        ("LINE_OFFSET", "0"), ("PIXEL_STEP", "1"), ("LINE_STEP", "1")))
    vrt.write_text(f'<VRTDataset rasterXSize="32" rasterYSize="32"><Metadata domain='
                   f'"GEOLOCATION">{md}</Metadata><VRTRasterBand dataType="Float32" band="1">'
                   '<SimpleSource><SourceFilename relativeToVRT="1">z.tif</SourceFilename>'
                   '<SourceBand>1</SourceBand></SimpleSource></VRTRasterBand></VRTDataset>')
    with rasterio.open(vrt) as ds:
        assert ds.transform.is_identity and ds.tags(ns="GEOLOCATION")["X_DATASET"]
    r = runner.invoke(cli, ["shade", str(vrt), "-o", str(tmp_path / "o.tif")])
    assert r.exit_code == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("Error")]
    assert len(errors) == 1 and "geolocation arrays" in errors[0]
    assert "gdalwarp -geoloc" in errors[0]


def no_transform_tif(path, z, crs):
    """A GeoTIFF with no geotransform (GDAL then reports the identity), with or without a CRS."""
    import warnings

    from rasterio.errors import NotGeoreferencedWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        with rasterio.open(path, "w", driver="GTiff", width=z.shape[1], height=z.shape[0],
                           count=1, dtype=z.dtype, crs=crs) as ds:
            ds.write(z, 1)
    return str(path)


@pytest.mark.parametrize("command", [["shade"], ["hillshade"], ["sky"], ["plan"]])
def test_crs_without_geotransform_is_refused(runner, tmp_path, command):
    """A CRS but no geotransform would be shaded on 1 m cells at the CRS's origin: refused in
    one line (and no rasterio warning lines before it)."""
    z = rough_terrain(24, 24, seed=2, relief=300.0).astype("float32")
    src = no_transform_tif(tmp_path / "crs_only.tif", z, CRS.from_epsg(32618))
    out = tmp_path / "o.tif"
    args = command + [src] + ([] if command == ["plan"] else ["-o", str(out)])
    r = runner.invoke(cli, args)
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "has a CRS but no geotransform" in lines[0] and "gdal_edit.py -a_ullr" in lines[0]
    assert not out.exists()


def test_no_crs_no_geotransform_warns_in_one_line(runner, tmp_path):
    """A bare heightmap (no CRS, no geotransform) is shaded on 1-unit cells with demshade's one
    warning line, not rasterio's NotGeoreferencedWarning lines."""
    z = np.zeros((16, 16), dtype="float32")
    z[8, 8] = 3.0
    src = no_transform_tif(tmp_path / "bare.tif", z, None)
    out = tmp_path / "o.tif"
    r = runner.invoke(cli, ["shade", src, "-o", str(out), "-a", "270", "-e", "45"])
    assert r.exit_code == 0, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no CRS" in lines[0], r.stderr
    with rasterio.open(out) as ds:
        s = ds.read(1)
    assert s[8, 9] < 1.0 and s[8, 7] == 1.0  # a sun from the west: the shadow falls east
