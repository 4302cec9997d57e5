"""xarray DataArrays and Dask arrays through the array functions.

:func:`demshade.shade`, :func:`demshade.hillshade` and :func:`demshade.sky_view` take an
``xarray.DataArray`` georeferenced by rioxarray (``.rio.crs``, ``.rio.transform()``,
``.rio.nodata`` / ``.rio.encoded_nodata``, NaN for masked cells) as they take a file:

* :meth:`Raster.of` takes the DataArray apart into the :class:`~demshade.grid.Grid` a file
  gives (the stored GeoTransform where the coordinates agree with it, so the georeferencing
  is GDAL's to the bit), its :class:`~demshade.grid.Orientation` (south-up rows and
  east-to-west columns are shaded on the canonical north-up grid and flipped back) and the
  :func:`~demshade.grid.cell_sizes` of the canonical grid;
* :meth:`Raster.elevations` gives canonical float64 elevations with NaN for nodata as
  :meth:`demshade.reading.Dem.read` does (band scale and offset, the declared nodata in the
  band's type, ESRI's rounded -FLT_MAX), numpy or Dask as the DataArray holds them; the
  vertical unit is the ``units`` attribute (rioxarray's band unit), else the CRS's;
* :meth:`Raster.wrap` puts a result back on the DataArray's coordinates and dimensions,
  with CRS, transform, nodata (as the CLI writes it), ``long_name`` and ``units``.
  :meth:`Raster.wrap_bands` does so for a stack of bands (:func:`demshade.horizons`:
  dims ``("azimuth", y, x)``), and :func:`map_tiles` with ``count`` runs one lazily.

A Dask array (bare or inside a DataArray) is shaded lazily: :class:`Stats` is the planning
pass (highest elevation, per-window minima and "any nodata" in one Dask computation, the
only work done before ``.compute()``), and :func:`map_tiles` runs a per-tile function
through :func:`dask.array.map_overlap` with the plan's asymmetric, scene-sized halos as the
depth of each side (:func:`halo_depth`).

A public array function hands its work to :func:`run` as ``job(zm, cells, stats)`` (run
its tiles with :func:`run_tiles`); the same ``job`` serves numpy, Dask and DataArrays.
xarray, rioxarray and Dask are imported only when such an array arrives
(``pip install 'demshade[xarray]'``).
"""

from __future__ import annotations

import importlib
import math
import sys
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from affine import Affine

from . import runners
from .errors import DemshadeWarning, InputError, UsageError
from .grid import CellSizes, Grid, Orientation, axis_aligned, cell_sizes
from .tiling import Tile, halo_cells

#: the refusal of a bare array without cell sizes (1 m cells would be silently wrong)
CELLSIZE_NEEDED = ("give cellsize=(dx, dy) in metres, or pass a georeferenced DataArray "
                   "(rioxarray)")
EXTRA = "pip install 'demshade[xarray]'"
#: the stored GeoTransform is used when the coordinates' origin is within this fraction
#: of a cell of it (rioxarray's coordinates are cell centres, rounded)
ORIGIN_TOL = 1e-6


def is_dataarray(obj) -> bool:
    """``obj`` is an ``xarray.DataArray`` (without importing xarray)."""
    xr = sys.modules.get("xarray")
    return xr is not None and isinstance(obj, xr.DataArray)


def is_dask(obj) -> bool:
    """``obj`` is a ``dask.array.Array`` (without importing Dask)."""
    da = sys.modules.get("dask.array")
    return da is not None and isinstance(obj, da.Array)


def _need(module: str):
    try:
        return importlib.import_module(module)
    except ImportError:
        raise UsageError(f"DataArrays need {module.split('.')[0]}: {EXTRA}") from None


# -- taking a DataArray apart -----------------------------------------------------------

def _stored_transform(da) -> Affine | None:
    """The GeoTransform rioxarray stored from the file (its grid-mapping coordinate)."""
    gm = da.rio.grid_mapping
    text = da.coords[gm].attrs.get("GeoTransform") if gm in da.coords else None
    if not text:
        return None
    try:
        return Affine.from_gdal(*(float(v) for v in str(text).split()))
    except (TypeError, ValueError):
        return None


