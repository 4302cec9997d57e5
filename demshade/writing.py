"""Raster and image output: the one write guard and atomic temp-then-rename for every file.

Every file demshade writes goes to a hidden temporary file beside the target
that is published (renamed) only when it is complete, so a failure never leaves
a partial output; COG copies, stdout, GeoTIFF profiles and quicklooks are here.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import tempfile

import numpy as np
import rasterio
from rasterio.errors import RasterioError
from rasterio.windows import Window

from .errors import InputError, OutputError
from .grid import Grid
from .io import _first_line

#: GeoTIFF defaults. DEFLATE (readable everywhere) at level 1: measured on a shaded 10^7-cell
#: scene, 3.7x faster to write than level 6 with the floating-point predictor, and smaller
#: (intensities take few distinct values; integers still get PREDICTOR=2).
DEFAULT_CREATION = {"tiled": "YES", "blockxsize": "256", "blockysize": "256",
                    "compress": "DEFLATE", "zlevel": "1", "bigtiff": "IF_SAFER"}
DTYPES = ("float32", "uint8")
UINT8_NODATA = 255


def output_profile_like(ds, creation: dict | None = None) -> dict:
    """A GeoTIFF profile with ``ds``'s grid, band count, dtype and nodata, demshade's defaults."""
    prof = output_profile(Grid(ds.transform, ds.crs, (ds.height, ds.width), ds.nodata),
                          ds.dtypes[0], ds.nodata, None)
    prof["count"] = ds.count
    if ds.count == 3 and ds.dtypes[0] == "uint8":
        prof["photometric"] = "RGB"
    if not np.issubdtype(ds.dtypes[0], np.floating):
        prof["predictor"] = "2"
    prof.update(creation or {})
    return prof


#: COG defaults: 512 blocks, DEFLATE, overviews by averaging (intensities average well).
COG_DEFAULTS = {"compress": "DEFLATE", "blocksize": "512", "overview_resampling": "AVERAGE",
                "bigtiff": "IF_SAFER"}


@contextlib.contextmanager
def gdal_complaints():
    """Collect GDAL's warnings about creation options (a bad ``--co`` is only a warning to
    GDAL, which then silently writes something else)."""
    import logging

    said = []

    class Catch(logging.Handler):
        def emit(self, record):
            msg = record.getMessage()
            if "creation option" in msg or "value not recognised" in msg:
                said.append(msg.split(" in ", 1)[-1].strip())

    log = logging.getLogger("rasterio._env")
    handler = Catch(logging.WARNING)
    log.addHandler(handler)
    try:
        yield said
    finally:
        log.removeHandler(handler)


def to_cog(tmp: str, options: dict, dtype: str) -> str:
    """Copy the finished GeoTIFF ``tmp`` to a Cloud Optimized GeoTIFF (GDAL's COG driver,
    with overviews); remove ``tmp`` and return the new temporary path."""
    from rasterio.shutil import copy as rio_copy

    opts = dict(COG_DEFAULTS)
    opts["predictor"] = "FLOATING_POINT" if dtype.startswith("float") else "YES"
    opts.update({k.lower(): v for k, v in options.items()})
    out = tmp[:-5] + ".cog.part" if tmp.endswith(".part") else tmp + ".cog"
    try:
        with gdal_complaints() as said:
            rio_copy(tmp, out, driver="COG", **opts)
        if said:
            raise OutputError(f"GDAL's COG driver refused a creation option ({said[0]}); fix or "
                              "drop that --co")
    except (RasterioError, ValueError) as e:
        if os.path.exists(out):
            os.unlink(out)
        raise OutputError(f"cannot write the COG ({_first_line(e)}); check --co options") from None
    except OutputError:
        if os.path.exists(out):
            os.unlink(out)
        raise
    finally:
        os.unlink(tmp)
    return out


def to_stdout(tmp: str):
    """Copy a finished file to stdout (the whole file or nothing reaches the pipe) and remove it."""
    try:
        with open(tmp, "rb") as fh:
            shutil.copyfileobj(fh, sys.stdout.buffer, 1 << 20)
        sys.stdout.buffer.flush()
    finally:
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_file(dst: str, what: str, suffix: str = ".part"):
    """Yield a hidden temporary path beside ``dst``; rename it over ``dst`` on success.

    On any error the temporary file is removed and ``dst`` is left as it was;
    ``OSError`` and ``ValueError`` (what pillow and imageio raise) become one
    :class:`OutputError` naming ``what`` was being written.
    """
    parent = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(parent):
        raise OutputError(f"{dst}: the directory {parent} does not exist; create it first")
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(dst) + ".", suffix=suffix,
                                   dir=parent)
    except OSError as e:
        raise OutputError(f"{dst}: cannot write in {parent} ({e.strerror}); choose a writable "
                          "location") from None
    os.close(fd)
    try:
        yield tmp
        _publish(tmp, dst)
    except (OSError, ValueError) as e:
        raise OutputError(f"{dst}: cannot write the {what} ({e})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def publish(tmp: str, dst: str):
    """Rename a finished temporary file over ``dst`` with normal permissions."""
    _publish(tmp, dst)


def _publish(tmp: str, dst: str):
    """Give the finished temporary file normal permissions and rename it over ``dst``.

    ``mkstemp`` makes private (0600) files; an output should get what any new
    file gets: 0666 less the umask.
    """
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, dst)


def output_nodata(dtype: str, input_nodata, has_nan: bool):
    """The nodata value written to the output, and a note if it had to change.

    uint8 output always uses 255. float32 output keeps the input's nodata
    value unless it falls in the 0..1 intensity range (then NaN); with no
    declared nodata but NaN cells, NaN.
    """
    if dtype == "uint8":
        return UINT8_NODATA, None
    if input_nodata is None:
        return (float("nan"), None) if has_nan else (None, None)
    if not math.isnan(input_nodata) and 0.0 <= input_nodata <= 1.0:
        return float("nan"), (f"the input nodata {input_nodata:g} is a valid intensity; "
                              "the output uses NaN as nodata")
    return float(np.float32(input_nodata)), None


def parse_creation_options(items) -> dict:
    """``["KEY=VAL", ...]`` to a dict with upper-case keys."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise InputError(f"creation option {item!r} is not KEY=VALUE (e.g. --co COMPRESS=LZW)")
        k, v = item.split("=", 1)
        out[k.strip().lower()] = v.strip()
    return out


