"""Raster input: the only module that opens rasters for reading.

Reading gives float64 elevations in metres with NaN for nodata (declared
nodata, NaN and +-inf alike). Writing lives in :mod:`demshade.writing`.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import threading
from dataclasses import dataclass

import numpy as np
import rasterio
from rasterio.errors import RasterioError
from rasterio.windows import Window

from .errors import InputError
from .grid import Grid

@dataclass
class Dem:
    """An open DEM band: the dataset, band index and georeferencing."""

    dataset: object
    band: int
    grid: Grid
    path: str = ""

    def read(self, window, zscale: float = 1.0) -> np.ndarray:
        """Elevations (metres: values x ``zscale``) of a window ``(r0, r1, c0, c1)``."""
        r0, r1, c0, c1 = window
        w = Window(c0, r0, c1 - c0, r1 - r0)
        try:
            a = self.dataset.read(self.band, window=w, out_dtype="float64")
        except RasterioError as e:
            raise InputError(f"{self.path}: cannot read its cells ({_first_line(e)}); the file "
                             "may be truncated or corrupt") from None
        nd = self.grid.nodata
        bad = ~np.isfinite(a)
        if nd is not None and not math.isnan(nd):
            bad |= a == nd
        if zscale != 1.0:
            a *= zscale
        a[bad] = np.nan
        return a


_STDIN = {}
_STDIN_LOCK = threading.Lock()


def input_path(path: str) -> str:
    """The path to open for ``path``; ``-`` reads a raster from stdin (once per process)
    into GDAL's in-memory file system and returns its ``/vsimem/`` name."""
    if path != "-":
        return path
    with _STDIN_LOCK:
        if "mem" not in _STDIN:
            data = sys.stdin.buffer.read()
            if not data:
                raise InputError("-: nothing on stdin; pipe a raster in, e.g. "
                                 "gdal_translate -of GTiff in.vrt /vsistdout/ | demshade shade - -o out.tif")
            from rasterio.io import MemoryFile
            _STDIN["mem"] = MemoryFile(data, ext=".tif")
        return _STDIN["mem"].name


@dataclass(frozen=True)
class WindowReader:
    """Reads tile windows of a DEM by path, opening it where it runs (a Dask worker).

    Picklable: holds the path, band and scale, not an open dataset.
    """

    path: str
    band: int
    zscale: float

    def __call__(self, tile) -> np.ndarray:
        with bounded_cache(), open_dem(self.path, self.band) as dem:
            return dem.read(tile.read, self.zscale)


#: GDAL block cache for a run, MB, unless GDAL_CACHEMAX is set: every window is
#: read or written once, so a large cache only adds to peak memory.
CACHE_MB = 64


def bounded_cache():
    """A rasterio environment with GDAL's block cache capped at :data:`CACHE_MB` and
    multi-threaded GeoTIFF decompression and compression (``GDAL_NUM_THREADS``), unless
    the user set either in the environment."""
    env = {}
    if "GDAL_CACHEMAX" not in os.environ:
        env["GDAL_CACHEMAX"] = CACHE_MB
    if "GDAL_NUM_THREADS" not in os.environ:
        env["GDAL_NUM_THREADS"] = "ALL_CPUS"
    return rasterio.Env(**env)


@contextlib.contextmanager
def open_dem(path: str, band: int | None = 1):
    """Open ``path`` and check ``band``; raises :class:`InputError` on bad input.

    ``band=None`` takes band 1 of a single-band raster and refuses to guess
    on a multi-band one. ``-`` reads the raster from stdin.
    """
    with open_raster(path, "DEM") as ds:
        if band is None:
            if ds.count > 1:
                raise InputError(f"{path}: the raster has {ds.count} bands; choose the elevation "
                                 f"band with --band 1..{ds.count}")
            band = 1
        if not 1 <= band <= ds.count:
            raise InputError(f"{path}: band {band} does not exist (the raster has {ds.count} "
                             f"band{'s' if ds.count != 1 else ''}); choose --band 1..{ds.count}")
        if ds.height < 1 or ds.width < 1:
            raise InputError(f"{path}: the raster is empty")
        nd = ds.nodatavals[band - 1]
        yield Dem(ds, band, Grid(ds.transform, ds.crs, (ds.height, ds.width), nd), path)


@contextlib.contextmanager
def open_raster(path: str, what: str = "raster"):
    """Open any GDAL-readable raster for reading; :class:`InputError` if it is not one.

    ``-`` reads the raster from stdin; ``what`` names it in messages (DEM, imagery).
    """
    label, path = path, input_path(path)
    if not path.startswith("/vsi") and not os.path.exists(path):
        raise InputError(f"{path}: no such file; check the {what} path")
    if os.path.isdir(path):
        raise InputError(f"{path}: is a directory, not a raster; give a {what} file")
    try:
        ds = rasterio.open(path)
    except RasterioError as e:
        raise InputError(f"{label}: not a readable raster ({_first_line(e)}); give a GeoTIFF or "
                         f"another GDAL-readable {what}") from None
    try:
        check_georeferencing(ds, label)
        yield ds
    finally:
        ds.close()


def check_georeferencing(ds, path: str):
    """Refuse a raster georeferenced only by ground control points or RPCs.

    Without a geotransform GDAL reports the identity transform (1-unit cells at
    the origin), so such a raster would be shaded, or composited, on the wrong
    ground. :class:`InputError` naming the ``gdalwarp`` command that grids it.
    """
    if not ds.transform.is_identity:
        return
    try:
        points, gcp_crs = ds.gcps
    except Exception:  # noqa: BLE001 - a driver without GCP support has none
        points, gcp_crs = [], None
    if points:
        epsg = None
        with contextlib.suppress(Exception):
            epsg = gcp_crs.to_epsg() if gcp_crs else None
        srs = f"EPSG:{epsg}" if epsg else "<CRS>"
        raise InputError(f"{path}: georeferenced only by {len(points)} ground control points "
                         f"(GCPs), not a grid; warp it first: gdalwarp -t_srs {srs} "
                         f"{path} warped.tif")
    if getattr(ds, "rpcs", None) is not None:
        raise InputError(f"{path}: georeferenced only by rational polynomial coefficients "
                         "(RPCs), not a grid; warp it first: gdalwarp -rpc -t_srs EPSG:4326 "
                         f"{path} warped.tif")


def _first_line(e) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__


def read_intensity(path: str) -> np.ndarray:
    """Band 1 of a shadow raster as float32 0..1 with NaN for nodata."""
    with rasterio.open(path) as ds:
        a = ds.read(1, masked=True)
        if ds.dtypes[0] == "uint8":
            return (a.astype("float32") / 254.0).filled(np.nan)
        return a.astype("float32").filled(np.nan)