def _transform(da) -> Affine:
    """``da.rio.transform()``, or the stored GeoTransform when the coordinates agree with it
    (rioxarray recomputes the origin from the cell centres, which can differ in the last
    bit from the file's)."""
    t = da.rio.transform()
    s = _stored_transform(da)
    if s is None or s == t or not (axis_aligned(s) and axis_aligned(t)):
        return t
    same_size = all(math.isclose(p, q, rel_tol=1e-12) for p, q in ((s.a, t.a), (s.e, t.e)))
    if same_size and abs(s.c - t.c) <= ORIGIN_TOL * abs(t.a) \
            and abs(s.f - t.f) <= ORIGIN_TOL * abs(t.e):
        return s
    return t  # sliced since it was read: the coordinates rule


@dataclass(frozen=True)
class Raster:
    """A georeferenced DataArray taken apart (see the module docstring).

    ``array`` is the 2-D DataArray with dims ``(y, x)``; ``dims`` the caller's dims and
    ``band`` the name of a squeezed length-1 band dim (both restored on results);
    ``grid`` the native grid (``nodata`` the declared, encoded value); ``cells`` the
    canonical grid's ground cell sizes; ``units`` the vertical unit attribute."""

    array: object
    dims: tuple
    band: str | None
    grid: Grid
    orientation: Orientation
    cells: CellSizes
    units: str | None
    scale: float = 1.0
    offset: float = 0.0

    @classmethod
    def of(cls, da, cellsize=None) -> Raster:
        _need("rioxarray")  # registers the .rio accessor
        from rioxarray.exceptions import RioXarrayError

        try:
            y, x = da.rio.y_dim, da.rio.x_dim
        except RioXarrayError:
            raise InputError(f"the DataArray's dims {tuple(da.dims)} have no spatial x/y pair "
                             "rioxarray knows; name them with da.rio.set_spatial_dims(x_dim=, "
                             "y_dim=)") from None
        others = [d for d in da.dims if d not in (x, y)]
        band = None
        if len(others) > 1 or da.ndim < 2:
            raise InputError(f"a DataArray of dims {tuple(da.dims)}: give a 2-D ({y}, {x}) "
                             "array, or one band of a 3-D one")
        if others:
            band = others[0]
            if da.sizes[band] != 1:
                raise InputError(f"the DataArray has {da.sizes[band]} bands along {band!r}; "
                                 f"select one (da.isel({band}=0)) and shade each")
        dims = tuple(da.dims)
        da2 = (da.squeeze(band, drop=False) if band else da).transpose(y, x)
        try:
            transform = _transform(da2)
            crs = da2.rio.crs
            nd = da2.rio.encoded_nodata
            if nd is None:
                nd = da2.rio.nodata
        except RioXarrayError as e:
            raise InputError(f"the DataArray's georeferencing cannot be read: {e}") from None
        native = Grid(transform, crs, tuple(da2.shape), None if nd is None else float(nd))
        orientation = Orientation.of(transform, native.shape)
        if crs is not None:
            if cellsize is not None:
                raise UsageError("a georeferenced DataArray has its own cell sizes (from "
                                 ".rio.crs and .rio.transform()); drop cellsize")
            cells = cell_sizes(orientation.canonical(native))
        elif cellsize is None:
            raise UsageError("the DataArray has no CRS (.rio.crs is None): write one "
                             "(da.rio.write_crs('EPSG:...')) or give cellsize=(dx, dy) in "
                             "metres")
        else:
            from .planning import cellsizes_from_arg

            cells = cellsizes_from_arg(cellsize, native.shape[0])
        units = da2.attrs.get("units")
        scale, offset = (float(da2.attrs.get(k, d)) for k, d in (("scale_factor", 1.0),
                                                                 ("add_offset", 0.0)))
        if not (math.isfinite(scale) and scale != 0 and math.isfinite(offset)):
            raise InputError(f"the DataArray has scale_factor {scale:g} and add_offset "
                             f"{offset:g}, which give no elevations")
        return cls(da2, dims, band, native, orientation, cells,
                   units if isinstance(units, str) else None, scale, offset)

    def elevations(self):
        """Canonical float64 elevations (scale and offset applied, NaN for nodata), numpy
        or Dask as the DataArray holds them."""
        data = self.array.data
        args = (_nodata_rule(self.grid.nodata, data.dtype), self.scale, self.offset)
        if is_dask(data):
            a = data.map_blocks(_decode, *args, dtype=np.float64,
                                meta=np.empty((0, 0), np.float64))
            return _flip_lazy(a, self.orientation)
        return self.orientation.flip(_decode(np.asarray(data), *args))

    def wrap(self, out, *, nodata, long_name: str, units: str):
        """The canonical result ``out`` on the DataArray's coords and dims, with attrs."""
        xr = _need("xarray")
        out = _flip_lazy(out, self.orientation) if is_dask(out) else self.orientation.flip(out)
        a = self.array
        res = self._on_grid(xr.DataArray(out, coords=a.coords, dims=a.dims,
                                         attrs={"long_name": long_name, "units": units}),
                            nodata)
        if self.band is not None:
            res = res.expand_dims(self.band)
        return res.transpose(*self.dims)

    def wrap_bands(self, out, dim: str, values, *, nodata, long_name: str, units: str,
                   coord_attrs: dict | None = None):
        """A canonical stack ``out`` of shape ``(len(values), rows, cols)`` on the
        DataArray's grid: dims ``(dim, *spatial dims in the caller's order)``, coordinate
        ``dim = values`` (with ``coord_attrs``), CRS, transform, nodata and attrs as
        :meth:`wrap`. A squeezed length-1 band dim gives way to ``dim`` (rioxarray takes
        the one non-spatial dim as the bands: ``.rio.to_raster`` writes one band each)."""
        xr = _need("xarray")
        out = _flip_lazy(out, self.orientation) if is_dask(out) else self.orientation.flip(out)
        a = self.array
        coords = {k: v for k, v in a.coords.items() if k != self.band}
        coords[dim] = xr.Variable((dim,), np.asarray(values), attrs=dict(coord_attrs or {}))
        res = self._on_grid(xr.DataArray(out, coords=coords, dims=(dim, *a.dims),
                                         attrs={"long_name": long_name, "units": units}),
                            nodata)
        return res.transpose(dim, *(d for d in self.dims if d != self.band))

    def _on_grid(self, res, nodata):
        """``res`` with the DataArray's CRS, transform and ``nodata`` (rioxarray's)."""
        if self.grid.crs is not None:
            res = res.rio.write_crs(self.grid.crs)
        res = res.rio.write_transform(self.grid.transform)
        if nodata is not None:
            res = res.rio.write_nodata(nodata, encoded=not math.isnan(nodata))
        return res


