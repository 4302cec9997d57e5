"""Shared fixtures: the real DEMs (../shared/data, else sample_data/) and tiny GeoTIFFs made here."""

import os
import pathlib
import shutil
import tempfile
import tracemalloc

# Every process of the run (this one, and the CLI runs it starts) logs its kernel calls here
# (demshade.kernels.dispatch): the session fails on a call that the ahead-of-time module lacks.
if "DEMSHADE_KERNEL_LOG" not in os.environ:
    os.environ["DEMSHADE_KERNEL_LOG"] = _KERNEL_LOG = tempfile.mkdtemp(prefix="demshade-kernels-")
else:
    _KERNEL_LOG = None  # the caller's folder: left as it is

import numpy as np
import pytest
import rasterio
from affine import Affine
from click.testing import CliRunner
from hypothesis import settings
from rasterio.transform import from_origin

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
SAMPLE = ROOT / "sample_data"

# Property tests (hypothesis): in CI (the CI environment variable set and not "false", as
# .ci/run and hosted runners do) the examples are derived from each test alone and no example
# database is kept, so a commit passes or fails the same way on every run; elsewhere they are
# random, and a failure is saved to .hypothesis/ (git-ignored) and replayed first next time.
# (CI=true pytest replays CI's examples here.)
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev")
settings.load_profile("ci" if os.environ.get("CI", "").lower() not in ("", "0", "false")
                      else "dev")

#: every DEM in ../shared/data (the imagery files are not DEMs)
DEMS = ["jacksboro_srtm3.tif", "rmnp_dem.tif", "storml_elev_nodata.tif",
        "storml_elev_filled.tif", "exploradores_aster_dem.tif", "topobathy_merc.tif"]


#: the DEMs that may not be redistributed: not in sample_data/, tests with them skip in a bare clone
NOT_REDISTRIBUTABLE = ["exploradores_aster_dem.tif", "topobathy_merc.tif"]


def shared(name):
    """Path of a real raster: ../shared/data/<name>, else its byte-identical copy in sample_data/;
    skips the test when neither is here (only the non-redistributable files are missing then)."""
    for p in (SHARED / name, SAMPLE / name):
        if p.exists():
            return str(p)
    pytest.skip(f"{SHARED / name} is not here (the shared data folder sits beside the project) "
                f"and sample_data/ has no copy")


def pytest_addoption(parser):
    parser.addoption("--record-signatures", action="store_true",
                     help="write demshade/kernels/signatures.json from this run's kernel calls")


def pytest_sessionfinish(session, exitstatus):
    """Every entry-kernel call of the run (all its processes) to a kernel built ahead of time
    found its specialisation; ``--record-signatures`` adds the run's calls to the list."""
    from demshade.kernels import build, dispatch

    dispatch._write_log()
    table, misses = build.read_logs(os.environ["DEMSHADE_KERNEL_LOG"])
    if session.config.getoption("--record-signatures"):
        build.write_signatures(table)  # added to those there: a partial run removes none
        print(f"\nadded this run's kernel signatures to {build.SIGNATURES}")
    elif misses:
        print("\nkernel calls whose argument types the ahead-of-time modules lack (add them: "
              "pytest --record-signatures, then python -m demshade.kernels.build):")
        for m in misses:
            print("  ", m)
        session.exitstatus = 1
    if _KERNEL_LOG:
        shutil.rmtree(_KERNEL_LOG, ignore_errors=True)


@pytest.fixture
def runner():
    return CliRunner()


@pytest.fixture(autouse=True)
def bounded_on_small_rasters(monkeypatch):
    """The bounded trace's proofs run on the tests' small rasters too (in this process; a
    run skips them below ``horizon_model.BOUNDED_MIN_CELLS``): the tests that compare them
    with the plain trace would compare the plain trace with itself otherwise."""
    from demshade import horizon_model

    monkeypatch.setattr(horizon_model, "BOUNDED_MIN_CELLS", 0)