def output_profile(grid: Grid, dtype: str, nodata, creation: dict | None = None) -> dict:
    """A GeoTIFF profile on ``grid`` with demshade's defaults, then ``creation``."""
    prof = {"driver": "GTiff", "width": grid.shape[1], "height": grid.shape[0], "count": 1,
            "dtype": dtype, "crs": grid.crs, "transform": grid.transform, "nodata": nodata}
    prof.update(DEFAULT_CREATION)
    if not np.issubdtype(dtype, np.floating):
        prof["predictor"] = "2"
    if grid.shape[1] < 256 or grid.shape[0] < 256:
        # GDAL wants tiles no bigger than needed and a multiple of 16
        prof["blockxsize"] = str(max(16, min(256, 16 * math.ceil(grid.shape[1] / 16))))
        prof["blockysize"] = str(max(16, min(256, 16 * math.ceil(grid.shape[0] / 16))))
    prof.update(creation or {})
    return prof


def check_output_path(dst: str, src: str | None, overwrite: bool):
    """Refuse to clobber: existing output without ``overwrite``, or the input itself."""
    if dst == "-":
        return
    if src and src != "-" and os.path.exists(src) and os.path.exists(dst) \
            and os.path.samefile(src, dst):
        raise OutputError(f"{dst}: the output is the input; choose another output path")
    if os.path.isdir(dst):
        raise OutputError(f"{dst}: is a directory; give an output file name")
    if os.path.exists(dst) and not overwrite:
        raise OutputError(f"{dst}: already exists; use --overwrite to replace it")
    parent = os.path.dirname(os.path.abspath(dst))
    if not os.path.isdir(parent):
        raise OutputError(f"{dst}: the directory {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK):
        raise OutputError(f"{dst}: cannot write in {parent}; choose a writable location")


class AtomicRaster:
    """A raster written to a hidden temporary file and renamed on success.

    Use as a context manager; :meth:`write` writes one window ``(r0, r1, c0,
    c1)``. On any exception the temporary file is removed and the target is
    left as it was.
    """

    def __init__(self, dst: str, profile: dict, count: int = 1, colorinterp=None, tags=None,
                 cog: dict | None = None):
        self.dst = dst
        self.cog = cog  # None, or COG creation options: copied to a COG when complete
        self.profile = dict(profile, count=count)
        self.colorinterp = colorinterp
        self.tags = tags
        self.tmp = None
        self.ds = None

    def __enter__(self):
        parent = (tempfile.gettempdir() if self.dst == "-"
                  else os.path.dirname(os.path.abspath(self.dst)))
        try:
            fd, self.tmp = tempfile.mkstemp(prefix="." + (os.path.basename(self.dst)
                                                          if self.dst != "-" else "stdout") + ".",
                                            suffix=".part", dir=parent)
        except OSError as e:
            raise OutputError(f"{self.dst}: cannot write in {parent} ({e.strerror}); choose a "
                              "writable location") from None
        os.close(fd)
        try:
            with gdal_complaints() as said:
                self.ds = rasterio.open(self.tmp, "w", **self.profile)
        except (RasterioError, ValueError, TypeError) as e:
            self._discard()
            raise OutputError(f"{self.dst}: cannot create the output ({_first_line(e)}); "
                              "check --co options and free space") from None
        if said:
            self._discard()
            raise OutputError(f"{self.dst}: GDAL refused a creation option ({said[0]}); fix "
                              "or drop that --co")
        if self.colorinterp is not None:
            self.ds.colorinterp = self.colorinterp
        if self.tags:
            self.ds.update_tags(**self.tags)
        return self

    def write_bands(self, window, data: np.ndarray, mask: np.ndarray | None = None):
        """Write all bands ``data[band, rows, cols]`` of one window, and a dataset mask
        (0 = nodata, 255 = valid) when given."""
        r0, r1, c0, c1 = window
        try:
            w = Window(c0, r0, c1 - c0, r1 - r0)
            self.ds.write(data, window=w)
            if mask is not None:
                self.ds.write_mask(mask, window=w)
        except (OSError, RasterioError) as e:
            raise OutputError(f"{self.dst}: writing failed ({_first_line(e)}); check free space "
                              "and permissions") from None

    def write(self, window, data: np.ndarray):
        r0, r1, c0, c1 = window
        try:
            self.ds.write(data, 1, window=Window(c0, r0, c1 - c0, r1 - r0))
        except (OSError, RasterioError) as e:
            raise OutputError(f"{self.dst}: writing failed ({_first_line(e)}); check free space "
                              "and permissions") from None

    def _discard(self):
        if self.ds is not None:
            with contextlib.suppress(Exception):
                self.ds.close()
            self.ds = None
        if self.tmp and os.path.exists(self.tmp):
            os.unlink(self.tmp)
        if self.tmp and os.path.exists(self.tmp[:-5] + ".cog.part"):
            os.unlink(self.tmp[:-5] + ".cog.part")

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self._discard()
            return False
        try:
            self.ds.close()
            self.ds = None
            if self.cog is not None:
                self.tmp = to_cog(self.tmp, self.cog, self.profile["dtype"])
            if self.dst == "-":
                to_stdout(self.tmp)
            else:
                _publish(self.tmp, self.dst)
        except (OSError, RasterioError) as e:
            self._discard()
            raise OutputError(f"{self.dst}: writing failed ({_first_line(e)}); "
                              "check free space and permissions") from None
        return False


def to_uint8(intensity: np.ndarray) -> np.ndarray:
    """Intensity 0..1 to 0..254 (rounded); NaN to 255."""
    out = np.full(intensity.shape, UINT8_NODATA, dtype=np.uint8)
    ok = ~np.isnan(intensity)
    out[ok] = np.rint(np.clip(intensity[ok], 0.0, 1.0) * 254.0).astype(np.uint8)
    return out


def grey(intensity: np.ndarray) -> np.ndarray:
    """Intensity 0..1 as 8-bit grey, ``rint(255 i)``; NaN as 0."""
    return np.where(np.isnan(intensity), 0, np.rint(np.clip(intensity, 0, 1) * 255)).astype(
        np.uint8)


def write_quicklook(path: str, intensity: np.ndarray, max_size: int = 2048):
    """Write intensity 0..1 as a grey PNG/JPEG/WebP (by extension), nodata transparent.

    Images larger than ``max_size`` on a side are downsampled (pillow's
    LANCZOS); formats without alpha get nodata as black.
    """
    from PIL import Image

    alpha = np.where(np.isnan(intensity), 0, 255).astype(np.uint8)
    img = Image.fromarray(np.dstack([grey(intensity), alpha]), mode="LA")
    ext = os.path.splitext(path)[1].lower()
    if ext in (".jpg", ".jpeg"):
        img = img.convert("L")
    scale = max(img.size) / max_size
    if scale > 1:
        img = img.resize((round(img.size[0] / scale), round(img.size[1] / scale)),
                         Image.Resampling.LANCZOS)
    with atomic_file(path, "quicklook (use .png, .jpg or .webp)", suffix=ext or ".png") as tmp:
        img.save(tmp)