def _nodata_rule(nd, dtype) -> tuple:
    """``(nodata in the array's type or None, near_max)`` as :func:`demshade.reading._validity_plan`."""
    from .reading import FLT_MAX, FLT_MAX_RTOL

    if nd is None or math.isnan(nd):
        return None, 0
    dtype = np.dtype(dtype)
    value = None
    if np.issubdtype(dtype, np.floating):
        with np.errstate(over="ignore"):
            value = float(dtype.type(nd))
    elif np.issubdtype(dtype, np.integer) and nd == int(nd):
        value = float(nd)
    near = 0
    if np.issubdtype(dtype, np.floating) and math.isfinite(nd) \
            and abs(abs(nd) - FLT_MAX) <= FLT_MAX_RTOL * FLT_MAX:
        near = 1 if nd > 0 else -1
    return value, near


def _decode(raw: np.ndarray, rule: tuple, scale: float, offset: float) -> np.ndarray:
    """Raw values to float64 elevations, NaN where nodata (as ``Dem.read``, before zscale)."""
    from .reading import FLT_MAX, FLT_MAX_RTOL

    nodata, near = rule
    a = raw.astype(np.float64)
    bad = np.zeros(a.shape, dtype=bool) if nodata is None else raw == nodata
    if near:
        bad |= a * near >= FLT_MAX * (1.0 - FLT_MAX_RTOL)
    if scale != 1.0 or offset != 0.0:
        a *= scale
        a += offset
    a[bad] = np.nan
    return a


