"""Every option of hillshade, sky, composite and animate reaches the result.

Each case runs the command with its defaults and again with one option changed, and checks
that the output changed (and, for --tile-size, that it did not).
"""

import numpy as np
import pytest
import rasterio

from demshade.cli.main import cli

from conftest import shared

SMALL = "storml_elev_nodata.tif"
CURVED = "jacksboro_srtm3.tif"  # curvature is on by default here at a low sun


def _read(path):
    with rasterio.open(path) as ds:
        return ds.read(masked=True).astype("float64").filled(np.nan), ds.dtypes[0]


def _run(runner, tmp_path, name, args, out_name):
    res = runner.invoke(cli, args)
    assert res.exit_code == 0, (name, res.output)
    return _read(tmp_path / out_name)


def _differs(a, b):
    (x, dx), (y, dy) = a, b
    return dx != dy or x.shape != y.shape or not np.array_equal(x, y, equal_nan=True)


HILLSHADE = [["-a", "100"], ["-e", "20"], ["--alg", "ZevenbergenThorne"], ["--combined"],
             ["--multidirectional"], ["--igor"], ["-z", "2"], ["-s", "2"], ["--no-edges"],
             ["--dtype", "float32"]]


@pytest.mark.parametrize("opt", HILLSHADE, ids=[" ".join(o) for o in HILLSHADE])
def test_hillshade_options(tmp_path, runner, opt):
    base = ["hillshade", shared(SMALL), "-o"]
    a = _run(runner, tmp_path, "default", base + [str(tmp_path / "a.tif")], "a.tif")
    b = _run(runner, tmp_path, opt, base + [str(tmp_path / "b.tif"), *opt], "b.tif")
    assert _differs(a, b), opt


SKY = [(SMALL, ["-n", "8"]), (SMALL, ["--weighting", "cosine"]), (SMALL, ["--maxsearch", "5"]),
       (SMALL, ["--quality", "draft"]), (SMALL, ["--method", "exact"]), (SMALL, ["-z", "2"]),
       (CURVED, ["--no-curvature"]), (SMALL, ["--dtype", "uint8"])]


@pytest.mark.parametrize("dem,opt", SKY, ids=[" ".join(o) for _, o in SKY])
def test_sky_options(tmp_path, runner, dem, opt):
    base = ["sky", shared(dem), "-o"]
    a = _run(runner, tmp_path, "default", base + [str(tmp_path / "a.tif")], "a.tif")
    b = _run(runner, tmp_path, opt, base + [str(tmp_path / "b.tif"), *opt], "b.tif")
    assert _differs(a, b), opt


def test_sky_tile_size_changes_nothing(tmp_path, runner):
    base = ["sky", shared(SMALL), "--maxsearch", "10", "-o"]
    a = _run(runner, tmp_path, "default", base + [str(tmp_path / "a.tif")], "a.tif")
    b = _run(runner, tmp_path, "tiles", base + [str(tmp_path / "b.tif"), "--tile-size", "32"],
             "b.tif")
    assert not _differs(a, b)


COMPOSITE = [["--resampling", "nearest"], ["--stretch"], ["--min-light", "0.5"],
             ["--gamma", "2.2"]]


@pytest.mark.parametrize("opt", COMPOSITE, ids=[" ".join(o) for o in COMPOSITE])
@pytest.mark.parametrize("cmd", ["composite", "shade --over"])
def test_composite_options(tmp_path, runner, cmd, opt):
    dem, img = shared("rmnp_dem.tif"), shared("rmnp_rgb.tif")
    if cmd == "composite":
        s = tmp_path / "s.tif"
        # lambert under a high sun: the shadow's range is inside 0..1, so --stretch acts
        assert runner.invoke(cli, ["shade", dem, "-o", str(s), "-e", "50",
                                   "--lambert"]).exit_code == 0
        base = ["composite", str(s), img, "-o"]
    else:
        base = ["shade", dem, "--over", img, "-e", "50", "--lambert", "-o"]
    a = _run(runner, tmp_path, "default", base + [str(tmp_path / "a.tif")], "a.tif")
    b = _run(runner, tmp_path, opt, base + [str(tmp_path / "b.tif"), *opt], "b.tif")
    assert _differs(a, b), opt


ANIMATE = [(SMALL, ["--sun-diameter", "3"]), (SMALL, ["-r", "3"]), (SMALL, ["--analytic"]),
           (SMALL, ["--quality", "draft", "--method", "sweep"]), (SMALL, ["--method", "march"]),
           (SMALL, ["--lambert"]), (SMALL, ["-z", "2"]), (CURVED, ["--no-curvature"]),
           (SMALL, ["--dtype", "float32"]), ("rotation", ["-e", "10"])]


@pytest.mark.parametrize("dem,opt", ANIMATE, ids=[" ".join(o) for _, o in ANIMATE])
def test_animate_options(tmp_path, runner, dem, opt):
    if dem == "rotation":
        base = ["animate", shared(SMALL), "--frames", "1"]
    else:  # one frame at a sun that is neither cardinal nor high
        base = ["animate", shared(dem), "--azimuths", "200:200:1", "--altitudes", "8:8:1"]
    a = _run(runner, tmp_path, "default", base + ["-o", str(tmp_path / "a")],
             "a/frame_0001.tif")
    b = _run(runner, tmp_path, opt, base + ["-o", str(tmp_path / "b"), *opt],
             "b/frame_0001.tif")
    assert _differs(a, b), opt
