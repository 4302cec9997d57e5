"""The same tiles on a Dask cluster give the local pool's result, bit for bit."""

import numpy as np
import pytest
import rasterio

import demshade
from demshade.cli.main import cli

from conftest import shared

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _read(p):
    with rasterio.open(p) as ds:
        return ds.read(1), ds.profile


@pytest.mark.parametrize("method", ["sweep", "exact"])
def test_dask_equals_local_pool(tmp_path, client, method):
    src = shared("exploradores_aster_dem.tif")
    kw = dict(tile_size=128, altitude=20, azimuth=135, method=method, overwrite=True)
    demshade.shade_file(src, str(tmp_path / "local.tif"), **kw)
    demshade.shade_file(src, str(tmp_path / "dask.tif"), scheduler=client, **kw)
    a, pa = _read(tmp_path / "local.tif")
    b, pb = _read(tmp_path / "dask.tif")
    assert np.array_equal(a, b, equal_nan=True)
    assert pa["transform"] == pb["transform"] and pa["crs"] == pb["crs"]


def test_cli_scheduler_address(tmp_path, client, runner):
    src = shared("storml_elev_nodata.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "d.tif"), "--tile-size", "32",
                              "--scheduler", client.scheduler.address])
    assert res.exit_code == 0, res.output
    demshade.shade_file(src, str(tmp_path / "l.tif"), tile_size=32)
    assert np.array_equal(_read(tmp_path / "d.tif")[0], _read(tmp_path / "l.tif")[0],
                          equal_nan=True)


def test_cli_dask_errors(tmp_path, runner):
    src = shared("storml_elev_nodata.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "d.tif"), "--scheduler",
                              "tcp://127.0.0.1:1", "--dask"])
    assert res.exit_code == 2 and "give one" in res.output
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "d.tif"), "--scheduler",
                              "tcp://127.0.0.1:1"])
    assert res.exit_code == 1 and "Dask scheduler" in res.output, res.output
    assert not (tmp_path / "d.tif").exists()


def test_cli_local_dask_cluster(tmp_path, runner):
    src = shared("storml_elev_nodata.tif")
    res = runner.invoke(cli, ["shade", src, "-o", str(tmp_path / "d.tif"), "--tile-size", "32",
                              "--dask", "-j", "2"])
    assert res.exit_code == 0, res.output
    demshade.shade_file(src, str(tmp_path / "l.tif"), tile_size=32)
    assert np.array_equal(_read(tmp_path / "d.tif")[0], _read(tmp_path / "l.tif")[0],
                          equal_nan=True)