def _flip_lazy(a, orientation: Orientation):
    """``orientation.flip`` of a (Dask) array's last two axes, by slicing."""
    if not orientation.flipped:
        return a
    return a[..., ::-1 if orientation.flip_rows else 1, ::-1 if orientation.flip_cols else 1]


# -- the planning pass ------------------------------------------------------------------

def _block_min(b):
    return np.array([[runners.nanmin(b)]])


def _block_max(b):
    ok = ~np.isnan(b)
    return np.array([[float(b[ok].max()) if ok.any() else -math.inf]])


def _block_nan(b):
    return np.array([[bool(np.isnan(b).any())]])


class Stats:
    """The planning pass over an array of metres (numpy or Dask): ``stats(size)`` gives the
    highest elevation and the lowest of each core window of ``size``, as
    :func:`demshade.runners.array_stats`; ``zmax`` (NaN when every cell is nodata) and
    ``has_nan``. A Dask array is reduced once, when first asked (windows of
    :data:`~demshade.runners.STATS_BLOCK`: tile sizes that are multiples of it need no
    other pass)."""

    def __init__(self, zm):
        self.zm = zm
        self._done = False
        self._sizes: dict = {}

    def _pass(self):
        if self._done:
            return
        zm = self.zm
        if is_dask(zm):
            import dask

            z = zm.rechunk((runners.STATS_BLOCK, runners.STATS_BLOCK))
            kw = {"dtype": float, "chunks": ((1,) * z.numblocks[0], (1,) * z.numblocks[1])}
            mins, maxs, nans = dask.compute(z.map_blocks(_block_min, **kw),
                                            z.map_blocks(_block_max, **kw),
                                            z.map_blocks(_block_nan, **{**kw, "dtype": bool}))
            top = float(maxs.max())
            self.zmax = top if math.isfinite(top) else math.nan
            self.has_nan = bool(nans.any())
            self._blocks = mins
        else:
            nan = np.isnan(zm)
            self.has_nan = bool(nan.any())
            self.zmax = math.nan if nan.all() else float(np.nanmax(zm))
            self._blocks = None
        self._done = True

    def __getattr__(self, name):
        if name in ("zmax", "has_nan"):
            self._pass()
            return self.__dict__[name]
        raise AttributeError(name)

    def __call__(self, size: int) -> tuple[float, list]:
        self._pass()
        if not math.isfinite(self.zmax):
            raise InputError("every cell is nodata; nothing to shade")
        if self._blocks is None:
            return self.zmax, runners.array_minima(self.zm, size)  # zmax: found once
        if size % runners.STATS_BLOCK == 0:
            return self.zmax, runners.coarse_window_stats(self._blocks, self.zm.shape, size)[1]
        if size not in self._sizes:
            z = self.zm.rechunk((size, size))
            self._sizes[size] = z.map_blocks(
                _block_min, dtype=float,
                chunks=((1,) * z.numblocks[0], (1,) * z.numblocks[1])).compute()
        return self.zmax, self._sizes[size].ravel().tolist()


# -- running tiles ----------------------------------------------------------------------

def halo_depth(plan, cells: CellSizes, maxsearch: float, stats, *,
               min_halo: int = 0) -> tuple[int, int, int, int]:
    """``(top, bottom, left, right)`` cells that cover the halo of a tile anywhere: the
    halo :func:`demshade.tiling.plan_tiles` gives a tile holding the lowest cell before
    the raster edge clips it (and at least every halo the plan's tiles have), clipped to
    the raster. Halos grow with the relief under ``zmax``, so no window needs more."""
    if plan.light is None:  # the sky view: whole horizons toward its azimuths
        tan_low, azimuths = 0.0, plan.horizons.azimuths
    else:
        tan_low, azimuths = plan.light.tan_low, plan.light.azimuths
    zmax, minima = stats(plan.tile_size)
    zmin = min((m for m in minima if math.isfinite(m)), default=zmax)
    halo = halo_cells(zmax - zmin, tan_low, azimuths, np.array([np.min(cells.dx)]),
                      np.array([np.min(cells.dy)]), maxsearch)
    rows, cols = plan.shape
    out = []
    for k, (h, n) in enumerate(zip(halo, (rows, rows, cols, cols))):
        h = max(h, min_halo, *(t.halo[k] for t in plan.tiles))
        out.append(n if not math.isfinite(h) or h > n else int(h))
    return tuple(out)