def write_tif(path, data, *, crs="EPSG:32612", transform=None, nodata=None, res=30.0):
    data = np.asarray(data)
    if data.ndim == 2:
        data = data[None]
    transform = transform or from_origin(500000.0, 5000000.0, res, res)
    with rasterio.open(path, "w", driver="GTiff", width=data.shape[2], height=data.shape[1],
                       count=data.shape[0], dtype=data.dtype, crs=crs, transform=transform,
                       nodata=nodata) as dst:
        dst.write(data)
    return str(path)


def rough_terrain(rows, cols, seed=0, relief=300.0):
    """Seeded fractal-ish terrain in metres (smooth hills plus roughness)."""
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(rows, cols)).cumsum(0).cumsum(1)
    z -= z.mean(0, keepdims=True)
    z = (z - z.min()) / (np.ptp(z) or 1.0) * relief
    return z + rng.normal(scale=relief * 0.01, size=z.shape)


def south_up(src, dst):
    """``src`` stored from its south edge (rows reversed, transform e > 0): the same ground."""
    with rasterio.open(src) as ds:
        z, prof, t = ds.read(1), ds.profile, ds.transform
    prof.update(transform=Affine(t.a, 0.0, t.c, 0.0, -t.e, t.f + t.e * z.shape[0]))
    with rasterio.open(dst, "w", **prof) as out:
        out.write(z[::-1], 1)
    return str(dst)


def truncated_copy(src, dst):
    """The first third of the GeoTIFF ``src`` written to ``dst``: its header still opens, its
    cells cannot all be read (any GeoTIFF with its header first, as GDAL writes them)."""
    whole = pathlib.Path(src).read_bytes()
    pathlib.Path(dst).write_bytes(whole[: len(whole) // 3])
    with rasterio.open(dst) as ds:  # the cut is in the cells, not the header
        assert ds.width and ds.height
    return str(dst)


def rugged_tif(path, rows=618, cols=539, seed=11):
    """A synthetic stand-in for the rugged real DEM (exploradores_aster_dem.tif, not
    redistributable) where a test needs only its traits: its grid size, 3.6 km of relief, float32
    with nodata -9999 voids, UTM 18S (southern hemisphere), 30 m cells."""
    z = (rough_terrain(rows, cols, seed=seed, relief=3600.0) + 320.0).astype("float32")
    rng = np.random.default_rng(seed)
    for _ in range(12):  # interior voids, as in a photogrammetric DEM
        r, c = rng.integers(0, rows - 20), rng.integers(0, cols - 20)
        z[r:r + rng.integers(2, 20), c:c + rng.integers(2, 20)] = -9999.0
    return write_tif(path, z, crs="EPSG:32718", nodata=-9999.0,
                     transform=from_origin(600000.0, 4_850_000.0, 30.0, 30.0))


#: topobathy_merc.tif's EPSG:3857 grid: 120 x 91 cells of 3710.65 m nominal, 46.0..51.6 N
MERC_CELL = 3710.649693109118743
MERC_ORIGIN = (-14026255.839952469, 6445398.516930539)


def mercator_tif(path, seed=12):
    """A synthetic stand-in for topobathy_merc.tif (not redistributable): its Web Mercator
    grid and its -1.4..2.2 km of topography and bathymetry, float32, no nodata."""
    z = (rough_terrain(91, 120, seed=seed, relief=3640.0) - 1437.0).astype("float32")
    return write_tif(path, z, crs="EPSG:3857",
                     transform=from_origin(*MERC_ORIGIN, MERC_CELL, MERC_CELL))


def listdir_clean(path):
    """Files in a folder, to check that no temporary file was left behind."""
    return sorted(os.listdir(path))


def traced_peak(fn, *args) -> int:
    """Peak bytes tracemalloc traces while ``fn(*args)`` runs."""
    tracemalloc.start()
    try:
        fn(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def tile_peak(shade, z, tile) -> int:
    """Peak traced bytes of ``shade(window, tile)`` on ``tile``'s read window of ``z``,
    after a first call has compiled it."""
    r0, r1, c0, c1 = tile.read
    window = np.ascontiguousarray(z[r0:r1, c0:c1])
    shade(window, tile)  # compile first
    return traced_peak(shade, window, tile)