def _merged(chunks: tuple, need: int) -> tuple:
    """``chunks`` merged with their neighbours until each is at least ``need`` long (what
    :func:`dask.array.map_overlap` needs to take a depth from the next block only)."""
    if need <= 0 or min(chunks) >= need:
        return tuple(chunks)
    out, acc = [], 0
    for c in chunks:
        acc += c
        if acc >= need:
            out.append(acc)
            acc = 0
    if acc:
        if out:
            out[-1] += acc
        else:
            out.append(acc)
    return tuple(out)


def map_tiles(zm, depth: tuple[int, int, int, int], compute: Callable,
              progress: Callable[[int, int], None] | None = None, count: int | None = None):
    """``compute(window, tile)`` over the blocks of the Dask array ``zm`` (canonical metres),
    lazily, through :func:`dask.array.map_overlap`: each block is a tile's core, read with
    ``depth = (top, bottom, left, right)`` more cells (clipped at the raster edge, the
    planner's windows). Blocks shorter than the depth are merged with their neighbours
    first; the result has ``zm``'s chunks. ``progress(done, blocks)`` follows the blocks
    (with a local scheduler: a callback and its lock do not travel to other processes).
    With ``count``, ``compute`` gives ``(count, rows, cols)`` per block and the result is
    ``(count, *zm.shape)``, one chunk along the first axis."""
    import dask.array as da

    top, bottom, left, right = depth
    chunks = (_merged(zm.chunks[0], max(top, bottom)), _merged(zm.chunks[1], max(left, right)))
    z = zm.rechunk(chunks) if chunks != zm.chunks else zm
    if len(chunks[0]) == 1:  # one block along an axis: nothing beyond the raster to share
        top = bottom = 0
    if len(chunks[1]) == 1:
        left = right = 0
    ro, co = (np.concatenate([[0], np.cumsum(c)]).astype(int).tolist() for c in chunks)
    nr, nc = len(chunks[0]), len(chunks[1])
    # (no lock in the closure without a callback: the blocks pickle to Dask's workers)
    lock, done = (threading.Lock(), [0]) if progress is not None else (None, None)

    def block(b, block_info=None):
        i, j = block_info[None]["chunk-location"][-2:]  # (after a new first axis)
        core = (ro[i], ro[i + 1], co[j], co[j + 1])
        halo = (top if i else 0, bottom if i < nr - 1 else 0,
                left if j else 0, right if j < nc - 1 else 0)
        read = (core[0] - halo[0], core[1] + halo[1], core[2] - halo[2], core[3] + halo[3])
        if b.shape != (read[1] - read[0], read[3] - read[2]):
            raise RuntimeError(f"block {i, j} of shape {b.shape} is not the window {read}")
        out = compute(np.ascontiguousarray(b), Tile(i * nc + j, core, read, halo))
        if progress is not None:
            with lock:
                done[0] += 1
                progress(done[0], nr * nc)
        return out

    if count is not None:
        out = da.map_overlap(block, z, depth={0: (top, bottom), 1: (left, right)},
                             boundary="none", trim=False, allow_rechunk=False,
                             dtype=np.float32, meta=np.empty((0, 0, 0), np.float32),
                             chunks=((count,), *z.chunks), new_axis=[0])
        want = ((count,), *zm.chunks)
        return out.rechunk(want) if out.chunks != want else out
    out = da.map_overlap(block, z, depth={0: (top, bottom), 1: (left, right)},
                         boundary="none", trim=False, allow_rechunk=False, dtype=np.float32,
                         meta=np.empty((0, 0), np.float32), chunks=z.chunks)
    return out.rechunk(zm.chunks) if out.chunks != zm.chunks else out


def run_tiles(zm, tiles: list[Tile], compute: Callable, workers: int,
              progress: Callable[[int, int], None] | None = None,
              depth: Callable[[], tuple] | None = None):
    """The planned ``tiles`` of ``zm``: :func:`demshade.runners.tiles_to_array` for numpy,
    :func:`map_tiles` (with ``depth()``) lazily for Dask."""
    if is_dask(zm):
        return map_tiles(zm, depth(), compute, progress)
    return runners.tiles_to_array(zm, tiles, compute, workers, progress)


def nan_like(zm):
    """All NaN (float32) of ``zm``'s shape, lazily for Dask."""
    if is_dask(zm):
        import dask.array as da

        return da.full(zm.shape, np.nan, dtype=np.float32, chunks=zm.chunks)
    return np.full(zm.shape, np.nan, dtype=np.float32)


def nan_stack(count: int, zm):
    """All NaN (float32) of shape ``(count, *zm.shape)``, lazily for Dask."""
    if is_dask(zm):
        import dask.array as da

        return da.full((count, *zm.shape), np.nan, dtype=np.float32,
                       chunks=((count,), *zm.chunks))
    return np.full((count, *zm.shape), np.nan, dtype=np.float32)


def _metres(z, zscale: float, nodata):
    if is_dask(z):
        if z.ndim != 2:
            raise InputError(f"elevation must be a 2-D array, got {z.ndim} dimensions")
        if z.size == 0:
            raise InputError("elevation is empty")
        return z.map_blocks(runners.metres, zscale, nodata, dtype=np.float64,
                            meta=np.empty((0, 0), np.float64))
    return runners.metres(z, zscale, nodata)


@dataclass(frozen=True)
class Meaning:
    """What a result's values mean, for a DataArray's attrs: ``nodata="input"`` writes the
    input's nodata as :func:`demshade.writing.output_nodata` does for a float32 file,
    ``"nan"`` always NaN."""

    long_name: str
    units: str
    nodata: str = "input"


def run(elevation, job: Callable, meaning: Meaning, *, cellsize=None, zscale=None,
        nodata=None, option: str = "zscale", bands: tuple | None = None):
    """An array function's ``job(zm, cells, stats)`` on ``elevation``.

    A DataArray: cell sizes, vertical unit (``zscale=None``: the ``units`` attribute, else
    the CRS's, as for a file) and nodata from its georeferencing, the result a DataArray
    (:meth:`Raster.wrap`). A numpy or Dask array needs ``cellsize`` (:data:`CELLSIZE_NEEDED`);
    ``zscale=None`` is 1. ``zm`` is canonical float64 metres with NaN for nodata (Dask
    stays lazy), ``cells`` a :class:`~demshade.grid.CellSizes`, ``stats`` a :class:`Stats`.
    ``bands = (dim, values, coord_attrs)``: ``job`` gives a ``(len(values), rows, cols)``
    stack, wrapped by :meth:`Raster.wrap_bands`.
    """
    from .planning import cellsizes_from_arg

    if not is_dataarray(elevation):
        if cellsize is None:
            raise UsageError(CELLSIZE_NEEDED)
        zm = _metres(elevation, 1.0 if zscale is None else zscale, nodata)
        return job(zm, cellsizes_from_arg(cellsize, zm.shape[0]), Stats(zm))
    if nodata is not None:
        raise UsageError("a DataArray's nodata is its own (.rio.nodata / "
                         ".rio.encoded_nodata, NaN when masked); drop nodata")
    from .units import resolve_zscale

    raster = Raster.of(elevation, cellsize)
    factor, _ = resolve_zscale(zscale, raster.units, raster.grid.crs, path="the DataArray",
                               option=option)
    zm = _metres(raster.elevations(), factor, None)
    stats = Stats(zm)
    out = job(zm, raster.cells, stats)
    nd = math.nan
    if meaning.nodata == "input":
        from .writing import output_nodata

        nd, note = output_nodata("float32", raster.grid.nodata, stats.has_nan)
        if note:
            warnings.warn(note, DemshadeWarning, stacklevel=3)
    if bands is not None:
        dim, values, coord_attrs = bands
        return raster.wrap_bands(out, dim, values, nodata=nd, long_name=meaning.long_name,
                                 units=meaning.units, coord_attrs=coord_attrs)
    return raster.wrap(out, nodata=nd, long_name=meaning.long_name, units=meaning.units)
